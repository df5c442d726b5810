#pragma once
/// \file deformer.h
/// The deformation engine: LSE, ARAP and skeleton-based ARAP on one set of unknowns.
///
/// Unknowns are the surface vertices followed by the skeleton points (if any). Every
/// method works on one weighted edge graph over them (surface edges with cotangent or
/// uniform weights, plus skeleton edges weighted λ·W). For node i with neighbours j:
///
///   energy    E = Σ_i Σ_j w_ij ‖(x_i − x_j) − R_i (p_i − p_j)‖²        (Sorkine & Alexa 2007)
///   local     R_i = argmin over rotations, from the SVD of S_i = Σ_j w_ij e_ij e'_ijᵀ
///   rhs       b_i = Σ_j w_ij/2 (R_i + R_j)(p_i − p_j)
///   classical L x = b, constrained rows fixed (hard) or penalized (soft)
///   least-sq. min ‖L x − b‖² + w²‖x_c − c‖²  (the paper's eq. (5) with rotated δ)
///   LSE       the least-squares form with R = I, i.e. b = δ = L p   (paper eq. (1)-(2))
///
/// | paper                | code                                         |
/// |----------------------|----------------------------------------------|
/// | V, V'                | rest positions, `U` of solve()               |
/// | V_s, V'_s            | SkeletonEdges::points, skeleton_positions()  |
/// | L, L_s, δ, δ_s       | rows of the edge graph Laplacian, b with R=I |
/// | w_ij, W_ij           | surface edge weights, λ · skeleton edge weights |
///
/// Skeleton coupling. The paper appends the skeleton rows L_s [V'; V'_s] = δ_s and
/// keeps the surface rows unchanged ("one-way"). Each skeleton point then has one row
/// and is the only unknown that row adds, so the rows are met exactly by V'_s and the
/// surface is plain ARAP (the tests show it). "Two-way" (the default) makes skeleton
/// edges true edges of the energy for both ends: a surface vertex's row and rotation
/// include its skeleton edges, and that is what keeps cross sections.

