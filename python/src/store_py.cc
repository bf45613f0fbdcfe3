// cage.Store: a knowledge-graph store (SQLite file, PostgreSQL URI, or Turtle / N-Triples read
// into memory) with the `cage graph` verbs: query, show, stats, import, export.
#include "store_py.h"

#include <filesystem>
#include <map>
#include <mutex>

#include <pybind11/stl.h>

#include "cage/datasets/grasp_parts.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/kg/store_stats.h"
#include "cage/kg/query.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"
#include "status_py.h"

namespace cage::python {

namespace py = pybind11;
using kg::Term;

namespace {

// .ttl / .nt: read into a validating in-memory store (as `cage rank --offline --store` reads
// them); "" : an empty in-memory store; anything else: a SQLite file or a PostgreSQL URI.
std::shared_ptr<StoreHandle> OpenStore(const std::string& path, bool read_only, bool validate) {
  auto h = std::make_shared<StoreHandle>();
  h->path = path;
  py::gil_scoped_release nogil;
  if (path.empty()) {
    h->store = kg::TripleStore::InMemory(validate);
  } else if (auto format = kg::RdfFormatFromPath(path); format.ok() && !kg::IsPostgresUri(path)) {
    h->store = kg::TripleStore::InMemory(validate);
    ThrowIfError(kg::ImportRdfFile(*h->store, path, *format).status());
  } else {
    std::error_code ec;
    if (read_only && !kg::IsPostgresUri(path) && !std::filesystem::exists(path, ec))
      ThrowStatus(NotFoundError("store file '" + path + "' does not exist"));
    h->store = Unwrap(kg::TripleStore::Open({.path = path, .validate = validate, .read_only = read_only}));
  }
  return h;
}

// A node as a user writes it: "cage:x", "x" (taken as cage:x), "<iri>" or a full IRI.
Term NodeOf(const std::string& text) {
  if (text.size() > 2 && text.front() == '<' && text.back() == '>') return Term::Iri(text.substr(1, text.size() - 2));
  if (text.find("://") != std::string::npos) return Term::Iri(text);
  return embeddings::ObjectNodeOf(text);
}

py::dict ProvenanceDict(py::dict d, const kg::Provenance& p) {
  d["origin"] = kg::OriginName(p.origin);
  d["source"] = p.source;
  return d;
}

kg::RdfFormat FormatOf(const std::string& name, const std::string& path) {
  if (name.empty()) {
    if (path.empty()) return kg::RdfFormat::kTurtle;
    return Unwrap(kg::RdfFormatFromPath(path));
  }
  if (name == "turtle" || name == "ttl") return kg::RdfFormat::kTurtle;
  if (name == "ntriples" || name == "nt") return kg::RdfFormat::kNTriples;
  ThrowInvalid("format: '" + name + "' is not turtle or ntriples");
}

}  // namespace

py::list QueryRows(const kg::QueryResult& result) {
  py::list rows(result.rows.size());
  std::vector<py::str> names;
  for (const auto& v : result.variables) names.emplace_back(v);
  for (size_t i = 0; i < result.rows.size(); ++i) {
    py::dict row;
    for (size_t k = 0; k < names.size() && k < result.rows[i].size(); ++k) row[names[k]] = result.rows[i][k].ToCompact();
    rows[i] = row;
  }
  return rows;
}

std::shared_ptr<StoreHandle> StoreOf(const py::handle& obj, const std::string& what) {
  if (obj.is_none()) ThrowInvalid(what + ": expected a cage.Store, got None");
  try {
    return obj.cast<std::shared_ptr<StoreHandle>>();
  } catch (const py::cast_error&) {
    ThrowInvalid(what + ": expected a cage.Store, got " + std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
  }
}

void RegisterStore(py::module_& m) {
  py::class_<StoreHandle, std::shared_ptr<StoreHandle>>(m, "Store", R"(A CAGE knowledge-graph store.

    store = cage.Store("graph.db")                      # SQLite, created if missing
    store = cage.Store("postgresql:///cage?host=/run")  # PostgreSQL
    store = cage.Store("datasets/starter/starter.ttl")  # Turtle / N-Triples, read into memory
    store = cage.Store()                                # empty, in memory

Reads (query, show, stats, export, ranking) may run in several threads at once; a write
(import_rdf, import_sg14000) waits for them and they for it. Errors raise the cage.Error
subclass of their code (NotFoundError, DataLossError, SchemaViolationError, ...).)")
      .def(py::init(&OpenStore), py::arg("path") = "", py::kw_only(), py::arg("read_only") = false,
           py::arg("validate") = true,
           "Opens (creating if needed, unless read_only) the store at `path`; see the class doc.")
      .def_property_readonly("location", [](const StoreHandle& h) { return h.store->location(); })
      .def("__len__", [](const StoreHandle& h) {
        std::shared_lock lock(h.mu);
        return h.store->size();
      })
      .def(
          "query",
          [](const StoreHandle& h, const std::string& pattern, size_t limit, size_t max_rows_scanned) {
            kg::QueryResult result;
            {
              py::gil_scoped_release nogil;
              std::shared_lock lock(h.mu);
              kg::QueryBudget budget;
              budget.max_rows_scanned = max_rows_scanned;
              result = Unwrap(kg::RunQuery(*h.store, pattern, limit, budget));
            }
            return QueryRows(result);
          },
          py::arg("pattern"), py::kw_only(), py::arg("limit") = 0,
          py::arg("max_rows_scanned") = kg::QueryBudget::kDefaultMaxRowsScanned,
          R"(Runs a graph query (`cage graph query`'s language, docs/knowledge-graph.md), e.g.
"?o a cage:Object . ?o cage:instanceOf cage:mug". Returns one dict per row, variable name
(without '?') -> compact term ("cage:mug", "\"text\"", "42"). limit 0 = no limit;
max_rows_scanned 0 = unbounded. A syntax error raises cage.ParseError / InvalidArgumentError.)")
      .def(
          "show",
          [](const StoreHandle& h, const std::string& node_text) {
            std::shared_lock lock(h.mu);
            const kg::TripleStore& s = *h.store;
            const Term node = NodeOf(node_text);
            if (!s.Lookup(node)) ThrowStatus(NotFoundError("unknown node " + node.ToCompact() + " (not in " + s.location() + ")"));
            py::dict out;
            out["node"] = node.ToCompact();
            py::list classes, outgoing, incoming, parts;
            for (const auto& c : s.ClassesOf(node)) classes.append(Term::Iri(c).ToCompact());
            for (const auto& st : s.StatementsAbout(node)) {
              py::dict d;
              d["predicate"] = st.predicate.ToCompact();
              d["object"] = st.object.ToCompact();
              outgoing.append(ProvenanceDict(d, st.provenance));
            }
            for (const auto& st : s.StatementsMentioning(node)) {
              py::dict d;
              d["subject"] = st.subject.ToCompact();
              d["predicate"] = st.predicate.ToCompact();
              incoming.append(ProvenanceDict(d, st.provenance));
            }
            if (auto facts = kg::ObjectParts(s, node); facts.ok()) {
              for (const auto& p : *facts) {
                py::dict d;
                d["part"] = p.part.ToCompact();
                d["affordance"] = p.affordance.ToCompact();
                d["material"] = p.material ? py::object(py::str(p.material->ToCompact())) : py::object(py::none());
                parts.append(ProvenanceDict(d, p.provenance));
              }
            }
            out["classes"] = classes;
            out["out"] = outgoing;
            out["in"] = incoming;
            out["parts"] = parts;
            return out;
          },
          py::arg("node"),
          R"(What the graph says about one node ("cage:x", "x" = cage:x, or a full IRI), as
`cage graph show` does at depth 0: {"node", "classes", "out": [{predicate, object, origin,
source}], "in": [{subject, predicate, origin, source}], "parts": [{part, affordance, material,
origin, source}] (objects only)}. An unknown node raises cage.NotFoundError.)")
      .def(
          "stats",
          [](const StoreHandle& h) {
            std::shared_lock lock(h.mu);
            const kg::StoreStats st = kg::ComputeStoreStats(*h.store);  // what cage graph stats reports
            py::dict out, classes, predicates;
            out["store"] = h.path;
            out["triples"] = st.triples;
            out["terms"] = st.terms;
            for (const auto& [iri, n] : st.classes) classes[py::str(Term::Iri(iri).ToCompact())] = n;
            for (const auto& [p, n] : st.predicates) predicates[py::str(p.ToCompact())] = n;
            py::list provenance, unmapped;
            for (const auto& src : st.provenance) {
              py::dict d;
              d["origin"] = src.origin;
              d["source"] = src.source;
              d["triples"] = src.triples;
              provenance.append(d);
            }
            py::list unmapped_classes;
            for (const Term& a : st.unmapped_affordances) unmapped.append(a.ToCompact());
            for (const Term& c : st.unmapped_classes) unmapped_classes.append(c.ToCompact());
            out["classes"] = classes;
            out["predicates"] = predicates;
            out["provenance"] = provenance;
            out["affordance_ontology"] = st.affordance_ontology;
            out["unmapped_affordances"] = unmapped;
            out["class_ontology"] = st.class_ontology;
            out["unmapped_classes"] = unmapped_classes;
            return out;
          },
          "Counts, as `cage graph stats --json` writes them: {store, triples, terms, classes,\n"
          "predicates, provenance: [{origin, source, triples}], affordance_ontology (bool),\n"
          "unmapped_affordances: [part affordances the store's ontology does not map],\n"
          "class_ontology (bool), unmapped_classes: [object classes without a WordNet synset]}.")
      .def(
          "import_rdf",
          [](StoreHandle& h, const std::string& path, const std::string& text, const std::string& format) {
            if (path.empty() == text.empty()) ThrowInvalid("Store.import_rdf: give a path or text=, not both or neither");
            const kg::RdfFormat f = FormatOf(format, path);
            kg::RdfImportSummary s;
            {
              py::gil_scoped_release nogil;
              std::unique_lock lock(h.mu);
              s = path.empty() ? Unwrap(kg::ImportRdfString(*h.store, text, f, "<text>"))
                               : Unwrap(kg::ImportRdfFile(*h.store, path, f));
            }
            py::dict d;
            d["triples_read"] = s.triples_read;
            d["added"] = s.added;
            d["unchanged"] = s.unchanged;
            return d;
          },
          py::arg("path") = "", py::kw_only(), py::arg("text") = "", py::arg("format") = "",
          R"(Imports a Turtle (.ttl) or N-Triples (.nt) file, or text= in format= ("turtle" or
"ntriples"), as one batch: a parse or schema error imports nothing. Returns
{triples_read, added, unchanged}.)")
      .def(
          "import_sg14000",
          [](StoreHandle& h, const std::string& dir, bool assign_grasp_parts, const std::string& part_rule) {
            datasets::Sg14000ImportOptions o{.dir = dir, .assign_grasp_parts = assign_grasp_parts};
            o.grasp_part_rule = Unwrap(datasets::ParseGraspPartRule(part_rule));
            datasets::Sg14000ImportSummary s;
            {
              py::gil_scoped_release nogil;
              std::unique_lock lock(h.mu);
              s = Unwrap(datasets::ImportSg14000(*h.store, o));
            }
            py::dict d;
            d["objects"] = s.objects;
            d["contexts"] = s.contexts;
            d["grasps"] = s.grasps;
            d["labels"] = s.labels;
            d["labels_not_suitable"] = s.labels_not_suitable;
            d["labels_neutral"] = s.labels_neutral;
            d["labels_suitable"] = s.labels_suitable;
            d["nan_values_imputed"] = s.nan_values_imputed;
            d["grasp_parts_assigned"] = s.grasp_parts_assigned;
            d["grasp_semantics_facts"] = s.grasp_semantics_facts;
            d["triples_added"] = s.triples_added;
            d["triples_unchanged"] = s.triples_unchanged;
            return d;
          },
          py::arg("dir"), py::kw_only(), py::arg("assign_grasp_parts") = false, py::arg("part_rule") = "v1",
          R"(Imports the SG14000-R benchmark from `dir` (objects.csv, grasps.csv, labels.csv) as one
batch, as `cage graph import --sg14000` does; assign_grasp_parts infers each grasp's part from
geometry with part_rule "v1" or "v2". Returns the import summary's counts.)")
      .def(
          "export",
          [](const StoreHandle& h, const std::string& path, const std::string& format) -> py::object {
            const kg::RdfFormat f = FormatOf(format, path);
            std::string text;
            {
              py::gil_scoped_release nogil;
              std::shared_lock lock(h.mu);
              if (!path.empty()) ThrowIfError(kg::ExportRdfFile(*h.store, path, f));
              else text = Unwrap(kg::ExportRdfString(*h.store, f));
            }
            if (!path.empty()) return py::none();
            return py::str(text);
          },
          py::arg("path") = "", py::kw_only(), py::arg("format") = "",
          "Writes every triple to `path` (format from its extension, or format=) and returns None; without\n"
          "a path returns the text (Turtle unless format=\"ntriples\").")
      .def("__repr__", [](const StoreHandle& h) {
        const std::string where = h.store->location().empty() ? h.path : h.store->location();
        return "<cage.Store " + (where.empty() ? std::string("in memory") : where) + ">";
      });
}

}  // namespace cage::python
