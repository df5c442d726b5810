#include "deformer_impl.h"
#include "detail/locality_order.h"
#include "detail/anderson_kernels.h"
#include "detail/argument_checks.h"
#include "detail/coincident_vertices.h"
#include "detail/nested_parts.h"

#include "detail/ray_caster.h"
#include "detail/volume_sum.h"

#include <cstdio>
#include <cstdlib>

namespace skelarap {

namespace {
// Impl::origin: the bounding box's centre rounded to a multiple of 2^k ≥ the box's
// extent. Every coordinate x is then within 2^k of it and a multiple of ulp(x) ≤ 2^k
// apart from it, so x − origin is exact, as is (x − origin) + origin.
Eigen::RowVector3d exact_shift_origin(const Eigen::MatrixX3d& V) {
  if (V.rows() == 0) return Eigen::RowVector3d::Zero();
  const Eigen::RowVector3d lo = V.colwise().minCoeff(), hi = V.colwise().maxCoeff();
  const double extent = (0.5 * hi - 0.5 * lo).maxCoeff() * 2;  // halves first: no overflow near 1e308
  if (!(extent > 0)) return Eigen::RowVector3d::Zero();
  const double unit = std::ldexp(1.0, std::ilogb(extent) + 1);
  return ((0.5 * lo + 0.5 * hi) / unit).array().round().matrix() * unit;
}

// The trend extrapolation of the accelerated iteration (SolveOptions::extrapolate):
// every kTrendPeriod iterations, x + t (x − x₋ₚ) for these t. On the convergence
// models (docs/results.md), {2, 8, 32} every 10 gave the lowest worst ratio of
// iterations to 1e-6 of the converged energy against the plain scheme (0.30, the 16k
// capsule's skeleton-ARAP) among {1, 3, 9, 27} every 10 (0.32) or 20 (0.40) and
// {4, 16} every 10 (0.33).
constexpr int kTrendPeriod = 10;
constexpr std::array<double, 3> kTrendSteps = {2, 8, 32};
// The iteration of a solve from the initial guess that first sets the fan scales
// (DeformOptions::poisson_ratio; 0: the first, from the initial guess's skeleton
// points). Volume lost after 3 iterations on the 4,034-vertex capsule bend: 3.4% first
// setting them at iteration 0, 1.0% at 1, 9.5% at 2, 12.9% at 3 (fixed fans' 12.9%); on
// the horse 0.59%, 2.47%, 1.68%, 0.31% (ARAP 0.39%); after 10 iterations 0 was best or
// within 0.1% on 9 of the 12 models measured (docs/results.md's and the demo's cactus).
constexpr int kFirstFanRefresh = 0;

template <class T>
T parse_choice(const std::string& s, std::initializer_list<std::pair<const char*, T>> choices, const char* what) {
  std::string list;
  for (const auto& [name, value] : choices) {
    if (s == name) return value;
    list += std::string(list.empty() ? "" : ", ") + name;
  }
  throw InvalidInput(std::string("unknown ") + what + " \"" + s + "\" (expected one of: " + list + ")");
}

// Throws InvalidInput naming `what` and the row of M (`noun` k) that has a coordinate that is
// not finite or beyond ±kMaxCoordinate: the energies sum squared lengths, and a NaN term,
// clamped at 0 as round-off below zero is, would vanish from the sum without a trace.
void require_deformable_rows(const Eigen::MatrixX3d& M, const std::string& what, const char* noun) {
  for (Eigen::Index k = 0; k < M.rows(); ++k)
    if (!detail::deformable_position(M.row(k))) {
      std::ostringstream s;
      s << what << ": " << noun << " " << k << " is (" << M(k, 0) << ", " << M(k, 1) << ", " << M(k, 2)
        << "), not finite or beyond ±1e100";
      throw InvalidInput(s.str());
    }
}

// The axis knots and the Poisson windows read each point's bone and that bone's radius:
// edges made or trimmed in code without them set up with both silently off (every
// point its own unknown, another result), so they are required as correlate_skeleton
// gives them.
void require_point_bones(const SkeletonEdges& e) {
  const size_t S = static_cast<size_t>(e.points.rows());
  const std::string where = "skeleton edges: ";
  if (e.point_bone.size() != S)
    throw InvalidInput(where + "SkeletonEdges::point_bone has " + std::to_string(e.point_bone.size()) + " entries for " +
                       std::to_string(S) + " skeleton points (one bone index each, as correlate_skeleton gives them)");
  if (!e.point_joint.empty() && e.point_joint.size() != S)
    throw InvalidInput(where + "SkeletonEdges::point_joint has " + std::to_string(e.point_joint.size()) + " entries for " +
                       std::to_string(S) + " skeleton points (one each, or none)");
  for (size_t s = 0; s < S; ++s) {
    const int b = e.point_bone[s];
    if (b < 0 || static_cast<size_t>(b) >= e.bone_radius.size())
      throw InvalidInput(where + "skeleton point " + std::to_string(s) + " has the bone index " + std::to_string(b) +
                         " (SkeletonEdges::point_bone), but SkeletonEdges::bone_radius gives the radii of " +
                         std::to_string(e.bone_radius.size()) + " bones");
    const double r = e.bone_radius[static_cast<size_t>(b)];
    if (!(r > 0) || !std::isfinite(r))
      throw InvalidInput(where + "bone " + std::to_string(b) + " of skeleton point " + std::to_string(s) +
                         " has the radius " + detail::number_text(r) +
                         " (SkeletonEdges::bone_radius), not a finite number > 0");
  }
}
}  // namespace

std::string to_string(Method m) {
  switch (m) {
    case Method::Lse: return "lse";
    case Method::Arap: return "arap";
    case Method::SkeletonArap: return "skeleton-arap";
  }
  return "?";
}
std::string to_string(InitialGuess g) { return g == InitialGuess::Laplace ? "laplace" : "lse"; }
InitialGuess parse_initial_guess(const std::string& s) {
  return parse_choice<InitialGuess>(s, {{"laplace", InitialGuess::Laplace}, {"lse", InitialGuess::Lse}}, "initial guess");
}
std::string to_string(FreeComponents f) { return f == FreeComponents::Follow ? "follow" : "error"; }
FreeComponents parse_free_components(const std::string& s) {
  return parse_choice<FreeComponents>(s, {{"follow", FreeComponents::Follow}, {"error", FreeComponents::Error}}, "free components");
}
std::string to_string(GlobalStep g) { return g == GlobalStep::Classical ? "classical" : "least-squares"; }
std::string to_string(Coupling c) { return c == Coupling::OneWay ? "one-way" : "two-way"; }
Method parse_method(const std::string& s) {
  return parse_choice<Method>(s, {{"lse", Method::Lse}, {"arap", Method::Arap}, {"skeleton-arap", Method::SkeletonArap}}, "method");
}
GlobalStep parse_global_step(const std::string& s) {
  return parse_choice<GlobalStep>(s, {{"classical", GlobalStep::Classical}, {"least-squares", GlobalStep::LeastSquares}}, "global step");
}
Coupling parse_coupling(const std::string& s) {
  return parse_choice<Coupling>(s, {{"one-way", Coupling::OneWay}, {"two-way", Coupling::TwoWay}}, "coupling");
}
std::string to_string(VolumeConstraint v) {
  switch (v) {
    case VolumeConstraint::Off: return "off";
    case VolumeConstraint::Global: return "global";
    case VolumeConstraint::PerBone: return "per-bone";
  }
  return "?";
}
VolumeConstraint parse_volume_constraint(const std::string& s) {
  return parse_choice<VolumeConstraint>(
      s, {{"off", VolumeConstraint::Off}, {"global", VolumeConstraint::Global}, {"per-bone", VolumeConstraint::PerBone}},
      "volume constraint");
}
Weighting parse_weighting(const std::string& s) {
  return parse_choice<Weighting>(s, {{"cotangent", Weighting::Cotangent}, {"uniform", Weighting::Uniform}}, "weighting");
}
std::string to_string(Weighting w) { return w == Weighting::Cotangent ? "cotangent" : "uniform"; }

bool takes_volume_constraint(Method method, VolumeConstraint volume) {
  switch (volume) {
    case VolumeConstraint::Off: return true;
    case VolumeConstraint::Global: return method != Method::Lse;
    case VolumeConstraint::PerBone: return method == Method::SkeletonArap;
  }
  return false;
}

DeformOptions NamedDeformOptions::parse() const {
  DeformOptions o;
  o.method = parse_method(method);
  o.weighting = parse_weighting(weights);
  o.global_step = parse_global_step(global_step);
  o.coupling = parse_coupling(coupling);
  o.volume = parse_volume_constraint(volume);
  o.initial_guess = parse_initial_guess(initial_guess);
  o.free_components = parse_free_components(free_components);
  o.constraint_weight = constraint_weight;
  o.skeleton_weight = skeleton_weight;
  o.fan_normalization = fan_normalization;
  o.axis_weight = axis_weight;
  o.poisson_ratio = poisson_ratio;
  o.fan_refresh = fan_refresh;
  o.knot_spacing = knot_spacing;
  o.volume_scale = volume_scale;
  o.volume_refresh = volume_refresh;
  o.volume_lag = volume_lag;
  return o;
}


// DeformOptions::fan_normalization: c·t/r for every skeleton point (all 1 when off).
std::vector<double> Deformer::Impl::fan_weight_scales(const SkeletonEdges& skeleton) const {
  std::vector<double> scale(S, 1.0);
  const double c = options.fan_normalization;
  if (!(c > 0)) return scale;
  if (!(skeleton.spacing > 0) || !std::isfinite(skeleton.spacing))
    throw InvalidInput("the fan normalization needs the skeleton point spacing (SkeletonEdges::spacing, set by "
                       "correlate_skeleton), got " + detail::number_text(skeleton.spacing) +
                       "; set it, or turn the normalization off (DeformOptions::fan_normalization = 0)");
  std::vector<double> length(S, 0);
  std::vector<int> count(S, 0);
  for (const SkeletonEdge& e : skeleton.edges) {
    if (e.point < 0 || e.point >= S || e.vertex < 0 || e.vertex >= n) continue;  // refused by build_graph
    length[e.point] += (rest.row(n + e.point) - rest.row(e.vertex)).norm();
    ++count[e.point];
  }
  for (int s = 0; s < S; ++s)
    if (count[s] > 0 && length[s] > 0) scale[s] = c * skeleton.spacing * count[s] / length[s];
  return scale;
}

void Deformer::Impl::build_graph(const Mesh& mesh, const SkeletonEdges* skeleton) {
  const bool with_skeleton = options.method == Method::SkeletonArap;
  n = mesh.vertex_count();
  S = with_skeleton ? static_cast<int>(skeleton->points.rows()) : 0;
  N = n + S;
  const bool two_way = options.coupling == Coupling::TwoWay;
  P = (with_skeleton && !two_way) ? n : N;
  rest.resize(N, 3);
  rest.topRows(n) = mesh.V;
  if (S) rest.bottomRows(S) = skeleton->points;

  struct Directed {
    int i, j;
    double w;
  };
  const auto ew = edge_weights(mesh, options.weighting);
  std::vector<Directed> directed;
  // The large set-up buffers go on huge pages before their first write (page faults,
  // see detail/large_pages.h).
  directed.reserve(2 * ew.size() + (with_skeleton ? 2 * skeleton->edges.size() + 2 * S : 0));
  detail::advise_huge_pages(directed.data(), directed.capacity() * sizeof(Directed));
  for (const WeightedEdge& e : ew) {
    directed.push_back({e.a, e.b, e.weight});
    directed.push_back({e.b, e.a, e.weight});
  }
  if (with_skeleton) {
    const std::vector<double> fan_scale = fan_weight_scales(*skeleton);
    double fan_total = 0;  // the axis edges' weight scale (below)
    for (const SkeletonEdge& e : skeleton->edges) {
      // (A weight of 1e300 failed the factorization as "is every part of the mesh
      // constrained?": the bound of the other weight factors.)
      if (e.vertex < 0 || e.vertex >= n)
        throw InvalidInput("skeleton edge (point " + std::to_string(e.point) + ", vertex " + std::to_string(e.vertex) +
                           "): the mesh has no vertex " + std::to_string(e.vertex) + " (it has " + std::to_string(n) +
                           "): were the edges made for another mesh?");
      if (e.point < 0 || e.point >= S || !(e.weight > 0) || !(e.weight <= kMaxWeightFactor))
        throw InvalidInput("skeleton edge (point " + std::to_string(e.point) + ", vertex " +
                           std::to_string(e.vertex >= 0 && e.vertex < n ? user_vertex[e.vertex] : e.vertex) +
                           ") is out of range or has a weight (" + detail::number_text(e.weight) + ") outside (0, 1e6]");
      const int s = n + e.point;
      const double w = options.skeleton_weight * fan_scale[e.point] * e.weight;
      fan_total += w;
      directed.push_back({s, e.vertex, w});
      if (two_way) directed.push_back({e.vertex, s, w});
    }
    if (two_way)  // for the axis edges below and the fan scales (set_up_fan_scaling)
      for (const Edge& a : skeleton->axis_edges)
        if (a[0] < 0 || a[0] >= S || a[1] < 0 || a[1] >= S || a[0] == a[1])
          throw InvalidInput("axis edge (point " + std::to_string(a[0]) + ", point " + std::to_string(a[1]) +
                             ") is out of range");
    if (two_way && options.axis_weight > 0 && S > 1) {
      const double w = options.axis_weight * fan_total / S;
      for (const Edge& a : skeleton->axis_edges) {
        directed.push_back({n + a[0], n + a[1], w});
        directed.push_back({n + a[1], n + a[0], w});
      }
    }
  }
  // CSR by a counting sort on the row (stable), then each (small) row by neighbour.
  offset.assign(N + 1, 0);
  for (const auto& d : directed) ++offset[d.i + 1];
  for (int i = 0; i < N; ++i) offset[i + 1] += offset[i];
  const size_t nnz = directed.size();
  detail::reserve_on_huge_pages(neighbour, nnz);
  detail::reserve_on_huge_pages(weight, nnz);
  neighbour.resize(nnz);
  weight.resize(nnz);
  {
    std::vector<int> fill(offset.begin(), offset.end() - 1);
    for (const auto& d : directed) {
      const int k = fill[d.i]++;
      neighbour[k] = d.j;
      weight[k] = d.w;
    }
  }
  std::vector<Directed>().swap(directed);
  weighted_rest_edge.resize(3, static_cast<Eigen::Index>(nnz));
  detail::advise_huge_pages(weighted_rest_edge.data(), sizeof(double) * weighted_rest_edge.size());
  weighted_rest_sum.resize(3, N);
  rest_stretch.assign(N, 0);
  degree.assign(N, 0);
  detail::parallel_for_blocks(N, [&](int lo, int hi) {
    for (int i = lo; i < hi; ++i) {
      int* nb = neighbour.data() + offset[i];
      double* w = weight.data() + offset[i];
      const int m = offset[i + 1] - offset[i];
      if (m > 32) {
        std::vector<std::pair<int, double>> row(m);
        for (int c = 0; c < m; ++c) row[c] = {nb[c], w[c]};
        std::stable_sort(row.begin(), row.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
        for (int c = 0; c < m; ++c) nb[c] = row[c].first, w[c] = row[c].second;
      } else {
        for (int c = 1; c < m; ++c)  // insertion sort, stable: rows are short and mostly sorted
          for (int d = c; d > 0 && nb[d - 1] > nb[d]; --d) std::swap(nb[d - 1], nb[d]), std::swap(w[d - 1], w[d]);
      }
      double sum = 0;
      for (int k = offset[i]; k < offset[i + 1]; ++k) sum += weight[k];
      degree[i] = sum;
      set_rest_constants(i);
    }
  }, kParallelNodes, 1024);
  // Energies below this are round-off: each node's term cancels its rest term Σ w|e|²
  // (see local_step), so a rigid result's energy is noise of 4e-17 to 1e-16 of their
  // sum (1e-14 to 2.5e-14 on a capsule whose sum is 250: at rest, moved rigidly), and
  // comparing two such energies relative to each other rejected steps (17 of 60 at
  // rest) and never converged (test Anderson.AnEnergyOfRoundOffIsNeitherARiseNorUnconverged).
  // 1e-15 of the sum is 10x that noise and below the 1e-12 relative slack down to
  // energies of 1e-3 of the sum (1e-14 was above it for the capsule bend's converged
  // 2.4, where clang's rounding then let a 1.2e-12 rise through). The rest sums, before
  // any fan scale: a scale for the noise, not a term of the energy.
  round_off_energy = 1e-15 * std::accumulate(rest_stretch.begin(), rest_stretch.begin() + P, 0.0);
  warn_of_the_surface(mesh, ew);  // (with the adjacency built)
  if (with_skeleton && two_way) warn_of_a_stiff_skeleton();
  // The primary nodes' connected components for the free-component check: once here,
  // not at every constraint set (the editor's changes of handles). The fan scales and
  // the knots do not reach across them (a free part is held at rest while the rest
  // moves, then moved with it).
  {
    std::vector<Edge> primary_edges;
    detail::reserve_on_huge_pages(primary_edges, static_cast<size_t>(offset[P] / 2));
    for (int i = 0; i < P; ++i)
      for (int k = offset[i]; k < offset[i + 1]; ++k)
        if (i < neighbour[k]) primary_edges.push_back({i, neighbour[k]});
    primary_components = connected_components(P, primary_edges);
  }
  fans = {};
  if (with_skeleton && two_way) set_up_spokes();
  if (with_skeleton && two_way && options.poisson_ratio > 0) set_up_fan_scaling(*skeleton);
  if (with_skeleton) set_up_knots(*skeleton);
  R.clear();
  R.reserve(N);
  detail::advise_huge_pages(R.data(), sizeof(Eigen::Matrix3d) * R.capacity());
  R.assign(N, Eigen::Matrix3d::Identity());
  node_energy.assign(N, 0);
  b.setZero(N, 3);
  X = rest;
  skeleton_result = rest.bottomRows(S).rowwise() + origin;
  F = mesh.F;
  cubic_partial.resize(static_cast<size_t>(F.rows() / face_block + 1));
  if (options.volume == VolumeConstraint::Global) {  // the cubic's packed rows and the gradient's positions (hold_volume)
    position_rows.resize(N);  // N: the solve stores every solved row (hold_volume)
    direction_rows.resize(n);
    direction_gradient_rows.resize(n);
    direction_partial.resize(static_cast<size_t>(n / kParallelNodes + 1));
    framed_positions.setZero(n, 3);
  }
  corner_offset.assign(static_cast<size_t>(n) + 1, 0);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int c = 0; c < 3; ++c) ++corner_offset[F(f, c) + 1];
  for (int i = 0; i < n; ++i) corner_offset[i + 1] += corner_offset[i];
  detail::reserve_on_huge_pages(corner_pairs, static_cast<size_t>(corner_offset[n]));
  corner_pairs.resize(static_cast<size_t>(corner_offset[n]));
  {
    std::vector<int> fill(corner_offset.begin(), corner_offset.end() - 1);
    for (Eigen::Index f = 0; f < F.rows(); ++f)
      for (int c = 0; c < 3; ++c) corner_pairs[fill[F(f, c)]++] = {F(f, (c + 1) % 3), F(f, (c + 2) % 3)};
  }
}

void Deformer::Impl::set_rest_constants(int i) {
  double stretch = 0;
  Eigen::Vector3d edge_sum = Eigen::Vector3d::Zero();
  for (int k = offset[i]; k < offset[i + 1]; ++k) {
    const Eigen::Vector3d e = (rest.row(i) - rest.row(neighbour[k])).transpose();
    weighted_rest_edge.col(k) = weight[k] * e;
    edge_sum += weight[k] * e;
    stretch += weight[k] * e.squaredNorm();
  }
  weighted_rest_sum.col(i) = edge_sum;
  rest_stretch[i] = stretch;
}

void Deformer::Impl::warn_of_the_surface(const Mesh& mesh, const std::vector<WeightedEdge>& edges) {
  // Sliver and needle triangles (an angle near 0) give huge cotangent weights, edges so
  // stiff that the rest of the shape bends around them: 5% of the 5k cactus's faces split
  // 1e-6 off an edge's middle cost ARAP 22.5% of its volume under the 90° bend where the
  // clean mesh lost 9.3%, and skeleton-ARAP 10.5% for 2.0%, without a word. The shared
  // meshes' largest weight is 51 (horse_6k).
  constexpr double kStiffWeight = 1e3;
  long stiff = 0;
  const WeightedEdge* first = nullptr;
  for (const WeightedEdge& e : edges)
    if (e.weight > kStiffWeight && stiff++ == 0) first = &e;
  if (stiff > 0) {
    std::ostringstream s;
    s << stiff << " surface edge" << (stiff == 1 ? " has a cotangent weight" : "s have cotangent weights") << " above "
      << kStiffWeight << " (the first, edge " << user_vertex[first->a] << "-" << user_vertex[first->b] << ", "
      << detail::number_text(first->weight) << "), from sliver or needle triangles (an angle near 0): such edges are "
      << "so stiff that the shape bends around them and loses volume; remesh or collapse those triangles, or use "
         "--weights uniform";
    mesh_warnings.push_back(s.str());
  }
  // Vertices at one position that no edge joins: the surface is cut there (an unwelded
  // seam, or two copies of a shell), and the deformation opens it: the capsule with its
  // half y > 0 on its own copies of the 96 seam vertices opened by 0.65 on a radius of 1,
  // with only the open mesh's note about the volume.
  std::vector<int> by_position;
  for (int v = 0; v < n; ++v)
    if (offset[v + 1] > offset[v]) by_position.push_back(v);
  const auto joined = [&](int a, int b) {
    return std::find(neighbour.begin() + offset[a], neighbour.begin() + offset[a + 1], b) != neighbour.begin() + offset[a + 1];
  };
  long cut = 0;
  std::array<int, 2> example{-1, -1};
  detail::for_each_coincident_vertex(mesh.V, std::move(by_position), [&](int v, int first) {
    if (joined(v, first)) return;  // a collapsed edge, not a cut
    if (cut++ == 0) example = {user_vertex[first], user_vertex[v]};
  });
  if (cut > 0) {
    std::ostringstream s;
    s << cut << (cut == 1 ? " vertex is" : " vertices are") << " at the position of another that no edge joins it to "
      << "(vertex " << std::max(example[0], example[1]) << " at vertex " << std::min(example[0], example[1])
      << "'s): the surface is cut there, an unwelded seam or two copies of one shell, and the deformation can open "
         "it; weld the mesh (skelarap info lists such vertices), unless these are two parts that only touch there "
         "(welded, they would share a non-manifold seam)";
    mesh_warnings.push_back(s.str());
  }
}

void Deformer::Impl::warn_of_a_stiff_skeleton() {
  // The initial guess keeps the cross sections unturned (rotations I), and a skeleton
  // much stiffer than the default holds them so: each local step fits its rotations to
  // the unturned fans, and they turn about λ times more slowly. Converged, a stiff
  // skeleton keeps the volume (the capsule bend at λ = 100: 3.0% lost after 100
  // iterations), but the first tens of iterations lose more than plain ARAP.
  const double c = options.fan_normalization, stiffness = options.skeleton_weight * (c > 0 ? c / 8 : 1);
  constexpr double kStiff = 10;
  if (!(stiffness >= kStiff)) return;
  std::ostringstream s;
  s << "a skeleton " << detail::number_text(stiffness) << " times the default stiffness (--skeleton-weight "
    << detail::number_text(options.skeleton_weight);
  if (c != DeformOptions{}.fan_normalization) s << ", --fan-normalization " << detail::number_text(c);
  s << "): the initial guess leaves the cross sections unturned, and the iterations turn them about that many times "
       "more slowly, so the first tens keep less volume than at the default (the protocol's capsule bend loses 13% of "
       "its volume after 10 iterations at a weight of 10, 24% at 100 and 25% at 1000, against 3.9% at 1; after 100 "
       "iterations 1.9%, 3.0% and 14%); give it about 3 iterations per unit of weight, or warm-start from a solve at "
       "the default weight";
  mesh_warnings.push_back(s.str());
}

void Deformer::Impl::find_free_components() {
  passengers.clear();
  warnings = mesh_warnings;
  const Components& comp = primary_components;
  std::vector<char> has_constraint(comp.count, 0);
  for (int v : constrained) has_constraint[comp.of_vertex[v]] = 1;
  // example: a node of the component; named: its smallest vertex in the caller's
  // numbering (the components come in the order of those, as in the caller's).
  // size: the component's mesh vertices; points: its skeleton points (two-way: nodes of
  // the component too, but not vertices of the mesh the message names).
  std::vector<int> size(comp.count, 0), points(comp.count, 0), example(comp.count, -1), named(comp.count, -1);
  for (int i = 0; i < P; ++i) {
    const int c = comp.of_vertex[i], caller = i < n ? user_vertex[i] : i;
    ++(i < n ? size[c] : points[c]);
    if (example[c] < 0) example[c] = i;
    if (named[c] < 0 || caller < named[c]) named[c] = caller;
  }
  std::vector<int> passenger_of(comp.count, -1);
  constexpr size_t kListedFreeComponents = 8;  // named one by one in the warnings
  long long unlisted_vertices = 0;
  for (int c = 0; c < comp.count; ++c) {
    if (has_constraint[c] || offset[example[c] + 1] == offset[example[c]]) continue;  // isolated nodes are kept as they are
    std::ostringstream s;
    s << "connected component " << c << " of the mesh (" << size[c] << " vertices, including vertex " << named[c];
    if (points[c] > 0) s << ", and " << points[c] << " skeleton point" << (points[c] == 1 ? "" : "s");
    s << ") has no constrained vertex";
    if (options.free_components == FreeComponents::Error)
      throw InvalidInput(s.str() + ", so its position is undetermined; add an anchor or handle on it (or let it "
                                   "follow the nearest part: --free-components follow, FreeComponents::Follow in C++)");
    s << ": it follows the nearest constrained part rigidly";
    if (passengers.size() < kListedFreeComponents) warnings.push_back(s.str());
    else unlisted_vertices += size[c];
    passenger_of[c] = static_cast<int>(passengers.size());
    passengers.emplace_back();
  }
  // Per bone, a constrained part that no skeleton point is joined to (a prop held in a
  // hand) has its faces in the region of the nearest point's bone (volume_regions.h): the
  // constraint may move volume between it and that bone's part (a prop beside the
  // capsule's top, with its own handle, swelled by 9% at the protocol's bend).
  // (Not a node without edges, nor a part held whole: no volume can move into it.)
  if (options.volume == VolumeConstraint::PerBone && P == N && P > n) {
    std::vector<int> held(comp.count, 0);
    for (int v : constrained) ++held[comp.of_vertex[v]];
    for (int c = 0; c < comp.count; ++c)
      if (has_constraint[c] && points[c] == 0 && size[c] > held[c] && offset[example[c] + 1] > offset[example[c]]) {
        std::ostringstream s;
        s << "per-bone volume: connected component " << c << " of the mesh (" << size[c] << " vertices, including vertex "
          << named[c] << ") has constraints but no skeleton point of its own: its faces share the region of the nearest "
             "point's bone, and the constraint can move volume between it and that bone's part; give it a bone (unless "
             "it lies inside another part, whose rays it is left out of), hold all of it, or use --volume global or off";
        warnings.push_back(s.str());
      }
  }
  if (passengers.size() > kListedFreeComponents) {
    std::ostringstream s;  // an unwelded mesh has one per triangle: a warning each would bury the rest
    s << "and " << passengers.size() - kListedFreeComponents << " more connected components (" << unlisted_vertices
      << " vertices) have no constrained vertex and follow the nearest constrained part rigidly";
    if (passengers.size() * 2 > static_cast<size_t>(comp.count) && comp.count * 8 > P)
      s << "; with " << comp.count << " components for " << n << " vertices, is the mesh unwelded (triangles that share no vertex)?";
    warnings.push_back(s.str());
  }
  if (passengers.empty()) return;
  for (int i = 0; i < P; ++i)
    if (const int p = passenger_of[comp.of_vertex[i]]; p >= 0) passengers[p].vertices.push_back(i);
  // One-way skeleton points (not primary nodes) whose whole fan is in a free part move
  // with it: solve_dependent placed them from the part at rest.
  for (int s = P; s < N; ++s) {
    if (offset[s] == offset[s + 1]) continue;
    const int p = passenger_of[comp.of_vertex[neighbour[offset[s]]]];
    if (p < 0) continue;
    bool whole_fan = true;
    for (int k = offset[s]; k < offset[s + 1] && whole_fan; ++k)
      whole_fan = passenger_of[comp.of_vertex[neighbour[k]]] == p;
    if (whole_fan) passengers[p].dependent.push_back(s);
  }
  // Drivers: the surface vertices of constrained components nearest to the passenger's
  // rest centroid (enough of them for a well-posed rigid fit). A passenger's nodes may
  // include skeleton points (two-way coupling, a bone inside the free part).
  constexpr std::size_t kDrivers = 32;
  std::vector<int> driven;
  for (int i = 0; i < n; ++i)
    if (has_constraint[comp.of_vertex[i]]) driven.push_back(i);
  // Through a BVH: an unwelded triangle soup has a passenger per triangle, and a scan
  // of all drivers for each took 8 s at 97k vertices.
  const detail::NearestPoints nearest(rest, std::move(driven));
  for (Passenger& p : passengers) {
    Eigen::RowVector3d centroid = Eigen::RowVector3d::Zero();
    for (int v : p.vertices) centroid += rest.row(v);
    centroid /= static_cast<double>(p.vertices.size());
    p.drivers = nearest.nearest(centroid.transpose(), kDrivers);
    for (int v : p.vertices) constrained.push_back(v);
  }
}

void Deformer::Impl::move_passengers() {
  for (const Passenger& p : passengers) {
    // Kabsch: the rotation and translation taking the drivers' rest positions closest
    // to their solved ones (a single driver, or collinear ones, still give a rotation).
    Eigen::RowVector3d rest_mean = Eigen::RowVector3d::Zero(), mean = Eigen::RowVector3d::Zero();
    for (int v : p.drivers) rest_mean += rest.row(v), mean += X.row(v);
    rest_mean /= static_cast<double>(p.drivers.size());
    mean /= static_cast<double>(p.drivers.size());
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    for (int v : p.drivers) S += (rest.row(v) - rest_mean).transpose() * (X.row(v) - mean);
    const Eigen::Matrix3d R = detail::closest_rotation_svd(S);
    // Every node of the part, its skeleton points too (a bone inside a free part).
    for (int v : p.vertices) X.row(v) = (R * (rest.row(v) - rest_mean).transpose()).transpose() + mean;
    for (int v : p.dependent) X.row(v) = (R * (rest.row(v) - rest_mean).transpose()).transpose() + mean;
  }
}

void Deformer::Impl::factor() {
  const auto start = Clock::now();
  const double w2 = soft_weight2();
  // Index the free nodes: primary nodes with edges, minus the hard-constrained ones.
  slot.assign(N, -1);
  std::vector<int> con_slot(N, -1);
  for (size_t k = 0; k < constrained.size(); ++k) con_slot[constrained[k]] = static_cast<int>(k);
  free_nodes.clear();
  const int last_free_candidate = knots.active() ? n : P;  // with knots, the skeleton's unknowns are the knots
  for (int i = 0; i < last_free_candidate; ++i) {
    if (offset[i + 1] == offset[i]) continue;  // no edges: the node keeps its position
    if (hard() && con_slot[i] >= 0) continue;
    slot[i] = static_cast<int>(free_nodes.size());
    free_nodes.push_back(i);
  }
  for (int c = 0; c < knots.count; ++c) {  // knot c is solved in row n + c
    slot[n + c] = static_cast<int>(free_nodes.size());
    free_nodes.push_back(n + c);
  }
  const int nf = static_cast<int>(free_nodes.size());
  const int nc = static_cast<int>(constrained.size());
  set_up_soft_centroids();  // (of the free nodes above; the least-squares check below uses them)
  const bool is_lse = options.method == Method::Lse;
  const bool need_classical = !is_lse && options.global_step == GlobalStep::Classical;
  const bool need_least_squares =
      is_lse || options.global_step == GlobalStep::LeastSquares || options.initial_guess == InitialGuess::Lse;
  // The Laplacian M of the primary rows is symmetric (every edge between primary
  // nodes is in both nodes' rows), so node i's CSR row is also its column, and the
  // matrices are filled column by column straight from the adjacency: no triplets.
  // Rows within a column come sorted (neighbours are sorted and slot[] is increasing);
  // repeated neighbours are added into one entry.
  //
  // M_FC (hard constraints): column k = constrained[k], rows = its free neighbours.
  M_FC.resize(nf, hard() ? nc : 0);
  M_FC.setZero();
  std::vector<int> cp, ri;  // the classical matrix's lower triangle, by column
  std::vector<double> vx;
  if (knots.active()) {  // (set only with the classical global step)
    factor_with_knots(nf, con_slot, cp, ri, vx);  // M_FC too
  } else if (hard() && nc > 0) {
    std::vector<int> col_start(static_cast<size_t>(nc) + 1, 0), rows;
    std::vector<double> values;
    for (int k = 0; k < nc; ++k) {
      const int v = constrained[k];
      if (v < P)
        for (int e = offset[v]; e < offset[v + 1]; ++e) {
          const int j = neighbour[e];
          if (j >= P || slot[j] < 0) continue;
          if (static_cast<int>(rows.size()) > col_start[k] && rows.back() == slot[j]) {
            values.back() -= weight[e];
          } else {
            rows.push_back(slot[j]);
            values.push_back(-weight[e]);
          }
        }
      col_start[k + 1] = static_cast<int>(rows.size());
    }
    M_FC = Eigen::Map<const Eigen::SparseMatrix<double>>(nf, nc, static_cast<Eigen::Index>(rows.size()), col_start.data(), rows.data(), values.data());
  }
  have_classical = have_least_squares = false;
  B_Ft.resize(nf, P);
  B_Ft.setZero();
  M_PC.resize(P, hard() ? nc : 0);
  M_PC.setZero();
  if (nf > 0 && need_classical) {
    // A_FF, lower triangle only (CHOLMOD reads no more): column c = free node i, the
    // diagonal (degree, plus w² for a soft-constrained node) then its free neighbours
    // after it.
    std::vector<char> soft_node;
    if (!hard()) {
      soft_node.assign(N, 0);
      for (int v : constrained) soft_node[v] = 1;
    }
    if (!knots.active()) {  // (with knots, factor_with_knots built them)
      cp.assign(static_cast<size_t>(nf) + 1, 0);
      ri.reserve(static_cast<size_t>(offset[P] / 2 + nf));
      vx.reserve(ri.capacity());
      for (int c = 0; c < nf; ++c) {
        const int i = free_nodes[c];
        ri.push_back(c);
        vx.push_back(degree[i] + (!hard() && soft_node[i] ? w2 : 0.0));
        for (int e = offset[i]; e < offset[i + 1]; ++e) {
          const int j = neighbour[e];
          if (j <= i || j >= P || slot[j] < 0) continue;
          if (ri.back() == slot[j]) {
            vx.back() -= weight[e];
          } else {
            ri.push_back(slot[j]);
            vx.push_back(-weight[e]);
          }
        }
        cp[c + 1] = static_cast<int>(ri.size());
      }
    }
    // The fill-reducing order, the largest part of a factorization at 70k vertices:
    // the first constraint set orders its own free nodes (a smaller graph than all
    // nodes); a later set whose free nodes are all in that order restricts it (as the
    // editor does when it adds handles), and the first set that frees a node outside it
    // orders all primary nodes once, restricted from then on.
    std::vector<int> free_order;
    bool factored = false;
    if (!have_node_order) {
      // Ordered inside the factorization, which overlaps the two (sparse_cholesky.h).
      try {
        classical.factor_lower(nf, cp.data(), ri.data(), vx.data());
      } catch (const detail::NotPositiveDefinite&) {
        throw SolverError(singular_system_message(false));
      }
      factored = true;
      free_order = classical.factor_order();
      node_order.clear();
      for (int c : free_order) node_order.push_back(free_nodes[c]);
      have_node_order = true;
      node_order_is_complete = nf == (knots.active() ? n + knots.count : P);
    } else {
      auto restrict_order = [&] {
        free_order.clear();
        free_order.reserve(static_cast<size_t>(nf));
        for (int v : node_order)
          if (slot[v] >= 0) free_order.push_back(slot[v]);
        return free_order.size() == static_cast<size_t>(nf);
      };
      if (!node_order.empty() && !restrict_order() && !node_order_is_complete) {
        node_order = knots.active() ? knot_node_order() : primary_node_order();
        node_order_is_complete = true;
        if (!node_order.empty()) restrict_order();
      }
    }
    try {
      if (!factored)
        classical.factor_lower(nf, cp.data(), ri.data(), vx.data(),
                               free_order.size() == static_cast<size_t>(nf) ? free_order.data() : nullptr);
    } catch (const detail::NotPositiveDefinite&) {
      throw SolverError(singular_system_message(false));
    }
    classical.map_rows(free_nodes);
    have_classical = true;
  }
  // The least-squares matrix serves the LSE method, the LSE initial guess of ARAP
  // and the paper's least-squares global step; nothing else pays for it (nor for
  // B_Ft and M_PC, which only its right-hand side uses).
  if (nf > 0 && need_least_squares) {
    std::vector<Eigen::Triplet<double>> tM;
    tM.reserve(static_cast<size_t>(offset[P]) + P);
    for (int i = 0; i < P; ++i) {
      if (offset[i + 1] > offset[i]) tM.emplace_back(i, i, degree[i]);
      for (int e = offset[i]; e < offset[i + 1]; ++e) tM.emplace_back(i, neighbour[e], -weight[e]);
    }
    Eigen::SparseMatrix<double> M(P, P);
    M.setFromTriplets(tM.begin(), tM.end());
    std::vector<Eigen::Triplet<double>> tPF, tPC;
    for (int col = 0; col < P; ++col)
      for (Eigen::SparseMatrix<double>::InnerIterator it(M, col); it; ++it) {
        const int row = static_cast<int>(it.row());
        if (slot[col] >= 0) tPF.emplace_back(slot[col], row, it.value());  // transposed: |F| x P
        else if (hard() && con_slot[col] >= 0) tPC.emplace_back(row, con_slot[col], it.value());
      }
    B_Ft.setFromTriplets(tPF.begin(), tPF.end());
    M_PC.setFromTriplets(tPC.begin(), tPC.end());
    // Soft constraints add w² to the diagonal of the constrained rows.
    Eigen::SparseMatrix<double> soft(nf, nf);
    soft_free_slots.clear();
    if (!hard()) {
      std::vector<Eigen::Triplet<double>> ts;
      for (int v : constrained)
        if (slot[v] >= 0) ts.emplace_back(slot[v], slot[v], w2), soft_free_slots.push_back(slot[v]);
      soft.setFromTriplets(ts.begin(), ts.end());
    }
    Eigen::SparseMatrix<double> A_ls = Eigen::SparseMatrix<double>(B_Ft * B_Ft.transpose()) + soft;
    try {
      least_squares.factor(A_ls);
    } catch (const detail::NotPositiveDefinite&) {
      throw SolverError(singular_system_message(true));
    }
    have_least_squares = true;
    // The check's right-hand side as a solve forms it (B (δ − fixed) + w² c, with δ = M p
    // and the targets at rest): A p itself adds the round-off of A's large entries.
    Eigen::MatrixX3d rest_P = rest.topRows(P), rest_C(nc, 3);
    for (int k = 0; k < nc; ++k) rest_C.row(k) = rest.row(constrained[k]);
    const Eigen::MatrixX3d target_P = M * rest_P - M_PC * rest_C;
    Eigen::MatrixX3d soft_rhs_F = Eigen::MatrixX3d::Zero(nf, 3);
    if (!hard())
      for (int v : constrained)
        if (slot[v] >= 0) soft_rhs_F.row(slot[v]) = w2 * rest.row(v);
    refine_residual_P.setZero(P, 3);
    refine_residual_F.setZero(nf, 3);
    refine_step_F.setZero(nf, 3);
    check_least_squares_accuracy(target_P, soft_rhs_F);
  }
  rhs_F.setZero(nf, 3);
  x_F.setZero(nf, 3);
  rhs_P.setZero(P, 3);
  fixed_F.setZero(nf, 3);
  fixed_P.setZero(P, 3);
  soft_F.setZero(nf, 3);
  least_squares_soft_F.setZero(nf, 3);
  gradient_F.setZero(nf, 3);
  direction_F.setZero(nf, 3);
  direction_all.setZero(N, 3);
  gradient_all.setZero(N, 3);
  // (Sized here: no allocation inside an iteration. The classical step's only.)
  if (options.volume != VolumeConstraint::Off && options.volume_lag && options.global_step == GlobalStep::Classical) {
    lagged_gradient.setZero(N, 3);
    lagged_rows.resize(static_cast<size_t>(n));
    lagged_gradient_rows.resize(static_cast<size_t>(n));
  }
  for (Eigen::MatrixX3d& D : region_direction) D.setZero();
  have_direction = false;
  volume_multiplier = 0;
  factor_seconds = seconds_since(start);
}

void Deformer::Impl::local_step(double* energy_out) {
  const auto start = Clock::now();
  // Rotation per node from its edge covariance S_i = Σ_j w_ij e_ij u_ijᵀ (e the rest
  // edge, u = x_i − x_j the current one), and the energy of the current X with those
  // rotations (= min over rotations of E(X)). Nodes go in blocks: the block's
  // covariances first, then all its rotations in one batched call (SIMD lanes over
  // nodes, detail::closest_rotations).
  // The energy comes out of the same pass over the edges, without a second one:
  // Σ_j w |u − R e|² = Σ_j w |u|² − 2 tr(R S) + Σ_j w |e|², the last term a constant
  // of the rest mesh. (Its round-off is ~1e-16 of the rest term, far below what the
  // energy is used for: the safeguard's 1e-12 slack and convergence tests.)
  constexpr int kBlock = 64;
  const detail::EdgeGraph graph = edge_graph();
  const bool fans_behind = fans.vertices_behind, spokes = fans.has_spokes();
  for_edge_pass_nodes(n, N, [&](int lo, int hi) {
    if (fans_behind) catch_up_fan_vertices(lo, hi);
    Eigen::Matrix3d S[kBlock];  // zero for a node without edges: the identity
    double stretch[kBlock];
    size_t spoke = spokes ? fan_spokes_of(lo, hi).first : 0;  // the next block's first spoke
    for (int i0 = lo; i0 < hi; i0 += kBlock) {
      const int count = std::min(kBlock, hi - i0);
      detail::edge_covariances(graph, X.col(0).data(), X.col(1).data(), X.col(2).data(), i0, count, S[0].data(), stretch);
      detail::closest_rotations(S, &R[i0], count);
      if (spokes) {  // R and X of the block in cache
        const size_t first_spoke = spoke;
        if (i0 < n) spoke = spokes_before(spoke, i0 + count);
        fan_rotations_of_block(i0, i0 + count, first_spoke, spoke);
      }
      if (!energy_out) continue;
      for (int b = 0; b < count; ++b) {
        const int i = i0 + b;
        const double trace_RS = (R[i].transpose().cwiseProduct(S[b])).sum();  // tr(R S) = Σ R_ab S_ba
        node_energy[i] = std::max(0.0, stretch[b] - 2 * trace_RS + rest_stretch[i]);
      }
    }
  });
  if (fans_behind) finish_fan_catch_up();
  if (energy_out) {
    if (soft_targets) {
      const double w2 = soft_weight2();
      for (size_t k = 0; k < constrained.size(); ++k) {
        const int v = constrained[k];
        if (slot[v] >= 0)
          node_energy[v] += 2 * w2 * (X.row(v) - soft_targets->row(static_cast<Eigen::Index>(k))).squaredNorm();
      }
    }
    *energy_out = energy_sum(0, N);
  }
  phase.local += seconds_since(start);
}

void Deformer::Impl::assemble_rhs() {
  const auto start = Clock::now();
  // b_i = Σ_j w/2 (R_i + R_j) e_ij = ½ R_i (Σ_j w e_ij) + ½ Σ_j R_j (w e_ij), the first
  // sum a constant of the rest mesh.
  // A two-way skeleton's points read their spokes' R_v b (FanScaling::rotated_rest).
  const detail::EdgeGraph graph = edge_graph();
  const bool fans_behind = fans.vertices_behind, spokes = fans.has_spokes();
  for_edge_pass_nodes(n, N, [&](int lo, int hi) {
    if (fans_behind) catch_up_fan_vertices(lo, hi);
    if (spokes && lo >= n) return point_rhs_rows(lo - n, hi - n);
    if (detail::rotated_rhs(graph, weighted_rest_sum.data(), reinterpret_cast<const double*>(R.data()), lo, hi,
                            b.col(0).data(), b.col(1).data(), b.col(2).data()))
      return;  // else Eigen's 3x3 products
    for (int i = lo; i < hi; ++i) {
      Eigen::Vector3d other = Eigen::Vector3d::Zero();
      for (int k = offset[i]; k < offset[i + 1]; ++k) other.noalias() += R[neighbour[k]] * weighted_rest_edge.col(k);
      b.row(i) = (0.5 * (R[i] * weighted_rest_sum.col(i) + other)).transpose();
    }
  });
  if (fans_behind) finish_fan_catch_up();
  phase.rhs += seconds_since(start);
}

void Deformer::Impl::global_step(bool least_squares_form) {
  const auto start = Clock::now();
  const int nf = static_cast<int>(free_nodes.size());
  if (nf > 0) {
    bool positions_packed = false;  // by the solve, for the volume constraint's face pass
    if (least_squares_form) {
      // For x less its part's shift, with the targets less it: every part's M·1 = 0, so
      // its system moves with a translation of it.
      rhs_P.noalias() = b.topRows(P) - fixed_P;
      // (No lagged volume term here (volume_lag): with Anderson this form then stalled
      // below its fixed point's energy, 47.1 against 62.8 after 3,000 iterations on a
      // two-bone capsule at volume scale 1.2.) None is left from the last classical step
      // either: the LSE initial guess takes this form.
      volume_term_lagged = false;
      lagged_multiplier = 0;
      rhs_F.noalias() = B_Ft * rhs_P;
      rhs_F += least_squares_soft_F;
      const auto solve_start = Clock::now();
      least_squares.solve(rhs_F, x_F);
      for (int k = 0; k < least_squares_refinements; ++k) refine_least_squares(rhs_P, least_squares_soft_F, x_F);
      phase.solve += seconds_since(solve_start);
      for (int k = 0; k < nf; ++k) X.row(free_nodes[k]) = x_F.row(k) + shift_of_node(free_nodes[k]);
    } else {
      // X(free) = A⁻¹ (b(free) − fixed + soft), gathered and scattered by the solve.
      const auto solve_start = Clock::now();
      detail::Row4* packed = packed_positions();
      positions_packed = packed != nullptr;
      add_lagged_volume_term(b);
      reduce_to_knots(b);  // (b's skeleton rows are not read again before the next assemble_rhs)
      classical.solve_mapped(b, X, packed ? packed->v : nullptr);
      expand_knots(X);
      phase.solve += seconds_since(solve_start);
    }
    // (Before the volume step too: its gradients, taken where the translation's round-off
    // put x₀, lost digits; with a weight of 1e-6, per bone, with uniform weights, the
    // procedural cactus held at rest came out 0.015 from rest after the initial guess.)
    if (hold_soft_centroids()) positions_packed = false;
    if (options.volume != VolumeConstraint::Off) {
      hold_volume_constraint(least_squares_form, positions_packed);
      hold_soft_centroids();  // the volume's direction moved them
    }
  }
  solve_dependent();
  phase.global += seconds_since(start);
}

void Deformer::Impl::solve_dependent() {
  // One-way skeleton points: each row Σ_j w (x_s − x_j) = b_s has x_s as its only
  // unknown once the surface is known.
  for (int s = P; s < N; ++s) {
    if (degree[s] <= 0) continue;
    Eigen::Vector3d sum = b.row(s).transpose();
    for (int k = offset[s]; k < offset[s + 1]; ++k) sum += weight[k] * X.row(neighbour[k]).transpose();
    X.row(s) = (sum / degree[s]).transpose();
  }
}

void Deformer::Impl::fit_skeleton_points_to_surface() {
  // Rigid fit of each skeleton point's fan: x_s = c' + R (p_s − c).
  for (int s = n; s < N; ++s) {
    double wsum = 0;
    Eigen::Vector3d c = Eigen::Vector3d::Zero(), cd = Eigen::Vector3d::Zero();
    for (int k = offset[s]; k < offset[s + 1]; ++k) {
      wsum += weight[k];
      c += weight[k] * rest.row(neighbour[k]).transpose();
      cd += weight[k] * X.row(neighbour[k]).transpose();
    }
    if (wsum <= 0) continue;
    c /= wsum;
    cd /= wsum;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int k = offset[s]; k < offset[s + 1]; ++k)
      cov += weight[k] * (rest.row(neighbour[k]).transpose() - c) * (X.row(neighbour[k]).transpose() - cd).transpose();
    X.row(s) = (cd + detail::closest_rotation(cov) * (rest.row(s).transpose() - c)).transpose();
  }
}