#include <skelarap/laplacian.h>
#include <skelarap/mesh.h>
#include <skelarap/skeleton.h>
#include <skelarap/volume_regions.h>

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace skelarap {

enum class Method { Lse, Arap, SkeletonArap };
enum class GlobalStep { Classical, LeastSquares };
enum class Coupling { OneWay, TwoWay };
/// Volume constraint of the global step (beyond the paper). Global: the enclosed
/// volume is held at volume_scale × the rest volume after every global step, through
/// one Lagrange multiplier: x = x₀ + μ D with x₀ the unconstrained solution,
/// D = A⁻¹ ∇vol (one more solve through the same factorization) and μ the root
/// nearest 0 of the cubic vol(x₀ + μ D) = target (Newton, O(faces), no extra solve).
/// ∇vol is taken at x₀ projected along the previous D, so that the iteration's fixed
/// point is the constrained minimum of the energy (docs/methods.md, volume constraint).
///
/// PerBone (skeleton-arap only): the volume of every bone's region (see
/// volume_regions.h) is held at volume_scale × its rest volume, with one multiplier
/// per region: x = x₀ + Σ_k μ_k D_k, D_k = A⁻¹ ∇vol_k (one solve per region when
/// the directions are refreshed), μ by Newton on the #regions x #regions system
/// vol_r(x) = target_r (O(faces · #regions) per step, no extra solve). The regions
/// add up to the whole, so the enclosed volume is held too.
enum class VolumeConstraint { Off, Global, PerBone };

/// Where solve() starts without a warm start.
/// Laplace (default): the method's own global step with all rotations = I. With the
///   classical step that is L x = L p under the constraints (naive Laplacian editing),
///   one more back-substitution through the factorization ARAP needs anyway.
/// Lse: the least-squares LSE solution (the paper's eq. (1)-(2)), which costs a second
///   factorization, of the bi-Laplacian LᵀL: at 70k vertices 4x the fill and most of
///   the set-up time.
enum class InitialGuess { Laplace, Lse };

/// What to do with a connected component of the mesh (with its skeleton edges) that
/// has no constrained vertex: its position is not determined by the energy.
/// Follow (default): it moves rigidly with the part nearest to it (the rigid motion
///   that best fits the 32 constrained-part vertices nearest to its centroid, fitted
///   after every solve): eyes, teeth and buttons go with the head or the coat, as a
///   user of a character mesh expects. Each such component is named in warnings().
/// Error: set_constraints refuses the constraint set, naming the component.
/// A vertex that no face (and no skeleton edge) uses is not such a component: it has no
/// energy term, and stays where it is with either choice, without a warning.
enum class FreeComponents { Follow, Error };

std::string to_string(Method m);
std::string to_string(InitialGuess g);
InitialGuess parse_initial_guess(const std::string& s);
std::string to_string(FreeComponents f);
FreeComponents parse_free_components(const std::string& s);
std::string to_string(GlobalStep g);
std::string to_string(Coupling c);
std::string to_string(VolumeConstraint v);
/// Parse "lse", "arap", "skeleton-arap" etc. Throws InvalidInput listing the choices.
Method parse_method(const std::string& s);
GlobalStep parse_global_step(const std::string& s);
Coupling parse_coupling(const std::string& s);
VolumeConstraint parse_volume_constraint(const std::string& s);
Weighting parse_weighting(const std::string& s);
std::string to_string(Weighting w);

/// Whether `method` takes the volume constraint `volume` (Off: every method): global with
/// arap and skeleton-arap, per-bone with skeleton-arap alone (its regions come from the
/// skeleton). The Deformer refuses the others; a render strip draws their panels without it.
bool takes_volume_constraint(Method method, VolumeConstraint volume);

/// The range of DeformOptions' weights and factors (constraint_weight, skeleton_weight,
/// fan_normalization, axis_weight, volume_scale; some also take 0): they multiply
/// entries of about 1 in one matrix, and beyond it the solve loses its accuracy.
inline constexpr double kMinWeightFactor = 1e-6, kMaxWeightFactor = 1e6;

struct DeformOptions {
  Method method = Method::Arap;
  Weighting weighting = Weighting::Cotangent;
  GlobalStep global_step = GlobalStep::Classical;
  /// 0: hard constraints (constrained vertices land exactly on their targets).
  /// w > 0: soft constraints with weight w, as in the paper's eq. (1); from 1e-6 to 1e6.
  double constraint_weight = 0;
  Coupling coupling = Coupling::TwoWay;
  /// λ, the factor on every skeleton edge weight.
  double skeleton_weight = 1;
  /// Fan density normalization c (0: off): every skeleton edge weight of a point is
  /// also multiplied by c·t/r, t the point spacing (SkeletonEdges::spacing) and r the
  /// point's mean skeleton edge length (its cross-section radius). Without it the
  /// fans' share of the energy grows with the number of points per unit length of
  /// bone, i.e. with the mesh resolution when the spacing is the mean edge length:
  /// each fan holds about the energy of a disc of radius r whatever t is, and there
  /// are 1/t of them per unit length. With it, the share per unit length is set by c
  /// alone (a fan holds about c/2 times the energy of the surface strip of length t
  /// around it). The default 8 keeps the weights of the 4,034-vertex capsule (t/r =
  /// 0.14) and stops the 70,802-vertex one (t/r = 0.034) from being 4x stiffer: there
  /// skeleton-ARAP loses 19.1% of the volume after 3 iterations and 8.6% after 10
  /// without it (plain ARAP: 12.9%, 11.4%), 6.8% and 5.4% with it (`skelarap deform`,
  /// session 40; the fans' stiffness is what slows the first iterations).
  double fan_normalization = 8;
  /// Axis edges (beyond the paper, two-way only): skeleton points that are neighbours
  /// along the skeleton (SkeletonEdges::axis_edges: consecutive points of a bone, and
  /// the bone ends at each joint) are joined by an edge of weight axis_weight × the
  /// mean total fan weight of a point, so that the skeleton keeps its length. 0
  /// disables them.
  double axis_weight = 0;
  /// Poisson's ratio ν of the cross sections (beyond the paper, two-way only; 0 turns
  /// it off, at most 0.5): where the skeleton is stretched along its length by a
  /// factor s, its fans' rest edges are scaled by s^−ν (clamped to [0.8, 1.25]), so
  /// that a shortened limb thickens and a stretched one thins. ν = 0.5 is an
  /// incompressible material: fan area × length stays constant. A point's s is the
  /// summed length now over at rest of the skeleton within 2 bone radii of it (the axis
  /// pairs of SkeletonEdges::axis_edges, each for its part inside that reach), through
  /// joints where one bone continues another but not where the skeleton turns by more
  /// than 45° (a leg leaving the body: limbs of different stretch meet there). Without
  /// it the energy keeps every length, so a bend that shortens the axis (a translated
  /// handle forcing an S-shaped trunk, the inside of a bend) loses volume in
  /// proportion: on the 4,034-vertex capsule bend the default loses 3.7% after 100
  /// iterations instead of 6.8% with ν = 0 (plain ARAP 15.1%), the cactus 0.8% instead
  /// of 2.2% (ARAP 2.8%), at the same surface edge error (docs/results.md). The
  /// scales are a lagged term: set from the current skeleton points every fan_refresh
  /// iterations, from the first iteration on (a solve from the initial guess sets them
  /// from the initial guess's skeleton; the capsule bend then loses 1.9% after 3
  /// iterations instead of fixed fans' 12.8%); each refresh costs a pass over the fan
  /// edges. Every iteration (the default) converged best with Anderson acceleration.
  double poisson_ratio = 0.5;
  int fan_refresh = 1;
  /// Axis knots (beyond the paper; two-way coupling, classical global step, Laplace
  /// initial guess): the global step does not solve for every skeleton point. Along each
  /// bone it solves for knots, a subset of the bone's points about knot_spacing × the
  /// bone's radius (SkeletonEdges::bone_radius) apart, and places the points between two
  /// knots on the straight line between them (interpolated by their position along the
  /// bone). Every point keeps its fan, its rotation and its edges; only the axis is
  /// resolved more coarsely, at a scale (half a radius) on which a limb does not bend.
  /// Why: each free skeleton point adds a row to the factor that reaches around its
  /// tube, 20–25% fill over ARAP's; knots cut that to 3–13% on the capsules of 1,794
  /// vertices and more at the same volume (docs/methods.md, axis knots). 0: every point is its own unknown.
  double knot_spacing = 0.5;
  /// Volume constraint (needs a closed mesh; MeshError otherwise).
  VolumeConstraint volume = VolumeConstraint::Off;
  /// Target volume = volume_scale × rest volume.
  double volume_scale = 1;
  /// Recompute the direction D = A⁻¹∇vol (per-bone: every D_k) every this many
  /// global steps (1: always), counted across warm-started solves. The first 3
  /// iterations from the initial guess always refresh it: they move the most. The
  /// volume is met exactly either way (μ is solved every iteration).
  int volume_refresh = 10;
  /// Between refreshes, take the last step's multiplier's term μ′∇vol(x) (per bone
  /// Σ_k μ′_k ∇vol_k(x)) into the right-hand side (∇vol at the current iterate: one more
  /// pass over the faces' corners) and correct only the rest along the kept D (D_k). Every
  /// step then has the KKT point as its fixed point, and Anderson converges as with a
  /// refresh at every step: on the cactus at volume scale 1.5, 102 iterations to 1e-6 of
  /// the converged energy instead of 795 (horse 87 instead of 627; at scale 1 82 instead
  /// of 118), for 5–14% more time per iteration; per bone at scale 1.2 262 iterations
  /// where 1,500 did not reach it. The classical global step only (with the least-squares
  /// form Anderson stalled below the fixed point's energy: 47.1 against 62.8 after 3,000
  /// iterations on a two-bone capsule at scale 1.2). Off by default: at a volume scale of 1 it gains less,
  /// it costs the time target of 1.3x ARAP's, and per bone the first iterations' edge
  /// error can be higher (docs/methods.md, volume constraint and per-bone volume).
  bool volume_lag = false;
  /// The start of a solve without warm start (ARAP methods; LSE is its own start).
  InitialGuess initial_guess = InitialGuess::Laplace;
  /// Components without a constrained vertex: follow the nearest part, or refuse.
  FreeComponents free_components = FreeComponents::Follow;
};

/// DeformOptions as the front ends take them (the CLI's flags, the Python module's
/// keyword arguments): the choices by the names the parse_* functions read, the
/// numbers as they are, the defaults those of DeformOptions.
struct NamedDeformOptions {
  std::string method = to_string(DeformOptions{}.method);
  std::string weights = to_string(DeformOptions{}.weighting);
  std::string global_step = to_string(DeformOptions{}.global_step);
  std::string coupling = to_string(DeformOptions{}.coupling);
  std::string volume = to_string(DeformOptions{}.volume);
  std::string initial_guess = to_string(DeformOptions{}.initial_guess);
  std::string free_components = to_string(DeformOptions{}.free_components);
  double constraint_weight = DeformOptions{}.constraint_weight;
  double skeleton_weight = DeformOptions{}.skeleton_weight;
  double fan_normalization = DeformOptions{}.fan_normalization;
  double axis_weight = DeformOptions{}.axis_weight;
  double poisson_ratio = DeformOptions{}.poisson_ratio;
  int fan_refresh = DeformOptions{}.fan_refresh;
  double knot_spacing = DeformOptions{}.knot_spacing;
  double volume_scale = DeformOptions{}.volume_scale;
  int volume_refresh = DeformOptions{}.volume_refresh;
  bool volume_lag = DeformOptions{}.volume_lag;
  /// The options; InvalidInput (listing the choices) for an unknown name.
  DeformOptions parse() const;
};

/// solve() throws InvalidInput, naming the field, for a value outside its range:
/// iterations below 0, anderson_window outside 0..8, a tolerance below 0 or not finite.
struct SolveOptions {
  /// Local-global iterations (ignored by LSE).
  int iterations = 10;
  /// Stop early when the relative energy decrease falls below this (0: never), or when
  /// the energy is round-off (below 1e-15 of the rest edges' Σ w|e|²: a rigid result).
  double tolerance = 0;
  /// Start from the given U (and the last skeleton positions) instead of the initial guess.
  /// Anderson's history carries over when the warm start continues the last accelerated
  /// solve: the same targets and window, and U as that solve returned it (an editor
  /// iterating step by step toward a handle that has stopped). Then n and then m
  /// iterations are the n + m of one solve to the bit (SolveReport::continued_history),
  /// but for the trend extrapolation below, whose trials every 10 iterations are counted
  /// per solve: where one of the two takes a trial that the other does not try, they
  /// differ (an untaken trial leaves no trace). Otherwise (new targets, another U, new
  /// constraints) the history starts over.
  bool warm_start = false;
  /// Evaluate the energy of the final positions (one extra local step).
  bool final_energy = true;
  /// Anderson acceleration of the local-global iteration with this many past steps
  /// (0: the plain scheme of Sorkine & Alexa; at most 8). Safeguarded: an accelerated
  /// step that raises the energy is replaced by the plain step (one extra local step,
  /// counted in SolveReport::rejected_steps) and the history is cleared; after
  /// rejections in a row the next 1, then 2 steps stay plain (the volume-constrained
  /// capsule bend had every other step rejected late in a solve). On by default:
  /// on the 4,034-vertex capsule bend, the cactus and the horse it reaches 1e-6 of the
  /// converged energy in 0.05-0.21x the iterations (the 16k capsule: under 0.14x, the
  /// plain scheme not there within 3000), and skeleton-ARAP after 10 iterations loses 3.9% of
  /// the 4,034-vertex capsule's volume instead of 6.9% (docs/results.md).
  int anderson_window = 4;
  /// With Anderson acceleration and no volume constraint: every 10 iterations, also
  /// try extrapolating along the trend of the last 10, x + t (x − x₋₁₀) for t = 2, 8,
  /// 32 (one local step each, and one more to restore the chosen iterate's rotations
  /// unless it is the last one tried: SolveReport::extrapolation_trials), and move
  /// to the lowest energy if it is below the current one by more than round-off (1e-12
  /// of it; the history then restarts).
  /// The iteration can sit for hundreds of iterations on an energy plateau before it
  /// slides into the minimum (the 16k capsule's skeleton-ARAP: ~6% above it until
  /// iteration ~850), and Anderson, which seeks the fixed point, does not shorten that
  /// slide; the extrapolation does (891 -> 426 iterations there). With the volume
  /// constraint the extrapolated states, projected back onto the volume, could fall
  /// below the energy the constrained iteration settles at, so it is not used there.
  bool extrapolate = true;
  /// Called after every iteration with (iteration, energy before it); may be empty.
  /// An exception it throws ends the solve and reaches the caller (the Python module's
  /// Ctrl-C): U is left as it was given, and the deformer keeps nothing of the part-way
  /// solve (a warm start then begins from its U as after set_constraints). It must not
  /// call the solving Deformer's solve, set_constraints or energy, nor move or assign it:
  /// they throw InvalidInput there (which then ends the solve).
  std::function<void(int, double)> progress;
};

struct SolveReport {
  int iterations = 0;            ///< local-global iterations done
  /// Energy of the iterate before each iteration, then the final one. With soft
  /// constraints (constraint_weight w > 0) it includes their term 2w² Σ_c |x_c − c|²,
  /// which the classical global step minimizes with E: that sum is what cannot rise.
  /// Empty for LSE, which has no iterations.
  std::vector<double> energy;
  /// Stopped on the tolerance, or its final energy met it (capped at the iteration that
  /// would have stopped it; not judged without final_energy, nor between the fan scales'
  /// refreshes of DeformOptions::poisson_ratio, where the loop does not judge either).
  bool converged = false;
  double handle_error = 0;       ///< max distance of a constrained vertex from its target
  double seconds = 0;            ///< wall time of solve()
  double seconds_per_iteration = 0;
  int rejected_steps = 0;        ///< Anderson steps replaced by the plain step
  bool continued_history = false;  ///< Anderson's history carried over from the last solve (SolveOptions::warm_start)
  int extrapolation_trials = 0;  ///< local steps spent by the trend extrapolation (SolveOptions::extrapolate)
  int extrapolations = 0;        ///< of which taken
  /// VolumeConstraint::PerBone: evaluations of the region volumes by the multipliers'
  /// Newton iteration (each a pass over the regions' rows when there are more than a few
  /// regions); a handful per global step, more where a region is out of reach.
  long volume_evaluations = 0;
  /// Phases of seconds_per_iteration: local step (rotations + energy), right-hand
  /// side, global step (of which the sparse triangular solves: solve_seconds...).
  double local_seconds_per_iteration = 0;
  double rhs_seconds_per_iteration = 0;
  double global_seconds_per_iteration = 0;
  double solve_seconds_per_iteration = 0;
};

/// Precompute (constructor: weights, adjacency, skeleton edges), set constraints
/// (factorization), then solve per frame (back-substitutions and local steps only).
/// Inside, the surface vertices are renumbered for memory locality; every argument and
/// result keeps the caller's numbering, and a renumbered mesh gives the same
/// deformation up to round-off.
/// Deformers are independent: several can be set up and solved on different threads
/// at once, and each gives what it gives alone, bit for bit (the one shared resource,
/// METIS's random state, is used under a lock). One Deformer is for one thread at a
/// time: a solve(), set_constraints() or energy() called while another thread is in one
/// of them throws InvalidInput (the guard does not cover the const accessors).
class Deformer {
 public:
  /// `skeleton` is required for Method::SkeletonArap and ignored otherwise.
  /// Throws InvalidInput for an invalid mesh or options, or a skeleton point (of
  /// skeleton-arap) that is not finite or beyond ±1e100, naming it.
  Deformer(const Mesh& rest, const DeformOptions& options = {}, const SkeletonEdges* skeleton = nullptr);
  ~Deformer();
  /// Moves take the state along. InvalidInput while the Deformer (either one, when
  /// assigning) is in a call: from solve's progress callback, or from another thread
  /// (a call that another thread starts during the move is refused in turn). Moving
  /// the Deformer object itself while another thread may call it is a data race, as for
  /// any C++ object: hand it over between threads when neither uses it.
  /// Destroying a Deformer while it is in a call (from its own progress callback, or
  /// from another thread) aborts the process with a message: the call under way would
  /// go on in freed memory.
  Deformer(Deformer&&);
  Deformer& operator=(Deformer&&);

  /// Sets the constrained vertices (sorted or not, unique) and factors the system.
  /// Throws InvalidInput when an index is out of range, or, with FreeComponents::Error,
  /// when a connected component of the mesh (with its skeleton edges) has no
  /// constrained vertex, naming it. A later call reuses the fill-reducing order of the
  /// first where it can (the ordering is most of a set-up), so the same constraints after
  /// others can round differently (about 1e-12 relative) from a fresh deformer's; the same
  /// sequence of calls repeats to the bit.
  void set_constraints(const std::vector<int>& vertices);
  /// Notes of the last set_constraints: the components that follow the nearest part, and
  /// a least-squares form whose solve round-off takes visibly off (its set-up's check).
  const std::vector<std::string>& warnings() const;

  /// Deforms: `targets` (#constrained x 3, in the order given to set_constraints)
  /// and `U` (#V x 3): the start when warm_start, the result on return. Throws
  /// InvalidInput, before any work and with the deformer as it was, for targets of the
  /// wrong count or a target or warm-start position that is not finite or beyond ±1e100
  /// (naming its row); SolverError if the solve produced non-finite positions, after
  /// which a warm start starts afresh from its U (as after set_constraints).
  SolveReport solve(const Eigen::MatrixX3d& targets, Eigen::MatrixX3d& U, const SolveOptions& options = {});

  /// Skeleton point positions after the last solve (#S x 3; empty without skeleton).
  const Eigen::MatrixX3d& skeleton_positions() const;
  /// ARAP energy of surface positions U (with the current skeleton positions),
  /// minimized over the rotations: E alone, without the soft constraints' term of
  /// SolveReport::energy. InvalidInput for a U of the wrong row count or a
  /// position that is not finite or beyond ±1e100 (naming the vertex).
  double energy(const Eigen::MatrixX3d& U);

  /// The regions of the per-bone volume constraint (empty, count 0, without it).
  const VolumeRegions& volume_regions() const;
  const DeformOptions& options() const;
  int vertex_count() const;
  int skeleton_point_count() const;
  /// Skeleton unknowns of the global step: the knots (DeformOptions::knot_spacing), or
  /// every skeleton point without them; 0 without a skeleton or with one-way coupling.
  int skeleton_unknown_count() const;
  /// Seconds spent in set_constraints (ordering + factorization).
  double factorization_seconds() const;
  /// Entries of the Cholesky factor of the global step (0 before set_constraints).
  long factor_nonzeros() const;
  /// Refinement steps each least-squares solve takes (LSE, the least-squares global step,
  /// the LSE initial guess): the normal equations square the spread of the weights, and
  /// each step (one more solve, and B x and Bᵀ r) takes back what that lost, as many as
  /// bring the rest shape, solved for as a check at set_constraints, back to 1e-9 of its
  /// size (at most 8; at the default weights 0 on most meshes, 1 for LSE on the
  /// 70,802-vertex capsule). 0 without a least-squares system.
  int least_squares_refinements() const;
  /// Threads the global step's triangular solves run on: 2 when the elimination tree
  /// splits into two balanced parts (a system large enough to pay for it), else 1; 0
  /// before set_constraints.
  int solve_parts() const;
  /// Entries of that factor in the solve's two parts, which run side by side, and in
  /// the separator solved after them ({0, 0, all} when serial): the solve waits for
  /// its larger part.
  std::array<long, 3> solve_part_entries() const;
  /// Name of the sparse solver backend.
  static std::string solver_backend();

 private:
  struct Impl;
  /// The state, or InvalidInput for a moved-from deformer (its state went with the move).
  Impl& live() const;
  static bool claim_for_move(Impl* state);  // false: a call holds it
  static void release_after_move(Impl* state);
  std::unique_ptr<Impl> impl_;
};

}  // namespace skelarap
