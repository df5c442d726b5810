#include <skelarap/metrics.h>

#include "detail/argument_checks.h"
#include "detail/parallel.h"
#include "detail/volume_sum.h"

#include <tbb/parallel_invoke.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <utility>

namespace skelarap {

double volume_error(double rest_volume, double volume) {
  return rest_volume == 0 ? 0 : std::abs(volume - rest_volume) / std::abs(rest_volume);
}

namespace {
// volume_problem with the rest mesh's signed volume known (DeformationMeter has it).
std::string volume_problem_of(const Mesh& rest, double volume) {
  const ClosedSurfaceCheck closed = check_closed(rest);
  if (!closed.closed()) return "the volume needs " + closed.requirement + ", but " + closed.problem;
  if (encloses_no_volume(volume, bounding_box_diagonal(rest.V))) {
    std::ostringstream s;
    s << "the surface is closed but encloses no volume (" << volume << "): "
      << (std::isfinite(volume) ? why_no_volume(rest) : "its coordinates are beyond the double range");
    return s.str();
  }
  return {};
}
}  // namespace

std::string volume_problem(const Mesh& rest) { return volume_problem_of(rest, signed_volume(rest.V, rest.F)); }

namespace {
// sqrt(mean over the edges of ((l' − l) / l)²), the rest lengths l given (all positive).
double relative_length_rms(const std::vector<Edge>& edges, const std::vector<double>& rest_length,
                           const Eigen::MatrixX3d& deformed) {
  double sum = 0;
  for (size_t k = 0; k < edges.size(); ++k) {
    const double l = rest_length[k];
    const double ld = (deformed.row(edges[k][0]) - deformed.row(edges[k][1])).norm();
    sum += ((ld - l) / l) * ((ld - l) / l);
  }
  return edges.empty() ? 0 : std::sqrt(sum / static_cast<double>(edges.size()));
}

// The edges whose rest length is more than kShortEdgeFactor of the mean rest length,
// and those lengths. A zero-length edge has no relative change; an edge much shorter
// than the others (two vertices a tiny distance apart) has one that says nothing of the
// shape: its cotangent weight is clamped (at kMaxCotangentWeight = 1e4, i.e. where an
// edge is about 1e-4 of its triangles' other sides), so the energy does not hold it to
// its length, and a bend that leaves it 2e-7 long instead of 1e-12 (a change of 2e-8 of
// the mesh's size) multiplied it by 2e5: one such edge made the capsule bend's edge
// error 3100 instead of 0.056.
void edges_of_measurable_length(const Eigen::MatrixX3d& rest, const std::vector<Edge>& edges, std::vector<Edge>& kept,
                                std::vector<double>& length) {
  std::vector<double> all(edges.size());
  double mean = 0;
  for (size_t k = 0; k < edges.size(); ++k) {
    all[k] = (rest.row(edges[k][0]) - rest.row(edges[k][1])).norm();
    mean += all[k];
  }
  if (!edges.empty()) mean /= static_cast<double>(edges.size());
  for (size_t k = 0; k < edges.size(); ++k) {
    if (!(all[k] > kShortEdgeFactor * mean)) continue;  // zero-length ones too (mean >= 0)
    kept.push_back(edges[k]);
    length.push_back(all[k]);
  }
}
}  // namespace

double edge_length_error(const Eigen::MatrixX3d& rest, const Eigen::MatrixX3d& deformed, const std::vector<Edge>& edges) {
  detail::require_rows(deformed.rows(), rest.rows(), "edge_length_error", "the deformed positions", "one row per rest position");
  detail::require_finite_rows(deformed, "edge_length_error", "the deformed positions");
  for (const Edge& e : edges)
    for (int end : e) detail::require_index(end, rest.rows(), "edge_length_error", "an edge has the vertex");
  std::vector<Edge> kept;
  std::vector<double> length;
  edges_of_measurable_length(rest, edges, kept, length);
  return relative_length_rms(kept, length, deformed);
}

namespace {
// max_target_error, its messages naming `function` (the one the caller called).
double max_target_error_of(const Eigen::MatrixX3d& deformed, const std::vector<int>& vertices,
                           const Eigen::MatrixX3d& targets, const char* function) {
  detail::require_rows(targets.rows(), static_cast<Eigen::Index>(vertices.size()), function, "the targets",
                       "one per constrained vertex");
  for (int v : vertices) detail::require_index(v, deformed.rows(), function, "the constrained vertex has the");
  // A NaN distance would drop out of the maximum (std::max keeps the first), and a handle
  // error of 0 would pass for met.
  for (Eigen::Index k = 0; k < targets.rows(); ++k)
    if (!detail::deformable_position(targets.row(k))) {
      std::ostringstream s;  // (std::to_string has no nan)
      s << function << ": the target of constrained vertex " << vertices[static_cast<size_t>(k)] << " (row " << k << ") is ("
        << targets(k, 0) << ", " << targets(k, 1) << ", " << targets(k, 2) << "), not finite or beyond ±1e100";
      throw InvalidInput(s.str());
    }
  for (int v : vertices)
    if (!deformed.row(v).allFinite()) {
      std::ostringstream s;
      s << function << ": constrained vertex " << v << " is at (" << deformed(v, 0) << ", " << deformed(v, 1) << ", "
        << deformed(v, 2) << ") in the deformed positions, not a finite position";
      throw InvalidInput(s.str());
    }
  double e = 0;
  for (size_t k = 0; k < vertices.size(); ++k)
    e = std::max(e, (deformed.row(vertices[k]) - targets.row(static_cast<Eigen::Index>(k))).norm());
  return e;
}
}  // namespace

double max_target_error(const Eigen::MatrixX3d& deformed, const std::vector<int>& vertices, const Eigen::MatrixX3d& targets) {
  return max_target_error_of(deformed, vertices, targets, "max_target_error");
}

namespace {
// x times 2^-exponent, exactly (no rounding, as long as nothing underflows to a subnormal).
Eigen::Vector3d times_power_of_two(const Eigen::Vector3d& x, int exponent) {
  return x.unaryExpr([exponent](double c) { return std::ldexp(c, -exponent); });
}

// The normal of face f of F with positions V, not normalized but scaled by a power of
// two (exact) to a largest component in [1, 2): the fold test multiplies four of them,
// which underflowed to 0 (or overflowed) for coordinates of 1e-40 (1e40) and found no
// fold there, where the deformer works from 1e-100 to 1e100.
Eigen::Vector3d face_normal(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F, Eigen::Index f) {
  const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double largest = n.cwiseAbs().maxCoeff();
  if (!(largest > 0) || !std::isfinite(largest)) return n;
  return times_power_of_two(n, std::ilogb(largest));
}

// Whether face f at rest is no needle or sliver: twice its area at least 1e-3 of its
// longest side squared (an angle of about 0.1 degree or more; the shared meshes' least
// is 0.012, horse_6k's). A needle's normal turns over when its short side moves by round-off
// of the shape: 200 edges of a capsule split at 1e-6 of their length were 16 folded edges
// under a bend of 0.2 that folds nothing on the clean capsule, 70 with LSE. Measured in
// a frame scaled by a power of two (exact), so at any coordinate scale.
bool well_shaped(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F, Eigen::Index f) {
  constexpr double kLeastShape = 1e-3;
  const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
  const double largest = std::max((b - a).cwiseAbs().maxCoeff(), (c - a).cwiseAbs().maxCoeff());
  if (!(largest > 0) || !std::isfinite(largest)) return false;
  const int exponent = std::ilogb(largest);
  const Eigen::Vector3d u = times_power_of_two(b - a, exponent), w = times_power_of_two(c - a, exponent);
  const double longest = std::max({u.squaredNorm(), w.squaredNorm(), (u - w).squaredNorm()});
  return u.cross(w).norm() >= kLeastShape * longest;
}

// The angle between two normals, accurate near 0 and pi; negative when one is zero.
double normal_angle(const Eigen::Vector3d& n, const Eigen::Vector3d& m) {
  const double s = n.cross(m).norm(), c = n.dot(m);
  return s == 0 && c == 0 ? -1.0 : std::atan2(s, c);
}

// Calls hinge(a, b, f, g) for every edge (a < b) shared by exactly two faces f, g, in
// increasing (a, b).
template <class Hinge>
void for_each_hinge(const Eigen::MatrixX3i& F, Hinge hinge) {
  std::vector<std::array<int, 3>> sides;  // (smaller vertex, larger vertex, face)
  sides.reserve(static_cast<size_t>(3 * F.rows()));
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      sides.push_back({std::min(a, b), std::max(a, b), f});
    }
  std::sort(sides.begin(), sides.end());
  for (size_t i = 0; i < sides.size();) {
    size_t j = i + 1;
    while (j < sides.size() && sides[j][0] == sides[i][0] && sides[j][1] == sides[i][1]) ++j;
    if (j - i == 2) hinge(sides[i][0], sides[i][1], sides[i][2], sides[i + 1][2]);
    i = j;
  }
}

// A hinge folds when its normals turned more than 90° further apart than at rest: the
// angle between them above a + 90°, a the rest angle, i.e. their cosine below −sin a (a
// hinge with a ≥ 90° cannot: the angle is at most 180°). In cosines, so that a frame
// takes no arc tangent per hinge; the same test for the meter and folded_edges().
bool can_fold(double rest_angle) { return rest_angle >= 0 && rest_angle < std::acos(0.0); }
bool folds(double fold_cosine, const Eigen::Vector3d& n, const Eigen::Vector3d& m) {
  const double lengths = std::sqrt(n.squaredNorm() * m.squaredNorm());
  return lengths > 0 && n.dot(m) < fold_cosine * lengths;
}
}  // namespace

