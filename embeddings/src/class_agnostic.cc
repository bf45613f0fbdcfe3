#include "cage/embeddings/class_agnostic.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <numeric>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "binary_io_internal.h"

namespace cage::embeddings {
namespace {

constexpr int kSiteDims = 5;     // cage:siteGeometry
constexpr int kShapeDims = 6;    // SG14000-R object descriptor
constexpr int kOpeningEntry = 4; // SG14000 grasp descriptor: the opening distance

double Finite(double v) { return std::isfinite(v) ? v : 0.0; }
double Sigmoid(double z) { return 1.0 / (1.0 + std::exp(-z)); }
// -log p(y | z) of a logistic model, log(1 + e^z) - y z, stably; its derivative is sigmoid(z) - y.
double LogLoss(double z, double y) { return (z > 0 ? z + std::log1p(std::exp(-z)) : std::log1p(std::exp(z))) - y * z; }

// The id of a name: its index in order of first appearance.
int IdOf(std::unordered_map<std::string, int>& ids, const std::string& name) {
  auto it = ids.find(name);
  return it != ids.end() ? it->second : ids.emplace(name, static_cast<int>(ids.size())).first->second;
}
// The names of `ids` sorted; *rank maps an id to its name's index there.
std::vector<std::string> SortedNames(const std::unordered_map<std::string, int>& ids, std::vector<int>* rank) {
  std::vector<std::string> names(ids.size());
  for (const auto& [name, id] : ids) names[static_cast<size_t>(id)] = name;
  std::vector<int> order(names.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return names[a] < names[b]; });
  rank->assign(names.size(), 0);
  std::vector<std::string> sorted;
  for (int id : order) (*rank)[id] = static_cast<int>(sorted.size()), sorted.push_back(names[id]);
  return sorted;
}

// Rows with one set of inputs: (grasp, object, task id, state id or -1).
struct GroupKey {
  int grasp, object, task, state;
  bool operator==(const GroupKey&) const = default;
};

// One labelled context of a class, as the head counts them: views into an ExampleSet's rows.
struct ContextKey {
  std::string_view object_class, context, task, state;
  int object;
  bool operator==(const ContextKey&) const = default;
};
struct ContextKeyHash {
  size_t operator()(const ContextKey& k) const {
    size_t h = std::hash<int>()(k.object);
    for (std::string_view v : {k.object_class, k.context, k.task, k.state})
      h ^= std::hash<std::string_view>()(v) + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
    return h;
  }
};

// The fit's data: per group its standardised inputs (row-major, `base` each), task block, row
// count and suitable count; `rows` the rows they stand for.
struct GroupedDesign {
  const std::vector<double>* x;
  const std::vector<int>* task;
  const std::vector<double>* count;
  const std::vector<double>* positive;
  size_t base;
  double rows;
};

// Mean negative log-likelihood of a logistic model over the rows + l2/2 |w|², each group of
// identical rows summed at once: count log(1 + e^z) - positive z. The logit of a group of task t
// is w[0] + w[1..base]·x + w[b_t] + w[b_t+1..]·x with b_t = (1 + base)(1 + t).
class GroupedLogisticLoss final : public ceres::FirstOrderFunction {
 public:
  GroupedLogisticLoss(const GroupedDesign* d, size_t cols, double l2) : d_(d), cols_(cols), l2_(l2) {}
  bool Evaluate(const double* w, double* cost, double* gradient) const override {
    const size_t base = d_->base, block = 1 + base;
    if (gradient) std::fill(gradient, gradient + cols_, 0.0);
    double loss = 0;
    const size_t groups = d_->task->size();
    for (size_t g = 0; g < groups; ++g) {
      const double* x = d_->x->data() + g * base;
      const size_t t = block * (1 + static_cast<size_t>((*d_->task)[g]));
      double z = w[0] + w[t];
      for (size_t k = 0; k < base; ++k) z += (w[1 + k] + w[t + 1 + k]) * x[k];
      const double c = (*d_->count)[g], p = (*d_->positive)[g];
      loss += c * LogLoss(z, 0.0) - p * z;
      if (gradient) {
        const double r = c * Sigmoid(z) - p;
        gradient[0] += r;
        gradient[t] += r;
        for (size_t k = 0; k < base; ++k) gradient[1 + k] += r * x[k], gradient[t + 1 + k] += r * x[k];
      }
    }
    double norm = 0;
    for (size_t k = 0; k < cols_; ++k) norm += w[k] * w[k];
    cost[0] = loss / d_->rows + 0.5 * l2_ * norm;
    if (gradient)
      for (size_t k = 0; k < cols_; ++k) gradient[k] = gradient[k] / d_->rows + l2_ * w[k];
    return true;
  }
  int NumParameters() const override { return static_cast<int>(cols_); }

