// The readable form of rank and explain replies (service_common.h): the context's shared steps,
// one row per ranked grasp, and each grasp's trace, full or brief. Display only: the structured
// fields are what the wire carries.
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "cage/embeddings/rank_request.h"
#include "cage/kg/format.h"
#include "cage/kg/vocabulary.h"
#include "cli/service_common.h"

namespace cage::cli {

namespace {

std::string Short(std::string_view term) { return std::string(kg::vocab::LocalName(term)); }

std::string Signed(double x) { return Fixed(x, 2, /*sign=*/true); }

// One trace step as a sentence (the structured fields are on the wire; this is only display).
std::string StepLine(const embeddings::TraceStep& s) {
  const std::string text(s.text);
  if (s.kind == "fact") {
    return "fact       " + Short(s.subject) + " " + Short(s.predicate) + " " + Short(s.object) +
           (text.empty() ? "" : "   [" + text + "]");
  }
  if (s.kind == "wide") return "learned    " + Signed(s.weight) + "  " + (s.subject.empty() ? text : std::string(s.subject));
  if (s.kind == "deep") return "network    " + text;
  if (s.kind == "part") {
    return "part       without " + Short(s.subject) + " (" + std::string(s.predicate) +
           (s.object.empty() ? "" : ", " + std::string(s.object)) + "): " + text;
  }
  if (s.kind == "precedent") return "precedent  " + text + (s.subject.empty() ? "" : "   [" + Short(s.subject) + "]");
  if (s.kind == "oov") return "unknown    " + text;
  if (s.kind == "reject") return (s.text.find("not rejected") != std::string_view::npos ? "not rejected " : "rejected   ") + text;
  if (s.kind == "unfamiliar") return "unfamiliar " + text;
  return PadRight(s.kind, 10) + " " +
         (text.empty() ? std::string(s.subject) + " " + std::string(s.predicate) + " " + std::string(s.object) : text);
}

}  // namespace

std::string FormatTrace(const embeddings::RankedGrasp& grasp, const std::string& indent) {
  std::string out;
  if (!grasp.trace.summary.empty()) out += indent + std::string(grasp.trace.summary) + "\n";
  for (const embeddings::TraceStep& s : grasp.trace.steps) out += indent + "  " + StepLine(s) + "\n";
  return out;
}

std::string FormatTraceBrief(const embeddings::RankedGrasp& grasp, const std::string& indent) {
  std::string out;
  if (!grasp.trace.summary.empty()) out += indent + std::string(grasp.trace.summary) + "\n";
  std::vector<std::string> wide, facts, precedents, other, reasons, contrast;
  std::string deep, versus;
  for (const embeddings::TraceStep& s : grasp.trace.steps) {
    if (s.kind == "reason") {
      if (s.subject != "log-odds(suitable)") reasons.emplace_back(s.text);
    } else if (s.kind == "contrast") {
      if (s.predicate == "log-odds difference") versus = s.text;
      else contrast.emplace_back(s.text);
    } else if (s.kind == "wide") {
      wide.push_back(std::string(s.subject) + " " + Signed(s.weight));
    } else if (s.kind == "fact") {
      facts.push_back(Short(s.subject) + " " + Short(s.predicate) + " " + Short(s.object));
    } else if (s.kind == "precedent") {
      precedents.emplace_back(s.text);
    } else if (s.kind == "deep") {
      deep = s.text;
    } else if (s.kind == "oov" || s.kind == "reject") {
      other.emplace_back(s.text);
    }
  }
  auto join = [](const std::vector<std::string>& v, size_t max) {
    std::string r;
    for (size_t i = 0; i < v.size() && i < max; ++i) r += (i ? "; " : "") + v[i];
    if (v.size() > max) r += "; ... (" + std::to_string(v.size()) + " in all)";
    return r;
  };
  if (!reasons.empty()) out += indent + "  why (shares of the log-odds of p(suitable)): " + join(reasons, 3) + "\n";
  if (!versus.empty()) {
    out += indent + "  " + versus + ":\n";
    for (const auto& c : contrast) out += indent + "    " + c + "\n";
  }
  if (!wide.empty()) out += indent + "  strongest learned terms: " + join(wide, 3) + "\n";
  if (!deep.empty()) out += indent + "  network: " + deep + "\n";
  if (!precedents.empty()) {
    // Precedents are usually alike: say each distinct one once, with its count.
    std::map<std::string, int> count;
    std::vector<std::string> order;
    for (const auto& p : precedents) {
      if (count[p]++ == 0) order.push_back(p);
    }
    std::vector<std::string> shown;
    for (const auto& p : order) shown.push_back(p + (count[p] > 1 ? " (x" + std::to_string(count[p]) + ")" : ""));
    out += indent + "  similar labelled grasps: " + join(shown, 2) + "\n";
  }
  if (!facts.empty()) out += indent + "  graph facts used: " + join(facts, 4) + "\n";
  for (const auto& o : other) out += indent + "  " + o + "\n";
  return out;
}

std::string FormatContextSteps(const std::vector<embeddings::TraceStep>& steps, const std::string& indent) {
  std::vector<std::string> facts, other;
  for (const embeddings::TraceStep& s : steps) {
    if (s.kind == "fact") {
      facts.push_back(Short(s.subject) + " " + Short(s.predicate) + " " + Short(s.object));
    } else {
      other.emplace_back(s.text);
    }
  }
  std::string out;
  if (!facts.empty()) {
    // Every fact once, wrapped at about 100 columns.
    const std::string head = indent + "graph facts of the context (shared by every grasp): ";
    const std::string cont(indent.size() + 2, ' ');
    std::string line = head;
    for (size_t i = 0; i < facts.size(); ++i) {
      const std::string item = facts[i] + (i + 1 < facts.size() ? ";" : "");
      if (i > 0 && line.size() + 1 + item.size() > 100) {
        out += line + "\n";
        line = cont + item;
      } else {
        line += (i > 0 ? " " : "") + item;
      }
    }
    out += line + "\n";
  }
  for (const auto& o : other) out += indent + o + "\n";
  return out;
}

std::string FormatRankReply(const embeddings::RankRequest& request, const embeddings::RankReply& reply) {
  // Each ranked grasp names its part (a stored grasp's cage:onPart, an inline one's part id).
  size_t id_width = 5, part_width = 10;
  for (const auto& g : reply.grasps) {
    id_width = std::max(id_width, g.id.size());
    part_width = std::max(part_width, std::max<size_t>(g.part.size(), 1));
  }
  std::string out = FormatContextSteps(reply.context_steps, "  ");
  out += "  rank  " + PadRight("grasp", id_width) + "  " + PadRight("part", part_width) +
                    "  p(suitable)  p(neutral)  p(not suitable)\n";
  for (size_t i = 0; i < reply.grasps.size(); ++i) {
    const auto& g = reply.grasps[i];
    char rank[16];
    std::snprintf(rank, sizeof rank, "%6d", g.rank);
    out += std::string(rank) + "  " + PadRight(g.id, id_width) + "  " + PadRight(g.part.empty() ? "-" : g.part, part_width) + "  " +
           PadRight("   " + Fixed(g.p_suitable, 3), 11) + "  " + PadRight("  " + Fixed(g.p_neutral, 3), 10) + "  " +
           "   " + Fixed(g.p_not_suitable, 3) + "\n";
    if (!g.trace.steps.empty() || !g.trace.summary.empty()) out += FormatTraceBrief(g, "        ");
  }
  if (reply.rejected) {
    out += "  REJECTED: no candidate reaches p(suitable) >= " + Fixed(request.reject_threshold, 2) +
           " in this context; do not grasp.\n";
  } else if (!reply.grasps.empty() && (embeddings::RanksStoredGrasps(request) || !reply.grasps.front().frame.empty())) {
    out += "  best: " + FormatPose(reply.grasps.front()) + "\n";
  }
  if (!reply.model_version.empty()) out += "  model " + reply.model_version + "\n";
  return out;
}

std::string FormatPose(const embeddings::RankedGrasp& g) {
  if (!g.has_pose) return g.id + " (no pose stored)";
  auto num = [](double x) { return Fixed(x, 4); };
  return g.id + " at position (" + num(g.position[0]) + ", " + num(g.position[1]) + ", " + num(g.position[2]) +
         ") m, orientation w x y z (" + num(g.orientation[0]) + ", " + num(g.orientation[1]) + ", " +
         num(g.orientation[2]) + ", " + num(g.orientation[3]) + ")" + (g.frame.empty() ? "" : " in frame " + g.frame);
}

}  // namespace cage::cli
