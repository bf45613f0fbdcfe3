// `cage graph ...`: the offline inspection tool for a CAGE knowledge-graph store (a SQLite file or
// a PostgreSQL database).
// See docs/knowledge-graph.md.
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <tuple>

#include "cage/datasets/sg14000.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/kg/affordances.h"
#include "cage/kg/store_stats.h"
#include "cage/kg/input.h"
#include "cage/kg/format.h"
#include "cage/kg/query.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/schema.h"
#include "cage/kg/sparql.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "cli/commands.h"
#include "cli/node_text.h"
#include "cli/service_common.h"

extern char** environ;

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using kg::Term;
using kg::TripleStore;
using kg::vocab::Node;

int Fail(const std::string& command, const std::string& message, int code = kExitError) {
  std::cerr << "cage graph " << command << ": " << message << "\n";
  return code;
}

StatusOr<std::unique_ptr<TripleStore>> OpenForReading(const std::string& path) {
  std::error_code ec;
  if (!kg::IsPostgresUri(path) && !fs::exists(path, ec))
    return NotFoundError("store file '" + path + "' does not exist (create one with `cage graph import --store " + path +
                         " --sg14000 ../shared/datasets/sg14000`)");
  auto store = TripleStore::Open({.path = path, .validate = true, .read_only = true});
  if (!store.ok()) return store.status();
  return std::move(store).value();
}

}  // namespace

// NODE as written by a user: `cage:x`, `x` (taken as cage:x), `<iri>` or a full IRI.
Term ParseNodeText(const std::string& text) {
  if (text.size() > 2 && text.front() == '<' && text.back() == '>') return Term::Iri(text.substr(1, text.size() - 2));
  if (text.find("://") != std::string::npos) return Term::Iri(text);
  for (const char* prefix : {"cage:", "rdf:", "rdfs:", "xsd:"})
    if (text.rfind(prefix, 0) == 0) return Term::Iri(kg::vocab::Expand(text));
  return Node(text);
}

// The node, or NotFound with the closest known IRI ("did you mean").
StatusOr<Term> ResolveNode(const TripleStore& store, const std::string& text) {
  Term node = ParseNodeText(text);
  if (store.Lookup(node)) return node;
  const std::string wanted = node.LocalName();
  std::string best;
  size_t best_d = 2 * (std::max<size_t>(2, wanted.size() / 4) + 1);  // half steps (vocab::NameDistance)
  for (kg::TermId id = 0; id < store.term_count(); ++id) {
    const Term& t = store.term(id);
    if (!t.is_iri()) continue;
    const std::string local = t.LocalName();
    if (2 * local.size() + best_d < 2 * wanted.size() || 2 * wanted.size() + best_d < 2 * local.size()) continue;
    size_t d = kg::vocab::NameDistance(wanted, local);
    if (d < best_d) { best_d = d; best = t.ToCompact(); }
  }
  std::string message = "unknown node " + node.ToCompact() + " (not in " + store.location() + ")";
  if (!best.empty()) message += "; did you mean " + best + "?";
  else message += "; list nodes with e.g. `cage graph query --store " + store.location() + " '?o a cage:Object'`";
  return NotFoundError(message);
}

