// Seeded mutation tests of every parser that reads outside input: graph queries, RDF documents,
// rank requests (JSON, then ranked and explained), model files and SG14000 CSV folders.
//
// The brief's rule is that bad input gets a clear, typed error, changes nothing, and never
// crashes. Each test starts from valid inputs, feeds a few thousand seeded mutants through the
// real entry points and checks, for every mutant:
//  - an error carries a non-OK code and a message;
//  - a rejected import leaves the store exactly as it was;
//  - whatever is accepted behaves: its results are well-formed (for example, ranked
//    probabilities are finite and sum to 1).
// A failure names the iteration; the same seed replays it. Under AddressSanitizer
// (-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined) these tests also catch silent memory errors.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "../datasets/sg14000_fixture.h"
#include "../embeddings/model_file_util.h"
#include "../embeddings/toy_graph.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/rank_request.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/query.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/triple_store.h"
#include "mutator.h"

namespace cage {
namespace {

using testing::Mutator;
using testing::Outcomes;
using testing::ReadAll;
using testing::WriteAll;

// Every triple of a store as N-Triples text: equal strings mean equal graphs.
std::string Snapshot(const kg::TripleStore& store) {
  auto text = kg::ExportRdfString(store, kg::RdfFormat::kNTriples);
  EXPECT_TRUE(text.ok());
  return text.ok() ? *text : std::string();
}

struct ToyRanker {
  std::unique_ptr<kg::TripleStore> store = kg::TripleStore::InMemory();
  std::shared_ptr<const embeddings::WideDeepModel> model;
  std::unique_ptr<embeddings::Ranker> ranker;
  ToyRanker() {
    embeddings::testing::BuildToyGraph(*store, 2);
    auto set = embeddings::ExtractExamples(*store);
    EXPECT_TRUE(set.ok());
    embeddings::ModelOptions o;
    o.epochs = 5;
    o.batch_size = 16;
    auto m = embeddings::WideDeepModel::Train(*set, o);
    EXPECT_TRUE(m.ok()) << m.status().ToString();
    model = std::shared_ptr<const embeddings::WideDeepModel>(std::move(m).value());
    auto r = embeddings::Ranker::FromModel(*store, model);
    EXPECT_TRUE(r.ok());
    ranker = std::move(r).value();
  }
};

ToyRanker& Toy() {
  static ToyRanker toy;
  return toy;
}

TEST(Fuzz, GraphQueriesParseAndRunOrFailWithAColumn) {
  auto& store = *Toy().store;
  const std::vector<std::string> seeds = {
      "?o cage:hasPart ?p . ?p cage:affordance cage:handle LIMIT 10",
      "?g cage:onPart ?p . ?p cage:material ?m",
      "?o a cage:mug",
      "cage:mug_1 ?p ?x LIMIT 3",
      "?x rdfs:subClassOf ?y . ?y ?p \"text\" . ?x cage:volume 0.5",
  };
  Mutator mutator(11, {"?", "?v", " . ", "LIMIT", " 99999999999999999999", "cage:", "<http://x/>", "\"", "a",
                       "rdf:type", "-1", "1e400", ":", "LIMIT 0"});
  Outcomes outcomes;
  for (int i = 0; i < 4000; ++i) {
    const std::string text = mutator.Mutate(seeds[static_cast<size_t>(i) % seeds.size()]);
    auto parsed = kg::ParseQuery(text);
    outcomes.Check(parsed.status(), i);
    if (!parsed.ok()) {
      EXPECT_NE(parsed.status().message().find("column"), std::string::npos)
          << "iteration " << i << ": " << parsed.status().message();
      continue;
    }
    auto result = kg::RunQuery(store, *parsed, 50);
    if (!result.ok()) {
      EXPECT_FALSE(result.status().message().empty());
      continue;
    }
    for (const auto& row : result->rows) EXPECT_EQ(row.size(), result->variables.size()) << "iteration " << i;
    EXPECT_FALSE(result->ToJson().empty());
  }
  EXPECT_GT(outcomes.accepted, 100);
  EXPECT_GT(outcomes.rejected, 100);
}

TEST(Fuzz, RdfImportsAreAllOrNothing) {
  // A store with the toy graph; documents are its own export, mutated.
  auto source = kg::TripleStore::InMemory();
  embeddings::testing::BuildToyGraph(*source, 1);
  for (kg::RdfFormat format : {kg::RdfFormat::kTurtle, kg::RdfFormat::kNTriples}) {
    auto document = kg::ExportRdfString(*source, format);
    ASSERT_TRUE(document.ok());
    // The target already holds part of the graph, so a partial import would show.
    auto target = kg::TripleStore::InMemory();
    embeddings::testing::BuildToyGraph(*target, 1);
    const std::string before = Snapshot(*target);
    const size_t size_before = target->size();
    Mutator mutator(format == kg::RdfFormat::kTurtle ? 21 : 22,
                    {"<", ">", " .\n", "\"x\"", "\"1\"^^<http://www.w3.org/2001/XMLSchema#double>", "_:b0",
                     "@prefix q: <http://q/> .\n", "cage:", " ; ", " , ", "\\u0000", "@en", "\"\"\""});
    Outcomes outcomes;
    const std::string name = format == kg::RdfFormat::kTurtle ? "fuzz.ttl" : "fuzz.nt";
    for (int i = 0; i < 600; ++i) {
      const std::string text = mutator.Mutate(*document);
      auto imported = kg::ImportRdfString(*target, text, format, name);
      outcomes.Check(imported.status(), i);
      if (!imported.ok()) {
        ASSERT_EQ(target->size(), size_before) << "iteration " << i << ": " << imported.status().ToString();
        ASSERT_EQ(Snapshot(*target), before) << "iteration " << i;
        EXPECT_EQ(imported.status().message().rfind(name, 0), 0u)
            << "iteration " << i << ": errors name the document: " << imported.status().message();
      } else if (imported->added > 0) {
        // An accepted mutant may add new triples; start again from the known graph.
        target = kg::TripleStore::InMemory();
        embeddings::testing::BuildToyGraph(*target, 1);
      }
    }
    EXPECT_GT(outcomes.accepted, 10);
    EXPECT_GT(outcomes.rejected, 100);
  }
}

TEST(Fuzz, RankRequestsParseValidateRankAndExplainOrFail) {
  const std::string good = R"({"task": "pour", "state": "hot",
    "object": {"class": "mug", "material": "ceramic",
               "parts": [{"id": "body", "affordance": "contain"}, {"id": "handle", "affordance": "handle"}]},
    "grasps": [{"id": "a", "part": "handle", "descriptor": [1, 0, 0], "position": [0.1, 0, 0.05]},
               {"id": "b", "part": "body", "descriptor": [0, 0, 0], "orientation": [1, 0, 0, 0]},
               {"id": "c", "descriptor": [0.5, 0.2, 0.1]}],
    "top_k": 2, "explain": true, "reject_threshold": 0.01})";
  Mutator mutator(31, {"3e38", "-3.4e38", "1e30", "1e39", "-1e39", "1e400", "NaN", "null", "true", "[]", "{}", "\"\"", ",", "\"part\": \"x\"",
                       "\"descriptor\": [1, 2, 3, 4]", "\"top_k\": -5", "\"state\": \"frozen\"", "\"cage:\"",
                       "\"task\": \"cut\"", "\"grasps\": []", "\\u0000", "\"id\": \"a\""});
  Outcomes parse, rank;
  for (int i = 0; i < 3000; ++i) {
    const std::string text = mutator.Mutate(good);
    auto request = embeddings::ParseRankRequestJson(text);
    parse.Check(request.status(), i);
    if (!request.ok()) continue;
    auto reply = Toy().ranker->Rank(*request);
    rank.Check(reply.status(), i);
    if (!reply.ok()) continue;
    for (const auto& g : reply->grasps) {
      ASSERT_TRUE(std::isfinite(g.p_suitable) && std::isfinite(g.p_neutral) && std::isfinite(g.p_not_suitable))
          << "iteration " << i << ": " << text;
      EXPECT_NEAR(g.p_suitable + g.p_neutral + g.p_not_suitable, 1.0, 1e-4) << "iteration " << i;
    }
    if (!request->grasps.empty()) {
      auto explained = Toy().ranker->Explain(*request, request->grasps.front().id);
      if (explained.ok()) EXPECT_TRUE(std::isfinite(explained->p_suitable)) << "iteration " << i;
      else EXPECT_FALSE(explained.status().message().empty());
    }
  }
  // Since unknown fields and duplicate keys are errors (issue 17), a mutated key is rejected
  // rather than ignored: fewer mutants parse (61 and 27 of them with this seed).
  EXPECT_GT(parse.accepted, 40);
  EXPECT_GT(parse.rejected, 300);
  EXPECT_GT(rank.accepted, 20);
  EXPECT_GT(rank.rejected, 10);
}

