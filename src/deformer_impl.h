#pragma once
// The deformer's state (Deformer::Impl), shared by the files that implement it:
// deformer.cpp (graph, factorization, local and global steps, the solve loop and
// Anderson acceleration), deformer_volume.cpp (the volume constraints, global and per
// bone), deformer_fans.cpp (the fan scales of Poisson's ratio), deformer_knots.cpp (the
// axis knots) and deformer_round_off.cpp (the guards of the solves' digits: soft
// constraints' centroids, the least-squares form's shifts and check, the volume frame,
// the singular system's message). Private to the library.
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

#include <atomic>
#include <thread>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <Eigen/SparseCore>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numeric>
#include <sstream>

namespace skelarap {

using Clock = std::chrono::steady_clock;
inline double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
inline constexpr int face_block = 4096;  // faces per block of the parallel sums over faces
// Node count from which the volume passes run in parallel (TBB), and their blocks.
inline constexpr int kParallelNodes = 1024;
// Node count from which the local step and the right-hand side run in parallel, in
// pieces of at least kEdgePassGrain nodes. Measured in session 33 (docs/performance.md):
// the 620-vertex cactus's iteration 0.8x of the serial one's, no gain below ~300 nodes.
inline constexpr int kParallelEdgePassNodes = 320;
inline constexpr int kEdgePassGrain = 256;

// The edge passes' parallel loop over nodes [0, N), the skeleton points [n, N) first:
// their rows are the costly ones (a fan's vertices lie all around its tube, far apart
// in memory), and at the end of the range, in one piece, they kept one thread busy
// while the other waited. body(lo, hi) gets ranges of one kind of node.
template <class Body>
void for_edge_pass_nodes(int n, int N, const Body& body) {
  const int points = N - n;  // index v of the loop: the point n + v below `points`, else the vertex v − points
  detail::parallel_for_blocks(N, [&](int lo, int hi) {
    if (lo < points) body(n + lo, n + std::min(hi, points));
    if (hi > points) body(std::max(lo, points) - points, hi - points);
  }, kParallelEdgePassNodes, kEdgePassGrain);
}

struct Deformer::Impl {
  DeformOptions options;
  // Set while solve(), set_constraints() or energy() runs (Busy below): a call back into
  // the Deformer from solve's progress callback would change the state under the solve,
  // and one from another thread would race with the call under way; both get an error
  // instead, as does a move of the Deformer then (which freed the state under the solve).
  std::atomic<bool> busy{false};
  std::atomic<std::thread::id> busy_thread{};
  class Busy {
   public:
    Busy(Impl& d, const char* call) : d_(d) {
      if (d.busy.exchange(true, std::memory_order_acquire)) {
        if (d.busy_thread.load(std::memory_order_relaxed) == std::this_thread::get_id())
          throw InvalidInput(std::string(call) +
                             " called from inside this Deformer's solve() (from its progress callback): call it after "
                             "solve() returns");
        throw InvalidInput(std::string(call) +
                           " called while another thread is in a call of this Deformer: one Deformer is for one thread "
                           "at a time (give each thread its own)");
      }
      d.busy_thread.store(std::this_thread::get_id(), std::memory_order_relaxed);
    }
    ~Busy() {
      d_.busy_thread.store(std::thread::id(), std::memory_order_relaxed);
      d_.busy.store(false, std::memory_order_release);
    }
    Busy(const Busy&) = delete;
    Busy& operator=(const Busy&) = delete;

