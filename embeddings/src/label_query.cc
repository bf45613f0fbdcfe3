// Label queries (cage/embeddings/label_query.h): the entropy of the model's softmax, picked greedily
// away from the grasps already asked for or labelled, and the ask reply built from a ranking.
#include "cage/embeddings/label_query.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <tuple>
#include <utility>

#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/embeddings/request_validation.h"
#include "cage/kg/vocabulary.h"

namespace cage::embeddings {

namespace vocab = kg::vocab;

const char* LabelCriterionName(LabelCriterion criterion) {
  switch (criterion) {
    case LabelCriterion::kEntropy: return "entropy";
    case LabelCriterion::kSuitable: return "suitable";
    case LabelCriterion::kDiverse: return "diverse";
    case LabelCriterion::kChange: return "change";
    case LabelCriterion::kFacts: return "facts";
    case LabelCriterion::kDiverseTask: return "diverse-task";
    case LabelCriterion::kLikely: return "likely";
    case LabelCriterion::kSpread: return "spread";
    case LabelCriterion::kCover: return "cover";
    case LabelCriterion::kBatch: return "batch";
    case LabelCriterion::kImportance: return "importance";
    case LabelCriterion::kDistinct: return "distinct";
  }
  return "?";
}

StatusOr<LabelCriterion> ParseLabelCriterion(std::string_view text) {
  if (text.empty() || text == "diverse") return LabelCriterion::kDiverse;
  if (text == "entropy") return LabelCriterion::kEntropy;
  if (text == "suitable") return LabelCriterion::kSuitable;
  if (text == "change") return LabelCriterion::kChange;
  if (text == "facts") return LabelCriterion::kFacts;
  if (text == "diverse-task") return LabelCriterion::kDiverseTask;
  if (text == "likely") return LabelCriterion::kLikely;
  if (text == "spread") return LabelCriterion::kSpread;
  if (text == "cover") return LabelCriterion::kCover;
  if (text == "batch") return LabelCriterion::kBatch;
  if (text == "importance") return LabelCriterion::kImportance;
  if (text == "distinct") return LabelCriterion::kDistinct;
  return InvalidArgumentError("criterion '" + std::string(text) +
                              "': diverse, diverse-task, likely, spread, cover, batch, importance, distinct, change, "
                              "facts, suitable or entropy");
}

bool CountsSameTaskOnly(LabelCriterion criterion) {
  return criterion == LabelCriterion::kDiverseTask || criterion == LabelCriterion::kLikely ||
         criterion == LabelCriterion::kSpread || criterion == LabelCriterion::kCover;
}

Status LabelQueryOptions::Validate() const {
  if (count < 1) return InvalidArgumentError("count: " + std::to_string(count) + ", at least 1");
  if (static_cast<size_t>(count) > RequestLimits::kMaxGrasps)
    return OutOfRangeError("count: " + std::to_string(count) + ", at most " + std::to_string(RequestLimits::kMaxGrasps));
  if (!(radius > 0) || !std::isfinite(radius)) return InvalidArgumentError("radius: must be a positive number");
  return Status::Ok();
}

double PredictiveEntropy(const Eigen::Ref<const Eigen::RowVector3d>& p) {
  double h = 0;
  for (int c = 0; c < 3; ++c)
    if (p(c) > 0 && std::isfinite(p(c))) h -= p(c) * std::log(p(c));
  return h;
}

double SuitableEntropy(double p) {
  if (!(p > 0) || !(p < 1)) return 0.0;  // certain, or not a number
  return -p * std::log(p) - (1 - p) * std::log(1 - p);
}

namespace {

// Where a grasp sits, as the distances compare it: its cage:siteGeometry, else its descriptor.
const std::vector<float>& SiteOf(const ExampleSet& set, size_t row) {
  const GraspFeatures& g = set.grasp_of(row);
  return g.site.empty() ? g.dense : g.site;
}

// The site facts a grasp's label teaches the model's crosses about: (slot, value) pairs.
std::vector<std::pair<int, std::string_view>> FactsOf(const GraspFeatures& g) {
  std::vector<std::pair<int, std::string_view>> out;
  int slot = 0;
  for (const std::string* f : {&g.kind, &g.approach, &g.region, &g.protrusion, &g.along}) {
    if (!f->empty()) out.emplace_back(slot, *f);
    ++slot;
  }
  return out;
}

// The greedy choice every criterion makes: up to `count` times (at most once per candidate), the
// candidate not yet taken with the highest score(i, taken) wins (nullopt: it never does; equal
// scores go to the higher tie-break, then to the earlier candidate). take(best, score, taken)
// then makes its pick and updates what the scores read, before `best` is marked taken.
using PickScore = std::optional<std::pair<double, double>>;  // (score, tie-break); nullopt: never picked
template <typename Score, typename Take>
std::vector<LabelPick> PickGreedily(size_t n, int count, const Score& score, const Take& take) {
  std::vector<bool> taken(n, false);
  std::vector<LabelPick> picks;
  while (picks.size() < static_cast<size_t>(count) && picks.size() < n) {
    size_t best = n;
    double best_score = -1, best_tie = -1;
    for (size_t i = 0; i < n; ++i) {
      if (taken[i]) continue;
      const PickScore s = score(i, taken);
      if (s && (s->first > best_score || (s->first == best_score && s->second > best_tie)))
        best_score = s->first, best_tie = s->second, best = i;
    }
    if (best == n) break;
    picks.push_back(take(best, best_score, taken));
    taken[best] = true;
  }
  return picks;
}

// Distances between grasp sites (cage:siteGeometry, else the descriptor), standardised per entry
// over `rows` that have one of the common length; a grasp without one is at no finite distance
// from anything (infinity).
class SiteDistance {
 public:
  SiteDistance(const ExampleSet& set, std::span<const size_t> rows) : set_(set) {
    for (size_t r : rows) dims_ = std::max(dims_, SiteOf(set, r).size());
    mean_.assign(dims_, 0.0), inv_std_.assign(dims_, 0.0);
    size_t with_site = 0;
    for (size_t r : rows)
      if (SiteOf(set, r).size() == dims_) {
        ++with_site;
        for (size_t d = 0; d < dims_; ++d) mean_[d] += SiteOf(set, r)[d];
      }
    for (size_t d = 0; d < dims_ && with_site > 0; ++d) mean_[d] /= static_cast<double>(with_site);
    for (size_t d = 0; d < dims_ && with_site > 1; ++d) {
      double v = 0;
      for (size_t r : rows)
        if (SiteOf(set, r).size() == dims_) v += std::pow(SiteOf(set, r)[d] - mean_[d], 2);
      const double sd = std::sqrt(v / static_cast<double>(with_site));
      inv_std_[d] = sd > 1e-9 && std::isfinite(sd) ? 1.0 / sd : 0.0;
    }
  }
  double operator()(size_t a, size_t b) const {
    const auto& x = SiteOf(set_, a);
    const auto& y = SiteOf(set_, b);
    if (dims_ == 0 || x.size() != dims_ || y.size() != dims_) return std::numeric_limits<double>::infinity();
    double s = 0;
    for (size_t d = 0; d < dims_; ++d) {
      const double z = (static_cast<double>(x[d]) - y[d]) * inv_std_[d];
      if (std::isfinite(z)) s += z * z;
    }
    return std::sqrt(s);
  }

