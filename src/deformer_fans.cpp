// Poisson's ratio of the cross sections (DeformOptions::poisson_ratio): each skeleton
// point's fan scaled by the skeleton's stretch around it, a lagged term of the energy.
#include "deformer_impl.h"

namespace skelarap {

namespace {
// Fan scales (DeformOptions::poisson_ratio): the range a cross section may shrink or
// grow to.
constexpr double kMinFanScale = 0.8, kMaxFanScale = 1.25;
// A point's stretch is measured over the axis pairs within this many of its bone's
// radii along the skeleton, not over its own two: at the point spacing (the mean edge
// length: 0.07 radii on the 16k capsule) the stretch follows the skeleton points'
// wiggles at the mesh's scale, which the fans then amplify, and there the accelerated
// iteration did not converge in 3000 iterations (3.8% above the plain scheme's final
// energy). With 2 radii it reaches it in 470; 3 radii kept less volume on the cactus.
constexpr double kStretchWindowRadii = 2;
// A stretch window passes a joint where the skeleton turns by less than this (see
// set_up_fan_scaling); measured: 30 to 60 degrees gave the same volumes to 0.1% on the
// models of docs/results.md.
constexpr double kLimbTurnDegrees = 45;

// Σ_{w in [lo, hi)} weight[w] value[index[w]], in four sums over alternate entries
// (independent chains of additions).
double gathered_dot(const double* weight, const double* value, const int* index, int lo, int hi) {
  double sum[4] = {0, 0, 0, 0};
  int w = lo;
  for (; w + 4 <= hi; w += 4)
    for (int c = 0; c < 4; ++c) sum[c] += weight[w + c] * value[index[w + c]];
  for (int c = 0; w < hi; ++w, ++c) sum[c] += weight[w] * value[index[w]];
  return (sum[0] + sum[1]) + (sum[2] + sum[3]);
}

// Per skeleton point p, the axis pairs within reach[p] of it along the skeleton, each
// with the part of its length that lies within reach (Dijkstra over the `allowed`
// pairs' rest lengths): the window its stretch is measured over. A pair whose ends are
// at distances d_u, d_v counts (r − d_u)⁺ + (r − d_v)⁺ of its length ℓ, at most all of
// it: on a chain, the stretch of the skeleton within r of p, whatever the pairs'
// lengths (a long pair bridges the points the joint rule dropped). A point with no
// allowed pair gets its own pairs. CSR: offset (#points + 1), pairs and weights.
constexpr size_t kMaxWindowEntries = size_t(1) << 24;  // about 200 MB of windows

void axis_windows(const std::vector<Edge>& axis, const std::vector<double>& length, const std::vector<double>& reach,
                  const std::vector<char>& allowed, std::vector<int>& offset, std::vector<int>& pairs,
                  std::vector<double>& weights) {
  const int points = static_cast<int>(reach.size());
  std::vector<std::vector<std::pair<int, int>>> adjacent(points);  // (other point, pair)
  std::vector<std::vector<int>> own(points);  // all pairs of a point, allowed or not
  for (size_t a = 0; a < axis.size(); ++a) {
    own[axis[a][0]].push_back(static_cast<int>(a));
    own[axis[a][1]].push_back(static_cast<int>(a));
    if (!allowed[a]) continue;
    adjacent[axis[a][0]].push_back({axis[a][1], static_cast<int>(a)});
    adjacent[axis[a][1]].push_back({axis[a][0], static_cast<int>(a)});
  }
  constexpr double far = std::numeric_limits<double>::infinity();
  std::vector<double> distance(points, far);
  std::vector<char> taken(axis.size(), 0);
  std::vector<int> reached, candidates;
  std::vector<std::pair<double, int>> heap;
  offset.assign(1, 0);
  pairs.clear();
  weights.clear();
  for (int p0 = 0; p0 < points; ++p0) {
    const double r = reach[p0];
    distance[p0] = 0;
    reached.assign(1, p0);
    candidates.clear();
    heap.assign(1, {0.0, p0});
    while (!heap.empty()) {
      std::pop_heap(heap.begin(), heap.end(), std::greater<>());
      const auto [d, p] = heap.back();
      heap.pop_back();
      if (d > distance[p] || d >= r) continue;
      for (const auto& [q, a] : adjacent[p]) {
        if (!taken[a]) taken[a] = 1, candidates.push_back(a);
        if (d + length[a] < distance[q]) {
          if (distance[q] == far) reached.push_back(q);
          distance[q] = d + length[a];
          heap.push_back({distance[q], q});
          std::push_heap(heap.begin(), heap.end(), std::greater<>());
        }
      }
    }
    for (int a : candidates) {
      const double within = std::max(0.0, r - distance[axis[a][0]]) + std::max(0.0, r - distance[axis[a][1]]);
      const double w = length[a] > 0 ? std::min(1.0, within / length[a]) : 1.0;
      if (w > 0) pairs.push_back(a), weights.push_back(w);
      taken[a] = 0;
    }
    if (pairs.size() == static_cast<size_t>(offset.back()))
      for (int a : own[p0]) pairs.push_back(a), weights.push_back(1.0);
    for (int p : reached) distance[p] = far;
    offset.push_back(static_cast<int>(pairs.size()));
    // A window holds about 4 radii / spacing pairs, so the whole grows with the square of
    // the points: 20,000 points on the capsule took 2.8 GB, 80,000 were killed for memory.
    if (pairs.size() > kMaxWindowEntries)
      throw InvalidInput("poisson_ratio (--poisson-ratio): the skeleton points' stretch windows (" +
                         std::to_string(static_cast<int>(kStretchWindowRadii)) + " bone radii each way along the skeleton) hold more than " +
                         std::to_string(kMaxWindowEntries) + " skeleton pairs in all by point " + std::to_string(p0 + 1) +
                         " of " + std::to_string(points) +
                         ": the skeleton spacing is too fine for them; give a larger spacing, or poisson_ratio 0 (no fan "
                         "scales)");
  }
}
}  // namespace

void Deformer::Impl::set_up_spokes() {
  fans.point_spokes.assign(1, 0);
  std::vector<char> paired(static_cast<size_t>(offset[n]), 0);  // vertex-row entries already matched
  for (int p = 0; p < S; ++p) {
    const int row = n + p;
    for (int k = offset[row]; k < offset[row + 1]; ++k) {
      const int j = neighbour[k];
      if (j >= n) continue;  // an axis edge
      // The reverse entry: skeleton nodes come last in the vertex's (sorted) row; a
      // repeated skeleton edge pairs its n-th copy with the n-th copy back.
      int back = offset[j];
      while (back < offset[j + 1] && (neighbour[back] != row || paired[back])) ++back;
      if (back == offset[j + 1] || weight[back] != weight[k])
        throw Error("fan scaling: skeleton edge (point " + std::to_string(p) + ", vertex " + std::to_string(user_vertex[j]) +
                    ") is not the same in both directions of the adjacency");
      paired[back] = 1;
      fans.spokes.push_back({j, p, k, back, weighted_rest_edge.col(k).squaredNorm() / weight[k]});
      for (int c = 0; c < 3; ++c) fans.spoke_rest.push_back(weighted_rest_edge(c, k));
    }
    fans.point_spokes.push_back(static_cast<int>(fans.spokes.size()));
  }
  {  // the spokes by vertex (a counting sort keeps them by point within a vertex)
    std::vector<int> fill(n + 1, 0);
    for (const FanScaling::Spoke& spoke : fans.spokes) ++fill[spoke.vertex + 1];
    for (int v = 0; v < n; ++v) fill[v + 1] += fill[v];
    fans.vertex_first_spoke = fill;
    const size_t spokes = fans.spokes.size();
    fans.by_vertex_vertex.resize(spokes), fans.by_vertex_point.resize(spokes), fans.by_vertex_entry.resize(spokes);
    fans.spoke_by_vertex.resize(spokes);
    fans.by_vertex_rest.resize(3 * spokes), fans.by_vertex_rest_energy.resize(spokes);
    for (size_t q = 0; q < spokes; ++q) {
      const FanScaling::Spoke& spoke = fans.spokes[q];
      const int k = fill[spoke.vertex]++;
      fans.by_vertex_vertex[k] = spoke.vertex, fans.by_vertex_point[k] = spoke.point;
      fans.by_vertex_entry[k] = spoke.at_vertex;
      fans.spoke_by_vertex[q] = k;
      for (int c = 0; c < 3; ++c) fans.by_vertex_rest[3 * k + c] = fans.spoke_rest[3 * q + c];
      fans.by_vertex_rest_energy[k] = spoke.rest_energy;
    }
  }
  fans.rotated_rest = fans.by_vertex_rest;  // R = I
}

void Deformer::Impl::set_up_fan_scaling(const SkeletonEdges& skeleton) {
  // The pairs within a connected part of the graph (checked by build_graph): one bone
  // through two parts, one of them free (held at rest until the other has moved), measured
  // its stretch across them, and a translation of the other bent both (by 1.5% and 2.7%
  // of their size; test SkeletonArap.ABoneThroughAFreePartLeavesATranslationRigid).
  fans.axis.clear();
  for (const Edge& a : skeleton.axis_edges)
    if (primary_components.of_vertex[n + a[0]] == primary_components.of_vertex[n + a[1]]) fans.axis.push_back(a);
  for (const Edge& a : fans.axis) fans.axis_rest.push_back((rest.row(n + a[0]) - rest.row(n + a[1])).norm());
  if (fans.axis.empty() || fans.spokes.empty()) return;  // one point: no length to measure
  fans.scaling = true;
  fans.point_rest_sum.assign(3 * static_cast<size_t>(S), 0.0);
  fans.point_rest_energy.assign(S, 0.0);
  for (int p = 0; p < S; ++p)
    for (int q = fans.point_spokes[p]; q < fans.point_spokes[p + 1]; ++q) {
      for (int c = 0; c < 3; ++c) fans.point_rest_sum[3 * p + c] += fans.spoke_rest[3 * q + c];
      fans.point_rest_energy[p] += fans.spokes[q].rest_energy;
    }
  fans.scale.assign(S, 1.0);
  fans.vertex_scale.assign(S, 1.0);
  fans.target.assign(S, 1.0);
  fans.vertex_dot.assign(fans.spokes.size(), 0.0);
  fans.point_dot.assign(S, 0.0);
  fans.pair_length.assign(fans.axis.size(), 0);
  auto bone_of = [&](int p) { return p < static_cast<int>(skeleton.point_bone.size()) ? skeleton.point_bone[p] : -1; };
  std::vector<double> reach(S, 0);  // kStretchWindowRadii of the point's bone's radius
  for (int p = 0; p < S; ++p) {
    const int bone = bone_of(p);
    if (bone >= 0 && bone < static_cast<int>(skeleton.bone_radius.size()))
      reach[p] = kStretchWindowRadii * skeleton.bone_radius[bone];
  }
  // The windows follow a limb, not the whole skeleton: they pass a joint where one bone
  // continues the other (turning by less than kLimbTurnDegrees) and stop where the
  // skeleton turns more, as where a leg leaves the body or an arm the trunk: limbs of
  // different stretch meet there, and a window across gives each the other's. A bone's
  // direction at a joint is from the centroid of its points to its point at the joint
  // (a bone of one point cannot tell: the window passes).
  int bones = 0;
  for (int p = 0; p < S; ++p) bones = std::max(bones, bone_of(p) + 1);
  auto bone_slot = [&](int p) { return bone_of(p) >= 0 ? bone_of(p) : bones; };  // points of no bone: one more slot
  std::vector<Eigen::Vector3d> centroid(static_cast<size_t>(bones) + 1, Eigen::Vector3d::Zero());
  std::vector<int> bone_points(centroid.size(), 0);
  for (int p = 0; p < S; ++p) centroid[bone_slot(p)] += rest.row(n + p).transpose(), ++bone_points[bone_slot(p)];
  for (size_t b = 0; b < centroid.size(); ++b)
    if (bone_points[b] > 0) centroid[b] /= bone_points[b];
  const double min_cos = std::cos(kLimbTurnDegrees * std::acos(-1.0) / 180);
  std::vector<char> follows_limb(fans.axis.size(), 1);
  for (size_t k = 0; k < fans.axis.size(); ++k) {
    const int a0 = fans.axis[k][0], a1 = fans.axis[k][1];
    if (bone_of(a0) == bone_of(a1)) continue;
    const Eigen::Vector3d in = rest.row(n + a0).transpose() - centroid[bone_slot(a0)];
    const Eigen::Vector3d out = centroid[bone_slot(a1)] - rest.row(n + a1).transpose();
    const double tiny = 1e-9 * fans.axis_rest[k];
    if (in.norm() <= tiny || out.norm() <= tiny) continue;
    follows_limb[k] = in.normalized().dot(out.normalized()) > min_cos;
  }
  axis_windows(fans.axis, fans.axis_rest, reach, follows_limb, fans.window_offset, fans.window_pairs, fans.window_weight);
  fans.window_rest.assign(S, 0);
  for (int p = 0; p < S; ++p)
    for (int w = fans.window_offset[p]; w < fans.window_offset[p + 1]; ++w)
      fans.window_rest[p] += fans.window_weight[w] * fans.axis_rest[fans.window_pairs[w]];
}

// Each skeleton point's stretch along the skeleton is its window's length now over at
// rest (each axis pair weighted by its part inside the window); its fan scale is
// stretch^−ν, clamped. The scales go into the adjacency's weighted rest edges, the
// rows' constant sums and stretches, and the energy: the accepted iterate's energy
// under the new scales, so that the safeguard's reference is the energy the next plain
// step cannot raise (the global step minimizing it for these rotations). Per spoke:
// with b the point's weighted rest edge w (p_point − p_vertex) and u = x_point −
// x_vertex, the change of w|u − f R e|² is (f² − f₀²) w|e|² − 2 (f − f₀) u·(R b) in
// either row (the vertex's row has −u and −b); u·(R b) comes from the local step
// (fan_rotations_of_block). Here only the points' own rows change, serially; the
// vertices' rows follow in the next edge pass, in parallel and where the rows are in
// cache (catch_up_fan_vertices): done here, their scattered reads and writes took
// 14–42 µs of a 225–330 µs skeleton iteration at 4,034 vertices (the VM's two phases).
double Deformer::Impl::refresh_fan_scales() {
  // stretch^−ν; the default ν = ½ as 1/√stretch, a fifth of pow's time (which was
  // a tenth of the refresh on the cactus).
  const double nu = options.poisson_ratio;
  const auto scale_of = [nu](double stretch) { return nu == 0.5 ? 1 / std::sqrt(stretch) : std::pow(stretch, -nu); };
  for (size_t a = 0; a < fans.axis.size(); ++a)
    fans.pair_length[a] = (X.row(n + fans.axis[a][0]) - X.row(n + fans.axis[a][1])).norm();
  for (int s = 0; s < S; ++s) {
    // Four sums: a window holds up to ~120 pairs (the 70,802-vertex capsule's ±2 radii
    // at its point spacing), and one chain of dependent additions took 30 µs there.
    const double now = gathered_dot(fans.window_weight.data(), fans.pair_length.data(), fans.window_pairs.data(),
                                    fans.window_offset[s], fans.window_offset[s + 1]);
    const double stretch = fans.window_rest[s] > 0 ? now / fans.window_rest[s] : 1.0;
    fans.target[s] = stretch > 0 ? std::clamp(scale_of(stretch), kMinFanScale, kMaxFanScale)
                                 : kMaxFanScale;
  }
  fans.steps_since_refresh = 0;
  const double* rest_edges = fans.spoke_rest.data();
  double* edges = weighted_rest_edge.data();
  double energy_change = 0;
  for (int p = 0; p < S; ++p) {
    const double f0 = fans.scale[p], f = fans.target[p];
    if (f == f0) continue;
    const double df = f - f0, squared_factor = f * f - f0 * f0;
    const int row = n + p;
    for (int q = fans.point_spokes[p]; q < fans.point_spokes[p + 1]; ++q) {
      double* to_vertex = edges + 3 * static_cast<size_t>(fans.spokes[q].at_point);
      for (int c = 0; c < 3; ++c) to_vertex[c] = f * rest_edges[3 * q + c];
    }
    const double squared = squared_factor * fans.point_rest_energy[p];
    for (int c = 0; c < 3; ++c) weighted_rest_sum(c, row) += df * fans.point_rest_sum[3 * p + c];
    rest_stretch[row] += squared;
    energy_change += squared - 2 * df * fans.point_dot[p];
    fans.scale[p] = f;
    fans.vertices_behind = true;
  }
  if (fans.vertices_behind) {  // the vertices' rows, from the scales they hold (four sums, as above)
    double sum[4] = {0, 0, 0, 0};
    const size_t spokes = fans.by_vertex_point.size();
    for (size_t k = 0; k < spokes; ++k) {  // (a spoke whose scale stays adds exactly 0)
      const int p = fans.by_vertex_point[k];
      const double f0 = fans.vertex_scale[p], f = fans.scale[p];
      sum[k % 4] += (f * f - f0 * f0) * fans.by_vertex_rest_energy[k] - 2 * (f - f0) * fans.vertex_dot[k];
    }
    energy_change += (sum[0] + sum[1]) + (sum[2] + sum[3]);
  }
  return energy_change;
}

size_t Deformer::Impl::spokes_before(size_t first, int end) const {
  const std::vector<int>& vertex = fans.by_vertex_vertex;
  while (first < vertex.size() && vertex[first] < end) ++first;
  return first;
}

std::pair<size_t, size_t> Deformer::Impl::fan_spokes_of(int lo, int hi) const {
  // (Not a binary search over by_vertex_vertex: its mispredicted branches cost more
  // than a block's spokes.)
  const std::vector<int>& first = fans.vertex_first_spoke;
  return {static_cast<size_t>(first[std::min(lo, n)]), static_cast<size_t>(first[std::min(hi, n)])};
}

// The fan vertices in [lo, hi) from fans.vertex_scale to fans.scale: the spoke's entry
// in the vertex's row, its constant sum and stretch (the same operations in the same
// order as when the refresh did them, point by point).
void Deformer::Impl::catch_up_fan_vertices(int lo, int hi) {
  const auto [first, last] = fan_spokes_of(lo, hi);
  const double* rest_edges = fans.by_vertex_rest.data();
  double* edges = weighted_rest_edge.data();
  for (size_t k = first; k < last; ++k) {
    const int v = fans.by_vertex_vertex[k], p = fans.by_vertex_point[k];
    const double f0 = fans.vertex_scale[p], f = fans.scale[p];
    if (f == f0) continue;
    const double df = f - f0;
    double* from_vertex = edges + 3 * static_cast<size_t>(fans.by_vertex_entry[k]);
    double* vertex_sum = weighted_rest_sum.col(v).data();
    for (int c = 0; c < 3; ++c) {
      from_vertex[c] = -f * rest_edges[3 * k + c];
      vertex_sum[c] -= df * rest_edges[3 * k + c];
    }
    rest_stretch[v] += (f * f - f0 * f0) * fans.by_vertex_rest_energy[k];
  }
}

void Deformer::Impl::finish_fan_catch_up() {
  fans.vertex_scale = fans.scale;
  fans.vertices_behind = false;
}

namespace {
// out = R b, R column-major (9 doubles) and b a spoke's 3 rest values.
void rotate(const double* r, const double* b, double* out) {
  out[0] = r[0] * b[0] + r[3] * b[1] + r[6] * b[2];
  out[1] = r[1] * b[0] + r[4] * b[1] + r[7] * b[2];
  out[2] = r[2] * b[0] + r[5] * b[1] + r[8] * b[2];
}
// (x_row − x_v)·rb: a spoke's u·(R b) (see refresh_fan_scales).
double spoke_dot(const double* x0, const double* x1, const double* x2, int row, int v, const double* rb) {
  return (x0[row] - x0[v]) * rb[0] + (x1[row] - x1[v]) * rb[1] + (x2[row] - x2[v]) * rb[2];
}
}  // namespace

void Deformer::Impl::fan_rotations_of_block(int lo, int hi, size_t first_spoke, size_t last_spoke) {
  const double *x0 = X.col(0).data(), *x1 = X.col(1).data(), *x2 = X.col(2).data();
  for (size_t k = first_spoke; k < last_spoke; ++k) {
    const int v = fans.by_vertex_vertex[k];
    double* rb = &fans.rotated_rest[3 * k];
    rotate(R[v].data(), &fans.by_vertex_rest[3 * k], rb);
    if (fans.scaling) fans.vertex_dot[k] = spoke_dot(x0, x1, x2, n + fans.by_vertex_point[k], v, rb);
  }
  if (!fans.scaling) return;
  for (int p = std::max(lo, n) - n; p < hi - n; ++p) {
    const int row = n + p;
    double dot = 0;
    for (int q = fans.point_spokes[p]; q < fans.point_spokes[p + 1]; ++q) {
      double rb[3];
      rotate(R[row].data(), &fans.spoke_rest[3 * q], rb);
      dot += spoke_dot(x0, x1, x2, row, fans.spokes[q].vertex, rb);
    }
    fans.point_dot[p] = dot;
  }
}

void Deformer::Impl::point_rhs_rows(int first, int last) {
  for (int p = first; p < last; ++p) {
    const int row = n + p;
    Eigen::Vector3d spokes = Eigen::Vector3d::Zero();
    for (int q = fans.point_spokes[p]; q < fans.point_spokes[p + 1]; ++q)
      spokes += Eigen::Map<const Eigen::Vector3d>(&fans.rotated_rest[3 * static_cast<size_t>(fans.spoke_by_vertex[q])]);
    Eigen::Vector3d other = (fans.scaling ? fans.scale[p] : 1.0) * spokes;
    for (int k = offset[row]; k < offset[row + 1]; ++k)
      if (neighbour[k] >= n) other.noalias() += R[neighbour[k]] * weighted_rest_edge.col(k);  // an axis edge
    b.row(row) = (0.5 * (R[row] * weighted_rest_sum.col(row) + other)).transpose();
  }
}

// Back to unit scales, bit for bit as set up: the refreshes' incremental updates of the
// rows' constants leave round-off behind, and a solve from the initial guess must not
// depend on earlier ones.
void Deformer::Impl::reset_fan_scales() {
  std::fill(fans.scale.begin(), fans.scale.end(), 1.0);
  finish_fan_catch_up();
  for (int p = 0; p < S; ++p) {
    set_rest_constants(n + p);
    for (int q = fans.point_spokes[p]; q < fans.point_spokes[p + 1]; ++q) set_rest_constants(fans.spokes[q].vertex);
  }
}

}  // namespace skelarap