namespace {

bool HasClass(const TripleStore& store, const Term& node, std::string_view local) {
  auto classes = store.ClassesOf(node);
  return std::find(classes.begin(), classes.end(), kg::vocab::Iri(local)) != classes.end();
}

std::string Describe(const kg::Provenance& p) {
  return std::string(kg::OriginName(p.origin)) + (p.source.empty() ? "" : ", " + p.source);
}

// ---- import ------------------------------------------------------------------------------------

struct ImportArgs {
  std::string store, sg14000;
  std::vector<std::string> rdf;
  bool assign_grasp_parts = false;
};

int RunImport(const ImportArgs& args) {
  if (args.sg14000.empty() && args.rdf.empty())
    return Fail("import", "nothing to import: give --sg14000 DIR and/or --rdf FILE.nt|FILE.ttl", kExitUsage);
  for (const auto& f : args.rdf) {
    if (auto format = kg::RdfFormatFromPath(f); !format.ok()) return Fail("import", format.status().message(), kExitUsage);
    std::error_code ec;
    if (!fs::exists(f, ec)) return Fail("import", "RDF file '" + f + "' does not exist");
  }
  if (!args.sg14000.empty()) {
    std::error_code ec;
    if (!fs::is_directory(args.sg14000, ec))
      return Fail("import", "SG14000 folder '" + args.sg14000 + "' does not exist (it holds objects.csv, grasps.csv, labels.csv)");
  }
  auto store = TripleStore::Open({.path = args.store});
  if (!store.ok()) return Fail("import", store.status().ToString());
  const size_t before = (*store)->size();
  if (!args.sg14000.empty()) {
    auto summary = datasets::ImportSg14000(**store, {.dir = args.sg14000, .assign_grasp_parts = args.assign_grasp_parts});
    if (!summary.ok()) return Fail("import", "SG14000 from " + args.sg14000 + ": " + summary.status().ToString());
    std::cout << "sg14000 " << args.sg14000 << ": " << summary->ToString() << "\n";
  }
  for (const auto& f : args.rdf) {
    auto summary = kg::ImportRdfFile(**store, f);
    if (!summary.ok()) return Fail("import", summary.status().ToString() + "\n(nothing from " + f + " was imported)");
    std::cout << f << ": " << summary->triples_read << " triples read, " << summary->added << " added, "
              << summary->unchanged << " already present\n";
  }
  std::cout << args.store << ": " << (*store)->size() << " triples (" << ((*store)->size() - before) << " new), "
            << (*store)->term_count() << " terms\n";
  // Part affordances the store's ontology does not map are read as they are: say so at once.
  const std::vector<Term> unmapped = kg::UnmappedAffordances(**store);
  if (!unmapped.empty()) {
    std::cout << "unmapped part affordances (the affordance ontology maps none of them" <<
        (kg::HasAffordanceOntology(**store) ? "" : "; it is not in this store") << "):";
    for (const Term& a : unmapped) std::cout << " " << a.ToCompact();
    std::cout << "\n";
  }
  return kExitOk;
}

// ---- stats -------------------------------------------------------------------------------------

int RunStats(const std::string& path, bool json) {
  auto store = OpenForReading(path);
  if (!store.ok()) return Fail("stats", store.status().ToString());
  const kg::StoreStats st = kg::ComputeStoreStats(**store);
  if (json) {
    nlohmann::ordered_json j;
    j["store"] = path;
    j["triples"] = st.triples;
    j["terms"] = st.terms;
    j["classes"] = nlohmann::ordered_json::object();
    for (const auto& [iri, n] : st.classes) j["classes"][Term::Iri(iri).ToCompact()] = n;
    j["predicates"] = nlohmann::ordered_json::object();
    for (const auto& [p, n] : st.predicates) j["predicates"][p.ToCompact()] = n;
    j["provenance"] = nlohmann::ordered_json::array();
    for (const auto& s : st.provenance) j["provenance"].push_back({{"origin", s.origin}, {"source", s.source}, {"triples", s.triples}});
    j["affordance_ontology"] = st.affordance_ontology;
    j["unmapped_affordances"] = nlohmann::ordered_json::array();
    for (const Term& a : st.unmapped_affordances) j["unmapped_affordances"].push_back(a.ToCompact());
    std::cout << j.dump(2) << "\n";
    return kExitOk;
  }
  std::printf("%s: %zu triples, %zu terms\n\nclass members (rdf:type, or implied by domain/range)\n", path.c_str(), st.triples,
              st.terms);
  for (const auto& [iri, n] : st.classes) std::printf("  %-24s %10zu\n", Term::Iri(iri).ToCompact().c_str(), n);
  std::printf("\ntriples per predicate\n");
  for (const auto& [p, n] : st.predicates) std::printf("  %-24s %10zu\n", p.ToCompact().c_str(), n);
  std::printf("\ntriples per provenance\n");
  for (const auto& s : st.provenance)
    std::printf("  %-9s %-36s %10zu\n", s.origin.c_str(), s.source.empty() ? "-" : s.source.c_str(), s.triples);
  // Part affordances the store's affordance ontology does not map (kg/affordances.h): the model
  // reads them as they are, so a name no training data used is out of its vocabulary.
  std::printf("\naffordance ontology: %s\n", st.affordance_ontology ? "in the store" : "not in the store (kg/vocab/affordances.ttl)");
  std::printf("unmapped part affordances (read as they are): %zu", st.unmapped_affordances.size());
  for (size_t i = 0; i < st.unmapped_affordances.size(); ++i)
    std::printf("%s%s", i ? ", " : " — ", st.unmapped_affordances[i].ToCompact().c_str());
  std::printf("\n");
  return kExitOk;
}

// ---- query -------------------------------------------------------------------------------------

struct QueryArgs {
  std::string store, text, file, config, format = "table";
  size_t limit = 0;
  size_t max_rows_scanned = kg::QueryBudget::kDefaultMaxRowsScanned;
  bool json = false, remote = false, unbounded = false;
  int domain = 0, timeout_ms = 5000, max_participants = 0;
  SecurityArgs security;  // --remote
};

// The query's error with the text's line and a caret under the column it names ("column 17: ..."
// of the pattern form, "line 2, column 5: ..." of SPARQL).
std::string WithCaret(const Status& status, const std::string& text) {
  const std::string message = status.code() == StatusCode::kInvalidArgument ? status.message() : status.ToString();
  size_t line = 1, column = 0;
  if (std::sscanf(status.message().c_str(), "line %zu, column %zu", &line, &column) != 2 &&
      std::sscanf(status.message().c_str(), "column %zu", &column) != 1)
    return message;
  if (column == 0) return message;
  std::istringstream lines(text);
  std::string l;
  for (size_t i = 0; i < line && std::getline(lines, l); ++i) {}
  return message + "\n  " + l + "\n  " + std::string(column - 1, ' ') + "^";
}

int PrintSparql(const kg::SparqlResult& r, const std::string& format) {
  if (format == "json") std::cout << r.ToJson();
  else if (format == "csv") std::cout << r.ToCsv();
  else if (format == "tsv") std::cout << r.ToTsv();
  else std::cout << r.ToTable();
  return kExitOk;
}

int RunQueryCommand(QueryArgs args) {
  if (args.json) args.format = "json";
  if (!args.file.empty()) {
    if (!args.text.empty()) return Fail("query", "give the query as an argument or --file, not both", kExitUsage);
    auto text = kg::ReadInputFile(args.file, kg::InputKind::kRequest);
    if (!text.ok()) return Fail("query", text.status().ToString(), kExitUsage);
    args.text = *text;
  }
  if (args.text.empty()) return Fail("query", "no query: give it as an argument or with --file", kExitUsage);
  const bool sparql = kg::LooksLikeSparql(args.text);
  if (!sparql && (args.format == "csv" || args.format == "tsv"))
    return Fail("query", "--format csv/tsv needs a SPARQL query (the short pattern form prints a table or JSON)", kExitUsage);
  if (args.remote) {
    if (!sparql) {
      return RunRemoteGraphQuery(args.text, args.limit, args.domain, args.timeout_ms, args.config, args.max_participants,
                                 args.security, args.format == "json");
    }
    auto parsed = kg::ParseSparql(args.text);  // the same error here as the server's, before any DDS
    if (!parsed.ok()) return Fail("query", WithCaret(parsed.status(), args.text), kExitUsage);
    const bool is_ask = parsed->is_ask();
    return RunRemoteGraphQuery(args.text, args.limit, args.domain, args.timeout_ms, args.config, args.max_participants,
                               args.security, args.format == "json",
                               [&](const kg::QueryResult& rows) {
                                 return PrintSparql(kg::SparqlResult::FromQueryResult(rows, is_ask), args.format);
                               });
  }
  if (args.store.empty()) return Fail("query", "--store FILE|URI is required (or --remote to ask a running `cage serve`)", kExitUsage);
  // The same bounds as a served query (docs/knowledge-graph.md), unless lifted.
  kg::QueryBudget budget = kg::QueryBudget::Unbounded();
  if (!args.unbounded) {
    budget.max_rows_scanned = args.max_rows_scanned;
    budget.deadline_source = "its time budget (--timeout-ms " + std::to_string(args.timeout_ms) + ", or --unbounded)";
  }
  if (sparql) {
    auto parsed = kg::ParseSparql(args.text);
    if (!parsed.ok()) return Fail("query", WithCaret(parsed.status(), args.text), kExitUsage);
    auto store = OpenForReading(args.store);
    if (!store.ok()) return Fail("query", store.status().ToString());
    if (!args.unbounded) budget.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(args.timeout_ms);
    auto result = kg::RunSparql(**store, *parsed, args.limit, budget);
    if (!result.ok()) return Fail("query", result.status().ToString());
    return PrintSparql(*result, args.format);
  }
  auto parsed = kg::ParseQuery(args.text);
  if (!parsed.ok()) return Fail("query", WithCaret(parsed.status(), args.text), kExitUsage);
  auto store = OpenForReading(args.store);
  if (!store.ok()) return Fail("query", store.status().ToString());
  if (!args.unbounded) budget.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(args.timeout_ms);
  auto result = kg::RunQuery(**store, *parsed, args.limit, budget);
  if (!result.ok()) return Fail("query", result.status().ToString());
  std::cout << (args.format == "json" ? result->ToJson() + "\n" : result->ToTable());
  return kExitOk;
}

// ---- show --------------------------------------------------------------------------------------

int RunShow(const std::string& path, const std::string& node_text, int depth, size_t max_nodes) {
  auto store = OpenForReading(path);
  if (!store.ok()) return Fail("show", store.status().ToString());
  const TripleStore& s = **store;
  auto node = ResolveNode(s, node_text);
  if (!node.ok()) return Fail("show", node.status().message());
  if (depth < 0) return Fail("show", "--depth must be >= 0", kExitUsage);
  std::deque<std::pair<Term, int>> todo{{*node, 0}};
  std::set<std::string> seen{node->Key()};
  size_t shown = 0;
  while (!todo.empty() && shown < max_nodes) {
    auto [n, d] = todo.front();
    todo.pop_front();
    ++shown;
    std::string classes;
    for (const auto& c : s.ClassesOf(n)) classes += (classes.empty() ? "" : ", ") + Term::Iri(c).ToCompact();
    std::cout << n.ToCompact() << (classes.empty() ? "" : "  [" + classes + "]") << (d ? "  (distance " + std::to_string(d) + ")" : "")
              << "\n";
    auto expand = [&](const Term& next) {
      if (d < depth && next.is_iri() && seen.insert(next.Key()).second) todo.push_back({next, d + 1});
    };
    for (const auto& st : s.StatementsAbout(n)) {
      std::printf("  %-18s -> %-40s (%s)\n", st.predicate.ToCompact().c_str(), st.object.ToCompact().c_str(),
                  Describe(st.provenance).c_str());
      expand(st.object);
    }
    auto incoming = s.StatementsMentioning(n);
    const size_t kMaxIncoming = 25;
    for (size_t i = 0; i < incoming.size() && i < kMaxIncoming; ++i) {
      const auto& st = incoming[i];
      std::printf("  %-18s <- %-40s (%s)\n", st.predicate.ToCompact().c_str(), st.subject.ToCompact().c_str(),
                  Describe(st.provenance).c_str());
      expand(st.subject);
    }
    if (incoming.size() > kMaxIncoming) std::printf("  ... and %zu more incoming\n", incoming.size() - kMaxIncoming);
    if (HasClass(s, n, kg::vocab::kObject)) {
      auto parts = kg::ObjectParts(s, n);
      if (parts.ok())
        for (const auto& p : *parts)
          std::printf("  part %-30s affordance %-12s material %-10s (%s)\n", p.part.ToCompact().c_str(),
                      p.affordance.ToCompact().c_str(), p.material ? p.material->ToCompact().c_str() : "-",
                      Describe(p.provenance).c_str());
    }
    std::cout << "\n";
  }
  if (!todo.empty()) std::cout << "(stopped after " << max_nodes << " nodes; use --max-nodes)\n";
  return kExitOk;
}

// ---- DOT ---------------------------------------------------------------------------------------

std::string DotEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (c == '\n') { out += "\\n"; continue; }
    out += c;
  }
  return out;
}