   private:
    Impl& d_;
  };
  int n = 0;  // surface vertices
  int S = 0;  // skeleton points
  int N = 0;  // all nodes: surface vertices, then skeleton points
  int P = 0;  // primary nodes [0, P) go through the factorization; [P, N) are solved
              // row by row afterwards (one-way skeleton points)
  Eigen::MatrixX3d rest;  // N x 3
  // The surface vertices are numbered internally in detail::locality_order (memory
  // locality of the edge passes); the API speaks the caller's numbering. Node i < n is
  // the caller's vertex user_vertex[i]; the caller's vertex v is node internal_vertex[v].
  std::vector<int> user_vertex, internal_vertex;
  std::vector<int> user_face;  // face f of F is the caller's face user_face[f]
  // Rows of a caller's #V x 3 matrix to internal rows (X.topRows(n) = U in our order,
  // minus the origin) and back.
  void take_user_positions(const Eigen::MatrixX3d& U) {
    detail::parallel_for_blocks(n, [&](int lo, int hi) {
      for (int i = lo; i < hi; ++i) X.row(i) = U.row(user_vertex[i]) - origin;
    }, kParallelNodes, 4096);
  }
  void give_user_positions(Eigen::MatrixX3d& U) const {
    U.resize(n, 3);
    detail::parallel_for_blocks(n, [&](int lo, int hi) {
      for (int i = lo; i < hi; ++i) U.row(user_vertex[i]) = X.row(i) + origin;
    }, kParallelNodes, 4096);
  }

  // Per-node adjacency (CSR): the edges that enter node i's rotation fit and row.
  std::vector<int> offset;        // N + 1
  std::vector<int> neighbour;     // nnz
  std::vector<double> weight;     // nnz
  Eigen::Matrix3Xd weighted_rest_edge;  // 3 x nnz, w_ij (p_i − p_j)
  Eigen::Matrix3Xd weighted_rest_sum;   // 3 x N, Σ_j w_ij (p_i − p_j): constant in b_i
  std::vector<double> rest_stretch;     // N, Σ_j w_ij |p_i − p_j|²: constant in the energy
  double round_off_energy = 0;          // energies below it are round-off (build_graph)
  std::vector<double> degree;     // N, Σ_j w_ij
  Components primary_components;  // of the primary nodes' graph, for the component check (build_graph)