 private:
  const GroupedDesign* d_;
  size_t cols_;
  double l2_;
};

// Mean NLL of sigmoid(e^s z + b) over held-out logits: the calibration's two parameters. The
// scale is e^s > 0, a temperature: calibrating never reorders the grasps.
class CalibrationLoss final : public ceres::FirstOrderFunction {
 public:
  CalibrationLoss(const std::vector<double>* z, const std::vector<double>* y) : z_(z), y_(y) {}
  bool Evaluate(const double* p, double* cost, double* gradient) const override {
    double loss = 0, ga = 0, gb = 0;
    const double a = std::exp(p[0]);
    for (size_t i = 0; i < z_->size(); ++i) {
      const double t = a * (*z_)[i] + p[1];
      loss += LogLoss(t, (*y_)[i]);
      const double r = Sigmoid(t) - (*y_)[i];
      ga += r * a * (*z_)[i];
      gb += r;
    }
    const double n = static_cast<double>(z_->size());
    cost[0] = loss / n;
    if (gradient) gradient[0] = ga / n, gradient[1] = gb / n;
    return true;
  }
  int NumParameters() const override { return 2; }

 private:
  const std::vector<double>* z_;
  const std::vector<double>* y_;
};

Status Minimise(ceres::FirstOrderFunction* loss, int max_iterations, double* parameters, const char* what) {
  ceres::GradientProblem problem(loss);
  ceres::GradientProblemSolver::Options solver;
  solver.line_search_direction_type = ceres::LBFGS;
  solver.max_num_iterations = max_iterations;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;
  ceres::GradientProblemSolver::Summary summary;
  ceres::Solve(solver, problem, parameters, &summary);
  if (summary.termination_type == ceres::FAILURE)
    return InternalError(std::string("class-agnostic head: the ") + what + " solver failed: " + summary.message);
  return Status::Ok();
}

// The categorical values of a row, in a fixed order ("" values are left out).
template <typename Fn>
void ForEachCategory(const ClassAgnosticOptions& o, const ExampleSet& set, size_t row, Fn&& fn) {
  const Example& e = set.examples[row];
  const ObjectFeatures& obj = set.object_of(row);
  const GraspFeatures& g = set.grasp_of(row);
  auto emit = [&](const char* field, const std::string& value) {
    if (value.empty()) return;
    std::string key = field;
    key += '=';
    key += value;
    fn(key);
  };
  if (o.shape_facts) {
    emit("upright", obj.upright);
    emit("footprint", obj.footprint);
    emit("containment", obj.containment);
    emit("size", obj.size);
  }
  if (o.part_affordance) emit("affordance", g.affordance);
  if (o.state) emit("state", e.state);
  if (o.state_x_affordance && !e.state.empty() && !g.affordance.empty()) emit("state_x_affordance", e.state + "x" + g.affordance);
}

}  // namespace

// A fit's rows grouped by their inputs (Fit): a row of each group, its row count and its count of
// suitable labels, in the order of the groups' first rows; and what the fits read of a group,
// taken from the set once (each of the five fits would otherwise read every group's example,
// grasp and object again, strings and scattered vectors): its task and object class (indices
// into the sorted `tasks` and `classes`), its numeric inputs (`numeric` each, Inputs' values)
// and its one-hot categories (indices into the sorted `categories`, in Inputs' order).
struct ClassAgnosticHead::Grouping {
  std::vector<size_t> first_row;
  std::vector<double> count, positive;
  std::vector<std::string> tasks, classes, categories;
  std::vector<int> task, object_class;
  std::vector<int> class_of_object;      // per object of the set: its class index, -1 in no group
  size_t numeric = 0;
  std::vector<double> inputs;            // numeric per group, row-major
  std::vector<uint32_t> category_begin;  // group g's categories: [begin[g], begin[g + 1])
  std::vector<int> category;
  // Fills all but first_row, count and positive from the set.
  void Read(const ExampleSet& set, const ClassAgnosticOptions& options);
};