 private:
  const ExampleSet& set_;
  size_t dims_ = 0;
  std::vector<double> mean_, inv_std_;
};

// Each of `rows`' site density among them: the sum over the others of exp(-d^2 / 2r^2), a grasp
// at no finite distance adding nothing (kSpread's "most typical", kImportance, kDistinct).
std::vector<double> SiteDensity(std::span<const size_t> rows, const SiteDistance& site, double radius) {
  const double two_r2 = 2.0 * radius * radius;
  std::vector<double> density(rows.size(), 0.0);
  for (size_t i = 0; i < rows.size(); ++i)
    for (size_t j = 0; j < rows.size(); ++j)
      if (j != i) {
        const double d = site(rows[i], rows[j]);
        if (std::isfinite(d)) density[i] += std::exp(-d * d / two_r2);
      }
  return density;
}

// A seeded draw from weights (all >= 0, some > 0): the index.
size_t DrawIndex(const std::vector<double>& weights, std::mt19937_64& rng) {
  double total = 0;
  for (double w : weights) total += w;
  double u = std::uniform_real_distribution<double>(0.0, total)(rng);
  for (size_t i = 0; i < weights.size(); ++i) {
    if (weights[i] <= 0) continue;
    if (u < weights[i]) return i;
    u -= weights[i];
  }
  for (size_t i = weights.size(); i-- > 0;)  // rounding: the last with weight
    if (weights[i] > 0) return i;
  return 0;
}

// kBatch (label_query.h): k-means++ seeding over every group's candidates at once. A point known
// (labelled, picked) in group h is at distance sqrt(d^2 + r^2) from a candidate of another group
// (d: the site distance, r: `radius`), d within the group; `known` rows belong to no group.
std::vector<std::vector<LabelPick>> PickBatch(std::span<const AskGroup> groups, std::span<const size_t> known,
                                              const SiteDistance& site, const LabelQueryOptions& options) {
  constexpr size_t kNoGroup = std::numeric_limits<size_t>::max();
  const double inf = std::numeric_limits<double>::infinity();
  const double r2 = options.radius * options.radius;
  struct Item {
    size_t group, candidate, row;
    double d2;  // squared distance to the nearest known point
  };
  std::vector<Item> items;
  std::vector<size_t> wanted(groups.size());
  for (size_t g = 0; g < groups.size(); ++g) {
    wanted[g] = std::min<size_t>(static_cast<size_t>(std::max(0, groups[g].count)), groups[g].candidates.size());
    for (size_t i = 0; i < groups[g].candidates.size(); ++i) items.push_back({g, i, groups[g].candidates[i], inf});
  }
  std::vector<bool> taken(items.size(), false);
  auto know = [&](size_t row, size_t group) {
    for (size_t i = 0; i < items.size(); ++i) {
      if (taken[i] || wanted[items[i].group] == 0) continue;
      const double d = site(items[i].row, row);
      if (d < inf) items[i].d2 = std::min(items[i].d2, d * d + (items[i].group == group ? 0.0 : r2));
    }
  };
  for (size_t g = 0; g < groups.size(); ++g)
    for (size_t r : groups[g].labelled) know(r, g);
  for (size_t r : known) know(r, kNoGroup);
  std::mt19937_64 rng(options.seed);
  std::vector<std::vector<LabelPick>> picks(groups.size());
  std::vector<double> weight(items.size());
  while (true) {
    // Candidates of groups still asking: nothing known near them first (uniformly), else by d^2.
    bool open = false, unknown = false;
    for (size_t i = 0; i < items.size(); ++i) {
      const bool alive = !taken[i] && wanted[items[i].group] > 0;
      open |= alive;
      unknown |= alive && items[i].d2 == inf;
    }
    if (!open) break;
    double total = 0;
    for (size_t i = 0; i < items.size(); ++i) {
      const bool alive = !taken[i] && wanted[items[i].group] > 0;
      weight[i] = !alive ? 0.0 : unknown ? (items[i].d2 == inf ? 1.0 : 0.0) : items[i].d2;
      total += weight[i];
    }
    if (!(total > 0))  // every candidate left sits on a known point: uniformly
      for (size_t i = 0; i < items.size(); ++i) weight[i] = !taken[i] && wanted[items[i].group] > 0 ? 1.0 : 0.0;
    const size_t best = DrawIndex(weight, rng);
    const Item& it = items[best];
    const double d = it.d2 < inf ? std::sqrt(it.d2) : -1.0;
    picks[it.group].push_back(LabelPick{it.candidate, std::max(d, 0.0), 0.0, d});
    taken[best] = true;
    --wanted[it.group];
    know(it.row, it.group);
  }
  return picks;
}

// kImportance (label_query.h): seeded draws with q = half uniform, half by site density; each
// pick's weight the uniform draw's probability over q.
std::vector<LabelPick> PickByImportance(std::span<const size_t> candidates, const SiteDistance& site,
                                        const std::vector<double>& entropy, const LabelQueryOptions& options) {
  const size_t n = candidates.size();
  const std::vector<double> density = SiteDensity(candidates, site, options.radius);
  std::mt19937_64 rng(options.seed);
  std::vector<bool> taken(n, false);
  std::vector<LabelPick> picks;
  std::vector<double> q(n);
  while (picks.size() < static_cast<size_t>(options.count) && picks.size() < n) {
    const double m = static_cast<double>(n - picks.size());
    double dense = 0;
    for (size_t i = 0; i < n; ++i)
      if (!taken[i]) dense += density[i];
    for (size_t i = 0; i < n; ++i)
      q[i] = taken[i] ? 0.0 : 0.5 / m + (dense > 0 ? 0.5 * density[i] / dense : 0.5 / m);
    const size_t best = DrawIndex(q, rng);
    picks.push_back(LabelPick{best, q[best], entropy[best], -1.0, (1.0 / m) / q[best]});
    taken[best] = true;
  }
  return picks;
}

// kDistinct (label_query.h): rounds over the groups, one pick per group still asking per round,
// the candidate whose grasp has the fewest known labels under its context's task in the object's
// contexts, then the fewest under any task, then the most typical site of its context (kSpread's
// density), then the earlier. `known` rows count as labels of their own (object, grasp, task).
std::vector<std::vector<LabelPick>> PickDistinct(const ExampleSet& set, std::span<const AskGroup> groups,
                                                 std::span<const size_t> known, const LabelQueryOptions& options) {
  std::map<std::tuple<int, int, std::string_view>, int> per_task;  // (object, grasp, task) -> labels
  std::map<std::pair<int, int>, int> per_grasp;                   // (object, grasp) -> labels
  auto count = [&](size_t row) {
    const Example& e = set.examples[row];
    ++per_task[{e.object, e.grasp, e.task}];
    ++per_grasp[{e.object, e.grasp}];
  };
  for (const AskGroup& g : groups)
    for (size_t r : g.labelled) count(r);
  for (size_t r : known) count(r);
  // Each group's site density, its sites standardised over its own grasps.
  std::vector<std::vector<double>> density(groups.size());
  for (size_t g = 0; g < groups.size(); ++g) {
    std::vector<size_t> rows(groups[g].candidates);
    rows.insert(rows.end(), groups[g].labelled.begin(), groups[g].labelled.end());
    density[g] = SiteDensity(groups[g].candidates, SiteDistance(set, rows), options.radius);
  }
  std::vector<std::vector<LabelPick>> picks(groups.size());
  std::vector<std::vector<bool>> taken(groups.size());
  for (size_t g = 0; g < groups.size(); ++g) taken[g].assign(groups[g].candidates.size(), false);
  for (bool more = true; more;) {
    more = false;
    for (size_t g = 0; g < groups.size(); ++g) {
      const std::vector<size_t>& c = groups[g].candidates;
      if (picks[g].size() >= static_cast<size_t>(std::max(0, groups[g].count)) || picks[g].size() >= c.size()) continue;
      size_t best = c.size();
      std::tuple<int, int, double> best_key{0, 0, 0.0};
      for (size_t i = 0; i < c.size(); ++i) {
        if (taken[g][i]) continue;
        const Example& e = set.examples[c[i]];
        const auto t = per_task.find({e.object, e.grasp, e.task});
        const auto a = per_grasp.find({e.object, e.grasp});
        const std::tuple<int, int, double> key{-(t == per_task.end() ? 0 : t->second),
                                               -(a == per_grasp.end() ? 0 : a->second), density[g][i]};
        if (best == c.size() || key > best_key) best = i, best_key = key;
      }
      taken[g][best] = true;
      count(c[best]);
      // Value: the labels its grasp had under any task of the object (0: a grasp nothing taught yet).
      picks[g].push_back(LabelPick{best, static_cast<double>(-std::get<1>(best_key)), 0.0, -1.0});
      more = true;
    }
  }
  return picks;
}

// kFacts (label_query.h).
std::vector<LabelPick> PickByNewFacts(const ExampleSet& set, std::span<const size_t> candidates,
                                      std::span<const size_t> labelled, const std::vector<double>& uncertainty,
                                      const std::vector<double>& entropy, int count) {
  std::map<std::pair<int, std::string_view>, int> known;  // labels in the context with each fact
  for (size_t r : labelled)
    for (const auto& f : FactsOf(set.grasp_of(r))) ++known[f];
  return PickGreedily(
      candidates.size(), count,
      [&](size_t i, const std::vector<bool>&) -> PickScore {
        const auto facts = FactsOf(set.grasp_of(candidates[i]));
        double novelty = facts.empty() ? 1.0 : 0.0;
        for (const auto& f : facts) {
          const auto it = known.find(f);
          novelty += 1.0 / (1.0 + (it == known.end() ? 0 : it->second)) / static_cast<double>(facts.size());
        }
        return std::pair{uncertainty[i] * novelty, 0.0};
      },
      [&](size_t best, double score, const std::vector<bool>&) {
        for (const auto& f : FactsOf(set.grasp_of(candidates[best]))) ++known[f];
        return LabelPick{best, score, entropy[best], -1.0};
      });
}

// kChange (label_query.h): `context` holds the n candidates, then the grasps labelled in the
// context; `distance` compares two rows of the set.
template <typename Distance>
std::vector<LabelPick> PickByExpectedChange(const Eigen::MatrixXd& p, const std::vector<size_t>& context, size_t n,
                                            const Distance& distance, int count, const std::vector<double>& entropy) {
  const size_t m = context.size();
  // Pairwise site distances; the kernel's bandwidth is their median (the median heuristic).
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(m), static_cast<Eigen::Index>(m));
  std::vector<double> finite;
  for (size_t a = 0; a < m; ++a)
    for (size_t b = a + 1; b < m; ++b) {
      const double x = distance(context[a], context[b]);
      d(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) = d(static_cast<Eigen::Index>(b), static_cast<Eigen::Index>(a)) = x;
      if (std::isfinite(x)) finite.push_back(x);
    }
  double h = 0;
  if (!finite.empty()) {
    std::nth_element(finite.begin(), finite.begin() + static_cast<std::ptrdiff_t>(finite.size() / 2), finite.end());
    h = finite[finite.size() / 2];
  }
  // w(a, b): how much of b's label the model transfers to a. Without sites (or all alike) only
  // a grasp's own label counts for it.
  auto w = [&](size_t a, size_t b) {
    if (a == b) return 1.0;
    const double x = d(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b));
    return h > 1e-12 && std::isfinite(x) ? std::exp(-x * x / (2 * h * h)) : 0.0;
  };
  // residual[j]: what is still unknown about candidate j's label, after the known ones.
  std::vector<double> residual(n, 1.0);
  for (size_t j = 0; j < n; ++j)
    for (size_t l = n; l < m; ++l) residual[j] *= 1.0 - w(j, l);
  return PickGreedily(
      n, count,
      [&](size_t i, const std::vector<bool>& taken) -> PickScore {
        const double pi = p(static_cast<Eigen::Index>(i), kColSuitable);
        if (!std::isfinite(pi)) return std::nullopt;
        // E over y ~ p(suitable) of the change |y - p_j| the label makes at each unlabelled grasp j.
        double change = 0;
        for (size_t j = 0; j < n; ++j) {
          if (taken[j]) continue;
          const double pj = p(static_cast<Eigen::Index>(j), kColSuitable);
          if (std::isfinite(pj)) change += w(i, j) * residual[j] * (pi * (1 - pj) + (1 - pi) * pj);
        }
        return std::pair{change, 0.0};
      },
      [&](size_t best, double score, const std::vector<bool>& taken) {
        double nearest = std::numeric_limits<double>::infinity();  // to a grasp labelled or picked before
        for (size_t l = 0; l < m; ++l)
          if (l >= n || taken[l]) nearest = std::min(nearest, d(static_cast<Eigen::Index>(best), static_cast<Eigen::Index>(l)));
        for (size_t j = 0; j < n; ++j) residual[j] *= 1.0 - w(j, best);
        return LabelPick{best, score, entropy[best], std::isfinite(nearest) ? nearest : -1.0};
      });
}

}  // namespace