  // The spokes (fan edges: skeleton point — surface vertex) of a two-way skeleton, and
  // Poisson's ratio of the cross sections (DeformOptions::poisson_ratio): each spoke
  // has its weighted rest edge scaled by its point's factor in both directions of the
  // adjacency, and the two rows their constant sums.
  struct FanScaling {
    std::vector<Edge> axis;             // skeleton point pairs along the skeleton
    std::vector<double> axis_rest;      // their rest distances
    struct Spoke {
      int vertex, point;         // the surface vertex, the skeleton point (also its CSR row, point_spokes)
      int at_point, at_vertex;   // its adjacency entries: in the point's row, in the vertex's row
      double rest_energy;        // w |e|², its constant term of the energy (in either row)
    };
    std::vector<int> point_spokes;      // per point (CSR offsets into spokes)
    std::vector<Spoke> spokes;
    std::vector<double> spoke_rest;     // 3 per spoke, unscaled: w (p_point − p_vertex)
    std::vector<double> point_rest_sum;     // 3 per point: the sum of its spokes' spoke_rest
    std::vector<double> point_rest_energy;  // per point: the sum of its spokes' rest_energy
    // Per point: the scale its own row holds, the one its spokes' vertex rows hold (they
    // catch up in the next edge pass: catch_up_fan_vertices), and the one wanted
    // (refresh_fan_scales).
    std::vector<double> scale, vertex_scale, target;
    bool vertices_behind = false;       // some vertex_scale differs from scale
    // The spokes again by surface vertex, for the passes in vertex order (a vertex's
    // spokes by point, the order the refresh once applied them in): each spoke's vertex
    // (ascending), point, entry in the vertex's row, spoke_rest (3) and rest_energy.
    // Flat arrays, one loop over spokes: read through the spoke numbers the scattered
    // loads, and a loop per vertex its mispredicted exits, cost 2-3x the work on one core.
    std::vector<int> by_vertex_vertex, by_vertex_point, by_vertex_entry;
    std::vector<int> vertex_first_spoke;  // n + 1 CSR offsets of the above by vertex (a range in O(1))
    std::vector<double> by_vertex_rest, by_vertex_rest_energy;
    // u·(R b) of the last local step, u = x_point − x_vertex and b the spoke's
    // spoke_rest: per spoke (in vertex order) with the vertex's rotation, per point
    // summed over its spokes with the point's. The refresh's change of the energy comes
    // from them, without reading the rotations and positions again.
    std::vector<double> vertex_dot, point_dot;
    // The points' rows of the right-hand side read R_v b of their spokes (b the
    // unscaled rest edge), not R_v: a fan's vertices lie all around its tube, two
    // cache lines of R each, often last written by the other core. The local step's
    // block of a fan vertex forms R_v b where R_v is in cache (fan_rotations_of_block),
    // and the points' rows read them in order (point_rhs_rows).
    std::vector<int> spoke_by_vertex;   // per spoke (point order): its place in vertex order
    std::vector<double> rotated_rest;   // 3 per spoke (vertex order): R_v b, R_v of the last local step
    bool has_spokes() const { return !spokes.empty(); }
    std::vector<int> window_offset, window_pairs;  // per point (CSR): the axis pairs its stretch is measured over
    std::vector<double> window_weight;  // per window entry: the part of the pair's length in the window
    std::vector<double> window_rest;    // per point: its window's rest length
    std::vector<double> pair_length;    // per axis pair, buffer of refresh_fan_scales
    int steps_since_refresh = 0;
    bool scaling = false;  // Poisson's ratio is on (set_up_fan_scaling)
    bool active() const { return scaling; }
  } fans;
  void set_up_spokes();  // the spoke tables (two-way skeletons)
  void set_up_fan_scaling(const SkeletonEdges& skeleton);
  // fans.target from the current skeleton points, applied to the points' rows (the
  // vertices' rows follow in the next edge pass); returns the energy's change.
  double refresh_fan_scales();
  void catch_up_fan_vertices(int lo, int hi);  // fan vertices in [lo, hi) to fans.scale (inside an edge pass)
  std::pair<size_t, size_t> fan_spokes_of(int lo, int hi) const;  // spokes (vertex order) of vertices [lo, hi)
  // The first spoke (vertex order) past `first` whose vertex is `end` or more: the
  // local step walks its blocks' spokes with this cursor. (A lookup of
  // vertex_first_spoke per block of 64 nodes missed the cache: 3% of the perf samples
  // of the skeleton's local step at 70,802 vertices.)
  size_t spokes_before(size_t first, int end) const;
  void finish_fan_catch_up();  // after an edge pass that caught all up
  // After the rotations of nodes [lo, hi): R_v b of their fan vertices' spokes
  // (fans.rotated_rest), and with Poisson's ratio their spokes' u·(R b) (vertex_dot, point_dot).
  void fan_rotations_of_block(int lo, int hi, size_t first_spoke, size_t last_spoke);
  void point_rhs_rows(int first, int last);  // b of points [first, last), from fans.rotated_rest
  void reset_fan_scales();  // all scales 1, the rows' constants exactly as set up
  void set_rest_constants(int row);  // the row's weighted rest edges, their sum and stretch, from rest and weights

  // Axis knots (DeformOptions::knot_spacing): the global step's unknowns for the
  // skeleton points. Knot c is solved in row n + c of b and X (its own point's row
  // is overwritten for the solve: reduce_to_knots, then expand_knots writes every
  // point's row back from the knots). Point s = Σ share · knot over its entries.
  struct AxisKnots {
    int count = 0;
    std::vector<int> offset;     // S + 1 (CSR per point)
    std::vector<int> knot;       // 1 or 2 per point
    std::vector<double> share;   // their weights (sum 1)
    Eigen::MatrixX3d rows;       // count x 3, buffer
    bool active() const { return count > 0; }
  } knots;
  void set_up_knots(const SkeletonEdges& skeleton);
  void reduce_to_knots(Eigen::MatrixX3d& B);  // B's knot rows = Σ share · B's point rows
  void expand_knots(Eigen::MatrixX3d& Y);     // Y's point rows from its knot rows
  void factor_with_knots(int nf, const std::vector<int>& con_slot, std::vector<int>& cp, std::vector<int>& ri,
                         std::vector<double>& vx);
  std::vector<int> knot_node_order() const;
  template <class Unknown, class KnotUnknown>  // (deformer_knots.cpp)
  void knot_matrix_entries(Unknown unknown, KnotUnknown knot_unknown, const std::vector<int>& con_slot, double w2,
                           std::vector<Eigen::Triplet<double>>& entries,
                           std::vector<Eigen::Triplet<double>>* constrained_entries) const;