TEST(Fuzz, ModelFilePayloadsLoadAndPredictOrFail) {
  // Mutants are re-sealed (model_file_util.h) so that they reach the payload parser instead of
  // stopping at the checksum.
  const std::string bytes = Toy().model->Serialize();
  const std::string payload(embeddings::testing::ModelFilePayload(bytes));
  ASSERT_GT(payload.size(), 64u);
  auto set = embeddings::ExtractExamples(*Toy().store);
  ASSERT_TRUE(set.ok());
  Mutator mutator(41, {std::string(4, '\xff'), std::string(8, '\xff'), std::string(4, '\0'), std::string("\x7f\x7f\x7f\x7f", 4),
                       std::string("\x00\x00\xc0\x7f", 4) /* NaN */, std::string("\x00\x00\x80\x7f", 4) /* inf */});
  Outcomes outcomes;
  int predicted = 0;
  for (int i = 0; i < 3000; ++i) {
    const std::string mutated = mutator.Mutate(payload);
    const std::string file = embeddings::testing::SealModelPayload(bytes, mutated);
    auto model = embeddings::WideDeepModel::Deserialize(file);
    outcomes.Check(model.status(), i);
    if (!model.ok()) {
      EXPECT_TRUE(model.status().code() == StatusCode::kDataLoss || model.status().code() == StatusCode::kParseError)
          << "iteration " << i << ": " << model.status().ToString();
      continue;
    }
    auto p = (*model)->Predict(*set);
    if (!p.ok()) {
      EXPECT_FALSE(p.status().message().empty());
      continue;
    }
    ++predicted;
    ASSERT_TRUE(p->allFinite()) << "iteration " << i << ": a loaded model predicted non-finite probabilities";
  }
  EXPECT_GT(outcomes.rejected, 2000);
  EXPECT_GT(outcomes.accepted, 10);  // e.g. a mutated weight or vocabulary string
  EXPECT_GT(predicted, 10);
}

