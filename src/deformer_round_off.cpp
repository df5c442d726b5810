// The global step's guards against round-off: each soft-constrained part put on its
// targets' centroid, the least-squares form's shifts and its check at set-up, the volume
// frame that follows the handles, and what a factorization that round-off fails says.
// Each one was a wrong answer without a word (the tests named in their comments).
#include "deformer_impl.h"
#include "detail/argument_checks.h"

#include <sstream>

namespace skelarap {

// With every rotation I and the targets at rest, the rest shape p is the least-squares
// solution, so the solve's answer to that right-hand side shows how far round-off takes
// it: one more solve at set-up. The least-squares form's normal equations square the
// weights' spread, and with a skeleton weight of 1e5 the 302-vertex capsule anchored at
// rest came out 0.65 from rest, 6.3 at 1e6, without a word. The check now also counts
// the refinement steps that bring it back, which every solve then takes (test
// LeastSquaresForm.AnInaccurateSolveIsRefinedOrWarnedAbout). The classical step's matrix,
// unsquared, stays within 3e-7 there.
void Deformer::Impl::refine_least_squares(const Eigen::MatrixX3d& target_P, const Eigen::MatrixX3d& soft_rhs_F,
                                          Eigen::MatrixX3d& x) {
  refine_residual_P.noalias() = target_P - B_Ft.transpose() * x;
  refine_residual_F.noalias() = B_Ft * refine_residual_P;
  refine_residual_F += soft_rhs_F;
  const double w2 = soft_weight2();
  for (int row : soft_free_slots) refine_residual_F.row(row) -= w2 * x.row(row);
  least_squares.solve(refine_residual_F, refine_step_F);
  x += refine_step_F;
}

// Measured on the 1,794-vertex capsule anchored at rest, skeleton weight 1e3 to 1e6:
// the rest shape came back 1.7e-6, 1.9e-4, 9.0e-3 and 0.64 from itself; after 1, 2, 3
// and 8 refinements 1.9e-12, 3.0e-11, 2.2e-10 and 8.3e-5.
constexpr int kMaxLeastSquaresRefinements = 8;

void Deformer::Impl::check_least_squares_accuracy(const Eigen::MatrixX3d& target_P, const Eigen::MatrixX3d& soft_rhs_F) {
  const int nf = static_cast<int>(free_nodes.size());
  const double size = (rest.topRows(n).colwise().maxCoeff() - rest.topRows(n).colwise().minCoeff()).norm();
  // How far the solved rest shape is from itself (with soft constraints, each
  // component moved as the solves move it).
  Eigen::MatrixX3d Y = rest;  // the solved rows in place, the others at rest
  Eigen::MatrixX3d at_rest(static_cast<Eigen::Index>(constrained.size()), 3);  // the targets at rest
  for (size_t k = 0; k < constrained.size(); ++k) at_rest.row(static_cast<Eigen::Index>(k)) = rest.row(constrained[k]);
  const auto off_rest = [&](const Eigen::MatrixX3d& x) {
    for (int k = 0; k < nf; ++k) Y.row(free_nodes[k]) = x.row(k);
    if (!hard()) centre_soft_groups(Y, &at_rest, 0);
    double off = 0;
    for (int k = 0; k < nf; ++k) off = std::max(off, (Y.row(free_nodes[k]) - rest.row(free_nodes[k])).norm());
    return off;
  };
  Eigen::MatrixX3d rhs = B_Ft * target_P + soft_rhs_F, x(nf, 3);
  least_squares.solve(rhs, x);
  double off = off_rest(x);
  // Refined while that pays: down to round-off (1e-9 of the size), each step at least
  // halving the error.
  constexpr double kRoundOff = 1e-9;
  least_squares_refinements = 0;
  while (off > kRoundOff * size && least_squares_refinements < kMaxLeastSquaresRefinements) {
    Eigen::MatrixX3d refined = x;
    refine_least_squares(target_P, soft_rhs_F, refined);
    const double refined_off = off_rest(refined);
    if (!(refined_off < 0.5 * off)) break;
    x = refined, off = refined_off;
    ++least_squares_refinements;
  }
  constexpr double kVisible = 1e-4;  // of the shape's size
  if (!(off > kVisible * size)) return;
  const auto [lowest, highest] = weight_spread();
  std::ostringstream w;
  w << "the least-squares form's solve is off by up to " << detail::number_text(off) << " ("
    << detail::number_text(100 * off / size) << "% of the shape's size";
  if (least_squares_refinements > 0) w << ", after " << least_squares_refinements << " refinement steps a solve";
  w << "): the rest shape, solved for as a check, came back that far from itself. Its normal equations square the "
    << "spread of the weights, here from " << detail::number_text(lowest) << " to " << detail::number_text(highest) << "; ";
  if (options.method == Method::SkeletonArap) w << "lower the skeleton weight, fan normalization or axis weight, or ";
  if (options.method == Method::Lse) w << "use uniform weights, whose spread is the vertex degrees'";
  else w << "use the classical global step with the Laplace initial guess, which do not square it";
  warnings.push_back(w.str());
}

// The least-squares form's shifts (deformer_impl.h): per connected part, the mean of
// its targets; shifted_targets, each target less its part's.
void Deformer::Impl::set_least_squares_shifts(const Eigen::MatrixX3d& targets) {
  const std::vector<int>& part = primary_components.of_vertex;
  least_squares_shift.setZero(primary_components.count, 3);  // (no allocation after the first solve)
  Eigen::VectorXi& count = least_squares_shift_count;
  count.setZero(primary_components.count);
  for (size_t k = 0; k < constrained.size(); ++k)
    if (const int v = constrained[k]; v < P) {
      least_squares_shift.row(part[v]) += targets.row(static_cast<Eigen::Index>(k));
      ++count[part[v]];
    }
  for (int c = 0; c < primary_components.count; ++c)
    if (count[c] > 0) least_squares_shift.row(c) /= count[c];
  shifted_targets = targets;
  for (size_t k = 0; k < constrained.size(); ++k)
    if (const int v = constrained[k]; v < P) shifted_targets.row(static_cast<Eigen::Index>(k)) -= shift_of_node(v);
}

// Soft constraints (weight w > 0): the system (L + w² C) x = b + w² c has the
// translations of each component in its eigenvalue w² k / n (k constrained nodes), which
// round-off swamps as w falls. A soft anchor of weight 1e-6 left the 2,530-vertex
// capsule 3.5 from its rest shape, the exact answer, and 1e-4 left it 1e-4 away
// (test SoftConstraints.AWeakAnchorAtRestLeavesTheShapeAtRest). But every term of the
// right-hand side but the targets' sums to zero over a component (each edge adds one
// term to one node and takes it from the other; so does a volume gradient), and L has
// no translation in its rows: the exact solution has, in each component, its
// constrained nodes' centroid on their targets' centroid. So each component is moved
// by what puts it there, which in exact arithmetic moves nothing. The same holds for the
// least-squares form, (Lᵀ L + w² C) x = Lᵀ b + w² c, and for every affine combination
// of such iterates (Anderson's, the trend's), so a volume re-projection is the one other
// place that needs it.
void Deformer::Impl::set_up_soft_centroids() {
  soft_group_of_node.clear(), soft_group_of_constraint.clear(), soft_group_count.clear();
  soft_group_shift.resize(0, 3);
  if (hard()) return;
  const Components& comp = primary_components;
  std::vector<int> group_of_component(static_cast<size_t>(comp.count), -1);
  soft_group_of_constraint.assign(constrained.size(), -1);
  for (size_t k = 0; k < constrained.size(); ++k) {
    const int v = constrained[k];
    if (v >= P || slot[v] < 0) continue;  // not in the solve: placed on its target
    int& group = group_of_component[static_cast<size_t>(comp.of_vertex[v])];
    if (group < 0) group = static_cast<int>(soft_group_count.size()), soft_group_count.push_back(0);
    soft_group_of_constraint[k] = group;
    ++soft_group_count[static_cast<size_t>(group)];
  }
  soft_group_of_node.assign(static_cast<size_t>(P), -1);
  for (int i = 0; i < P; ++i)  // the nodes the solve moves (knots' points included)
    if (offset[i + 1] > offset[i]) soft_group_of_node[static_cast<size_t>(i)] = group_of_component[static_cast<size_t>(comp.of_vertex[i])];
  soft_group_shift.setZero(static_cast<Eigen::Index>(soft_group_count.size()), 3);
  soft_shift_floor = 1e-13 * (rest.colwise().maxCoeff() - rest.colwise().minCoeff()).norm();
}

bool Deformer::Impl::hold_soft_centroids() {
  return soft_targets && centre_soft_groups(X, soft_targets, soft_shift_floor);
}

bool Deformer::Impl::centre_soft_groups(Eigen::MatrixX3d& Y, const Eigen::MatrixX3d* targets, double floor) {
  if (soft_group_count.empty()) return false;
  soft_group_shift.setZero();
  for (size_t k = 0; k < constrained.size(); ++k)
    if (const int group = soft_group_of_constraint[k]; group >= 0) {
      soft_group_shift.row(group) -= Y.row(constrained[k]);
      if (targets) soft_group_shift.row(group) += targets->row(static_cast<Eigen::Index>(k));
    }
  for (size_t group = 0; group < soft_group_count.size(); ++group)
    soft_group_shift.row(static_cast<Eigen::Index>(group)) /= soft_group_count[group];
  // A shift below round-off of the positions changes nothing one could see, and the pass
  // over the nodes costs 0.1 ms at 70k vertices: at W = 1 the shifts stay below it.
  if (!(soft_group_shift.cwiseAbs().maxCoeff() > floor)) return false;
  detail::parallel_for_blocks(P, [&](int lo, int hi) {
    for (int i = lo; i < hi; ++i)
      if (const int group = soft_group_of_node[static_cast<size_t>(i)]; group >= 0) Y.row(i) += soft_group_shift.row(group);
  }, kParallelNodes, 4096);
  return true;
}

// The volume sums take the positions about the frame's origin, and their terms grow as
// |x|³ there while the volume stays: a shape moved far from the rest frame loses digits.
// The capsule with its handles moved by one translation of 1e4 times its size (the moved
// rest shape the exact answer) ended 0.14% off its volume target, and 1e6 times its size
// blew the solve up (test Volume.AShapeMovedFarFromItsRestFrameKeepsItsVolumesDigits). The
// volumes do not depend on the origin, so it follows the constrained vertices' mean
// motion, in whole units of the frame (the power of two of its scale), so that a drag
// within the shape's reach leaves it at rest, and the results as they were, to the bit.
void Deformer::Impl::follow_volume_frame(const Eigen::MatrixX3d& targets) {
  if (constrained.empty()) return;
  Eigen::RowVector3d motion = Eigen::RowVector3d::Zero();
  for (size_t k = 0; k < constrained.size(); ++k)
    motion += targets.row(static_cast<Eigen::Index>(k)) - rest.row(constrained[k]);
  motion /= static_cast<double>(constrained.size());
  const double unit = 1 / frame.scale;  // exact: a power of two
  Eigen::RowVector3d origin = rest_frame_origin;
  for (int c = 0; c < 3; ++c) origin[c] += unit * std::round(motion[c] / unit);
  if (!origin.allFinite() || origin == frame.origin) return;
  frame.origin = origin;
  classical.set_packed_frame(frame.origin.data(), frame.scale);
  if (options.volume == VolumeConstraint::PerBone) region_cubics.set_frame_origin(frame.origin);
}

std::pair<double, double> Deformer::Impl::weight_spread(bool* soft_lowest) const {
  double lowest = std::numeric_limits<double>::infinity(), highest = 0;
  for (int e = 0; e < offset[P]; ++e)
    if (weight[e] > 0) lowest = std::min(lowest, weight[e]), highest = std::max(highest, weight[e]);
  const bool soft = !hard() && soft_weight2() < lowest;
  if (soft) lowest = soft_weight2();
  if (soft_lowest) *soft_lowest = soft;
  return {lowest, highest};
}

// set_constraints() finds the free components before it factors, so every part of the
// mesh is held by then (a constrained vertex, or the rigid motion of one it follows): the
// matrix is positive definite in exact arithmetic, and a failed factorization is
// round-off. The old message asked whether every part was constrained, which it was.
std::string Deformer::Impl::singular_system_message(bool least_squares) const {
  bool soft_lowest = false;
  const auto [lowest, highest] = weight_spread(&soft_lowest);
  const bool skeleton = options.method == Method::SkeletonArap;
  std::ostringstream m;
  m << "sparse Cholesky: the " << (least_squares ? "least-squares " : "") << "system matrix is singular to round-off ("
    << "every part of the mesh is held, by a constrained vertex or by following one): its weights run from "
    << detail::number_text(lowest) << (soft_lowest ? " (the soft constraints' weight squared)" : "") << " to "
    << detail::number_text(highest) << ", "
    << (least_squares ? "a spread that the least-squares form's normal equations square, "
                        "more than double precision resolves"
                      : "a spread beyond what double precision resolves")
    << "; raise the constraint weight" << (hard() ? "" : " (or use hard constraints, weight 0)")
    << (skeleton ? ", lower the skeleton weight, fan normalization or axis weight" : "");
  if (least_squares && options.method != Method::Lse)
    m << ", or use the classical global step with the Laplace initial guess, which do not square it";
  return m.str();
}

}  // namespace skelarap
