#include <skelarap/deformer.h>
#include <skelarap/errors.h>
#include <skelarap/volume_regions.h>

#include "detail/edge_kernels.h"
#include "detail/large_pages.h"
#include "detail/parallel.h"
#include "detail/region_cubics.h"
#include "detail/rotation.h"
#include "detail/sparse_cholesky.h"
#include "detail/volume_terms.h"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <Eigen/SparseCore>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

namespace skelarap {

namespace {
using Clock = std::chrono::steady_clock;
constexpr int face_block = 4096;  // faces per block of the parallel sums over faces

// Node count from which the local step and the right-hand side run in parallel (TBB).
// Measured on the capsules (2 cores): forking pays from about 1-2k nodes.
constexpr int kParallelNodes = 1024;
// The trend extrapolation of the accelerated iteration (SolveOptions::extrapolate):
// every kTrendPeriod iterations, x + t (x − x₋ₚ) for these t. On the convergence
// models (docs/results.md), {2, 8, 32} every 10 gave the lowest worst ratio of
// iterations to 1e-6 of the converged energy against the plain scheme (0.30, the 16k
// capsule's skeleton-ARAP) among {1, 3, 9, 27} every 10 (0.32) or 20 (0.40) and
// {4, 16} every 10 (0.33).
constexpr int kTrendPeriod = 10;
constexpr std::array<double, 3> kTrendSteps = {2, 8, 32};
// Fan scales (DeformOptions::poisson_ratio): the range a cross section may shrink or
// grow to, and the iteration of a solve from the initial guess that first sets them
// (0: the first, from the initial guess's skeleton points). Volume lost after 3
// iterations on the 4,034-vertex capsule bend: 3.4% first setting them at iteration
// 0, 1.0% at 1, 9.5% at 2, 12.9% at 3 (fixed fans' 12.9%); on the horse 0.59%,
// 2.47%, 1.68%, 0.31% (ARAP 0.39%); after 10 iterations 0 was best or within 0.1% on
// 9 of the 12 models measured (docs/results.md's and the demo's cactus).
constexpr double kMinFanScale = 0.8, kMaxFanScale = 1.25;
constexpr int kFirstFanRefresh = 0;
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

constexpr double kMinConstraintWeight = 1e-6, kMaxConstraintWeight = 1e6;  // see Deformer::Deformer
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

template <class T>
T parse_choice(const std::string& s, std::initializer_list<std::pair<const char*, T>> choices, const char* what) {
  std::string list;
  for (const auto& [name, value] : choices) {
    if (s == name) return value;
    list += std::string(list.empty() ? "" : ", ") + name;
  }
  throw InvalidInput(std::string("unknown ") + what + " \"" + s + "\" (expected one of: " + list + ")");
}
// Per skeleton point p, the axis pairs within reach[p] of it along the skeleton, each
// with the part of its length that lies within reach (Dijkstra over the `allowed`
// pairs' rest lengths): the window its stretch is measured over. A pair whose ends are
// at distances d_u, d_v counts (r − d_u)⁺ + (r − d_v)⁺ of its length ℓ, at most all of
// it: on a chain, the stretch of the skeleton within r of p, whatever the pairs'
// lengths (a long pair bridges the points the joint rule dropped). A point with no
// allowed pair gets its own pairs. CSR: offset (#points + 1), pairs and weights.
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
  o.volume_scale = volume_scale;
  o.volume_refresh = volume_refresh;
  return o;
}

struct Deformer::Impl {
  DeformOptions options;
  int n = 0;  // surface vertices
  int S = 0;  // skeleton points
  int N = 0;  // all nodes: surface vertices, then skeleton points
  int P = 0;  // primary nodes [0, P) go through the factorization; [P, N) are solved
              // row by row afterwards (one-way skeleton points)
  Eigen::MatrixX3d rest;  // N x 3

  // Per-node adjacency (CSR): the edges that enter node i's rotation fit and row.
  std::vector<int> offset;        // N + 1
  std::vector<int> neighbour;     // nnz
  std::vector<double> weight;     // nnz
  Eigen::Matrix3Xd weighted_rest_edge;  // 3 x nnz, w_ij (p_i − p_j)
  Eigen::Matrix3Xd weighted_rest_sum;   // 3 x N, Σ_j w_ij (p_i − p_j): constant in b_i
  std::vector<double> rest_stretch;     // N, Σ_j w_ij |p_i − p_j|²: constant in the energy
  std::vector<double> degree;     // N, Σ_j w_ij
  std::vector<Edge> primary_edges;  // for the component check

  // Poisson's ratio of the cross sections (DeformOptions::poisson_ratio): each fan
  // edge (a spoke: skeleton point — surface vertex) has its weighted rest edge scaled
  // by its point's factor in both directions of the adjacency, and the two rows their
  // constant sums.
  struct FanScaling {
    std::vector<Edge> axis;             // skeleton point pairs along the skeleton
    std::vector<double> axis_rest;      // their rest distances
    struct Spoke {
      int vertex;                // the surface vertex (the point is the CSR row, point_spokes)
      int at_point, at_vertex;   // its adjacency entries: in the point's row, in the vertex's row
      double rest_energy;        // w |e|², its constant term of the energy (in either row)
    };
    std::vector<int> point_spokes;      // per point (CSR offsets into spokes)
    std::vector<Spoke> spokes;
    std::vector<double> spoke_rest;     // 3 per spoke, unscaled: w (p_point − p_vertex)
    std::vector<double> scale, target;  // per point: applied, and wanted (refresh_fan_scales)
    std::vector<int> window_offset, window_pairs;  // per point (CSR): the axis pairs its stretch is measured over
    std::vector<double> window_weight;  // per window entry: the part of the pair's length in the window
    std::vector<double> window_rest;    // per point: its window's rest length
    std::vector<double> pair_length;    // per axis pair, buffer of refresh_fan_scales
    int steps_since_refresh = 0;
    bool active() const { return !spokes.empty(); }
  } fans;
  void set_up_fan_scaling(const SkeletonEdges& skeleton);
  void refresh_fan_scales();  // fans.target from the current skeleton points, then applied
  void apply_fan_scales();  // fans.target into the adjacency's rest edges, sums and row energies

  // Constraint set.
  std::vector<int> constrained;         // as given, then the passengers' vertices
  int user_constrained = 0;             // how many of them were given
  // Components without a constrained vertex (FreeComponents::Follow): constrained at
  // their rest positions inside the solve, then moved by the rigid motion that best
  // fits their drivers (the nearest vertices of constrained parts) from rest to result.
  struct Passenger {
    std::vector<int> vertices, drivers;
  };
  std::vector<Passenger> passengers;
  Eigen::MatrixX3d all_targets;         // the given targets, then the passengers' rest positions
  std::vector<std::string> warnings;    // of set_constraints
  std::vector<int> free_nodes;          // primary nodes solved for
  std::vector<int> slot;                // N: index in free_nodes, or -1
  Eigen::SparseMatrix<double> M_FC;     // classical, hard: |F| x |C|
  Eigen::SparseMatrix<double> B_Ft;     // least squares: |F| x P  (M restricted to free columns, transposed)
  Eigen::SparseMatrix<double> M_PC;     // least squares, hard: P x |C|
  detail::SparseCholesky classical, least_squares;
  bool have_classical = false, have_least_squares = false;
  double factor_seconds = 0;

  // State and buffers (allocated in set_constraints, reused by every iteration).
  Eigen::MatrixX3d X;                  // N x 3 current positions
  bool have_state = false;
  Eigen::MatrixX3d skeleton_result;    // S x 3 skeleton positions after the last solve
  std::vector<Eigen::Matrix3d> R;      // N rotations
  std::vector<double> node_energy;     // N
  Eigen::MatrixX3d b;                  // N x 3 right-hand side per node
  Eigen::MatrixX3d rhs_F, x_F, rhs_P;  // reduced system buffers
  Eigen::MatrixX3d fixed_F, fixed_P;   // constant per solve: constrained columns times targets
  Eigen::MatrixX3d soft_F;             // w² c on the free rows of constrained vertices