std::vector<LabelPick> PickLabels(const ExampleSet& set, std::span<const size_t> candidates, const Eigen::MatrixXd& p,
                                  std::span<const size_t> labelled, std::span<const size_t> elsewhere,
                                  const LabelQueryOptions& options) {
  const size_t n = candidates.size();
  std::vector<double> entropy(n), uncertainty(n);
  for (size_t i = 0; i < n; ++i) {
    const auto row = p.row(static_cast<Eigen::Index>(i));
    entropy[i] = PredictiveEntropy(row);
    uncertainty[i] = options.criterion == LabelCriterion::kEntropy ? entropy[i] : SuitableEntropy(row(kColSuitable));
  }

  if (options.criterion == LabelCriterion::kFacts) return PickByNewFacts(set, candidates, labelled, uncertainty, entropy, options.count);

  // Sites standardised per entry over the context's grasps (candidates and labelled ones) and
  // those labelled elsewhere.
  std::vector<size_t> all(candidates.begin(), candidates.end());
  all.insert(all.end(), labelled.begin(), labelled.end());
  all.insert(all.end(), elsewhere.begin(), elsewhere.end());
  const SiteDistance distance(set, all);
  if (options.criterion == LabelCriterion::kBatch) {
    const AskGroup group{{candidates.begin(), candidates.end()}, {labelled.begin(), labelled.end()}, options.count};
    std::vector<LabelPick> picks = PickBatch(std::span<const AskGroup>(&group, 1), elsewhere, distance, options).front();
    for (LabelPick& pick : picks) pick.entropy = entropy[pick.candidate];
    return picks;
  }
  if (options.criterion == LabelCriterion::kImportance) return PickByImportance(candidates, distance, entropy, options);
  if (options.criterion == LabelCriterion::kDistinct) {
    const AskGroup group{{candidates.begin(), candidates.end()}, {labelled.begin(), labelled.end()}, options.count};
    std::vector<LabelPick> picks = PickDistinct(set, std::span<const AskGroup>(&group, 1), elsewhere, options).front();
    for (LabelPick& pick : picks) pick.entropy = entropy[pick.candidate];
    return picks;
  }

  const double inf = std::numeric_limits<double>::infinity();
  if (options.criterion == LabelCriterion::kChange) {
    std::vector<size_t> context(candidates.begin(), candidates.end());
    context.insert(context.end(), labelled.begin(), labelled.end());
    return PickByExpectedChange(p, context, n, distance, options.count, entropy);
  }

  // Distance of every candidate to the nearest grasp known in this context (labelled, then
  // picked) and to the nearest labelled in the object's other contexts.
  const bool diverse = options.criterion == LabelCriterion::kDiverse || options.criterion == LabelCriterion::kDiverseTask ||
                       options.criterion == LabelCriterion::kLikely || options.criterion == LabelCriterion::kSpread ||
                       options.criterion == LabelCriterion::kCover;
  std::vector<double> nearest(n, inf), nearest_elsewhere(n, inf);
  if (diverse)
    for (size_t i = 0; i < n; ++i) {
      for (size_t r : labelled) nearest[i] = std::min(nearest[i], distance(candidates[i], r));
      for (size_t r : elsewhere) nearest_elsewhere[i] = std::min(nearest_elsewhere[i], distance(candidates[i], r));
    }
  const double two_r2 = 2.0 * options.radius * options.radius;
  auto near = [&](double d) { return d < inf ? std::exp(-d * d / two_r2) : 0.0; };
  if (options.criterion == LabelCriterion::kSpread) {
    // Density: how many of the context's candidates sit within the radius of each (the first
    // pick, with nothing known yet, is the most typical grasp, not the first listed).
    const std::vector<double> density = SiteDensity(candidates, distance, options.radius);
    return PickGreedily(
        n, options.count,
        [&](size_t i, const std::vector<bool>&) -> PickScore {
          const double d = std::min(nearest[i], nearest_elsewhere[i]);
          return std::pair{d < inf ? d : std::numeric_limits<double>::max(), density[i]};
        },
        [&](size_t best, double, const std::vector<bool>& taken) {
          const double d = std::min(nearest[best], nearest_elsewhere[best]);
          for (size_t i = 0; i < n; ++i)
            if (!taken[i] && i != best) nearest[i] = std::min(nearest[i], distance(candidates[i], candidates[best]));
          // Its value: the distance it was picked for (0 when nothing was known yet).
          return LabelPick{best, d < inf ? d : 0.0, entropy[best], d < inf ? d : -1.0};
        });
  }
  if (options.criterion == LabelCriterion::kCover) {
    // covered[j]: how well the grasps known so far (labelled here or for the task elsewhere,
    // then picked) cover candidate j, max e(d) over them; a pick's value is the coverage it adds
    // to the OTHER candidates (it leaves the scored grasps itself), greedy facility location.
    std::vector<double> covered(n);
    for (size_t j = 0; j < n; ++j) covered[j] = near(std::min(nearest[j], nearest_elsewhere[j]));
    Eigen::MatrixXd e(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < n; ++j)
        e(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = i == j ? 1.0 : near(distance(candidates[i], candidates[j]));
    return PickGreedily(
        n, options.count,
        [&](size_t i, const std::vector<bool>& taken) -> PickScore {
          double gain = 0;
          for (size_t j = 0; j < n; ++j)
            if (j != i && !taken[j]) gain += std::max(0.0, e(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) - covered[j]);
          // Equal gains (nothing left uncovered) go to the grasp farthest from every known one, as kSpread.
          const double d = std::min(nearest[i], nearest_elsewhere[i]);
          return std::pair{gain, d < inf ? d : std::numeric_limits<double>::max()};
        },
        [&](size_t best, double score, const std::vector<bool>& taken) {
          const double d = std::min(nearest[best], nearest_elsewhere[best]);
          for (size_t j = 0; j < n; ++j) {
            covered[j] = std::max(covered[j], e(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(best)));
            if (!taken[j] && j != best) nearest[j] = std::min(nearest[j], distance(candidates[j], candidates[best]));
          }
          return LabelPick{best, score, entropy[best], d < inf ? d : -1.0};
        });
  }
  const bool likely = options.criterion == LabelCriterion::kLikely;
  return PickGreedily(
      n, options.count,
      [&](size_t i, const std::vector<bool>&) -> PickScore {
        const double ps = p(static_cast<Eigen::Index>(i), kColSuitable);
        if (likely && !std::isfinite(ps)) return std::nullopt;
        double score = likely ? ps : uncertainty[i];
        if (diverse) score *= 1.0 - near(std::min(nearest[i], nearest_elsewhere[i]));
        // Ties (e.g. every grasp labelled for another task already: all at distance 0) go to the
        // more uncertain, then to the earlier candidate.
        return std::pair{score, uncertainty[i]};
      },
      [&](size_t best, double score, const std::vector<bool>& taken) {
        const double d = std::min(nearest[best], nearest_elsewhere[best]);
        if (diverse)
          for (size_t i = 0; i < n; ++i)
            if (!taken[i] && i != best) nearest[i] = std::min(nearest[i], distance(candidates[i], candidates[best]));
        return LabelPick{best, score, entropy[best], d < inf ? d : -1.0};
      });
}

std::vector<std::vector<LabelPick>> PickLabelsJointly(const ExampleSet& set, std::span<const AskGroup> groups,
                                                      std::span<const size_t> known, const LabelQueryOptions& options) {
  if (options.criterion == LabelCriterion::kDistinct) return PickDistinct(set, groups, known, options);
  std::vector<size_t> all(known.begin(), known.end());  // the sites standardised over every group's
  for (const AskGroup& g : groups) {
    all.insert(all.end(), g.candidates.begin(), g.candidates.end());
    all.insert(all.end(), g.labelled.begin(), g.labelled.end());
  }
  return PickBatch(groups, known, SiteDistance(set, all), options);
}

ContextLabels LabelledGraspsOf(const kg::TripleStore& store, const RankRequest& request) {
  ContextLabels out;
  if (request.object.id.empty()) return out;
  const kg::Term object = ObjectNodeOf(request.object.id);
  const kg::Term task = vocab::NodeFromText(request.task);
  const std::optional<kg::Term> state =
      request.state.empty() ? std::nullopt : std::optional<kg::Term>(vocab::NodeFromText(request.state));
  for (const kg::Term& c : store.Subjects(vocab::Node(vocab::kObjectP), object)) {  // its contexts
    const bool here =
        store.Object(c, vocab::Node(vocab::kTaskP)) == task && store.Object(c, vocab::Node(vocab::kStateP)) == state;
    const bool same_task = !here && store.Object(c, vocab::Node(vocab::kTaskP)) == task;
    for (const kg::Term& label : store.Subjects(vocab::Node(vocab::kContextP), c))
      if (auto g = store.Object(label, vocab::Node(vocab::kGraspP))) {
        (here ? out.here : out.elsewhere).push_back(g->ToCompact());
        if (same_task) out.same_task.push_back(g->ToCompact());
      }
  }
  for (auto* list : {&out.here, &out.elsewhere, &out.same_task}) {
    std::sort(list->begin(), list->end());
    list->erase(std::unique(list->begin(), list->end()), list->end());
  }
  return out;
}

StatusOr<RankReply> AskForLabels(const kg::TripleStore& store, const Ranker& ranker, const RankRequest& request,
                                 const LabelQueryOptions& options) {
  CAGE_RETURN_IF_ERROR(options.Validate());
  CAGE_ASSIGN_OR_RETURN(const ValidRankRequest valid, ValidRankRequest::Check(request));
  return AskForLabels(store, ranker, valid, options);
}

StatusOr<RankReply> AskForLabels(const kg::TripleStore& store, const Ranker& ranker, const ValidRankRequest& valid,
                                 const LabelQueryOptions& options) {
  CAGE_RETURN_IF_ERROR(options.Validate());
  const ValidRankRequest every = valid.WithOutput(0, false);
  const RankRequest& request = *valid;
  RankRequest all = *every;
  // The ranking resolves the request's object and vocabulary (typed errors).
  CAGE_ASSIGN_OR_RETURN(RankReply ranked, ranker.Rank(every));
  if (RanksStoredGrasps(all)) {  // the walk below takes the candidates as listed
    CAGE_ASSIGN_OR_RETURN(all.grasps, StoredGraspCandidates(store, all.object.id));
  }
  CAGE_ASSIGN_OR_RETURN(ExampleSet set, ExamplesFromRequest(store, all, ranker.model().features()));
  const ContextLabels labels = LabelledGraspsOf(store, request);
  const std::vector<std::string>& other = CountsSameTaskOnly(options.criterion) ? labels.same_task : labels.elsewhere;
  std::map<std::string_view, const RankedGrasp*> by_id;
  for (const RankedGrasp& g : ranked.grasps) by_id[g.id] = &g;
  auto in = [](const std::vector<std::string>& sorted, const std::string& id) {
    return std::binary_search(sorted.begin(), sorted.end(), id);
  };
  std::vector<size_t> candidates, labelled, elsewhere;
  for (size_t r = 0; r < set.size(); ++r) {
    const std::string& id = set.grasp_of(r).grasp;
    const bool here = in(labels.here, id);
    if (here) labelled.push_back(r);
    else if (by_id.count(id)) candidates.push_back(r);
    if (!here && in(other, id)) elsewhere.push_back(r);
  }
  Eigen::MatrixXd p(static_cast<Eigen::Index>(candidates.size()), 3);
  for (size_t i = 0; i < candidates.size(); ++i) {
    const RankedGrasp& g = *by_id[set.grasp_of(candidates[i]).grasp];
    p.row(static_cast<Eigen::Index>(i)) << g.p_not_suitable, g.p_neutral, g.p_suitable;
  }
  const std::vector<LabelPick> picks = PickLabels(set, candidates, p, labelled, elsewhere, options);

  RankReply reply;
  reply.model_version = ranked.model_version;
  auto text = std::make_shared<TraceText>();  // one text for the whole reply
  for (const TraceStep& s : ranked.context_steps)
    reply.context_steps.push_back(TraceStep{text->Add(s.kind), text->Add(s.subject), text->Add(s.predicate),
                                            text->Add(s.object), s.weight, text->Add(s.text)});
  for (const LabelPick& pick : picks) {
    RankedGrasp g = *by_id[set.grasp_of(candidates[pick.candidate]).grasp];
    g.rank = static_cast<int>(reply.grasps.size()) + 1;
    char buf[256];
    const int used = std::snprintf(
        buf, sizeof buf, "p(suitable) %.2f: uncertainty %.3f nats (3-way entropy %.3f of %.2f / %.2f / %.2f)",
        g.p_suitable, SuitableEntropy(g.p_suitable), pick.entropy, g.p_suitable, g.p_neutral, g.p_not_suitable);
    if (pick.nearest >= 0 && used > 0 && static_cast<size_t>(used) < sizeof buf)
      std::snprintf(buf + used, sizeof buf - static_cast<size_t>(used),
                    "; %.2f sd from the nearest grasp labelled (any task of the object) or asked for", pick.nearest);
    else if (options.criterion == LabelCriterion::kImportance && used > 0 && static_cast<size_t>(used) < sizeof buf)
      std::snprintf(buf + used, sizeof buf - static_cast<size_t>(used),
                    "; drawn with probability %.3f, its label's weight %.2f", pick.score, pick.weight);
    const std::string_view line = text->Add(buf);
    g.trace.steps.clear();
    g.trace.steps.push_back(TraceStep{"ask", text->Add(g.id), "criterion", LabelCriterionName(options.criterion),
                                      pick.score, line});
    g.trace.summary = text->Cat({"ask: ", line});
    g.trace.text = text;
    reply.grasps.push_back(std::move(g));
  }
  reply.text = text;
  return reply;
}

}  // namespace cage::embeddings