  // Constraint set.
  std::vector<int> constrained;         // as given, then the passengers' vertices
  int user_constrained = 0;             // how many of them were given
  // Components without a constrained vertex (FreeComponents::Follow): constrained at
  // their rest positions inside the solve, then moved by the rigid motion that best
  // fits their drivers (the nearest vertices of constrained parts) from rest to result.
  struct Passenger {
    std::vector<int> vertices, drivers;
    std::vector<int> dependent;  // one-way skeleton points whose fans are in the part
  };
  std::vector<Passenger> passengers;
  bool constraints_failed = false;      // the last set_constraints() threw: no set until the next one
  Eigen::MatrixX3d all_targets;         // the given targets, then the passengers' rest positions
  std::vector<std::string> warnings;    // of the mesh (mesh_warnings), then of set_constraints
  std::vector<std::string> mesh_warnings;  // of the construction: stiff edges, unwelded seams
  std::vector<int> free_nodes;          // rows solved for: free primary nodes (with knots: the
                                        // free surface vertices, then knot k in row n + k)
  std::vector<int> slot;                // N: index in free_nodes, or -1 (with knots, row n + k: knot k's)
  Eigen::SparseMatrix<double> M_FC;     // classical, hard: |F| x |C|
  Eigen::SparseMatrix<double> B_Ft;     // least squares: |F| x P  (M restricted to free columns, transposed)
  Eigen::SparseMatrix<double> M_PC;     // least squares, hard: P x |C|
  detail::SparseCholesky classical, least_squares;
  bool have_classical = false, have_least_squares = false;
  double factor_seconds = 0;

  // Every position inside (rest, X, targets, skeleton points) is taken relative to
  // `origin`, a point of the rest mesh's bounding box rounded to a multiple of a power
  // of two at least its extent: the subtraction is then exact, and the solve is the same
  // wherever the mesh is (in absolute coordinates the capsule bend 1e7 from the origin
  // came out up to 1e-6 off, cond(A) ε |x|). Zero for a mesh about the origin.
  Eigen::RowVector3d origin = Eigen::RowVector3d::Zero();
  Eigen::MatrixX3d local_targets;      // the given targets minus origin

