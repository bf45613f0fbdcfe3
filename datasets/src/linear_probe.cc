#include "cage/datasets/linear_probe.h"

#include <ceres/ceres.h>

#include <cmath>
#include <map>
#include <string>

#include "cage/embeddings/model.h"

namespace cage::datasets {
namespace {

using embeddings::ExampleSet;

constexpr int kSiteDims = 5;

// Mean NLL of the logistic model + l2/2 |w|² over a dense design matrix (rows = examples).
class LogisticLoss final : public ceres::FirstOrderFunction {
 public:
  LogisticLoss(const Eigen::MatrixXd* x, const Eigen::VectorXd* y, double l2) : x_(x), y_(y), l2_(l2) {}
  bool Evaluate(const double* parameters, double* cost, double* gradient) const override {
    const Eigen::Map<const Eigen::VectorXd> w(parameters, x_->cols());
    const Eigen::VectorXd z = *x_ * w;
    const double n = static_cast<double>(x_->rows());
    double loss = 0;
    Eigen::VectorXd residual(z.size());
    for (Eigen::Index i = 0; i < z.size(); ++i) {
      // log(1 + e^z) - y z, stably; its derivative is sigmoid(z) - y.
      const double zi = z(i);
      loss += (zi > 0 ? zi + std::log1p(std::exp(-zi)) : std::log1p(std::exp(zi))) - (*y_)(i) * zi;
      residual(i) = 1.0 / (1.0 + std::exp(-zi)) - (*y_)(i);
    }
    cost[0] = loss / n + 0.5 * l2_ * w.squaredNorm();
    if (gradient) {
      Eigen::Map<Eigen::VectorXd> g(gradient, x_->cols());
      g = x_->transpose() * residual / n + l2_ * w;
    }
    return true;
  }
  int NumParameters() const override { return static_cast<int>(x_->cols()); }

 private:
  const Eigen::MatrixXd* x_;
  const Eigen::VectorXd* y_;
  double l2_;
};

double Finite(double v) { return std::isfinite(v) ? v : 0.0; }

}  // namespace

std::vector<double> InvariantGraspFeatures(const ExampleSet& set, size_t row, bool object_shape) {
  const embeddings::GraspFeatures& g = set.grasp_of(row);
  std::vector<double> f;
  f.reserve(2 * (kSiteDims + 1) + 6);
  for (int k = 0; k < kSiteDims; ++k) f.push_back(k < static_cast<int>(g.site.size()) ? Finite(g.site[k]) : 0.0);
  // SG14000 layout: entry 3 the opening angle (also site[1]), entry 4 the opening distance.
  f.push_back(g.dense.size() > 4 ? Finite(g.dense[4]) : 0.0);
  const size_t linear = f.size();
  for (size_t k = 0; k < linear; ++k) f.push_back(f[k] * f[k]);
  if (object_shape) {
    const std::vector<float>& o = set.object_of(row).dense;
    for (size_t k = 0; k < 6; ++k) {
      double v = k < o.size() ? Finite(o[k]) : 0.0;
      if (k == 4) v = std::log1p(std::max(0.0, v));  // the volume in cm³ spans decades
      f.push_back(v);
    }
  }
  return f;
}

StatusOr<Eigen::MatrixXd> LinearProbeBaseline(const ExampleSet& set, std::span<const size_t> train,
                                              std::span<const size_t> test, const LinearProbeOptions& options) {
  for (size_t r : train)
    if (r >= set.size()) return InvalidArgumentError("linear probe: train row " + std::to_string(r) + " out of range");
  for (size_t r : test)
    if (r >= set.size()) return InvalidArgumentError("linear probe: test row " + std::to_string(r) + " out of range");
  if (train.empty()) return InvalidArgumentError("linear probe: no training rows");
  if (!(options.l2 >= 0) || options.max_iterations < 1)
    return InvalidArgumentError("linear probe: l2 must be >= 0 and max_iterations >= 1");

  // Tasks of the training rows; a test task never trained on gets the shared block only.
  std::map<std::string, int> task_index;
  for (size_t r : train) task_index.emplace(set.examples[r].task, 0);
  int next = 0;
  for (auto& [task, index] : task_index) index = next++;
  // The training rows' features, read once: for the statistics and for the design matrix.
  std::vector<std::vector<double>> train_features;
  train_features.reserve(train.size());
  for (size_t r : train) train_features.push_back(InvariantGraspFeatures(set, r, options.object_shape));
  const size_t base = train_features.front().size();

  // Standardisation statistics over the training rows.
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(base));
  Eigen::VectorXd sq = mean;
  for (const std::vector<double>& f : train_features) {
    const Eigen::Map<const Eigen::VectorXd> v(f.data(), static_cast<Eigen::Index>(f.size()));
    mean += v;
    sq += v.cwiseProduct(v);
  }
  const double n = static_cast<double>(train.size());
  mean /= n;
  Eigen::VectorXd scale = (sq / n - mean.cwiseProduct(mean)).cwiseMax(0.0).cwiseSqrt();
  for (Eigen::Index k = 0; k < scale.size(); ++k) scale(k) = scale(k) > 1e-12 ? 1.0 / scale(k) : 0.0;

