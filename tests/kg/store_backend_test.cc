// What every storage backend guarantees (kg/src/store_backend_internal.h), one suite run on
// each: a SQLite file and a PostgreSQL database (a throwaway cluster, tests/
// postgres_test_cluster.h). Round trips of every term kind; a batch all or nothing across
// kill -9 of its writer; several writer processes at once keep every batch, one copy of what
// they share and no error; a reader that refreshes never sees half a batch; WaitForChange wakes
// on another writer's commit; model versions stored, listed, activated and rolled back.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <set>
#include <thread>

#include "cage/kg/store_follower.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "postgres_test_cluster.h"

namespace cage::kg {
namespace {

using vocab::Node;
namespace fs = std::filesystem;

class StoreOnBackend : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (GetParam() == "postgresql") {
      CAGE_REQUIRE_POSTGRES(first_);
    } else {
      dir_ = fs::temp_directory_path() / ("cage_backend_test_" + std::to_string(::getpid()));
      fs::remove_all(dir_);
      fs::create_directories(dir_);
    }
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }

  // A new empty store's location on this backend.
  std::string NewStore(const std::string& name) {
    if (GetParam() == "sqlite") return (dir_ / (name + ".db")).string();
    if (!first_.empty()) return std::exchange(first_, std::string());
    std::string why;
    std::string uri = testing::PostgresTestCluster::Get().NewDatabase(&why);
    EXPECT_FALSE(uri.empty()) << why;
    return uri;
  }

  std::string first_;  // PostgreSQL: the database SetUp made
  fs::path dir_;       // SQLite: the folder of the files
};