void ClassAgnosticHead::Grouping::Read(const ExampleSet& set, const ClassAgnosticOptions& options) {
  const size_t groups = first_row.size();
  ClassAgnosticHead reader;  // knows no categories: its Inputs are the numeric entries
  reader.options_ = options;
  std::vector<double> values;
  std::vector<int> none;
  std::unordered_map<std::string, int> task_ids, class_ids, category_ids;
  class_of_object.assign(set.objects.size(), -1);
  task.resize(groups);
  object_class.resize(groups);
  category_begin.assign(1, 0);
  for (size_t g = 0; g < groups; ++g) {
    const size_t r = first_row[g];
    const Example& e = set.examples[r];
    task[g] = IdOf(task_ids, e.task);
    int& cls = class_of_object[static_cast<size_t>(e.object)];
    if (cls < 0) cls = IdOf(class_ids, set.objects[static_cast<size_t>(e.object)].object_class);
    object_class[g] = cls;
    reader.Inputs(set, r, &values, &none);
    if (g == 0) numeric = values.size(), inputs.reserve(groups * numeric);
    inputs.insert(inputs.end(), values.begin(), values.end());
    ForEachCategory(options, set, r, [&](const std::string& key) { category.push_back(IdOf(category_ids, key)); });
    category_begin.push_back(static_cast<uint32_t>(category.size()));
  }
  std::vector<int> rank;
  tasks = SortedNames(task_ids, &rank);
  for (int& t : task) t = rank[static_cast<size_t>(t)];
  classes = SortedNames(class_ids, &rank);
  for (int& c : object_class) c = rank[static_cast<size_t>(c)];
  for (int& c : class_of_object)
    if (c >= 0) c = rank[static_cast<size_t>(c)];
  categories = SortedNames(category_ids, &rank);
  for (int& c : category) c = rank[static_cast<size_t>(c)];
}

Status ClassAgnosticOptions::Validate() const {
  if (!(l2 >= 0) || !std::isfinite(l2)) return InvalidArgumentError("class-agnostic head: l2 must be a finite value >= 0");
  if (max_iterations < 1) return InvalidArgumentError("class-agnostic head: max_iterations must be >= 1");
  if (min_class_contexts < 1) return InvalidArgumentError("class-agnostic head: min_class_contexts must be >= 1");
  if (!(memory_gain >= 0) || !std::isfinite(memory_gain) || !(memory_bandwidth > 0) || !std::isfinite(memory_bandwidth))
    return InvalidArgumentError("class-agnostic head: memory_gain must be >= 0 and memory_bandwidth > 0");
  return Status::Ok();
}

void ClassAgnosticHead::Inputs(const ExampleSet& set, size_t row, std::vector<double>* numeric,
                                 std::vector<int>* onehots) const {
  const GraspFeatures& g = set.grasp_of(row);
  numeric->clear();
  for (int k = 0; k < kSiteDims; ++k) numeric->push_back(k < static_cast<int>(g.site.size()) ? Finite(g.site[k]) : 0.0);
  numeric->push_back(g.dense.size() > kOpeningEntry ? Finite(g.dense[kOpeningEntry]) : 0.0);
  const size_t linear = numeric->size();
  for (size_t k = 0; k < linear; ++k) numeric->push_back((*numeric)[k] * (*numeric)[k]);
  if (options_.object_shape) {
    const std::vector<float>& o = set.object_of(row).dense;
    for (int k = 0; k < kShapeDims; ++k) {
      double v = k < static_cast<int>(o.size()) ? Finite(o[k]) : 0.0;
      if (k == 4) v = std::log1p(std::max(0.0, v));  // the volume in cm³ spans decades
      numeric->push_back(v);
    }
  }
  onehots->clear();
  ForEachCategory(options_, set, row, [&](const std::string& key) {
    auto it = category_index_.find(key);
    if (it != category_index_.end()) onehots->push_back(it->second);
  });
}

