// Python bindings (pybind11): a thin front end over the core library, like the CLI.
// Arrays go in and out as numpy arrays (V: n x 3 float64, F: m x 3 int), the library's
// exceptions arrive as skelarap.Error and its subclasses (InvalidInput is also a
// ValueError, IoError also an OSError), and the GIL is released while a deformation
// runs, so that other Python threads (a UI) keep going (on copies of the meshes; the
// calls on one Deformer take turns under its lock, see PyDeformer).

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>
#include <skelarap/metrics.h>
#include <skelarap/shapes.h>
#include <skelarap/skeleton_extraction.h>
#include <skelarap/threads.h>
#include <skelarap/volume_regions.h>

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <type_traits>
#include <variant>
#include <vector>

namespace py = pybind11;
using namespace skelarap;

namespace {

std::string shape_of(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t d = 0; d < a.ndim(); ++d) s += (d ? ", " : "") + std::to_string(a.shape(d));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

// `obj` as a numpy array (converted from lists and other sequences), or InvalidInput
// with `expected`. (pybind11's own conversion would only say that no overload matched.)
py::array as_array(const py::handle& obj, const std::string& expected) {
  if (obj.is_none()) throw InvalidInput(expected + ", got None");  // (numpy makes it an object array of shape ())
  py::array a = py::array::ensure(obj);  // null, with the Python error cleared, when it cannot convert
  if (!a) throw InvalidInput(expected);
  return a;
}

// The argument as an n x cols array, or InvalidInput naming it.
py::array as_rows(const py::handle& obj, const std::string& name, int cols) {
  const std::string expected = name + ": expected an array of shape (n, " + std::to_string(cols) + ")";
  py::array a = as_array(obj, expected);
  // An empty list is no rows (Skeleton(J, []) was "got shape (0,)"; the check of the
  // whole then says what is missing: "no bones").
  if (a.ndim() == 1 && a.size() == 0) a = a.reshape(std::vector<py::ssize_t>{0, cols});
  if (a.ndim() != 2 || a.shape(1) != cols) throw InvalidInput(expected + ", got shape " + shape_of(a));
  return a;
}

// Indices must be integers: a float array is refused rather than truncated.
void require_integers(const py::array& a, const std::string& name, const std::string& noun = "vertex") {
  const char kind = a.dtype().kind();
  if (a.size() == 0 || kind == 'i' || kind == 'u') return;
  std::string hint;  // the two usual ways to get here
  if (kind == 'f') {
    // The usual way to get here is np.loadtxt; a fraction is no index at all.
    const auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
    const bool whole = std::all_of(d.data(), d.data() + d.size(), [](double x) { return x == std::floor(x); });
    hint = whole ? " (whole numbers read as floats, as np.loadtxt reads them: convert with .astype(int))"
                 : " (with fractions: not indices)";
  }
  if (kind == 'b') hint = " (a mask: np.flatnonzero(mask) gives its indices)";
  throw InvalidInput(name + ": expected integer " + noun + " indices, got dtype " + std::string(py::str(a.dtype())) + hint);
}

// The entries of an integer array (C order) as ints, or InvalidInput with bad(k, value)
// for the k-th entry outside [0, INT_MAX]. The one check of every index array (F, bones,
// segments, vertices): unsigned arrays are read as unsigned, so that 2**63 + 1 is named
// as itself rather than wrapped to a negative number.
template <class Bad>
std::vector<int> index_entries(const py::array& a, Bad&& bad) {
  std::vector<int> out(static_cast<size_t>(a.size()));
  auto convert = [&](auto zero) {
    using T = decltype(zero);
    const auto d = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(a);
    const T* p = d.data();
    for (py::ssize_t k = 0; k < d.size(); ++k) {
      bool ok = p[k] <= static_cast<T>(std::numeric_limits<int>::max());
      if constexpr (std::is_signed_v<T>) ok = ok && p[k] >= 0;
      if (!ok) throw InvalidInput(bad(k, std::to_string(p[k])));
      out[static_cast<size_t>(k)] = static_cast<int>(p[k]);
    }
  };
  if (a.dtype().kind() == 'u') convert(0ULL);
  else convert(0LL);
  return out;
}

Eigen::MatrixX3d positions(const py::handle& obj, const std::string& name) {
  const py::array a = as_rows(obj, name, 3);
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u') throw InvalidInput(name + ": expected numbers, got dtype " + std::string(py::str(a.dtype())));
  const auto d = py::array_t<double, py::array::forcecast>::ensure(a);
  const auto r = d.unchecked<2>();
  Eigen::MatrixX3d M(r.shape(0), 3);
  for (py::ssize_t i = 0; i < r.shape(0); ++i)
    for (int c = 0; c < 3; ++c) M(i, c) = r(i, c);
  return M;
}

// Positions of every vertex of a mesh of `vertex_count` (solve's and energy's U,
// signed_volume's V), which the library reads row by row without checking.
Eigen::MatrixX3d vertex_positions(const py::handle& obj, const std::string& name, Eigen::Index vertex_count) {
  const Eigen::MatrixX3d X = positions(obj, name);
  const std::string rule = name + " must have one row per vertex (N x 3) and be finite: ";
  if (X.rows() != vertex_count)
    throw InvalidInput(rule + std::to_string(X.rows()) + (X.rows() == 1 ? " row" : " rows") + ", the mesh has " +
                       std::to_string(vertex_count) + " vertices");
  for (Eigen::Index v = 0; v < X.rows(); ++v)
    if (!X.row(v).allFinite()) {
      std::ostringstream s;  // (std::to_string has no nan)
      s << rule << "row " << v << " is (" << X(v, 0) << ", " << X(v, 1) << ", " << X(v, 2) << ")";
      throw InvalidInput(s.str());
    }
  return X;
}

Eigen::MatrixX3i triangles(const py::handle& obj, const std::string& name) {
  const py::array a = as_rows(obj, name, 3);
  require_integers(a, name);
  const std::vector<int> e = index_entries(a, [&](py::ssize_t k, const std::string& value) {
    return name + ": face " + std::to_string(k / 3) + " has the index " + value + ", not a vertex index";
  });
  Eigen::MatrixX3i M(a.shape(0), 3);
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (int c = 0; c < 3; ++c) M(i, c) = e[static_cast<size_t>(3 * i + c)];
  return M;
}

std::vector<int> indices(const py::handle& obj, const std::string& name) {
  const py::array a = as_array(obj, name + ": expected a one-dimensional sequence of vertex indices");
  if (a.ndim() != 1) throw InvalidInput(name + ": expected a one-dimensional sequence of vertex indices");
  require_integers(a, name);
  return index_entries(a, [&](py::ssize_t k, const std::string& value) {
    return name + "[" + std::to_string(k) + "] = " + value + " is not a vertex index";
  });
}

// Pairs of indices (bones: joint indices, segments: point indices), checked as F is.
std::vector<Edge> edge_list(const py::handle& obj, const std::string& name, const std::string& pair, const std::string& noun) {
  const py::array a = as_rows(obj, name, 2);
  require_integers(a, name, noun);
  const std::vector<int> e = index_entries(a, [&](py::ssize_t k, const std::string& value) {
    return name + ": " + pair + " " + std::to_string(k / 2) + " has the index " + value + ", not a " + noun + " index";
  });
  std::vector<Edge> out;
  for (size_t k = 0; k + 1 < e.size(); k += 2) out.push_back({e[k], e[k + 1]});
  return out;
}

Mesh make_mesh(const py::object& V, const py::object& F) {  // (object: "V: handle" in the signature said nothing)
  Mesh m{positions(V, "V"), triangles(F, "F")};
  validate_mesh(m, "mesh");
  return m;
}

// A Mesh argument, checked before anything reads it: the V and F setters cannot check
// (setting V, then F, passes through a mismatch), so a face may index past V here.
const Mesh& checked(const Mesh& mesh) {
  validate_mesh(mesh, "mesh");
  return mesh;
}

// A copy that numpy refuses to change in place, for the properties that return a new
// array at each access: `mesh.V[:, 2] *= 2` or `result.U[:] = 0` on a writeable copy
// changed nothing, silently (a view would dangle once a setter or a solve replaces the
// data). Set the whole array instead (mesh.V = V), or take .copy().
py::object read_only(py::object array) {
  array.attr("setflags")(py::arg("write") = false);
  return array;
}
template <class Matrix>
py::object read_only_copy(const Matrix& matrix) {
  return read_only(py::cast(matrix));
}

py::array_t<int> edge_array(const std::vector<Edge>& edges) {
  py::array_t<int> a({static_cast<py::ssize_t>(edges.size()), py::ssize_t{2}});
  auto r = a.mutable_unchecked<2>();
  for (size_t k = 0; k < edges.size(); ++k) r(k, 0) = edges[k][0], r(k, 1) = edges[k][1];
  return a;
}

// DeformOptions from the keyword arguments of Deformer() and deform().
DeformOptions method_options(const std::string& method, const std::string& weights, const std::string& global_step,
                             double constraint_weight, const std::string& coupling, double skeleton_weight,
                             double fan_normalization, double axis_weight, double poisson_ratio, int fan_refresh, double knot_spacing,
                             const std::string& volume, double volume_scale, int volume_refresh, bool volume_lag,
                             const std::string& initial_guess, const std::string& free_components) {
  NamedDeformOptions n;
  n.method = method, n.weights = weights, n.global_step = global_step, n.coupling = coupling;
  n.volume = volume, n.initial_guess = initial_guess, n.free_components = free_components;
  n.constraint_weight = constraint_weight, n.skeleton_weight = skeleton_weight;
  n.fan_normalization = fan_normalization, n.axis_weight = axis_weight;
  n.poisson_ratio = poisson_ratio, n.fan_refresh = fan_refresh, n.knot_spacing = knot_spacing;
  n.volume_scale = volume_scale, n.volume_refresh = volume_refresh, n.volume_lag = volume_lag;
  return n.parse();
}

// Those keyword arguments with their defaults (the library's), for both signatures.
#define SKELARAP_METHOD_ARGS                                                                                     \
  py::arg("method") = NamedDeformOptions{}.method, py::arg("weights") = NamedDeformOptions{}.weights,            \
      py::arg("global_step") = NamedDeformOptions{}.global_step,                                                 \
      py::arg("constraint_weight") = NamedDeformOptions{}.constraint_weight,                                     \
      py::arg("coupling") = NamedDeformOptions{}.coupling, py::arg("skeleton_weight") = NamedDeformOptions{}.skeleton_weight, \
      py::arg("fan_normalization") = NamedDeformOptions{}.fan_normalization,                                     \
      py::arg("axis_weight") = NamedDeformOptions{}.axis_weight,                                                 \
      py::arg("poisson_ratio") = NamedDeformOptions{}.poisson_ratio,                                             \
      py::arg("fan_refresh") = NamedDeformOptions{}.fan_refresh,                                                 \
      py::arg("knot_spacing") = NamedDeformOptions{}.knot_spacing, py::arg("volume") = NamedDeformOptions{}.volume, \
      py::arg("volume_scale") = NamedDeformOptions{}.volume_scale,                                               \
      py::arg("volume_refresh") = NamedDeformOptions{}.volume_refresh,                                           \
      py::arg("volume_lag") = NamedDeformOptions{}.volume_lag,                                                   \
      py::arg("initial_guess") = NamedDeformOptions{}.initial_guess,                                             \
      py::arg("free_components") = NamedDeformOptions{}.free_components

// Their documentation, one text for both docstrings, in the words of the CLI's help
// (apps/cli/main.cpp, MethodArguments::add_to) so that the two agree.
#define SKELARAP_METHOD_ARGS_DOC                                                                                  \
  "  method: lse | arap | skeleton-arap (skeleton-arap needs a skeleton)\n"                                       \
  "  weights: cotangent | uniform\n"                                                                              \
  "  global_step: classical (energy-consistent, default) | least-squares (the paper's form)\n"                    \
  "  constraint_weight: 0: hard constraints; W > 0: soft constraints of weight W (1e-6 to 1e6)\n"                 \
  "  coupling: skeleton coupling: two-way (default) | one-way (the paper's text)\n"                               \
  "  skeleton_weight: lambda, the factor on skeleton edge weights (1e-6 to 1e6)\n"                                \
  "  fan_normalization: c: skeleton edge weights x c*spacing/radius, so the skeleton's stiffness does not\n"      \
  "      grow with the point density (0: off, else 1e-6 to 1e6)\n"                                              \
  "  axis_weight: weight of the axis edges: consecutive skeleton points along the skeleton, across joints\n"      \
  "      too (two-way; 0: none, else 1e-6 to 1e6)\n"                                                            \
  "  poisson_ratio: nu, 0 to 0.5: a skeleton stretched by s along its length scales its cross sections by\n"      \
  "      s^-nu (two-way; 0: off, 0.5: incompressible)\n"                                                          \
  "  fan_refresh: recompute the cross-section scales of poisson_ratio every N iterations (N >= 1)\n"              \
  "  knot_spacing: the global step solves for skeleton points about R bone radii apart along each bone, the\n"   \
  "      others on lines between them (two-way; 0: every point)\n"                                              \
  "  volume: volume constraint: off | global | per-bone (skeleton-arap; closed meshes)\n"                         \
  "  volume_scale: target volume = S x rest volume (1e-6 to 1e6; checked with volume=\"off\" too)\n"            \
  "  volume_refresh: recompute the volume direction every N iterations (N >= 1; checked with volume=\"off\" too)\n" \
  "  volume_lag: the last multipliers' term in each step, only their correction along the kept directions\n"  \
  "    (converges as a refresh at every step does, for one more pass over the faces)\n"                      \
  "  initial_guess: start of the ARAP methods: laplace (L x = L p, no extra factorization) | lse (least\n"        \
  "      squares, the paper's)\n"                                                                                 \
  "  free_components: parts of the mesh without a constrained vertex: follow (move rigidly with the\n"            \
  "      nearest constrained part) | error\n"

// The same for the solve's keywords (deform(), Deformer.solve()) and the correlation's
// (deform(), correlate_skeleton()).
#define SKELARAP_SOLVE_ARGS_DOC                                                                                   \
  "  iterations: local-global iterations (ARAP methods), >= 0\n"                                                  \
  "  tolerance: stop when the relative energy change is below this (0: run all iterations), >= 0\n"               \
  "  anderson: Anderson acceleration with this window, 0 to 8 (0: the plain local-global scheme)\n"
#define SKELARAP_PROGRESS_ARG_DOC                                                                                 \
  "  progress: None, or called after every iteration as progress(iteration, energy); an exception it raises\n"    \
  "      stops the solve and reaches the caller. Ctrl-C (KeyboardInterrupt) stops a solve run on the main\n"      \
  "      thread within about 50 ms and an iteration, with or without it. Calling the Deformer that is\n"         \
  "      solving from it raises InvalidInput (other deformers are free).\n"
#define SKELARAP_SKELETON_ARGS_DOC                                                                                \
  "  spacing: skeleton point spacing (0: spacing_factor x the mean surface edge length, of the parts the skeleton reaches)\n"                        \
  "  spacing_factor: skeleton point spacing as F x the mean surface edge length (1 keeps the most volume;\n"      \
  "      4: less time per iteration and less volume kept, see the sweep of docs/results.md)\n"               \
  "  rays: rays per skeleton point, 3 to 4096\n"                                                                  \
  "  joint_points: a skeleton point on each shared joint, joined to the junction's surface in every\n"        \
  "      direction (off by default; docs/methods.md, Joint points)\n"

// SkeletonOptions from the correlation's keywords (deform(), correlate_skeleton()).
SkeletonOptions skeleton_options(double spacing, int rays, double spacing_factor, bool joint_points) {
  // As the CLI refuses --spacing with --spacing-factor (the factor was dropped unsaid).
  if (spacing != SkeletonOptions{}.spacing && spacing_factor != SkeletonOptions{}.spacing_factor)
    throw InvalidInput("spacing and spacing_factor: give one (spacing_factor scales the mean edge length when spacing is 0)");
  SkeletonOptions o;
  o.spacing = spacing;
  o.rays = rays;
  o.spacing_factor = spacing_factor;
  o.joint_points = joint_points;
  return o;
}

// The keyword arguments of deform() or Deformer() set to other than their defaults that
// the chosen method does not use, each as a warning, as the CLI warns of the options
// given (a default passed explicitly cannot be told from one left out).
std::vector<std::string> unused_keyword_warnings(const DeformOptions& o, const SolveOptions& so, const SkeletonOptions& sk,
                                                 int steps = 1) {
  const DeformOptions d;
  const SolveOptions ds;
  const SkeletonOptions dk;
  std::vector<std::string> warnings;
  auto check = [&](bool unused, bool changed, const char* name, const char* why) {
    if (unused && changed) warnings.push_back(std::string(name) + " is not used: " + why);
  };
  const bool skeleton = o.method == Method::SkeletonArap, one_way = skeleton && o.coupling == Coupling::OneWay;
  const char* no_skeleton = "only method=\"skeleton-arap\" has a skeleton";
  const char* no_two_way = "one-way coupling has no axis edges, Poisson ratio or knots (coupling=\"two-way\")";
  check(!skeleton, sk.spacing != dk.spacing, "spacing", no_skeleton);
  check(!skeleton, sk.spacing_factor != dk.spacing_factor, "spacing_factor", no_skeleton);
  check(!skeleton, sk.rays != dk.rays, "rays", no_skeleton);
  check(!skeleton, sk.joint_points != dk.joint_points, "joint_points", no_skeleton);
  check(!skeleton, o.coupling != d.coupling, "coupling", no_skeleton);
  check(!skeleton, o.skeleton_weight != d.skeleton_weight, "skeleton_weight", no_skeleton);
  check(!skeleton, o.fan_normalization != d.fan_normalization, "fan_normalization", no_skeleton);
  check(!skeleton || one_way, o.axis_weight != d.axis_weight, "axis_weight", skeleton ? no_two_way : no_skeleton);
  check(!skeleton || one_way, o.poisson_ratio != d.poisson_ratio, "poisson_ratio", skeleton ? no_two_way : no_skeleton);
  check(!skeleton || one_way, o.fan_refresh != d.fan_refresh, "fan_refresh", skeleton ? no_two_way : no_skeleton);
  check(!skeleton || one_way, o.knot_spacing != d.knot_spacing, "knot_spacing", skeleton ? no_two_way : no_skeleton);
  const char* no_volume = "there is no volume constraint (volume=)";
  check(o.volume == VolumeConstraint::Off, o.volume_scale != d.volume_scale, "volume_scale", no_volume);
  check(o.volume == VolumeConstraint::Off, o.volume_refresh != d.volume_refresh, "volume_refresh", no_volume);
  check(o.volume == VolumeConstraint::Off || o.global_step == GlobalStep::LeastSquares, o.volume_lag != d.volume_lag, "volume_lag",
        o.volume == VolumeConstraint::Off ? no_volume : "it applies to the classical global step (global_step=\"classical\")");
  const char* lse = "method=\"lse\" is one linear solve, not iterations";
  check(o.method == Method::Lse, so.anderson_window != ds.anderson_window, "anderson", lse);
  check(o.method == Method::Lse, so.tolerance != ds.tolerance, "tolerance", lse);
  check(o.method == Method::Lse, o.initial_guess != d.initial_guess, "initial_guess", lse);
  check(o.method == Method::Lse, so.iterations != ds.iterations, "iterations", lse);
  // The CLI's warnings of --steps that change nothing (cli_options.h, warn_unused_options).
  if (steps > 1 && o.method == Method::Lse)
    warnings.push_back("steps=" + std::to_string(steps) + " with method=\"lse\": the method is linear, so every step "
                       "gives what one would (the result is the same)");
  else if (steps > 1 && so.iterations == 0)
    warnings.push_back("steps=" + std::to_string(steps) + " with iterations=0: no iteration carries a step's shape to the "
                       "next, so each step is the initial guess of its targets and the result that of one step");
  return warnings;
}

SolveOptions solve_options(int iterations, double tolerance, int anderson) {
  if (iterations < 0) throw InvalidInput("iterations must be >= 0");
  if (anderson < 0 || anderson > 8) throw InvalidInput("anderson must be in [0, 8] (0: the plain local-global scheme)");
  if (!(tolerance >= 0)) throw InvalidInput("tolerance must be >= 0");
  SolveOptions so;
  so.iterations = iterations;
  so.tolerance = tolerance;
  so.anderson_window = anderson;
  return so;
}

// The ident of the interpreter's main thread, the one thread that sees signals (Ctrl-C).
unsigned long main_thread_ident = 0;

// How often a solve without a progress callback looks for Ctrl-C: taking the GIL every
// iteration could wait behind another Python thread for its switch interval (5 ms).
constexpr auto kSignalCheckInterval = std::chrono::milliseconds(50);

// What the progress hook saw: the iterations done, for the note of an interruption.
struct SolveProgress {
  int done = 0;
  int iterations = 0;
};

// The progress hook of a library call run with the GIL released, so that Python can
// stop it: on the main thread it checks for signals (Ctrl-C: KeyboardInterrupt) at
// most every kSignalCheckInterval, and `callback` (may be None) is called with the
// hook's arguments every time. An exception of either is thrown through the library
// and reaches the caller. `callback` is borrowed: the caller keeps it.
class PythonHook {
 public:
  PythonHook(const py::handle& callback, const char* name, const char* arguments)
      : callback_(callback), main_thread_(PyThread_get_thread_ident() == main_thread_ident) {
    if (!callback.is_none() && !PyCallable_Check(callback.ptr()))
      throw InvalidInput(std::string(name) + ": expected a callable " + arguments + " or None");
  }
  // Nothing to do without a callback off the main thread: signals go to the main thread.
  bool needed() const { return !callback_.is_none() || main_thread_; }
  template <class... Args>
  void operator()(Args... args) {
    if (callback_.is_none()) {
      const auto now = std::chrono::steady_clock::now();
      if (now - last_check_ < kSignalCheckInterval) return;
      last_check_ = now;
    }
    py::gil_scoped_acquire gil;
    if (main_thread_ && PyErr_CheckSignals() != 0) throw py::error_already_set();
    if (!callback_.is_none()) callback_(args...);
  }