double Deformer::Impl::compute_energy() {
  double e = 0;
  local_step(&e);
  return e;
}

Deformer::Deformer(const Mesh& rest, const DeformOptions& options, const SkeletonEdges* skeleton)
    : impl_(std::make_unique<Impl>()) {
  validate_deformable_mesh(rest, "rest mesh");
  // An enum cast from an integer out of its range (a C API, a bad file reader) was taken
  // for one of the choices, or crashed the set-up (GlobalStep 7).
  const auto check_choice = [](int value, int count, const char* name) {
    if (value < 0 || value >= count)
      throw InvalidInput(std::string("DeformOptions::") + name + " is " + std::to_string(value) + ", not one of its " +
                         std::to_string(count) + " choices");
  };
  check_choice(static_cast<int>(options.method), 3, "method");
  check_choice(static_cast<int>(options.weighting), 2, "weighting");
  check_choice(static_cast<int>(options.global_step), 2, "global_step");
  check_choice(static_cast<int>(options.coupling), 2, "coupling");
  check_choice(static_cast<int>(options.volume), 3, "volume");
  check_choice(static_cast<int>(options.initial_guess), 2, "initial_guess");
  check_choice(static_cast<int>(options.free_components), 2, "free_components");
  if (options.method == Method::SkeletonArap && (!skeleton || skeleton->points.rows() == 0))
    throw InvalidInput("the skeleton-arap method needs a skeleton with at least one skeleton point");
  if (options.method == Method::SkeletonArap) {
    require_deformable_rows(skeleton->points, "skeleton edges", "skeleton point");
    require_point_bones(*skeleton);
  }
  // Edges correlated with another mesh (Python: Deformer(mesh, correlate_skeleton(other,
  // ...))) set up and solved, the points joined to unrelated vertices.
  if (options.method == Method::SkeletonArap && skeleton->mesh_fingerprint != 0 &&
      skeleton->mesh_fingerprint != mesh_fingerprint(rest))
    throw InvalidInput("the skeleton edges were correlated with another mesh (of " +
                       std::to_string(skeleton->mesh_vertex_count) + " vertices; this one has " +
                       std::to_string(rest.vertex_count()) +
                       (skeleton->mesh_vertex_count == rest.vertex_count() ? ", but other positions or faces" : "") +
                       "): correlate the skeleton with this mesh");
  if (!(options.constraint_weight >= 0) || !std::isfinite(options.constraint_weight))
    throw InvalidInput("the constraint weight must be a finite number >= 0 (0 means hard constraints)");
  // Soft constraints add w² to the diagonal of a matrix whose entries are cotangent
  // weights (scale-free, about 1): beyond 1e±6, w² (1e±12) overflows, vanishes or leaves
  // the factorization without a usable pivot. The skeleton's factors multiply weights of
  // about 1 in the same matrix: beyond 1e6 the surface rows are lost in round-off (an
  // axis weight of 1e14 gave 4x the edge error; a skeleton weight of 1e16, a
  // factorization without pivot).
  const auto check_factor = [](double value, const char* name, bool zero_allowed, const char* zero_means) {
    if ((zero_allowed && value == 0) || (value >= kMinWeightFactor && value <= kMaxWeightFactor)) return;
    std::ostringstream s;  // (std::to_string writes 1e308 with 309 digits and 1e-300 as 0.000000)
    s << "the " << name << " " << value << " is outside [1e-6, 1e6], where the solve stays accurate" << zero_means;
    throw InvalidInput(s.str());
  };
  check_factor(options.constraint_weight, "constraint weight", true, " (0: hard constraints)");
  check_factor(options.skeleton_weight, "skeleton weight", false, "");
  check_factor(options.fan_normalization, "fan normalization", true, " (0: off)");
  check_factor(options.axis_weight, "axis weight", true, " (0: no axis edges)");
  if (!(options.knot_spacing >= 0) || !std::isfinite(options.knot_spacing))
    throw InvalidInput("the knot spacing must be a finite number >= 0 (bone radii; 0: every skeleton point its own unknown)");
  if (!(options.poisson_ratio >= 0 && options.poisson_ratio <= 0.5))
    throw InvalidInput("the Poisson ratio must be a number from 0 (off) to 0.5 (incompressible), got " +
                       detail::number_text(options.poisson_ratio));
  if (options.fan_refresh < 1)
    throw InvalidInput("the fan refresh must be at least 1 (global steps between refreshes), got " +
                       std::to_string(options.fan_refresh));
  // Checked with the volume off too, as the other options are whatever the method: a
  // wrong value is a mistake even where it is not used (the CLI refused it already).
  if (!(options.volume_scale > 0) || !std::isfinite(options.volume_scale))
    throw InvalidInput("the volume scale must be a finite number > 0");
  check_factor(options.volume_scale, "volume scale", false, "");  // 1e300 gave non-finite positions
  if (options.volume_refresh < 1)
    throw InvalidInput("the volume refresh must be at least 1 (global steps between refreshes), got " +
                       std::to_string(options.volume_refresh));
  if (options.volume != VolumeConstraint::Off) {
    if (!takes_volume_constraint(options.method, VolumeConstraint::Global))
      throw InvalidInput("the volume constraint applies to arap and skeleton-arap, not to " + to_string(options.method));
    require_closed(rest, "the volume constraint");
    // Parts of opposite windings: the constraint would hold a sum in which one counts
    // negative, so one part could swell as the other shrinks (two capsules bent, one
    // inside-out: 16% and 26% of their volumes lost, the sum held to 3e-14), and a
    // mirrored pair cancels to a volume of round-off, which was held as a target.
    if (const std::string text = detail::inside_out_parts_text(rest); !text.empty())
      throw MeshError("the volume constraint needs the mesh's parts to wind one way: " + text);
    if (!takes_volume_constraint(options.method, options.volume))
      throw InvalidInput("the per-bone volume constraint needs the skeleton-arap method (its regions come from the skeleton)");
  }
  impl_->options = options;
  impl_->origin = exact_shift_origin(rest.V);
  // The caller's mesh shifted by the origin, and the same in our vertex order (see
  // Impl::user_vertex): the vertices and faces permuted, the faces' corners and the
  // skeleton edges renumbered. An out-of-range skeleton vertex stays as given, for
  // build_graph to refuse by the caller's number.
  const Mesh user_local{rest.V.rowwise() - impl_->origin, rest.F};
  const int n = static_cast<int>(rest.V.rows());
  impl_->user_vertex = detail::locality_order(n, rest.F);
  impl_->internal_vertex = detail::inverse_permutation(impl_->user_vertex);
  // The faces too come in our order, by their first vertex in it (a stable counting
  // sort), so that the volume terms' passes over the faces read nearby vertices: faces
  // in random order made the 70,802-vertex capsule's iteration with `--volume global`
  // 1.17x slower.
  impl_->user_face = detail::faces_by_first_vertex(n, rest.F, impl_->internal_vertex);
  Mesh local{Eigen::MatrixX3d(n, 3), Eigen::MatrixX3i(rest.F.rows(), 3)};
  for (int i = 0; i < n; ++i) local.V.row(i) = user_local.V.row(impl_->user_vertex[i]);
  for (Eigen::Index f = 0; f < rest.F.rows(); ++f)
    for (int c = 0; c < 3; ++c) local.F(f, c) = impl_->internal_vertex[rest.F(impl_->user_face[f], c)];
  SkeletonEdges user_skeleton, local_skeleton;
  if (skeleton) {
    user_skeleton = *skeleton;
    user_skeleton.points.rowwise() -= impl_->origin;
    local_skeleton = user_skeleton;
    for (SkeletonEdge& e : local_skeleton.edges)
      if (e.vertex >= 0 && e.vertex < n) e.vertex = impl_->internal_vertex[e.vertex];
  }
  // The per-bone regions are summed about a point that neither the numbering nor a
  // spike moves (VolumeRegions::frame), and the constraint sums them in this frame.
  impl_->frame = options.volume == VolumeConstraint::PerBone ? detail::corner_median_frame(local.V, local.F)
                                                             : volume_frame(local.V, local.F);
  impl_->rest_frame_origin = impl_->frame.origin;
  impl_->classical.set_packed_frame(impl_->frame.origin.data(), impl_->frame.scale);
  impl_->build_graph(local, skeleton ? &local_skeleton : nullptr);
  if (options.volume != VolumeConstraint::Off) {  // (a pass over the faces the other methods do not need)
    impl_->target_volume = options.volume_scale * signed_volume(local.V, local.F, impl_->frame);
    if (options.volume == VolumeConstraint::PerBone) impl_->set_up_regions(user_local, user_skeleton);
    if (!(std::abs(impl_->target_volume) > 0))
      throw MeshError("the volume constraint needs a non-zero enclosed volume; this mesh encloses none");
  }
}