  // State and buffers (allocated in set_constraints, reused by every iteration).
  Eigen::MatrixX3d X;                  // N x 3 current positions (minus origin)
  bool have_state = false;
  // Anderson's history carries over to a warm-started solve that continues the last
  // accelerated one: the same targets and window, from the U it returned (then X is kept
  // as it was, not taken back from U with round-off), so that n and then m iterations are
  // the n + m of one solve. The
  // editor iterates step by step toward targets that have stopped moving; a history
  // restarted at every step converged more slowly. A stale history could only cost
  // rejected steps (the safeguard), never a wrong result.
  bool history_continues = false;
  int history_window = 0;
  Eigen::MatrixX3d history_targets;
  // Of the U the last solve returned (positions_fingerprint): a warm start from it keeps X.
  std::uint64_t returned_fingerprint = 0;
  // Drops the state a warm start continues from (X, the fan scales, the volume direction
  // and multipliers): the next warm start starts from its U as after set_constraints, and
  // a cold start is as it always is. After a solve that failed or was stopped part-way.
  void forget_state();
  Eigen::MatrixX3d skeleton_result;    // S x 3 skeleton positions after the last solve
  std::vector<Eigen::Matrix3d> R;      // N rotations
  std::vector<double> node_energy;     // N
  // Σ node_energy[first, last), vectorized (Eigen's several accumulators): a plain loop
  // is one chain of dependent additions, 7 µs at 4,034 nodes, twice per iteration.
  double energy_sum(int first, int last) const {
    return Eigen::Map<const Eigen::ArrayXd>(node_energy.data() + first, last - first).sum();
  }
  Eigen::MatrixX3d b;                  // N x 3 right-hand side per node
  Eigen::MatrixX3d rhs_F, x_F, rhs_P;  // reduced system buffers
  Eigen::MatrixX3d fixed_F, fixed_P;   // constant per solve: constrained columns times targets
  // The least-squares form solves for the positions less a shift per connected part,
  // the mean of its targets (fixed_P is of the targets less theirs): its error grows with
  // the coordinates' size, and moved 1e4 sizes away soft LSE came out 1.5e-8 of the
  // size off, 2e-12 so. Per part, since a part that follows another has its targets at
  // rest, and the whole's mean would be far from both.
  Eigen::MatrixX3d least_squares_shift;  // per component of primary_components
  Eigen::MatrixX3d shifted_targets;      // the targets less their part's shift
  Eigen::MatrixX3d least_squares_soft_F;  // soft_F of shifted_targets (0 with hard constraints)
  Eigen::VectorXi least_squares_shift_count;
  void set_least_squares_shifts(const Eigen::MatrixX3d& targets);
  auto shift_of_node(int i) const { return least_squares_shift.row(primary_components.of_vertex[static_cast<size_t>(i)]); }
  Eigen::MatrixX3d soft_F;             // w² c on the free rows of constrained vertices
  // The targets of the solve in progress with soft constraints (null otherwise, and in
  // energy()): the energy then has the constraint term the global step minimizes with
  // it, 2w² Σ_c |x_c − c|² over the constrained nodes with edges (the classical step
  // L x = b + w² c is its stationary point; E's gradient is 4 (L x − b)). Without it the
  // energy rose under the plain scheme as the handles pulled, and Anderson's safeguard
  // rejected a quarter of its steps.
  const Eigen::MatrixX3d* soft_targets = nullptr;
  // Soft constraints' translations (hold_soft_centroids): per primary node, the group
  // (a connected component with constrained nodes in the solve) it moves with, or -1;
  // per constrained vertex its group, or -1; each group's count of those and its shift.
  std::vector<int> soft_group_of_node, soft_group_of_constraint;
  std::vector<int> soft_group_count;
  Eigen::MatrixX3d soft_group_shift;
  double soft_shift_floor = 0;  // shifts up to this (1e-13 of the rest shape's size) are skipped
  void set_up_soft_centroids();
  bool hold_soft_centroids();  // X's groups onto the soft targets; whether X moved
  /// Moves each soft group of Y (positions on `targets`, or a direction whose targets are
  /// 0 when it is null) so that its constrained nodes' centroid is on their targets'; a
  /// shift of at most `floor` is skipped. Whether Y moved.
  bool centre_soft_groups(Eigen::MatrixX3d& Y, const Eigen::MatrixX3d* targets, double floor);
  /// Solves the least-squares system for the rest shape, whose answer is known, with as
  /// many refinement steps (refine_least_squares) as bring it back to round-off, at most
  /// kMaxLeastSquaresRefinements; sets least_squares_refinements to that count, and warns
  /// when it still comes back visibly off (the normal equations square the weights' spread).
  /// target_P: the rest's B x target (M p − M_PC c); soft_rhs_F: the soft term w² c.
  void check_least_squares_accuracy(const Eigen::MatrixX3d& target_P, const Eigen::MatrixX3d& soft_rhs_F);
  /// One step of iterative refinement of x_F, the least-squares solution of B x ≈ target_P
  /// (plus the soft rows): x += A⁻¹ (Bᵀ (target_P − B x) + soft_rhs_F − w² x_soft), the
  /// residual taken with B, not with A = BᵀB, whose entries' round-off is what squares
  /// the spread of the weights. Each step shrinks the error by about the factor that A's
  /// factorization misses by (3e-3 with a skeleton weight of 1e5, 0.27 at 1e6). (The
  /// residual of the normal equations, rhs − Bᵀ (B x), cancels as A's entries do: tried,
  /// it stalled at 1.2e-3 of the size after 3 steps at 1e6, where this reaches 8e-6.)
  void refine_least_squares(const Eigen::MatrixX3d& target_P, const Eigen::MatrixX3d& soft_rhs_F, Eigen::MatrixX3d& x);
  int least_squares_refinements = 0;  // per least-squares solve (check_least_squares_accuracy)
  std::vector<int> soft_free_slots;   // free rows of the soft-constrained vertices (w² on A's diagonal)
  Eigen::MatrixX3d refine_residual_P, refine_residual_F, refine_step_F;  // refine_least_squares' buffers
  /// The smallest and largest weight of the graph (the soft constraints' w² counted).
  std::pair<double, double> weight_spread(bool* soft_lowest = nullptr) const;

