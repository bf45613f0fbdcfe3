// Issue 12, parts 4-6: teach (a label over DDS, written durably with provenance), retraining in
// the background and the model swap under load. The store is SG14000-R imported into a SQLite
// file by the `cage` binary of this build, with a quickly trained model stored in it; servers
// run in-process (a TeachingBackend) or as `cage serve` children. Domains 200-208.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "cage/api/client.h"
#include "cage/api/security.h"
#include "cage/api/service.h"
#include "cage/api/teach.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "test_data.h"
#include "test_util.h"

namespace cage::api {
namespace {

namespace fs = std::filesystem;
namespace vocab = kg::vocab;
using namespace std::chrono_literals;
using testing::FakeBackend;
using testing::Loopback;

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";

testing::ShellRun Sh(const std::string& cmd) { return testing::RunShell(cmd); }

// A scratch folder with sg.db: SG14000-R and one stored, active model (10 epochs).
class Sg14000Store {
 public:
  explicit Sg14000Store(const std::string& name)
      : dir_(fs::temp_directory_path() / ("cage_teach_test_" + name + "_" + std::to_string(getpid()))) {
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const testing::ShellRun r = Sh(kCage + " graph import --store " + db() + " --sg14000 " + cage::testing::Sg14000Dir() +
                                   " --assign-grasp-parts && " + kCage + " train --store " + db() + " --out " +
                                   (dir_ / "m.cage").string() + " --epochs 10 && " + kCage + " models --store " + db() +
                                   " --put " + (dir_ / "m.cage").string());
    ok_ = r.code == 0;
    log_ = r.out;
  }
  ~Sg14000Store() { fs::remove_all(dir_); }
  bool ok() const { return ok_; }
  const std::string& log() const { return log_; }
  std::string db() const { return (dir_ / "sg.db").string(); }
  std::string path(const std::string& f) const { return (dir_ / f).string(); }