Deformer::~Deformer() {
  // (Reset from its own progress callback, a Deformer freed the state under the solve,
  // which went on in freed memory. A destructor cannot throw: it says so and stops.)
  if (impl_ && impl_->busy.load(std::memory_order_acquire)) {
    std::fputs("skelarap: a Deformer was destroyed while it was in solve(), set_constraints() or energy() (from its "
               "progress callback, or from another thread); stopping the process instead of going on in freed memory\n",
               stderr);
    std::abort();
  }
}

Deformer::Impl& Deformer::live() const {
  // Every call on a moved-from deformer dereferenced a null state.
  if (!impl_) throw InvalidInput("this Deformer was moved from: its state went with the move (assign it a Deformer to use it again)");
  return *impl_;
}
namespace {
// (Moved or assigned from its own progress callback, a Deformer freed the state that
// the solve under way went on to use.)
const char* const kMoveWhileBusy =
    "a Deformer cannot be moved or assigned while it is in solve(), set_constraints() or energy() (from its progress "
    "callback, or from another thread): the call under way works on its state";
}  // namespace

// A move claims the states it takes or frees as a call does (Impl::busy), for as long as
// it runs: a call under way refuses the move, and a call that starts meanwhile is
// refused. (Checked, not claimed, a call could start between the check and the move:
// 11 of 1,000 moves on another thread's solving Deformer went through, and freeing the
// moved-to Deformer then corrupted the heap.)
bool Deformer::claim_for_move(Impl* state) {
  return !state || !state->busy.exchange(true, std::memory_order_acquire);
}
void Deformer::release_after_move(Impl* state) {
  if (state) state->busy.store(false, std::memory_order_release);
}

