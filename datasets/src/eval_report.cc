// Text table, JSON and SVG renderings of an EvalReport.
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <algorithm>
#include <functional>
#include <map>
#include <sstream>

#include "cage/datasets/evaluation.h"
#include "cage/kg/format.h"

namespace cage::datasets {
namespace {

const char* ProtocolTitle(Protocol p) {
  switch (p) {
    case Protocol::kContext: return "context-aware";
    case Protocol::kInstance: return "object instance";
    case Protocol::kClass: return "object class";
    case Protocol::kClassAllTasks: return "object class (all tasks)";
    case Protocol::kTrainTest: return "train -> test";
  }
  return "?";
}

std::string PValue(const TTestResult& t) {
  if (t.n == 0) return "best base";
  char buf[64];
  if (t.p_value < 1e-4) std::snprintf(buf, sizeof buf, "p=%.1e", t.p_value);
  else std::snprintf(buf, sizeof buf, "p=%.4f", t.p_value);
  return buf;
}

std::string MethodTitle(const std::string& m) {
  if (m == "wd") return "Wide&Deep (CAGE)";
  if (m == "no_head") return "  network alone";
  if (m == "wide") return "  wide only";
  if (m == "deep") return "  deep only";
  if (m == "no_state") return "  without state";
  if (m == "no_task") return "  without task";
  if (m == "no_pooling") return "  without part pooling";
  if (m == "no_dense") return "  without dense descr.";
  if (m == "lr") return "LR (linear probe)";
  if (m == "ft") return "FT (frequency table)";
  if (m == "vf") return "VF (visual k-NN)";
  if (m == "ca") return "CA (random)";
  return m;
}

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '&') out += "&amp;";
    else if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else out.push_back(c);
  }
  return out;
}

// One method x protocol table: a header row of protocol titles (+ `title_suffix`), a rule, and
// one row per method whose cells are `cell(result)` ("-" where a method has no result).
std::string MethodTable(const EvalReport& report, const std::string& title_suffix,
                        const std::function<std::string(const MethodResult&)>& cell) {
  const auto& o = report.options;
  const size_t w0 = 24, w = 30;
  std::ostringstream s;
  s << PadRight("method", w0);
  for (Protocol p : o.protocols) s << " | " << PadRight(std::string(ProtocolTitle(p)) + title_suffix, w);
  s << "\n" << std::string(w0, '-');
  for (size_t i = 0; i < o.protocols.size(); ++i) s << "-+-" << std::string(w, '-');
  s << "\n";
  for (const auto& m : o.methods) {
    s << PadRight(MethodTitle(m), w0);
    for (Protocol p : o.protocols) {
      const MethodResult* r = report.Find(p, m);
      s << " | " << PadRight(r ? cell(*r) : "-", w);
    }
    s << "\n";
  }
  return s.str();
}

}  // namespace