 private:
  py::handle callback_;
  bool main_thread_;
  std::chrono::steady_clock::time_point last_check_ = std::chrono::steady_clock::now();
};

// Sets so.progress to a PythonHook of `callback`, called after every iteration with
// (iteration, energy). The library is left as after any failed solve when it throws
// (a later warm start starts from the U it is given).
void add_progress(SolveOptions& so, const py::handle& callback, SolveProgress& seen) {
  PythonHook hook(callback, "progress", "(iteration, energy)");
  seen.iterations = so.iterations;
  if (!hook.needed()) return;
  so.progress = [hook, &seen](int iteration, double energy) mutable {
    seen.done = iteration + 1;
    hook(iteration, energy);
  };
}

// The extraction's options with a PythonHook called after every step of the flow.
SkeletonExtractionOptions extraction_options(double simplify, double prune, const py::handle& callback) {
  SkeletonExtractionOptions o;
  o.simplify = simplify;
  o.prune = prune;
  PythonHook hook(callback, "progress", "(steps)");
  // (0: the surface's preparation, before the flow: checked for Ctrl-C, not reported.)
  PythonHook signals_only(py::none(), "progress", "(steps)");
  if (hook.needed())
    o.progress = [hook, signals_only](int steps) mutable { steps == 0 ? signals_only() : hook(steps); };
  return o;
}

// The default flow of skeleton="auto" (deform(), Deformer()): stops on Ctrl-C.
SkeletonExtractionOptions default_extraction_options() {
  return extraction_options(SkeletonExtractionOptions{}.simplify, SkeletonExtractionOptions{}.prune, py::none());
}

// Runs a solve set up by add_progress; a KeyboardInterrupt it ends with gets a note of
// how far the solve went (Python 3.11's add_note).
template <class Solve>
auto interruptible(const SolveProgress& seen, Solve&& solve) {
  try {
    return solve();
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_KeyboardInterrupt) && py::hasattr(e.value(), "add_note"))
      e.value().attr("add_note")("skelarap: the solve stopped after " + std::to_string(seen.done) + " of " +
                                 std::to_string(seen.iterations) + " iterations");
    throw;
  }
}