std::string DotId(const Term& t) { return "\"" + DotEscape(t.is_iri() ? t.text() : t.Key()) + "\""; }

// The whole graph as DOT (`export --format dot`).
std::string WholeGraphDot(const TripleStore& s) {
  std::ostringstream out;
  out << "digraph cage {\n  rankdir=LR;\n  node [fontname=\"Helvetica\", fontsize=10, shape=box, style=rounded];\n"
         "  edge [fontname=\"Helvetica\", fontsize=8];\n";
  std::set<std::string> nodes;
  size_t literal = 0;
  s.Match(std::nullopt, std::nullopt, std::nullopt, [&](const kg::EncodedTriple& t) {
    const Term& a = s.term(t.s);
    const Term& p = s.term(t.p);
    const Term& o = s.term(t.o);
    if (nodes.insert(a.Key()).second) out << "  " << DotId(a) << " [label=\"" << DotEscape(a.ToCompact()) << "\"];\n";
    std::string target;
    if (o.is_iri()) {
      if (nodes.insert(o.Key()).second) out << "  " << DotId(o) << " [label=\"" << DotEscape(o.ToCompact()) << "\"];\n";
      target = DotId(o);
    } else {
      target = "\"lit" + std::to_string(literal++) + "\"";
      out << "  " << target << " [shape=plaintext, label=\"" << DotEscape(o.ToCompact()) << "\"];\n";
    }
    out << "  " << DotId(a) << " -> " << target << " [label=\"" << DotEscape(p.ToCompact()) << "\"];\n";
    return true;
  });
  out << "}\n";
  return out.str();
}