double ClassAgnosticHead::RawLogit(const ExampleSet& set, size_t row) const {
  thread_local std::vector<double> numeric;
  thread_local std::vector<int> onehots;
  Inputs(set, row, &numeric, &onehots);
  const size_t block = 1 + mean_.size();
  auto dot = [&](size_t offset) {
    double z = weights_[offset];
    for (size_t k = 0; k < numeric.size(); ++k) z += weights_[offset + 1 + k] * (numeric[k] - mean_[k]) * inv_std_[k];
    for (int c : onehots) z += weights_[offset + 1 + static_cast<size_t>(numeric_ + c)] * inv_std_[numeric_ + c];
    return z;
  };
  double z = dot(0);
  auto it = task_index_.find(set.examples[row].task);
  if (it != task_index_.end()) z += dot(block * (1 + static_cast<size_t>(it->second)));
  return z;
}

std::vector<double> ClassAgnosticHead::SiteKey(const ExampleSet& set, size_t row) const {
  thread_local std::vector<double> numeric;
  thread_local std::vector<int> onehots;
  Inputs(set, row, &numeric, &onehots);
  std::vector<double> key(kSiteDims + 1);
  for (int k = 0; k <= kSiteDims; ++k) key[k] = (numeric[k] - mean_[k]) * inv_std_[k];
  return key;
}

double ClassAgnosticHead::MemoryShift(const ExampleSet& set, size_t row) const {
  if (memory_.empty()) return 0.0;
  const Example& e = set.examples[row];
  const std::string& cls = set.object_of(row).object_class;
  const std::string& affordance = set.grasp_of(row).affordance;
  std::vector<double> key;
  double shift = 0.0;
  for (const Memory& m : memory_) {
    if (m.task != e.task || m.state != e.state || m.object_class != cls) continue;
    if (key.empty()) key = SiteKey(set, row);
    double d2 = 0.0;
    for (size_t k = 0; k < key.size(); ++k) d2 += (key[k] - m.site[k]) * (key[k] - m.site[k]);
    const double kernel = std::exp(-d2 / (2.0 * options_.memory_bandwidth * options_.memory_bandwidth));
    shift += options_.memory_gain * m.residual * kernel * (m.affordance == affordance ? 1.0 : 0.5);
  }
  return shift;
}

void ClassAgnosticHead::Contributions(const ExampleSet& set, size_t row, size_t max_terms,
                                      std::vector<Contribution>* out) const {
  static constexpr std::string_view kNumeric[] = {
      "site height", "site opening angle", "site |along|", "site |across|", "site along to the wide end", "opening distance",
      "site height²", "site opening angle²", "site |along|²", "site |across|²", "site along to the wide end²",
      "opening distance²", "shape: spherical", "shape: cylindrical", "shape: elongated (1)", "shape: elongated (2)",
      "shape: log volume", "shape: opening"};
  static_assert(std::size(kNumeric) == 2 * (kSiteDims + 1) + kShapeDims);
  thread_local std::vector<double> numeric;
  thread_local std::vector<int> onehots;
  Inputs(set, row, &numeric, &onehots);
  out->clear();
  const size_t block = 1 + mean_.size();
  auto it = task_index_.find(set.examples[row].task);
  const size_t task = it == task_index_.end() ? 0 : block * (1 + static_cast<size_t>(it->second));
  auto weight = [&](size_t k) { return weights_[k] + (task ? weights_[task + k] : 0.0); };
  for (size_t k = 0; k < numeric.size(); ++k)
    out->push_back({kNumeric[k], scale_ * weight(1 + k) * (numeric[k] - mean_[k]) * inv_std_[k]});
  for (int c : onehots) {
    const size_t col = static_cast<size_t>(numeric_ + c);
    out->push_back({categories_[static_cast<size_t>(c)], scale_ * weight(1 + col) * inv_std_[col]});
  }
  if (const double shift = MemoryShift(set, row); shift != 0.0) out->push_back({"taught labels nearby", shift});
  std::stable_sort(out->begin(), out->end(),
                   [](const Contribution& a, const Contribution& b) { return std::abs(a.value) > std::abs(b.value); });
  // The intercept and the calibration bias are the same for every grasp of a context: they set
  // the level, not the order, and come last (kept whatever max_terms, so the terms sum to Logit
  // when nothing was cut).
  if (max_terms > 0 && out->size() + 2 > max_terms) out->resize(max_terms > 2 ? max_terms - 2 : 0);
  out->push_back({"intercept", scale_ * weight(0)});
  out->push_back({"calibration bias", bias_});
}

