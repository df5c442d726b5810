// Axis knots (DeformOptions::knot_spacing): the skeleton points of a bone enter the
// global step through a few knots, each point on the straight line between its two.
//
// Why: a skeleton point's fan circles its tube, so in any fill-reducing order its row
// of the factor reaches around the tube at every level of the dissection, and one free
// point per mean edge length added 20-25% to ARAP's factor (docs/performance.md, the
// skeleton's cost). The points' positions vary slowly along a bone, on the scale of its radius;
// solving for knots half a radius apart (a Galerkin reduction: the global step
// minimizes the same energy over positions with the skeleton points on those
// polylines) left 3-13% of fill on the protocol capsules of 1,794 vertices and more, at
// the volume loss of every point an unknown (docs/methods.md, axis knots). The local step and the right-hand side are unchanged:
// every point keeps its fan, its rotation and its row of b.
#include "deformer_impl.h"

#include <map>

namespace skelarap {

void Deformer::Impl::set_up_knots(const SkeletonEdges& skeleton) {
  knots = {};
  const bool applies = options.method == Method::SkeletonArap && options.coupling == Coupling::TwoWay &&
                       options.global_step == GlobalStep::Classical && options.initial_guess == InitialGuess::Laplace;
  if (!applies || !(options.knot_spacing > 0) || S == 0) return;
  // Points by bone and connected part of the graph (a bone through two parts, one of them
  // free, would tie the free part's points to the other's knots); a joint point (or a
  // point without a bone) is its own knot.
  const int bone_count = static_cast<int>(skeleton.bone_radius.size());
  std::map<std::pair<int, int>, std::vector<int>> by_bone_part;  // (bone, part) -> points
  std::vector<int> alone;
  for (int s = 0; s < S; ++s) {
    const int b = s < static_cast<int>(skeleton.point_bone.size()) ? skeleton.point_bone[s] : -1;
    const bool joint = s < static_cast<int>(skeleton.point_joint.size()) && skeleton.point_joint[s] >= 0;
    if (joint || b < 0 || b >= bone_count) alone.push_back(s);
    else by_bone_part[{b, primary_components.of_vertex[n + s]}].push_back(s);
  }
  std::vector<std::vector<std::pair<int, double>>> entries(static_cast<size_t>(S));
  int count = 0;
  for (int s : alone) entries[s] = {{count++, 1.0}};
  for (auto& [bone_part, points] : by_bone_part) {
    const int b = bone_part.first;
    // The bone's points lie on its segment: order them by their position along it.
    const Eigen::RowVector3d first = skeleton.points.row(points.front());
    Eigen::RowVector3d axis = skeleton.points.row(points.back()) - first;
    for (int s : points)
      if ((skeleton.points.row(s) - first).norm() > axis.norm()) axis = skeleton.points.row(s) - first;
    if (axis.norm() > 0) axis.normalize();
    std::vector<std::pair<double, int>> along;  // (position along the bone, point)
    for (int s : points) along.emplace_back((skeleton.points.row(s) - first).dot(axis), s);
    std::sort(along.begin(), along.end());
    std::vector<double> t;
    for (size_t k = 0; k < along.size(); ++k) t.push_back(along[k].first), points[k] = along[k].second;
    const double reach = options.knot_spacing * skeleton.bone_radius[b];
    const int m = static_cast<int>(points.size());
    // Knots: the first point, then each time the farthest point within `reach` of the
    // last knot (the next point when none is), and always the last point.
    std::vector<int> knot_at;  // indices into points
    knot_at.push_back(0);
    while (knot_at.back() < m - 1) {
      const int from = knot_at.back();
      int to = from + 1;
      while (to + 1 < m && t[to + 1] - t[from] <= reach) ++to;
      knot_at.push_back(to);
    }
    for (size_t k = 0; k < knot_at.size(); ++k) entries[points[knot_at[k]]] = {{count + static_cast<int>(k), 1.0}};
    for (size_t k = 0; k + 1 < knot_at.size(); ++k) {
      const int a = knot_at[k], c = knot_at[k + 1];
      for (int i = a + 1; i < c; ++i) {
        const double span = t[c] - t[a];  // > 0 for distinct points; coinciding ones share evenly
        const double share = span > 0 ? (t[i] - t[a]) / span : 0.5;
        entries[points[i]] = {{count + static_cast<int>(k), 1 - share}, {count + static_cast<int>(k) + 1, share}};
      }
    }
    count += static_cast<int>(knot_at.size());
  }
  if (count == S) return;  // every point is a knot: nothing to reduce
  knots.count = count;
  knots.offset.assign(1, 0);
  for (int s = 0; s < S; ++s) {
    for (const auto& [knot, share] : entries[s]) {
      knots.knot.push_back(knot);
      knots.share.push_back(share);
    }
    knots.offset.push_back(static_cast<int>(knots.knot.size()));
  }
  knots.rows.setZero(count, 3);
}

void Deformer::Impl::reduce_to_knots(Eigen::MatrixX3d& B) {
  if (!knots.active()) return;
  knots.rows.setZero();
  for (int s = 0; s < S; ++s)
    for (int e = knots.offset[s]; e < knots.offset[s + 1]; ++e) knots.rows.row(knots.knot[e]) += knots.share[e] * B.row(n + s);
  B.middleRows(n, knots.count) = knots.rows;
}

void Deformer::Impl::expand_knots(Eigen::MatrixX3d& Y) {
  if (!knots.active()) return;
  knots.rows = Y.middleRows(n, knots.count);
  for (int s = 0; s < S; ++s) {
    Eigen::RowVector3d y = Eigen::RowVector3d::Zero();
    for (int e = knots.offset[s]; e < knots.offset[s + 1]; ++e) y += knots.share[e] * knots.rows.row(knots.knot[e]);
    Y.row(n + s) = y;
  }
}

// The entries (row >= column) of Kᵀ A K, A the classical matrix of the primary nodes and
// K the identity on the free surface vertices and the points' shares on the knots, and
// of Kᵀ A(:, c) for the hard-constrained vertices c (`constrained_entries`, null: not
// wanted). `unknown(i)` numbers a surface vertex's unknown (-1: none), `knot_unknown(k)`
// knot k's; `con_slot` (may be empty) the constrained vertices' columns, `w2` the soft
// constraints' diagonal term.
template <class Unknown, class KnotUnknown>
void Deformer::Impl::knot_matrix_entries(Unknown unknown, KnotUnknown knot_unknown, const std::vector<int>& con_slot, double w2,
                                         std::vector<Eigen::Triplet<double>>& entries,
                                         std::vector<Eigen::Triplet<double>>* constrained_entries) const {
  auto for_unknowns = [&](int i, auto&& f) {
    if (i < n) {
      if (const int u = unknown(i); u >= 0) f(u, 1.0);
      return;
    }
    const int s = i - n;
    for (int e = knots.offset[s]; e < knots.offset[s + 1]; ++e) f(knot_unknown(knots.knot[e]), knots.share[e]);
  };
  entries.reserve(static_cast<size_t>(offset[P] + P));
  for (int i = 0; i < P; ++i) {
    if (offset[i + 1] == offset[i]) continue;
    const bool is_constrained = i < n && !con_slot.empty() && con_slot[i] >= 0;
    const double diagonal = degree[i] + (is_constrained && !hard() ? w2 : 0.0);
    for_unknowns(i, [&](int a, double pa) {
      for_unknowns(i, [&](int c, double pc) {
        if (a >= c) entries.emplace_back(a, c, pa * pc * diagonal);
      });
      for (int e = offset[i]; e < offset[i + 1]; ++e)
        for_unknowns(neighbour[e], [&](int c, double pc) {
          if (a >= c) entries.emplace_back(a, c, -pa * pc * weight[e]);
        });
    });
    if (constrained_entries && is_constrained && hard())  // the vertex's column of M_FC
      for (int e = offset[i]; e < offset[i + 1]; ++e)
        for_unknowns(neighbour[e], [&](int c, double pc) { constrained_entries->emplace_back(c, con_slot[i], -pc * weight[e]); });
  }
}

namespace {
// The lower triangle of the matrix of `entries` (repeated entries summed), by column.
void lower_columns(int size, const std::vector<Eigen::Triplet<double>>& entries, std::vector<int>& cp, std::vector<int>& ri,
                   std::vector<double>* vx) {
  Eigen::SparseMatrix<double> A(size, size);
  A.setFromTriplets(entries.begin(), entries.end());
  A.makeCompressed();
  cp.assign(A.outerIndexPtr(), A.outerIndexPtr() + size + 1);
  ri.assign(A.innerIndexPtr(), A.innerIndexPtr() + A.nonZeros());
  if (vx) vx->assign(A.valuePtr(), A.valuePtr() + A.nonZeros());
}
}  // namespace

// The classical matrix Kᵀ A K over the free surface vertices and the knots, lower
// triangle by column, and M_FC = Kᵀ A(:, constrained).
void Deformer::Impl::factor_with_knots(int nf, const std::vector<int>& con_slot, std::vector<int>& cp,
                                        std::vector<int>& ri, std::vector<double>& vx) {
  std::vector<Eigen::Triplet<double>> entries, constrained_entries;
  knot_matrix_entries([&](int i) { return slot[i]; }, [&](int k) { return slot[n + k]; }, con_slot, soft_weight2(), entries,
                      &constrained_entries);
  lower_columns(nf, entries, cp, ri, &vx);
  if (hard() && !constrained.empty()) M_FC.setFromTriplets(constrained_entries.begin(), constrained_entries.end());
}

// The fill-reducing order of Kᵀ A K with every surface vertex and every knot free, as
// node ids (knot k: n + k), for later constraint sets to restrict (primary_node_order's
// counterpart with knots).
std::vector<int> Deformer::Impl::knot_node_order() const {
  std::vector<Eigen::Triplet<double>> entries;
  knot_matrix_entries([](int i) { return i; }, [&](int k) { return n + k; }, {}, 0.0, entries, nullptr);
  for (int u = 0; u < n + knots.count; ++u) entries.emplace_back(u, u, 1.0);  // every column has its diagonal
  std::vector<int> cp, ri;
  lower_columns(n + knots.count, entries, cp, ri, nullptr);
  return detail::SparseCholesky::fill_reducing_order(n + knots.count, cp.data(), ri.data());
}

}  // namespace skelarap