FoldedEdges folded_edges(const Eigen::MatrixX3d& rest, const Eigen::MatrixX3d& deformed, const Eigen::MatrixX3i& F) {
  detail::require_rows(deformed.rows(), rest.rows(), "folded_edges", "the deformed positions", "one row per rest position");
  detail::require_finite_rows(deformed, "folded_edges", "the deformed positions");
  detail::require_faces_in_range(F, rest.rows(), "folded_edges");
  FoldedEdges folded;
  for_each_hinge(F, [&](int a, int b, int f, int g) {
    if (!well_shaped(rest, F, f) || !well_shaped(rest, F, g)) return;
    const double at_rest = normal_angle(face_normal(rest, F, f), face_normal(rest, F, g));
    if (can_fold(at_rest) && folds(-std::sin(at_rest), face_normal(deformed, F, f), face_normal(deformed, F, g)))
      if (folded.count++ == 0) folded.first = {a, b};
  });
  return folded;
}

DeformationErrors measure_deformation(const Mesh& rest, const Eigen::MatrixX3d& deformed,
                                      const std::vector<int>& constrained, const Eigen::MatrixX3d& targets) {
  return DeformationMeter(rest).measure(deformed, constrained, targets);
}

DeformationMeter::DeformationMeter(const Mesh& rest) : F_(rest.F), vertex_count_(rest.V.rows()) {
  detail::require_faces_in_range(rest.F, rest.V.rows(), "measure_deformation");
  volume_rest_ = signed_volume(rest.V, rest.F);
  volume_defined_ = volume_problem_of(rest, volume_rest_).empty();
  std::vector<char> used(static_cast<size_t>(rest.V.rows()), 0);
  for (Eigen::Index f = 0; f < F_.rows(); ++f)
    for (int k = 0; k < 3; ++k) used[static_cast<size_t>(F_(f, k))] = 1;
  for (int v = 0; v < static_cast<int>(used.size()); ++v)
    if (used[static_cast<size_t>(v)]) corners_.push_back(v);
  edges_of_measurable_length(rest.V, unique_edges(rest.F), edges_, length_);
  for_each_hinge(rest.F, [&](int a, int b, int f, int g) {
    if (!well_shaped(rest.V, rest.F, f) || !well_shaped(rest.V, rest.F, g)) return;
    const double at_rest = normal_angle(face_normal(rest.V, rest.F, f), face_normal(rest.V, rest.F, g));
    if (can_fold(at_rest)) hinges_.push_back({f, g, {a, b}, -std::sin(at_rest)});
  });
}