TEST(Fuzz, Sg14000FoldersImportCompletelyOrNotAtAll) {
  namespace fs = std::filesystem;
  const std::string dir = datasets::testing::TinySg14000::Write("fuzz");
  const char* files[] = {"objects.csv", "grasps.csv", "labels.csv"};
  std::string original[3];
  for (int f = 0; f < 3; ++f) original[f] = ReadAll(fs::path(dir) / files[f]);
  {  // The unmutated folder imports.
    auto store = kg::TripleStore::InMemory();
    ASSERT_TRUE(datasets::ImportSg14000(*store, {.dir = dir, .assign_grasp_parts = true}).ok());
  }
  Mutator mutator(51, {",", "\n", "\"", "nan", "inf", "-1", "1e400", "99999999999", ",,", "bowl", "pour", "\r\n", " "});
  Outcomes outcomes;
  for (int i = 0; i < 300; ++i) {
    const int f = static_cast<int>(mutator.rng()() % 3);
    for (int k = 0; k < 3; ++k) WriteAll(fs::path(dir) / files[k], k == f ? mutator.Mutate(original[k]) : original[k]);
    auto store = kg::TripleStore::InMemory();
    auto imported = datasets::ImportSg14000(*store, {.dir = dir, .assign_grasp_parts = true});
    outcomes.Check(imported.status(), i);
    if (!imported.ok()) {
      ASSERT_EQ(store->size(), 0u) << "iteration " << i << ": a failed import wrote " << store->size() << " triples";
      EXPECT_NE(imported.status().message().find(".csv"), std::string::npos)
          << "iteration " << i << ": errors name the file: " << imported.status().message();
    }
  }
  fs::remove_all(dir);
  EXPECT_GT(outcomes.accepted, 5);
  EXPECT_GT(outcomes.rejected, 100);
}

TEST(EdgeValues, HugeRequestDescriptorsAreOutOfRangeTinyOnesRank) {
  for (float v : {3.4e38f, -3.4e38f, 1e30f, 2e9f, 1e9f, -1e-38f, 1e-45f, 0.0f}) {
    embeddings::RankRequest r;
    r.task = "pour";
    r.state = "hot";
    r.object.object_class = "mug";
    r.object.material = "ceramic";
    r.object.parts = {{"body", "contain", ""}, {"handle", "handle", ""}};
    r.grasps = {{.id = "a", .part_id = "handle", .descriptor = {v, v, v}},
                {.id = "b", .part_id = "body", .descriptor = {0, v, 0}}};
    r.explain = true;
    auto reply = Toy().ranker->Rank(r);
    if (std::fabs(v) > embeddings::RequestLimits::kMaxDescriptorMagnitude) {
      ASSERT_FALSE(reply.ok()) << v;
      EXPECT_EQ(reply.status().code(), StatusCode::kOutOfRange);
      EXPECT_NE(reply.status().message().find("grasps[0].descriptor[0]"), std::string::npos) << reply.status().message();
      continue;
    }
    ASSERT_TRUE(reply.ok()) << v << ": " << reply.status().ToString();
    for (const auto& g : reply->grasps)
      EXPECT_TRUE(std::isfinite(g.p_suitable) && std::isfinite(g.p_not_suitable)) << "descriptor value " << v;
  }
}

TEST(EdgeValues, ExtremeStoredDescriptorsStillPredictFiniteProbabilities) {
  auto set = embeddings::ExtractExamples(*Toy().store);
  ASSERT_TRUE(set.ok());
  size_t changed = 0;
  for (auto& g : set->grasps)
    for (float& x : g.dense) x = 3.4e38f, ++changed;  // e.g. a corrupt literal in the graph
  ASSERT_GT(changed, 0u);
  auto p = Toy().model->Predict(*set);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_TRUE(p->allFinite());
}

}  // namespace
}  // namespace cage
