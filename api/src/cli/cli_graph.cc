// `cage graph ...`: the offline inspection tool for a CAGE knowledge-graph store (a SQLite file or
// a PostgreSQL database). This file registers the subcommands and runs import, stats, show,
// copy and models; query, export and draw live in their own files (cli_graph_internal.h).
// See docs/knowledge-graph.md.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>

#include "cage/datasets/sg14000.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/kg/affordances.h"
#include "cage/kg/classes.h"
#include "cage/kg/format.h"
#include "cage/kg/input.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/store_stats.h"
#include "cage/kg/timing.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "cli/cli_graph_internal.h"
#include "cli/commands.h"
#include "cli/node_text.h"
#include "cli/service_common.h"

namespace cage::cli {

using kg::Term;
using kg::TripleStore;

bool HasClass(const TripleStore& store, const Term& node, std::string_view local) {
  auto classes = store.ClassesOf(node);
  return std::find(classes.begin(), classes.end(), kg::vocab::Iri(local)) != classes.end();
}

namespace {

namespace fs = std::filesystem;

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
    return Fail("cage graph import", "nothing to import: give --sg14000 DIR and/or --rdf FILE.nt|FILE.ttl", kExitUsage);
  for (const auto& f : args.rdf) {
    if (auto format = kg::RdfFormatFromPath(f); !format.ok()) return Fail("cage graph import", format.status().message(), kExitUsage);
    std::error_code ec;
    if (!fs::exists(f, ec)) return Fail("cage graph import", "RDF file '" + f + "' does not exist");
  }
  if (!args.sg14000.empty()) {
    std::error_code ec;
    if (!fs::is_directory(args.sg14000, ec))
      return Fail("cage graph import", "SG14000 folder '" + args.sg14000 + "' does not exist (it holds objects.csv, grasps.csv, labels.csv)");
  }
  auto store = TripleStore::Open({.path = args.store});
  if (!store.ok()) return Fail("cage graph import", store.status().ToString());
  const size_t before = (*store)->size();
  if (!args.sg14000.empty()) {
    auto summary = datasets::ImportSg14000(**store, {.dir = args.sg14000, .assign_grasp_parts = args.assign_grasp_parts});
    if (!summary.ok()) return Fail("cage graph import", "SG14000 from " + args.sg14000 + ": " + summary.status().ToString());
    std::cout << "sg14000 " << args.sg14000 << ": " << summary->ToString() << "\n";
  }
  for (const auto& f : args.rdf) {
    auto summary = kg::ImportRdfFile(**store, f);
    if (!summary.ok()) return Fail("cage graph import", summary.status().ToString() + "\n(nothing from " + f + " was imported)");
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
  // So are object classes the class ontology (kg/classes.h) has no WordNet synset for.
  const std::vector<Term> unmapped_classes = kg::UnmappedClasses(**store);
  if (!unmapped_classes.empty()) {
    std::cout << "unmapped object classes (the class ontology gives none of them a WordNet synset" <<
        (kg::HasClassOntology(**store) ? "" : "; it is not in this store") << "):";
    for (const Term& c : unmapped_classes) std::cout << " " << c.ToCompact();
    std::cout << "\n";
  }
  return kExitOk;
}

// ---- stats -------------------------------------------------------------------------------------

int RunStats(const std::string& path, bool json) {
  auto store = LoadStore(path);
  if (!store.ok()) return Fail("cage graph stats", store.status().ToString());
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
    j["class_ontology"] = st.class_ontology;
    j["unmapped_classes"] = nlohmann::ordered_json::array();
    for (const Term& c : st.unmapped_classes) j["unmapped_classes"].push_back(c.ToCompact());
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
  // Object classes without a WordNet synset in the class ontology (kg/classes.h).
  std::printf("\nclass ontology: %s\n", st.class_ontology ? "in the store" : "not in the store (kg/vocab/classes.ttl)");
  std::printf("unmapped object classes (no WordNet synset): %zu", st.unmapped_classes.size());
  for (size_t i = 0; i < st.unmapped_classes.size(); ++i)
    std::printf("%s%s", i ? ", " : " — ", st.unmapped_classes[i].ToCompact().c_str());
  std::printf("\n");
  return kExitOk;
}

// ---- show --------------------------------------------------------------------------------------

int RunShow(const std::string& path, const std::string& node_text, int depth, size_t max_nodes) {
  auto store = LoadStore(path);
  if (!store.ok()) return Fail("cage graph show", store.status().ToString());
  const TripleStore& s = **store;
  auto node = ResolveNode(s, node_text);
  if (!node.ok()) return Fail("cage graph show", node.status().message());
  if (depth < 0) return Fail("cage graph show", "--depth must be >= 0", kExitUsage);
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
    // A class's (or synset's) whole WordNet hypernym chain, which --depth would cut (kg/classes.h).
    if (const std::vector<Term> hypernyms = kg::Hypernyms(s, n); !hypernyms.empty()) {
      std::string chain;
      for (const Term& h : hypernyms) {
        const std::optional<Term> label = s.Object(h, Term::Iri(std::string(kg::vocab::kRdfsLabel)));
        chain += (chain.empty() ? "" : ", ") + (label && label->is_literal() ? label->text() : h.ToCompact());
      }
      std::printf("  hypernyms (WordNet 3.0, nearest first): %s\n", chain.c_str());
    }
    std::cout << "\n";
  }
  if (!todo.empty()) std::cout << "(stopped after " << max_nodes << " nodes; use --max-nodes)\n";
  return kExitOk;
}

int RunCopy(const std::string& from, const std::string& to) {
  if (from == to) return Fail("cage graph copy", "--from and --to name the same store", kExitUsage);
  auto source = LoadStore(from);
  if (!source.ok()) return Fail("cage graph copy", source.status().ToString());
  auto destination = TripleStore::Open({.path = to});
  if (!destination.ok()) return Fail("cage graph copy", destination.status().ToString());
  const auto start = std::chrono::steady_clock::now();
  kg::CopySummary summary;
  if (Status s = (*destination)->CopyFrom(**source, &summary); !s.ok()) return Fail("cage graph copy", s.ToString());
  const double seconds = SecondsSince(start);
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
  if (!args.put.empty() && !args.activate.empty()) return Fail("cage graph models", "--put and --activate are one each", kExitUsage);
  auto store = writes ? TripleStore::Open({.path = args.store}) : LoadStore(args.store);
  if (!store.ok()) return Fail("cage graph models", store.status().ToString());
  if (!args.put.empty()) {
    auto bytes = kg::ReadInputFile(args.put, kg::InputKind::kModel);
    if (!bytes.ok()) return Fail("cage graph models", bytes.status().ToString());
    if (auto model = embeddings::WideDeepModel::Deserialize(*bytes); !model.ok())
      return Fail("cage graph models", args.put + " is not a CAGE model file: " + model.status().ToString());
    const std::string by = "cage graph models --put " + fs::path(args.put).filename().string();
    auto stored = (*store)->PutModel(*bytes, {.created_unix_ms = 0, .description = args.description,
                                              .activate = !args.no_activate, .by = by});
    if (!stored.ok()) return Fail("cage graph models", stored.status().ToString());
    std::cout << "stored " << args.put << " as version " << stored->id << (stored->active ? " (active)" : "") << "\n";
  }
  if (!args.activate.empty()) {
    if (Status s = (*store)->ActivateModel(args.activate, "cage graph models --activate"); !s.ok())
      return Fail("cage graph models", s.ToString());
    std::cout << "activated " << args.activate << "\n";
  }
  auto models = (*store)->ListModels();
  if (!models.ok()) return Fail("cage graph models", models.status().ToString());
  if (models->empty()) std::cout << "no model versions in " << (*store)->location() << "\n";
  for (const kg::StoredModel& v : *models)
    std::cout << (v.active ? "* " : "  ") << v.id << "  " << v.size_bytes << " bytes  created "
              << embeddings::UtcTimestamp(std::chrono::system_clock::time_point(std::chrono::milliseconds(v.created_unix_ms)))
              << (v.description.empty() ? "" : "  " + v.description) << "\n";
  return kExitOk;
}

}  // namespace

void RegisterGraphCommands(CommandGroups& groups) {
  CLI::App* graph = groups.root->add_subcommand(
      "graph",
      "Inspect and build a CAGE knowledge-graph store (a SQLite file or a postgresql:// URI): import, stats, query,\n"
      "show, export, draw, copy, models.\n"
      "Nodes are written cage:x, x (= cage:x), <iri> or an IRI as it is (ex:mug, https://...), as in rank requests\n"
      "and teach. See docs/knowledge-graph.md.");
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
  CLI::App* stats = graph->add_subcommand("stats", "Counts: triples, terms, members per class, triples per predicate and per provenance;\n"
      "the part affordances the affordance ontology does not map and the object classes the class ontology\n"
      "(WordNet 3.0 hypernyms, kg/vocab/classes.ttl) gives no synset");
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
      "show", "Print a node: its classes, outgoing and incoming statements with provenance, an object's parts,\n"
              "a class's WordNet hypernyms; --depth N also prints the nodes up to N steps away");
  show->add_option("node", *show_node, "The node: cage:x, x, <iri> or a full IRI")->required();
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
  draw->add_option("node", *dr_node, "The node: cage:x, x, <iri> or a full IRI")->required();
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