  // Volume constraint.
  Eigen::MatrixX3i F;                  // surface triangles
  double target_volume = 0;
  Eigen::MatrixX3d gradient_F, direction_F;  // ∇vol on the free rows, D = A⁻¹ ∇vol
  Eigen::MatrixX3d direction_all;      // N x 3, D on the free nodes, 0 on the others
  Eigen::MatrixX3d gradient_all;       // N x 3, ∇vol on the surface rows, 0 on the skeleton's
  double direction_volume = 0;         // vol(D), the cubic's leading coefficient
  std::vector<detail::Row4> position_rows, direction_rows;  // X and D packed for the cubic's face pass
  std::vector<detail::Row4> direction_gradient_rows;        // ∇vol(D) packed, for the cubic's c2
  std::vector<std::array<double, 1>> direction_partial;     // per block of vertices (pack_direction_terms)
  void pack_direction_terms();
  std::vector<std::array<double, 3>> cubic_partial;  // per block of faces, for the parallel sums
  bool have_direction = false;
  bool reuse_volume_direction = false;  // re-projecting an accelerated iterate: keep D
  bool cold_start = true;              // the current solve started from the initial guess
  int steps_since_refresh = 0;         // global steps since the direction was computed
  int iteration = 0;                   // of the current solve, for the refresh rule

  // Per-bone volume constraint: one multiplier per region, Newton on the small dense
  // system vol_r(x₀ + Σ_k μ_k D_k) = target_r with D_k = A⁻¹ ∇vol_k, whose left sides
  // are cubic polynomials in μ (detail/region_cubics.h).
  VolumeRegions regions;
  Eigen::VectorXd region_target;
  std::vector<Eigen::MatrixX3d> region_direction;  // per region, N x 3 (zero off the free nodes)
  Eigen::MatrixX3d region_gradient;                 // N x 3: ∇vol_r of one region where the directions are taken
  Eigen::MatrixX3d trial;                          // N x 3: x₀ + μ D (global), or where the directions' gradients are taken
  detail::RegionCubics region_cubics;
  Eigen::VectorXd mu, reprojection_mu, mu_trial, residual, residual_trial, delta;  // μ: the global step's
  Eigen::MatrixXd jacobian;
  Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> jacobian_solver;
  // Seconds spent per phase since solve() reset them, for SolveReport.
  struct PhaseSeconds {
    double local = 0, rhs = 0, global = 0, solve = 0;
  } phase;

  detail::EdgeGraph edge_graph() const { return {offset.data(), neighbour.data(), weight.data(), weighted_rest_edge.data()}; }
  double soft_weight2() const { return options.constraint_weight * options.constraint_weight; }
  bool hard() const { return options.constraint_weight <= 0; }