// A picture of an object (class, parts, affordances, materials, grasps) or of a context (task,
// state, object, and its labelled grasps coloured by label).
class Drawing {
 public:
  explicit Drawing(const TripleStore& s) : s_(s) {}

  void Node(const Term& t, const std::string& attrs) {
    if (!declared_.insert(t.Key()).second) return;
    body_ << "  " << DotId(t) << " [" << attrs << "];\n";
  }
  void Edge(const Term& a, const Term& b, const std::string& attrs) {
    body_ << "  " << DotId(a) << " -> " << DotId(b) << " [" << attrs << "];\n";
  }
  static std::string Label(const std::string& title, const std::string& subtitle = "") {
    return "label=<<b>" + Html(title) + "</b>" + (subtitle.empty() ? "" : "<br/><font point-size=\"9\">" + Html(subtitle) + "</font>") + ">";
  }
  static std::string Html(const std::string& s) {
    std::string out;
    for (char c : s) {
      if (c == '<') out += "&lt;";
      else if (c == '>') out += "&gt;";
      else if (c == '&') out += "&amp;";
      else if (c == '"') out += "&quot;";
      else out += c;
    }
    return out;
  }

  // Object with its class, parts (asserted or class defaults), affordances and materials.
  void AddObject(const Term& object, bool with_grasps) {
    std::string name = object.LocalName();
    if (auto n = s_.Object(object, kg::vocab::Node(kg::vocab::kName)); n && n->kind() == kg::TermKind::kString) name = n->text();
    Node(object, Label(object.LocalName(), name != object.LocalName() ? name : "object") +
                     ", shape=box, style=\"rounded,filled,bold\", fillcolor=\"#dbe9f6\", color=\"#2b6cb0\"");
    if (auto cls = s_.Object(object, kg::vocab::Node(kg::vocab::kInstanceOf))) {
      Node(*cls, Label(cls->LocalName(), "object class") + ", shape=box, style=\"filled\", fillcolor=\"#eeeeee\"");
      Edge(object, *cls, "label=\"instance of\", style=dashed");
    }
    if (auto m = s_.Object(object, kg::vocab::Node(kg::vocab::kMaterialP))) AddMaterial(object, *m, false);
    auto parts = kg::ObjectParts(s_, object);
    if (parts.ok()) {
      for (const auto& p : *parts) {
        const bool inferred = p.provenance.origin == kg::Origin::kInferred;
        Node(p.part, Label(p.part.LocalName(), inferred ? "typical part (inferred)" : "part") +
                         ", shape=box, style=\"rounded,filled" + (inferred ? ",dashed" : "") + "\", fillcolor=\"#fff5d6\"");
        Edge(object, p.part, std::string("label=\"has part\"") + (inferred ? ", style=dashed" : ""));
        if (!p.affordance.text().empty()) {
          Node(p.affordance, Label(p.affordance.LocalName(), "affordance") + ", shape=ellipse, style=filled, fillcolor=\"#c6f6d5\"");
          Edge(p.part, p.affordance, "label=\"affords\", color=\"#2f855a\"");
        }
        if (p.material) {
          bool own = s_.Contains(p.part, kg::vocab::Node(kg::vocab::kMaterialP), *p.material);
          AddMaterial(p.part, *p.material, !own);
        }
      }
    }
    if (with_grasps) {
      auto grasps = s_.Subjects(kg::vocab::Node(kg::vocab::kGraspOf), object);
      std::sort(grasps.begin(), grasps.end(), [&](const Term& a, const Term& b) { return GraspIndex(a) < GraspIndex(b); });
      for (const Term& g : grasps) AddGrasp(g, object, std::nullopt);
    }
  }

  void AddMaterial(const Term& from, const Term& material, bool inferred) {
    Node(material, Label(material.LocalName(), "material") + ", shape=hexagon, style=filled, fillcolor=\"#e9d8fd\"");
    Edge(from, material, std::string("label=\"made of") + (inferred ? " (inferred)" : "") + "\", color=\"#6b46c1\"" +
                             (inferred ? ", style=dashed" : ""));
  }

  int64_t GraspIndex(const Term& grasp) const {
    auto i = s_.Object(grasp, kg::vocab::Node(kg::vocab::kGraspIndex));
    return i && i->kind() == kg::TermKind::kInteger ? i->integer() : INT64_MAX;
  }

