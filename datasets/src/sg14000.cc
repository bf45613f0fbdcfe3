// SG14000-R importer: three CSV files -> one validated kg::Batch.
//
// Every row is checked before anything is added to the batch, and the batch is applied only
// when all three files are clean, so a malformed row leaves the store untouched. Node names
// are deterministic, which makes a second import add nothing (the store keeps duplicates out).
#include "cage/datasets/sg14000.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "cage/datasets/csv.h"
#include "cage/datasets/grasp_parts.h"
#include "cage/kg/grasp_semantics.h"
#include "cage/kg/affordances.h"
#include "cage/kg/classes.h"
#include "cage/kg/vocabulary.h"

namespace cage::datasets {
namespace {

using kg::Batch;
using kg::Origin;
using kg::Provenance;
using kg::SourceLocation;
using kg::Term;
namespace vocab = kg::vocab;

constexpr int kEsfBins = 640;
constexpr const char* kObjectFeatureColumns[] = {
    "object_spherical_resemblance", "object_cylindrical_resemblance", "object_elongatedness_0",
    "object_elongatedness_1",       "object_volume",                  "object_opening"};

// Vocabulary local name of a dataset word: "has stuff" -> "has_stuff"; "" when not usable.
std::string LocalName(std::string_view word) {
  std::string out;
  for (char c : word) {
    if ((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_') out.push_back(c);
    else if (c >= 'A' && c <= 'Z') out.push_back(static_cast<char>(c - 'A' + 'a'));
    else if (c == ' ' || c == '-') out.push_back('_');
    else return "";
  }
  // Collapse runs and trim underscores so that "  has  stuff " is "has_stuff" too.
  std::string clean;
  for (char c : out)
    if (!(c == '_' && (clean.empty() || clean.back() == '_'))) clean.push_back(c);
  while (!clean.empty() && clean.back() == '_') clean.pop_back();
  return clean;
}

std::vector<std::string> SplitWords(std::string_view s) {
  std::vector<std::string> out;
  std::istringstream in{std::string(s)};
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

struct ObjectRow {
  int id = 0;
  int line = 0;
  std::string object_class, material, description;
  std::vector<std::string> affordances;  // local names, in file order
  std::vector<float> descriptor;         // kObjectFeatureColumns order
  std::vector<float> esf;
};

struct GraspRow {
  int object_id = 0, grasp_idx = 0, line = 0;
  std::vector<double> features;  // every column after grasp_idx, file order
  std::vector<bool> nan;         // which features were NaN in the file
};

struct LabelRow {
  int object_id = 0, grasp_idx = 0, line = 0, label = 0;
  std::string task, state;  // local names
};

Status CheckWidth(const CsvTable& t, const CsvRow& row) {
  if (row.cells.size() != t.header.size())
    return ParseError(t.Where(row) + ": expected " + std::to_string(t.header.size()) + " columns, got " +
                      std::to_string(row.cells.size()));
  return Status::Ok();
}

StatusOr<int> IntCell(const CsvTable& t, const CsvRow& row, int col) {
  auto v = ParseCsvInteger(row.cells[col]);
  if (!v || *v < 0 || *v > 1000000)
    return ParseError(t.Where(row) + ": column '" + t.header[col] + "': expected a non-negative integer, got '" +
                      row.cells[col] + "'");
  return static_cast<int>(*v);
}

StatusOr<double> RealCell(const CsvTable& t, const CsvRow& row, int col, bool allow_nan) {
  auto v = ParseCsvDouble(row.cells[col], allow_nan);
  if (!v)
    return ParseError(t.Where(row) + ": column '" + t.header[col] + "': expected a finite number, got '" +
                      row.cells[col] + "'");
  return *v;
}

StatusOr<std::string> WordCell(const CsvTable& t, const CsvRow& row, int col) {
  std::string name = LocalName(row.cells[col]);
  if (name.empty())
    return ParseError(t.Where(row) + ": column '" + t.header[col] + "': expected a word, got '" + row.cells[col] + "'");
  return name;
}

StatusOr<std::map<int, ObjectRow>> ReadObjects(const CsvTable& t) {
  CAGE_ASSIGN_OR_RETURN(int c_id, t.RequireColumn("object_id"));
  CAGE_ASSIGN_OR_RETURN(int c_class, t.RequireColumn("object_class"));
  CAGE_ASSIGN_OR_RETURN(int c_material, t.RequireColumn("material"));
  CAGE_ASSIGN_OR_RETURN(int c_parts, t.RequireColumn("part_affordances"));
  CAGE_ASSIGN_OR_RETURN(int c_desc, t.RequireColumn("description"));
  std::vector<int> c_features, c_esf;
  for (const char* name : kObjectFeatureColumns) {
    CAGE_ASSIGN_OR_RETURN(int c, t.RequireColumn(name));
    c_features.push_back(c);
  }
  for (int i = 0; i < kEsfBins; ++i) {
    CAGE_ASSIGN_OR_RETURN(int c, t.RequireColumn("object_esf_descriptor_" + std::to_string(i)));
    c_esf.push_back(c);
  }
  std::map<int, ObjectRow> out;
  for (const CsvRow& row : t.rows) {
    CAGE_RETURN_IF_ERROR(CheckWidth(t, row));
    ObjectRow o;
    o.line = row.line;
    CAGE_ASSIGN_OR_RETURN(o.id, IntCell(t, row, c_id));
    CAGE_ASSIGN_OR_RETURN(o.object_class, WordCell(t, row, c_class));
    CAGE_ASSIGN_OR_RETURN(o.material, WordCell(t, row, c_material));
    for (const std::string& w : SplitWords(row.cells[c_parts])) {
      std::string a = LocalName(w);
      if (a.empty()) return ParseError(t.Where(row) + ": column 'part_affordances': bad affordance '" + w + "'");
      o.affordances.push_back(a);
    }
    o.description = row.cells[c_desc];
    for (int c : c_features) {
      CAGE_ASSIGN_OR_RETURN(double v, RealCell(t, row, c, false));
      o.descriptor.push_back(static_cast<float>(v));
    }
    for (int c : c_esf) {
      CAGE_ASSIGN_OR_RETURN(double v, RealCell(t, row, c, false));
      o.esf.push_back(static_cast<float>(v));
    }
    if (out.count(o.id)) return ParseError(t.Where(row) + ": duplicate object_id " + std::to_string(o.id));
    out.emplace(o.id, std::move(o));
  }
  return out;
}

StatusOr<std::map<std::pair<int, int>, GraspRow>> ReadGrasps(const CsvTable& t, const std::map<int, ObjectRow>& objects) {
  CAGE_ASSIGN_OR_RETURN(int c_obj, t.RequireColumn("object_id"));
  CAGE_ASSIGN_OR_RETURN(int c_idx, t.RequireColumn("grasp_idx"));
  if (c_obj != 0 || c_idx != 1)
    return ParseError(t.file + ":" + std::to_string(t.header_line) + ": expected object_id, grasp_idx as the first columns");
  for (const char* name : {"grasp_relative_position_0", "grasp_relative_position_1", "grasp_relative_position_2",
                           "grasp_opening_angle", "grasp_opening_distance"}) {
    CAGE_ASSIGN_OR_RETURN(int c, t.RequireColumn(name));
    (void)c;
  }
  std::map<std::pair<int, int>, GraspRow> out;
  for (const CsvRow& row : t.rows) {
    CAGE_RETURN_IF_ERROR(CheckWidth(t, row));
    GraspRow g;
    g.line = row.line;
    CAGE_ASSIGN_OR_RETURN(g.object_id, IntCell(t, row, c_obj));
    CAGE_ASSIGN_OR_RETURN(g.grasp_idx, IntCell(t, row, c_idx));
    if (!objects.count(g.object_id))
      return ParseError(t.Where(row) + ": unknown object_id " + std::to_string(g.object_id) + " (not in objects.csv)");
    for (size_t c = 2; c < row.cells.size(); ++c) {
      CAGE_ASSIGN_OR_RETURN(double v, RealCell(t, row, static_cast<int>(c), /*allow_nan=*/true));
      g.nan.push_back(std::isnan(v));
      g.features.push_back(v);
    }
    auto key = std::make_pair(g.object_id, g.grasp_idx);
    if (out.count(key))
      return ParseError(t.Where(row) + ": duplicate grasp (" + std::to_string(g.object_id) + ", " +
                        std::to_string(g.grasp_idx) + ")");
    out.emplace(key, std::move(g));
  }
  return out;
}

StatusOr<std::vector<LabelRow>> ReadLabels(const CsvTable& t, const std::map<int, ObjectRow>& objects,
                                           const std::map<std::pair<int, int>, GraspRow>& grasps) {
  CAGE_ASSIGN_OR_RETURN(int c_obj, t.RequireColumn("object_id"));
  CAGE_ASSIGN_OR_RETURN(int c_idx, t.RequireColumn("grasp_idx"));
  CAGE_ASSIGN_OR_RETURN(int c_task, t.RequireColumn("task"));
  CAGE_ASSIGN_OR_RETURN(int c_state, t.RequireColumn("state"));
  CAGE_ASSIGN_OR_RETURN(int c_label, t.RequireColumn("label"));
  std::vector<LabelRow> out;
  std::map<std::tuple<std::string, int, std::string, int>, int> seen;  // -> line
  for (const CsvRow& row : t.rows) {
    CAGE_RETURN_IF_ERROR(CheckWidth(t, row));
    LabelRow l;
    l.line = row.line;
    CAGE_ASSIGN_OR_RETURN(l.object_id, IntCell(t, row, c_obj));
    CAGE_ASSIGN_OR_RETURN(l.grasp_idx, IntCell(t, row, c_idx));
    CAGE_ASSIGN_OR_RETURN(l.task, WordCell(t, row, c_task));
    CAGE_ASSIGN_OR_RETURN(l.state, WordCell(t, row, c_state));
    auto label = ParseCsvInteger(row.cells[c_label]);
    if (!label || *label < -1 || *label > 1)
      return ParseError(t.Where(row) + ": column 'label': expected -1, 0 or 1, got '" + row.cells[c_label] + "'");
    l.label = static_cast<int>(*label);
    if (!objects.count(l.object_id))
      return ParseError(t.Where(row) + ": unknown object_id " + std::to_string(l.object_id) + " (not in objects.csv)");
    if (!grasps.count({l.object_id, l.grasp_idx}))
      return ParseError(t.Where(row) + ": unknown grasp (" + std::to_string(l.object_id) + ", " +
                        std::to_string(l.grasp_idx) + ") (not in grasps.csv)");
    auto [it, inserted] = seen.emplace(std::make_tuple(l.task, l.object_id, l.state, l.grasp_idx), l.line);
    if (!inserted)
      return ParseError(t.Where(row) + ": duplicate label for this (task, object, state, grasp); first at line " +
                        std::to_string(it->second));
    out.push_back(std::move(l));
  }
  return out;
}

// Class defaults for objects that list no parts: the most frequent part-affordance set among the
// other objects of the class (ties broken by the lexicographically smallest set, so the choice
// is deterministic). Classes where no object lists parts get no defaults.
std::map<std::string, std::vector<std::string>> ClassDefaults(const std::map<int, ObjectRow>& objects) {
  std::map<std::string, std::map<std::vector<std::string>, int>> counts;
  for (const auto& [id, o] : objects) {
    if (o.affordances.empty()) continue;
    std::vector<std::string> set = o.affordances;
    std::sort(set.begin(), set.end());
    set.erase(std::unique(set.begin(), set.end()), set.end());
    ++counts[o.object_class][set];
  }
  std::map<std::string, std::vector<std::string>> out;
  for (const auto& [cls, sets] : counts) {
    const std::vector<std::string>* best = nullptr;
    int best_count = 0;
    for (const auto& [set, n] : sets)  // map order = lexicographic, so '>' keeps the smallest on ties
      if (n > best_count) best = &set, best_count = n;
    if (best) out[cls] = *best;
  }
  return out;
}

// NaN imputation: the mean of the same column over the object's grasps that have a value there,
// falling back to the column mean over all grasps, then 0.
size_t ImputeNans(std::map<std::pair<int, int>, GraspRow>& grasps) {
  size_t imputed = 0;
  std::map<std::pair<int, size_t>, std::pair<double, int>> per_object;  // (object, column) -> sum, n
  std::map<size_t, std::pair<double, int>> per_column;
  for (const auto& [key, g] : grasps)
    for (size_t c = 0; c < g.features.size(); ++c)
      if (!g.nan[c]) {
        auto& a = per_object[{g.object_id, c}];
        a.first += g.features[c], ++a.second;
        auto& b = per_column[c];
        b.first += g.features[c], ++b.second;
      }
  for (auto& [key, g] : grasps)
    for (size_t c = 0; c < g.features.size(); ++c)
      if (g.nan[c]) {
        auto a = per_object[{g.object_id, c}];
        auto b = per_column[c];
        g.features[c] = a.second > 0 ? a.first / a.second : (b.second > 0 ? b.first / b.second : 0.0);
        ++imputed;
      }
  return imputed;
}

}  // namespace

std::string Sg14000ObjectNode(int object_id) { return "sg14000_obj_" + std::to_string(object_id); }
std::string Sg14000GraspNode(int object_id, int grasp_idx) {
  return Sg14000ObjectNode(object_id) + "_grasp_" + std::to_string(grasp_idx);
}
std::string Sg14000ContextNode(const std::string& task, int object_id, const std::string& state) {
  return "sg14000_ctx_" + LocalName(task) + "_" + std::to_string(object_id) + "_" + LocalName(state);
}
std::string Sg14000PartNode(int object_id, int part_idx) {
  return Sg14000ObjectNode(object_id) + "_part_" + std::to_string(part_idx);
}
std::string Sg14000TypicalPartNode(const std::string& object_class, int part_idx) {
  return "sg14000_" + LocalName(object_class) + "_typical_part_" + std::to_string(part_idx);
}
std::string Sg14000LabelNode(const std::string& task, int object_id, const std::string& state, int grasp_idx) {
  return "sg14000_label_" + LocalName(task) + "_" + std::to_string(object_id) + "_" + LocalName(state) + "_" +
         std::to_string(grasp_idx);
}

std::string Sg14000ImportSummary::ToString() const {
  std::ostringstream s;
  s << objects << " objects, " << contexts << " contexts, " << grasps << " grasps, " << labels << " labels (-1: "
    << labels_not_suitable << ", 0: " << labels_neutral << ", 1: " << labels_suitable << "); " << nan_values_imputed
    << " NaN feature values imputed; " << grasp_parts_assigned << " grasps assigned to parts; "
    << grasp_semantics_facts << " shape and grasp-site facts derived; " << ontology_triples
    << " affordance-ontology triples; " << class_ontology_triples << " class-ontology triples; " << triples_added
    << " triples added, " << triples_unchanged << " unchanged";
  return s.str();
}

StatusOr<Sg14000ImportSummary> ImportSg14000(kg::TripleStore& store, const Sg14000ImportOptions& options) {
  const std::string dir = options.dir.empty() ? "." : options.dir;
  // Each file's cells are parsed into rows and dropped before the next file is read: held
  // together while the batch is built they were a third of a large import's peak memory.
  std::map<int, ObjectRow> objects;
  std::map<std::pair<int, int>, GraspRow> grasps;
  std::vector<LabelRow> labels;
  {
    CAGE_ASSIGN_OR_RETURN(CsvTable table, ReadCsvFile(dir + "/objects.csv"));
    CAGE_ASSIGN_OR_RETURN(objects, ReadObjects(table));
  }
  {
    CAGE_ASSIGN_OR_RETURN(CsvTable table, ReadCsvFile(dir + "/grasps.csv"));
    CAGE_ASSIGN_OR_RETURN(grasps, ReadGrasps(table, objects));
  }
  {
    CAGE_ASSIGN_OR_RETURN(CsvTable table, ReadCsvFile(dir + "/labels.csv"));
    CAGE_ASSIGN_OR_RETURN(labels, ReadLabels(table, objects, grasps));
  }

  Sg14000ImportSummary summary;
  summary.nan_values_imputed = ImputeNans(grasps);

  Batch batch;
  // At most (the code below): an object's 8 facts and 3 per part, a grasp's 5 and its site facts
  // (kg::AddGraspSemanticsFacts, 7) and part, a label's 4 and its context's 4, the ontologies.
  batch.Reserve(objects.size() * 32 + grasps.size() * 16 + labels.size() * 8 + 4096);
  const Term type = vocab::Type();
  const Provenance from_objects{Origin::kAsserted, "sg14000:objects.csv"};
  const Provenance from_grasps{Origin::kAsserted, "sg14000:grasps.csv"};
  const Provenance from_labels{Origin::kAsserted, "sg14000:labels.csv"};
  const Provenance class_default{Origin::kInferred, "rule:sg14000-class-default(most frequent part-affordance set "
                                                    "of the class's other objects in objects.csv)"};
  auto N = [](std::string_view local) { return vocab::Node(local); };
  auto add = [&](const std::string& s, std::string_view p, Term o, const Provenance& prov, const std::string& file,
                 int line) { batch.Add(N(s), N(p), std::move(o), prov, SourceLocation{file, line}); };
  auto add_type = [&](const std::string& s, std::string_view cls, const Provenance& prov, const std::string& file,
                      int line) { batch.Add(N(s), type, N(cls), prov, SourceLocation{file, line}); };

  // Vocabulary individuals: typed where first seen.
  std::set<std::string> typed;
  auto declare = [&](const std::string& local, std::string_view cls, const Provenance& prov, const std::string& file,
                     int line) {
    if (typed.insert(local).second) add_type(local, cls, prov, file, line);
  };

  // Objects, classes, materials, parts.
  const std::string of = "objects.csv";
  for (const auto& [id, o] : objects) {
    const std::string obj = Sg14000ObjectNode(id);
    declare(o.object_class, vocab::kObjectClass, from_objects, of, o.line);
    declare(o.material, vocab::kMaterial, from_objects, of, o.line);
    add_type(obj, vocab::kObject, from_objects, of, o.line);
    add(obj, vocab::kInstanceOf, N(o.object_class), from_objects, of, o.line);
    add(obj, vocab::kMaterialP, N(o.material), from_objects, of, o.line);
    add(obj, vocab::kDescription, Term::String(o.description), from_objects, of, o.line);
    add(obj, vocab::kSource, Term::String("sg14000"), from_objects, of, o.line);
    add(obj, vocab::kDescriptor, Term::FloatVector(o.descriptor), from_objects, of, o.line);
    add(obj, vocab::kEsf, Term::FloatVector(o.esf), from_objects, of, o.line);
    for (size_t k = 0; k < o.affordances.size(); ++k) {
      const std::string part = Sg14000PartNode(id, static_cast<int>(k));
      declare(o.affordances[k], vocab::kAffordance, from_objects, of, o.line);
      add_type(part, vocab::kPart, from_objects, of, o.line);
      add(part, vocab::kAffordanceP, N(o.affordances[k]), from_objects, of, o.line);
      add(obj, vocab::kHasPart, N(part), from_objects, of, o.line);
    }
    ++summary.objects;
  }
  const auto defaults = ClassDefaults(objects);
  for (const auto& [cls, affordances] : defaults) {
    bool needed = false;
    int line = 0;
    for (const auto& [id, o] : objects)
      if (o.object_class == cls && o.affordances.empty()) needed = true, line = line ? line : o.line;
    if (!needed) continue;
    for (size_t k = 0; k < affordances.size(); ++k) {
      const std::string part = Sg14000TypicalPartNode(cls, static_cast<int>(k));
      add_type(part, vocab::kPart, class_default, of, line);
      add(part, vocab::kAffordanceP, N(affordances[k]), class_default, of, line);
      add(cls, vocab::kTypicalPart, N(part), class_default, of, line);
    }
  }

  // Grasps.
  const std::string gf = "grasps.csv";
  for (const auto& [key, g] : grasps) {
    const std::string node = Sg14000GraspNode(g.object_id, g.grasp_idx);
    add_type(node, vocab::kGrasp, from_grasps, gf, g.line);
    add(node, vocab::kGraspOf, N(Sg14000ObjectNode(g.object_id)), from_grasps, gf, g.line);
    add(node, vocab::kGraspIndex, Term::Integer(g.grasp_idx), from_grasps, gf, g.line);
    std::vector<float> d(g.features.begin(), g.features.end());
    add(node, vocab::kDescriptor, Term::FloatVector(std::move(d)), from_grasps, gf, g.line);
    size_t nans = std::count(g.nan.begin(), g.nan.end(), true);
    if (nans > 0) {
      add(node, vocab::kDescription,
          Term::String("sg14000: " + std::to_string(nans) +
                       " NaN descriptor values in grasps.csv imputed with the mean of the object's other grasps"),
          from_grasps, gf, g.line);
    }
    ++summary.grasps;
  }

  // Tasks, states, contexts, labels.
  const std::string lf = "labels.csv";
  std::set<std::string> contexts;
  for (const LabelRow& l : labels) {
    declare(l.task, vocab::kTask, from_labels, lf, l.line);
    declare(l.state, vocab::kState, from_labels, lf, l.line);
    const std::string ctx = Sg14000ContextNode(l.task, l.object_id, l.state);
    if (contexts.insert(ctx).second) {
      add_type(ctx, vocab::kContext, from_labels, lf, l.line);
      add(ctx, vocab::kTaskP, N(l.task), from_labels, lf, l.line);
      add(ctx, vocab::kStateP, N(l.state), from_labels, lf, l.line);
      add(ctx, vocab::kObjectP, N(Sg14000ObjectNode(l.object_id)), from_labels, lf, l.line);
      ++summary.contexts;
    }
    const std::string label = Sg14000LabelNode(l.task, l.object_id, l.state, l.grasp_idx);
    add_type(label, vocab::kLabel, from_labels, lf, l.line);
    add(label, vocab::kContextP, N(ctx), from_labels, lf, l.line);
    add(label, vocab::kGraspP, N(Sg14000GraspNode(l.object_id, l.grasp_idx)), from_labels, lf, l.line);
    add(label, vocab::kLabelValue, Term::Integer(l.label), from_labels, lf, l.line);
    ++summary.labels;
    if (l.label == vocab::kNotSuitable) ++summary.labels_not_suitable;
    else if (l.label == vocab::kNeutral) ++summary.labels_neutral;
    else ++summary.labels_suitable;
  }

  // Shape and grasp-site facts, and grasp -> part, from geometry only (labels are not passed in).
  if (options.derive_grasp_semantics || options.assign_grasp_parts) {
    for (const auto& [id, o] : objects) {
      std::vector<GraspGeometry> geometry;
      std::vector<const GraspRow*> rows;
      std::vector<Term> grasp_nodes;
      // The object's grasps: one range of the map, keyed (object, grasp) (a scan of every grasp
      // per object made the import quadratic: 2 * 10^8 steps at SG14000-R x100).
      for (auto it = grasps.lower_bound({id, std::numeric_limits<int>::min()}); it != grasps.end() && it->first.first == id; ++it)
        if (const GraspRow& g = it->second; g.object_id == id) {
          GraspGeometry gg;
          for (int a = 0; a < 3; ++a) gg.relative_position[a] = g.features[a];
          gg.opening_angle = g.features[3];
          gg.opening_distance = g.features[4];
          geometry.push_back(gg);
          rows.push_back(&g);
          grasp_nodes.push_back(N(Sg14000GraspNode(id, g.grasp_idx)));
        }
      const std::string where = of + ":" + std::to_string(o.line);
      auto shape = kg::ShapeDescriptor::FromSg14000(o.descriptor);
      if (!shape.ok()) return shape.status().WithContext(where);
      auto semantics = kg::DeriveGraspSemantics(*shape, geometry);
      if (!semantics.ok()) return semantics.status().WithContext(where);
      if (options.derive_grasp_semantics) {
        const size_t before = batch.size();
        kg::AddGraspSemanticsFacts(*semantics, N(Sg14000ObjectNode(id)), grasp_nodes, SourceLocation{of, o.line}, &batch);
        for (size_t i = before; i < batch.size(); ++i)
          if (batch.predicate(batch.ops()[i]) != type) ++summary.grasp_semantics_facts;
      }
      if (!options.assign_grasp_parts) continue;

      std::vector<std::string> part_nodes, affordances = o.affordances;
      for (size_t k = 0; k < o.affordances.size(); ++k) part_nodes.push_back(Sg14000PartNode(id, static_cast<int>(k)));
      if (affordances.empty()) {
        auto it = defaults.find(o.object_class);
        if (it == defaults.end()) continue;
        affordances = it->second;
        for (size_t k = 0; k < affordances.size(); ++k)
          part_nodes.push_back(Sg14000TypicalPartNode(o.object_class, static_cast<int>(k)));
      }
      std::vector<int> assignment;
      if (options.grasp_part_rule == GraspPartRule::kSiteV2) {
        assignment = kg::AssignPartsBySite(affordances, *semantics);
      } else {
        auto v1 = AssignGraspParts(ObjectGeometry{o.object_class, affordances, o.descriptor}, geometry);
        if (!v1.ok()) return v1.status().WithContext(where);
        assignment = std::move(*v1);
      }
      const Provenance inferred{Origin::kInferred, "rule:" + std::string(GraspPartRuleName(options.grasp_part_rule))};
      for (size_t i = 0; i < rows.size(); ++i) {
        int part = assignment[i];
        if (part < 0) continue;
        add(Sg14000GraspNode(id, rows[i]->grasp_idx), vocab::kOnPart, N(part_nodes[part]), inferred, gf,
            rows[i]->line);
        ++summary.grasp_parts_assigned;
      }
    }
  }

  // The affordance ontology, so that parts written later in other words (a perceived mug's
  // handle) are read in the same vocabulary as SG14000-R's (kg/affordances.h).
  kg::AddAffordanceOntology(&batch);
  summary.ontology_triples = kg::AffordanceOntology().size();
  // The class ontology: each class's WordNet 3.0 hypernyms (kg/classes.h).
  kg::AddClassOntology(&batch);
  summary.class_ontology_triples = kg::ClassOntology().size();

  kg::ApplySummary applied;
  CAGE_RETURN_IF_ERROR(store.Apply(batch, &applied));
  summary.triples_added = applied.added;
  summary.triples_unchanged = applied.unchanged;
  return summary;
}

}  // namespace cage::datasets