std::string FormatReportTable(const EvalReport& report) {
  const auto& o = report.options;
  std::ostringstream s;
  s << "Evaluation: " << report.contexts << " contexts, " << report.examples << " labelled grasps; splits:";
  for (const auto& [p, seeds] : report.split_seeds) {
    s << " " << ProtocolName(p) << " " << seeds.size();
    if (!IsClassProtocol(p)) continue;
    size_t with_map = 0;  // depends on the labels only: the same for every method
    if (const MethodResult* r = report.Find(p, o.methods.front()))
      for (const auto& split : r->splits) with_map += split.contexts > 0;
    s << " (" << ClassTrainingName(p == Protocol::kClass ? o.split.class_training : ClassTraining::kAllTasks) << ", "
      << with_map << " with a suitable grasp)";
  }
  s << "; seed " << o.split.seed << "\n";
  s << "Wide&Deep: " << o.model.Summary() << " (model seed = split seed)\n";
  if (!o.candidates.empty()) {
    s << "Nested selection on";
    for (Protocol p : o.nested_protocols)
      if (std::find(o.protocols.begin(), o.protocols.end(), p) != o.protocols.end()) s << " " << ProtocolName(p);
    s << " (leave-one-class-out inside each split's training classes), candidates:\n";
    for (const auto& c : o.candidates) s << "  " << c.name << ": " << c.options.Summary() << "\n";
  }
  for (const auto& gap : report.vocabulary_gaps) {
    s << "Test vocabulary unseen in training: " << gap.field << " ";
    for (size_t i = 0; i < gap.values.size(); ++i) s << (i ? ", " : "") << gap.values[i];
    s << " (" << gap.contexts << " test contexts, out of vocabulary for the model)\n";
  }
  s << "Positive MAP (HEADLINE: contexts without a suitable grasp left out, as the release's code), mean ± std over\n"
       "splits, p = paired two-sided t-test vs the best baseline of the protocol:\n\n";
  s << MethodTable(report, "", [](const MethodResult& r) {
    return Fixed(r.map.mean, 4) + " ± " + Fixed(r.map.std, 4) + " (" + PValue(r.vs_best_baseline) + ")";
  });
  s << "\nSecondary metrics (mean over splits): MAPn = positive MAP with the paper's rule (neutral grasps\n"
       "are the relevant ones in contexts without a suitable grasp), negMAP = unsuitable grasps ranked by\n"
       "p(not suitable), hit@1 = top grasp suitable:\n\n";
  s << MethodTable(report, " MAPn/negMAP/hit@1", [](const MethodResult& r) {
    return Fixed(r.map_neutral.mean, 3) + " / " + Fixed(r.negative_map.mean, 3) + " / " + Fixed(r.hit_at_1.mean, 3);
  });
  s << "\nCalibration and rejection (mean over splits): ECE = expected calibration error of p(suitable)\n"
       "(10 bins), false rej. = share of the test contexts with a suitable grasp that the reject option\n"
       "(every p(suitable) < 0.01) would reject:\n\n";
  s << MethodTable(report, " ECE / false rej.", [](const MethodResult& r) {
    return Fixed(r.ece.mean, 3) + " / " + Fixed(100 * r.false_rejection.mean, 1) + " %";
  });
  s << "\nPaired two-sided t-test over test contexts (each context's AP vs the best baseline's, all splits'\n"
       "contexts pooled; n = pairs):\n\n";
  s << MethodTable(report, " per context", [](const MethodResult& r) {
    if (r.vs_best_baseline_contexts.n == 0) return std::string("best base");
    return PValue(r.vs_best_baseline_contexts) + " (n=" + std::to_string(r.vs_best_baseline_contexts.n) +
           (r.vs_best_baseline_contexts.mean_difference >= 0 ? ", +" : ", ") +
           Fixed(r.vs_best_baseline_contexts.mean_difference, 3) + ")";
  });
  for (Protocol p : o.protocols) {
    if (!IsClassProtocol(p) && p != Protocol::kTrainTest) continue;
    std::vector<std::string> classes;
    for (const auto& r : report.results)
      if (r.protocol == p)
        for (const auto& [cls, v] : r.class_map)
          if (std::find(classes.begin(), classes.end(), cls) == classes.end()) classes.push_back(cls);
    std::sort(classes.begin(), classes.end());
    if (classes.empty()) continue;
    s << "\n" << ProtocolTitle(p) << ": headline MAP per " << (p == Protocol::kTrainTest ? "test" : "held-out")
      << " class (mean over the class's " << (p == Protocol::kClass ? "cells" : "splits") << "; mean = over classes):\n\n";
    const size_t w0 = 24, w = 9;
    s << PadRight("method", w0);
    for (const auto& c : classes) s << " | " << PadRight(c.empty() ? "(none)" : c, w);
    s << " | " << PadRight("mean", w) << "\n" << std::string(w0, '-');
    for (size_t i = 0; i <= classes.size(); ++i) s << "-+-" << std::string(w, '-');
    s << "\n";
    for (const auto& m : o.methods) {
      const MethodResult* r = report.Find(p, m);
      if (!r) continue;
      s << PadRight(MethodTitle(m), w0);
      double sum = 0;
      size_t n = 0;
      for (const auto& c : classes) {
        auto it = std::find_if(r->class_map.begin(), r->class_map.end(), [&](const auto& e) { return e.first == c; });
        if (it == r->class_map.end()) {
          s << " | " << PadRight("-", w);
          continue;
        }
        s << " | " << PadRight(Fixed(it->second.mean, 4), w);
        sum += it->second.mean, ++n;
      }
      s << " | " << PadRight(n ? Fixed(sum / n, 4) : "-", w) << "\n";
    }
  }
  for (Protocol p : o.protocols) {
    const MethodResult* r = report.Find(p, "wd");
    if (!r || r->selected.empty()) continue;
    std::map<std::string, size_t> counts;
    for (const auto& name : r->selected) ++counts[name.empty() ? "(none)" : name];
    s << "\nNested selection, " << ProtocolName(p) << ":";
    for (const auto& [name, n] : counts) s << " " << name << " " << n << ";";
    s << "\n";
  }
  s << "\nBest baseline:";
  for (const auto& [p, m] : report.best_baseline) s << " " << ProtocolName(p) << " " << m << ";";
  s << "\n";
  return s.str();
}

