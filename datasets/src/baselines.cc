#include "cage/datasets/baselines.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <tuple>

#include "cage/embeddings/model.h"

namespace cage::datasets {
namespace {

using embeddings::ExampleSet;

int Column(int label) { return label + 1; }  // -1, 0, 1 -> kColNotSuitable, kColNeutral, kColSuitable

Status CheckRows(const ExampleSet& set, std::span<const size_t> rows, const char* what) {
  for (size_t r : rows)
    if (r >= set.size()) return InvalidArgumentError(std::string(what) + " row " + std::to_string(r) + " out of range");
  return Status::Ok();
}

}  // namespace

Eigen::MatrixXd RandomBaseline(size_t rows, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Eigen::MatrixXd p(rows, 3);
  for (size_t i = 0; i < rows; ++i) {
    double s = u(rng), n = u(rng);
    p(i, embeddings::kColSuitable) = s;
    p(i, embeddings::kColNotSuitable) = n;
    p(i, embeddings::kColNeutral) = 0;
  }
  return p;
}

StatusOr<Eigen::MatrixXd> FrequencyTableBaseline(const ExampleSet& set, std::span<const size_t> train,
                                                 std::span<const size_t> test, const FrequencyTableOptions& options) {
  CAGE_RETURN_IF_ERROR(CheckRows(set, train, "train"));
  CAGE_RETURN_IF_ERROR(CheckRows(set, test, "test"));
  if (train.empty()) return InvalidArgumentError("frequency table: no training rows");
  using Counts = std::array<double, 3>;
  std::map<std::tuple<std::string, std::string, std::string>, Counts> full;  // task, state, affordance
  std::map<std::pair<std::string, std::string>, Counts> task_aff;
  std::map<std::string, Counts> task_only;
  Counts all{0, 0, 0};
  for (size_t r : train) {
    const auto& e = set.examples[r];
    const std::string& aff = set.grasp_of(r).affordance;
    int c = Column(e.label);
    full[{e.task, e.state, aff}][c] += 1;
    task_aff[{e.task, aff}][c] += 1;
    task_only[e.task][c] += 1;
    all[c] += 1;
  }
  Eigen::MatrixXd p(test.size(), 3);
  for (size_t i = 0; i < test.size(); ++i) {
    const auto& e = set.examples[test[i]];
    const std::string& aff = set.grasp_of(test[i]).affordance;
    const Counts* counts = &all;
    if (auto it = full.find({e.task, e.state, aff}); it != full.end()) counts = &it->second;
    else if (auto it2 = task_aff.find({e.task, aff}); it2 != task_aff.end()) counts = &it2->second;
    else if (auto it3 = task_only.find(e.task); it3 != task_only.end()) counts = &it3->second;
    double total = (*counts)[0] + (*counts)[1] + (*counts)[2] + 3 * options.alpha;
    for (int c = 0; c < 3; ++c) p(i, c) = ((*counts)[c] + options.alpha) / total;
  }
  return p;
}

std::vector<float> VisualFeatures(const ExampleSet& set, size_t row) {
  std::vector<float> out = set.grasp_of(row).dense;
  const auto& o = set.object_of(row).dense;
  out.insert(out.end(), o.begin(), o.end());
  return out;
}

StatusOr<Eigen::MatrixXd> VisualKnnBaseline(const ExampleSet& set, std::span<const size_t> train,
                                            std::span<const size_t> test, const VisualKnnOptions& options) {
  CAGE_RETURN_IF_ERROR(CheckRows(set, train, "train"));
  CAGE_RETURN_IF_ERROR(CheckRows(set, test, "test"));
  if (train.empty()) return InvalidArgumentError("visual k-NN: no training rows");
  if (options.k < 1) return InvalidArgumentError("visual k-NN: k must be >= 1");
  // Visual features belong to the grasp (and its object), so distances are computed once per
  // pair of grasps; task and state only add 2 per differing one-hot pair.
  const size_t grasps = set.grasps.size();
  std::vector<int> grasp_object(grasps, -1);
  for (const auto& e : set.examples) grasp_object[e.grasp] = e.object;
  size_t dim = 0;
  bool have_dim = false;
  for (size_t g = 0; g < grasps; ++g) {
    if (grasp_object[g] < 0) continue;
    size_t d = set.grasps[g].dense.size() + set.objects[grasp_object[g]].dense.size();
    if (have_dim && d != dim) return InvalidArgumentError("visual k-NN: grasps have dense features of different sizes");
    dim = d, have_dim = true;
  }
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(grasps, dim);
  for (size_t g = 0; g < grasps; ++g) {
    if (grasp_object[g] < 0) continue;
    const auto& gd = set.grasps[g].dense;
    const auto& od = set.objects[grasp_object[g]].dense;
    for (size_t j = 0; j < gd.size(); ++j) x(g, j) = std::isfinite(gd[j]) ? gd[j] : 0.0;
    for (size_t j = 0; j < od.size(); ++j) x(g, gd.size() + j) = std::isfinite(od[j]) ? od[j] : 0.0;
  }
  // Standardise with statistics over the training rows (each row counts once).
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(dim), sq = Eigen::VectorXd::Zero(dim);
  for (size_t r : train) {
    auto v = x.row(set.examples[r].grasp).transpose();
    mean += v;
    sq += v.cwiseProduct(v);
  }
  mean /= static_cast<double>(train.size());
  Eigen::VectorXd var = sq / static_cast<double>(train.size()) - mean.cwiseProduct(mean);
  for (size_t j = 0; j < dim; ++j) {
    double sd = var(j) > 1e-24 ? std::sqrt(var(j)) : 0.0;
    for (size_t g = 0; g < grasps; ++g) x(g, j) = sd > 0 ? (x(g, j) - mean(j)) / sd : 0.0;
  }
  Eigen::VectorXd norms = x.rowwise().squaredNorm();
  Eigen::MatrixXd d2 = (-2.0 * x * x.transpose()).colwise() + norms;
  d2.rowwise() += norms.transpose();
  for (size_t g = 0; g < grasps; ++g) d2(g, g) = 0;

  // One-hot task and state: a differing pair of one-hot columns adds 1 + 1 (unit) or, when the
  // columns are standardised too, 1 / var(a) + 1 / var(b) with var = p (1 - p) over training rows.
  std::map<std::string, double> task_weight, state_weight;
  {
    std::map<std::string, double> task_n, state_n;
    for (size_t r : train) task_n[set.examples[r].task] += 1, state_n[set.examples[r].state] += 1;
    auto weights = [&](const std::map<std::string, double>& n, std::map<std::string, double>& w) {
      for (const auto& [v, c] : n) {
        double p = c / static_cast<double>(train.size());
        w[v] = options.standardize_one_hot && p < 1 ? 1.0 / (p * (1 - p)) : 1.0;
      }
    };
    weights(task_n, task_weight);
    weights(state_n, state_weight);
  }
  auto weight_of = [](const std::map<std::string, double>& w, const std::string& v, bool standardized) {
    auto it = w.find(v);
    return it != w.end() ? it->second : (standardized ? 0.0 : 1.0);  // unseen value: its column is constant 0
  };
  // Task and state as small integer ids with their one-hot weights, so the n_test x n_train
  // distance loop compares integers, not strings.
  std::map<std::string, int> task_id, state_id;
  std::vector<double> task_w, state_w;
  auto id_of = [&](std::map<std::string, int>& ids, std::vector<double>& ws, const std::map<std::string, double>& w,
                   const std::string& v) {
    auto [it, added] = ids.emplace(v, static_cast<int>(ws.size()));
    if (added) ws.push_back(weight_of(w, v, options.standardize_one_hot));
    return it->second;
  };
  auto row_ids = [&](std::span<const size_t> rows, std::vector<int>* tasks, std::vector<int>* states) {
    for (size_t r : rows) {
      tasks->push_back(id_of(task_id, task_w, task_weight, set.examples[r].task));
      states->push_back(id_of(state_id, state_w, state_weight, set.examples[r].state));
    }
  };
  std::vector<int> train_task, train_state, test_task, test_state;
  row_ids(train, &train_task, &train_state);
  row_ids(test, &test_task, &test_state);
  const int k = std::min<int>(options.k, static_cast<int>(train.size()));
  Eigen::MatrixXd p(test.size(), 3);
  std::vector<std::pair<double, size_t>> cand(train.size());
  for (size_t i = 0; i < test.size(); ++i) {
    const int eg = set.examples[test[i]].grasp, et = test_task[i], es = test_state[i];
    for (size_t t = 0; t < train.size(); ++t) {
      double d = std::max(0.0, d2(eg, set.examples[train[t]].grasp));
      if (et != train_task[t]) d += task_w[et] + task_w[train_task[t]];
      if (es != train_state[t]) d += state_w[es] + state_w[train_state[t]];
      cand[t] = {d, t};
    }
    std::partial_sort(cand.begin(), cand.begin() + k, cand.end());
    double counts[3] = {0, 0, 0};
    for (int j = 0; j < k; ++j) counts[Column(set.examples[train[cand[j].second]].label)] += 1;
    for (int c = 0; c < 3; ++c) p(i, c) = counts[c] / k;
  }
  return p;
}

}  // namespace cage::datasets