  // A grasp candidate; `label` colours it (1 green, 0 amber, -1 red). Its cage:onPart edge is
  // dashed when that fact was inferred.
  void AddGrasp(const Term& grasp, const Term& object, std::optional<int64_t> label) {
    std::string index = grasp.LocalName();
    if (auto i = s_.Object(grasp, kg::vocab::Node(kg::vocab::kGraspIndex)); i && i->kind() == kg::TermKind::kInteger)
      index = "grasp " + std::to_string(i->integer());
    std::string fill = "#ffffff", sub = "grasp";
    if (label) {
      fill = *label > 0 ? "#68d391" : *label == 0 ? "#f6e05e" : "#fc8181";
      sub = *label > 0 ? "suitable (+1)" : *label == 0 ? "neutral (0)" : "not suitable (-1)";
    }
    Node(grasp, Label(index, sub) + ", shape=box, style=\"rounded,filled\", fontsize=9, fillcolor=\"" + fill + "\"");
    const Term on_part = kg::vocab::Node(kg::vocab::kOnPart);
    if (auto part = s_.Object(grasp, on_part)) {
      bool inferred = false;
      auto ids = s_.Match(s_.Lookup(grasp), s_.Lookup(on_part), s_.Lookup(*part));
      if (!ids.empty()) inferred = s_.provenance(ids[0]).origin == kg::Origin::kInferred;
      Edge(grasp, *part, inferred ? "label=\"on (inferred)\", color=\"#718096\", style=dashed" : "label=\"on\", color=\"#718096\"");
    } else {
      Edge(grasp, object, "label=\"grasp of\", color=\"#a0aec0\", style=dotted");
    }
  }

  void AddContext(const Term& ctx) {
    Node(ctx, Label(ctx.LocalName(), "context") + ", shape=box, style=\"filled,bold\", fillcolor=\"#fed7aa\", color=\"#c05621\"");
    if (auto task = s_.Object(ctx, kg::vocab::Node(kg::vocab::kTaskP))) {
      Node(*task, Label(task->LocalName(), "task") + ", shape=cds, style=filled, fillcolor=\"#feebc8\"");
      Edge(ctx, *task, "label=\"task\"");
    }
    if (auto state = s_.Object(ctx, kg::vocab::Node(kg::vocab::kStateP))) {
      Node(*state, Label(state->LocalName(), "state") + ", shape=note, style=filled, fillcolor=\"#fefcbf\"");
      Edge(ctx, *state, "label=\"state\"");
    }
    auto object = s_.Object(ctx, kg::vocab::Node(kg::vocab::kObjectP));
    if (object) {
      AddObject(*object, false);
      Edge(ctx, *object, "label=\"object\", penwidth=2");
    }
    // The labelled grasps.
    size_t counts[3] = {0, 0, 0};
    std::vector<std::tuple<int64_t, int64_t, Term>> labelled;  // (-label, index, grasp): suitable first
    for (const Term& label : s_.Subjects(kg::vocab::Node(kg::vocab::kContextP), ctx)) {
      auto grasp = s_.Object(label, kg::vocab::Node(kg::vocab::kGraspP));
      auto value = s_.Object(label, kg::vocab::Node(kg::vocab::kLabelValue));
      if (!grasp || !value || value->kind() != kg::TermKind::kInteger) continue;
      ++counts[std::clamp<int64_t>(value->integer(), -1, 1) + 1];
      labelled.emplace_back(-value->integer(), GraspIndex(*grasp), *grasp);
    }
    std::sort(labelled.begin(), labelled.end(), [](const auto& a, const auto& b) {
      return std::tie(std::get<0>(a), std::get<1>(a)) < std::tie(std::get<0>(b), std::get<1>(b));
    });
    for (const auto& [neg_label, index, grasp] : labelled) AddGrasp(grasp, object ? *object : ctx, -neg_label);
    legend_ = "  labelloc=t; label=<<b>" + Html(ctx.ToCompact()) + "</b>: " + std::to_string(counts[2]) +
              " suitable (green), " + std::to_string(counts[1]) + " neutral (amber), " + std::to_string(counts[0]) +
              " not suitable (red)>;\n";
  }

  void AddNeighbourhood(const Term& n) {
    Node(n, Label(n.LocalName()) + ", shape=box, style=\"rounded,filled,bold\", fillcolor=\"#dbe9f6\"");
    size_t literal = 0;
    for (const auto& st : s_.StatementsAbout(n)) {
      if (st.object.is_iri()) {
        Node(st.object, Label(st.object.LocalName()) + ", shape=box, style=rounded");
        Edge(n, st.object, "label=\"" + DotEscape(st.predicate.LocalName()) + "\"");
      } else {
        Term lit = Term::Iri("literal:" + std::to_string(literal++));
        Node(lit, "shape=plaintext, label=\"" + DotEscape(st.object.ToCompact()) + "\"");
        Edge(n, lit, "label=\"" + DotEscape(st.predicate.LocalName()) + "\"");
      }
    }
    for (const auto& st : s_.StatementsMentioning(n)) {
      Node(st.subject, Label(st.subject.LocalName()) + ", shape=box, style=rounded");
      Edge(st.subject, n, "label=\"" + DotEscape(st.predicate.LocalName()) + "\"");
    }
  }

  std::string Dot(const std::string& title) const {
    std::ostringstream out;
    out << "digraph cage {\n  rankdir=LR; nodesep=0.25; ranksep=0.6; bgcolor=white; fontname=\"Helvetica\";\n"
        << "  node [fontname=\"Helvetica\", fontsize=11];\n  edge [fontname=\"Helvetica\", fontsize=9];\n";
    if (!legend_.empty()) out << legend_;
    else out << "  labelloc=t; label=<<b>" << Html(title) << "</b>>;\n";
    out << body_.str() << "}\n";
    return out.str();
  }