std::string ReportToJson(const EvalReport& report) {
  using nlohmann::json;
  json j;
  j["examples"] = report.examples;
  j["contexts"] = report.contexts;
  j["seed"] = report.options.split.seed;
  j["test_fraction"] = report.options.split.test_fraction;
  j["model_options"] = report.options.model.Summary();
  j["headline_rule"] = "contexts without a suitable grasp are left out of positive MAP (release's code)";
  json seeds = json::object();
  for (const auto& [p, s] : report.split_seeds) seeds[ProtocolName(p)] = s;
  j["split_seeds"] = seeds;
  json names = json::object();
  for (const auto& [p, n] : report.split_names) names[ProtocolName(p)] = n;
  j["split_names"] = names;
  j["class_training"] = ClassTrainingName(report.options.split.class_training);
  json best = json::object();
  for (const auto& [p, m] : report.best_baseline) best[ProtocolName(p)] = m;
  j["best_baseline"] = best;
  json results = json::array();
  for (const auto& r : report.results) {
    auto ms = [](const MeanStd& v) { return json{{"mean", v.mean}, {"std", v.std}, {"n", v.n}}; };
    json splits = json::array();
    for (const auto& s : r.splits)
      splits.push_back({{"map", s.map}, {"map_neutral", s.map_neutral}, {"negative_map", s.negative_map},
                        {"hit_at_1", s.hit_at_1}, {"ece", s.ece}, {"false_rejection", s.false_rejection},
                        {"contexts", s.contexts},
                        {"neutral_contexts", s.neutral_contexts}, {"negative_contexts", s.negative_contexts}});
    json t = nullptr;
    if (r.vs_best_baseline.n > 0)
      t = {{"t", std::isfinite(r.vs_best_baseline.t) ? json(r.vs_best_baseline.t) : json(r.vs_best_baseline.t > 0 ? "inf" : "-inf")},
           {"dof", r.vs_best_baseline.dof},
           {"p_value", r.vs_best_baseline.p_value},
           {"mean_difference", r.vs_best_baseline.mean_difference}};
    json tc = nullptr;
    if (r.vs_best_baseline_contexts.n > 0)
      tc = {{"t", std::isfinite(r.vs_best_baseline_contexts.t) ? json(r.vs_best_baseline_contexts.t)
                                                                : json(r.vs_best_baseline_contexts.t > 0 ? "inf" : "-inf")},
            {"dof", r.vs_best_baseline_contexts.dof},
            {"p_value", r.vs_best_baseline_contexts.p_value},
            {"mean_difference", r.vs_best_baseline_contexts.mean_difference},
            {"n", r.vs_best_baseline_contexts.n}};
    json per_class = json::object();
    for (const auto& [cls, v] : r.class_map) per_class[cls] = ms(v);
    results.push_back({{"method", r.method},
                       {"vs_best_baseline_contexts", tc},
                       {"class_map", per_class},
                       {"selected", r.selected},
                       {"protocol", ProtocolName(r.protocol)},
                       {"map", ms(r.map)},
                       {"map_neutral", ms(r.map_neutral)},
                       {"negative_map", ms(r.negative_map)},
                       {"hit_at_1", ms(r.hit_at_1)},
                       {"ece", ms(r.ece)},
                       {"false_rejection", ms(r.false_rejection)},
                       {"vs_best_baseline", t},
                       {"splits", splits}});
  }
  j["results"] = results;
  json gaps = json::array();
  for (const auto& g : report.vocabulary_gaps) gaps.push_back({{"field", g.field}, {"values", g.values}, {"contexts", g.contexts}});
  j["vocabulary_gaps"] = gaps;
  json candidates = json::array();
  for (const auto& c : report.options.candidates) candidates.push_back({{"name", c.name}, {"options", c.options.Summary()}});
  j["candidates"] = candidates;
  return j.dump(2) + "\n";
}

