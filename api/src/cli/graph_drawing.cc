// `cage graph export --format dot` and `cage graph draw`: the graph as graphviz DOT (the whole
// store, or a picture of one object, context, grasp or neighbourhood) and rendering it with the
// `dot` program (graphviz, installed by scripts/deps.sh) into SVG or PNG.
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <set>
#include <sstream>
#include <tuple>

#include "cage/kg/affordances.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "cli/cli_graph_internal.h"
#include "cli/commands.h"
#include "cli/node_text.h"
#include "cli/service_common.h"

extern char** environ;

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using kg::Term;
using kg::TripleStore;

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

}  // namespace

int RunExport(const std::string& path, std::string format, const std::string& out_path) {
  if (format.empty()) {
    if (out_path.size() > 4 && out_path.substr(out_path.size() - 4) == ".dot") format = "dot";
    else if (out_path.size() > 4 && out_path.substr(out_path.size() - 4) == ".ttl") format = "ttl";
    else format = "nt";
  }
  if (format != "nt" && format != "ttl" && format != "dot")
    return Fail("cage graph export", "unknown --format '" + format + "' (use nt, ttl or dot)", kExitUsage);
  auto store = LoadStore(path);
  if (!store.ok()) return Fail("cage graph export", store.status().ToString());
  std::string text;
  if (format == "dot") {
    text = WholeGraphDot(**store);
  } else {
    auto rdf = kg::ExportRdfString(**store, format == "ttl" ? kg::RdfFormat::kTurtle : kg::RdfFormat::kNTriples);
    if (!rdf.ok()) return Fail("cage graph export", rdf.status().ToString());
    text = std::move(*rdf);
  }
  if (out_path.empty() || out_path == "-") {
    std::cout << text;
    return kExitOk;
  }
  std::ofstream out(out_path, std::ios::binary);
  out << text;
  if (!out) return Fail("cage graph export", "cannot write " + out_path);
  std::cerr << "wrote " << (*store)->size() << " triples to " << out_path << " (" << format << ")\n";
  return kExitOk;
}

int RunDraw(const std::string& path, const std::string& node_text, const std::string& out_path, bool grasps) {
  std::string ext = fs::path(out_path).extension().string();
  if (ext != ".svg" && ext != ".png" && ext != ".dot")
    return Fail("cage graph draw", "--out must end in .svg, .png or .dot, got '" + out_path + "'", kExitUsage);
  auto store = LoadStore(path);
  if (!store.ok()) return Fail("cage graph draw", store.status().ToString());
  const TripleStore& s = **store;
  auto node = ResolveNode(s, node_text);
  if (!node.ok()) return Fail("cage graph draw", node.status().message());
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
    if (!out) return Fail("cage graph draw", "cannot write " + out_path);
  } else if (Status st = RunDot(dot, ext.substr(1), out_path); !st.ok()) {
    return Fail("cage graph draw", st.message());
  }
  std::cerr << "drew the " << what << " " << node->ToCompact() << " to " << out_path << "\n";
  return kExitOk;
}

}  // namespace cage::cli
