#include "cage/embeddings/ranker.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>
#include <thread>

#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/rank_request.h"
#include "toy_graph.h"

namespace cage::embeddings {
namespace {

using testing::BuildToyGraph;

struct Fixture {
  std::unique_ptr<kg::TripleStore> store = kg::TripleStore::InMemory();
  std::shared_ptr<const WideDeepModel> model;
  std::unique_ptr<Ranker> ranker;
  Fixture() {
    BuildToyGraph(*store, 3);
    auto set = ExtractExamples(*store);
    EXPECT_TRUE(set.ok());
    ModelOptions o;
    o.epochs = 100;
    o.batch_size = 16;
    o.learning_rate = 3e-3;
    auto m = WideDeepModel::Train(*set, o);
    EXPECT_TRUE(m.ok()) << m.status().ToString();
    model = std::shared_ptr<const WideDeepModel>(std::move(m).value());
    auto r = Ranker::FromModel(*store, model);
    EXPECT_TRUE(r.ok());
    ranker = std::move(r).value();
  }
};

Fixture& Shared() {
  static Fixture f;
  return f;
}

RankRequest MugPourRequest() {
  RankRequest r;
  r.task = "pour";
  r.state = "hot";
  r.object.object_class = "mug";
  r.object.material = "ceramic";
  r.object.parts = {{"body", "contain", ""}, {"handle", "handle", ""}};
  r.grasps = {{.id = "on_body", .part_id = "body", .descriptor = {0, 0, 0}},
              {.id = "on_handle", .part_id = "handle", .descriptor = {1, 0, 0}},
              {.id = "unknown_part", .descriptor = {0.5f, 0, 0}}};
  return r;
}

TEST(Ranker, RanksTheSuitableGraspFirst) {
  RankRequest r = MugPourRequest();
  auto reply = Shared().ranker->Rank(r);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  ASSERT_EQ(reply->grasps.size(), 3u);
  EXPECT_EQ(reply->grasps[0].id, "on_handle");
  EXPECT_FALSE(reply->rejected);
  for (size_t i = 0; i < reply->grasps.size(); ++i) {
    const RankedGrasp& g = reply->grasps[i];
    EXPECT_EQ(g.rank, static_cast<int>(i) + 1);
    EXPECT_NEAR(g.p_suitable + g.p_neutral + g.p_not_suitable, 1.0, 1e-5);
    if (i) EXPECT_GE(reply->grasps[i - 1].p_suitable, g.p_suitable);
    EXPECT_TRUE(g.trace.steps.empty());  // explain not asked
  }
  r.top_k = 1;
  reply = Shared().ranker->Rank(r);
  ASSERT_TRUE(reply.ok());
  EXPECT_EQ(reply->grasps.size(), 1u);
}

TEST(Ranker, RejectsWhenEveryGraspIsBelowTheThreshold) {
  RankRequest r = MugPourRequest();
  r.task = "cut";  // nothing on a mug suits cutting
  r.state = "empty";
  r.grasps.pop_back();
  r.reject_threshold = 0.999;
  r.explain = true;
  auto reply = Shared().ranker->Rank(r);
  ASSERT_TRUE(reply.ok());
  EXPECT_TRUE(reply->rejected);
  // The reject rule holds for the whole context: said once, in the shared steps.
  bool reject_step = false;
  for (const TraceStep& s : reply->context_steps) reject_step |= s.kind == "reject";
  EXPECT_TRUE(reject_step);
  ASSERT_FALSE(reply->grasps[0].trace.steps.empty());
  for (const TraceStep& s : reply->grasps[0].trace.steps) EXPECT_NE(s.kind, "reject");
  auto full = Shared().ranker->Explain(r, reply->grasps[0].id);
  ASSERT_TRUE(full.ok());
  EXPECT_EQ(full->trace.steps.back().kind, "reject") << "Explain's full trace includes it";
  r.reject_threshold = 0.0;
  reply = Shared().ranker->Rank(r);
  ASSERT_TRUE(reply.ok());
  EXPECT_FALSE(reply->rejected);
}

// What the model never saw is named in every reply, traced or not, and a rejection is withheld
// when it would rest on unfamiliarity alone.
TEST(Ranker, UnfamiliarValuesAreNamedAndNeverRejectAlone) {
  kg::Batch b;  // a class the graph knows but the model was not trained on
  b.Add(kg::vocab::Node("teapot"), kg::vocab::Type(), kg::vocab::Node("ObjectClass"));
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 1);
  ASSERT_TRUE(store->Apply(b).ok());
  auto ranker = Ranker::FromModel(*store, Shared().model);
  ASSERT_TRUE(ranker.ok());
  auto unfamiliar = [](const RankReply& reply) {
    std::vector<std::string> out;
    for (const TraceStep& s : reply.context_steps)
      if (s.kind == "unfamiliar") out.push_back(std::string(s.subject) + "=" + std::string(s.object));
    return out;
  };