std::string ReportToSvg(const EvalReport& report) {
  const auto& methods = report.options.methods;
  const auto& protocols = report.options.protocols;
  static const char* kColors[] = {"#1b5e20", "#43a047", "#81c784", "#0277bd", "#4fc3f7", "#7e57c2", "#b39ddb",
                                  "#ef6c00", "#c62828", "#757575", "#8d6e63", "#26a69a"};
  const double width = 960, height = 480, left = 70, right = 200, top = 50, bottom = 60;
  const double plot_w = width - left - right, plot_h = height - top - bottom;
  const double group_w = plot_w / std::max<size_t>(1, protocols.size());
  const double bar_w = group_w * 0.8 / std::max<size_t>(1, methods.size());
  auto y = [&](double v) { return top + plot_h * (1.0 - std::clamp(v, 0.0, 1.0)); };
  std::ostringstream s;
  s << std::fixed << std::setprecision(1);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height << "\" viewBox=\"0 0 "
    << width << " " << height << "\" font-family=\"DejaVu Sans, Arial, sans-serif\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << left + plot_w / 2 << "\" y=\"28\" font-size=\"17\" text-anchor=\"middle\">SG14000-R: positive MAP "
       "per method and protocol (mean ± std over splits)</text>\n";
  for (int i = 0; i <= 10; ++i) {
    double v = i / 10.0;
    s << "<line x1=\"" << left << "\" x2=\"" << left + plot_w << "\" y1=\"" << y(v) << "\" y2=\"" << y(v)
      << "\" stroke=\"" << (i == 0 ? "#000" : "#ddd") << "\" stroke-width=\"1\"/>\n";
    s << "<text x=\"" << left - 8 << "\" y=\"" << y(v) + 4 << "\" font-size=\"12\" text-anchor=\"end\">"
      << std::setprecision(1) << v << "</text>\n";
  }
  s << "<text x=\"18\" y=\"" << top + plot_h / 2 << "\" font-size=\"13\" text-anchor=\"middle\" transform=\"rotate(-90 18 "
    << top + plot_h / 2 << ")\">MAP</text>\n";
  for (size_t pi = 0; pi < protocols.size(); ++pi) {
    double gx = left + group_w * pi + group_w * 0.1;
    for (size_t mi = 0; mi < methods.size(); ++mi) {
      const MethodResult* r = report.Find(protocols[pi], methods[mi]);
      if (!r) continue;
      double x = gx + bar_w * mi, v = r->map.mean, sd = r->map.std;
      s << std::setprecision(1) << "<rect x=\"" << x + 1 << "\" y=\"" << y(v) << "\" width=\"" << bar_w - 2
        << "\" height=\"" << y(0) - y(v) << "\" fill=\"" << kColors[mi % 12] << "\"/>\n";
      double cx = x + bar_w / 2;
      s << "<line x1=\"" << cx << "\" x2=\"" << cx << "\" y1=\"" << y(v - sd) << "\" y2=\"" << y(v + sd)
        << "\" stroke=\"#000\" stroke-width=\"1.2\"/>\n";
      for (double e : {v - sd, v + sd})
        s << "<line x1=\"" << cx - 3 << "\" x2=\"" << cx + 3 << "\" y1=\"" << y(e) << "\" y2=\"" << y(e)
          << "\" stroke=\"#000\" stroke-width=\"1.2\"/>\n";
      s << "<text x=\"" << cx << "\" y=\"" << y(v + sd) - 4 << "\" font-size=\"9\" text-anchor=\"middle\">"
        << std::setprecision(2) << v << "</text>\n";
    }
    s << std::setprecision(1) << "<text x=\"" << left + group_w * (pi + 0.5) << "\" y=\"" << top + plot_h + 22
      << "\" font-size=\"14\" text-anchor=\"middle\">" << ProtocolTitle(protocols[pi]) << "</text>\n";
  }
  for (size_t mi = 0; mi < methods.size(); ++mi) {
    double lx = left + plot_w + 20, ly = top + 10 + 22 * mi;
    s << "<rect x=\"" << lx << "\" y=\"" << ly << "\" width=\"14\" height=\"14\" fill=\"" << kColors[mi % 12] << "\"/>\n";
    std::string title = MethodTitle(methods[mi]);
    while (!title.empty() && title.front() == ' ') title.erase(title.begin());
    s << "<text x=\"" << lx + 20 << "\" y=\"" << ly + 12 << "\" font-size=\"12\">" << Escape(title) << "</text>\n";
  }
  s << "<text x=\"" << left << "\" y=\"" << height - 12 << "\" font-size=\"11\" fill=\"#555\">Contexts without a suitable "
       "grasp left out (release's rule). Error bars: sample std over splits.</text>\n";
  s << "</svg>\n";
  return s.str();
}

}  // namespace cage::datasets