Deformer::Deformer(Deformer&& other) {
  Impl* const state = other.impl_.get();
  if (!claim_for_move(state)) throw InvalidInput(kMoveWhileBusy);
  impl_ = std::move(other.impl_);
  release_after_move(state);
}
Deformer& Deformer::operator=(Deformer&& other) {
  if (this == &other) return *this;
  Impl* const mine = impl_.get();
  Impl* const theirs = other.impl_.get();
  if (!claim_for_move(mine)) throw InvalidInput(kMoveWhileBusy);
  if (!claim_for_move(theirs)) {
    release_after_move(mine);
    throw InvalidInput(kMoveWhileBusy);
  }
  impl_ = std::move(other.impl_);  // frees `mine`, claimed: no call is in it
  release_after_move(theirs);
  return *this;
}

void Deformer::set_constraints(const std::vector<int>& vertices) {
  Impl& d = live();
  const Impl::Busy busy(d, "set_constraints()");
  std::vector<int> sorted = vertices;
  std::sort(sorted.begin(), sorted.end());
  for (size_t k = 0; k < sorted.size(); ++k) {
    if (sorted[k] < 0 || sorted[k] >= d.n)
      throw InvalidInput("constrained vertex " + std::to_string(sorted[k]) + " is out of range [0, " + std::to_string(d.n) + ")");
    if (k > 0 && sorted[k] == sorted[k - 1])
      throw InvalidInput("vertex " + std::to_string(sorted[k]) + " is constrained twice");
  }
  if (vertices.empty()) throw InvalidInput("no constrained vertex: give at least one anchor or handle");
  // A set refused for a free component leaves the previous one in place (its factor is
  // untouched until factor()); a failed factorization leaves none, so that solve()
  // refuses instead of solving the old system with the new set's targets.
  std::vector<int> internal(vertices.size());
  for (size_t k = 0; k < vertices.size(); ++k) internal[k] = d.internal_vertex[vertices[k]];
  std::vector<int> old_constrained = std::exchange(d.constrained, std::move(internal));
  std::vector<Impl::Passenger> old_passengers = d.passengers;
  std::vector<std::string> old_warnings = d.warnings;
  const int old_user_constrained = std::exchange(d.user_constrained, static_cast<int>(vertices.size()));
  try {
    d.find_free_components();  // may append the passengers' vertices to d.constrained
  } catch (...) {
    d.constrained = std::move(old_constrained), d.passengers = std::move(old_passengers);
    d.warnings = std::move(old_warnings), d.user_constrained = old_user_constrained;
    throw;
  }
  d.have_state = false;
  d.history_continues = false;
  try {
    d.factor();
  } catch (...) {
    d.constrained.clear(), d.passengers.clear(), d.user_constrained = 0;
    d.constraints_failed = true;
    throw;
  }
  d.constraints_failed = false;
}

