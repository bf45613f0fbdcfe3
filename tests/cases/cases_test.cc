// The golden-case driver: every file under tests/cases/<kind>/ is one case, its input fed to the
// code that reads that kind of input, and what comes out (a ranking with its traces, query
// rows, or the error code and message) compared with the file beside it, <name>.expected.
// Adding a case is adding a file (tests/cases/README.md); `cases_test --update` writes the
// expected files from today's output for review with `git diff`.
//
// Kinds (the folder names what the driver does with the input):
//   rank/*.json   rank request -> ParseRankRequestJson, Ranker::Rank and Ranker::Explain of the
//                 first ranked grasps on the starter KB with the starter model; the same
//                 request and replies also go through the DDS wire structs and the service
//                 backend, and must print the same. datasets/starter/requests/*.json are rank
//                 cases too (expected files in rank/).
//   query/*.rq    graph query -> kg::RunQuery on the starter KB: rows, or the error.
//   rdf/*.ttl|nt  RDF -> kg::ImportRdfString into the starter KB: counts, or the error (and
//                 then the store must be unchanged).
//   csv/*.csv     CSV -> datasets::ParseCsv: header and rows, or the error.
//   affordances/*.ttl  parts in some vocabulary -> imported with the affordance ontology into an
//                 empty validating store: every part's affordance as the walk reads it
//                 (kg::ObjectParts / ResolveAffordance), the ontology triples followed, and the
//                 store's unmapped names (what `cage graph stats` reports); or the import error.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "cage/api/service.h"
#include "cage/datasets/csv.h"
#include "cage/kg/affordances.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"
#include "cage/embeddings/attribution.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/rank_request.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/query.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/triple_store.h"
#include "cli/starter_request.h"
#include "wire.h"

namespace cage {
namespace {

namespace fs = std::filesystem;

bool g_update = false;  // --update (or CAGE_UPDATE_CASES=1): write the expected files

const fs::path kCases = fs::path(CAGE_SOURCE_DIR) / "tests" / "cases";
const fs::path kStarter = fs::path(CAGE_SOURCE_DIR) / "datasets" / "starter";

// Ranked grasps whose full Explain trace a rank case also prints.
constexpr size_t kExplained = 4;

struct Case {
  std::string kind;  // rank, query, rdf, csv
  fs::path input, expected;
  std::string name;  // gtest name: kind_stem
};

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string Name(const std::string& kind, const fs::path& input) {
  std::string n = kind + "_" + input.stem().string();
  for (char& c : n)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return n;
}

std::vector<Case> DiscoverCases() {
  std::vector<Case> cases;
  auto scan = [&](const std::string& kind, const fs::path& dir, const std::vector<std::string>& extensions) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) return;
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      const std::string ext = entry.path().extension().string();
      if (entry.is_regular_file() && std::find(extensions.begin(), extensions.end(), ext) != extensions.end())
        files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) {
      const fs::path expected = kCases / kind / (f.stem().string() + ".expected");
      cases.push_back({kind, f, expected, Name(kind, f)});
    }
  };
  scan("rank", kStarter / "requests", {".json"});
  scan("rank", kCases / "rank", {".json"});
  scan("query", kCases / "query", {".rq"});
  scan("rdf", kCases / "rdf", {".ttl", ".nt"});
  scan("csv", kCases / "csv", {".csv"});
  scan("affordances", kCases / "affordances", {".ttl"});
  return cases;
}

std::string ErrorText(const Status& status) {
  return "error " + std::string(StatusCodeName(status.code())) + ": " + status.message() + "\n";
}

// ---- The starter KB and model, built once ------------------------------------------------------

std::unique_ptr<kg::TripleStore> StarterStore() {
  auto store = kg::TripleStore::InMemory();
  auto imported = kg::ImportRdfFile(*store, (kStarter / "starter.ttl").string());
  if (!imported.ok()) ADD_FAILURE() << "starter.ttl: " << imported.status().ToString();
  return store;
}

// The model `cage demo` and the CLI tests train: default options, no dense descriptors.
struct Engine {
  std::unique_ptr<kg::TripleStore> store = StarterStore();
  std::unique_ptr<embeddings::Ranker> ranker;
  std::unique_ptr<api::ServiceBackend> backend;