 private:
  const TripleStore& s_;
  std::ostringstream body_;
  std::set<std::string> declared_;
  std::string legend_;
};

// Runs graphviz `dot -T<format> -o out in.dot`.
Status RunDot(const std::string& dot_text, const std::string& format, const std::string& out_path) {
  std::string tmp = (fs::temp_directory_path() / ("cage_draw_" + std::to_string(getpid()) + ".dot")).string();
  {
    std::ofstream f(tmp);
    f << dot_text;
    if (!f) return IoError("cannot write " + tmp);
  }
  std::string type = "-T" + format, out = "-o" + out_path;
  const char* argv[] = {"dot", type.c_str(), out.c_str(), tmp.c_str(), nullptr};
  pid_t pid;
  int rc = posix_spawnp(&pid, "dot", nullptr, nullptr, const_cast<char* const*>(argv), environ);
  if (rc != 0) {
    fs::remove(tmp);
    return NotFoundError("graphviz `dot` was not found on PATH: install graphviz (it is in scripts/deps.sh)");
  }
  int status = 0;
  waitpid(pid, &status, 0);
  fs::remove(tmp);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) return IoError("`dot` failed to render " + out_path);
  return Status::Ok();
}

// ---- export / draw -----------------------------------------------------------------------------

int RunExport(const std::string& path, std::string format, const std::string& out_path) {
  if (format.empty()) {
    if (out_path.size() > 4 && out_path.substr(out_path.size() - 4) == ".dot") format = "dot";
    else if (out_path.size() > 4 && out_path.substr(out_path.size() - 4) == ".ttl") format = "ttl";
    else format = "nt";
  }
  if (format != "nt" && format != "ttl" && format != "dot")
    return Fail("export", "unknown --format '" + format + "' (use nt, ttl or dot)", kExitUsage);
  auto store = OpenForReading(path);
  if (!store.ok()) return Fail("export", store.status().ToString());
  std::string text;
  if (format == "dot") {
    text = WholeGraphDot(**store);
  } else {
    auto rdf = kg::ExportRdfString(**store, format == "ttl" ? kg::RdfFormat::kTurtle : kg::RdfFormat::kNTriples);
    if (!rdf.ok()) return Fail("export", rdf.status().ToString());
    text = std::move(*rdf);
  }
  if (out_path.empty() || out_path == "-") {
    std::cout << text;
    return kExitOk;
  }
  std::ofstream out(out_path, std::ios::binary);
  out << text;
  if (!out) return Fail("export", "cannot write " + out_path);
  std::cerr << "wrote " << (*store)->size() << " triples to " << out_path << " (" << format << ")\n";
  return kExitOk;
}

int RunCopy(const std::string& from, const std::string& to) {
  if (from == to) return Fail("copy", "--from and --to name the same store", kExitUsage);
  auto source = OpenForReading(from);
  if (!source.ok()) return Fail("copy", source.status().ToString());
  auto destination = TripleStore::Open({.path = to});
  if (!destination.ok()) return Fail("copy", destination.status().ToString());
  const auto start = std::chrono::steady_clock::now();
  kg::CopySummary summary;
  if (Status s = (*destination)->CopyFrom(**source, &summary); !s.ok()) return Fail("copy", s.ToString());
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cout << "copied " << summary.triples << " triples, " << summary.terms << " terms, " << summary.provenances
            << " provenances and " << summary.models << " model versions from " << (*source)->location() << " to "
            << (*destination)->location() << " in " << Fixed(seconds, 2) << " s\n";
  return kExitOk;
}

struct ModelsArgs {
  std::string store, put, description, activate;
  bool no_activate = false;
};

// `cage graph models`: the model versions kept in the store; --put stores a model file (checked
// to be one) and activates it unless --no-activate; --activate ID makes a stored version the
// active one (a rollback is activating an older id). Then lists them, the active one marked.
int RunModels(const ModelsArgs& args) {
  const bool writes = !args.put.empty() || !args.activate.empty();
  if (!args.put.empty() && !args.activate.empty()) return Fail("models", "--put and --activate are one each", kExitUsage);
  auto store = writes ? TripleStore::Open({.path = args.store}) : OpenForReading(args.store);
  if (!store.ok()) return Fail("models", store.status().ToString());
  if (!args.put.empty()) {
    auto bytes = kg::ReadInputFile(args.put, kg::InputKind::kModel);
    if (!bytes.ok()) return Fail("models", bytes.status().ToString());
    if (auto model = embeddings::WideDeepModel::Deserialize(*bytes); !model.ok())
      return Fail("models", args.put + " is not a CAGE model file: " + model.status().ToString());
    const std::string by = "cage graph models --put " + fs::path(args.put).filename().string();
    auto stored = (*store)->PutModel(*bytes, {.created_unix_ms = 0, .description = args.description,
                                              .activate = !args.no_activate, .by = by});
    if (!stored.ok()) return Fail("models", stored.status().ToString());
    std::cout << "stored " << args.put << " as version " << stored->id << (stored->active ? " (active)" : "") << "\n";
  }
  if (!args.activate.empty()) {
    if (Status s = (*store)->ActivateModel(args.activate, "cage graph models --activate"); !s.ok())
      return Fail("models", s.ToString());
    std::cout << "activated " << args.activate << "\n";
  }
  auto models = (*store)->ListModels();
  if (!models.ok()) return Fail("models", models.status().ToString());
  if (models->empty()) std::cout << "no model versions in " << (*store)->location() << "\n";
  for (const kg::StoredModel& v : *models)
    std::cout << (v.active ? "* " : "  ") << v.id << "  " << v.size_bytes << " bytes  created "
              << embeddings::UtcTimestamp(std::chrono::system_clock::time_point(std::chrono::milliseconds(v.created_unix_ms)))
              << (v.description.empty() ? "" : "  " + v.description) << "\n";
  return kExitOk;
}