  RankRequest familiar = MugPourRequest();
  auto reply = (*ranker)->Rank(familiar);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  EXPECT_TRUE(unfamiliar(*reply).empty()) << "a familiar context says nothing";

  RankRequest r = MugPourRequest();
  r.object.object_class = "teapot";
  reply = (*ranker)->Rank(r);  // not traced: the steps are there all the same
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  EXPECT_EQ(unfamiliar(*reply), std::vector<std::string>{"class=teapot"});
  ASSERT_NE(reply->text, nullptr) << "the steps' text is owned by the reply";

  // Every grasp below the threshold: a familiar context is rejected, an unfamiliar one is not.
  familiar.reject_threshold = 0.999999;
  reply = (*ranker)->Rank(familiar);
  ASSERT_TRUE(reply.ok());
  EXPECT_TRUE(reply->rejected);
  r.reject_threshold = 0.999999;
  r.explain = true;
  reply = (*ranker)->Rank(r);
  ASSERT_TRUE(reply.ok());
  EXPECT_FALSE(reply->rejected) << "rejected on unfamiliarity alone";
  bool withheld = false;
  for (const TraceStep& s : reply->context_steps)
    withheld |= s.kind == "reject" && s.text.find("not rejected on unfamiliarity alone") != std::string_view::npos;
  EXPECT_TRUE(withheld);
}

// "subject predicate object" of a fact step.
std::string FactText(const TraceStep& s) {
  return std::string(s.subject) + " " + std::string(s.predicate) + " " + std::string(s.object);
}

TEST(Ranker, TracesAreCompleteAndConsistentWithScores) {
  RankRequest r = MugPourRequest();
  r.explain = true;
  auto reply = Shared().ranker->Rank(r);
  ASSERT_TRUE(reply.ok());
  // The context's facts (task, object, parts) are said once for all grasps.
  std::set<std::string> context_facts;
  for (const TraceStep& s : reply->context_steps) {
    EXPECT_EQ(s.kind, "fact");
    context_facts.insert(FactText(s));
  }
  EXPECT_TRUE(context_facts.count("<request> cage:task cage:pour")) << reply->context_steps.size();
  ASSERT_EQ(reply->grasps.size(), 3u) << "every grasp of the request is ranked and traced";
  size_t unknown_part_checked = 0;
  for (const RankedGrasp& g : reply->grasps) {
    std::set<std::string> kinds;
    for (const TraceStep& s : g.trace.steps) {
      kinds.emplace(s.kind);
      if (s.kind == "fact") {
        EXPECT_FALSE(context_facts.count(FactText(s))) << g.id << ": " << s.subject;
        EXPECT_EQ(s.predicate, "cage:onPart") << g.id << ": only the grasp's own fact";
      }
    }
    for (const char* k : {"wide", "deep", "part", "precedent"}) EXPECT_TRUE(kinds.count(k)) << g.id << ": " << k;
    EXPECT_EQ(kinds.count("fact"), g.id == "unknown_part" ? 0u : 1u) << g.id;
    EXPECT_LE(g.trace.steps.size(), RequestLimits::kMaxTraceSteps);
    EXPECT_FALSE(g.trace.summary.empty());
    EXPECT_NE(g.trace.summary.find("for pour"), std::string::npos) << g.trace.summary;
    EXPECT_NE(g.trace.summary.find("most similar labelled grasps suitable"), std::string::npos) << g.trace.summary;
    // A part step's reported effect is what removing the part from the request really does
    // (checked for the grasp that references no part, so either part can be removed).
    if (g.id != "unknown_part") continue;
    ++unknown_part_checked;
    int checked = 0;
    for (const TraceStep& s : g.trace.steps) {
      if (s.kind != "part") continue;
      RankRequest without = r;
      without.explain = false;
      without.grasps = {r.grasps[2]};
      auto& parts = without.object.parts;
      parts.erase(std::remove_if(parts.begin(), parts.end(), [&](const PartSpec& p) { return p.id == s.subject; }),
                  parts.end());
      ASSERT_EQ(parts.size(), 1u);
      auto w = Shared().ranker->Rank(without);
      ASSERT_TRUE(w.ok()) << w.status().ToString();
      EXPECT_NEAR(g.p_suitable - w->grasps[0].p_suitable, s.weight, 1e-6) << s.subject;
      ++checked;
    }
    EXPECT_EQ(checked, 2);
  }
  EXPECT_EQ(unknown_part_checked, 1u) << "the grasp that references no part is in the reply";
  const std::string_view top = reply->grasps[0].trace.summary;
  EXPECT_EQ(top.rfind("handle", 0), 0u) << top;  // starts with the grasp's part
}

TEST(Ranker, ExplainOneGraspMatchesRank) {
  RankRequest r = MugPourRequest();
  r.explain = true;
  auto reply = Shared().ranker->Rank(r);
  ASSERT_TRUE(reply.ok());
  auto one = Shared().ranker->Explain(r, "on_body");
  ASSERT_TRUE(one.ok()) << one.status().ToString();
  size_t matched = 0;
  for (const RankedGrasp& g : reply->grasps) {
    if (g.id != "on_body") continue;
    ++matched;
    EXPECT_EQ(one->rank, g.rank);
    EXPECT_EQ(one->p_suitable, g.p_suitable);
    EXPECT_EQ(one->trace.summary, g.trace.summary);
    // The full trace: the shared context facts, then the grasp's own steps (more wide terms,
    // precedents one by one).
    auto has = [&](const TraceStep& want) {
      return std::any_of(one->trace.steps.begin(), one->trace.steps.end(), [&](const TraceStep& s) {
        return s.kind == want.kind && s.subject == want.subject && s.predicate == want.predicate &&
               s.object == want.object;
      });
    };
    ASSERT_FALSE(reply->context_steps.empty());
    ASSERT_FALSE(g.trace.steps.empty());
    for (const TraceStep& s : reply->context_steps) EXPECT_TRUE(has(s)) << s.subject << " " << s.predicate;
    for (const TraceStep& s : g.trace.steps)
      // A rank reply's grasps after the first carry their contrast with the first; an Explain
      // without --versus has none.
      if (s.kind != "precedent" && s.kind != "contrast") EXPECT_TRUE(has(s)) << s.kind << " " << s.subject;
    EXPECT_GT(one->trace.steps.size(), g.trace.steps.size());
  }
  EXPECT_EQ(matched, 1u) << "on_body is ranked in the reply, so its explanation is compared";
  EXPECT_EQ(Shared().ranker->Explain(r, "nope").status().code(), StatusCode::kNotFound);
}

TEST(Ranker, StoredObjectAndStoredGrasps) {
  RankRequest r;
  r.task = "cut";
  r.object.id = "cage:knife_1";
  r.grasps = {{.id = "knife_1_grasp_0"}, {.id = "knife_1_grasp_3"}};  // blade, handle
  r.explain = true;
  auto reply = Shared().ranker->Rank(r);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  EXPECT_EQ(reply->grasps[0].id, "knife_1_grasp_3");
  bool on_part = false;
  for (const TraceStep& s : reply->grasps[0].trace.steps) {
    on_part |= s.kind == "fact" && s.predicate == "cage:onPart";
    if (s.kind == "fact") EXPECT_NE(s.subject, "cage:knife_1") << "the object's facts are shared, not per grasp";
  }
  EXPECT_TRUE(on_part);
  bool object_fact = false;
  for (const TraceStep& s : reply->context_steps) object_fact |= s.kind == "fact" && s.subject == "cage:knife_1";
  EXPECT_TRUE(object_fact);
}

// Issue 12: a request naming a stored object and no grasps ranks the object's stored grasps,
// exactly as the same request with those grasps written out inline (other ids, the stored part,
// descriptor and pose given explicitly), and every ranked grasp carries its pose.
TEST(Ranker, StoredGraspsRankAsTheSameGraspsInline) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 3);
  // Poses for two of knife_1's six grasps, one with a named frame; the others have none.
  kg::Batch poses;
  poses.Add(kg::vocab::Node("knife_1_grasp_1"), kg::vocab::Node("pose"), kg::Term::FloatVector({0.1f, -0.02f, 0.3f, 0, 1, 0, 0}));
  poses.Add(kg::vocab::Node("knife_1_grasp_4"), kg::vocab::Node("pose"), kg::Term::FloatVector({0.5f, 0.25f, 0, 0.5f, 0.5f, 0.5f, 0.5f}));
  poses.Add(kg::vocab::Node("knife_1_grasp_4"), kg::vocab::Node("poseFrame"), kg::Term::String("world"));
  ASSERT_TRUE(store->Apply(poses).ok());
  auto ranker = Ranker::FromModel(*store, Shared().model, "feedc0de00000000@2026-12-15T00:00:00.000Z");
  ASSERT_TRUE(ranker.ok());

  RankRequest stored;
  stored.task = "handover";
  stored.object.id = "cage:knife_1";
  stored.explain = true;
  auto from_store = (*ranker)->Rank(stored);
  ASSERT_TRUE(from_store.ok()) << from_store.status().ToString();
  ASSERT_EQ(from_store->grasps.size(), 6u);
  EXPECT_EQ(from_store->model_version, "feedc0de00000000@2026-12-15T00:00:00.000Z");

  auto candidates = StoredGraspCandidates(*store, "knife_1");
  ASSERT_TRUE(candidates.ok());
  RankRequest inline_request = stored;
  std::map<std::string, std::string> stored_part;  // grasp node (compact) -> its cage:onPart
  for (size_t i = 0; i < candidates->size(); ++i) {
    GraspCandidate c = (*candidates)[i];
    const kg::Term node = kg::vocab::Node("knife_1_grasp_" + std::to_string(i));
    EXPECT_EQ(c.id, node.ToCompact()) << "graspIndex order";
    c.id = "inline_" + std::to_string(i);
    c.part_id = store->Object(node, kg::vocab::Node("onPart"))->ToCompact();
    stored_part[c.id] = c.part_id;
    c.descriptor = store->Object(node, kg::vocab::Node("descriptor"))->vector();
    if (!c.has_pose) c.has_pose = true;  // inline candidates always have the pose they give
    inline_request.grasps.push_back(c);
  }
  auto from_request = (*ranker)->Rank(inline_request);
  ASSERT_TRUE(from_request.ok()) << from_request.status().ToString();
  ASSERT_EQ(from_request->grasps.size(), from_store->grasps.size());
  EXPECT_EQ(from_request->rejected, from_store->rejected);
  for (size_t i = 0; i < from_store->grasps.size(); ++i) {
    const RankedGrasp& a = from_store->grasps[i];
    const RankedGrasp& b = from_request->grasps[i];
    EXPECT_EQ(b.id, "inline_" + a.id.substr(a.id.rfind('_') + 1)) << "same order at rank " << i + 1;
    EXPECT_EQ(a.p_suitable, b.p_suitable);
    EXPECT_EQ(a.p_neutral, b.p_neutral);
    EXPECT_EQ(a.p_not_suitable, b.p_not_suitable);
    EXPECT_EQ(a.part, stored_part.at(b.id)) << "a stored grasp's reply names its cage:onPart";
    EXPECT_EQ(b.part, stored_part.at(b.id)) << "an inline grasp's reply names its part id";
    EXPECT_FALSE(a.trace.steps.empty());
    EXPECT_FALSE(b.trace.steps.empty());
    if (a.id == "cage:knife_1_grasp_1") {
      EXPECT_TRUE(a.has_pose);
      EXPECT_EQ(a.frame, "object") << "a pose without cage:poseFrame is in the object frame";
      EXPECT_DOUBLE_EQ(a.position[1], -0.02);
      EXPECT_DOUBLE_EQ(a.orientation[1], 1.0);
    } else if (a.id == "cage:knife_1_grasp_4") {
      EXPECT_TRUE(a.has_pose);
      EXPECT_EQ(a.frame, "world");
      EXPECT_DOUBLE_EQ(a.position[1], 0.25);
      EXPECT_DOUBLE_EQ(a.orientation[3], 0.5);
      EXPECT_EQ(b.frame, "world");
    } else {
      EXPECT_FALSE(a.has_pose) << a.id << " has no stored pose";
    }
  }
  // Explain names a stored grasp by its node, compact or local.
  auto one = (*ranker)->Explain(stored, "knife_1_grasp_4");
  ASSERT_TRUE(one.ok()) << one.status().ToString();
  EXPECT_EQ(one->id, "cage:knife_1_grasp_4");
  EXPECT_EQ(one->frame, "world");
  // An object without stored grasps, or not in the graph: kNotFound saying so.
  stored.object.id = "cage:knife";
  auto none = (*ranker)->Rank(stored);
  EXPECT_EQ(none.status().code(), StatusCode::kNotFound);
  EXPECT_NE(none.status().message().find("no stored grasps"), std::string::npos) << none.status().message();
  stored.object.id = "cage:no_such_knife";
  EXPECT_EQ((*ranker)->Rank(stored).status().code(), StatusCode::kNotFound);
}