double ClassAgnosticHead::Logit(const ExampleSet& set, size_t row) const {
  return scale_ * RawLogit(set, row) + bias_ + MemoryShift(set, row);
}
double ClassAgnosticHead::Suitable(const ExampleSet& set, size_t row) const { return Sigmoid(Logit(set, row)); }

StatusOr<ClassAgnosticHead> ClassAgnosticHead::Fit(const ExampleSet& set, std::span<const size_t> rows,
                                                   const ClassAgnosticOptions& options) {
  CAGE_RETURN_IF_ERROR(options.Validate());
  if (rows.empty()) return InvalidArgumentError("class-agnostic head: no training rows");
  for (size_t r : rows)
    if (r >= set.size()) return InvalidArgumentError("class-agnostic head: row " + std::to_string(r) + " out of range");

  // Rows with the same inputs (the same grasp of the same object under the same task, and the
  // same state when the head reads it) differ only in their labels: each such group enters the
  // loss once, with its row count and its count of suitable labels. The objective is the same;
  // the fit streams one dense row of standardised features per group on every iteration, so
  // what it holds per row is what a large graph pays (docs/model.md, "Memory and linearity").
  // The rows are grouped once: the calibration's leave-one-class-out fits take the groups of the
  // other classes (a group is one object's, so one class's), in the same order, with the same
  // counts, so their sums, and the heads, are the ones fitting their rows afresh would give.
  Grouping grouping;
  const bool reads_state = options.state || options.state_x_affordance;
  {
    // Ids in order of first appearance; a group is found through its grasp (a grasp's groups,
    // one per object, task and state, are few), not through a hash map over every row.
    std::unordered_map<std::string, int> state_ids, task_ids;
    constexpr uint32_t kNone = UINT32_MAX;
    std::vector<uint32_t> grasp_first(set.grasps.size(), kNone), next;  // chains of groups per grasp
    std::vector<GroupKey> keys;
    for (size_t r : rows) {
      const Example& e = set.examples[r];
      const GroupKey key{e.grasp, e.object, IdOf(task_ids, e.task), reads_state ? IdOf(state_ids, e.state) : -1};
      uint32_t* link = &grasp_first[static_cast<size_t>(e.grasp)];
      while (*link != kNone && !(keys[*link] == key)) link = &next[*link];
      const uint32_t g = *link != kNone ? *link : static_cast<uint32_t>(keys.size());
      if (g == keys.size()) {
        *link = g;  // before next grows: link may point into it
        keys.push_back(key);
        next.push_back(kNone);
        grouping.first_row.push_back(r);
        grouping.count.push_back(0.0);
        grouping.positive.push_back(0.0);
      }
      grouping.count[g] += 1.0;
      if (e.label == 1) grouping.positive[g] += 1.0;
    }
  }
  grouping.Read(set, options);
  std::vector<uint32_t> all(grouping.first_row.size());
  std::iota(all.begin(), all.end(), 0u);
  CAGE_ASSIGN_OR_RETURN(ClassAgnosticHead head, FitGroups(grouping, all, options));

  std::unordered_set<ContextKey, ContextKeyHash> contexts;  // a class's labelled contexts
  for (size_t r : rows) {
    const Example& e = set.examples[r];
    const std::string& cls = set.object_of(r).object_class;
    if (!cls.empty() && contexts.insert(ContextKey{cls, e.context, e.task, e.state, e.object}).second) ++head.class_contexts_[cls];
  }
  if (options.calibrate) CAGE_RETURN_IF_ERROR(head.Calibrate(set, rows, grouping));
  // The memory: the labels of classes too thin for the network, against the calibrated head.
  for (size_t r : rows) {
    const std::string& cls = set.object_of(r).object_class;
    if (cls.empty() || head.Fitted(cls) || head.memory_.size() >= kMaxMemory) continue;
    Memory m{set.examples[r].task, set.examples[r].state, cls, set.grasp_of(r).affordance, head.SiteKey(set, r), 0.0};
    m.residual = (set.examples[r].label == 1 ? 1.0 : 0.0) - Sigmoid(head.scale_ * head.RawLogit(set, r) + head.bias_);
    head.memory_.push_back(std::move(m));
  }
  return head;
}