// deform()'s result with its report, which needs the mesh and the options.
struct PyDeformResult {
  DeformResult result;
  std::string report_json;
  Eigen::MatrixX3i F;  // the mesh's faces, for region_surfaces()
};

// The bone regions of a result, for its region methods (InvalidInput naming the call).
void require_regions(const PyDeformResult& r, const char* call) {
  if (r.result.volume_regions.count == 0)
    throw InvalidInput(std::string(call) + " needs a result of volume=\"per-bone\" (there are no regions)");
}

// A Deformer with a lock. One Deformer is not for two threads (deformer.h), but Python
// threads share objects freely: every call that reads or changes its state goes through
// locked(), so that concurrent calls take turns instead of racing. The GIL is released
// before the lock is taken (and taken back after it is let go): a thread waiting for
// the lock must not hold the GIL that the holder needs to return. A call from the
// thread that holds the lock comes from solve()'s own progress callback: it gets an
// error, where waiting for the lock would hang the interpreter for good.
struct PyDeformer {
  PyDeformer(const Mesh& mesh, const DeformOptions& options, const SkeletonEdges* skeleton)
      : deformer(mesh, options, skeleton) {}

  template <class Call>
  auto locked(Call&& call) {
    if (holder.load() == std::this_thread::get_id())
      throw InvalidInput("this Deformer is in its solve() (the call came from solve's progress callback): "
                         "call it after solve() returns");
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex);
    struct Holding {  // cleared before the lock is let go
      std::atomic<std::thread::id>& holder;
      ~Holding() { holder.store(std::thread::id()); }
    } holding{holder};
    holder.store(std::this_thread::get_id());
    return call(deformer);
  }

  Deformer deformer;
  std::optional<SkeletonEdges> skeleton_edges;  // skeleton-arap's (given, or correlated from skeleton=)
  std::vector<std::string> notes;  // of the construction (skeleton edges it does not use)
  std::mutex mutex;
  std::atomic<std::thread::id> holder{};  // the thread inside locked(), if any
};

// The path (JSON style, "groups[0].translate[1]") and value of the first float in a
// dict, list or numpy array of a JSON value's form that is NaN or infinite; none if none.
std::optional<std::string> first_non_finite(const py::handle& obj, const std::string& path) {
  if (py::isinstance<py::float_>(obj)) {  // numpy's float64 too
    const double x = obj.cast<double>();
    if (std::isfinite(x)) return std::nullopt;
    return (path.empty() ? std::string("the value") : path) + " (" + std::string(py::str(obj)) + ")";
  }
  if (py::isinstance<py::dict>(obj)) {
    for (const auto& [key, value] : obj.cast<py::dict>()) {
      const std::string name = py::str(key);
      if (auto where = first_non_finite(value, path.empty() ? name : path + "." + name)) return where;
    }
    return std::nullopt;
  }
  if (py::isinstance<py::list>(obj) || py::isinstance<py::tuple>(obj)) {
    size_t k = 0;
    for (const auto& item : obj)
      if (auto where = first_non_finite(item, path + "[" + std::to_string(k++) + "]")) return where;
    return std::nullopt;
  }
  if (!py::isinstance<py::str>(obj) && py::hasattr(obj, "tolist")) return first_non_finite(obj.attr("tolist")(), path);  // numpy
  return std::nullopt;
}

// A str or an os.PathLike (pathlib.Path).
bool is_path(const py::handle& obj) {
  return py::isinstance<py::str>(obj) || py::hasattr(obj, "__fspath__");
}

// The skeleton argument of deform() and Deformer(): a Skeleton, or a skeleton file's path
// or "auto" (loaded or extracted later, without the GIL, by load_or_extract_skeleton).
struct SkeletonArgument {
  std::optional<Skeleton> skeleton;
  std::string spec;
  bool given() const { return skeleton || !spec.empty(); }
  std::string name() const { return skeleton ? std::string("skeleton") : "skeleton=" + spec; }
};
constexpr const char* kSkeletonNeeded =
    "the skeleton-arap method needs a skeleton: skeleton=Skeleton(...), a skeleton file's path, \"auto\", or (deform of a "
    "read_mesh() MeshFile) \"rig\"";
SkeletonArgument skeleton_argument(const py::object& skeleton) {
  SkeletonArgument a;
  if (skeleton.is_none()) return a;
  if (py::isinstance<Skeleton>(skeleton)) a.skeleton = skeleton.cast<Skeleton>();
  else if (is_path(skeleton)) a.spec = skeleton.cast<std::filesystem::path>().string();
  else throw InvalidInput("skeleton: expected a Skeleton, a skeleton file's path, \"auto\" or \"rig\"");
  if (!a.skeleton && a.spec.empty()) throw InvalidInput("skeleton: an empty path");
  return a;
}
// Its Skeleton: as given, loaded, or extracted with `flow` (extraction_options' default
// flow, made with the GIL held: "auto" then stops on Ctrl-C).
// With the MeshFile the mesh came from (deform(read_mesh(...))), "rig" is its rig's skeleton.
Skeleton skeleton_of(const SkeletonArgument& a, const Mesh& mesh, const SkeletonExtractionOptions& flow,
                     const MeshFile* file = nullptr) {
  if (a.skeleton) return *a.skeleton;
  return file ? load_or_extract_skeleton(a.spec, *file, flow) : load_or_extract_skeleton(a.spec, mesh, flow);
}

// ConstraintSet.write, Skeleton.write: the JSON that to_json() gives, through the atomic
// writer of every output (which checks the folder first).
const char* const kJsonWriteDoc =
    "Writes to_json() to path (read back by the matching read_ function): IoError naming the file and why\n"
    "(its folder is missing or not writable, the disk is full); atomic, a temporary file renamed into\n"
    "place, so a failure leaves the file that was there as it was.";

bool uses_bones(const ConstraintSet& set) {
  for (const ConstraintGroup& g : set.groups)
    if (!g.select.bones.empty() || (g.motion && g.motion->rotate && !g.motion->rotate->center_bone.empty())) return true;
  return false;
}

// `file` (may be null) is the MeshFile that `mesh` came from: its rig serves the bone selectors.
ResolvedConstraints resolve(const py::object& constraints, const Mesh& mesh, const MeshFile* file) {
  if (py::isinstance<ResolvedConstraints>(constraints)) return constraints.cast<ResolvedConstraints>();
  ConstraintSet set;
  if (py::isinstance<ConstraintSet>(constraints)) set = constraints.cast<ConstraintSet>();
  else if (is_path(constraints)) set = read_constraints(constraints.cast<std::filesystem::path>());
  else
    throw InvalidInput("constraints: expected a ConstraintSet, a ResolvedConstraints or the path of a constraints file");
  // Messages name the file the set was read from (its source), or "constraints".
  const std::string what = set.source.empty() ? "constraints" : set.source;
  if (file) return resolve_constraints(set, *file, what);
  if (uses_bones(set))  // the library's "no rig" error, with what to do about it in Python
    throw InvalidInput(what + ": the constraints name bones, and a Mesh has no rig: pass the MeshFile that "
                       "read_mesh() returned (deform(read_mesh(path), ...)), not its .mesh");
  return resolve_constraints(set, mesh.V, what);
}

// A number for a repr: %g's 6 significant digits.
std::string figure(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

std::string plural(size_t n, const std::string& noun) { return std::to_string(n) + " " + noun + (n == 1 ? "" : "s"); }
// A repr's volume error: "none" where the rest mesh encloses no volume.
std::string volume_error_text(const DeformationErrors& e) { return e.volume_defined ? figure(e.volume_error) : "none"; }
std::string vertices_text(Eigen::Index n) { return std::to_string(n) + (n == 1 ? " vertex" : " vertices"); }

// A DeformationMeter with its mesh's vertex count, for the check of U that
// measure_deformation and the other functions make.
struct PyMeter {
  DeformationMeter meter;
  Eigen::Index vertex_count;
};

// measure_deformation()'s and DeformationMeter.measure()'s arguments: U one row per vertex
// and finite, then the constrained vertices and their targets (both or neither).
struct MeasureArguments {
  Eigen::MatrixX3d U, targets;
  std::vector<int> vertices;
};
MeasureArguments measure_arguments(Eigen::Index vertex_count, const py::object& U, const py::object& vertices, const py::object& targets) {
  MeasureArguments a;
  a.U = vertex_positions(U, "U", vertex_count);
  if (vertices.is_none() != targets.is_none()) throw InvalidInput("vertices and targets: give both (the handle error) or neither");
  if (!vertices.is_none()) a.vertices = indices(vertices, "vertices"), a.targets = positions(targets, "targets");
  return a;
}

#define SKELARAP_MEASURE_ARGS_DOC                                                                  \
  "  U: the deformed positions (N x 3, finite), as solve() returns them\n"                          \
  "  vertices, targets: the constrained vertices and their targets (k x 3), for handle_error (0 without)\n"

void register_exceptions(py::module_& m) {
  // Python classes made here (not py::register_exception) for the second bases.
  auto make = [&](const char* name, const py::object& bases, const char* doc) {
    PyObject* type = PyErr_NewExceptionWithDoc((std::string("skelarap.") + name).c_str(), doc, bases.ptr(), nullptr);
    if (!type) throw py::error_already_set();
    m.attr(name) = py::reinterpret_steal<py::object>(type);
    return type;  // the module keeps the reference
  };
  static PyObject* error = make("Error", py::reinterpret_borrow<py::object>(PyExc_RuntimeError), "Base class of skelarap's errors.");
  const py::object error_only = py::reinterpret_borrow<py::object>(error);
  auto and_ = [&](PyObject* second) { return py::make_tuple(error_only, py::handle(second)); };
  static PyObject* invalid_input =
      make("InvalidInput", and_(PyExc_ValueError), "Malformed or inconsistent input (the message names the element at fault).");
  static PyObject* io_error = make("IoError", and_(PyExc_OSError), "A file could not be read or written.");
  static PyObject* mesh_error = make("MeshError", error_only, "The mesh cannot be used for this (e.g. a volume on an open mesh).");
  static PyObject* solver_error = make("SolverError", error_only, "A factorization or solve failed.");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InvalidInput& e) {
      PyErr_SetString(invalid_input, e.what());
    } catch (const IoError& e) {
      PyErr_SetString(io_error, e.what());
    } catch (const MeshError& e) {
      PyErr_SetString(mesh_error, e.what());
    } catch (const SolverError& e) {
      PyErr_SetString(solver_error, e.what());
    } catch (const Error& e) {
      PyErr_SetString(error, e.what());
    }
  });
}

}  // namespace