  Engine() {
    auto set = embeddings::ExtractExamples(*store, {.grasp_descriptor = false, .object_descriptor = false});
    if (!set.ok()) {
      ADD_FAILURE() << set.status().ToString();
      return;
    }
    auto model = embeddings::WideDeepModel::Train(*set, embeddings::ModelOptions{});
    if (!model.ok()) {
      ADD_FAILURE() << model.status().ToString();
      return;
    }
    auto r = embeddings::Ranker::FromModel(*store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)));
    if (!r.ok()) {
      ADD_FAILURE() << r.status().ToString();
      return;
    }
    ranker = std::move(*r);
    backend = api::MakeRankerBackend(*store, *ranker);
  }
};

const Engine& StarterEngine() {
  static const Engine engine;
  return engine;
}

// ---- Rank ---------------------------------------------------------------------------------------

std::string Num(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

// Every field of a step: kind | subject | predicate | object | weight | text.
std::string StepText(const embeddings::TraceStep& s) {
  std::string out;
  for (std::string_view field : {s.kind, s.subject, s.predicate, s.object}) (out += field) += " | ";
  return ((out += Num(s.weight, 3)) += " | ") += std::string(s.text) + "\n";
}

std::string GraspText(const embeddings::RankedGrasp& g) {
  std::string out = "#" + std::to_string(g.rank) + " " + g.id + "  p(suitable) " + Num(g.p_suitable, 4) +
                    "  p(neutral) " + Num(g.p_neutral, 4) + "  p(not suitable) " + Num(g.p_not_suitable, 4) + "\n";
  // The pose a robot would execute: shown for stored grasps and poses with a named frame (the
  // inline requests' poses are their own input).
  if (!g.has_pose) {
    out += "  pose: none stored\n";
  } else if (!g.frame.empty()) {
    out += "  pose: position";
    for (double x : g.position) out += " " + Num(x, 4);
    out += " orientation";
    for (double x : g.orientation) out += " " + Num(x, 4);
    out += " frame " + g.frame + "\n";
  }
  if (!g.trace.summary.empty()) ((out += "  summary: ") += g.trace.summary) += "\n";
  for (const auto& s : g.trace.steps) out += "  " + StepText(s);
  return out;
}

std::string ReplyText(const embeddings::RankReply& reply) {
  std::string out = "rejected: " + std::string(reply.rejected ? "yes" : "no") + "\n";
  if (!reply.context_steps.empty()) {
    out += "context steps:\n";
    for (const auto& s : reply.context_steps) out += "  " + StepText(s);
  }
  for (const auto& g : reply.grasps) out += GraspText(g);
  return out;
}

// What a client sees: the request as the server reads it off the wire, the reply as the client
// reads it back.
StatusOr<embeddings::RankReply> RankOverWire(const api::ServiceBackend& backend, const embeddings::RankRequest& r) {
  CAGE_RETURN_IF_ERROR(api::internal::CheckWireBounds(r));  // the client's check before writing (a NUL cannot travel)
  const api::internal::RankBodyWire body(r);
  // The server's one validation as it takes the request, then the backend.
  const StatusOr<embeddings::ValidRankRequest> received = api::internal::TakeRankRequest(body.body());
  StatusOr<embeddings::RankReply> reply = received.ok() ? backend.Rank(*received) : StatusOr<embeddings::RankReply>(received.status());
  const Status status = reply.ok() ? Status::Ok() : reply.status();
  const api::internal::RankReplyWire wire(1, 1, status, reply.ok() ? &*reply : nullptr);
  CAGE_RETURN_IF_ERROR(api::internal::FromWire(wire.sample().status));
  return api::internal::FromWire(wire.sample());
}

StatusOr<embeddings::RankedGrasp> ExplainOverWire(const api::ServiceBackend& backend,
                                                  const embeddings::RankRequest& r, const std::string& id,
                                                  const std::string& versus = "") {
  CAGE_RETURN_IF_ERROR(api::internal::CheckWireBounds(r));  // the client's check before writing
  const api::internal::RankBodyWire body(r);
  // The server's one validation as it takes the request, then the backend.
  const StatusOr<embeddings::ValidRankRequest> received = api::internal::TakeExplainRequest(body.body(), id, versus);
  StatusOr<embeddings::ExplainReply> grasp =
      received.ok() ? backend.ExplainVersus(*received, id, versus) : StatusOr<embeddings::ExplainReply>(received.status());
  const Status status = grasp.ok() ? Status::Ok() : grasp.status();
  const api::internal::ExplainReplyWire wire(1, 1, status, grasp.ok() ? &*grasp : nullptr);
  CAGE_RETURN_IF_ERROR(api::internal::FromWire(wire.sample().status));
  CAGE_ASSIGN_OR_RETURN(embeddings::ExplainReply reply, api::internal::FromWire(wire.sample()));
  return reply.grasp;
}

// Completeness on every rank case (embeddings/attribution.h): each candidate's attributions sum
// to its log-odds of p(suitable) minus the baseline's within 1e-6, and the contrast of the first
// candidate with each other to the difference of their log-odds.
void ExpectCompleteAttributions(const Engine& e, embeddings::RankRequest r, const fs::path& input) {
  if (embeddings::RanksStoredGrasps(r)) {
    auto stored = embeddings::StoredGraspCandidates(*e.store, r.object.id);
    if (!stored.ok()) return;
    r.grasps = std::move(*stored);
  }
  if (!embeddings::ValidateRankRequest(r).ok()) return;
  const embeddings::WideDeepModel& model = e.ranker->model();
  auto set = embeddings::ExamplesFromRequest(*e.store, r, model.features());
  if (!set.ok() || set->size() == 0) return;
  auto scored = model.Score(*set);
  ASSERT_TRUE(scored.ok()) << input;
  std::vector<size_t> rows(set->size());
  for (size_t i = 0; i < rows.size(); ++i) rows[i] = i;
  std::vector<embeddings::Attribution> a;
  ASSERT_TRUE(model.Attribute(*set, *scored, rows, &a).ok()) << input;
  for (size_t i = 0; i < a.size(); ++i) {
    double sum = 0;
    for (const embeddings::InputAttribution& g : a[i].groups) sum += g.value_attribution;
    EXPECT_NEAR(sum, a[i].logit - a[i].baseline_logit, 1e-6) << input << " grasp " << i;
    double contrast = 0;
    for (const embeddings::ContrastTerm& t : embeddings::Contrast(a[0], a[i])) contrast += t.difference();
    EXPECT_NEAR(contrast, a[0].logit - a[i].logit, 1e-6) << input << " grasp 0 vs " << i;
  }
}

std::string RunRank(const Case& c) {
  const Engine& e = StarterEngine();
  if (!e.ranker) return "no starter model\n";
  auto request = embeddings::ParseRankRequestJson(ReadFile(c.input));
  if (!request.ok()) return "parse: " + ErrorText(request.status());
  std::string out = "== Ranker::Rank\n";
  auto reply = e.ranker->Rank(*request);
  out += reply.ok() ? ReplyText(*reply) : ErrorText(reply.status());
  auto remote = RankOverWire(*e.backend, *request);
  const std::string remote_text = remote.ok() ? ReplyText(*remote) : ErrorText(remote.status());
  EXPECT_EQ(remote_text, out.substr(out.find('\n') + 1)) << c.input << ": the service's reply differs from the ranker's";
  if (!reply.ok()) return out;
  ExpectCompleteAttributions(e, *request, c.input);
  if (reply->grasps.size() >= 2) {  // why the first and not the last
    const std::string& first = reply->grasps.front().id;
    const std::string& last = reply->grasps.back().id;
    out += "== Ranker::Explain " + first + " --versus " + last + "\n";
    auto g = e.ranker->Explain(*request, first, last);
    const std::string text = g.ok() ? GraspText(*g) : ErrorText(g.status());
    out += text;
    auto remote_g = ExplainOverWire(*e.backend, *request, first, last);
    EXPECT_EQ(remote_g.ok() ? GraspText(*remote_g) : ErrorText(remote_g.status()), text)
        << c.input << ": the service's contrast of " << first << " and " << last << " differs from the ranker's";
  }
  for (size_t i = 0; i < reply->grasps.size() && i < kExplained; ++i) {
    const std::string& id = reply->grasps[i].id;
    out += "== Ranker::Explain " + id + "\n";
    auto g = e.ranker->Explain(*request, id);
    const std::string text = g.ok() ? GraspText(*g) : ErrorText(g.status());
    out += text;
    auto remote_g = ExplainOverWire(*e.backend, *request, id);
    EXPECT_EQ(remote_g.ok() ? GraspText(*remote_g) : ErrorText(remote_g.status()), text)
        << c.input << ": the service's explanation of " << id << " differs from the ranker's";
  }
  return out;
}

// ---- Query, RDF, CSV ---------------------------------------------------------------------------

std::string RunQuery(const Case& c) {
  static const std::unique_ptr<kg::TripleStore> store = StarterStore();
  auto result = kg::RunQuery(*store, ReadFile(c.input));
  return result.ok() ? result->ToTable() : ErrorText(result.status());
}

std::string RunRdf(const Case& c) {
  auto store = StarterStore();
  const auto format = kg::RdfFormatFromPath(c.input.string());
  if (!format.ok()) return ErrorText(format.status());
  const size_t before = store->size();
  const auto exported = kg::ExportRdfString(*store, kg::RdfFormat::kNTriples);
  auto summary = kg::ImportRdfString(*store, ReadFile(c.input), *format, c.input.filename().string());
  if (summary.ok()) {
    return "ok: " + std::to_string(summary->triples_read) + " triples read, " + std::to_string(summary->added) +
           " added, " + std::to_string(summary->unchanged) + " unchanged\n";
  }
  // A failed import changes nothing.
  EXPECT_EQ(store->size(), before) << c.input;
  const auto after = kg::ExportRdfString(*store, kg::RdfFormat::kNTriples);
  EXPECT_TRUE(exported.ok() && after.ok() && *exported == *after) << c.input << ": a failed import changed the store";
  return ErrorText(summary.status());
}

std::string RunAffordances(const Case& c) {
  auto store = kg::TripleStore::InMemory(/*validate=*/true);
  kg::Batch ontology;
  kg::AddAffordanceOntology(&ontology);
  if (Status s = store->Apply(ontology); !s.ok()) return ErrorText(s);
  auto summary = kg::ImportRdfString(*store, ReadFile(c.input), kg::RdfFormat::kTurtle, c.input.filename().string());
  if (!summary.ok()) return ErrorText(summary.status());
  std::string out;
  for (const kg::Term& object : store->Subjects(kg::vocab::Type(), kg::vocab::Node(kg::vocab::kObject))) {
    auto parts = kg::ObjectParts(*store, object);
    if (!parts.ok()) return ErrorText(parts.status());
    for (const kg::PartFact& p : *parts) {
      out += p.part.ToCompact() + ": " + p.kind.ToCompact() + " -> " + p.affordance.ToCompact() +
             (p.affordance_mapped ? "" : " (unmapped)") + "\n";
      for (const kg::Statement& st : p.evidence)
        if (st.predicate == kg::vocab::Node("affords") || st.predicate == kg::vocab::Node("subKindOf"))
          out += "  via " + st.subject.ToCompact() + " " + st.predicate.ToCompact() + " " + st.object.ToCompact() +
                 " [" + st.provenance.source + "]\n";
    }
  }
  out += "unmapped:";
  for (const kg::Term& t : kg::UnmappedAffordances(*store)) out += " " + t.ToCompact();
  return out + "\n";
}

std::string RunCsv(const Case& c) {
  auto table = datasets::ParseCsv(ReadFile(c.input), c.input.filename().string());
  if (!table.ok()) return ErrorText(table.status());
  auto row = [](int line, const std::vector<std::string>& cells) {
    std::string out = "line " + std::to_string(line) + ":";
    for (size_t i = 0; i < cells.size(); ++i) out += (i ? " | " : " ") + cells[i];
    return out + "\n";
  };
  std::string out = "header " + row(table->header_line, table->header);
  for (const auto& r : table->rows) out += row(r.line, r.cells);
  return out + std::to_string(table->rows.size()) + " rows\n";
}

// ---- The driver ---------------------------------------------------------------------------------

// gtest prints a failing parameter with this (instead of its bytes).
void PrintTo(const Case& c, std::ostream* os) { *os << c.input.string(); }

class GoldenCase : public ::testing::TestWithParam<Case> {};

TEST_P(GoldenCase, OutputMatchesExpected) {
  const Case& c = GetParam();
  std::string actual;
  if (c.kind == "rank") actual = RunRank(c);
  else if (c.kind == "query") actual = RunQuery(c);
  else if (c.kind == "rdf") actual = RunRdf(c);
  else if (c.kind == "affordances") actual = RunAffordances(c);
  else actual = RunCsv(c);
  ASSERT_FALSE(actual.empty());
  std::error_code ec;
  const bool exists = fs::exists(c.expected, ec);
  if (g_update) {
    if (!exists || ReadFile(c.expected) != actual) {
      std::ofstream(c.expected, std::ios::binary) << actual;
      std::printf("updated %s\n", c.expected.string().c_str());
    }
    return;
  }
  ASSERT_TRUE(exists) << c.expected << " is missing: run build/tests/cases_test --update and review it";
  EXPECT_EQ(ReadFile(c.expected), actual)
      << c.input << " gave other output than " << c.expected
      << " (if the change is intended: build/tests/cases_test --update, then review git diff)";
}

INSTANTIATE_TEST_SUITE_P(Cases, GoldenCase, ::testing::ValuesIn(DiscoverCases()),
                         [](const ::testing::TestParamInfo<Case>& info) { return info.param.name; });

// Every expected file belongs to exactly one case (a renamed or deleted input leaves none
// behind), and there are cases of every kind.
// A traced rank shares an alike grasp's trace but for its own steps: each grasp's deep step (its
// logits, which alike rows of a batch may differ in, in their last bits), reasons and summary
// are what Explain writes for it in the same request (the same scored batch; its part effects
// are not compared: Explain leaves one part out of one row's inputs, Rank of every distinct
// row's, in a batch whose other rows change the last bits). With the starter model, the last rows
// of a 50-grasp batch have the same probabilities as the rows alike to them but logits that
// differ in their last bits.
TEST(StarterRanker, SharedTracesCarryEachGraspsOwnNumbers) {
  const Engine& e = StarterEngine();
  ASSERT_TRUE(e.ranker);
  const embeddings::RankRequest r = cli::StarterMugRequest({.grasps = 50, .x_spacing = std::nullopt, .explain = true});
  auto reply = e.ranker->Rank(r);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  ASSERT_EQ(reply->grasps.size(), 50u);
  auto steps_of = [](const embeddings::ExplanationTrace& t, std::string_view kind) {
    std::vector<std::pair<std::string, double>> out;
    for (const embeddings::TraceStep& s : t.steps)
      if (s.kind == kind) out.emplace_back(std::string(s.subject) + " " + std::string(s.text), s.weight);
    return out;
  };
  std::set<double> deep_weights;
  for (const embeddings::RankedGrasp& g : reply->grasps) {
    auto one = e.ranker->Explain(r, g.id);
    ASSERT_TRUE(one.ok()) << one.status().ToString();
    EXPECT_EQ(g.trace.summary, one->trace.summary) << g.id;
    const auto deep = steps_of(g.trace, "deep");
    EXPECT_EQ(deep.size(), 1u) << g.id;
    EXPECT_EQ(deep, steps_of(one->trace, "deep")) << g.id;  // its weight bit for bit
    for (const auto& [words, weight] : steps_of(g.trace, "deep")) deep_weights.insert(weight);
    const auto reasons = steps_of(g.trace, "reason"), all_reasons = steps_of(one->trace, "reason");
    ASSERT_LE(reasons.size(), all_reasons.size()) << g.id;
    EXPECT_TRUE(std::equal(reasons.begin(), reasons.end(), all_reasons.begin())) << g.id;
  }
  EXPECT_GT(deep_weights.size(), 3u) << "alike grasps on one part whose logits differ: the case under test";
}

TEST(GoldenCases, EveryExpectedFileHasOneInputAndEveryKindHasCases) {
  const std::vector<Case> cases = DiscoverCases();
  for (size_t i = 0; i < cases.size(); ++i)
    for (size_t j = i + 1; j < cases.size(); ++j)
      EXPECT_NE(cases[i].expected, cases[j].expected) << cases[i].input << " and " << cases[j].input;
  for (const char* kind : {"rank", "query", "rdf", "csv", "affordances"}) {
    EXPECT_TRUE(std::any_of(cases.begin(), cases.end(), [&](const Case& c) { return c.kind == kind; }))
        << "no " << kind << " cases under " << kCases;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(kCases / kind, ec)) {
      if (entry.path().extension() != ".expected") continue;
      EXPECT_TRUE(std::any_of(cases.begin(), cases.end(), [&](const Case& c) { return c.expected == entry.path(); }))
          << entry.path() << " has no input file";
    }
  }
}

}  // namespace
}  // namespace cage

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  const char* env = std::getenv("CAGE_UPDATE_CASES");
  cage::g_update = env != nullptr && std::string(env) == "1";
  for (int i = 1; i < argc; ++i)
    if (std::string(argv[i]) == "--update") cage::g_update = true;
  return RUN_ALL_TESTS();
}