// A stored object's walk is kept between requests (per object, task and state) while the store
// does not change: a repeated request, and the same request from several threads at once, get
// the first reply bit for bit; after a commit that moves a grasp to another part the reply is
// a fresh ranker's on the changed store, not the kept one.
TEST(Ranker, StoredGraspWalkIsKeptUntilTheStoreChanges) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 3);
  auto ranker = Ranker::FromModel(*store, Shared().model);
  ASSERT_TRUE(ranker.ok());
  RankRequest stored;
  stored.task = "handover";
  stored.object.id = "cage:knife_1";
  stored.explain = true;
  auto first = (*ranker)->Rank(stored);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  const std::string first_json = RankReplyToJson(*first);
  auto again = (*ranker)->Rank(stored);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(RankReplyToJson(*again), first_json);
  // Another state of the same object is another walk; the first is still served as it was.
  RankRequest hot = stored;
  hot.state = "hot";
  ASSERT_TRUE((*ranker)->Rank(hot).ok());
  auto after_other = (*ranker)->Rank(stored);
  ASSERT_TRUE(after_other.ok());
  EXPECT_EQ(RankReplyToJson(*after_other), first_json);
  {
    std::vector<std::string> replies(4 * 20);
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t)
      threads.emplace_back([&, t] {
        for (int i = 0; i < 20; ++i) {
          auto r = (*ranker)->Rank(stored);
          replies[static_cast<size_t>(t * 20 + i)] = r.ok() ? RankReplyToJson(*r) : r.status().ToString();
        }
      });
    for (auto& th : threads) th.join();
    for (const std::string& r : replies) EXPECT_EQ(r, first_json);
  }

  auto p_suitable = [](const RankReply& reply, const std::string& id) {
    for (const RankedGrasp& g : reply.grasps)
      if (g.id == id) return g.p_suitable;
    return -1.0;
  };
  const double blade_before = p_suitable(*first, "cage:knife_1_grasp_0");
  ASSERT_GE(blade_before, 0.0);
  kg::Batch to_handle;
  to_handle.Remove(kg::vocab::Node("knife_1_grasp_0"), kg::vocab::Node("onPart"), kg::vocab::Node("knife_1_blade"));
  to_handle.Add(kg::vocab::Node("knife_1_grasp_0"), kg::vocab::Node("onPart"), kg::vocab::Node("knife_1_handle"));
  ASSERT_TRUE(store->Apply(to_handle).ok());
  stored.explain = false;  // the precedents (walked once per ranker) are the old graph's
  auto moved = (*ranker)->Rank(stored);
  ASSERT_TRUE(moved.ok()) << moved.status().ToString();
  auto fresh = Ranker::FromModel(*store, Shared().model);
  ASSERT_TRUE(fresh.ok());
  auto expected = (*fresh)->Rank(stored);
  ASSERT_TRUE(expected.ok());
  EXPECT_EQ(RankReplyToJson(*moved), RankReplyToJson(*expected));
  // Handover: the blade suits, the handle does not, so the moved grasp lost.
  EXPECT_LT(p_suitable(*moved, "cage:knife_1_grasp_0"), blade_before);
}