PYBIND11_MODULE(skelarap, m) {
  m.doc() = "skelarap: volume-preserving shape deformation of triangle meshes (LSE, ARAP, skeleton-ARAP)";
  m.attr("__version__") = "0.1.0";
  register_exceptions(m);
  // The interpreter's main thread, which need not be the importing one.
  main_thread_ident = py::module_::import("threading").attr("main_thread")().attr("ident").cast<unsigned long>();

  // Classes that signatures name (returned or taken before their own definitions below),
  // registered first so that help() shows skelarap.Skeleton, not skelarap::Skeleton.
  py::class_<Skeleton> skeleton_class(m, "Skeleton", "Joints (J x 3) and bones (pairs of joint indices): a chain or a tree.");
  py::class_<ResolvedConstraints> resolved_class(m, "ResolvedConstraints",
                                                 "Constrained vertices and their targets (k x 3): ConstraintSet.resolve's (sorted), or\n"
                                                 "ResolvedConstraints(vertices, targets) in code (in the order given).");
  py::class_<DeformationErrors> errors_class(m, "DeformationErrors",
                                             "The figures of a deformation (measure_deformation, DeformationMeter.measure):\n"
                                             "the report's volume, edge and handle error and folded edges.");

  // --- meshes ---------------------------------------------------------------------
  py::class_<Mesh>(m, "Mesh",
                   "A triangle mesh: V (n x 3 float64 positions), F (m x 3 int32 corner indices).\n"
                   "Setting V or F checks that array alone (set V, then F); what takes the mesh checks the pair.\n"
                   "V and F read as read-only copies: edit a copy (V = mesh.V.copy()) and set it back (mesh.V = V).")
      .def(py::init(&make_mesh), py::arg("V"), py::arg("F"))
      .def_property("V", [](const Mesh& s) { return read_only_copy(s.V); }, [](Mesh& s, const py::object& V) { s.V = positions(V, "V"); },
                    "n x 3 vertex positions (a read-only copy: set the whole array, mesh.V = V)")
      .def_property("F", [](const Mesh& s) { return read_only_copy(s.F); }, [](Mesh& s, const py::object& F) { s.F = triangles(F, "F"); },
                    "m x 3 triangles, rows of vertex indices (a read-only copy: set the whole array, mesh.F = F)")
      .def_property_readonly("vertex_count", &Mesh::vertex_count, "n, the rows of V")
      .def_property_readonly("face_count", &Mesh::face_count, "m, the rows of F")
      .def("__repr__", [](const Mesh& s) {
        return "<skelarap.Mesh " + vertices_text(s.vertex_count()) + ", " + plural(static_cast<size_t>(s.face_count()), "face") + ">";
      });

  py::class_<MeshFile>(m, "MeshFile", "A mesh as read from a file, with what is needed to write it back as it was.")
      // A copy: through a reference, the Mesh setters would change the file's mesh behind
      // its faces and rig (write, bones, resolve and rig_skeleton read them unchecked).
      .def_property_readonly("mesh", [](const MeshFile& f) { return f.mesh; }, "the triangle mesh read (a copy)")
      .def_property_readonly("V", [](const MeshFile& f) { return read_only_copy(f.mesh.V); }, "mesh.V (read-only)")
      .def_property_readonly("F", [](const MeshFile& f) { return read_only_copy(f.mesh.F); }, "mesh.F (read-only)")
      .def_readonly("warnings", &MeshFile::warnings, "non-fatal notes of the reading (welded vertices, skipped lines)")
      .def_readonly("source", &MeshFile::source, "the file it was read from")
      .def("__repr__", [](const MeshFile& f) {
        std::string s = "<skelarap.MeshFile '" + f.source.filename().string() + "': " + vertices_text(f.mesh.vertex_count()) +
                        ", " + plural(static_cast<size_t>(f.mesh.face_count()), "face");
        if (f.polygons.size() != static_cast<size_t>(f.mesh.face_count())) s += " (" + plural(f.polygons.size(), "polygon") + ")";
        if (const size_t bones = skin_weights(f).bones.size()) s += ", " + plural(bones, "bone");
        if (!f.warnings.empty()) s += ", " + plural(f.warnings.size(), "warning");
        return s + ">";
      })
      .def_property_readonly("bones", [](const MeshFile& f) {
        // name -> (origin, vertices, weights): what the constraints' bone selectors read.
        py::dict bones;
        for (const SkinWeights::Bone& b : skin_weights(f).bones) {
          Eigen::VectorXi vertices(static_cast<Eigen::Index>(b.weights.size()));
          Eigen::VectorXd weights(static_cast<Eigen::Index>(b.weights.size()));
          for (size_t k = 0; k < b.weights.size(); ++k)
            vertices[static_cast<Eigen::Index>(k)] = b.weights[k].first, weights[static_cast<Eigen::Index>(k)] = b.weights[k].second;
          bones[py::str(b.name)] = py::make_tuple(Eigen::Vector3d(b.origin), vertices, weights);
        }
        return bones;
      }, "A rigged scene's bones: name -> (bind-pose origin, vertices, weights); empty without a rig.")
      .def("orient", [](MeshFile& f) {
        const OrientedFaces o = orient_mesh_file(f);
        py::dict j;
        j["reversed_count"] = o.reversed_count, j["turned_parts"] = o.turned_parts, j["notes"] = o.notes;
        return j;
      },
           "Winds the file's faces one way and facing out, in place, as `skelarap convert --orient` does: its\n"
           "polygons turn with their triangles (first corner kept) and their OBJ texture and normal indices, so\n"
           "that write() keeps quads, attributes and groups. Returns a dict of reversed_count, turned_parts and\n"
           "notes. InvalidInput for a scene (convert it to OBJ, PLY or OFF first).")
      .def("write", [](const MeshFile& f, const std::filesystem::path& path, const py::object& V) {
        const Eigen::MatrixX3d X = positions(V, "V");
        // As the CLI checks its outputs: neither the file nor those written with it (a
        // .gltf's .bin) may replace the one it was read from or the files that one reads.
        check_mesh_output_name(path);
        check_run_files(mesh_input_files(f.source), mesh_output_files(path, "output mesh", f));
        // What the format keeps (a .dae's numbering, an .x3d's rig): Python warnings, as the CLI's.
        for (const std::string& note : write_mesh_notes(path, f))
          if (PyErr_WarnEx(PyExc_UserWarning, note.c_str(), 1) < 0) throw py::error_already_set();
        write_mesh(path, f, X);
      }, py::arg("path"), py::arg("V"),
           "Writes the file's faces and attributes with the positions V (format from the extension). Refused\n"
           "(InvalidInput, naming both files) when it or a file written with it (a .gltf's .bin) is the file it\n"
           "was read from or one that file reads (a .gltf's buffers and images). Atomic: a temporary file renamed\n"
           "into place, the .gltf and its .bin all or none; a failure (a missing folder, a full disk, a vertex\n"
           "that is not finite) leaves no part of it and the file that was there as it was.");

  m.def("max_threads", &max_threads,
        "The number of threads the library's parallel loops may use now: every core, or the cap of set_max_threads().");
  m.def("set_max_threads", [](int count) {
    // The module's own cap (a C++ ThreadLimit), replaced by the next call; 0 removes it.
    static std::unique_ptr<ThreadLimit> limit;
    if (count < 0) throw InvalidInput("set_max_threads: must be an integer >= 0 (0: every core), got " + std::to_string(count));
    limit.reset();
    limit = thread_limit_unless_zero(count);
  }, py::arg("count"),
        "Caps the library's worker threads at count for the whole process (1: every loop on the calling thread;\n"
        "0: every core again, the default). The results do not depend on it. oneTBB reads no environment variable\n"
        "for this, as OpenMP reads OMP_NUM_THREADS.");
  m.def("read_mesh", &read_mesh, py::arg("path"),
        "Reads an OBJ, OFF, PLY or STL file, or a scene (glTF, FBX, COLLADA, ...) when have_scene_formats().");
  m.def("have_scene_formats", &have_scene_formats,
        "Whether this build reads and writes scene formats (glTF, FBX, COLLADA, ... through assimp).");
  m.def("write_mesh", py::overload_cast<const std::filesystem::path&, const Mesh&>(&write_mesh), py::arg("path"), py::arg("mesh"),
        "Writes a triangle mesh (format from the extension); a temporary file renamed into place, never a partial file:\n"
        "IoError naming the file and why (its folder is missing or not writable, the disk is full), InvalidInput\n"
        "for a format that is not written or a vertex that is not finite (naming it), the file there kept as it was.");
  m.def("write_line_set", [](const std::filesystem::path& path, const py::object& points, const py::object& segments) {
    write_line_set(path, positions(points, "points"), edge_list(segments, "segments", "segment", "point"));
  }, py::arg("path"), py::arg("points"), py::arg("segments"),
        "Writes points and segments as OBJ v/l lines (path must end in .obj), atomically as write_mesh does.");
  m.def("signed_volume", [](const Mesh& mesh) { return signed_volume(checked(mesh).V, mesh.F); }, py::arg("mesh"),
        "The volume enclosed by the mesh (divergence theorem): positive for a closed, outward-facing surface.");
  m.def("signed_volume", [](const Mesh& mesh, const py::object& V) {
    return signed_volume(vertex_positions(V, "V", checked(mesh).V.rows()), mesh.F);
  }, py::arg("mesh"), py::arg("V"), "The volume enclosed by mesh's faces with positions V (N x 3, finite): of a deformation's U.");
  m.def("unique_edges", [](const Mesh& mesh) { return edge_array(unique_edges(checked(mesh).F)); }, py::arg("mesh"),
        "The mesh's undirected edges (k x 2, a < b), sorted.");
  // Not checked: it is for bad meshes, and it reports the faces with an index out of range
  // and leaves them out of every other count.
  m.def("diagnose_mesh", [](const Mesh& mesh) {
    const Mesh copy = mesh;  // diagnosed without the GIL
    MeshDiagnostics d;
    {
      py::gil_scoped_release release;
      d = diagnose_mesh(copy);
    }
    py::dict j;
    j["vertices"] = d.vertices, j["faces"] = d.faces, j["edges"] = d.edges, j["components"] = d.components;
    j["boundary_edges"] = d.boundary_edges, j["boundary_loops"] = d.boundary_loops;
    j["non_manifold_edges"] = d.non_manifold_edges, j["non_manifold_vertices"] = d.non_manifold_vertices;
    j["degenerate_faces"] = d.degenerate_faces, j["duplicate_faces"] = d.duplicate_faces;
    j["unreferenced_vertices"] = d.unreferenced_vertices, j["coincident_vertices"] = d.coincident_vertices;
    j["closed"] = d.closed, j["manifold"] = d.manifold;
    if (d.closed) j["volume"] = d.volume;
    py::dict lengths;
    lengths["mean"] = d.mean_edge_length, lengths["median"] = d.median_edge_length;
    lengths["longest"] = d.longest_edge_length, lengths["longest_edge"] = std::vector<int>{d.longest_edge[0], d.longest_edge[1]};
    j["edge_length"] = lengths;
    j["problems"] = d.problems;
    return j;
  }, py::arg("mesh"),
        "Takes a Mesh (not a file) and returns a dict of its counts, topology, volume and problems: vertices,\n"
        "faces, edges, edge_length (mean, median, longest, longest_edge: of the edges with finite ends; a mean\n"
        "far above the median says a few long edges inflate the default skeleton spacing), components,\n"
        "boundary_edges, boundary_loops, non_manifold_edges, non_manifold_vertices,\n"
        "degenerate_faces, duplicate_faces, unreferenced_vertices, coincident_vertices, closed, manifold, volume\n"
        "(only when closed), problems: the keys of `skelarap info --json` that describe the surface (not its\n"
        "file, polygons, warnings, bones, bbox_min or bbox_max).");

  m.def("orient_faces", [](const Mesh& mesh) {
    const Mesh copy = checked(mesh);  // oriented without the GIL
    OrientedFaces o;
    {
      py::gil_scoped_release release;
      o = orient_faces(copy);
    }
    py::dict j;
    j["F"] = o.F;
    j["reversed"] = std::vector<bool>(o.reversed.begin(), o.reversed.end());
    j["reversed_count"] = o.reversed_count, j["turned_parts"] = o.turned_parts, j["notes"] = o.notes;
    return j;
  }, py::arg("mesh"),
        "The faces wound one way and facing out: a dict of F (the mesh's faces in their order, some turned as\n"
        "(a, b, c) -> (a, c, b); the triangles `skelarap convert --orient` writes, whose polygons read back may\n"
        "come in another order), reversed (per face), reversed_count, turned_parts (closed parts turned whole:\n"
        "inside-out ones) and notes (what was left as it was: one-sided patches, open parts). MeshFile.orient()\n"
        "turns a file's polygons, to write them.");

  // The generators check their parameters (shapes.h): InvalidInput naming the one at fault.
  m.def("make_capsule", &make_capsule, py::arg("radius") = 1.0, py::arg("length") = 8.0, py::arg("segments") = 32, py::arg("rings") = 64,
        "A closed capsule along +z: a cylinder of radius from z = 0 to length, capped by hemispheres; segments\n"
        "around, rings along the cylinder. radius, length > 0 (finite), segments >= 3, rings >= 1.");
  m.def("capsule_skeleton", &capsule_skeleton, py::arg("length") = 8.0,
        "The capsule's skeleton: one bone from (0, 0, 0) to (0, 0, length); length > 0 (finite).");
  m.def("make_cactus", &make_cactus, py::arg("resolution") = 12,
        "A closed branched shape (a trunk and two arms); resolution >= 4 grid cells across the trunk.");
  m.def("cactus_skeleton", &cactus_skeleton, "The cactus's branched skeleton: 8 joints, 7 bones.");
  m.def("make_sphere", &make_sphere, py::arg("radius") = 1.0, py::arg("segments") = 32, py::arg("rings") = 16,
        "A UV sphere about the origin: segments around the z axis, rings bands from pole to pole.\n"
        "radius > 0 (finite), segments >= 3, rings >= 2.");
  m.def("make_icosphere", &make_icosphere, py::arg("radius") = 1.0, py::arg("levels") = 2,
        "An icosahedron subdivided levels times onto the sphere (20 x 4^levels faces); radius > 0, levels 0 to 13.");
  m.def("make_grid", &make_grid, py::arg("n") = 10,
        "A flat open grid, [0, 1]^2 in the xy-plane, of n x n quads (no enclosed volume); n >= 1.");

  // --- constraints ------------------------------------------------------------------
  py::class_<ConstraintSet>(m, "ConstraintSet",
                            "Groups of anchors and handles, as in a constraints JSON file: read_constraints(path),\n"
                            "parse_constraints(text), or ConstraintSet(dict) from a dict of that JSON's form.")
      .def(py::init([](const py::dict& groups) {
        // json.dumps writes NaN and inf as bare words that no JSON reader takes: the
        // message pointed at a column of text the caller never wrote.
        // Named as the file reader names a group's elements.
        std::optional<std::string> where;
        if (groups.contains("groups") && py::isinstance<py::list>(groups["groups"])) {
          size_t g = 0;
          for (const auto& group : groups["groups"].cast<py::list>()) {
            std::string label = "group " + std::to_string(g++);
            if (py::isinstance<py::dict>(group) && group.cast<py::dict>().contains("name") && py::isinstance<py::str>(group["name"]))
              label = group["name"].cast<std::string>();
            if ((where = first_non_finite(group, "group \"" + label + "\""))) break;
          }
        }
        if (!where) where = first_non_finite(groups, "");
        if (where) throw InvalidInput("constraints: " + *where + " is not a finite number");
        // numpy arrays and scalars (np.flatnonzero's indices, np.int64) as lists and numbers
        const py::cpp_function plain([](const py::handle& o) -> py::object {
          if (py::hasattr(o, "tolist")) return o.attr("tolist")();
          throw py::type_error("constraints: " + std::string(py::str(py::type::handle_of(o).attr("__name__"))) + " is not a JSON value");
        });
        const std::string text = py::module_::import("json").attr("dumps")(groups, py::arg("default") = plain).cast<std::string>();
        return parse_constraints(text, "constraints");
      }), py::arg("groups"),
           "From a dict of the JSON file's form, numpy arrays and numbers allowed, e.g.\n"
           "  ConstraintSet({\"groups\": [{\"name\": \"base\", \"select\": {\"vertices\": np.flatnonzero(V[:, 2] < 0)}},\n"
           "                 {\"name\": \"top\", \"select\": {\"box\": {\"min\": [-2, -2, 8], \"max\": [2, 2, 10]}},\n"
           "                  \"translate\": [5, 0, -3]}]})\n"
           "InvalidInput naming the group at fault, as for a file.")
      .def("to_dict", [](const ConstraintSet& c) { return py::module_::import("json").attr("loads")(constraints_to_json(c)); },
           "The dict of to_json(): ConstraintSet(c.to_dict()) is c.")
      .def("__repr__", [](const ConstraintSet& c) {
        std::string s = "<skelarap.ConstraintSet " + plural(c.groups.size(), "group");
        for (size_t k = 0; k < c.groups.size(); ++k) {
          s += k ? ", " : ": ";
          if (c.groups[k].name.empty()) s += '#', s += std::to_string(k);
          else s += c.groups[k].name;
          if (!c.groups[k].motion) s += " (anchor)";
        }
        return s + ">";
      })
      .def("resolve", [](const ConstraintSet& c, const Mesh& mesh) { return resolve(py::cast(c), checked(mesh), nullptr); }, py::arg("mesh"),
           "The constrained vertices of mesh and their targets.")
      .def("resolve", [](const ConstraintSet& c, const MeshFile& file) { return resolve_constraints(c, file); },
           py::arg("mesh_file"), "The same for a file read by read_mesh, whose rig serves the bone selectors.")
      .def("to_json", &constraints_to_json, "The JSON text of a constraints file (parse_constraints reads it back).")
      .def("write", [](const ConstraintSet& c, const std::filesystem::path& path) {
             check_json_output_name(path, "constraints");  // (the CLI's and the viewer's rule: JSON under c.obj passed for a mesh)
             write_text_file_atomically(path, constraints_to_json(c));
           },
           py::arg("path"), kJsonWriteDoc)
      .def_readonly("source", &ConstraintSet::source,
                    "the file it was read from (or parse_constraints's what), which resolve's messages name")
      .def_property_readonly("group_names", [](const ConstraintSet& c) {
        std::vector<std::string> names;
        for (const auto& g : c.groups) names.push_back(g.name);
        return names;
      }, "the groups' names, in order (ResolvedConstraints.group indexes them)");
  m.def("read_constraints", &read_constraints, py::arg("path"),
        "Reads a constraints JSON file (docs/cli.md, File formats): IoError if unreadable, InvalidInput naming the\n"
        "file and the group at fault if malformed.");
  m.def("parse_constraints", &parse_constraints, py::arg("json_text"), py::arg("what") = "constraints",
        "A ConstraintSet from the JSON text of a constraints file; errors name `what` and the group at fault.");

  resolved_class
      .def(py::init([](const py::object& vertices, const py::object& targets) {
        ResolvedConstraints r;
        r.vertices = indices(vertices, "vertices");
        r.targets = positions(targets, "targets");
        if (static_cast<Eigen::Index>(r.vertices.size()) != r.targets.rows())
          throw InvalidInput("constraints: " + std::to_string(r.vertices.size()) + " vertices but " + std::to_string(r.targets.rows()) + " targets");
        return r;
      }), py::arg("vertices"), py::arg("targets"))
      .def_readonly("vertices", &ResolvedConstraints::vertices, "the constrained vertices (sorted when resolved from a ConstraintSet, else as given)")
      .def_readonly("targets", &ResolvedConstraints::targets, "their targets, k x 3")
      .def_readonly("group", &ResolvedConstraints::group, "the group of each constrained vertex (empty when built from arrays)")
      .def_readonly("group_sizes", &ResolvedConstraints::group_sizes, "the vertices each group selected")
      .def("__repr__", [](const ResolvedConstraints& r) {
        std::string s = "<skelarap.ResolvedConstraints " + (std::to_string(r.vertices.size()) + (r.vertices.size() == 1 ? " constrained vertex" : " constrained vertices"));
        if (!r.group_sizes.empty()) s += " in " + plural(r.group_sizes.size(), "group");
        return s + ">";
      });

  // --- skeletons --------------------------------------------------------------------
  skeleton_class
      .def(py::init([](const py::object& joints, const py::object& bones) {
        Skeleton s{positions(joints, "joints"), edge_list(bones, "bones", "bone", "joint")};
        validate_skeleton(s, "skeleton");
        return s;
      }), py::arg("joints"), py::arg("bones"),
           "joints: J x 3 finite positions; bones: k x 2 integer joint indices (at least one bone, none of zero\n"
           "length, none repeated). Used by deform(skeleton=...) and correlate_skeleton.")
      .def_readonly("joints", &Skeleton::joints, "J x 3 joint positions")
      .def_property_readonly("bones", [](const Skeleton& s) { return read_only(edge_array(s.bones)); }, "k x 2 joint indices")
      .def("__repr__", [](const Skeleton& s) {
        return "<skelarap.Skeleton " + plural(static_cast<size_t>(s.joints.rows()), "joint") + ", " + plural(s.bones.size(), "bone") + ">";
      })
      .def("to_json", &skeleton_json, "The JSON text of a skeleton file (parse_skeleton reads it back).")
      .def("write", [](const Skeleton& k, const std::filesystem::path& path) {
             check_json_output_name(path, "skeleton");
             write_text_file_atomically(path, skeleton_json(k));
           },
           py::arg("path"), kJsonWriteDoc);
  m.def("read_skeleton", &read_skeleton, py::arg("path"),
        "Reads a skeleton JSON file, {\"joints\": [[x, y, z], ...], \"bones\": [[i, j], ...]}: IoError if unreadable,\n"
        "InvalidInput naming the file and the joint or bone at fault if malformed.");
  m.def("parse_skeleton", &parse_skeleton, py::arg("json_text"), py::arg("what") = "skeleton",
        "A Skeleton from the JSON text of a skeleton file; errors name `what` and the joint or bone at fault.");
  m.def("skeleton_extraction_available", &skeleton_extraction_available,
        "Whether this build has extract_skeleton (and skeleton=\"auto\"): CGAL was found.");
  // The functions that release the GIL take their mesh (and skeleton) by value: a copy,
  // made with the GIL held, that another thread cannot free by assigning mesh.V.
  m.def("extract_skeleton", [](Mesh mesh, double simplify, double prune, const py::object& progress) {
    validate_mesh(mesh, "mesh");
    const SkeletonExtractionOptions o = extraction_options(simplify, prune, progress);
    py::gil_scoped_release release;
    return extract_skeleton(mesh, o);
  }, py::arg("mesh"), py::arg("simplify") = SkeletonExtractionOptions{}.simplify, py::arg("prune") = SkeletonExtractionOptions{}.prune,
        py::arg("progress") = py::none(),
        "A skeleton from CGAL's mean curvature flow, reduced to few bones (closed manifold meshes).\n"
        "  progress: None, or called after every step of the flow as progress(steps); an exception it raises\n"
        "      stops the extraction and reaches the caller (Ctrl-C stops it too: some seconds at 100k faces)");
  m.def("rig_skeleton", &rig_skeleton, py::arg("mesh_file"),
        "The skeleton of a rigged scene read by read_mesh (glTF skins, FBX and COLLADA bones): a joint per bone\n"
        "at its bind-pose origin, bones to the parent bone; coincident joints merged.");

  py::class_<SkeletonEdges>(m, "SkeletonEdges", "Skeleton points and the skeleton edges joining them to surface vertices.")
      .def_readonly("points", &SkeletonEdges::points, "S x 3 rest positions of the skeleton points")
      .def_readonly("point_bone", &SkeletonEdges::point_bone, "the bone of each point")
      .def_readonly("point_joint", &SkeletonEdges::point_joint, "the joint of each joint point, -1 for a point on a bone")
      .def_property_readonly("edges", [](const SkeletonEdges& s) {
        std::vector<Edge> e;
        for (const SkeletonEdge& k : s.edges) e.push_back({k.point, k.vertex});
        return read_only(edge_array(e));
      }, "k x 2: (skeleton point, surface vertex)")
      .def_property_readonly("weights", [](const SkeletonEdges& s) {
        Eigen::VectorXd w(static_cast<Eigen::Index>(s.edges.size()));
        for (size_t k = 0; k < s.edges.size(); ++k) w[static_cast<Eigen::Index>(k)] = s.edges[k].weight;
        return read_only_copy(w);
      }, "the clamped fan cotangent weight of every edge")
      .def_property_readonly("axis_edges", [](const SkeletonEdges& s) { return read_only(edge_array(s.axis_edges)); },
                             "pairs of consecutive skeleton points (two-way coupling's axis edges)")
      .def_readonly("dropped_points", &SkeletonEdges::dropped_points, "points dropped, for any reason: outside the surface, near a joint (the joint rule), fewer than 3 fan vertices, a fan not star-shaped, too many weights clamped (the warnings give the counts)")
      .def_readonly("clamped_weights", &SkeletonEdges::clamped_weights, "kept edges whose weight was clamped")
      .def_readonly("spacing", &SkeletonEdges::spacing, "the point spacing along the bones")
      .def_readonly("warnings", &SkeletonEdges::warnings, "notes of the correlation (dropped points, joints outside, a spacing taken shorter)")
      .def("__repr__", [](const SkeletonEdges& s) {
        return "<skelarap.SkeletonEdges " + plural(static_cast<size_t>(s.points.rows()), "point") + ", " +
               plural(s.edges.size(), "edge") + ", spacing " + figure(s.spacing) +
               (s.dropped_points ? ", " + std::to_string(s.dropped_points) + " dropped" : "") + ">";
      });
  m.def("correlate_skeleton", [](Mesh mesh, Skeleton skeleton, double spacing, int rays, double spacing_factor, bool joint_points) {
    const SkeletonOptions o = skeleton_options(spacing, rays, spacing_factor, joint_points);
    py::gil_scoped_release release;
    return correlate_skeleton(mesh, skeleton, o);
  }, py::arg("mesh"), py::arg("skeleton"), py::arg("spacing") = SkeletonOptions{}.spacing, py::arg("rays") = SkeletonOptions{}.rays,
        py::arg("spacing_factor") = SkeletonOptions{}.spacing_factor, py::arg("joint_points") = SkeletonOptions{}.joint_points,
        "Samples skeleton points along the bones and joins each to the surface by ray casting: the SkeletonEdges\n"
        "of Deformer(mesh, edges, method=\"skeleton-arap\").\n" SKELARAP_SKELETON_ARGS_DOC);

  // --- measures ---------------------------------------------------------------------
  // The volume figures are None where the rest mesh encloses no volume (the report's null).
  const auto volume_figure = [](const DeformationErrors& e, double x) { return e.volume_defined ? py::object(py::float_(x)) : py::none(); };
  errors_class
      .def_readonly("volume_defined", &DeformationErrors::volume_defined,
                    "False when the rest mesh encloses no volume (open, flat or collapsed): the volume figures are None")
      .def_property_readonly("volume_rest", [=](const DeformationErrors& e) { return volume_figure(e, e.volume_rest); },
                             "the signed volume of the rest shape (None: volume_defined is False)")
      .def_property_readonly("volume", [=](const DeformationErrors& e) { return volume_figure(e, e.volume); },
                             "the signed volume of the deformed shape (None: volume_defined is False)")
      .def_property_readonly("volume_error", [=](const DeformationErrors& e) { return volume_figure(e, e.volume_error); },
                             "|volume - volume_rest| / |volume_rest| (None: volume_defined is False)")
      .def_readonly("edge_error", &DeformationErrors::edge_error, "RMS relative change of the edge lengths")
      .def_readonly("handle_error", &DeformationErrors::handle_error, "max distance of a constrained vertex from its target")
      .def_property_readonly("folded_edges", [](const DeformationErrors& e) { return e.folded.count; },
                             "edges where the surface folds (normals turned > 90 degrees further apart than at rest)")
      .def_property_readonly("first_folded_edge", [](const DeformationErrors& e) { return py::make_tuple(e.folded.first[0], e.folded.first[1]); },
                             "the folded edge of smallest vertex indices, (-1, -1) when none")
      .def("__repr__", [](const DeformationErrors& e) {
        return "<skelarap.DeformationErrors volume error " + volume_error_text(e) +
               ", edge error " + figure(e.edge_error) +
               ", handle error " + figure(e.handle_error) + ", " + plural(static_cast<size_t>(e.folded.count), "folded edge") + ">";
      });
  m.def("measure_deformation", [](const Mesh& mesh, const py::object& U, const py::object& vertices, const py::object& targets) {
    const MeasureArguments a = measure_arguments(checked(mesh).V.rows(), U, vertices, targets);
    Mesh rest = mesh;  // a copy, as the GIL is let go
    py::gil_scoped_release release;
    return measure_deformation(rest, a.U, a.vertices, a.targets);
  }, py::arg("mesh"), py::arg("U"), py::arg("vertices") = py::none(), py::arg("targets") = py::none(),
        "The figures of deform()'s report for positions U of mesh (DeformationErrors). For many frames of one\n"
        "mesh, DeformationMeter(mesh).measure(...) gives the same figures faster.\n"
        "  mesh: the rest shape\n" SKELARAP_MEASURE_ARGS_DOC);
  py::class_<PyMeter>(m, "DeformationMeter",
                               "measure_deformation() for many frames of one mesh: its edges, lengths and hinges found once\n"
                               "(about 40x faster a frame at 4,034 vertices); the same figures to the bit.")
      .def(py::init([](const Mesh& mesh) {
             const Mesh rest = checked(mesh);  // a copy: the set-up runs without the GIL
             py::gil_scoped_release release;
             return PyMeter{DeformationMeter(rest), rest.vertex_count()};
           }),
           py::arg("mesh"))
      .def("measure", [](const PyMeter& m, const py::object& U, const py::object& vertices, const py::object& targets) {
        const MeasureArguments a = measure_arguments(m.vertex_count, U, vertices, targets);
        py::gil_scoped_release release;
        return m.meter.measure(a.U, a.vertices, a.targets);
      }, py::arg("U"), py::arg("vertices") = py::none(), py::arg("targets") = py::none(),
           "The DeformationErrors of positions U of the meter's mesh.\n" SKELARAP_MEASURE_ARGS_DOC)
      .def("__repr__", [](const PyMeter& m) { return "<skelarap.DeformationMeter of a mesh of " + vertices_text(m.vertex_count) + ">"; });

  // --- the engine -------------------------------------------------------------------
  py::class_<SolveReport>(m, "SolveReport", "What a solve did (Deformer.solve's second result, DeformResult.solve).")
      .def_readonly("iterations", &SolveReport::iterations, "local-global iterations done")
      .def_readonly("energy", &SolveReport::energy, "the energy before each iteration, then the final one")
      .def_readonly("converged", &SolveReport::converged, "stopped on the tolerance")
      .def_readonly("handle_error", &SolveReport::handle_error, "max distance of a constrained vertex from its target")
      .def_readonly("seconds", &SolveReport::seconds, "wall time of the solve")
      .def_readonly("seconds_per_iteration", &SolveReport::seconds_per_iteration, "seconds / iterations")
      .def_readonly("rejected_steps", &SolveReport::rejected_steps, "Anderson steps replaced by the plain step")
      .def_readonly("volume_evaluations", &SolveReport::volume_evaluations,
                    "per-bone volume: evaluations of the region volumes by the multipliers' Newton iteration")
      .def_readonly("continued_history", &SolveReport::continued_history, "Anderson's history carried over from the last solve (a warm start continuing it: the same targets, from the U it returned)")
      .def_readonly("extrapolations", &SolveReport::extrapolations, "trend extrapolations taken")
      .def_readonly("extrapolation_trials", &SolveReport::extrapolation_trials,
                    "local steps spent by the trend extrapolation (taken or not)")
      .def("__repr__", [](const SolveReport& r) {
        return "<skelarap.SolveReport " + plural(static_cast<size_t>(r.iterations), "iteration") +
               (r.converged ? " (converged)" : "") + ", energy " + (r.energy.empty() ? "-" : figure(r.energy.back())) +
               ", handle error " + figure(r.handle_error) + ", " + figure(1e3 * r.seconds) + " ms>";
      });

  py::class_<PyDeformer>(m, "Deformer",
                         "Precompute once (weights, factorization), then solve() per frame: the interactive use.\n"
                         "Deformer(mesh, skeleton_edges=None, method='arap', ...); set_constraints(vertices); "
                         "solve(targets, U=None, iterations=10) -> (U, SolveReport).\n"
                         "Calls on one Deformer from several threads take turns (a lock per Deformer).")
      .def(py::init([](const Mesh& mesh, const SkeletonEdges* skeleton_edges, const py::object& skeleton, double spacing, int rays,
                       double spacing_factor, bool joint_points, const std::string& method, const std::string& weights,
                       const std::string& global_step, double constraint_weight, const std::string& coupling, double skeleton_weight,
                       double fan_normalization, double axis_weight, double poisson_ratio, int fan_refresh, double knot_spacing,
                       const std::string& volume, double volume_scale, int volume_refresh, bool volume_lag,
                       const std::string& initial_guess, const std::string& free_components) {
        const DeformOptions o = method_options(method, weights, global_step, constraint_weight, coupling, skeleton_weight,
                                               fan_normalization, axis_weight, poisson_ratio, fan_refresh, knot_spacing, volume, volume_scale, volume_refresh, volume_lag, initial_guess,
                                               free_components);
        const SkeletonOptions so_skeleton = skeleton_options(spacing, rays, spacing_factor, joint_points);
        SkeletonArgument skeleton_given = skeleton_argument(skeleton);
        if (skeleton_edges && skeleton_given.given())
          throw InvalidInput("skeleton_edges and skeleton: give one (skeleton_edges are a skeleton already correlated)");
        std::vector<std::string> notes;
        const bool uses_skeleton = o.method == Method::SkeletonArap;
        if (skeleton_edges && !uses_skeleton) notes.push_back("skeleton_edges are not used: only method=\"skeleton-arap\" uses a skeleton");
        if (skeleton_given.given() && !uses_skeleton) {
          notes.push_back(skeleton_given.name() + " is not used: only method=\"skeleton-arap\" uses a skeleton");
          skeleton_given = {};
        }
        if (uses_skeleton && !skeleton_edges && !skeleton_given.given()) throw InvalidInput(kSkeletonNeeded);
        for (std::string& w : unused_keyword_warnings(o, SolveOptions{}, so_skeleton)) notes.push_back(std::move(w));
        // The correlation's options are skeleton='s (skeleton_edges are correlated already).
        const SkeletonOptions defaults;
        if (skeleton_edges && uses_skeleton &&
            (so_skeleton.spacing != defaults.spacing || so_skeleton.rays != defaults.rays ||
             so_skeleton.spacing_factor != defaults.spacing_factor || so_skeleton.joint_points != defaults.joint_points))
          notes.push_back("spacing, rays, spacing_factor and joint_points are not used with skeleton_edges: "
                          "they are correlated already (correlate_skeleton takes them)");
        std::optional<SkeletonEdges> edges;  // those the deformer is set up with
        const SkeletonExtractionOptions flow = default_extraction_options();
        // The set-up runs without the GIL, on a copy of the mesh: read in place, the mesh
        // that another thread was assigning V and F to crashed the extraction, or the
        // correlation saw another mesh's vertices.
        const Mesh rest = mesh;
        std::unique_ptr<PyDeformer> d;
        {
          py::gil_scoped_release release;
          if (skeleton_given.given()) {
            edges = correlate_skeleton(rest, skeleton_of(skeleton_given, rest, flow), so_skeleton);
            notes.insert(notes.end(), edges->warnings.begin(), edges->warnings.end());
          } else if (skeleton_edges && uses_skeleton) {
            edges = *skeleton_edges;
          }
          // The deformer copies what it needs of the skeleton edges (and ignores them but for skeleton-arap).
          d = std::make_unique<PyDeformer>(rest, o, edges ? &*edges : skeleton_edges);
        }
        d->skeleton_edges = std::move(edges);
        d->notes = std::move(notes);
        return d;
      }), py::arg("mesh"), py::arg("skeleton_edges") = nullptr, py::arg("skeleton") = py::none(),
           py::arg("spacing") = SkeletonOptions{}.spacing, py::arg("rays") = SkeletonOptions{}.rays,
           py::arg("spacing_factor") = SkeletonOptions{}.spacing_factor, py::arg("joint_points") = SkeletonOptions{}.joint_points,
           SKELARAP_METHOD_ARGS,
           "Sets up the deformation of mesh (its weights and skeleton edges; set_constraints factors).\n"
           "  mesh: the rest shape\n"
           "  skeleton_edges: SkeletonEdges of correlate_skeleton(mesh, ...), for skeleton-arap (a warning otherwise)\n"
           "  skeleton: or, as deform() takes it, a Skeleton, a skeleton file's path, or \"auto\" (extract_skeleton),\n"
           "      correlated here with the options below (Deformer.skeleton_edges then has the result)\n"
           SKELARAP_SKELETON_ARGS_DOC SKELARAP_METHOD_ARGS_DOC)
      .def("set_constraints", [](PyDeformer& d, const py::object& vertices) {
        const std::vector<int> v = indices(vertices, "vertices");
        d.locked([&](Deformer& x) { x.set_constraints(v); });
      }, py::arg("vertices"), "The constrained vertices (the targets of solve() follow their order); factors the system.\n"
                               "A later call reuses the first one's fill-reducing order where it can, so the same constraints\n"
                               "after others can round differently (about 1e-12 relative) from a fresh Deformer's.")
      .def_property_readonly("warnings", [](PyDeformer& d) {
        std::vector<std::string> all = d.notes;
        const std::vector<std::string> last = d.locked([](Deformer& x) { return x.warnings(); });
        all.insert(all.end(), last.begin(), last.end());
        return all;
      }, "Notes: skeleton edges given but not used, then those of the last set_constraints (the components\n"
         "without a constraint that follow the nearest part, a least-squares solve that round-off takes visibly off).")
      .def("solve", [](PyDeformer& d, const py::object& targets, const py::object& U, int iterations, double tolerance, int anderson,
                       const py::object& progress) {
        const Eigen::MatrixX3d T = positions(targets, "targets");
        SolveOptions so = solve_options(iterations, tolerance, anderson);
        Eigen::MatrixX3d X;
        if (!U.is_none()) {
          X = vertex_positions(U, "U", d.deformer.vertex_count());  // fixed at construction: no lock needed
          so.warm_start = true;
        }
        SolveProgress seen;
        add_progress(so, progress, seen);
        const SolveReport report = interruptible(seen, [&] { return d.locked([&](Deformer& x) { return x.solve(T, X, so); }); });
        return py::make_tuple(X, report);
      }, py::arg("targets"), py::arg("U") = py::none(), py::arg("iterations") = SolveOptions{}.iterations,
           py::arg("tolerance") = SolveOptions{}.tolerance, py::arg("anderson") = SolveOptions{}.anderson_window,
           py::arg("progress") = py::none(),
           "Deforms to the targets (k x 3, in set_constraints' order). U given (N x 3, finite): warm start from it\n"
           "(an editor's last frame); with the same targets and the U the last solve returned, it continues that\n"
           "solve, Anderson's history included (report.continued_history). Returns (U, SolveReport).\n"
           "A volume constraint that cannot be met (every vertex held, a drag beyond the shape's reach) is not\n"
           "reported here: measure U (DeformationMeter(mesh).measure(U).volume) or use deform(), which warns.\n"
           SKELARAP_SOLVE_ARGS_DOC SKELARAP_PROGRESS_ARG_DOC)
      .def_property_readonly("skeleton_edges", [](PyDeformer& d) -> py::object {
        if (!d.skeleton_edges) return py::none();
        return py::cast(*d.skeleton_edges);
      }, "the SkeletonEdges of skeleton-arap (as given, or correlated from skeleton=); None for the other methods")
      .def_property_readonly("skeleton_positions", [](PyDeformer& d) {
        return read_only_copy(d.locked([](Deformer& x) { return Eigen::MatrixX3d(x.skeleton_positions()); }));  // a copy: solve() rewrites it
      }, "Skeleton point positions after the last solve (S x 3; empty without a skeleton).")
      .def("energy", [](PyDeformer& d, const py::object& U) {
        const Eigen::MatrixX3d X = vertex_positions(U, "U", d.deformer.vertex_count());
        return d.locked([&](Deformer& x) { return x.energy(X); });  // energy() uses the deformer's work space
      }, py::arg("U"),
           "The ARAP energy of surface positions U (N x 3, finite), with the current skeleton positions,\n"
           "minimized over the rotations (without the soft constraints' term that SolveReport.energy has).")
      .def("__repr__", [](PyDeformer& d) {
        return d.locked([](Deformer& x) {
          return "<skelarap.Deformer " + to_string(x.options().method) + ", " + vertices_text(x.vertex_count()) +
                 (x.skeleton_point_count() ? ", " + plural(static_cast<size_t>(x.skeleton_point_count()), "skeleton point") : "") +
                 (x.factor_nonzeros() ? "" : ", no constraints set") + ">";
        });
      })
      .def_property_readonly("vertex_count", [](const PyDeformer& d) { return d.deformer.vertex_count(); }, "N, the rest mesh's vertices")
      .def_property_readonly("skeleton_point_count", [](const PyDeformer& d) { return d.deformer.skeleton_point_count(); },
                             "the skeleton points (skeleton-arap; 0 for the other methods)")
      .def_property_readonly("factor_nonzeros", [](PyDeformer& d) { return d.locked([](Deformer& x) { return x.factor_nonzeros(); }); },
                             "entries of the global step's Cholesky factor (0 before set_constraints)")
      .def_property_readonly("least_squares_refinements",
                             [](PyDeformer& d) { return d.locked([](Deformer& x) { return x.least_squares_refinements(); }); },
                             "refinement steps each least-squares solve takes (the normal equations square the weights' "
                             "spread; at the default weights 0 on most meshes; 0 without a least-squares system)")
      .def_property_readonly("solve_parts", [](PyDeformer& d) { return d.locked([](Deformer& x) { return x.solve_parts(); }); },
                             "threads of the global step's triangular solves: 2 when the elimination tree splits, else 1 (0 before set_constraints)")
      .def_property_readonly("solve_part_entries", [](PyDeformer& d) { return d.locked([](Deformer& x) { return x.solve_part_entries(); }); },
                             "factor entries in the solve's two parallel parts and in the separator solved after them, "
                             "[part 0, part 1, separator] ([0, 0, all] when serial; zeros before set_constraints)");

  py::class_<PyDeformResult>(m, "DeformResult", "What deform() returns: U, the report's figures, report() the whole report.")
      .def("__repr__", [](const PyDeformResult& r) {
        return "<skelarap.DeformResult " + vertices_text(r.result.U.rows()) + ", volume error " + volume_error_text(r.result.errors) +
               ", edge error " + figure(r.result.errors.edge_error) + ", " + plural(static_cast<size_t>(r.result.solve.iterations), "iteration") +
               (r.result.all_warnings().empty() ? "" : ", " + plural(r.result.all_warnings().size(), "warning")) + ">";
      })
      .def_property_readonly("U", [](const PyDeformResult& r) { return read_only_copy(r.result.U); }, "the deformed positions, N x 3 (a read-only copy)")
      .def_property_readonly("volume_error", [=](const PyDeformResult& r) { return volume_figure(r.result.errors, r.result.errors.volume_error); },
                             "|V' - V| / |V| (None when the rest mesh encloses no volume)")
      .def_property_readonly("edge_error", [](const PyDeformResult& r) { return r.result.errors.edge_error; },
                             "RMS relative change of the edge lengths")
      .def_property_readonly("handle_error", [](const PyDeformResult& r) { return r.result.errors.handle_error; },
                             "max distance of a constrained vertex from its target")
      .def_property_readonly("folded_edges", [](const PyDeformResult& r) { return r.result.errors.folded.count; },
                             "edges where the surface folds (the report's folded_edges)")
      .def_property_readonly("volume", [=](const PyDeformResult& r) { return volume_figure(r.result.errors, r.result.errors.volume); },
                             "the signed volume of U (None when the rest mesh encloses no volume)")
      .def_property_readonly("volume_rest", [=](const PyDeformResult& r) { return volume_figure(r.result.errors, r.result.errors.volume_rest); },
                             "the signed volume of the rest shape (None when it encloses none)")
      .def_property_readonly("solve", [](const PyDeformResult& r) { return r.result.solve; }, "the SolveReport of the solve")
      .def_property_readonly("setup_seconds", [](const PyDeformResult& r) { return r.result.setup_seconds; },
                             "seconds of the set-up: skeleton correlation, weights, factorization")
      .def_property_readonly("skeleton_edges", [](const PyDeformResult& r) { return r.result.skeleton; },
                             "the SkeletonEdges used (skeleton-arap; empty for the other methods)")
      .def_property_readonly("skeleton_positions", [](const PyDeformResult& r) { return read_only_copy(r.result.skeleton_positions); },
                             "the deformed skeleton points, S x 3 (skeleton-arap; a read-only copy)")
      .def_property_readonly("skeleton_edge_error", [](const PyDeformResult& r) { return r.result.skeleton_edge_error; },
                             "RMS relative length change of the skeleton edges (skeleton-arap)")
      .def_property_readonly("cross_section_area_error", [](const PyDeformResult& r) { return r.result.cross_section_area_error; },
                             "RMS relative change of the cross-section fans' areas (skeleton-arap)")
      .def_property_readonly("volume_target_error", [](const PyDeformResult& r) { return r.result.volume_target_error; },
                             "|volume - target| / |target| of the volume constraint (0 without one)")
      .def_property_readonly("region_volume_errors", [](const PyDeformResult& r) { return r.result.region_volume_errors; },
                             "the relative volume change of each bone region from rest, as volume_error is the whole's\n"
                             "(volume=\"per-bone\"; empty otherwise)")
      .def_property_readonly("region_volume_target_errors", [](const PyDeformResult& r) { return r.result.region_volume_target_errors; },
                             "each bone region's |volume - target| / |target|, as volume_target_error is the whole's\n"
                             "(volume=\"per-bone\"; the same as region_volume_errors at volume_scale 1)")
      .def_property_readonly("warnings", [](const PyDeformResult& r) { return r.result.all_warnings(); },
                             "the run's non-fatal notes (the skeleton correlation's among them)")
      .def("region_volumes", [](const PyDeformResult& r, const py::object& V) {
             require_regions(r, "region_volumes()");
             return region_volumes(r.result.volume_regions, vertex_positions(V, "V", r.result.U.rows()), r.F);
           }, py::arg("V"),
           "The signed volume of each bone region (volume=\"per-bone\") with positions V (N x 3): of the rest mesh,\n"
           "of U, or of a frame of one's own; region_volume_errors compares U's with the rest's.")
      .def("region_surfaces", [](const PyDeformResult& r) {
             require_regions(r, "region_surfaces()");
             std::vector<int> face_region;
             Mesh surfaces = region_surfaces(r.result.volume_regions, r.result.U, r.F, face_region);
             return py::make_tuple(std::move(surfaces), py::array_t<int>(static_cast<py::ssize_t>(face_region.size()), face_region.data()));
           },
           "Each bone region of U as the closed surface whose volume is held (volume=\"per-bone\"): (Mesh, face_region),\n"
           "the mesh U's rows then one apex per cut loop, its faces region by region (the region's faces, then its\n"
           "closing fans), face_region the region of each face (as skelarap deform --volume-regions writes them).")
      .def("report", [](const PyDeformResult& r) { return py::dict(py::module_::import("json").attr("loads")(r.report_json)); },
           "The report as a dict, the JSON object `skelarap deform --report` writes.");

  m.def("deform", [](const py::object& mesh_or_file, const py::object& constraints, const py::object& skeleton, int iterations, double tolerance,
                     int anderson, double spacing, int rays, double spacing_factor, bool joint_points, const std::string& method, const std::string& weights,
                     const std::string& global_step, double constraint_weight, const std::string& coupling, double skeleton_weight,
                     double fan_normalization, double axis_weight, double poisson_ratio, int fan_refresh, double knot_spacing,
                     const std::string& volume, double volume_scale, int volume_refresh, bool volume_lag,
                     const std::string& initial_guess, const std::string& free_components, const py::object& progress, int steps) {
    // A MeshFile (read_mesh) brings its rig for bone selectors. mesh is a copy (see
    // extract_skeleton), checked before the constraints read it.
    std::optional<MeshFile> file;
    if (py::isinstance<MeshFile>(mesh_or_file)) file = mesh_or_file.cast<MeshFile>();
    else if (!py::isinstance<Mesh>(mesh_or_file))
      throw InvalidInput("mesh: expected a Mesh or the MeshFile of read_mesh()");
    Mesh mesh = file ? file->mesh : mesh_or_file.cast<Mesh>();
    validate_mesh(mesh, "mesh");
    const DeformOptions o = method_options(method, weights, global_step, constraint_weight, coupling, skeleton_weight,
                                           fan_normalization, axis_weight, poisson_ratio, fan_refresh, knot_spacing, volume, volume_scale, volume_refresh, volume_lag, initial_guess,
                                           free_components);
    SolveOptions so = solve_options(iterations, tolerance, anderson);
    SolveProgress seen;
    add_progress(so, progress, seen);
    const ResolvedConstraints c = resolve(constraints, mesh, file ? &*file : nullptr);
    // Checked whatever the method: a wrong argument is a mistake even where it is not used.
    SkeletonArgument skeleton_given = skeleton_argument(skeleton);
    std::string unused;  // as the CLI warns of -s without -m skeleton-arap
    if (o.method == Method::SkeletonArap) {
      if (!skeleton_given.given()) throw InvalidInput(kSkeletonNeeded);
    } else if (skeleton_given.given()) {
      unused = skeleton_given.name() + " is not used: only method=\"skeleton-arap\" uses a skeleton";
      skeleton_given = {};  // not read, as the CLI does not read its -s file
    }
    const SkeletonOptions so_skeleton = skeleton_options(spacing, rays, spacing_factor, joint_points);
    const SkeletonExtractionOptions flow = default_extraction_options();
    PyDeformResult r;
    interruptible(seen, [&] {
      py::gil_scoped_release release;
      std::optional<Skeleton> s;
      if (skeleton_given.given()) s = skeleton_of(skeleton_given, mesh, flow, file ? &*file : nullptr);
      DeformSteps stepping;
      stepping.count = steps;
      r.result = deform(mesh, c, o, so, s ? &*s : nullptr, so_skeleton, stepping);
      std::vector<std::string> notes = unused_keyword_warnings(o, so, so_skeleton, steps);
      if (!unused.empty()) notes.insert(notes.begin(), unused);
      r.result.warnings.insert(r.result.warnings.begin(), notes.begin(), notes.end());  // in the report too
      r.report_json = deform_report_json(mesh, o, so, r.result);
      r.F = mesh.F;
      return 0;
    });
    return r;
  }, py::arg("mesh"), py::arg("constraints"), py::arg("skeleton") = py::none(), py::arg("iterations") = SolveOptions{}.iterations,
        py::arg("tolerance") = SolveOptions{}.tolerance, py::arg("anderson") = SolveOptions{}.anderson_window,
        py::arg("spacing") = SkeletonOptions{}.spacing, py::arg("rays") = SkeletonOptions{}.rays,
        py::arg("spacing_factor") = SkeletonOptions{}.spacing_factor, py::arg("joint_points") = SkeletonOptions{}.joint_points,
        SKELARAP_METHOD_ARGS, py::arg("progress") = py::none(),
        py::arg("steps") = DeformSteps{}.count,
        "One deformation, as `skelarap deform` runs it; returns a DeformResult (U, errors, report()).\n"
        "  mesh: the rest shape, a Mesh or the MeshFile of read_mesh() (whose rig serves bone selectors)\n"
        "  constraints: a ConstraintSet, a ResolvedConstraints or a constraints file's path\n"
        "  skeleton: for skeleton-arap (required there; a warning with the other methods): a Skeleton, a\n"
        "      skeleton file's path, \"auto\" (extract_skeleton), or \"rig\" (the rig of a MeshFile from\n"
        "      read_mesh(), as -s rig)\n"
        SKELARAP_SOLVE_ARGS_DOC SKELARAP_SKELETON_ARGS_DOC SKELARAP_METHOD_ARGS_DOC SKELARAP_PROGRESS_ARG_DOC
        "  steps: reach the targets in this many steps of the motions, each `iterations` iterations\n"
        "      warm-started from the last, as a drag does (skelarap deform --steps; a 360 degree turn in one\n"
        "      step is the rest shape)\n");

  m.def("targets_part_way", [](const ResolvedConstraints& c, const py::object& V, double t) { return targets_part_way(c, positions(V, "V"), t); },
        py::arg("constraints"), py::arg("V"), py::arg("t"),
        "The targets a fraction t in [0, 1] of the way: each group's motion by t (its rotation by t x its angle,\n"
        "then t x its translation) for constraints resolved from a ConstraintSet or a file; the straight line\n"
        "from the rest positions V to the targets for a ResolvedConstraints made from arrays. t = 1: the targets.\n"
        "With a Deformer, solve(targets_part_way(c, V, k / n), U) for k = 1..n drags the handles there.");
}