// Anderson acceleration of the local-global fixed point x ↦ G(x) (one local and one
// global step), on the primary nodes' positions: the next iterate is the combination of the last
// `window` G-values whose residuals f = G(x) − x combine to the least-squares smallest
// f (type II, Walker & Ni 2011; Peng et al. 2018 for geometry). The history lives in
// ring buffers of differences ΔF, ΔG with their Gram matrix updated one column at a
// time; sizes are fixed per solve, so iterations allocate nothing.
struct Deformer::Impl::Anderson {
  static constexpr int max_window = 8;
  static constexpr int block = 1024;  // rows per block of the fused passes
  using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, max_window, max_window>;
  using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, max_window, 1>;
  int window = 0, columns = 0, next = 0;  // history size, filled columns, ring position
  bool combined = false;  // the last step() replaced x by a combination (not the plain step)
  // Rejections with no accepted step between them hold the next `hold` steps plain
  // (still recorded in the history): 0 after the first, then 1, then kMaxHold. Where
  // the accelerated steps keep failing (with the volume constraint, every other step
  // was rejected late in the capsule bend) each failure costs a local step; an
  // isolated rejection changes nothing. Longer holds (4, 16) cut the rejections
  // further but slowed plain ARAP's convergence on the 4k capsule 2x.
  static constexpr int kMaxHold = 2;
  int hold = 0, backoff = 0;
  std::vector<Eigen::MatrixX3d> dF, dG;
  Eigen::MatrixX3d f_last, g_last, x_before;
  bool have_last = false;
  Small gram;
  SmallVector rhs, gamma;
  Eigen::LDLT<Small> ldlt;
  // Per block partial dot products (new column with every column, and every column
  // with f), summed in block order so that the result does not depend on threads.
  std::vector<std::array<double, 2 * max_window>> partial;