  void build_graph(const Mesh& mesh, const SkeletonEdges* skeleton);
  std::vector<double> fan_weight_scales(const SkeletonEdges& skeleton) const;
  void find_free_components();
  void move_passengers();  // X of the passengers' nodes, from the drivers' X
  void factor();
  std::vector<int> node_order;   // fill-reducing order of (some of) the primary nodes (empty: none)
  bool have_node_order = false;
  bool node_order_is_complete = false;  // node_order has every primary node
  std::vector<int> primary_node_order() const {
    // The pattern of the primary rows' matrix, lower triangle with the diagonal.
    std::vector<int> start(static_cast<size_t>(P) + 1, 0), rows;
    rows.reserve(static_cast<size_t>(offset[P] / 2 + P));
    for (int i = 0; i < P; ++i) {
      rows.push_back(i);
      for (int e = offset[i]; e < offset[i + 1]; ++e) {
        const int j = neighbour[e];
        if (j > i && j < P && rows.back() != j) rows.push_back(j);
      }
      start[i + 1] = static_cast<int>(rows.size());
    }
    return detail::SparseCholesky::fill_reducing_order(P, start.data(), rows.data());
  }
  void local_step(double* energy_out);
  void assemble_rhs();
  void global_step(bool least_squares);
  void hold_volume(bool least_squares, bool positions_packed);
  // D = A⁻¹ G on the free rows (a volume constraint's direction, G a volume gradient);
  // D's other rows stay 0 (factor() zeroes them and nothing else writes them).
  void solve_direction(const Eigen::MatrixX3d& G, Eigen::MatrixX3d& D, bool least_squares);
  void pack_unsolved_rows();
  // Where the solve and Anderson's combination pack the positions for the volume
  // constraint's face pass (nullptr: no constraint).
  detail::Row4* packed_positions() {
    if (options.volume == VolumeConstraint::Global) return position_rows.data();
    if (options.volume == VolumeConstraint::PerBone) return region_cubics.packed_positions();
    return nullptr;
  }
  // Per vertex, the faces' other two corners (j, k) in the face's order, so that
  // ∇vol_i = Σ (y_j × y_k) / 6 (CSR by vertex, built with the graph).
  std::vector<int> corner_offset;
  std::vector<std::array<int, 2>> corner_pairs;
  void volume_gradient(const Eigen::MatrixX3d& Y, Eigen::MatrixX3d& G) const;
  void hold_region_volumes(bool least_squares, bool positions_packed);
  // positions_packed: packed_positions() already holds X's surface rows (written by the
  // solve, or by Anderson's combination), so the cubic(s) need not pack them again.
  void hold_volume_constraint(bool least_squares, bool positions_packed = false) {
    if (options.volume == VolumeConstraint::Global) hold_volume(least_squares, positions_packed);
    if (options.volume == VolumeConstraint::PerBone) hold_region_volumes(least_squares, positions_packed);
  }
  struct Anderson;
  std::unique_ptr<Anderson> anderson;
  Eigen::MatrixX3d trend_anchor, trend_origin;  // the trend extrapolation's x₋₁₀ (then the step) and x (solve())
  // Whether this global step recomputes the volume direction(s): always the first
  // time and in the first 3 iterations from the initial guess (they move the most),
  // then every volume_refresh-th global step, counted across warm-started solves so
  // that an editor's 3-iteration frames do not pay for a refresh at every frame.
  bool refresh_volume_direction() const {
    if (reuse_volume_direction && have_direction) return false;
    return !have_direction || (cold_start && iteration < 3) || options.volume_refresh <= 1 ||
           steps_since_refresh >= options.volume_refresh;
  }
  void count_volume_step(bool refreshed) {
    if (reuse_volume_direction) return;
    steps_since_refresh = refreshed ? 1 : steps_since_refresh + 1;
  }
  void set_up_regions(const Mesh& mesh, const SkeletonEdges& skeleton) {
    regions = bone_volume_regions(mesh, skeleton);
    const int B = regions.count;
    region_target = options.volume_scale * region_volumes(regions, mesh.V, mesh.F);
    region_direction.assign(B, Eigen::MatrixX3d::Zero(N, 3));
    region_gradient.setZero(N, 3);
    trial.setZero(N, 3);
    region_cubics.set_up(regions, F, n, N);  // apexes after the N rows the solve packs
    for (Eigen::VectorXd* v : {&mu, &reprojection_mu, &mu_trial, &residual, &residual_trial, &delta}) v->setZero(B);
    jacobian.setZero(B, B);
    jacobian_solver = Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd>(B, B);
  }
  // position_rows = Y's first n rows packed for the face kernel (detail/volume_terms.h).
  void pack_positions(const Eigen::MatrixX3d& Y) {
    detail::parallel_for_blocks(n, [&](int lo, int hi) { detail::pack_rows(Y, lo, hi, false, position_rows.data()); },
                                kParallelNodes, 1024);
  }
  void solve_dependent();
  void fit_skeleton_points_to_surface();
  void set_identity_rotations() { std::fill(R.begin(), R.end(), Eigen::Matrix3d::Identity()); }
  double compute_energy();
};

// DeformOptions::fan_normalization: c·t/r for every skeleton point (all 1 when off).
std::vector<double> Deformer::Impl::fan_weight_scales(const SkeletonEdges& skeleton) const {
  std::vector<double> scale(S, 1.0);
  const double c = options.fan_normalization;
  if (!(c > 0)) return scale;
  if (!(skeleton.spacing > 0) || !std::isfinite(skeleton.spacing))
    throw InvalidInput("the fan normalization needs the skeleton point spacing (SkeletonEdges::spacing, set by "
                       "correlate_skeleton), got " + std::to_string(skeleton.spacing) +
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
      if (e.point < 0 || e.point >= S || e.vertex < 0 || e.vertex >= n || !(e.weight > 0) || !std::isfinite(e.weight))
        throw InvalidInput("skeleton edge (point " + std::to_string(e.point) + ", vertex " + std::to_string(e.vertex) +
                           ") is out of range or has a non-positive weight");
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
      double sum = 0, stretch = 0;
      Eigen::Vector3d edge_sum = Eigen::Vector3d::Zero();
      for (int k = offset[i]; k < offset[i + 1]; ++k) {
        const Eigen::Vector3d e = (rest.row(i) - rest.row(neighbour[k])).transpose();
        weighted_rest_edge.col(k) = weight[k] * e;
        edge_sum += weight[k] * e;
        stretch += weight[k] * e.squaredNorm();
        sum += weight[k];
      }
      degree[i] = sum;
      weighted_rest_sum.col(i) = edge_sum;
      rest_stretch[i] = stretch;
    }
  }, kParallelNodes, 1024);
  fans = {};
  if (with_skeleton && two_way && options.poisson_ratio > 0) set_up_fan_scaling(*skeleton);
  primary_edges.clear();
  detail::reserve_on_huge_pages(primary_edges, static_cast<size_t>(offset[P] / 2));
  for (int i = 0; i < P; ++i)
    for (int k = offset[i]; k < offset[i + 1]; ++k)
      if (i < neighbour[k]) primary_edges.push_back({i, neighbour[k]});
  R.clear();
  R.reserve(N);
  detail::advise_huge_pages(R.data(), sizeof(Eigen::Matrix3d) * R.capacity());
  R.assign(N, Eigen::Matrix3d::Identity());
  node_energy.assign(N, 0);
  b.setZero(N, 3);
  X = rest;
  skeleton_result = rest.bottomRows(S);
  F = mesh.F;
  cubic_partial.resize(static_cast<size_t>(F.rows() / face_block + 1));
  if (options.volume == VolumeConstraint::Global) {  // the cubic's packed rows and the projected point (hold_volume)
    position_rows.resize(N);  // N: the solve stores every solved row (hold_volume)
    direction_rows.resize(n);
    direction_gradient_rows.resize(n);
    direction_partial.resize(static_cast<size_t>(n / kParallelNodes + 1));
    trial.setZero(N, 3);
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

void Deformer::Impl::find_free_components() {
  passengers.clear();
  warnings.clear();
  const Components comp = connected_components(P, primary_edges);
  std::vector<char> has_constraint(comp.count, 0);
  for (int v : constrained) has_constraint[comp.of_vertex[v]] = 1;
  std::vector<int> size(comp.count, 0), example(comp.count, -1);
  for (int i = 0; i < P; ++i) {
    ++size[comp.of_vertex[i]];
    if (example[comp.of_vertex[i]] < 0) example[comp.of_vertex[i]] = i;
  }
  std::vector<int> passenger_of(comp.count, -1);
  for (int c = 0; c < comp.count; ++c) {
    if (has_constraint[c] || offset[example[c] + 1] == offset[example[c]]) continue;  // isolated nodes are kept as they are
    std::ostringstream s;
    s << "connected component " << c << " of the mesh (" << size[c] << " vertices, including vertex " << example[c]
      << ") has no constrained vertex";
    if (options.free_components == FreeComponents::Error)
      throw InvalidInput(s.str() + ", so its position is undetermined; add an anchor or handle on it (or let it "
                                   "follow the nearest part: free components = follow)");
    s << ": it follows the nearest constrained part rigidly";
    warnings.push_back(s.str());
    passenger_of[c] = static_cast<int>(passengers.size());
    passengers.emplace_back();
  }
  if (passengers.empty()) return;
  for (int i = 0; i < P; ++i)
    if (const int p = passenger_of[comp.of_vertex[i]]; p >= 0) passengers[p].vertices.push_back(i);
  // Drivers: the surface vertices of constrained components nearest to the passenger's
  // rest centroid (enough of them for a well-posed rigid fit). A passenger's nodes may
  // include skeleton points (two-way coupling, a bone inside the free part).
  constexpr std::size_t kDrivers = 32;
  std::vector<int> driven;
  for (int i = 0; i < n; ++i)
    if (has_constraint[comp.of_vertex[i]]) driven.push_back(i);
  for (Passenger& p : passengers) {
    Eigen::RowVector3d centroid = Eigen::RowVector3d::Zero();
    for (int v : p.vertices) centroid += rest.row(v);
    centroid /= static_cast<double>(p.vertices.size());
    p.drivers = driven;
    const std::size_t k = std::min(kDrivers, p.drivers.size());
    std::partial_sort(p.drivers.begin(), p.drivers.begin() + static_cast<std::ptrdiff_t>(k), p.drivers.end(),
                      [&](int a, int b) {
                        const double da = (rest.row(a) - centroid).squaredNorm(), db = (rest.row(b) - centroid).squaredNorm();
                        return da < db || (da == db && a < b);
                      });
    p.drivers.resize(k);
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
  for (int i = 0; i < P; ++i) {
    if (offset[i + 1] == offset[i]) continue;  // no edges: the node keeps its position
    if (hard() && con_slot[i] >= 0) continue;
    slot[i] = static_cast<int>(free_nodes.size());
    free_nodes.push_back(i);
  }
  const int nf = static_cast<int>(free_nodes.size());
  const int nc = static_cast<int>(constrained.size());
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
  if (hard() && nc > 0) {
    std::vector<int> cp(static_cast<size_t>(nc) + 1, 0), ri;
    std::vector<double> vx;
    for (int k = 0; k < nc; ++k) {
      const int v = constrained[k];
      if (v < P)
        for (int e = offset[v]; e < offset[v + 1]; ++e) {
          const int j = neighbour[e];
          if (j >= P || slot[j] < 0) continue;
          if (static_cast<int>(ri.size()) > cp[k] && ri.back() == slot[j]) {
            vx.back() -= weight[e];
          } else {
            ri.push_back(slot[j]);
            vx.push_back(-weight[e]);
          }
        }
      cp[k + 1] = static_cast<int>(ri.size());
    }
    M_FC = Eigen::Map<const Eigen::SparseMatrix<double>>(nf, nc, static_cast<Eigen::Index>(ri.size()), cp.data(), ri.data(), vx.data());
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
    std::vector<int> cp(static_cast<size_t>(nf) + 1, 0), ri;
    std::vector<double> vx;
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
    // The fill-reducing order, the largest part of a factorization at 70k vertices:
    // the first constraint set orders its own free nodes (a smaller graph than all
    // nodes); a later set whose free nodes are all in that order restricts it (as the
    // editor does when it adds handles), and the first set that frees a node outside it
    // orders all primary nodes once, restricted from then on.
    std::vector<int> free_order;
    bool factored = false;
    if (!have_node_order) {
      // Ordered inside the factorization, which overlaps the two (sparse_cholesky.h).
      classical.factor_lower(nf, cp.data(), ri.data(), vx.data());
      factored = true;
      free_order = classical.factor_order();
      node_order.clear();
      for (int c : free_order) node_order.push_back(free_nodes[c]);
      have_node_order = true;
      node_order_is_complete = nf == P;
    } else {
      auto restrict_order = [&] {
        free_order.clear();
        free_order.reserve(static_cast<size_t>(nf));
        for (int v : node_order)
          if (slot[v] >= 0) free_order.push_back(slot[v]);
        return free_order.size() == static_cast<size_t>(nf);
      };
      if (!node_order.empty() && !restrict_order() && !node_order_is_complete) {
        node_order = primary_node_order();
        node_order_is_complete = true;
        if (!node_order.empty()) restrict_order();
      }
    }
    if (!factored)
      classical.factor_lower(nf, cp.data(), ri.data(), vx.data(), free_order.size() == static_cast<size_t>(nf) ? free_order.data() : nullptr);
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
    if (!hard()) {
      std::vector<Eigen::Triplet<double>> ts;
      for (int v : constrained)
        if (slot[v] >= 0) ts.emplace_back(slot[v], slot[v], w2);
      soft.setFromTriplets(ts.begin(), ts.end());
    }
    Eigen::SparseMatrix<double> A_ls = Eigen::SparseMatrix<double>(B_Ft * B_Ft.transpose()) + soft;
    least_squares.factor(A_ls);
    have_least_squares = true;
  }
  rhs_F.setZero(nf, 3);
  x_F.setZero(nf, 3);
  rhs_P.setZero(P, 3);
  fixed_F.setZero(nf, 3);
  fixed_P.setZero(P, 3);
  soft_F.setZero(nf, 3);
  gradient_F.setZero(nf, 3);
  direction_F.setZero(nf, 3);
  direction_all.setZero(N, 3);
  gradient_all.setZero(N, 3);
  for (Eigen::MatrixX3d& D : region_direction) D.setZero();
  have_direction = false;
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
  detail::parallel_for_blocks(N, [&](int lo, int hi) {
    Eigen::Matrix3d S[kBlock];  // zero for a node without edges: the identity
    double stretch[kBlock];
    for (int i0 = lo; i0 < hi; i0 += kBlock) {
      const int count = std::min(kBlock, hi - i0);
      detail::edge_covariances(graph, X.col(0).data(), X.col(1).data(), X.col(2).data(), i0, count, S[0].data(), stretch);
      detail::closest_rotations(S, &R[i0], count);
      if (!energy_out) continue;
      for (int b = 0; b < count; ++b) {
        const int i = i0 + b;
        const double trace_RS = (R[i].transpose().cwiseProduct(S[b])).sum();  // tr(R S) = Σ R_ab S_ba
        node_energy[i] = std::max(0.0, stretch[b] - 2 * trace_RS + rest_stretch[i]);
      }
    }
  }, kParallelNodes, 256);
  if (energy_out) {
    double sum = 0;
    for (double e : node_energy) sum += e;
    *energy_out = sum;
  }
  phase.local += seconds_since(start);
}

void Deformer::Impl::assemble_rhs() {
  const auto start = Clock::now();
  // b_i = Σ_j w/2 (R_i + R_j) e_ij = ½ R_i (Σ_j w e_ij) + ½ Σ_j R_j (w e_ij), the first
  // sum a constant of the rest mesh.
  const detail::EdgeGraph graph = edge_graph();
  detail::parallel_for_blocks(N, [&](int lo, int hi) {
    if (detail::rotated_rhs(graph, weighted_rest_sum.data(), reinterpret_cast<const double*>(R.data()), lo, hi,
                            b.col(0).data(), b.col(1).data(), b.col(2).data()))
      return;  // else Eigen's 3x3 products
    for (int i = lo; i < hi; ++i) {
      Eigen::Vector3d other = Eigen::Vector3d::Zero();
      for (int k = offset[i]; k < offset[i + 1]; ++k) other.noalias() += R[neighbour[k]] * weighted_rest_edge.col(k);
      b.row(i) = (0.5 * (R[i] * weighted_rest_sum.col(i) + other)).transpose();
    }
  }, kParallelNodes, 512);
  phase.rhs += seconds_since(start);
}

void Deformer::Impl::global_step(bool least_squares_form) {
  const auto start = Clock::now();
  const int nf = static_cast<int>(free_nodes.size());
  if (nf > 0) {
    bool positions_packed = false;  // by the solve, for the volume constraint's face pass
    if (least_squares_form) {
      rhs_P.noalias() = b.topRows(P) - fixed_P;
      rhs_F.noalias() = B_Ft * rhs_P;
      rhs_F += soft_F;
      const auto solve_start = Clock::now();
      least_squares.solve(rhs_F, x_F);
      phase.solve += seconds_since(solve_start);
      for (int k = 0; k < nf; ++k) X.row(free_nodes[k]) = x_F.row(k);
    } else {
      // X(free) = A⁻¹ (b(free) − fixed + soft), gathered and scattered by the solve.
      const auto solve_start = Clock::now();
      detail::Row4* packed = packed_positions();
      positions_packed = packed != nullptr;
      classical.solve_mapped(b, X, packed ? packed->v : nullptr);
      phase.solve += seconds_since(solve_start);
    }
    hold_volume_constraint(least_squares_form, positions_packed);
  }
  solve_dependent();
  phase.global += seconds_since(start);
}

namespace {
// Coefficients c0..c3 of vol(X + μ D) as a cubic in μ. Per triangle (a, b, c) with
// directions (α, β, γ), 6·vol is Σ a·(b × c); expanded, the μ² term is Σ_i X_i·∇(6 vol)(D)_i
// and the μ³ term 6·vol(D), both fixed by D (`d_gradient_rows` = ∇vol(D) per vertex,
// `direction_volume` = vol(D), computed when D is: pack_direction_terms): one parallel
// pass over the faces for c0 and c1 (detail/volume_terms.h, on X and D packed as rows)
// that also does the per-vertex dot for c2.
std::array<double, 4> volume_cubic(const std::vector<detail::Row4>& x_rows, const std::vector<detail::Row4>& d_rows,
                                   const std::vector<detail::Row4>& d_gradient_rows, int n, const Eigen::MatrixX3i& F,
                                   double direction_volume, std::vector<std::array<double, 3>>& partial) {
  const int *f0 = F.col(0).data(), *f1 = F.col(1).data(), *f2 = F.col(2).data();
  // Block b of faces also takes the b-th share of the vertices' dot for c2, so that one
  // parallel pass gives all three (a serial dot after it cost a third as much again).
  const int faces = static_cast<int>(F.rows()), blocks = (faces + face_block - 1) / face_block;
  const int vertex_share = blocks > 0 ? (n + blocks - 1) / blocks : n;
  const std::array<double, 3> c = detail::parallel_block_sum<3>(faces, face_block, partial, [&](int lo, int hi) {
    const std::array<double, 2> terms = detail::face_volume_terms(f0, f1, f2, lo, hi, x_rows.data(), d_rows.data());
    const int b = lo / face_block, v0 = std::min(n, b * vertex_share), v1 = std::min(n, v0 + vertex_share);
    return std::array<double, 3>{terms[0], terms[1], detail::row_dot_sum(x_rows.data(), d_gradient_rows.data(), v0, v1)};
  });
  return {c[0] / 6, c[1] / 6, c[2], direction_volume};
}

// The root of c0 + c1 μ + c2 μ² + c3 μ³ = target nearest μ = 0, by Newton from 0
// with step halving (the cubic is monotone near 0 whenever c1 ≠ 0).
double nearest_root(const std::array<double, 4>& c, double target) {
  auto value = [&](double m) { return ((c[3] * m + c[2]) * m + c[1]) * m + c[0] - target; };
  auto slope = [&](double m) { return (3 * c[3] * m + 2 * c[2]) * m + c[1]; };
  double mu = 0;
  for (int it = 0; it < 60; ++it) {
    const double f = value(mu), d = slope(mu);
    if (f == 0 || d == 0) break;
    double step = f / d;
    // Halve the step until |f| decreases, so Newton cannot jump to a far root.
    for (int h = 0; h < 30 && std::abs(value(mu - step)) > std::abs(f); ++h) step *= 0.5;
    mu -= step;
    if (std::abs(step) <= 1e-16 * (1 + std::abs(mu))) break;
  }
  return mu;
}
}  // namespace

namespace {
// 6 ∇vol at vertex i: Σ over its faces (i, j, k), in the face's order, of y_j × y_k.
inline void volume_gradient_row(const int* corner_offset, const std::array<int, 2>* corner_pairs, int i,
                                const double* y0, const double* y1, const double* y2, double g[3]) {
  double a = 0, b = 0, c = 0;
  for (int q = corner_offset[i]; q < corner_offset[i + 1]; ++q) {
    const int j = corner_pairs[q][0], k = corner_pairs[q][1];
    a += y1[j] * y2[k] - y2[j] * y1[k];
    b += y2[j] * y0[k] - y0[j] * y2[k];
    c += y0[j] * y1[k] - y1[j] * y0[k];
  }
  g[0] = a, g[1] = b, g[2] = c;
}
}  // namespace

void Deformer::Impl::volume_gradient(const Eigen::MatrixX3d& Y, Eigen::MatrixX3d& G) const {
  // Gathered per vertex (corner_pairs), so in parallel and without races.
  const double *y0 = Y.col(0).data(), *y1 = Y.col(1).data(), *y2 = Y.col(2).data();
  double *g0 = G.col(0).data(), *g1 = G.col(1).data(), *g2 = G.col(2).data();
  detail::parallel_for_blocks(n, [&](int lo, int hi) {
    for (int i = lo; i < hi; ++i) {
      double g[3];
      volume_gradient_row(corner_offset.data(), corner_pairs.data(), i, y0, y1, y2, g);
      g0[i] = g[0] / 6, g1[i] = g[1] / 6, g2[i] = g[2] / 6;
    }
  }, kParallelNodes, 1024);
}

// For the direction D (direction_all): ∇vol(D) per vertex, as if D were positions, and
// D itself, packed for the cubic (direction_gradient_rows; direction_rows rotated to
// (z, x, y)), and vol(D) = ⅓ Σ D·∇vol(D) (vol is cubic): one parallel pass over the
// vertices, summed in block order.
void Deformer::Impl::pack_direction_terms() {
  const double *d0 = direction_all.col(0).data(), *d1 = direction_all.col(1).data(), *d2 = direction_all.col(2).data();
  const std::array<double, 1> sum = detail::parallel_block_sum<1>(n, kParallelNodes, direction_partial, [&](int lo, int hi) {
    double dot = 0;
    for (int i = lo; i < hi; ++i) {
      double g[3];
      volume_gradient_row(corner_offset.data(), corner_pairs.data(), i, d0, d1, d2, g);
      for (double& c : g) c /= 6;
      direction_gradient_rows[i] = detail::Row4{{g[0], g[1], g[2], 0}};
      direction_rows[i] = detail::Row4{{d2[i], d0[i], d1[i], 0}};
      dot += d0[i] * g[0] + d1[i] * g[1] + d2[i] * g[2];
    }
    return std::array<double, 1>{dot};
  });
  direction_volume = sum[0] / 3;
}

// The surface rows the solve does not write (hard-constrained vertices, vertices
// without edges) into position_rows: they stay put during a solve, and the solve
// stores the others (global_step).
void Deformer::Impl::pack_unsolved_rows() {
  for (int v = 0; v < n; ++v)
    if (slot[v] < 0) detail::pack_rows(X, v, v + 1, false, packed_positions());
}

void Deformer::Impl::solve_direction(const Eigen::MatrixX3d& G, Eigen::MatrixX3d& D, bool least_squares_form) {
  if (least_squares_form) {
    const int nf = static_cast<int>(free_nodes.size());
    for (int k = 0; k < nf; ++k) gradient_F.row(k) = G.row(free_nodes[k]);
    least_squares.solve(gradient_F, direction_F);
    for (int k = 0; k < nf; ++k) D.row(free_nodes[k]) = direction_F.row(k);
  } else {
    classical.solve_mapped(G, D, nullptr, /*add_constant=*/false);
  }
}

void Deformer::Impl::hold_volume(bool least_squares_form, bool positions_packed) {
  const bool refresh = refresh_volume_direction();
  count_volume_step(refresh);
  // D = A⁻¹ ∇vol(at) (skeleton points have no volume gradient), with the cubic's
  // D-only terms: ∇vol(D), and vol(D) = ⅓ Σ D·∇vol(D) (vol is cubic).
  auto compute_direction = [&](const Eigen::MatrixX3d& at) {
    volume_gradient(at, gradient_all);  // rows [0, n); the skeleton rows stay 0
    solve_direction(gradient_all, direction_all, least_squares_form);
    have_direction = true;
    pack_direction_terms();
  };
  // The μ that puts x₀ + μ D at the target volume: the cubic's root nearest 0.
  auto multiplier = [&] {
    if (!positions_packed) {
      pack_positions(X);
      positions_packed = true;
    }
    return nearest_root(volume_cubic(position_rows, direction_rows, direction_gradient_rows, n, F, direction_volume, cubic_partial),
                        target_volume);
  };
  if (refresh) {
    // ∇vol is taken where the result will be: at x₀ projected along the last direction
    // (the first time, at x₀ itself). The iteration's fixed point x* = x₀ + μ A⁻¹ ∇vol(·)
    // is then a KKT point of the constrained energy, A x* − b = μ ∇vol(x*), up to the
    // change of D between refreshes. Taken at x₀ (until session 15), it was not: the
    // plain iteration settled 4e-5 (relative) above the constrained minimum on the
    // 4,034-vertex capsule bend, its energy rose in 599 of 1,500 steps, and Anderson,
    // which found the lower energies, was pulled back up (229 rejected steps; now 33).
    if (have_direction) {
      trial = X + multiplier() * direction_all;
      compute_direction(trial);
    } else {
      compute_direction(X);
    }
  }
  const double mu = multiplier();
  // X += μ D (zero off the free nodes), in parallel; per column as Eigen segments, so
  // that it vectorizes (the element loop over three columns did not: possible aliasing).
  detail::parallel_for_blocks(N, [&, mu](int lo, int hi) {
    for (int c = 0; c < 3; ++c) X.col(c).segment(lo, hi - lo) += mu * direction_all.col(c).segment(lo, hi - lo);
  }, 8 * kParallelNodes, 4096);
}

void Deformer::Impl::hold_region_volumes(bool least_squares_form, bool positions_packed) {
  const int B = regions.count;
  const bool refresh = refresh_volume_direction();
  count_volume_step(refresh);
  // D_k = A⁻¹ ∇vol_k(Y), one solve per region.
  auto compute_directions = [&](const Eigen::MatrixX3d& Y) {
    region_cubics.gradients(Y);
    for (int k = 0; k < B; ++k) {
      region_cubics.gradient(k, region_gradient);
      solve_direction(region_gradient, region_direction[k], least_squares_form);
    }
    region_cubics.set_directions(region_direction);
    have_direction = true;
  };
  // The μ that puts every region at its target: Newton with step halving on the region
  // volumes (detail/region_cubics.h). A global step starts from the previous global
  // step's μ; re-projecting an accelerated iterate, a combination of iterates at their
  // targets, starts from 0 (on the cactus's 9 bones: 22% fewer Newton steps than from
  // the global step's μ). The Jacobian's pseudo-inverse copes with a region whose volume
  // the constraints fix (all its vertices constrained: D_k = 0).
  // The Jacobian is kept while the residual falls at least 100-fold per step (chord
  // steps: a residual alone skips the direct mode's dots with every direction), and
  // taken anew where it does not.
  Eigen::VectorXd& multipliers = reuse_volume_direction ? reprojection_mu : mu;
  if (reuse_volume_direction) multipliers.setZero();
  // Y += Σ μ_k D_k on rows [first, N), in parallel, per column as Eigen segments (as in
  // hold_volume).
  auto add_directions = [&](Eigen::MatrixX3d& Y, int first) {
    detail::parallel_for_blocks(N - first, [&](int lo, int hi) {
      lo += first, hi += first;
      for (int k = 0; k < B; ++k)
        for (int c = 0; c < 3; ++c) Y.col(c).segment(lo, hi - lo) += multipliers[k] * region_direction[k].col(c).segment(lo, hi - lo);
    }, 8 * kParallelNodes, 4096);
  };
  auto solve_multipliers = [&] {
    if (!multipliers.allFinite()) multipliers.setZero();
    region_cubics.set_positions(X, positions_packed);
    positions_packed = true;
    region_cubics.evaluate(multipliers, region_target, residual, &jacobian);
    jacobian_solver.compute(jacobian);
    bool jacobian_at_mu = true;
    // Stop at round-off of a sum over the faces (a few 1e-15 relative).
    const double tolerance = 1e-13 * region_target.cwiseAbs().maxCoeff();
    for (int it = 0; it < 30 && residual.cwiseAbs().maxCoeff() > tolerance; ++it) {
      delta.noalias() = jacobian_solver.solve(residual);
      double step = 1;
      bool improved = false;
      for (int h = 0; h < 30 && !improved; ++h, step *= 0.5) {
        mu_trial = multipliers - step * delta;
        region_cubics.evaluate(mu_trial, region_target, residual_trial, nullptr);
        improved = residual_trial.norm() < residual.norm();
        if (!improved && !jacobian_at_mu) break;  // a stale Jacobian: take it anew first
      }
      if (!improved && jacobian_at_mu) break;
      const bool fast = improved && residual_trial.norm() <= 0.01 * residual.norm();
      if (improved) {
        multipliers.swap(mu_trial);
        residual.swap(residual_trial);
        jacobian_at_mu = false;
      }
      if (!fast && residual.cwiseAbs().maxCoeff() > tolerance) {
        region_cubics.evaluate(multipliers, region_target, residual, &jacobian);
        jacobian_solver.compute(jacobian);
        jacobian_at_mu = true;
      }
    }
  };
  if (refresh) {
    // As in hold_volume: the gradients are taken at x₀ projected with the last
    // directions, so that the fixed point is a KKT point (the first time, at x₀).
    if (have_direction) {
      solve_multipliers();
      trial = X;
      add_directions(trial, 0);
      compute_directions(trial);
    } else {
      compute_directions(X);
    }
  }
  solve_multipliers();
  // In the direct mode the surface is the one whose region volumes Newton found (formed
  // from the single-precision directions); the skeleton points, which no volume sees,
  // move along the double-precision ones.
  if (region_cubics.direct()) region_cubics.combined_positions(multipliers, X);
  add_directions(X, region_cubics.direct() ? n : 0);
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

void Deformer::Impl::set_up_fan_scaling(const SkeletonEdges& skeleton) {
  fans.axis = skeleton.axis_edges;  // checked by build_graph
  for (const Edge& a : fans.axis) fans.axis_rest.push_back((rest.row(n + a[0]) - rest.row(n + a[1])).norm());
  if (fans.axis.empty()) return;  // one point: no length to measure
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
        throw Error("fan scaling: skeleton edge (point " + std::to_string(p) + ", vertex " + std::to_string(j) +
                    ") is not the same in both directions of the adjacency");
      paired[back] = 1;
      fans.spokes.push_back({j, k, back, weighted_rest_edge.col(k).squaredNorm() / weight[k]});
      for (int c = 0; c < 3; ++c) fans.spoke_rest.push_back(weighted_rest_edge(c, k));
    }
    fans.point_spokes.push_back(static_cast<int>(fans.spokes.size()));
  }
  fans.scale.assign(S, 1.0);
  fans.target.assign(S, 1.0);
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
// stretch^−ν, clamped.
void Deformer::Impl::refresh_fan_scales() {
  for (size_t a = 0; a < fans.axis.size(); ++a)
    fans.pair_length[a] = (X.row(n + fans.axis[a][0]) - X.row(n + fans.axis[a][1])).norm();
  for (int s = 0; s < S; ++s) {
    double now = 0;
    for (int w = fans.window_offset[s]; w < fans.window_offset[s + 1]; ++w)
      now += fans.window_weight[w] * fans.pair_length[fans.window_pairs[w]];
    const double stretch = fans.window_rest[s] > 0 ? now / fans.window_rest[s] : 1.0;
    fans.target[s] = stretch > 0 ? std::clamp(std::pow(stretch, -options.poisson_ratio), kMinFanScale, kMaxFanScale)
                                 : kMaxFanScale;
  }
  apply_fan_scales();
  fans.steps_since_refresh = 0;
}

// Moves the spokes from fans.scale to fans.target: their weighted rest edges (both
// directions), the constant sums of their two rows, and the rows' energies at the
// current positions and rotations (so that the safeguard's reference is the accepted
// iterate under the new scales: the plain step from it cannot raise that energy, the
// global step minimizing it for these rotations). Per spoke: with b the point's
// weighted rest edge w (p_point − p_vertex) and u = x_point − x_vertex, the change of
// w|u − f R e|² is (f² − f₀²) w|e|² − 2 (f − f₀) u·(R b) in either row (the vertex's
// row has −u and −b). One pass per point, its own row's changes summed on the way;
// raw arrays, so that the compiler keeps them in registers across the scattered
// writes to the vertex rows.
void Deformer::Impl::apply_fan_scales() {
  const double *x0 = X.col(0).data(), *x1 = X.col(1).data(), *x2 = X.col(2).data();
  const double* rotations = R.front().data();  // 9 per node, column-major
  const double* rest_edges = fans.spoke_rest.data();
  double* edges = weighted_rest_edge.data();
  double* sums = weighted_rest_sum.data();
  double* stretch = rest_stretch.data();
  double* energy = node_energy.data();
  // u·(R b) for the rotation at `r` (column-major 3x3).
  const auto dot_rotated = [](const double* r, const double* b, const double* u) {
    return u[0] * (r[0] * b[0] + r[3] * b[1] + r[6] * b[2]) + u[1] * (r[1] * b[0] + r[4] * b[1] + r[7] * b[2]) +
           u[2] * (r[2] * b[0] + r[5] * b[1] + r[8] * b[2]);
  };
  for (int p = 0; p < S; ++p) {
    const double f0 = fans.scale[p], f = fans.target[p];
    if (f == f0) continue;
    const double df = f - f0, squared_factor = f * f - f0 * f0;
    const int row = n + p;
    const double x_point[3] = {x0[row], x1[row], x2[row]};
    const double* R_point = rotations + 9 * static_cast<size_t>(row);
    double base_sum[3] = {0, 0, 0}, stretch_change = 0, energy_change = 0;
    for (int q = fans.point_spokes[p]; q < fans.point_spokes[p + 1]; ++q) {
      const FanScaling::Spoke& spoke = fans.spokes[q];
      const int v = spoke.vertex;
      const double* b = rest_edges + 3 * static_cast<size_t>(q);
      const double u[3] = {x_point[0] - x0[v], x_point[1] - x1[v], x_point[2] - x2[v]};
      const double squared = squared_factor * spoke.rest_energy;
      double* to_vertex = edges + 3 * static_cast<size_t>(spoke.at_point);
      double* from_vertex = edges + 3 * static_cast<size_t>(spoke.at_vertex);
      double* vertex_sum = sums + 3 * static_cast<size_t>(v);
      for (int c = 0; c < 3; ++c) {
        to_vertex[c] = f * b[c];
        from_vertex[c] = -f * b[c];
        base_sum[c] += b[c];
        vertex_sum[c] -= df * b[c];
      }
      stretch_change += squared;
      energy_change += squared - 2 * df * dot_rotated(R_point, b, u);
      stretch[v] += squared;
      energy[v] += squared - 2 * df * dot_rotated(rotations + 9 * static_cast<size_t>(v), b, u);
    }
    for (int c = 0; c < 3; ++c) sums[3 * static_cast<size_t>(row) + c] += df * base_sum[c];
    stretch[row] += stretch_change;
    energy[row] += energy_change;
  }
  fans.scale = fans.target;
}

double Deformer::Impl::compute_energy() {
  double e = 0;
  local_step(&e);
  return e;
}

Deformer::Deformer(const Mesh& rest, const DeformOptions& options, const SkeletonEdges* skeleton)
    : impl_(std::make_unique<Impl>()) {
  validate_mesh(rest, "rest mesh");
  for (Eigen::Index v = 0; v < rest.V.rows(); ++v)
    if (rest.V.row(v).cwiseAbs().maxCoeff() > kMaxCoordinate)
      throw InvalidInput("rest mesh: vertex " + std::to_string(v) + " has a coordinate beyond ±1e100, too large to deform in double precision");
  if (options.method == Method::SkeletonArap && (!skeleton || skeleton->points.rows() == 0))
    throw InvalidInput("the skeleton-arap method needs a skeleton with at least one skeleton point");
  if (!(options.constraint_weight >= 0) || !std::isfinite(options.constraint_weight))
    throw InvalidInput("the constraint weight must be a finite number >= 0 (0 means hard constraints)");
  // Soft constraints add w² to the diagonal of a matrix whose entries are cotangent
  // weights (scale-free, about 1): beyond 1e±6, w² (1e±12) overflows, vanishes or leaves
  // the factorization without a usable pivot.
  if (options.constraint_weight > 0 && !(options.constraint_weight >= kMinConstraintWeight && options.constraint_weight <= kMaxConstraintWeight)) {
    std::ostringstream s;  // (std::to_string writes 1e308 with 309 digits and 1e-300 as 0.000000)
    s << "the constraint weight " << options.constraint_weight << " is outside [1e-6, 1e6], where the solve stays accurate (0: hard constraints)";
    throw InvalidInput(s.str());
  }
  if (!(options.skeleton_weight > 0) || !std::isfinite(options.skeleton_weight))
    throw InvalidInput("the skeleton weight must be a finite number > 0");
  if (!(options.fan_normalization >= 0) || !std::isfinite(options.fan_normalization))
    throw InvalidInput("the fan normalization must be a finite number >= 0 (0: off)");
  if (!(options.axis_weight >= 0) || !std::isfinite(options.axis_weight))
    throw InvalidInput("the axis weight must be a finite number >= 0 (0: no axis edges)");
  if (!(options.poisson_ratio >= 0 && options.poisson_ratio <= 0.5))
    throw InvalidInput("the Poisson ratio must be a number from 0 (off) to 0.5 (incompressible), got " +
                       std::to_string(options.poisson_ratio));
  if (options.fan_refresh < 1)
    throw InvalidInput("the fan refresh must be at least 1 (global steps between refreshes), got " +
                       std::to_string(options.fan_refresh));
  if (options.volume != VolumeConstraint::Off) {
    if (options.method == Method::Lse) throw InvalidInput("the volume constraint applies to arap and skeleton-arap, not to lse");
    if (!(options.volume_scale > 0) || !std::isfinite(options.volume_scale))
      throw InvalidInput("the volume scale must be a finite number > 0");
    if (options.volume_refresh < 1)
      throw InvalidInput("the volume refresh must be at least 1 (global steps between refreshes), got " +
                         std::to_string(options.volume_refresh));
    require_closed(rest, "the volume constraint");
    if (options.volume == VolumeConstraint::PerBone && options.method != Method::SkeletonArap)
      throw InvalidInput("the per-bone volume constraint needs the skeleton-arap method (its regions come from the skeleton)");
  }
  impl_->options = options;
  impl_->build_graph(rest, skeleton);
  impl_->target_volume = options.volume_scale * signed_volume(rest.V, rest.F);
  if (options.volume == VolumeConstraint::PerBone) impl_->set_up_regions(rest, *skeleton);
  if (options.volume != VolumeConstraint::Off && !(std::abs(impl_->target_volume) > 0))
    throw MeshError("the volume constraint needs a non-zero enclosed volume; this mesh encloses none");
}

Deformer::~Deformer() = default;
Deformer::Deformer(Deformer&&) noexcept = default;
Deformer& Deformer::operator=(Deformer&&) noexcept = default;

void Deformer::set_constraints(const std::vector<int>& vertices) {
  Impl& d = *impl_;
  std::vector<int> sorted = vertices;
  std::sort(sorted.begin(), sorted.end());
  for (size_t k = 0; k < sorted.size(); ++k) {
    if (sorted[k] < 0 || sorted[k] >= d.n)
      throw InvalidInput("constrained vertex " + std::to_string(sorted[k]) + " is out of range [0, " + std::to_string(d.n) + ")");
    if (k > 0 && sorted[k] == sorted[k - 1])
      throw InvalidInput("vertex " + std::to_string(sorted[k]) + " is constrained twice");
  }
  if (vertices.empty()) throw InvalidInput("no constrained vertex: give at least one anchor or handle");
  d.constrained = vertices;
  d.user_constrained = static_cast<int>(vertices.size());
  d.find_free_components();  // may append the passengers' vertices to d.constrained
  d.factor();
  d.have_state = false;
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
    // block of rows (in L1), first the elementwise part, then each dot product as its
    // own vectorized loop (one loop accumulating all of them was latency-bound).
    using Segment = Eigen::Map<const Eigen::VectorXd>;
    detail::parallel_for_blocks(nblocks, [&](int b0, int b1) {
      for (int b = b0; b < b1; ++b) {
        std::array<double, 2 * max_window> sums{};
        const Eigen::Index i0 = Eigen::Index(b) * block, i1 = std::min<Eigen::Index>(rows, i0 + block), len = i1 - i0;
        for (int d = 0; d < 3; ++d) {
          const double* xd = x.col(d).data();
          const double* xb = x_before.col(d).data();
          double *fl = f_last.col(d).data(), *gl = g_last.col(d).data();
          double *dfc = dF[c].col(d).data(), *dgc = dG[c].col(d).data();
          for (Eigen::Index i = i0; i < i1; ++i) {
            const double g = xd[i], f = g - xb[i];
            if (add_column) {
              dfc[i] = f - fl[i];
              dgc[i] = g - gl[i];
            }
            fl[i] = f;
            gl[i] = g;
          }
          const Segment f(fl + i0, len), df(dfc + i0, len);
          for (int k = 0; k < cols; ++k) {
            const Segment dfk(dF[k].col(d).data() + i0, len);
            if (add_column) sums[k] += df.dot(dfk);
            sums[max_window + k] += dfk.dot(f);
          }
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
    // Pass 2: x = g − ΔG γ (x holds g), per block of rows, one vectorized update per column.
    detail::parallel_for_blocks(nblocks, [&](int b0, int b1) {
      for (int b = b0; b < b1; ++b) {
        const Eigen::Index i0 = Eigen::Index(b) * block, i1 = std::min<Eigen::Index>(rows, i0 + block), len = i1 - i0;
        for (int d = 0; d < 3; ++d) {
          Eigen::Map<Eigen::VectorXd> xd(x.col(d).data() + i0, len);
          for (int k = 0; k < cols; ++k) xd -= gamma[k] * Segment(dG[k].col(d).data() + i0, len);
        }
        combined_rows(static_cast<int>(i0), static_cast<int>(i1));
      }
    }, 2, 1);
    combined = true;
  }
};

SolveReport Deformer::solve(const Eigen::MatrixX3d& given_targets, Eigen::MatrixX3d& U, const SolveOptions& so) {
  Impl& d = *impl_;
  const auto start = Clock::now();
  if (d.constrained.empty()) throw InvalidInput("solve() called before set_constraints()");
  if (given_targets.rows() != d.user_constrained)
    throw InvalidInput("expected " + std::to_string(d.user_constrained) + " target positions, got " +
                       std::to_string(given_targets.rows()));
  for (Eigen::Index k = 0; k < given_targets.rows(); ++k)
    if (!given_targets.row(k).allFinite() || given_targets.row(k).cwiseAbs().maxCoeff() > kMaxCoordinate)
      throw InvalidInput("the target of constrained vertex " + std::to_string(d.constrained[static_cast<size_t>(k)]) +
                         " (row " + std::to_string(k) + ") is not finite or beyond ±1e100");
  // The passengers sit at rest during the iterations (they share no edge with the rest).
  if (!d.passengers.empty()) {
    d.all_targets.resize(static_cast<Eigen::Index>(d.constrained.size()), 3);
    d.all_targets.topRows(d.user_constrained) = given_targets;
    for (size_t k = static_cast<size_t>(d.user_constrained); k < d.constrained.size(); ++k)
      d.all_targets.row(static_cast<Eigen::Index>(k)) = d.rest.row(d.constrained[k]);
  }
  const Eigen::MatrixX3d& targets = d.passengers.empty() ? given_targets : d.all_targets;
  if (so.warm_start && (U.rows() != d.n || !U.allFinite()))
    throw InvalidInput("the warm start must have one finite position per vertex");

  // Terms that are constant during this solve: the constrained columns times the targets.
  const double w2 = d.soft_weight2();
  if (d.hard()) {
    d.fixed_F.noalias() = d.M_FC * targets;
    d.fixed_P.noalias() = d.M_PC * targets;
  } else {
    d.soft_F.setZero();
    for (size_t k = 0; k < d.constrained.size(); ++k)
      if (d.slot[d.constrained[k]] >= 0) d.soft_F.row(d.slot[d.constrained[k]]) = w2 * targets.row(static_cast<Eigen::Index>(k));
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
  report.energy.reserve(static_cast<size_t>(std::max(0, so.iterations)) + 1);  // nothing grows inside the loop
  const bool is_lse = d.options.method == Method::Lse;
  if (so.warm_start && !is_lse) {
    d.X.topRows(d.n) = U;
    place_constraints();
    if (!d.have_state) d.fit_skeleton_points_to_surface();
    d.cold_start = false;
  } else {
    // R = I (b = δ = L p): LSE itself, or the initial guess of the ARAP methods.
    d.iteration = 0;
    d.have_direction = false;
    d.cold_start = true;
    d.mu.setZero();  // a solve from the initial guess does not depend on earlier ones
    d.X = d.rest;
    if (d.fans.active()) {  // the fan scales start at 1 and are first set at iteration kFirstFanRefresh
      std::fill(d.fans.target.begin(), d.fans.target.end(), 1.0);
      d.apply_fan_scales();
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
  if (accelerate) {
    if (!d.anderson) d.anderson = std::make_unique<Impl::Anderson>();
    d.anderson->prepare(so.anderson_window, d.P);
  }
  // The safeguard: an accelerated iterate whose energy is above the last accepted one
  // is replaced by the plain step G(x) it came from (whose energy cannot be higher,
  // the local-global scheme being monotone), and the history starts over.
  // The energy compared is that of the primary nodes' terms: with one-way coupling the
  // skeleton points' terms follow the surface and must not steer it.
  auto primary_energy = [&] { return std::accumulate(d.node_energy.begin(), d.node_energy.begin() + d.P, 0.0); };
  auto accept_or_fall_back = [&](double& e, double accepted) {
    // (A rise within round-off of a converged energy does not count.)
    if (!accelerate || !d.anderson->combined) return;
    if (primary_energy() <= accepted * (1 + 1e-12)) return d.anderson->accepted();
    d.X.topRows(d.P) = d.anderson->g_last;
    d.solve_dependent();
    d.local_step(&e);
    d.anderson->rejected();
    ++report.rejected_steps;
  };
  // The trend extrapolation (SolveOptions::extrapolate): from x, try x + t (x − x₋₁₀)
  // for each t; keep the lowest energy if below the accepted one, else stay at x.
  const bool extrapolate = accelerate && so.extrapolate && d.options.volume == VolumeConstraint::Off;
  bool have_trend_anchor = false;
  auto extrapolate_trend = [&](double& e, double& accepted_energy) {
    d.trend_origin = d.X.topRows(d.P);
    d.trend_anchor = d.trend_origin - d.trend_anchor;  // now the step x − x₋₁₀ (the caller sets the next anchor)
    double best = accepted_energy, best_t = 0, trial_energy = 0;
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
  double accepted = std::numeric_limits<double>::infinity();
  for (int it = 0; it < iterations; ++it) {
    d.iteration = it;
    double e = 0;
    d.local_step(&e);
    accept_or_fall_back(e, accepted);
    // The fan scales follow the skeleton's stretch (DeformOptions::poisson_ratio).
    const bool refresh_fans = d.fans.active() && ++d.fans.steps_since_refresh >= d.options.fan_refresh;
    if (refresh_fans) {
      d.refresh_fan_scales();
      e = primary_energy();  // the energy under the new scales
    }
    accepted = primary_energy();
    if (extrapolate && it > 0 && it % kTrendPeriod == 0) {
      if (have_trend_anchor) extrapolate_trend(e, accepted);
      d.trend_anchor = d.X.topRows(d.P);
      have_trend_anchor = true;
    }
    report.energy.push_back(e);
    if (so.progress) so.progress(it, e);
    // With fan scales, convergence is judged where they are refreshed (the energy
    // change then includes theirs): between refreshes the iteration settles for
    // scales that may still move.
    if (so.tolerance > 0 && it > 0 && (!d.fans.active() || refresh_fans)) {
      const double previous = report.energy[it - 1];
      if (previous <= 0 || std::abs(previous - e) <= so.tolerance * previous) {
        report.converged = true;
        break;
      }
    }
    if (accelerate) d.anderson->x_before = d.X.topRows(d.P);
    d.assemble_rhs();
    d.global_step(least_squares_form);
    if (accelerate) {
      // On the primary nodes only: one-way skeleton points follow the surface (so the
      // one-way surface stays plain ARAP's, accelerated or not).
      // With a volume constraint, the combination's surface rows are packed
      // for the re-projection's face pass as they are written.
      detail::Row4* const packed = d.packed_positions();
      d.anderson->step(d.X.topRows(d.P), [&](int lo, int hi) {
        if (packed && lo < d.n) detail::pack_rows(d.X, lo, std::min(hi, d.n), false, packed);
      });
      if (d.anderson->combined) {
        if (d.options.volume != VolumeConstraint::Off) {
          // The combination of volume-holding iterates does not hold the volume
          // exactly: project it back along the current direction(s).
          d.reuse_volume_direction = true;
          d.hold_volume_constraint(least_squares_form, packed != nullptr);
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

  if (!d.X.allFinite()) throw SolverError("the solve produced non-finite positions");
  d.move_passengers();
  U = d.X.topRows(d.n);
  d.have_state = true;
  for (size_t k = 0; k < static_cast<size_t>(d.user_constrained); ++k)
    report.handle_error = std::max(report.handle_error, (U.row(d.constrained[k]) - targets.row(static_cast<Eigen::Index>(k))).norm());
  report.seconds = seconds_since(start);
  report.seconds_per_iteration = report.iterations > 0 ? iteration_seconds / report.iterations : 0;
  d.skeleton_result = d.X.bottomRows(d.S);
  return report;
}

const Eigen::MatrixX3d& Deformer::skeleton_positions() const { return impl_->skeleton_result; }
const std::vector<std::string>& Deformer::warnings() const { return impl_->warnings; }

double Deformer::energy(const Eigen::MatrixX3d& U) {
  Impl& d = *impl_;
  const Eigen::MatrixX3d saved = d.X;
  const std::vector<Eigen::Matrix3d> saved_R = d.R;
  d.X.topRows(d.n) = U;
  const double e = d.compute_energy();
  d.X = saved;
  d.R = saved_R;
  return e;
}

const VolumeRegions& Deformer::volume_regions() const { return impl_->regions; }
const DeformOptions& Deformer::options() const { return impl_->options; }
int Deformer::vertex_count() const { return impl_->n; }
int Deformer::skeleton_point_count() const { return impl_->S; }
double Deformer::factorization_seconds() const { return impl_->factor_seconds; }
long Deformer::factor_nonzeros() const {
  if (impl_->have_classical) return impl_->classical.factor_nonzeros();
  return impl_->have_least_squares ? impl_->least_squares.factor_nonzeros() : 0;
}
std::string Deformer::solver_backend() { return detail::SparseCholesky::backend(); }

}  // namespace skelarap