int RunDraw(const std::string& path, const std::string& node_text, const std::string& out_path, bool grasps) {
  std::string ext = fs::path(out_path).extension().string();
  if (ext != ".svg" && ext != ".png" && ext != ".dot")
    return Fail("draw", "--out must end in .svg, .png or .dot, got '" + out_path + "'", kExitUsage);
  auto store = OpenForReading(path);
  if (!store.ok()) return Fail("draw", store.status().ToString());
  const TripleStore& s = **store;
  auto node = ResolveNode(s, node_text);
  if (!node.ok()) return Fail("draw", node.status().message());
  Drawing drawing(s);
  std::string what;
  if (HasClass(s, *node, kg::vocab::kContext)) {
    drawing.AddContext(*node);
    what = "context";
  } else if (HasClass(s, *node, kg::vocab::kObject)) {
    drawing.AddObject(*node, grasps);
    what = "object";
  } else if (HasClass(s, *node, kg::vocab::kGrasp)) {
    auto object = s.Object(*node, kg::vocab::Node(kg::vocab::kGraspOf));
    if (object) drawing.AddObject(*object, false);
    drawing.AddGrasp(*node, object ? *object : *node, std::nullopt);
    what = "grasp";
  } else {
    drawing.AddNeighbourhood(*node);
    what = "neighbourhood";
  }
  const std::string dot = drawing.Dot(node->ToCompact());
  if (ext == ".dot") {
    std::ofstream out(out_path);
    out << dot;
    if (!out) return Fail("draw", "cannot write " + out_path);
  } else if (Status st = RunDot(dot, ext.substr(1), out_path); !st.ok()) {
    return Fail("draw", st.message());
  }
  std::cerr << "drew the " << what << " " << node->ToCompact() << " to " << out_path << "\n";
  return kExitOk;
}

}  // namespace