double DeformationMeter::volume(const Eigen::MatrixX3d& deformed) const {
  // signed_volume(deformed, F_) to the bit, without its check of the faces (done at
  // set-up) and with the frame's box over the corner vertices once each, in order
  // (min and max do not round: any order gives the same box).
  if (corners_.empty()) return 0;
  Eigen::RowVector3d lo = deformed.row(corners_[0]), hi = lo;
  for (int v : corners_) {
    lo = lo.cwiseMin(deformed.row(v));
    hi = hi.cwiseMax(deformed.row(v));
  }
  return detail::volume_in_units(deformed, F_, detail::frame_of_box(lo, hi, detail::median_corner(deformed, F_)));
}

FoldedEdges DeformationMeter::folded(const Eigen::MatrixX3d& deformed) const {
  // In parallel blocks of hinges, each block's count and first folded hinge, combined in
  // block order: the figures of one pass in hinge order (integers: no rounding to differ).
  const int hinges = static_cast<int>(hinges_.size()), blocks = (hinges + kHingeBlock - 1) / kHingeBlock;
  // Each face's normal once (a face is in up to three hinges).
  const int faces = static_cast<int>(F_.rows());
  std::vector<Eigen::Vector3d> normal(static_cast<size_t>(faces));
  detail::parallel_for_blocks(faces, [&](int lo, int hi) {
    for (int f = lo; f < hi; ++f) normal[static_cast<size_t>(f)] = face_normal(deformed, F_, f);
  }, 4 * kHingeBlock, kHingeBlock);
  std::vector<std::pair<int, int>> partial(static_cast<size_t>(blocks), {0, -1});  // (count, first hinge)
  detail::parallel_for_blocks(blocks, [&](int b0, int b1) {
    for (int b = b0; b < b1; ++b) {
      auto& [count, first] = partial[static_cast<size_t>(b)];
      for (int k = b * kHingeBlock, end = std::min(hinges, k + kHingeBlock); k < end; ++k) {
        const Hinge& h = hinges_[static_cast<size_t>(k)];
        if (folds(h.fold_cosine, normal[static_cast<size_t>(h.f)], normal[static_cast<size_t>(h.g)]) && count++ == 0) first = k;
      }
    }
  }, 2, 1);
  FoldedEdges folded;
  for (const auto& [count, first] : partial) {
    if (count > 0 && folded.count == 0) folded.first = hinges_[static_cast<size_t>(first)].edge;
    folded.count += count;
  }
  return folded;
}