  void prepare(int window_, Eigen::Index rows) {
    window = std::min(window_, max_window);
    if (static_cast<int>(dF.size()) != window || f_last.rows() != rows) {
      dF.assign(window, Eigen::MatrixX3d::Zero(rows, 3));
      dG.assign(window, Eigen::MatrixX3d::Zero(rows, 3));
      f_last.setZero(rows, 3);
      g_last.setZero(rows, 3);
      x_before.setZero(rows, 3);
      partial.resize(static_cast<size_t>((rows + block - 1) / block));
    }
    gram.setZero(window, window);
    reset();
    hold = backoff = 0;
  }
  void reset() { columns = next = 0, have_last = false, combined = false; }
  void rejected() {
    reset();
    hold = backoff;
    backoff = std::min(backoff > 0 ? 2 * backoff : 1, kMaxHold);
  }
  void accepted() { backoff = 0; }
  // x_before = x, in parallel over the blocks: one thread copied 1.7 MB in 0.13 ms at
  // 70,802 nodes, 2% of an iteration.
  template <class Rows>
  void record_start(const Rows& x) {
    detail::parallel_for_blocks(static_cast<int>(partial.size()), [&](int b0, int b1) {
      const Eigen::Index i0 = Eigen::Index(b0) * block, i1 = std::min<Eigen::Index>(x.rows(), Eigen::Index(b1) * block);
      x_before.middleRows(i0, i1 - i0) = x.middleRows(i0, i1 - i0);
    }, 2, 1);
  }

