// SQLite persistence: round trips, read-only, corrupt files, and a real crash test: a child
// process killed with SIGKILL mid-batch, many times; every batch is all-or-nothing.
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

TEST(Persistence, EveryTermKindAndProvenanceRoundTrips) {
  const std::string path = TempPath("roundtrip.db");
  std::vector<float> esf(640);
  for (size_t i = 0; i < esf.size(); ++i) esf[i] = static_cast<float>(i) * 1e-3f;
  {
    auto store = TripleStore::Open({.path = path});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    Batch b;
    b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"), {Origin::kAsserted, "test:a"});
    b.Add(Node("mug_1"), Node("esf"), Term::FloatVector(esf), {Origin::kAsserted, "test:a"});
    b.Add(Node("mug_1"), Node("name"), Term::String("mug \"one\"\nü"), {Origin::kInferred, "rule:x"});
    b.Add(Node("mug_1_grasp_0"), Node("graspIndex"), Term::Integer(7));
    b.Add(Node("mug_1"), Node("weight"), Term::Double(0.25));  // foreign cage: predicate? no: unknown
    Status bad = (*store)->Apply(b);
    EXPECT_EQ(bad.code(), StatusCode::kSchemaViolation);  // cage:weight is not declared
    Batch good;
    for (const auto& op : b.ops())
      if (op.p != Node("weight")) good.Add(op.s, op.p, op.o, op.provenance);
    good.Add(Node("mug_1"), Term::Iri("http://example.org/weight"), Term::Double(0.25));
    ASSERT_TRUE((*store)->Apply(good).ok());
    Batch r;
    r.Remove(Node("mug_1_grasp_0"), Node("graspIndex"), Term::Integer(7));
    ASSERT_TRUE((*store)->Apply(r).ok());
  }
  auto store = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  const TripleStore& s = **store;
  EXPECT_EQ(s.size(), 4u);
  EXPECT_TRUE(s.Contains(Node("mug_1"), Node("esf"), Term::FloatVector(esf)));
  EXPECT_TRUE(s.Contains(Node("mug_1"), Term::Iri("http://example.org/weight"), Term::Double(0.25)));
  EXPECT_FALSE(s.Contains(Node("mug_1_grasp_0"), Node("graspIndex"), Term::Integer(7)));
  auto name = s.Object(Node("mug_1"), Node("name"));
  ASSERT_TRUE(name.has_value());
  EXPECT_EQ(name->text(), "mug \"one\"\nü");
  auto t = s.Match(s.Lookup(Node("mug_1")), s.Lookup(Node("name")), std::nullopt);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(s.provenance(t[0]).origin, Origin::kInferred);
  EXPECT_EQ(s.provenance(t[0]).source, "rule:x");
  // Classes are recomputed on load.
  auto classes = s.ClassesOf(Node("mug"));
  EXPECT_NE(std::find(classes.begin(), classes.end(), vocab::Iri("ObjectClass")), classes.end());
  // Read-only: no writes.
  Batch b;
  b.Add(Node("x"), Node("name"), Term::String("y"));
  EXPECT_EQ((*store)->Apply(b).code(), StatusCode::kFailedPrecondition);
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

// ---- Crash test -------------------------------------------------------------------------------

constexpr int kTriplesPerBatch = 40;

// Child: writes batches start, start+1, ... forever; reports each committed batch on `fd`.
[[noreturn]] void WriterChild(const std::string& path, int start, int fd) {
  auto store = TripleStore::Open({.path = path});
  if (!store.ok()) _exit(3);
  for (int batch = start;; ++batch) {
    Batch b;
    for (int j = 0; j < kTriplesPerBatch; ++j)
      b.Add(Node("b" + std::to_string(batch) + "_" + std::to_string(j)), Node("name"),
            Term::String("batch " + std::to_string(batch)), {Origin::kAsserted, "crash-test"});
    const int begin = -(batch + 1);  // "about to apply batch"
    if (write(fd, &begin, sizeof begin) != sizeof begin) _exit(5);
    if (!(*store)->Apply(b).ok()) _exit(4);
    if (write(fd, &batch, sizeof batch) != sizeof batch) _exit(5);
  }
}

TEST(Persistence, BatchesAreAtomicAcrossKill9) {
  const std::string path = TempPath("crash.db");
  std::mt19937_64 rng(20260214);
  std::uniform_int_distribution<int> delay_ms(0, 40);
  std::set<int> reported;
  int next = 0, rounds_with_progress = 0, killed_mid_batch = 0;
  for (int round = 0; round < 30; ++round) {
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      close(fds[0]);
      WriterChild(path, next, fds[1]);
    }
    close(fds[1]);
    // Wait for the child's first commit of this round (so every round makes progress whatever
    // the machine's load), then let it run a random while and kill it, most likely mid-batch.
    int batch = -1;
    while (batch < 0)
      ASSERT_EQ(read(fds[0], &batch, sizeof batch), static_cast<ssize_t>(sizeof batch)) << "writer died before committing";
    reported.insert(batch);
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
    kill(pid, SIGKILL);
    int wstatus = 0;
    waitpid(pid, &wstatus, 0);
    ASSERT_TRUE(WIFSIGNALED(wstatus)) << "writer exited by itself with " << WEXITSTATUS(wstatus);
    bool in_flight = false;  // the last message was "about to apply": killed inside Apply
    while (read(fds[0], &batch, sizeof batch) == sizeof batch) {
      in_flight = batch < 0;
      if (batch >= 0) reported.insert(batch);
    }
    if (in_flight) ++killed_mid_batch;
    close(fds[0]);

    auto store = TripleStore::Open({.path = path, .read_only = true});
    ASSERT_TRUE(store.ok()) << "round " << round << ": " << store.status().ToString();
    std::map<int, int> count;
    (*store)->Match(std::nullopt, (*store)->Lookup(Node("name")), std::nullopt, [&](const EncodedTriple& t) {
      const std::string& local = (*store)->term(t.s).text();
      int b = std::stoi(local.substr(local.find("#b") + 2));
      ++count[b];
      return true;
    });
    for (const auto& [b, n] : count) ASSERT_EQ(n, kTriplesPerBatch) << "round " << round << ": batch " << b << " is partial";
    for (int b : reported) ASSERT_TRUE(count.count(b)) << "round " << round << ": committed batch " << b << " was lost";
    // Batches are written in order, so what is present is exactly 0..max.
    int present = static_cast<int>(count.size());
    if (present > 0) ASSERT_EQ(count.rbegin()->first, present - 1) << "round " << round;
    if (present > next) ++rounds_with_progress;
    next = present;
  }
  EXPECT_EQ(rounds_with_progress, 30);
  std::cout << "[ info ] " << next << " batches committed over 30 rounds; " << killed_mid_batch
            << " kills landed inside Apply\n";
  EXPECT_GT(killed_mid_batch, 0) << "no kill hit a batch in flight";
}

}  // namespace
}  // namespace cage::kg
