#include "cage/datasets/grasp_parts.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <Eigen/Dense>

namespace cage::datasets {

std::string_view GraspPartRuleName(GraspPartRule rule) {
  return rule == GraspPartRule::kSiteV2 ? kg::kGraspPartRuleV2 : kGraspPartRuleName;
}

StatusOr<GraspPartRule> ParseGraspPartRule(std::string_view name) {
  if (name == "v1" || name == kGraspPartRuleName) return GraspPartRule::kGeometricV1;
  if (name == "v2" || name == kg::kGraspPartRuleV2) return GraspPartRule::kSiteV2;
  return InvalidArgumentError("unknown grasp-part rule '" + std::string(name) + "' (v1 = " +
                              std::string(kGraspPartRuleName) + ", v2 = " + std::string(kg::kGraspPartRuleV2) + ")");
}

int AffordanceRank(std::string_view a) {
  if (a == "contain" || a == "opening" || a == "display" || a == "support" || a == "pound") return 0;
  if (a == "w_grasp") return 1;
  return 2;
}

std::vector<int> OneDimensionalKMeans(const std::vector<double>& values, int k) {
  const int n = static_cast<int>(values.size());
  std::vector<int> out(n, 0);
  if (n == 0 || k <= 1) return out;
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return values[a] < values[b]; });
  k = std::min(k, n);
  std::vector<double> prefix(n + 1, 0), prefix2(n + 1, 0);
  for (int i = 0; i < n; ++i) {
    double v = values[order[i]];
    prefix[i + 1] = prefix[i] + v;
    prefix2[i + 1] = prefix2[i] + v * v;
  }
  auto cost = [&](int i, int j) {  // sorted items [i, j)
    double s = prefix[j] - prefix[i], s2 = prefix2[j] - prefix2[i];
    return std::max(0.0, s2 - s * s / (j - i));
  };
  const double inf = std::numeric_limits<double>::infinity();
  // best[g][j]: first j items in g+1 groups; cut[g][j]: start of the last group.
  std::vector<std::vector<double>> best(k, std::vector<double>(n + 1, inf));
  std::vector<std::vector<int>> cut(k, std::vector<int>(n + 1, 0));
  for (int j = 1; j <= n; ++j) best[0][j] = cost(0, j);
  for (int g = 1; g < k; ++g)
    for (int j = g + 1; j <= n; ++j)
      for (int i = g; i < j; ++i) {
        double c = best[g - 1][i] + cost(i, j);
        if (c < best[g][j] - 1e-12) best[g][j] = c, cut[g][j] = i;
      }
  int j = n;
  for (int g = k - 1; g >= 0; --g) {
    int i = g == 0 ? 0 : cut[g][j];
    for (int t = i; t < j; ++t) out[order[t]] = g;
    j = i;
  }
  return out;
}

StatusOr<std::vector<int>> AssignGraspParts(const ObjectGeometry& object, const std::vector<GraspGeometry>& grasps) {
  const int k = static_cast<int>(object.part_affordances.size());
  if (k == 0) return std::vector<int>(grasps.size(), -1);
  for (size_t i = 0; i < grasps.size(); ++i) {
    const auto& g = grasps[i];
    if (!std::isfinite(g.opening_angle) || !std::isfinite(g.opening_distance) ||
        !std::all_of(g.relative_position.begin(), g.relative_position.end(), [](double v) { return std::isfinite(v); }))
      return InvalidArgumentError("grasp " + std::to_string(i) + ": non-finite geometry");
  }
  // Step 1: parts in (rank, listed order).
  std::vector<int> parts(k);
  std::iota(parts.begin(), parts.end(), 0);
  std::stable_sort(parts.begin(), parts.end(), [&](int a, int b) {
    return AffordanceRank(object.part_affordances[a]) < AffordanceRank(object.part_affordances[b]);
  });
  if (k == 1) return std::vector<int>(grasps.size(), 0);

  // Step 2: working-end score.
  const bool has_opening = object.descriptor.size() >= 6 && object.descriptor[5] > 0.5f;
  std::vector<double> e(grasps.size(), 0.0);
  if (has_opening) {
    for (size_t i = 0; i < grasps.size(); ++i) e[i] = grasps[i].opening_angle;
  } else if (!grasps.empty()) {
    Eigen::MatrixXd p(grasps.size(), 3);
    for (size_t i = 0; i < grasps.size(); ++i)
      for (int a = 0; a < 3; ++a) p(i, a) = grasps[i].relative_position[a];
    Eigen::RowVector3d mean = p.colwise().mean();
    Eigen::MatrixXd c = p.rowwise() - mean;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(c.transpose() * c);
    Eigen::Vector3d axis = eig.eigenvectors().col(2);  // largest eigenvalue
    // Deterministic sign first (largest component positive), then the blade rule.
    int big = 0;
    axis.cwiseAbs().maxCoeff(&big);
    if (axis(big) < 0) axis = -axis;
    double spread[2] = {0, 0};
    int count[2] = {0, 0};
    for (size_t i = 0; i < grasps.size(); ++i) {
      Eigen::Vector3d v = c.row(i).transpose();
      double t = v.dot(axis);
      e[i] = t;
      int side = t >= 0 ? 0 : 1;
      spread[side] += (v - t * axis).squaredNorm();
      ++count[side];
    }
    double pos = count[0] ? spread[0] / count[0] : 0, neg = count[1] ? spread[1] / count[1] : 0;
    if (neg > pos)
      for (double& v : e) v = -v;
  }

  // Step 3: groups from the highest scores down to parts in order.
  std::vector<int> group = OneDimensionalKMeans(e, k);
  int groups = group.empty() ? 0 : *std::max_element(group.begin(), group.end()) + 1;
  std::vector<int> out(grasps.size(), parts.front());
  for (size_t i = 0; i < grasps.size(); ++i) {
    int from_top = groups - 1 - group[i];  // 0 = highest scores
    out[i] = parts[std::min(from_top, k - 1)];
  }
  return out;
}

}  // namespace cage::datasets
