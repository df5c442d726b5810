#include "detail/skeleton_fan.h"

#include <skelarap/laplacian.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace skelarap::detail {

std::vector<int> distinct_fan(const std::vector<int>& ray_vertices) {
  std::vector<int> fan;
  for (int v : ray_vertices)
    if (std::find(fan.begin(), fan.end(), v) == fan.end()) fan.push_back(v);
  return fan;
}

namespace {
// r's part perpendicular to the unit axis; zero when r is on the axis (no angle).
Eigen::Vector3d radial_part(const Eigen::Vector3d& r, const Eigen::Vector3d& axis) {
  const Eigen::Vector3d radial = r - r.dot(axis) * axis;
  return radial.norm() <= 1e-12 * r.norm() ? Eigen::Vector3d::Zero() : radial;
}
}  // namespace

std::vector<int> unstacked_fan(const Eigen::Vector3d& center, const Eigen::Vector3d& axis,
                               const std::vector<Eigen::Vector3d>& fan) {
  constexpr double kStacked = 1e-9;  // rad
  auto stacked = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    if (a.isZero(0) || b.isZero(0)) return false;
    return std::abs(std::atan2(a.cross(b).dot(axis), a.dot(b))) <= kStacked;
  };
  std::vector<int> kept;
  std::vector<Eigen::Vector3d> radial;
  for (size_t i = 0; i < fan.size(); ++i) {
    const Eigen::Vector3d r = radial_part(fan[i] - center, axis);
    if (!radial.empty() && stacked(radial.back(), r)) continue;
    kept.push_back(static_cast<int>(i));
    radial.push_back(r);
  }
  while (kept.size() > 1 && stacked(radial.back(), radial.front())) kept.pop_back(), radial.pop_back();
  return kept;
}

bool fan_is_star_shaped(const Eigen::Vector3d& center, const Eigen::Vector3d& axis,
                        const std::vector<Eigen::Vector3d>& fan) {
  const size_t m = fan.size();
  if (m < 3) return false;
  std::vector<Eigen::Vector3d> radial(m);
  for (size_t i = 0; i < m; ++i) {
    radial[i] = radial_part(fan[i] - center, axis);
    if (radial[i].isZero(0)) return false;  // on the axis: no angle
  }
  double total = 0;
  for (size_t i = 0; i < m; ++i) {
    const Eigen::Vector3d& a = radial[i];
    const Eigen::Vector3d& b = radial[(i + 1) % m];
    // Signed turn from a to b about the axis, in (-π, π].
    const double turn = std::atan2(a.cross(b).dot(axis), a.dot(b));
    if (!(turn > 0 && turn < std::numbers::pi)) return false;
    total += turn;
  }
  // Every turn is in (0, π), so the total is a positive multiple of 2π; one turn only.
  return std::abs(total - 2 * std::numbers::pi) < 1e-6;
}

std::vector<double> fan_cotangent_weights(const Eigen::Vector3d& center,
                                          const std::vector<Eigen::Vector3d>& fan) {
  const size_t m = fan.size();
  std::vector<double> w(m);
  for (size_t i = 0; i < m; ++i) {
    const Eigen::Vector3d& j = fan[i];
    const Eigen::Vector3d& prev = fan[(i + m - 1) % m];
    const Eigen::Vector3d& next = fan[(i + 1) % m];
    // (laplacian.h: a flat triangle gives a large finite value, which the caller's clamp
    // then bounds, instead of an infinity or a NaN)
    const double cot_alpha = cotangent(prev, center, j);
    const double cot_beta = cotangent(next, center, j);
    w[i] = 0.5 * (cot_alpha + cot_beta);
  }
  return w;
}

}  // namespace skelarap::detail