TEST(Ranker, UnknownVocabularyIsNotFoundButGraphTermsOutsideTheModelAreOov) {
  RankRequest r = MugPourRequest();
  r.task = "juggle";
  EXPECT_EQ(Shared().ranker->Rank(r).status().code(), StatusCode::kNotFound);
  r = MugPourRequest();
  r.object.parts[0].affordance = "levitate";
  EXPECT_EQ(Shared().ranker->Rank(r).status().code(), StatusCode::kNotFound);
  r = MugPourRequest();
  r.object.id = "cage:no_such_mug";
  EXPECT_EQ(Shared().ranker->Rank(r).status().code(), StatusCode::kNotFound);
  r = MugPourRequest();
  r.grasps[0].descriptor = {1, 2};  // wrong size
  EXPECT_EQ(Shared().ranker->Rank(r).status().code(), StatusCode::kInvalidArgument);
  r = MugPourRequest();
  r.grasps.clear();
  EXPECT_EQ(Shared().ranker->Rank(r).status().code(), StatusCode::kInvalidArgument);

  // A state the graph knows (a node) but the model was not trained on: OOV, flagged.
  kg::Batch b;
  b.Add(kg::vocab::Node("ctx_new"), kg::vocab::Node("state"), kg::vocab::Node("frozen"));
  b.Add(kg::vocab::Node("ctx_new"), kg::vocab::Node("task"), kg::vocab::Node("pour"));
  b.Add(kg::vocab::Node("ctx_new"), kg::vocab::Node("object"), kg::vocab::Node("mug_1"));
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 1);
  ASSERT_TRUE(store->Apply(b).ok());
  auto ranker = Ranker::FromModel(*store, Shared().model);
  ASSERT_TRUE(ranker.ok());
  r = MugPourRequest();
  r.state = "frozen";
  r.explain = true;
  auto reply = (*ranker)->Rank(r);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  bool flagged = false;
  for (const TraceStep& s : reply->grasps[0].trace.steps) flagged |= s.kind == "oov" && s.object == "state=frozen";
  EXPECT_TRUE(flagged);
  EXPECT_NE(reply->grasps[0].trace.summary.find("OOV"), std::string::npos);
}

