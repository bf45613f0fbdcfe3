// One rule from text to node (kg::vocab::NodeFromText): the same text names the same node in
// `cage graph show`, in a rank request's object and grasp ids, and in teach. Every spelling of a
// cage: node ("mug_1", "cage:mug_1", "<full iri>", the full IRI) and a node of another scheme
// ("ex:mug", which `cage graph` used to read as cage:ex:mug while requests read it as ex:mug).
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "../embeddings/toy_graph.h"
#include "cage/api/teach.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/rank_request.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "shell.h"

namespace cage {
namespace {

namespace fs = std::filesystem;
namespace vocab = kg::vocab;
using embeddings::testing::N;

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";

class NodeText : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("cage_node_text_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    db_ = (dir_ / "toy.db").string();
    auto store = kg::TripleStore::Open({.path = db_});
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    embeddings::testing::BuildToyGraph(*store_, 2);
    // An object of another scheme, written as it is: ex:mug (no prefix CAGE knows).
    kg::Batch b;
    const kg::Provenance src{kg::Origin::kAsserted, "node_text_test"};
    const kg::Term ex_mug = kg::Term::Iri("ex:mug"), ex_grasp = kg::Term::Iri("ex:mug_grasp_0");
    b.Add(ex_mug, N(std::string(vocab::kInstanceOf)), N("mug"), src);
    b.Add(ex_mug, N(std::string(vocab::kMaterialP)), N("ceramic"), src);
    b.Add(ex_mug, N(std::string(vocab::kHasPart)), N("ex_mug_handle"), src);
    b.Add(N("ex_mug_handle"), N(std::string(vocab::kAffordanceP)), N("handle"), src);
    b.Add(ex_grasp, N(std::string(vocab::kGraspOf)), ex_mug, src);
    b.Add(ex_grasp, N(std::string(vocab::kGraspIndex)), kg::Term::Integer(0), src);
    b.Add(ex_grasp, N(std::string(vocab::kOnPart)), N("ex_mug_handle"), src);
    ASSERT_TRUE(store_->Apply(b).ok());
    auto set = embeddings::ExtractExamples(*store_);
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    embeddings::ModelOptions o;
    o.epochs = 3;
    auto model = embeddings::WideDeepModel::Train(*set, o);
    ASSERT_TRUE(model.ok()) << model.status().ToString();
    auto ranker = embeddings::Ranker::FromModel(*store_, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)));
    ASSERT_TRUE(ranker.ok()) << ranker.status().ToString();
    ranker_ = std::move(*ranker);
  }
  void TearDown() override {
    ranker_.reset();
    store_.reset();
    fs::remove_all(dir_);
  }

  // The first line `cage graph show` prints: the node it resolved, compact, with its classes.
  std::string Shown(const std::string& text) {
    const api::testing::ShellRun run = api::testing::RunShell(kCage + " graph show '" + text + "' --store " + db_ + " --depth 0");
    EXPECT_EQ(run.code, 0) << text << ": " << run.out;
    return run.out.substr(0, run.out.find_first_of(" \n"));
  }
  // The grasp ids a rank request for `object` (stored, task pour, hot) ranks, with its stored
  // grasp given as `grasp`.
  StatusOr<embeddings::RankReply> Rank(const std::string& object, const std::string& grasp) {
    embeddings::RankRequest r;
    r.task = "pour";
    r.state = "hot";
    r.object.id = object;
    r.grasps = {{.id = grasp}};
    r.explain = true;
    return ranker_->Rank(r);
  }
  StatusOr<api::TeachAck> Teach(const std::string& object, const std::string& grasp, const std::string& id) {
    return api::ApplyTeach(*store_, {.teach_id = id, .object = object, .task = "pour", .state = "hot", .grasp = grasp,
                                     .label = vocab::kSuitable, .by = "node_text_test"},
                           "test");
  }

  fs::path dir_;
  std::string db_;
  std::unique_ptr<kg::TripleStore> store_;
  std::unique_ptr<embeddings::Ranker> ranker_;
};