StatusOr<ClassAgnosticHead> ClassAgnosticHead::FitGroups(const Grouping& grouping, std::span<const uint32_t> groups,
                                                         const ClassAgnosticOptions& options) {
  if (groups.empty()) return InvalidArgumentError("class-agnostic head: no training rows");
  ClassAgnosticHead head;
  head.options_ = options;
  // Tasks and categorical values of the groups, sorted (the grouping's names are): the columns
  // do not depend on the order of the rows. A group's rows share their task and their
  // categorical values.
  std::vector<int> block(grouping.tasks.size(), -1), column(grouping.categories.size(), -1);
  for (uint32_t g : groups) {
    block[static_cast<size_t>(grouping.task[g])] = 0;
    for (uint32_t k = grouping.category_begin[g]; k < grouping.category_begin[g + 1]; ++k)
      column[static_cast<size_t>(grouping.category[k])] = 0;
  }
  for (size_t t = 0; t < block.size(); ++t)
    if (block[t] == 0) {
      block[t] = static_cast<int>(head.tasks_.size());
      head.task_index_.emplace(grouping.tasks[t], block[t]);
      head.tasks_.push_back(grouping.tasks[t]);
    }
  for (size_t c = 0; c < column.size(); ++c)
    if (column[c] == 0) {
      column[c] = static_cast<int>(head.categories_.size());
      head.category_index_.emplace(grouping.categories[c], column[c]);
      head.categories_.push_back(grouping.categories[c]);
    }

  const size_t n_groups = groups.size();
  std::vector<int> group_task(n_groups);  // each group's task block
  std::vector<double> count(n_groups), positive(n_groups);
  double n = 0.0;
  for (size_t i = 0; i < n_groups; ++i) {
    group_task[i] = block[static_cast<size_t>(grouping.task[groups[i]])];
    count[i] = grouping.count[groups[i]];
    positive[i] = grouping.positive[groups[i]];
    n += count[i];
  }
  head.numeric_ = static_cast<int>(grouping.numeric);
  const size_t base = grouping.numeric + head.categories_.size();

  // Standardisation over the rows (a group counts as many times as it has rows): numeric entries
  // centred and scaled; one-hots scaled only (the intercept absorbs their mean).
  head.mean_.assign(base, 0.0);
  head.inv_std_.assign(base, 0.0);
  std::vector<double> sq(base, 0.0);
  std::vector<double> raw(n_groups * base, 0.0);  // the groups' inputs, one-hots as 1
  for (size_t g = 0; g < n_groups; ++g) {
    const double* numeric = grouping.inputs.data() + groups[g] * grouping.numeric;
    double* x = raw.data() + g * base;
    for (size_t k = 0; k < grouping.numeric; ++k) {
      x[k] = numeric[k];
      head.mean_[k] += count[g] * numeric[k], sq[k] += count[g] * numeric[k] * numeric[k];
    }
    for (uint32_t c = grouping.category_begin[groups[g]]; c < grouping.category_begin[groups[g] + 1]; ++c) {
      const size_t col = static_cast<size_t>(head.numeric_ + column[static_cast<size_t>(grouping.category[c])]);
      x[col] = 1.0;
      sq[col] += count[g];
    }
  }
  for (size_t k = 0; k < base; ++k) {
    const bool centred = k < static_cast<size_t>(head.numeric_);
    const double mean = centred ? head.mean_[k] / n : 0.0;
    const double var = centred ? sq[k] / n - mean * mean : (sq[k] / n) * (1.0 - sq[k] / n);
    head.mean_[k] = mean;
    head.inv_std_[k] = var > 1e-12 ? 1.0 / std::sqrt(var) : 0.0;
  }
  // Rows that all carry one label (none suitable, or all) say nothing about which inputs make a
  // grasp suitable: the exact optimum then has every input weight 0, but the solver would leave
  // rounding noise there, and a ranking by noise is no ranking. Such a head is its intercepts
  // only, and ties every grasp.
  const double suitable = std::accumulate(positive.begin(), positive.end(), 0.0);
  const bool contrast = suitable > 0 && suitable < n;
  for (size_t g = 0; g < n_groups; ++g) {
    double* x = raw.data() + g * base;
    for (size_t k = 0; k < base; ++k) x[k] = contrast ? (x[k] - head.mean_[k]) * head.inv_std_[k] : 0.0;
  }

  // The design: a shared block [1, features], then the row's task block, in the loss's loop.
  const size_t cols = (1 + base) * (1 + head.tasks_.size());
  head.weights_.assign(cols, 0.0);
  const GroupedDesign design{&raw, &group_task, &count, &positive, base, n};
  CAGE_RETURN_IF_ERROR(Minimise(new GroupedLogisticLoss(&design, cols, options.l2), options.max_iterations,
                                head.weights_.data(), "fit"));
  return head;
}