  // Volume constraint. Its sums take the positions in the rest mesh's volume frame (near
  // the mesh, in units of its size: mesh.h), fixed for the deformer so that every cubic
  // is of the same polynomial: the volumes, gradients and directions below are the
  // frame's, μ too, and a step μ D moves X by μ D / frame.scale.
  VolumeFrame frame;
  Eigen::RowVector3d rest_frame_origin = Eigen::RowVector3d::Zero();  // frame's origin at set-up
  void follow_volume_frame(const Eigen::MatrixX3d& targets);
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
  // Between the direction's refreshes the global step solves x₀ = A⁻¹ (b + μ′ ∇vol(X))
  // with μ′ the last global step's multiplier and ∇vol at the current iterate, then
  // corrects along the kept D: the stale D then moves x only by the small correction,
  // and every step's fixed point is the KKT point (add_lagged_volume_term). Per bone the
  // same with Σ_k μ′_k ∇vol_k(X) and the kept D_k.
  double volume_multiplier = 0;        // μ of the last global step (frame units), 0 before any
  double lagged_multiplier = 0;        // μ′ in this global step's right-hand side (0: none)
  bool volume_term_lagged = false;     // this global step's right-hand side has the lagged term
  Eigen::VectorXd lagged_mu, lagged_weights;  // per bone: the μ′_k of that term, and μ′_k / frame.scale
  Eigen::MatrixX3d lagged_gradient;    // N x 3, μ′ ∇vol(X) (per bone Σ μ′_k ∇vol_k(X)) on the surface rows, 0 on the others
  std::vector<detail::Row4> lagged_rows, lagged_gradient_rows;  // X packed in the frame, and ∇vol there
  bool reuse_volume_direction = false;  // re-projecting an accelerated iterate: keep D
  bool cold_start = true;              // the current solve started from the initial guess
  int steps_since_refresh = 0;         // global steps since the direction was computed
  int iteration = 0;                   // of the current solve, for the refresh rule