// Every number and string of two replies.
void ExpectSameReply(const RankReply& a, const RankReply& b) {
  EXPECT_EQ(a.rejected, b.rejected);
  auto same_steps = [](const std::vector<TraceStep>& x, const std::vector<TraceStep>& y) {
    ASSERT_EQ(x.size(), y.size());
    for (size_t i = 0; i < x.size(); ++i) {
      EXPECT_EQ(x[i].kind, y[i].kind) << i;
      EXPECT_EQ(x[i].subject, y[i].subject) << i;
      EXPECT_EQ(x[i].predicate, y[i].predicate) << i;
      EXPECT_EQ(x[i].object, y[i].object) << i;
      EXPECT_EQ(x[i].weight, y[i].weight) << i;
      EXPECT_EQ(x[i].text, y[i].text) << i;
    }
  };
  same_steps(a.context_steps, b.context_steps);
  ASSERT_EQ(a.grasps.size(), b.grasps.size());
  for (size_t i = 0; i < a.grasps.size(); ++i) {
    EXPECT_EQ(a.grasps[i].id, b.grasps[i].id);
    EXPECT_EQ(a.grasps[i].p_suitable, b.grasps[i].p_suitable);
    EXPECT_EQ(a.grasps[i].p_neutral, b.grasps[i].p_neutral);
    EXPECT_EQ(a.grasps[i].p_not_suitable, b.grasps[i].p_not_suitable);
    EXPECT_EQ(a.grasps[i].trace.summary, b.grasps[i].trace.summary);
    same_steps(a.grasps[i].trace.steps, b.grasps[i].trace.steps);
  }
}

