// SQLite files: missing, corrupt and foreign files give clear errors. (What every backend
// guarantees — round trips, kill -9 mid-batch, several writers — is store_backend_test.cc.)
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <thread>

#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

using vocab::Node;
namespace fs = std::filesystem;

std::string TempPath(const std::string& name) {
  fs::path dir = fs::temp_directory_path() / ("cage_kg_test_" + std::to_string(getpid()));
  fs::create_directories(dir);
  fs::path p = dir / name;
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(p.string() + suffix);
  return p.string();
}

TEST(Persistence, MissingCorruptAndForeignFilesGiveClearErrors) {
  auto missing = TripleStore::Open({.path = TempPath("missing.db"), .read_only = true});
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("does not exist"), std::string::npos);

  const std::string junk = TempPath("junk.db");
  { std::ofstream(junk) << "this is not a database, just some text that is long enough to be a header.........\n"; }
  auto corrupt = TripleStore::Open({.path = junk});
  ASSERT_FALSE(corrupt.ok());
  EXPECT_EQ(corrupt.status().code(), StatusCode::kDataLoss) << corrupt.status().ToString();
  EXPECT_NE(corrupt.status().message().find("not a SQLite database"), std::string::npos) << corrupt.status().message();

  // A real CAGE store with its pages overwritten in the middle.
  const std::string damaged = TempPath("damaged.db");
  {
    auto store = TripleStore::Open({.path = damaged});
    ASSERT_TRUE(store.ok());
    Batch b;
    for (int i = 0; i < 2000; ++i) b.Add(Node("n" + std::to_string(i)), Node("name"), Term::String("value " + std::to_string(i)));
    ASSERT_TRUE((*store)->Apply(b).ok());
  }
  {
    std::fstream f(damaged, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4096 * 2);
    std::string garbage(4096 * 4, '\x5a');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  auto bad = TripleStore::Open({.path = damaged, .read_only = true});
  ASSERT_FALSE(bad.ok());
  EXPECT_TRUE(bad.status().code() == StatusCode::kDataLoss || bad.status().code() == StatusCode::kIoError)
      << bad.status().ToString();

  const std::string dir = TempPath("a_directory");
  fs::create_directories(dir);
  EXPECT_FALSE(TripleStore::Open({.path = dir}).ok());
}

// Many processes importing into a store that does not exist yet: each creates it or finds it
// created, none fails, nothing is lost (16 of 80 failed with SQLite's "table cage_meta already
// exists" and lost their data). The children start together, released by one pipe.
TEST(Persistence, ConcurrentCreationOfANewStoreLosesNothing) {
  constexpr int kRounds = 4, kWriters = 12;
  for (int round = 0; round < kRounds; ++round) {
    const std::string path = TempPath("created_at_once_" + std::to_string(round) + ".db");
    int go[2];
    ASSERT_EQ(pipe(go), 0);
    std::vector<pid_t> children;
    for (int w = 0; w < kWriters; ++w) {
      const pid_t pid = fork();
      ASSERT_GE(pid, 0);
      if (pid == 0) {
        close(go[1]);
        char c;
        (void)!read(go[0], &c, 1);  // returns at EOF: the parent closed its end
        auto store = TripleStore::Open({.path = path});
        Status s = store.ok() ? Status::Ok() : store.status();
        if (s.ok()) {
          Batch b;
          b.Add(Node("writer_" + std::to_string(w)), Node("name"), Term::String("writer " + std::to_string(w)));
          s = (*store)->Apply(b);
        }
        if (!s.ok()) std::cerr << "writer " << w << ": " << s.ToString() << "\n";
        _exit(s.ok() ? 0 : 1);
      }
      children.push_back(pid);
    }
    close(go[0]);
    close(go[1]);
    int failed = 0;
    for (pid_t pid : children) {
      int status = 0;
      ASSERT_EQ(waitpid(pid, &status, 0), pid);
      failed += !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    }
    EXPECT_EQ(failed, 0) << "round " << round << ": writers failed (their messages are above)";
    auto store = TripleStore::Open({.path = path, .read_only = true});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    for (int w = 0; w < kWriters; ++w)
      EXPECT_TRUE((*store)->Object(Node("writer_" + std::to_string(w)), Node("name")).has_value())
          << "round " << round << ": writer " << w << "'s fact is lost";
  }
}

}  // namespace
}  // namespace cage::kg