  // Records g = G(x) for x = x_before and overwrites `x` with the accelerated
  // iterate, in two fused passes over the history (instead of one per vector
  // operation), in parallel over blocks of rows. combined_rows(i0, i1) runs after
  // rows [i0, i1) of the combination are final, on the thread that wrote them.
  template <class Rows, class AfterBlock>
  void step(Rows&& x, const AfterBlock& combined_rows) {
    const Eigen::Index rows = x.rows();
    const int nblocks = static_cast<int>(partial.size());
    const bool add_column = have_last;
    const int c = next;
    if (add_column) {
      next = (next + 1) % window;
      columns = std::min(columns + 1, window);
    }
    const int cols = columns;
    // Pass 1: the new differences, f and g; the dot products of the new column. Per
    // block of rows (in L1), first the elementwise part, then the two dot products of
    // each history column in one vectorized loop (one loop accumulating all of them, in
    // scalar code, was latency-bound).
    detail::parallel_for_blocks(nblocks, [&](int b0, int b1) {
      const double* history[max_window];
      for (int b = b0; b < b1; ++b) {
        std::array<double, 2 * max_window> sums{};
        const Eigen::Index i0 = Eigen::Index(b) * block, len = std::min<Eigen::Index>(rows, i0 + block) - i0;
        for (int d = 0; d < 3; ++d) {
          double* new_df = add_column ? dF[c].col(d).data() + i0 : nullptr;
          double* new_dg = add_column ? dG[c].col(d).data() + i0 : nullptr;
          double* f = f_last.col(d).data() + i0;
          detail::anderson_record(x.col(d).data() + i0, x_before.col(d).data() + i0, f, g_last.col(d).data() + i0,
                                  new_df, new_dg, len);
          for (int k = 0; k < cols; ++k) history[k] = dF[k].col(d).data() + i0;
          detail::anderson_dots(history, cols, new_df, f, len, sums.data(), sums.data() + max_window);
        }
        partial[b] = sums;
      }
    }, 2, 1);
    have_last = true;
    combined = false;
    if (cols == 0) return;  // the plain step
    rhs.setZero(cols);
    if (add_column) gram.row(c).head(cols).setZero();
    for (int b = 0; b < nblocks; ++b)
      for (int k = 0; k < cols; ++k) {
        if (add_column) gram(c, k) += partial[b][k];
        rhs[k] += partial[b][max_window + k];
      }
    for (int k = 0; k < cols; ++k) gram(k, c) = gram(c, k);
    if (hold > 0) return --hold, void();  // held back after a rejection: the plain step
    // A tiny Tikhonov term keeps nearly dependent differences harmless.
    const double scale = gram.topLeftCorner(cols, cols).diagonal().maxCoeff();
    ldlt.compute(gram.topLeftCorner(cols, cols) + Small::Identity(cols, cols) * (1e-10 * scale + 1e-300));
    gamma = ldlt.solve(rhs);
    // Pass 2: x = g − ΔG γ (x holds g), per block of rows.
    detail::parallel_for_blocks(nblocks, [&](int b0, int b1) {
      const double* history[max_window];
      for (int b = b0; b < b1; ++b) {
        const Eigen::Index i0 = Eigen::Index(b) * block, i1 = std::min<Eigen::Index>(rows, i0 + block);
        for (int d = 0; d < 3; ++d) {
          for (int k = 0; k < cols; ++k) history[k] = dG[k].col(d).data() + i0;
          detail::anderson_combine(x.col(d).data() + i0, history, gamma.data(), cols, i1 - i0);
        }
        combined_rows(static_cast<int>(i0), static_cast<int>(i1));
      }
    }, 2, 1);
    combined = true;
  }
};

namespace {
// A hash of the bits of positions (four independent lanes, so that it is not one long
// chain of multiplies): 212,406 doubles at 70,802 vertices in about 0.1 ms.
std::uint64_t positions_fingerprint(const Eigen::MatrixX3d& U) {
  std::uint64_t lane[4] = {0x9e3779b97f4a7c15ull, 0xc2b2ae3d27d4eb4full, 0x165667b19e3779f9ull, 0x27d4eb2f165667c5ull};
  const double* x = U.data();
  for (Eigen::Index i = 0; i < U.size(); ++i) {
    std::uint64_t bits;
    std::memcpy(&bits, &x[i], sizeof bits);
    std::uint64_t& h = lane[i & 3];
    h = (h ^ bits) * 0x100000001b3ull;
    h ^= h >> 29;
  }
  return lane[0] ^ (lane[1] * 3) ^ (lane[2] * 5) ^ (lane[3] * 7);
}
}  // namespace

void Deformer::Impl::forget_state() {
  X = rest;
  have_state = false;
  history_continues = false;
  have_direction = false;
  volume_multiplier = 0;
  mu.setZero();
  if (fans.active()) reset_fan_scales();
}