 private:
  fs::path dir_;
  bool ok_ = false;
  std::string log_;
};

#define CAGE_SG14000_STORE(var, name)                                              \
  CAGE_REQUIRE_DATA(cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");    \
  Sg14000Store var(name);                                                          \
  ASSERT_TRUE(var.ok()) << var.log()

std::unique_ptr<kg::TripleStore> OpenOrDie(const std::string& path, bool read_only = false) {
  auto s = kg::TripleStore::Open({.path = path, .read_only = read_only});
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::move(s).value() : kg::TripleStore::InMemory();
}

std::unique_ptr<Client> ConnectOrDie(const DdsOptions& dds) {
  auto c = Client::Connect({.dds = dds});
  EXPECT_TRUE(c.ok()) << c.status().ToString();
  return c.ok() ? std::move(c).value() : nullptr;
}

// The label value the graph holds for (context, grasp), or 99 when none.
int LabelOf(const kg::TripleStore& store, const std::string& context, const std::string& grasp) {
  for (const kg::Term& l : store.Subjects(vocab::Node(vocab::kGraspP), kg::Term::Iri(vocab::Expand(grasp)))) {
    const auto c = store.Object(l, vocab::Node(vocab::kContextP));
    if (!c || c->ToCompact() != context) continue;
    const auto v = store.Object(l, vocab::Node(vocab::kLabelValue));
    if (v) return static_cast<int>(v->integer());
  }
  return 99;
}

TeachRequest Good(std::string teach_id) {
  return {.teach_id = std::move(teach_id),
          .object = "cage:sg14000_obj_0",
          .task = "pour",
          .state = "filled",
          .grasp = "cage:sg14000_obj_0_grasp_1",
          .label = vocab::kNotSuitable,
          .by = "teach_test"};
}

// `cage serve ARGS` in a child process (its log in `log`); SIGTERM (or SIGKILL) and reaped.
struct Served {
  pid_t pid = -1;
  Served(const std::string& args, const std::string& log) {
    pid = fork();
    if (pid == 0) {
      execl("/bin/sh", "sh", "-c", ("exec " + kCage + " serve " + args + " >" + log + " 2>&1").c_str(), nullptr);
      _exit(127);
    }
  }
  ~Served() { Stop(SIGTERM); }
  void Stop(int sig) {
    if (pid <= 0) return;
    kill(pid, sig);
    int status = 0;
    waitpid(pid, &status, 0);
    pid = -1;
  }
};

bool WaitForServer(int domain, const std::string& extra = "") {
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < deadline) {
    if (Sh(kCage + " graph query --remote --domain " + std::to_string(domain) + extra +
           " --timeout-ms 1000 '?s a cage:Task' --limit 1").code == 0)
      return true;
    std::this_thread::sleep_for(100ms);
  }
  return false;
}

// p(suitable), p(neutral), p(not suitable) of `grasp` in a `cage rank --json` reply; its model.
struct Scored {
  double p[3] = {-1, -1, -1};
  std::string model;
};
Scored RankGrasp(int domain, const std::string& grasp) {
  Scored s;
  const testing::ShellRun r = Sh(kCage + " rank --object cage:sg14000_obj_0 --task pour --state filled --json --domain " +
                                 std::to_string(domain));
  if (r.code != 0 && r.code != 3) return s;
  const auto j = nlohmann::json::parse(r.out, nullptr, false);
  if (j.is_discarded()) return s;
  s.model = j.value("model_version", "");
  for (const auto& g : j["grasps"])
    if (g.value("id", "") == grasp) {
      s.p[0] = g.value("p_suitable", -1.0);
      s.p[1] = g.value("p_neutral", -1.0);
      s.p[2] = g.value("p_not_suitable", -1.0);
    }
  return s;
}

// ---- Teach in-process ------------------------------------------------------------------------

// Every bad teach request is a typed error and the store is unchanged (the same commit, the same
// triples, in this process and read again from the file); a good one is then written.
TEST(Teach, BadRequestsChangeNothing) {
  CAGE_SG14000_STORE(sg, "bad");
  auto store = OpenOrDie(sg.db());
  FakeBackend inner;
  TeachingBackend backend(inner, *store);
  auto server = Server::Start(backend, {.dds = Loopback(200)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = ConnectOrDie(Loopback(200));
  ASSERT_NE(client, nullptr);
  const size_t triples = store->size();
  const uint64_t commit = store->commit_number();

  struct Case {
    const char* what;
    TeachRequest request;
    StatusCode code;
  };
  std::vector<Case> cases;
  auto with = [](auto change) {
    TeachRequest r = Good("bad");
    change(r);
    return r;
  };
  cases.push_back({"unknown object", with([](TeachRequest& r) { r.object = "cage:no_such_mug"; }), StatusCode::kNotFound});
  cases.push_back({"unknown grasp", with([](TeachRequest& r) { r.grasp = "cage:sg14000_obj_0_grasp_999"; }), StatusCode::kNotFound});
  cases.push_back({"grasp of another object", with([](TeachRequest& r) { r.grasp = "cage:sg14000_obj_1_grasp_0"; }),
                   StatusCode::kInvalidArgument});
  cases.push_back({"unknown task", with([](TeachRequest& r) { r.task = "juggle"; }), StatusCode::kNotFound});
  cases.push_back({"unknown state", with([](TeachRequest& r) { r.state = "frozen"; }), StatusCode::kNotFound});
  cases.push_back({"a task that is not a task", with([](TeachRequest& r) { r.task = "hot"; }), StatusCode::kNotFound});
  cases.push_back({"label out of range", with([](TeachRequest& r) { r.label = 7; }), StatusCode::kInvalidArgument});
  cases.push_back({"object not UTF-8", with([](TeachRequest& r) { r.object = "cage:\xff\xfe"; }), StatusCode::kInvalidArgument});
  cases.push_back({"grasp too long", with([](TeachRequest& r) { r.grasp = std::string(300, 'g'); }), StatusCode::kOutOfRange});
  for (const Case& c : cases) {
    auto ack = client->Teach(c.request, 3s);
    ASSERT_FALSE(ack.ok()) << c.what;
    EXPECT_EQ(ack.status().code(), c.code) << c.what << ": " << ack.status().ToString();
    // Checked by the server too, not only by the client library.
    auto direct = backend.Teach(c.request);
    ASSERT_FALSE(direct.ok()) << c.what;
    EXPECT_EQ(direct.status().code(), c.code) << c.what << ": " << direct.status().ToString();
  }
  EXPECT_EQ(store->size(), triples);
  EXPECT_EQ(store->commit_number(), commit);
  EXPECT_EQ(OpenOrDie(sg.db(), true)->size(), triples);
  EXPECT_EQ(server->get()->stats().teach_requests, 6u) << "the first six reach the server; the rest are refused locally";

  auto ack = client->Teach(Good("good-1"), 3s);
  ASSERT_TRUE(ack.ok()) << ack.status().ToString();
  EXPECT_FALSE(ack->repeated);
  EXPECT_EQ(ack->context_node, "cage:sg14000_ctx_pour_0_filled");
  EXPECT_EQ(LabelOf(*store, "cage:sg14000_ctx_pour_0_filled", "cage:sg14000_obj_0_grasp_1"), vocab::kNotSuitable);
  EXPECT_GT(store->commit_number(), commit);
  // Provenance: who, when, through what.
  const auto prov = store->StatementsAbout(kg::Term::Iri(vocab::Expand(ack->label_node)));
  bool found = false;
  for (const kg::Statement& st : prov)
    if (st.predicate == vocab::Node(vocab::kLabelValue)) {
      found = true;
      EXPECT_NE(st.provenance.source.find("dds teach by teach_test at " + ack->taught_at), std::string::npos)
          << st.provenance.source;
    }
  EXPECT_TRUE(found);
}

// A retried teach id writes once and answers the same ack; a new (task, state) combination
// creates its context; a teach id reused for another pair is refused.
TEST(Teach, RetriedTeachIdWritesOnceAndNewContextsAreCreated) {
  CAGE_SG14000_STORE(sg, "retry");
  auto store = OpenOrDie(sg.db());
  FakeBackend inner;
  TeachingBackend backend(inner, *store);
  auto server = Server::Start(backend, {.dds = Loopback(201)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = ConnectOrDie(Loopback(201));
  ASSERT_NE(client, nullptr);

  TeachRequest hot = Good("new-context-1");
  hot.state = "hot";  // SG14000-R has no pour/hot context for object 0
  hot.label = vocab::kSuitable;
  auto first = client->Teach(hot, 3s);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_TRUE(first->created_context);
  EXPECT_FALSE(first->repeated);
  const size_t triples = store->size();
  const uint64_t commit = store->commit_number();
  for (int i = 0; i < 3; ++i) {
    auto again = client->Teach(hot, 3s);
    ASSERT_TRUE(again.ok()) << again.status().ToString();
    EXPECT_TRUE(again->repeated);
    EXPECT_EQ(again->label_node, first->label_node);
    EXPECT_EQ(again->context_node, first->context_node);
    EXPECT_EQ(again->taught_at, first->taught_at);
    EXPECT_TRUE(again->created_context);
  }
  EXPECT_EQ(store->size(), triples);
  EXPECT_EQ(store->commit_number(), commit);
  EXPECT_EQ(backend.labels_taught(), 1u);
  EXPECT_EQ(LabelOf(*store, first->context_node, hot.grasp), vocab::kSuitable);
  // The context is a real one: task, state, object.
  const kg::Term ctx = kg::Term::Iri(vocab::Expand(first->context_node));
  EXPECT_EQ(store->Object(ctx, vocab::Node(vocab::kStateP))->LocalName(), "hot");
  EXPECT_EQ(store->Object(ctx, vocab::Node(vocab::kObjectP))->ToCompact(), "cage:sg14000_obj_0");

  EXPECT_EQ(first->label, vocab::kSuitable) << "the ack states the label stored";

  TeachRequest other = hot;
  other.grasp = "cage:sg14000_obj_0_grasp_2";
  auto reused = client->Teach(other, 3s);
  ASSERT_FALSE(reused.ok());
  EXPECT_EQ(reused.status().code(), StatusCode::kAlreadyExists) << reused.status().ToString();
  EXPECT_EQ(store->size(), triples);

  // The same id and pair with another label: a conflict that writes nothing (it was an ack
  // "already taught" while the store kept the first label).
  TeachRequest relabel = hot;
  relabel.label = vocab::kNotSuitable;
  auto conflict = client->Teach(relabel, 3s);
  ASSERT_FALSE(conflict.ok());
  EXPECT_EQ(conflict.status().code(), StatusCode::kAlreadyExists) << conflict.status().ToString();
  EXPECT_NE(conflict.status().message().find("already taught suitable"), std::string::npos) << conflict.status().ToString();
  EXPECT_EQ(store->commit_number(), commit);
  EXPECT_EQ(LabelOf(*store, first->context_node, hot.grasp), vocab::kSuitable);
  // A correction is a new teach id; the old id retried then says what is stored now.
  relabel.teach_id = "new-context-1-correction";
  auto corrected = client->Teach(relabel, 3s);
  ASSERT_TRUE(corrected.ok()) << corrected.status().ToString();
  EXPECT_EQ(corrected->label, vocab::kNotSuitable);
  EXPECT_EQ(corrected->label_node, first->label_node);
  auto retried = client->Teach(hot, 3s);
  ASSERT_TRUE(retried.ok()) << retried.status().ToString();
  EXPECT_TRUE(retried->repeated);
  EXPECT_EQ(retried->label, vocab::kNotSuitable);
  EXPECT_EQ(LabelOf(*store, first->context_node, hot.grasp), vocab::kNotSuitable);
}

// A server whose backend does not teach has no teach service: the client says so (unavailable)
// and its other services work; the default ServiceBackend::Teach is unimplemented.
TEST(Teach, ServerWithoutATeachingBackendOffersNoTeachService) {
  FakeBackend backend;
  EXPECT_EQ(backend.Teach(Good("x")).status().code(), StatusCode::kUnimplemented);
  auto server = Server::Start(backend, {.dds = Loopback(202)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = ConnectOrDie(Loopback(202));
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->WaitForServer(5s).ok());
  auto ack = client->Teach(Good("x"), 1500ms);
  ASSERT_FALSE(ack.ok());
  EXPECT_EQ(ack.status().code(), StatusCode::kUnavailable) << ack.status().ToString();
  EXPECT_TRUE(client->ServerAvailable());
}

// ---- cage serve ---------------------------------------------------------------------------------

// kill -9 of the server right after `cage teach` got its ack: the label is in the store.
TEST(Teach, KillNineRightAfterTheAckKeepsTheLabel) {
  CAGE_SG14000_STORE(sg, "kill9");
  Served server("--store " + sg.db() + " --domain 203", sg.path("serve.log"));
  ASSERT_TRUE(WaitForServer(203));
  const testing::ShellRun taught =
      Sh(kCage + " teach --object cage:sg14000_obj_0 --task pour --state filled --grasp cage:sg14000_obj_0_grasp_1 "
                 "--label unsuitable --by kill9 --teach-id kill9-1 --domain 203");
  server.Stop(SIGKILL);  // at once: no clean shutdown
  ASSERT_EQ(taught.code, 0) << taught.out;
  auto store = OpenOrDie(sg.db(), true);
  EXPECT_EQ(LabelOf(*store, "cage:sg14000_ctx_pour_0_filled", "cage:sg14000_obj_0_grasp_1"), vocab::kNotSuitable);
}

// Teach, then the background retraining: the next replies come from a new model (its version
// named in them, listed by `cage models`) in which the taught grasp moved towards its label.
TEST(Retrain, TeachThenRetrainMovesTheTaughtGraspTowardsItsLabel) {
  CAGE_SG14000_STORE(sg, "retrain");
  Served server("--store " + sg.db() + " --domain 204 --retrain-after 1", sg.path("serve.log"));
  ASSERT_TRUE(WaitForServer(204));
  const std::string grasp = "cage:sg14000_obj_0_grasp_1";  // neutral in SG14000-R
  const Scored before = RankGrasp(204, grasp);
  ASSERT_GE(before.p[2], 0) << "grasp not ranked";
  const testing::ShellRun taught =
      Sh(kCage + " teach --object cage:sg14000_obj_0 --task pour --state filled --grasp " + grasp +
             " --label unsuitable --teach-id retrain-1 --domain 204");
  ASSERT_EQ(taught.code, 0) << taught.out;
  Scored after;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline) {
    after = RankGrasp(204, grasp);
    if (!after.model.empty() && after.model != before.model) break;
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_NE(after.model, before.model) << "no new model within 30 s\n" << Sh("cat " + sg.path("serve.log")).out;
  EXPECT_GT(after.p[2], before.p[2] + 0.05) << "p(not suitable) " << before.p[2] << " -> " << after.p[2];
  const testing::ShellRun models = Sh(kCage + " models --store " + sg.db());
  EXPECT_EQ(models.code, 0) << models.out;
  EXPECT_NE(models.out.find("* " + after.model.substr(0, after.model.find('@'))), std::string::npos) << models.out;
  EXPECT_NE(models.out.find("retrained by cage serve --retrain"), std::string::npos) << models.out;
}

// A retrained model worse on the check slice is refused: recorded in the store (not active,
// its MAPs in the description), and the serving model keeps answering.
TEST(Retrain, AWorseModelIsRefusedAndRecorded) {
  CAGE_SG14000_STORE(sg, "refuse");
  // A learning rate that wrecks the model in a few epochs, and no tolerance.
  Served server("--store " + sg.db() + " --domain 205 --retrain-after 1 --retrain-learning-rate 0.5 "
                "--retrain-epochs 5 --retrain-tolerance 0",
                sg.path("serve.log"));
  ASSERT_TRUE(WaitForServer(205));
  const Scored before = RankGrasp(205, "cage:sg14000_obj_0_grasp_1");
  ASSERT_FALSE(before.model.empty());
  ASSERT_EQ(Sh(kCage + " teach --object cage:sg14000_obj_0 --task pour --state filled --grasp "
                       "cage:sg14000_obj_0_grasp_1 --label suitable --domain 205").code, 0);
  testing::ShellRun models;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline) {
    models = Sh(kCage + " models --store " + sg.db());
    if (models.out.find("REFUSED") != std::string::npos) break;
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_NE(models.out.find("REFUSED by cage serve --retrain"), std::string::npos)
      << models.out << Sh("cat " + sg.path("serve.log")).out;
  EXPECT_NE(models.out.find("check-slice MAP"), std::string::npos) << models.out;
  EXPECT_NE(models.out.find("* " + before.model.substr(0, before.model.find('@'))), std::string::npos)
      << "the serving version stays active\n" << models.out;
  EXPECT_EQ(RankGrasp(205, "cage:sg14000_obj_0_grasp_1").model, before.model);
  EXPECT_NE(Sh("cat " + sg.path("serve.log")).out.find("retrain REFUSED"), std::string::npos);
}

// --retrain-every: a label another process wrote into the store (`cage teach --store`, through
// "cli") is merged by the server's follower, and the next timed retraining serves a new model.
TEST(Retrain, EveryRetrainsOnLabelsAnotherProcessWrote) {
  CAGE_SG14000_STORE(sg, "every");
  Served server("--store " + sg.db() + " --domain 208 --retrain-every 1", sg.path("serve.log"));
  ASSERT_TRUE(WaitForServer(208));
  const Scored before = RankGrasp(208, "cage:sg14000_obj_0_grasp_1");
  ASSERT_FALSE(before.model.empty());
  std::this_thread::sleep_for(1500ms);
  EXPECT_EQ(RankGrasp(208, "cage:sg14000_obj_0_grasp_1").model, before.model) << "nothing changed: no retraining";
  const testing::ShellRun taught =
      Sh(kCage + " teach --store " + sg.db() + " --object cage:sg14000_obj_0 --task pour --state filled "
                 "--grasp cage:sg14000_obj_0_grasp_1 --label unsuitable --teach-id every-1");
  ASSERT_EQ(taught.code, 0) << taught.out;
  Scored after;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline) {
    after = RankGrasp(208, "cage:sg14000_obj_0_grasp_1");
    if (!after.model.empty() && after.model != before.model) break;
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_NE(after.model, before.model) << Sh("cat " + sg.path("serve.log")).out;
  EXPECT_GT(after.p[2], before.p[2]) << "p(not suitable) " << before.p[2] << " -> " << after.p[2];
  // The label's provenance names the path it came by.
  auto store = OpenOrDie(sg.db(), true);
  const auto labels = store->Subjects(vocab::Node(vocab::kSource), kg::Term::String("teach:every-1"));
  ASSERT_EQ(labels.size(), 1u);
  bool cli = false;
  for (const kg::Statement& st : store->StatementsAbout(labels.front()))
    cli |= st.provenance.source.rfind("cli by ", 0) == 0;
  EXPECT_TRUE(cli);
}

// ---- The swap under load -------------------------------------------------------------------------

// Four clients rank without pause while the served ranker is swapped between two models 20
// times (LiveRankerBackend::SetRanker, the path every swap of cage serve takes): every request
// gets its own reply, from one of the two models, and none fails.
TEST(Swap, ConcurrentRequestsDuringSwapsLoseNothing) {
  CAGE_SG14000_STORE(sg, "swap");
  auto store = OpenOrDie(sg.db(), true);
  auto set = embeddings::ExtractExamples(*store);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  std::shared_ptr<const embeddings::Ranker> rankers[2];
  for (int i = 0; i < 2; ++i) {
    embeddings::ModelOptions o;
    o.epochs = 1;
    o.seed = 7 + i;
    auto model = embeddings::WideDeepModel::Train(*set, o);
    ASSERT_TRUE(model.ok()) << model.status().ToString();
    auto r = embeddings::Ranker::FromModel(*store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)),
                                           "model-" + std::to_string(i));
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    (*r)->Warm();
    rankers[i] = std::move(*r);
  }
  LiveRankerBackend live(*store, rankers[0]);
  auto server = Server::Start(live, {.dds = Loopback(206)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  std::atomic<bool> done{false};
  std::atomic<int> ok{0}, failed{0}, foreign{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 4; ++c) {
    clients.emplace_back([&] {
      auto client = ConnectOrDie(Loopback(206));
      if (!client || !client->WaitForServer(10s).ok()) {
        ++failed;
        return;
      }
      embeddings::RankRequest r;
      r.task = "pour";
      r.state = "filled";
      r.object.id = "cage:sg14000_obj_0";
      while (!done) {
        auto reply = client->Rank(r, 3s);
        if (!reply.ok()) {
          ++failed;
          continue;
        }
        if (reply->model_version != "model-0" && reply->model_version != "model-1") ++foreign;
        if (reply->grasps.size() != 20) ++foreign;
        ++ok;
      }
      EXPECT_EQ(client->stats().foreign_replies_seen, 0u);
    });
  }
  while (ok < 20 && failed == 0) std::this_thread::sleep_for(10ms);
  for (int i = 1; i <= 20; ++i) {
    live.SetRanker(rankers[i % 2]);
    std::this_thread::sleep_for(25ms);
  }
  std::this_thread::sleep_for(100ms);
  done = true;
  for (auto& t : clients) t.join();
  EXPECT_EQ(failed, 0);
  EXPECT_EQ(foreign, 0);
  EXPECT_GT(ok, 100);
  EXPECT_EQ(server->get()->stats().rank_requests, static_cast<size_t>(ok.load()));
}

// ---- Security -----------------------------------------------------------------------------------

// Under DDS Security a robot connects and waits for the server as before (the teach service is
// not created at Connect), its Teach is permission_denied and writes nothing; an operator's
// `cage teach` is written.
TEST(TeachSecurity, ARobotMayNotTeachAnOperatorMay) {
  CAGE_SG14000_STORE(sg, "security");
  const std::string pki = sg.path("pki");
  ASSERT_EQ(Sh(kCage + " security init " + pki + " --days 2").code, 0);
  Served server("--store " + sg.db() + " --domain 207 --security " + pki + " --role server", sg.path("serve.log"));
  auto robot_security = ResolveSecurity(pki, kRobotRole);
  ASSERT_TRUE(robot_security.ok()) << robot_security.status().ToString();
  DdsOptions dds = Loopback(207);
  dds.security = *robot_security;
  auto robot = ConnectOrDie(dds);
  ASSERT_NE(robot, nullptr);
  ASSERT_TRUE(robot->WaitForServer(20s).ok()) << Sh("cat " + sg.path("serve.log")).out;
  EXPECT_TRUE(robot->ServerAvailable());
  embeddings::RankRequest r;
  r.task = "pour";
  r.state = "filled";
  r.object.id = "cage:sg14000_obj_0";
  EXPECT_TRUE(robot->Rank(r, 3s).ok());

  auto denied = robot->Teach(Good("robot-1"), 3s);
  ASSERT_FALSE(denied.ok());
  EXPECT_EQ(denied.status().code(), StatusCode::kPermissionDenied) << denied.status().ToString();
  EXPECT_EQ(robot->Teach(Good("robot-2"), 3s).status().code(), StatusCode::kPermissionDenied);
  EXPECT_TRUE(robot->Rank(r, 3s).ok()) << "the robot keeps ranking";

  const testing::ShellRun op =
      Sh(kCage + " teach --object cage:sg14000_obj_0 --task pour --state filled --grasp cage:sg14000_obj_0_grasp_2 "
                 "--label unsuitable --teach-id operator-1 --domain 207 --timeout-ms 10000 --security " + pki +
             " --role operator");
  EXPECT_EQ(op.code, 0) << op.out;
  server.Stop(SIGTERM);
  auto store = OpenOrDie(sg.db(), true);
  EXPECT_EQ(LabelOf(*store, "cage:sg14000_ctx_pour_0_filled", "cage:sg14000_obj_0_grasp_2"), vocab::kNotSuitable);
  EXPECT_EQ(LabelOf(*store, "cage:sg14000_ctx_pour_0_filled", "cage:sg14000_obj_0_grasp_1"), vocab::kNeutral)
      << "the robot's label was not written";
  EXPECT_TRUE(store->Subjects(vocab::Node(vocab::kSource), kg::Term::String("teach:robot-1")).empty());
}

}  // namespace
}  // namespace cage::api