INSTANTIATE_TEST_SUITE_P(Backends, StoreOnBackend, ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

// Every triple as text, sorted: what two stores are compared by.
std::vector<std::string> Dump(const TripleStore& s) {
  std::vector<std::string> out;
  s.Match(std::nullopt, std::nullopt, std::nullopt, [&](const EncodedTriple& t) {
    const Statement st = s.Decode(t);
    out.push_back(st.subject.ToNTriples() + " " + st.predicate.ToNTriples() + " " + st.object.ToNTriples() + " [" +
                  OriginName(st.provenance.origin) + " " + st.provenance.source + "]");
    return true;
  });
  std::sort(out.begin(), out.end());
  return out;
}

TEST_P(StoreOnBackend, EveryTermKindAndProvenanceRoundTrips) {
  const std::string path = NewStore("roundtrip");
  std::vector<float> esf(640);
  for (size_t i = 0; i < esf.size(); ++i) esf[i] = static_cast<float>(i) * 1e-3f;
  const Term tricky_doubles[] = {Term::Double(0.1), Term::Double(-0.0), Term::Double(1e-310), Term::Double(1.0 / 3.0)};
  {
    auto store = TripleStore::Open({.path = path});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    Batch b;
    b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"), {Origin::kAsserted, "test:a"});
    b.Add(Node("mug_1"), Node("esf"), Term::FloatVector(esf), {Origin::kAsserted, "test:a"});
    b.Add(Node("mug_1"), Node("name"), Term::String("mug \"one\"\n\\ü{x,y}"), {Origin::kInferred, "rule:x"});
    b.Add(Node("mug_1_grasp_0"), Node("graspIndex"), Term::Integer(7));
    b.Add(Node("mug_1"), Node("weight"), Term::Double(0.25));  // cage:weight is not declared
    Status bad = (*store)->Apply(b);
    EXPECT_EQ(bad.code(), StatusCode::kSchemaViolation);
    Batch good;
    for (const auto& op : b.ops())
      if (b.predicate(op) != Node("weight")) good.Add(b.subject(op), b.predicate(op), b.object(op), b.provenance(op));
    good.Add(Node("mug_1"), Term::Iri("http://example.org/weight"), Term::Double(0.25));
    for (const Term& d : tricky_doubles) good.Add(Node("mug_1"), Term::Iri("http://example.org/d"), d);
    good.Add(Node("mug_1"), Term::Iri("http://example.org/big"), Term::Integer(-(int64_t{1} << 62)));
    good.Add(Node("mug_1"), Term::Iri("http://example.org/empty"), Term::FloatVector({}));
    good.Add(Node("mug_1"), Term::Iri("http://example.org/empty"), Term::String(""));
    ASSERT_TRUE((*store)->Apply(good).ok());
    Batch r;
    r.Remove(Node("mug_1_grasp_0"), Node("graspIndex"), Term::Integer(7));
    ASSERT_TRUE((*store)->Apply(r).ok());
  }
  auto store = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  const TripleStore& s = **store;
  EXPECT_EQ(s.size(), 11u);
  EXPECT_TRUE(s.Contains(Node("mug_1"), Node("esf"), Term::FloatVector(esf)));
  EXPECT_TRUE(s.Contains(Node("mug_1"), Term::Iri("http://example.org/weight"), Term::Double(0.25)));
  for (const Term& d : tricky_doubles) EXPECT_TRUE(s.Contains(Node("mug_1"), Term::Iri("http://example.org/d"), d)) << d.Lexical();
  EXPECT_FALSE(s.Contains(Node("mug_1"), Term::Iri("http://example.org/d"), Term::Double(0.0))) << "-0.0 stays -0.0";
  EXPECT_TRUE(s.Contains(Node("mug_1"), Term::Iri("http://example.org/big"), Term::Integer(-(int64_t{1} << 62))));
  EXPECT_TRUE(s.Contains(Node("mug_1"), Term::Iri("http://example.org/empty"), Term::FloatVector({})));
  EXPECT_TRUE(s.Contains(Node("mug_1"), Term::Iri("http://example.org/empty"), Term::String("")));
  EXPECT_FALSE(s.Contains(Node("mug_1_grasp_0"), Node("graspIndex"), Term::Integer(7)));
  auto name = s.Object(Node("mug_1"), Node("name"));
  ASSERT_TRUE(name.has_value());
  EXPECT_EQ(name->text(), "mug \"one\"\n\\ü{x,y}");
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

TEST_P(StoreOnBackend, RandomBatchesReadBackAsTheyWereWritten) {
  const std::string path = NewStore("random");
  auto writer = TripleStore::Open({.path = path, .validate = false});
  ASSERT_TRUE(writer.ok()) << writer.status().ToString();
  auto memory = TripleStore::InMemory(false);  // the reference: the same batches, no backend
  std::mt19937_64 rng(13);
  auto node = [](uint64_t i) { return Node("n" + std::to_string(i)); };
  for (int round = 0; round < 30; ++round) {
    Batch b;
    for (int k = 0; k < 80; ++k) {
      const uint64_t s = rng() % 40, p = rng() % 5, o = rng() % 40;
      const Provenance prov{rng() % 2 ? Origin::kInferred : Origin::kAsserted, "test:" + std::to_string(rng() % 3)};
      if (rng() % 4 == 0) b.Remove(node(s), node(100 + p), node(o));
      else b.Add(node(s), node(100 + p), rng() % 5 ? node(o) : Term::Integer(static_cast<int64_t>(o)), prov);
    }
    ApplySummary stored, reference;
    ASSERT_TRUE((*writer)->Apply(b, &stored).ok());
    ASSERT_TRUE(memory->Apply(b, &reference).ok());
    EXPECT_EQ(stored.added, reference.added);
    EXPECT_EQ(stored.removed, reference.removed);
  }
  auto reader = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  EXPECT_EQ(Dump(**reader), Dump(*memory));
  EXPECT_EQ((*reader)->term_count(), (*writer)->term_count());
}

TEST_P(StoreOnBackend, AFailedBatchLeavesNoTraceInTheBackend) {
  const std::string path = NewStore("failed");
  auto store = TripleStore::Open({.path = path});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  Batch good;
  good.Add(Node("mug_1"), Node("instanceOf"), Node("mug"));
  ASSERT_TRUE((*store)->Apply(good).ok());
  const uint64_t commit = (*store)->commit_number();
  Batch bad;  // new terms and a valid triple, then a violation: nothing of it may stay
  bad.Add(Node("mug_2"), Node("instanceOf"), Node("mug"));
  bad.Add(Node("mug_2"), Node("affordance"), Node("handle"));  // an Object used as a Part
  EXPECT_EQ((*store)->Apply(bad).code(), StatusCode::kSchemaViolation);
  EXPECT_EQ((*store)->commit_number(), commit);
  auto reread = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(reread.ok());
  EXPECT_EQ((*reread)->size(), 1u);
  EXPECT_EQ((*reread)->term_count(), 3u);
  EXPECT_FALSE((*reread)->Lookup(Node("mug_2")).has_value());
}

// ---- kill -9 of a writer -----------------------------------------------------------------------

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

TEST_P(StoreOnBackend, BatchesAreAtomicAcrossKill9) {
  const std::string path = NewStore("crash");
  constexpr int kRounds = 30;
  std::mt19937_64 rng(20260214);
  std::uniform_int_distribution<int> delay_ms(0, 40);
  std::set<int> reported;
  int next = 0, rounds_with_progress = 0, killed_mid_batch = 0;
  for (int round = 0; round < kRounds; ++round) {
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
  EXPECT_EQ(rounds_with_progress, kRounds);
  std::cout << "[ info ] " << GetParam() << ": " << next << " batches committed over " << kRounds << " rounds; "
            << killed_mid_batch << " kills landed inside Apply\n";
  EXPECT_GT(killed_mid_batch, 0) << "no kill hit a batch in flight";
}

// ---- Several writers and readers ----------------------------------------------------------------

// Child `w` of `writers`: `batches` batches of 3 label-like triples of its own plus one triple
// every writer adds (the same for all), all naming shared nodes, so their new terms collide
// in the dictionary unless writes are serialised. Exit code 0: every Apply was ok.
[[noreturn]] void TeacherChild(const std::string& path, int w, int batches) {
  auto store = TripleStore::Open({.path = path, .validate = false});
  if (!store.ok()) {
    std::fprintf(stderr, "writer %d: %s\n", w, store.status().ToString().c_str());
    _exit(3);
  }
  for (int i = 0; i < batches; ++i) {
    Batch b;
    const Term label = Node("label_w" + std::to_string(w) + "_" + std::to_string(i));
    const Provenance prov{Origin::kAsserted, "teach:writer" + std::to_string(w)};
    b.Add(label, Node("context"), Node("ctx_" + std::to_string(i % 7)), prov);
    b.Add(label, Node("grasp"), Node("grasp_" + std::to_string(i)), prov);
    b.Add(label, Node("label"), Term::Integer(i % 3 - 1), prov);
    b.Add(Node("grasp_" + std::to_string(i)), Node("name"), Term::String("grasp " + std::to_string(i)), prov);
    Status s = (*store)->Apply(b);
    if (!s.ok()) {
      std::fprintf(stderr, "writer %d batch %d: %s\n", w, i, s.ToString().c_str());
      _exit(4);
    }
  }
  _exit(0);
}

TEST_P(StoreOnBackend, WritersAtOnceKeepEveryBatchOneCopyOfWhatTheyShareAndNoError) {
  const std::string path = NewStore("writers");
  {  // created first, so the writers race on data, not on creating the tables
    auto store = TripleStore::Open({.path = path});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
  }
  constexpr int kWriters = 4, kBatches = 60;
  std::vector<pid_t> pids;
  for (int w = 0; w < kWriters; ++w) {
    pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) TeacherChild(path, w, kBatches);
    pids.push_back(pid);
  }
  for (pid_t pid : pids) {
    int wstatus = 0;
    waitpid(pid, &wstatus, 0);
    ASSERT_TRUE(WIFEXITED(wstatus)) << "writer killed by signal " << WTERMSIG(wstatus);
    EXPECT_EQ(WEXITSTATUS(wstatus), 0) << "a writer's Apply failed (see its stderr)";
  }
  auto store = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  // Every writer's labels, and one copy of each shared "name" triple.
  EXPECT_EQ((*store)->Count(std::nullopt, (*store)->Lookup(Node("label")), std::nullopt), size_t{kWriters * kBatches});
  EXPECT_EQ((*store)->Count(std::nullopt, (*store)->Lookup(Node("name")), std::nullopt), size_t{kBatches});
  EXPECT_EQ((*store)->size(), size_t{kWriters * kBatches * 3 + kBatches});
  // The dictionary holds each term once (a collision would show as two ids for one term).
  std::set<std::string> distinct;
  for (TermId id = 0; id < (*store)->term_count(); ++id) distinct.insert((*store)->term(id).ToNTriples());
  EXPECT_EQ(distinct.size(), (*store)->term_count());
}

// A writer process: `batches` batches of kTriplesPerBatch (PREFIX<batch>_<j> cage:name
// "batch <batch>"), `pause` after each. Exit code 0: every Apply was ok.
[[noreturn]] void BatchWriterChild(const std::string& path, const std::string& prefix, int batches,
                                   std::chrono::milliseconds pause) {
  auto store = TripleStore::Open({.path = path});
  if (!store.ok()) _exit(3);
  for (int batch = 0; batch < batches; ++batch) {
    Batch b;
    for (int j = 0; j < kTriplesPerBatch; ++j)
      b.Add(Node(prefix + std::to_string(batch) + "_" + std::to_string(j)), Node("name"), Term::String("batch " + std::to_string(batch)));
    if (!(*store)->Apply(b).ok()) _exit(4);
    std::this_thread::sleep_for(pause);
  }
  _exit(0);
}

TEST_P(StoreOnBackend, ARefreshingReaderNeverSeesHalfABatch) {
  const std::string path = NewStore("reader");
  auto reader = TripleStore::Open({.path = path});  // creates it; reads only from here on
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  constexpr int kBatches = 80;
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) BatchWriterChild(path, "r", kBatches, std::chrono::milliseconds(0));
  int refreshes = 0, partial = 0, seen_batches = 0;
  auto check = [&] {
    std::map<std::string, int> count;
    auto name = (*reader)->Lookup(Node("name"));
    if (!name) return;
    (*reader)->Match(std::nullopt, name, std::nullopt, [&](const EncodedTriple& t) {
      ++count[(*reader)->term(t.o).text()];
      return true;
    });
    for (const auto& [batch, n] : count) partial += n != kTriplesPerBatch;
    seen_batches = static_cast<int>(count.size());
  };
  for (bool done = false; !done;) {
    int wstatus = 0;
    done = waitpid(pid, &wstatus, WNOHANG) == pid;
    if (done) ASSERT_TRUE(WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 0) << "the writer failed";
    auto r = (*reader)->Refresh();
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ++refreshes;
    check();
  }
  EXPECT_EQ(partial, 0) << "a refresh merged part of a batch";
  EXPECT_EQ(seen_batches, kBatches) << "the last refresh holds every batch";
  EXPECT_EQ((*reader)->size(), size_t{kBatches * kTriplesPerBatch});
  std::cout << "[ info ] " << GetParam() << ": " << refreshes << " refreshes while " << kBatches << " batches were written\n";
}

TEST_P(StoreOnBackend, DropStoreRemovesTheStoreAndNothingElse) {
  const std::string path = NewStore("drop");
  {
    auto store = TripleStore::Open({.path = path});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    Batch b;
    b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"));
    ASSERT_TRUE((*store)->Apply(b).ok());
    ASSERT_TRUE((*store)->PutModel("model bytes", {}).ok());
  }
  ASSERT_TRUE(DropStore(path).ok());
  EXPECT_EQ(TripleStore::Open({.path = path, .read_only = true}).status().code(), StatusCode::kNotFound) << "gone";
  EXPECT_TRUE(DropStore(path).ok()) << "nothing there is not an error";
  auto again = TripleStore::Open({.path = path});
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ((*again)->size(), 0u);
  auto models = (*again)->ListModels();
  ASSERT_TRUE(models.ok());
  EXPECT_TRUE(models->empty());
  if (GetParam() == "sqlite") {  // a file that is not a SQLite database is never removed
    const std::string text = (dir_ / "notes.txt").string();
    std::ofstream(text) << "not a store";
    EXPECT_EQ(DropStore(text).code(), StatusCode::kFailedPrecondition);
    EXPECT_TRUE(fs::exists(text));
  }
}

// A read-only store followed by a StoreFollower (what `cage serve` does) merges what another
// process commits, whole batches only, while a reader holding LockForReading reads it.
TEST_P(StoreOnBackend, AFollowerMergesWhatAnotherProcessCommitsWhileReadersRead) {
  const std::string path = NewStore("follower");
  {
    auto created = TripleStore::Open({.path = path});
    ASSERT_TRUE(created.ok()) << created.status().ToString();
  }
  auto store = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  constexpr int kBatches = 40;
  // Fork before the follower's thread exists: a child forked while another thread holds one of
  // SQLite's (or malloc's) locks inherits it locked and hangs in its first allocation (seen:
  // the writer child stuck in SqliteBackend::Open, the test out of time). The follower merges
  // every commit made since `store` was opened, so starting it after the writer loses nothing.
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) BatchWriterChild(path, "f", kBatches, std::chrono::milliseconds(5));
  std::atomic<int> changes{0};
  std::atomic<size_t> added{0};
  StoreFollower follower(**store, {.wait_slice = std::chrono::milliseconds(50),
                                   .on_change =
                                       [&](const RefreshSummary& merged) {
                                         ++changes;
                                         added += merged.added;
                                       }});
  int partial = 0, reads = 0;
  bool writer_done = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    int wstatus = 0;
    if (!writer_done && waitpid(pid, &wstatus, WNOHANG) == pid) {
      writer_done = true;
      ASSERT_TRUE(WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 0) << "the writer failed";
    }
    {
      const auto reading = (*store)->LockForReading();
      std::map<std::string, int> count;
      if (auto name = (*store)->Lookup(Node("name")))
        (*store)->Match(std::nullopt, name, std::nullopt, [&](const EncodedTriple& t) {
          ++count[(*store)->term(t.o).text()];
          return true;
        });
      for (const auto& [batch, n] : count) partial += n != kTriplesPerBatch;
      ++reads;
      if (writer_done && count.size() == size_t{kBatches}) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  follower.Stop();
  EXPECT_TRUE(writer_done);
  EXPECT_EQ(partial, 0) << "a reader saw part of a batch";
  EXPECT_EQ((*store)->size(), size_t{kBatches * kTriplesPerBatch}) << "every batch arrived without a restart";
  EXPECT_EQ(added.load(), size_t{kBatches * kTriplesPerBatch});
  const StoreFollowerStats stats = follower.stats();
  EXPECT_EQ(stats.commits, uint64_t{kBatches});
  EXPECT_EQ(stats.errors, 0u) << stats.last_error;
  EXPECT_EQ(static_cast<uint64_t>(changes.load()), stats.refreshes);
  EXPECT_GE(stats.refreshes, 1u);
  EXPECT_EQ((*store)->Apply(Batch{}).code(), StatusCode::kFailedPrecondition) << "still read-only";
  std::cout << "[ info ] " << GetParam() << ": " << stats.refreshes << " refreshes, " << stats.wakeups << " wake-ups, "
            << reads << " reads while " << kBatches << " batches were written\n";
}

TEST_P(StoreOnBackend, WaitForChangeWakesOnAnotherWritersCommitAndRefreshMergesIt) {
  const std::string path = NewStore("wait");
  auto a = TripleStore::Open({.path = path});
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  auto b = TripleStore::Open({.path = path});  // another connection: another writer
  ASSERT_TRUE(b.ok());
  auto quiet = (*a)->WaitForChange(std::chrono::milliseconds(50));
  ASSERT_TRUE(quiet.ok()) << quiet.status().ToString();
  EXPECT_FALSE(*quiet) << "nothing was committed";
  std::thread writer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    Batch batch;
    batch.Add(Node("mug_9"), Node("instanceOf"), Node("mug"));
    EXPECT_TRUE((*b)->Apply(batch).ok());
  });
  const auto start = std::chrono::steady_clock::now();
  auto woke = (*a)->WaitForChange(std::chrono::milliseconds(5000));
  const auto waited = std::chrono::steady_clock::now() - start;
  writer.join();
  ASSERT_TRUE(woke.ok()) << woke.status().ToString();
  EXPECT_TRUE(*woke);
  EXPECT_LT(waited, std::chrono::milliseconds(4000)) << "woken by the commit, not the timeout";
  EXPECT_FALSE((*a)->Contains(Node("mug_9"), Node("instanceOf"), Node("mug"))) << "not before Refresh";
  auto r = (*a)->Refresh();
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->commits, 1u);
  EXPECT_EQ(r->added, 1u);
  EXPECT_TRUE((*a)->Contains(Node("mug_9"), Node("instanceOf"), Node("mug")));
  EXPECT_EQ((*a)->commit_number(), (*b)->commit_number());
  // b's own commit does not wake b.
  auto own = (*b)->WaitForChange(std::chrono::milliseconds(50));
  ASSERT_TRUE(own.ok());
  EXPECT_FALSE(*own);
  // A batch prepared against an old graph is checked against the new one: a's Apply sees b's
  // value before validating its own (cardinality: at most one instanceOf).
  Batch other;
  other.Add(Node("mug_8"), Node("instanceOf"), Node("cup"));
  ASSERT_TRUE((*b)->Apply(other).ok());
  Batch clash;
  clash.Add(Node("mug_8"), Node("instanceOf"), Node("mug"));
  EXPECT_EQ((*a)->Apply(clash).code(), StatusCode::kSchemaViolation) << "validated against b's commit";
}