DeformationErrors DeformationMeter::measure(const Eigen::MatrixX3d& deformed, const std::vector<int>& constrained,
                                            const Eigen::MatrixX3d& targets) const {
  detail::require_rows(deformed.rows(), vertex_count_, "measure_deformation", "the deformed positions",
                       "one row per vertex of the rest mesh");
  detail::require_finite_rows(deformed, "measure_deformation", "the deformed positions");
  DeformationErrors m;
  m.volume_rest = volume_rest_;
  m.handle_error = max_target_error_of(deformed, constrained, targets, "measure_deformation");
  // The volume and the edge lengths are one serial sum each (their rounding as
  // signed_volume's and edge_length_error's), run as two tasks beside the fold test's
  // parallel blocks. Below one block of hinges (about 1,400 vertices), starting the other
  // threads costs more than it saves.
  auto volume_sum = [&] { m.volume = volume(deformed); };
  auto length_sum = [&] { m.edge_error = relative_length_rms(edges_, length_, deformed); };
  auto fold_test = [&] { m.folded = folded(deformed); };
  if (hinges_.size() < static_cast<size_t>(kHingeBlock)) {
    volume_sum();
    length_sum();
    fold_test();
  } else {
    detail::IsolatedContext isolated;
    tbb::parallel_invoke(volume_sum, length_sum, fold_test, isolated.context);
  }
  m.volume_defined = volume_defined_;
  m.volume_error = volume_defined_ ? volume_error(m.volume_rest, m.volume) : 0;
  return m;
}

}  // namespace skelarap