// Rank keeps its working memory per thread (the request's rows, the explanations' breakdowns
// and batch, the trace writer's tables): a reply after other requests on the same thread is
// the reply a fresh thread gives.
TEST(Ranker, AReplyAfterOtherRequestsOnTheThreadIsTheFreshThreadsReply) {
  const Ranker& ranker = *Shared().ranker;
  RankRequest stored;
  stored.task = "cut";
  stored.object.id = "cage:knife_1";
  stored.grasps = {{.id = "knife_1_grasp_0"}, {.id = "knife_1_grasp_3"}, {.id = "other", .descriptor = {1, 0, 0}}};
  stored.explain = true;
  RankRequest mug = MugPourRequest();
  mug.explain = true;
  RankRequest untraced = MugPourRequest();
  untraced.grasps.pop_back();
  for (const RankRequest* last : {&mug, &stored}) {
    StatusOr<RankReply> fresh = InternalError("not run");
    std::thread([&] { fresh = ranker.Rank(*last); }).join();
    ASSERT_TRUE(fresh.ok()) << fresh.status().ToString();
    std::thread([&] {
      for (const RankRequest* before : {&stored, &mug, &untraced}) ASSERT_TRUE(ranker.Rank(*before).ok());
      auto again = ranker.Rank(*last);
      ASSERT_TRUE(again.ok());
      ExpectSameReply(*again, *fresh);
    }).join();
  }
}