  // Columns: a shared block [1, features], then per task [1, features].
  const Eigen::Index block = static_cast<Eigen::Index>(base) + 1;
  const Eigen::Index cols = block * (1 + static_cast<Eigen::Index>(task_index.size()));
  auto fill = [&](size_t r, const std::vector<double>& f, Eigen::RowVectorXd& out) {
    out.setZero(cols);
    Eigen::RowVectorXd z(block);
    z(0) = 1.0;
    for (size_t k = 0; k < base; ++k) z(static_cast<Eigen::Index>(k) + 1) = (f[k] - mean(k)) * scale(k);
    out.head(block) = z;
    auto it = task_index.find(set.examples[r].task);
    if (it != task_index.end()) out.segment(block * (1 + it->second), block) = z;
  };
  Eigen::MatrixXd x(static_cast<Eigen::Index>(train.size()), cols);
  Eigen::VectorXd y(static_cast<Eigen::Index>(train.size()));
  Eigen::RowVectorXd row(cols);
  for (size_t i = 0; i < train.size(); ++i) {
    fill(train[i], train_features[i], row);
    x.row(static_cast<Eigen::Index>(i)) = row;
    y(static_cast<Eigen::Index>(i)) = set.examples[train[i]].label == 1 ? 1.0 : 0.0;
  }

  std::vector<double> w(static_cast<size_t>(cols), 0.0);
  ceres::GradientProblem problem(new LogisticLoss(&x, &y, options.l2));
  ceres::GradientProblemSolver::Options solver;
  solver.line_search_direction_type = ceres::LBFGS;
  solver.max_num_iterations = options.max_iterations;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;
  ceres::GradientProblemSolver::Summary summary;
  ceres::Solve(solver, problem, w.data(), &summary);
  if (summary.termination_type == ceres::FAILURE)
    return InternalError("linear probe: the solver failed: " + summary.message);
  const Eigen::Map<const Eigen::VectorXd> weights(w.data(), cols);

  Eigen::MatrixXd p(static_cast<Eigen::Index>(test.size()), 3);
  for (size_t i = 0; i < test.size(); ++i) {
    fill(test[i], InvariantGraspFeatures(set, test[i], options.object_shape), row);
    const double ps = 1.0 / (1.0 + std::exp(-row.dot(weights)));
    const auto ri = static_cast<Eigen::Index>(i);
    p(ri, embeddings::kColSuitable) = ps;
    p(ri, embeddings::kColNeutral) = 0.0;
    p(ri, embeddings::kColNotSuitable) = 1.0 - ps;
  }
  return p;
}

}  // namespace cage::datasets