Status ClassAgnosticHead::Calibrate(const ExampleSet& set, std::span<const size_t> rows, const Grouping& grouping) {
  // Leave-one-class-out: the logits a head fitted without a class gives that class. The
  // grouping's classes are sorted, and "" (no class) is none to leave out.
  std::vector<std::vector<size_t>> by_class(grouping.classes.size());
  for (size_t r : rows)
    by_class[static_cast<size_t>(grouping.class_of_object[static_cast<size_t>(set.examples[r].object)])].push_back(r);
  size_t classes = 0;
  for (size_t c = 0; c < by_class.size(); ++c) classes += !grouping.classes[c].empty() && !by_class[c].empty();
  if (classes < 2) return Status::Ok();
  ClassAgnosticOptions inner = options_;
  inner.calibrate = false;
  std::vector<double> z, labels;
  // Each class's others are not empty: there are two classes or more, and a group is one
  // object's, so one class's.
  std::vector<uint32_t> others;
  for (size_t c = 0; c < by_class.size(); ++c) {
    if (grouping.classes[c].empty() || by_class[c].empty()) continue;
    others.clear();
    for (uint32_t g = 0; g < grouping.first_row.size(); ++g)
      if (grouping.object_class[g] != static_cast<int>(c)) others.push_back(g);
    CAGE_ASSIGN_OR_RETURN(ClassAgnosticHead without, FitGroups(grouping, others, inner));
    for (size_t r : by_class[c]) {
      z.push_back(without.RawLogit(set, r));
      labels.push_back(set.examples[r].label == 1 ? 1.0 : 0.0);
    }
  }
  double ab[2] = {0.0, 0.0};  // log scale, bias
  CAGE_RETURN_IF_ERROR(Minimise(new CalibrationLoss(&z, &labels), 100, ab, "calibration"));
  if (!std::isfinite(std::exp(ab[0])) || !std::isfinite(ab[1]))
    return InternalError("class-agnostic head: the calibration did not converge");
  scale_ = std::exp(ab[0]);
  bias_ = ab[1];
  calibration_classes_ = static_cast<int>(classes);
  return Status::Ok();
}

void ClassAgnosticHead::Serialize(std::string* out) const {
  internal::BinaryWriter w;
  const ClassAgnosticOptions& o = options_;
  for (bool b : {o.object_shape, o.shape_facts, o.part_affordance, o.state, o.state_x_affordance, o.calibrate})
    w.Pod<uint8_t>(b);
  w.Pod<double>(o.l2);
  w.Pod<int32_t>(o.max_iterations);
  w.Pod<int32_t>(numeric_);
  w.Pod<int32_t>(o.min_class_contexts);
  w.Pod<uint32_t>(static_cast<uint32_t>(class_contexts_.size()));
  for (const auto& [c, n] : class_contexts_) w.Str(c), w.Pod<int32_t>(n);
  for (const std::vector<std::string>* names : {&tasks_, &categories_}) {
    w.Pod<uint32_t>(static_cast<uint32_t>(names->size()));
    for (const std::string& s : *names) w.Str(s);
  }
  w.Array(mean_.data(), mean_.size());
  w.Array(inv_std_.data(), inv_std_.size());
  w.Array(weights_.data(), weights_.size());
  w.Pod<double>(scale_);
  w.Pod<double>(bias_);
  w.Pod<int32_t>(calibration_classes_);
  w.Pod<double>(o.memory_gain);
  w.Pod<double>(o.memory_bandwidth);
  w.Pod<uint32_t>(static_cast<uint32_t>(memory_.size()));
  for (const Memory& m : memory_) {
    for (const std::string* s : {&m.task, &m.state, &m.object_class, &m.affordance}) w.Str(*s);
    w.Array(m.site.data(), m.site.size());
    w.Pod<double>(m.residual);
  }
  *out += w.str();
}