TEST(Vocabulary, NodeFromTextIsOneRuleForEverySpelling) {
  const std::string mug = std::string(vocab::kNamespace) + "mug";
  for (const char* text : {"mug", "cage:mug", "<https://w3id.org/cage/ns#mug>", "https://w3id.org/cage/ns#mug"})
    EXPECT_EQ(vocab::IriFromText(text), mug) << text;
  EXPECT_EQ(vocab::IriFromText("ex:mug"), "ex:mug");
  EXPECT_EQ(vocab::IriFromText("<ex:mug>"), "ex:mug");
  EXPECT_EQ(vocab::IriFromText("rdf:type"), vocab::kRdfType);
  EXPECT_EQ(vocab::IriFromText("urn:x:y"), "urn:x:y");
  EXPECT_EQ(vocab::NodeFromText("mug_1"), vocab::Node("mug_1"));
  EXPECT_EQ(embeddings::ObjectNodeOf("ex:mug"), vocab::NodeFromText("ex:mug")) << "requests use the same rule";
}

TEST_F(NodeText, EverySpellingOfACageNodeNamesItInGraphShowRankAndTeach) {
  const std::vector<std::string> objects = {"mug_1", "cage:mug_1", "<https://w3id.org/cage/ns#mug_1>",
                                            "https://w3id.org/cage/ns#mug_1"};
  const std::vector<std::string> grasps = {"mug_1_grasp_2", "cage:mug_1_grasp_2", "<https://w3id.org/cage/ns#mug_1_grasp_2>",
                                           "https://w3id.org/cage/ns#mug_1_grasp_2"};
  auto first = Rank(objects[0], grasps[0]);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  ASSERT_EQ(first->grasps.size(), 1u);
  for (size_t i = 0; i < objects.size(); ++i) {
    EXPECT_EQ(Shown(objects[i]), "cage:mug_1") << objects[i];
    EXPECT_EQ(Shown(grasps[i]), "cage:mug_1_grasp_2") << grasps[i];
    auto reply = Rank(objects[i], grasps[i]);
    ASSERT_TRUE(reply.ok()) << objects[i] << ": " << reply.status().ToString();
    ASSERT_EQ(reply->grasps.size(), 1u);
    // The same stored object and grasp (its part from the graph): the same scores.
    EXPECT_EQ(reply->grasps[0].p_suitable, first->grasps[0].p_suitable) << objects[i] << " / " << grasps[i];
    auto ack = Teach(objects[i], grasps[i], "spelling-" + std::to_string(i));
    ASSERT_TRUE(ack.ok()) << objects[i] << ": " << ack.status().ToString();
  }
}

TEST_F(NodeText, ANodeOfAnotherSchemeIsNamedAsWrittenEverywhere) {
  EXPECT_EQ(Shown("ex:mug"), kg::Term::Iri("ex:mug").ToCompact());
  EXPECT_EQ(Shown("<ex:mug>"), kg::Term::Iri("ex:mug").ToCompact());
  auto reply = Rank("ex:mug", "ex:mug_grasp_0");
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  ASSERT_EQ(reply->grasps.size(), 1u);
  bool on_its_handle = false;  // the stored grasp's part came from the graph
  for (const embeddings::TraceStep& s : reply->grasps[0].trace.steps)
    on_its_handle |= s.kind == "fact" && s.predicate == "cage:onPart" && s.object == "cage:ex_mug_handle";
  EXPECT_TRUE(on_its_handle) << "ex:mug_grasp_0 was not resolved to the stored grasp";
  auto ack = Teach("ex:mug", "ex:mug_grasp_0", "other-scheme");
  ASSERT_TRUE(ack.ok()) << ack.status().ToString();
  // And the text that names no node is unknown to all three alike.
  const api::testing::ShellRun show = api::testing::RunShell(kCage + " graph show ex:nothing --store " + db_);
  EXPECT_EQ(show.code, 1) << show.out;
  EXPECT_EQ(Rank("ex:nothing", "g").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Teach("ex:nothing", "ex:mug_grasp_0", "nothing").status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace cage