void RegisterGraphCommands(CommandGroups& groups) {
  CLI::App* graph = groups.root->add_subcommand(
      "graph",
      "Inspect and build a CAGE knowledge-graph store (a SQLite file or a postgresql:// URI): import, stats, query,\n"
      "show, export, draw, copy, models.\n"
      "Nodes are written cage:x, x (= cage:x) or <full-iri>. See docs/knowledge-graph.md.");
  graph->require_subcommand(1);

  // import
  auto import_args = std::make_shared<ImportArgs>();
  CLI::App* import = graph->add_subcommand(
      "import",
      "Import SG14000-R and/or RDF files into a store (created if missing). Each source is one validated batch:\n"
      "on any error (file:line and reason are printed) nothing of that source is imported.");
  import->add_option("--store", import_args->store, "Store: a SQLite file or a postgresql:// URI, created if missing")->required();
  import->add_option("--sg14000", import_args->sg14000, "SG14000-R folder with objects.csv, grasps.csv, labels.csv");
  import->add_option("--rdf", import_args->rdf, "RDF file to import (.nt N-Triples or .ttl Turtle); repeatable");
  import->add_flag("--assign-grasp-parts", import_args->assign_grasp_parts,
                   "With --sg14000: also infer each grasp's part from geometry (cage:onPart, marked inferred)");
  import->callback([import_args] { ExitWith(RunImport(*import_args)); });

  // stats
  auto stats_store = std::make_shared<std::string>();
  auto stats_json = std::make_shared<bool>(false);
  CLI::App* stats = graph->add_subcommand("stats", "Counts: triples, terms, members per class, triples per predicate and per provenance");
  stats->add_option("--store", *stats_store, "Store: a SQLite file or a postgresql:// URI")->required();
  stats->add_flag("--json", *stats_json, "Print JSON instead of a table");
  stats->callback([stats_store, stats_json] { ExitWith(RunStats(*stats_store, *stats_json)); });

  // query
  auto q = std::make_shared<QueryArgs>();
  CLI::App* query = graph->add_subcommand(
      "query",
      "Run a SPARQL 1.1 SELECT or ASK query, or a short basic graph pattern, e.g.\n"
      "  cage graph query --store s.db 'SELECT ?o (COUNT(?p) AS ?n) { ?o cage:hasPart ?p } GROUP BY ?o'\n"
      "  cage graph query --store s.db '?o cage:hasPart ?p . ?p cage:affordance cage:handle'\n"
      "SPARQL (text starting with PREFIX, BASE, SELECT or ASK; docs/knowledge-graph.md, \"SPARQL\"): triple patterns,\n"
      "FILTER, OPTIONAL, UNION, MINUS, BIND, VALUES, DISTINCT, ORDER BY, LIMIT/OFFSET, GROUP BY/HAVING, COUNT SUM MIN\n"
      "MAX SAMPLE; cage: rdf: rdfs: xsd: are predeclared. Short form: triple patterns 'S P O' separated by '.', an\n"
      "optional 'LIMIT n' at the end; terms are ?var, cage:x, rdf:/rdfs:/xsd: names, <iri>, \"string\", numbers, 'a'.");
  query->add_option("pattern", q->text, "The query (quote it for the shell)");
  query->add_option("--file", q->file, "Read the query from this file (e.g. a .rq file)");
  query->add_option("--format", q->format, "Output: table, json (SPARQL: the W3C results JSON), csv or tsv (SPARQL only)")
      ->capture_default_str()
      ->check(CLI::IsMember({"table", "json", "csv", "tsv"}));
  query->add_option("--store", q->store, "Store: a SQLite file or a postgresql:// URI (not needed with --remote)");
  query->add_option("--limit", q->limit, "At most this many rows (in addition to any LIMIT in the query)");
  query->add_flag("--json", q->json, "Same as --format json");
  query->add_flag("--remote", q->remote, "Ask a running `cage serve` over DDS instead of a local store");
  query->add_option("--domain", q->domain, "DDS domain id for --remote")->capture_default_str();
  query->add_option("--timeout-ms", q->timeout_ms, "Time budget: the reply timeout with --remote, the longest a local query runs")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600 * 1000));
  query->add_option("--max-rows-scanned", q->max_rows_scanned,
                    "Local query: stop after the join has visited this many index rows (out_of_range)")
      ->capture_default_str();
  query->add_flag("--unbounded", q->unbounded, "Local query: no bound on rows scanned or time (may run for hours)");
  query->add_option("--config", q->config, "Cyclone DDS XML configuration for --remote");
  AddSecurityOptions(query, &q->security);
  query->add_option("--max-participants", q->max_participants,
                    "With --remote and the loopback configuration: processes per DDS domain on this machine "
                    "(default: CAGE_DDS_MAX_PARTICIPANTS, else 32)");
  query->callback([q] { ExitWith(RunQueryCommand(*q)); });

  // show
  auto show_store = std::make_shared<std::string>();
  auto show_node = std::make_shared<std::string>();
  auto show_depth = std::make_shared<int>(1);
  auto show_max = std::make_shared<size_t>(50);
  CLI::App* show = graph->add_subcommand(
      "show", "Print a node: its classes, outgoing and incoming statements with provenance, an object's parts;\n"
              "--depth N also prints the nodes up to N steps away");
  show->add_option("node", *show_node, "The node: cage:x, x or <iri>")->required();
  show->add_option("--store", *show_store, "Store: a SQLite file or a postgresql:// URI")->required();
  show->add_option("--depth", *show_depth, "Neighbourhood depth")->capture_default_str();
  show->add_option("--max-nodes", *show_max, "Print at most this many nodes")->capture_default_str();
  show->callback([=] { ExitWith(RunShow(*show_store, *show_node, *show_depth, *show_max)); });

  // export
  auto ex_store = std::make_shared<std::string>();
  auto ex_format = std::make_shared<std::string>();
  auto ex_out = std::make_shared<std::string>();
  CLI::App* exp = graph->add_subcommand("export", "Write the whole store as N-Triples, Turtle (readable by rdflib, serdi, ...) or graphviz DOT");
  exp->add_option("--store", *ex_store, "Store: a SQLite file or a postgresql:// URI")->required();
  exp->add_option("--format", *ex_format, "nt | ttl | dot (default: from --out's extension, else nt)");
  exp->add_option("--out", *ex_out, "Output file (default: standard output)");
  exp->callback([=] { ExitWith(RunExport(*ex_store, *ex_format, *ex_out)); });

  // draw
  auto dr_store = std::make_shared<std::string>();
  auto dr_node = std::make_shared<std::string>();
  auto dr_out = std::make_shared<std::string>();
  auto dr_grasps = std::make_shared<bool>(false);
  CLI::App* draw = graph->add_subcommand(
      "draw", "Render a node with graphviz: an object with its class, parts, affordances and materials (class defaults\n"
              "dashed), or a context with its task, state, object and labelled grasps coloured by label");
  draw->add_option("node", *dr_node, "The node: cage:x, x or <iri>")->required();
  draw->add_option("--store", *dr_store, "Store: a SQLite file or a postgresql:// URI")->required();
  draw->add_option("--out", *dr_out, "Picture file: .svg or .png (or .dot for the DOT source)")->required();
  draw->add_flag("--grasps", *dr_grasps, "For an object: also draw its grasp candidates");
  draw->callback([=] { ExitWith(RunDraw(*dr_store, *dr_node, *dr_out, *dr_grasps)); });

  // copy
  auto copy_from = std::make_shared<std::string>();
  auto copy_to = std::make_shared<std::string>();
  CLI::App* copy = graph->add_subcommand(
      "copy", "Copy a whole store — graph (same ids, so both export the same N-Triples) and model versions — into an\n"
              "empty one, e.g. a SQLite file into PostgreSQL or back:\n"
              "  cage graph copy --from sg.db --to postgresql://robot@lab-db/cage");
  copy->add_option("--from", *copy_from, "Source store: a SQLite file or a postgresql:// URI")->required();
  copy->add_option("--to", *copy_to, "Destination store, created if missing, must be empty")->required();
  copy->callback([=] { ExitWith(RunCopy(*copy_from, *copy_to)); });

  // models: `cage graph models`, and the same command as `cage models` (the robot loop's).
  for (CLI::App* parent : {graph, groups.root}) {
    auto models = std::make_shared<ModelsArgs>();
    CLI::App* m = parent->add_subcommand(
        "models", "The model versions kept in the store (what `cage serve` without --model serves, and what its\n"
                  "--retrain-* versions become, refused ones marked): list, --put a model file (activated unless\n"
                  "--no-activate), --activate a stored version (a rollback is an older id)");
    m->add_option("--store", models->store, "A SQLite store or a postgresql:// URI")->required();
    m->add_option("--put", models->put, "Store this model file (cage train --out) as a version");
    m->add_option("--description", models->description, "With --put: free text kept with the version");
    m->add_flag("--no-activate", models->no_activate, "With --put: store it without making it the active version");
    m->add_option("--activate", models->activate, "Make this stored version (its id) the active one");
    m->callback([models] { ExitWith(RunModels(*models)); });
  }
}

}  // namespace cage::cli