StatusOr<ClassAgnosticHead> ClassAgnosticHead::Deserialize(std::string_view bytes) {
  const Status truncated = DataLossError("class-agnostic head truncated");
  internal::BinaryReader r(bytes);
  ClassAgnosticHead h;
  ClassAgnosticOptions& o = h.options_;
  for (bool* b : {&o.object_shape, &o.shape_facts, &o.part_affordance, &o.state, &o.state_x_affordance, &o.calibrate}) {
    uint8_t v;
    if (!r.Pod(&v)) return truncated;
    *b = v != 0;
  }
  if (!r.Pod(&o.l2) || !r.Pod(&o.max_iterations) || !r.Pod(&h.numeric_)) return truncated;
  if (Status s = o.Validate(); !s.ok()) return DataLossError("class-agnostic head options invalid: " + s.message());
  const int expected_numeric = 2 * (kSiteDims + 1) + (o.object_shape ? kShapeDims : 0);
  if (h.numeric_ != expected_numeric) return DataLossError("class-agnostic head: wrong number of numeric features");
  uint32_t class_count;
  if (!r.Pod(&o.min_class_contexts) || !r.Pod(&class_count) || class_count > (1u << 20)) return truncated;
  if (o.min_class_contexts < 1) return DataLossError("class-agnostic head: min_class_contexts < 1");
  for (uint32_t i = 0; i < class_count; ++i) {
    std::string c;
    int32_t n;
    if (!r.Str(&c) || !r.Pod(&n)) return truncated;
    if (n < 1 || !h.class_contexts_.emplace(std::move(c), n).second) return DataLossError("class-agnostic head: bad class count");
  }
  for (auto [names, index] : {std::pair{&h.tasks_, &h.task_index_}, std::pair{&h.categories_, &h.category_index_}}) {
    uint32_t count;
    if (!r.Pod(&count) || count > (1u << 20)) return truncated;
    for (uint32_t i = 0; i < count; ++i) {
      std::string s;
      if (!r.Str(&s)) return truncated;
      if (!index->emplace(s, static_cast<int>(names->size())).second) return DataLossError("class-agnostic head: duplicate name");
      names->push_back(std::move(s));
    }
  }
  if (!r.Array(&h.mean_) || !r.Array(&h.inv_std_) || !r.Array(&h.weights_)) return truncated;
  const size_t base = static_cast<size_t>(h.numeric_) + h.categories_.size();
  if (h.mean_.size() != base || h.inv_std_.size() != base || h.weights_.size() != (1 + base) * (1 + h.tasks_.size()))
    return DataLossError("class-agnostic head: sizes do not match its features");
  if (!r.Pod(&h.scale_) || !r.Pod(&h.bias_) || !r.Pod(&h.calibration_classes_)) return truncated;
  uint32_t memories;
  if (!r.Pod(&o.memory_gain) || !r.Pod(&o.memory_bandwidth) || !r.Pod(&memories)) return truncated;
  if (Status s = o.Validate(); !s.ok()) return DataLossError("class-agnostic head options invalid: " + s.message());
  if (memories > kMaxMemory) return DataLossError("class-agnostic head: memory too large");
  for (uint32_t i = 0; i < memories; ++i) {
    Memory& m = h.memory_.emplace_back();
    for (std::string* s : {&m.task, &m.state, &m.object_class, &m.affordance})
      if (!r.Str(s)) return truncated;
    if (!r.Array(&m.site) || !r.Pod(&m.residual)) return truncated;
    if (m.site.size() != kSiteDims + 1 || !std::isfinite(m.residual) || std::abs(m.residual) > 1.0)
      return DataLossError("class-agnostic head: invalid memory entry");
    for (double d : m.site)
      if (!std::isfinite(d)) return DataLossError("class-agnostic head: invalid memory entry");
  }
  if (!r.done()) return DataLossError("class-agnostic head: trailing bytes");
  for (const std::vector<double>* v : {&h.mean_, &h.inv_std_, &h.weights_})
    for (double d : *v)
      if (!std::isfinite(d)) return DataLossError("class-agnostic head holds non-finite values");
  if (!(h.scale_ > 0) || !std::isfinite(h.scale_) || !std::isfinite(h.bias_) || h.calibration_classes_ < 0)
    return DataLossError("class-agnostic head: invalid calibration");
  return h;
}

}  // namespace cage::embeddings