SolveReport Deformer::solve(const Eigen::MatrixX3d& given_targets, Eigen::MatrixX3d& U, const SolveOptions& so) {
  Impl& d = live();
  const auto start = Clock::now();
  const Impl::Busy busy(d, "solve()");
  // (A negative count ran no iteration, a window above the largest was taken as the
  // largest, a NaN tolerance never stopped: each without a word.)
  if (so.iterations < 0)
    throw InvalidInput("SolveOptions::iterations is " + std::to_string(so.iterations) + ": give 0 or more");
  if (so.anderson_window < 0 || so.anderson_window > Impl::Anderson::max_window)
    throw InvalidInput("SolveOptions::anderson_window is " + std::to_string(so.anderson_window) + ": give 0 (off) to " +
                       std::to_string(Impl::Anderson::max_window));
  if (!(so.tolerance >= 0) || !std::isfinite(so.tolerance))
    throw InvalidInput("SolveOptions::tolerance is " + detail::number_text(so.tolerance) +
                       ": give a finite number >= 0 (0: run every iteration)");
  if (d.constrained.empty())
    throw InvalidInput(d.constraints_failed ? "solve() called after set_constraints() failed: set the constraints again"
                                            : "solve() called before set_constraints()");
  if (given_targets.rows() != d.user_constrained)
    throw InvalidInput("expected " + std::to_string(d.user_constrained) + " target positions, got " +
                       std::to_string(given_targets.rows()));
  for (Eigen::Index k = 0; k < given_targets.rows(); ++k)
    if (!detail::deformable_position(given_targets.row(k)))
      throw InvalidInput("the target of constrained vertex " + std::to_string(d.user_vertex[d.constrained[static_cast<size_t>(k)]]) +
                         " (row " + std::to_string(k) + ") is not finite or beyond ±1e100");
  if (so.warm_start) {
    if (U.rows() != d.n)
      throw InvalidInput("the warm start must have one position per vertex: " + std::to_string(U.rows()) +
                         " rows, the mesh has " + std::to_string(d.n) + " vertices");
    require_deformable_rows(U, "the warm start", "vertex");
  }
  d.local_targets = given_targets.rowwise() - d.origin;
  // The passengers sit at rest during the iterations (they share no edge with the rest).
  if (!d.passengers.empty()) {
    d.all_targets.resize(static_cast<Eigen::Index>(d.constrained.size()), 3);
    d.all_targets.topRows(d.user_constrained) = d.local_targets;
    for (size_t k = static_cast<size_t>(d.user_constrained); k < d.constrained.size(); ++k)
      d.all_targets.row(static_cast<Eigen::Index>(k)) = d.rest.row(d.constrained[k]);
  }
  const Eigen::MatrixX3d& targets = d.passengers.empty() ? d.local_targets : d.all_targets;
  if (d.options.volume != VolumeConstraint::Off) d.follow_volume_frame(targets);
  // The energies of this solve have the soft constraints' term (null again on return).
  struct SoftTargets {
    const Eigen::MatrixX3d*& pointer;
    ~SoftTargets() { pointer = nullptr; }
  } soft_targets{d.soft_targets};
  if (!d.hard()) d.soft_targets = &targets;

  // Terms that are constant during this solve: the constrained columns times the targets.
  const double w2 = d.soft_weight2();
  if (d.have_least_squares) d.set_least_squares_shifts(targets);
  if (d.hard()) {
    d.fixed_F.noalias() = d.M_FC * targets;
    if (d.have_least_squares) d.fixed_P.noalias() = d.M_PC * d.shifted_targets;
  } else {
    d.soft_F.setZero();
    for (size_t k = 0; k < d.constrained.size(); ++k)
      if (const int row = d.slot[d.constrained[k]]; row >= 0) {
        d.soft_F.row(row) = w2 * targets.row(static_cast<Eigen::Index>(k));
        if (d.have_least_squares) d.least_squares_soft_F.row(row) = w2 * d.shifted_targets.row(static_cast<Eigen::Index>(k));
      }
  }
  if (d.have_classical) {  // the classical solve adds them to b(free) as it gathers it
    d.rhs_F.noalias() = d.soft_F - d.fixed_F;
    d.classical.set_constant(d.rhs_F);
  }
  // Hard-constrained vertices, and constrained vertices without edges, sit on their targets.
  auto place_constraints = [&] {
    for (size_t k = 0; k < d.constrained.size(); ++k)
      if (d.slot[d.constrained[k]] < 0) d.X.row(d.constrained[k]) = targets.row(static_cast<Eigen::Index>(k));
    if (d.packed_positions()) d.pack_unsolved_rows();
  };

  SolveReport report;
  const long volume_evaluations_before = d.region_cubics.evaluations();
  report.energy.reserve(static_cast<size_t>(std::max(0, so.iterations)) + 1);  // nothing grows inside the loop
  const bool is_lse = d.options.method == Method::Lse;
  // From here on the state changes: a solve that does not finish (an exception of the
  // progress callback, non-finite positions) leaves none of it for a warm start.
  struct ForgetUnlessFinished {
    Impl& d;
    bool finished = false;
    ~ForgetUnlessFinished() {
      if (!finished) d.forget_state();
    }
  } state_guard{d};
  // A warm start from the very U the last solve returned keeps that solve's positions as
  // they were: U is X + origin rounded, and (X + origin) − origin is not X off the origin
  // (the 5k cactus: a chain of 3 + 7 accelerated iterations ended 0.013 from one solve
  // of 10, its history dropped for the positions' round-off).
  const bool from_returned_positions = so.warm_start && !is_lse && d.have_state && U.rows() == d.n &&
                                       positions_fingerprint(U) == d.returned_fingerprint;
  if (so.warm_start && !is_lse) {
    if (!from_returned_positions) d.take_user_positions(U);
    place_constraints();
    if (!d.have_state) d.fit_skeleton_points_to_surface();
    d.cold_start = false;
  } else {
    // R = I (b = δ = L p): LSE itself, or the initial guess of the ARAP methods.
    d.iteration = 0;
    d.have_direction = false;
    d.volume_multiplier = 0;
    d.cold_start = true;
    d.mu.setZero();  // a solve from the initial guess does not depend on earlier ones
    d.X = d.rest;
    if (d.fans.active()) {  // the fan scales start at 1 and are first set at iteration kFirstFanRefresh
      d.reset_fan_scales();
      d.fans.steps_since_refresh = d.options.fan_refresh - kFirstFanRefresh - 1;
    }
    place_constraints();
    d.set_identity_rotations();
    d.assemble_rhs();
    d.global_step(is_lse || d.options.initial_guess == InitialGuess::Lse ||
                  d.options.global_step == GlobalStep::LeastSquares);
  }

  const auto iterations_start = Clock::now();
  d.phase = {};
  const bool least_squares_form = d.options.global_step == GlobalStep::LeastSquares;
  const int iterations = is_lse ? 0 : std::max(0, so.iterations);
  const bool accelerate = so.anderson_window > 0 && iterations > 0;
  // A warm start that continues the last accelerated solve keeps its history (see
  // Impl::history_continues).
  const bool continue_history = accelerate && so.warm_start && !is_lse && d.history_continues && d.anderson &&
                                d.history_window == so.anderson_window && d.history_targets.rows() == given_targets.rows() &&
                                d.history_targets == given_targets && from_returned_positions;
  d.history_continues = false;
  if (accelerate) {
    if (!d.anderson) d.anderson = std::make_unique<Impl::Anderson>();
    if (!continue_history) d.anderson->prepare(so.anderson_window, d.P);
  }
  report.continued_history = continue_history;
  // The safeguard: an accelerated iterate whose energy is above the last accepted one
  // is replaced by the plain step G(x) it came from (whose energy cannot be higher,
  // the local-global scheme being monotone; with the volume constraint nearly so: its
  // step is the constrained minimum only at the fixed point), and the history starts over.
  // The energy compared is that of the primary nodes' terms: with one-way coupling the
  // skeleton points' terms follow the surface and must not steer it.
  auto primary_energy = [&] { return d.energy_sum(0, d.P); };
  const double round_off_energy = d.round_off_energy;
  auto accept_or_fall_back = [&](double& e, double accepted) {
    // (A rise within round-off of a converged energy does not count.)
    if (!accelerate || !d.anderson->combined) return;
    if (primary_energy() <= accepted + std::max(1e-12 * accepted, round_off_energy)) return d.anderson->accepted();
    d.X.topRows(d.P) = d.anderson->g_last;
    d.solve_dependent();
    d.local_step(&e);
    d.anderson->rejected();
    ++report.rejected_steps;
  };
  // The trend extrapolation (SolveOptions::extrapolate): from x, try x + t (x − x₋₁₀)
  // for each t; keep the lowest energy if below the accepted one, else stay at x.
  const bool extrapolate = accelerate && so.extrapolate && d.options.volume == VolumeConstraint::Off;
  // (Counted per solve, a continued history or not: in the editor's steps of 2
  // iterations it never fires. Counted across the continued solves it cost 4 local steps
  // every 10 iterations there, and the shape settled in 0.96-1.24x the iterations.)
  bool have_trend_anchor = false;
  auto extrapolate_trend = [&](double& e, double& accepted_energy) {
    d.trend_origin = d.X.topRows(d.P);
    d.trend_anchor = d.trend_origin - d.trend_anchor;  // now the step x − x₋₁₀ (the caller sets the next anchor)
    // (A fall within round-off of the energy does not count: a jump resets the history.)
    double best = accepted_energy - std::max(1e-12 * accepted_energy, round_off_energy), best_t = 0, trial_energy = 0;
    for (double t : kTrendSteps) {
      d.X.topRows(d.P) = d.trend_origin + t * d.trend_anchor;
      d.solve_dependent();
      d.local_step(&trial_energy);
      ++report.extrapolation_trials;
      if (primary_energy() < best) best = primary_energy(), best_t = t;
    }
    if (best_t == kTrendSteps.back()) {
      e = trial_energy;  // the last trial is the chosen iterate: its rotations are current
    } else {
      d.X.topRows(d.P) = d.trend_origin + best_t * d.trend_anchor;
      d.solve_dependent();
      d.local_step(&e);  // the rotations and energy of the chosen iterate
      ++report.extrapolation_trials;
    }
    accepted_energy = primary_energy();
    if (best_t > 0) {
      ++report.extrapolations;
      d.anderson->reset();  // its differences belong to the iterates before the jump
    }
  };
  const auto meets_tolerance = [&](double previous, double current) {
    return std::max(previous, current) <= round_off_energy || std::abs(previous - current) <= so.tolerance * previous;
  };
  double accepted = std::numeric_limits<double>::infinity();
  for (int it = 0; it < iterations; ++it) {
    d.iteration = it;
    double e = 0;
    d.local_step(&e);
    accept_or_fall_back(e, accepted);
    accepted = primary_energy();
    // Before the fan scales' refresh: then the local step that puts back the rotations
    // of an untaken trial's iterate runs under the same scales as the one above, and
    // gives them to the bit (after it, an untaken trial left a trace of 2e-8 in the
    // positions: Anderson.AnUntakenTrendTrialLeavesNoTrace).
    if (extrapolate && it > 0 && it % kTrendPeriod == 0) {
      if (have_trend_anchor) extrapolate_trend(e, accepted);
      d.trend_anchor = d.X.topRows(d.P);
      have_trend_anchor = true;
    }
    // The fan scales follow the skeleton's stretch (DeformOptions::poisson_ratio).
    const bool refresh_fans = d.fans.active() && ++d.fans.steps_since_refresh >= d.options.fan_refresh;
    // (Right after a refresh node_energy lacks the change of the vertices' rows: only
    // the sum is current. The next local step sets it again.)
    if (refresh_fans) {
      accepted += d.refresh_fan_scales();
      e = accepted;  // the energy under the new scales (fans are two-way: P = N)
    }
    report.energy.push_back(e);
    if (so.progress) so.progress(it, e);
    // With fan scales, convergence is judged where they are refreshed (the energy
    // change then includes theirs): between refreshes the iteration settles for
    // scales that may still move.
    if (so.tolerance > 0 && it > 0 && (!d.fans.active() || refresh_fans) && meets_tolerance(report.energy[it - 1], e)) {
      report.converged = true;
      break;
    }
    if (accelerate) d.anderson->record_start(d.X.topRows(d.P));
    d.assemble_rhs();
    d.global_step(least_squares_form);
    if (accelerate) {
      // On the primary nodes only: one-way skeleton points follow the surface (so the
      // one-way surface stays plain ARAP's, accelerated or not).
      // With a volume constraint, the combination's surface rows are packed
      // for the re-projection's face pass as they are written.
      detail::Row4* const packed = d.packed_positions();
      d.anderson->step(d.X.topRows(d.P), [&](int lo, int hi) {
        if (packed && lo < d.n) detail::pack_rows(d.X, lo, std::min(hi, d.n), d.frame, packed);
      });
      if (d.anderson->combined) {
        if (d.options.volume != VolumeConstraint::Off) {
          // The combination of volume-holding iterates does not hold the volume
          // exactly: project it back along the current direction(s).
          d.reuse_volume_direction = true;
          d.hold_volume_constraint(least_squares_form, packed != nullptr);
          d.hold_soft_centroids();  // the re-projection's direction moved them
          d.reuse_volume_direction = false;
        }
        d.solve_dependent();
      }
    }
    ++report.iterations;
  }
  if (accelerate && !report.converged && report.iterations > 0 && (d.anderson->combined || so.final_energy)) {
    // The last iterate is unchecked: check it (its energy is the final energy). A plain
    // last step (no history) needs no check, only the final energy if asked for.
    double e = 0;
    d.local_step(&e);
    accept_or_fall_back(e, accepted);
    if (so.final_energy) report.energy.push_back(e);
  }
  const double iteration_seconds = seconds_since(iterations_start);
  if (report.iterations > 0) {
    const double per = 1.0 / report.iterations;
    report.local_seconds_per_iteration = d.phase.local * per;
    report.rhs_seconds_per_iteration = d.phase.rhs * per;
    report.global_seconds_per_iteration = d.phase.global * per;
    report.solve_seconds_per_iteration = d.phase.solve * per;
  }
  if (!is_lse && so.final_energy && !report.converged && !accelerate) report.energy.push_back(d.compute_energy());
  // The final energy is judged as the loop judges each iterate's: a solve capped at the
  // iteration it would have stopped at converged too (it said not, while one more allowed
  // iteration said it did, on the very same shape). With fan scales the loop judges only
  // at their refreshes, which the final energy is not.
  if (so.tolerance > 0 && so.final_energy && !report.converged && report.iterations > 0 && !d.fans.active() &&
      report.energy.size() == static_cast<size_t>(report.iterations) + 1 &&
      meets_tolerance(report.energy[report.energy.size() - 2], report.energy.back()))
    report.converged = true;

  if (!d.X.allFinite()) throw SolverError("the solve produced non-finite positions");  // the guard forgets the state
  if (accelerate && report.iterations > 0) {  // (the passengers' rows are moved below; a warm start puts them back)
    d.history_continues = true;
    d.history_window = so.anderson_window;
    d.history_targets = given_targets;
  }
  d.move_passengers();
  d.give_user_positions(U);
  d.returned_fingerprint = positions_fingerprint(U);
  d.have_state = true;
  state_guard.finished = true;
  for (size_t k = 0; k < static_cast<size_t>(d.user_constrained); ++k)  // in the caller's coordinates
    report.handle_error = std::max(
        report.handle_error, (U.row(d.user_vertex[d.constrained[k]]) - given_targets.row(static_cast<Eigen::Index>(k))).norm());
  report.seconds = seconds_since(start);
  report.volume_evaluations = d.region_cubics.evaluations() - volume_evaluations_before;
  report.seconds_per_iteration = report.iterations > 0 ? iteration_seconds / report.iterations : 0;
  d.skeleton_result = d.X.bottomRows(d.S).rowwise() + d.origin;
  return report;
}

const Eigen::MatrixX3d& Deformer::skeleton_positions() const { return live().skeleton_result; }
const std::vector<std::string>& Deformer::warnings() const { return live().warnings; }

double Deformer::energy(const Eigen::MatrixX3d& U) {
  Impl& d = live();
  const Impl::Busy busy(d, "energy()");
  if (U.rows() != d.n)
    throw InvalidInput("energy(): expected positions of " + std::to_string(d.n) + " vertices, got " +
                       std::to_string(U.rows()));
  require_deformable_rows(U, "energy()", "vertex");
  const Eigen::MatrixX3d saved = d.X;
  const std::vector<Eigen::Matrix3d> saved_R = d.R;
  const std::vector<double> saved_rotated_rest = d.fans.rotated_rest;
  d.take_user_positions(U);
  const double e = d.compute_energy();
  d.X = saved;
  d.R = saved_R;
  d.fans.rotated_rest = saved_rotated_rest;
  return e;
}

const VolumeRegions& Deformer::volume_regions() const { return live().user_regions; }
const DeformOptions& Deformer::options() const { return live().options; }
int Deformer::vertex_count() const { return live().n; }
int Deformer::skeleton_point_count() const { return live().S; }
int Deformer::skeleton_unknown_count() const {
  const Impl& d = live();
  return d.knots.active() ? d.knots.count : d.P - d.n;
}
double Deformer::factorization_seconds() const { return live().factor_seconds; }
int Deformer::solve_parts() const {
  const Impl& d = live();
  if (d.have_classical) return d.classical.parallel_parts();
  return d.have_least_squares ? d.least_squares.parallel_parts() : 0;
}
std::array<long, 3> Deformer::solve_part_entries() const {
  const Impl& d = live();
  if (d.have_classical) return d.classical.part_entries();
  return d.have_least_squares ? d.least_squares.part_entries() : std::array<long, 3>{};
}

int Deformer::least_squares_refinements() const {
  const Impl& d = live();
  return d.have_least_squares ? d.least_squares_refinements : 0;
}

long Deformer::factor_nonzeros() const {
  const Impl& d = live();
  if (d.have_classical) return d.classical.factor_nonzeros();
  return d.have_least_squares ? d.least_squares.factor_nonzeros() : 0;
}
std::string Deformer::solver_backend() { return detail::SparseCholesky::backend(); }

}  // namespace skelarap