// ---- Model versions -----------------------------------------------------------------------------

TEST_P(StoreOnBackend, ModelVersionsAreStoredListedActivatedAndRolledBack) {
  const std::string path = NewStore("models");
  auto store = TripleStore::Open({.path = path});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  auto none = (*store)->ActiveModel();
  ASSERT_TRUE(none.ok()) << none.status().ToString();
  EXPECT_FALSE(none->has_value());
  std::string first(100000, '\0'), second = "a second model\n";
  for (size_t i = 0; i < first.size(); ++i) first[i] = static_cast<char>(i * 31 % 251);  // every byte value, NULs too
  auto a = (*store)->PutModel(first, {.created_unix_ms = 1000, .description = "trained on split 0", .by = "test"});
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->id.size(), 16u);
  EXPECT_EQ(a->size_bytes, first.size());
  EXPECT_TRUE(a->active);
  auto b = (*store)->PutModel(second, {.created_unix_ms = 2000, .description = "retrained", .by = "serve"});
  ASSERT_TRUE(b.ok());
  EXPECT_NE(a->id, b->id);
  auto again = (*store)->PutModel(first, {.created_unix_ms = 3000, .description = "same bytes", .activate = false});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->id, a->id) << "the same bytes are the same version";
  EXPECT_EQ(again->description, "trained on split 0") << "the first info is kept";

  // Another process (connection) sees them, and its Refresh says models changed.
  auto other = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(other.ok());
  auto listed = (*other)->ListModels();
  ASSERT_TRUE(listed.ok()) << listed.status().ToString();
  ASSERT_EQ(listed->size(), 2u);
  EXPECT_EQ((*listed)[0].id, a->id) << "oldest first";
  EXPECT_FALSE((*listed)[0].active);
  EXPECT_TRUE((*listed)[1].active);
  EXPECT_EQ((*listed)[1].activated_by, "serve");
  auto content = (*other)->ReadModel(a->id);
  ASSERT_TRUE(content.ok()) << content.status().ToString();
  EXPECT_EQ(*content, first);

  // Roll back: activate the older one.
  ASSERT_TRUE((*store)->ActivateModel(a->id, "operator").ok());
  auto refreshed = (*other)->Refresh();
  ASSERT_TRUE(refreshed.ok()) << refreshed.status().ToString();
  EXPECT_TRUE(refreshed->models_changed);
  auto active = (*other)->ActiveModel();
  ASSERT_TRUE(active.ok() && active->has_value());
  EXPECT_EQ((*active)->id, a->id);
  EXPECT_EQ((*active)->activated_by, "operator");

  EXPECT_EQ((*store)->ActivateModel("0000000000000000").code(), StatusCode::kNotFound);
  EXPECT_EQ((*other)->ReadModel("0000000000000000").status().code(), StatusCode::kNotFound);
  EXPECT_EQ((*other)->PutModel("x", {}).status().code(), StatusCode::kFailedPrecondition) << "read-only";
  EXPECT_EQ((*other)->ActivateModel(b->id).code(), StatusCode::kFailedPrecondition) << "read-only";
  // Triples still commit after model commits (the commit numbers stay in step).
  Batch batch;
  batch.Add(Node("mug_1"), Node("instanceOf"), Node("mug"));
  ASSERT_TRUE((*store)->Apply(batch).ok());
  ASSERT_TRUE((*other)->Refresh().ok());
  EXPECT_TRUE((*other)->Contains(Node("mug_1"), Node("instanceOf"), Node("mug")));
}

TEST(InMemoryStore, KeepsModelVersionsToo) {
  auto store = TripleStore::InMemory();
  auto a = store->PutModel("model bytes", {.description = "d"});
  ASSERT_TRUE(a.ok());
  auto b = store->PutModel("other bytes", {});
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE(store->ActivateModel(a->id, "me").ok());
  auto active = store->ActiveModel();
  ASSERT_TRUE(active.ok() && active->has_value());
  EXPECT_EQ((*active)->id, a->id);
  EXPECT_EQ(*store->ReadModel(b->id), "other bytes");
  EXPECT_EQ(store->ReadModel("nope").status().code(), StatusCode::kNotFound);
  auto r = store->Refresh();
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->commits, 0u);
}

}  // namespace
}  // namespace cage::kg