// Alike grasps (the same part, no descriptor) share one trace but for their own steps (their
// facts, their missing descriptor), which are written for each of them (rank --explain's
// SharedTrace); a fresh ranker of the same model, which
// keeps nothing of the requests before (attribution paths, precedents, sentences), gives the
// same reply.
TEST(Ranker, AlikeGraspsShareATraceButForTheirOwnSteps) {
  const Ranker& ranker = *Shared().ranker;
  RankRequest r = MugPourRequest();
  r.explain = true;
  r.grasps.clear();
  for (int i = 0; i < 12; ++i) r.grasps.push_back({.id = "g" + std::to_string(i), .part_id = i % 2 ? "handle" : "body"});
  RankRequest other = MugPourRequest();
  other.explain = true;
  ASSERT_TRUE(ranker.Rank(other).ok());
  ASSERT_TRUE(ranker.Rank(r).ok());
  auto again = ranker.Rank(r);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  auto fresh_ranker = Ranker::FromModel(*Shared().store, ranker.shared_model());
  ASSERT_TRUE(fresh_ranker.ok());
  StatusOr<RankReply> fresh = InternalError("not run");
  std::thread([&] { fresh = (*fresh_ranker)->Rank(r); }).join();
  ASSERT_TRUE(fresh.ok()) << fresh.status().ToString();
  ExpectSameReply(*again, *fresh);
  for (const RankedGrasp& g : again->grasps) {
    size_t own = 0;
    for (const TraceStep& step : g.trace.steps) {
      if (step.kind == "fact" && step.subject == "<" + g.id + ">") ++own;
      if (step.kind == "contrast") continue;  // against the first grasp, which they name
      for (const RankedGrasp& h : again->grasps)  // no other step names another grasp
        if (h.id != g.id) EXPECT_TRUE(step.subject != h.id && step.subject != "<" + h.id + ">") << g.id << ": " << step.text;
    }
    EXPECT_EQ(own, 1u) << g.id;
  }
}

TEST(Ranker, FromModelFileReportsBadFiles) {
  auto store = kg::TripleStore::InMemory();
  auto r = Ranker::FromModelFile(*store, "/nonexistent/model.cage");
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Ranker::FromModel(*store, nullptr).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace cage::embeddings