  // Per-bone volume constraint: one multiplier per region, Newton on the small dense
  // system vol_r(x₀ + Σ_k μ_k D_k) = target_r with D_k = A⁻¹ ∇vol_k, whose left sides
  // are cubic polynomials in μ (detail/region_cubics.h).
  VolumeRegions regions;
  VolumeRegions user_regions;          // the same in the caller's coordinates (volume_regions())
  Eigen::VectorXd region_target;
  std::vector<Eigen::MatrixX3d> region_direction;  // per region, N x 3 (zero off the free nodes)
  Eigen::MatrixX3d region_gradient;                 // N x 3: ∇vol_r of one region where the directions are taken
  Eigen::MatrixX3d trial;                          // N x 3: where the directions' gradients are taken
  detail::RegionCubics region_cubics;
  Eigen::VectorXd mu, reprojection_mu, mu_trial, residual, residual_trial, residual_change, delta;  // μ: the global step's
  Eigen::MatrixXd jacobian;
  Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> jacobian_solver;
  bool jacobian_for_directions = false;  // jacobian_solver holds a Jacobian for the current directions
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
  // mesh_warnings of the surface given to build_graph (in our numbering) and its weights.
  void warn_of_the_surface(const Mesh& mesh, const std::vector<WeightedEdge>& edges);
  void warn_of_a_stiff_skeleton();  // into mesh_warnings
  void factor();
  /// The message of a factorization that failed once every part was held: round-off.
  std::string singular_system_message(bool least_squares) const;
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
  // With volume_lag between refreshes: (μ′ / scale) ∇vol(X) (per bone Σ_k (μ′_k / scale)
  // ∇vol_k(X)), on the surface rows of the classical form's b. Sets volume_term_lagged.
  void add_lagged_volume_term(Eigen::MatrixX3d& rhs);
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
  Eigen::MatrixX3d framed_positions;  // n x 3, volume_gradient's positions in the frame
  void volume_gradient(double step, Eigen::MatrixX3d& G);  // ∇vol in the frame at X + step D (D: direction_all)
  void hold_region_volumes(bool least_squares, bool positions_packed);
  // positions_packed: packed_positions() already holds X's surface rows (written by the
  // solve, or by Anderson's combination), so the cubic(s) need not pack them again.
  void hold_volume_constraint(bool least_squares, bool positions_packed = false) {
    if (free_nodes.empty()) return;  // nothing can move (every vertex constrained): no direction to solve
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
  // The regions of the caller's mesh (numbering and all, shifted by the origin), and
  // the internal ones the same with our vertex numbers.
  void set_up_regions(const Mesh& user_mesh, const SkeletonEdges& user_skeleton) {
    regions = bone_volume_regions(user_mesh, user_skeleton);  // (regions.frame: the rest mesh's box-centred one, as `frame`)
    region_target = options.volume_scale * region_volumes(regions, user_mesh.V, user_mesh.F, frame);
    user_regions = regions;
    user_regions.frame.origin += origin;
    for (int& v : regions.loop_vertex) v = internal_vertex[v];
    for (VolumeRegions::FanEdge& e : regions.fan_edges) e.u = internal_vertex[e.u], e.v = internal_vertex[e.v];
    for (size_t f = 0; f < user_face.size(); ++f) regions.face_region[f] = user_regions.face_region[user_face[f]];
    const int B = regions.count;
    region_direction.assign(B, Eigen::MatrixX3d::Zero(N, 3));
    region_gradient.setZero(N, 3);
    trial.setZero(N, 3);
    region_cubics.set_up(regions, F, n, N, frame);  // apexes after the N rows the solve packs
    for (Eigen::VectorXd* v : {&mu, &reprojection_mu, &mu_trial, &residual, &residual_trial, &residual_change, &delta, &lagged_mu,
                               &lagged_weights})
      v->setZero(B);
    jacobian.setZero(B, B);
    jacobian_solver = Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd>(B, B);
    jacobian_for_directions = false;
  }
  // position_rows = Y's first n rows packed for the face kernel (detail/volume_terms.h).
  void pack_positions(const Eigen::MatrixX3d& Y) {
    detail::parallel_for_blocks(n, [&](int lo, int hi) { detail::pack_rows(Y, lo, hi, frame, position_rows.data()); },
                                kParallelNodes, 1024);
  }
  void solve_dependent();
  void fit_skeleton_points_to_surface();
  void set_identity_rotations() {
    std::fill(R.begin(), R.end(), Eigen::Matrix3d::Identity());
    fans.rotated_rest = fans.by_vertex_rest;
  }
  double compute_energy();
};

}  // namespace skelarap
