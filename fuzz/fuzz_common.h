#pragma once
// The harnesses of the fuzz targets (fuzz_<target>.cpp are one-line wrappers), also
// replayed by the test suite on tests/regression_inputs/ (tests/robustness_test.cpp,
// with SKELARAP_FUZZ_CHECKS_THROW defined).
//
// The contract being fuzzed: for any input, the library either succeeds with a
// consistent result or throws a skelarap::Error. Anything else is a finding: a sanitizer
// report, a crash, an escaping exception of another type (libFuzzer reports it as a
// deadly signal), or a violated invariant (FUZZ_CHECK aborts).
//
// Every mesh that reads then goes through what the commands do with it: the `info`
// diagnostics, a write + read round trip in memory (every format), and (small meshes
// only, to keep the executions fast) lse, arap and arap with the volume constraint,
// each checked for finite results, handles on their targets, and the volume refused
// (MeshError) on open meshes. Skeletons are correlated with a small capsule and used by
// skeleton-arap; constraints are resolved on a small capsule and used by lse and arap.

#include "detail/io_common.h"

#include <skelarap/constraints.h>
#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>
#include <skelarap/shapes.h>
#include <skelarap/skeleton.h>
#include <skelarap/threads.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace skelarap::fuzz {

#ifdef SKELARAP_FUZZ_CHECKS_THROW
/// Replaying inputs in the test suite: a violated invariant throws this (not a
/// skelarap::Error, so no harness `catch` swallows it) and the test reports it.
struct InvariantViolated : std::logic_error {
  using std::logic_error::logic_error;
};
[[noreturn]] inline void invariant_failed(const char* condition, const char* file, int line) {
  throw InvariantViolated(std::string(file) + ":" + std::to_string(line) + ": fuzz invariant violated: " + condition);
}
#else
[[noreturn]] inline void invariant_failed(const char* condition, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: fuzz invariant violated: %s\n", file, line, condition);
  std::abort();
}
#endif
#define FUZZ_CHECK(condition) \
  ((condition) ? static_cast<void>(0) : ::skelarap::fuzz::invariant_failed(#condition, __FILE__, __LINE__))

inline std::string_view as_text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

/// Meshes up to this size are also deformed (larger ones only read, diagnosed, round-tripped).
constexpr int max_deformed_vertices = 200;
constexpr int max_deformed_faces = 400;

/// What read_mesh promises about a MeshFile it returns.
inline void check_mesh_file(const MeshFile& file) {
  const Mesh& m = file.mesh;
  FUZZ_CHECK(m.V.rows() > 0 && m.F.rows() > 0);
  FUZZ_CHECK(m.V.allFinite());
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      FUZZ_CHECK(m.F(f, k) >= 0 && m.F(f, k) < m.V.rows());
      FUZZ_CHECK(m.F(f, k) != m.F(f, (k + 1) % 3));
    }
  FUZZ_CHECK(file.triangle_polygon.size() == static_cast<std::size_t>(m.F.rows()));
  std::size_t triangles = 0;
  for (const auto& polygon : file.polygons) {
    FUZZ_CHECK(polygon.size() >= 3);
    triangles += polygon.size() - 2;
    for (int v : polygon) FUZZ_CHECK(v >= 0 && v < m.V.rows());
  }
  FUZZ_CHECK(triangles == static_cast<std::size_t>(m.F.rows()));
  for (int p : file.triangle_polygon) FUZZ_CHECK(p >= 0 && static_cast<std::size_t>(p) < file.polygons.size());
  auto check_attributes = [&](const std::vector<std::vector<int>>& per_polygon, std::size_t count) {
    FUZZ_CHECK(per_polygon.empty() || per_polygon.size() == file.polygons.size());
    for (std::size_t p = 0; p < per_polygon.size(); ++p) {
      FUZZ_CHECK(per_polygon[p].size() == file.polygons[p].size());
      for (int i : per_polygon[p]) FUZZ_CHECK(i >= -1 && (i < 0 || static_cast<std::size_t>(i) < count));
    }
  };
  check_attributes(file.polygon_texcoords, file.texcoords.size());
  check_attributes(file.polygon_normals, file.normals.size());
  FUZZ_CHECK(file.texcoord_dims.size() == file.texcoords.size());
}

/// `skelarap info`: the diagnostics must be self-consistent.
inline void check_diagnostics(const Mesh& m) {
  const MeshDiagnostics d = diagnose_mesh(m);
  FUZZ_CHECK(d.vertices == m.vertex_count() && d.faces == m.face_count());
  FUZZ_CHECK(d.components >= 1 && d.components <= d.vertices);
  FUZZ_CHECK(d.boundary_edges >= 0 && d.boundary_edges <= d.edges);
  FUZZ_CHECK(d.boundary_loops <= d.boundary_edges);
  FUZZ_CHECK(d.closed == (d.boundary_edges == 0 && d.non_manifold_edges == 0));
  FUZZ_CHECK(d.unreferenced_vertices < d.vertices);
  FUZZ_CHECK(std::isfinite(d.volume) || !m.V.allFinite() || m.V.cwiseAbs().maxCoeff() > 1e100);
  // require_closed (the volume constraint's check) agrees with the diagnostics: closed
  // and consistently oriented.
  bool closed = true;
  try {
    require_closed(m, "fuzz");
  } catch (const MeshError&) {
    closed = false;
  }
  FUZZ_CHECK(closed == (d.closed && d.inconsistently_oriented_edges == 0));
}

/// Same polygons and positions (the writers keep the vertex order and the faces).
inline bool same_faces(const MeshFile& a, const MeshFile& b) {
  return a.polygons == b.polygons && a.mesh.V.rows() == b.mesh.V.rows() &&
         (a.mesh.V.array() == b.mesh.V.array()).all();
}

/// Per-corner attribute lists mean the same: an empty list is "all -1" (a file whose
/// only attribute references were collapsed away keeps lists of -1).
inline bool same_corner_attributes(const std::vector<std::vector<int>>& a, const std::vector<std::vector<int>>& b,
                                   const std::vector<std::vector<int>>& polygons) {
  auto at = [](const std::vector<std::vector<int>>& lists, std::size_t p, std::size_t k) {
    return lists.empty() ? -1 : lists[p][k];
  };
  for (std::size_t p = 0; p < polygons.size(); ++p)
    for (std::size_t k = 0; k < polygons[p].size(); ++k)
      if (at(a, p, k) != at(b, p, k)) return false;
  return true;
}

/// The writers' output reads back to the same mesh (OBJ: with its attributes).
inline void check_round_trips(const MeshFile& file) {
  const std::filesystem::path path = "roundtrip";
  const Eigen::MatrixX3d& V = file.mesh.V;
  {
    const MeshFile back = detail::read_obj(detail::format_obj(file, file.polygons, V), path);
    FUZZ_CHECK(same_faces(file, back));
    FUZZ_CHECK(back.texcoords.size() == file.texcoords.size() && back.normals.size() == file.normals.size());
    FUZZ_CHECK(same_corner_attributes(file.polygon_texcoords, back.polygon_texcoords, file.polygons));
    FUZZ_CHECK(same_corner_attributes(file.polygon_normals, back.polygon_normals, file.polygons));
    for (std::size_t t = 0; t < file.texcoords.size(); ++t)
      for (int k = 0; k < file.texcoord_dims[t]; ++k) FUZZ_CHECK(back.texcoords[t][k] == file.texcoords[t][k]);
    for (std::size_t n = 0; n < file.normals.size(); ++n) FUZZ_CHECK(back.normals[n] == file.normals[n]);
  }
  FUZZ_CHECK(same_faces(file, detail::read_off(detail::format_off(file.polygons, V), path)));
  FUZZ_CHECK(same_faces(file, detail::read_ply(detail::format_ply(file.polygons, V), path)));
  // STL stores float corners and welds them: only the triangle count can be compared,
  // and it may shrink (corners that become equal in float), or the write may refuse.
  try {
    const MeshFile back = detail::read_stl(detail::format_stl(file.polygons, V), path);
    FUZZ_CHECK(back.mesh.F.rows() <= file.mesh.F.rows());
  } catch (const Error&) {
  }
}

/// Deforms like `skelarap deform` would: an anchor on every component, one handle.
inline void check_deformations(const Mesh& m) {
  if (m.vertex_count() > max_deformed_vertices || m.face_count() > max_deformed_faces) return;
  const double diagonal = bounding_box_diagonal(m.V);
  if (!std::isfinite(diagonal) || diagonal > 1e100) return;  // beyond any scale that makes sense
  const Components components = connected_components(m.vertex_count(), m.F);
  std::vector<char> referenced(static_cast<std::size_t>(m.vertex_count()), 0);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) referenced[static_cast<std::size_t>(m.F(f, k))] = 1;
  std::vector<char> anchored(static_cast<std::size_t>(components.count), 0);
  std::vector<int> constrained;
  for (int v = 0; v < m.vertex_count(); ++v)
    if (referenced[v] && !anchored[components.of_vertex[v]]) {
      anchored[components.of_vertex[v]] = 1;
      constrained.push_back(v);
    }
  int handle = -1;
  for (int v = m.vertex_count() - 1; v >= 0 && handle < 0; --v)
    if (referenced[v] && std::find(constrained.begin(), constrained.end(), v) == constrained.end()) handle = v;
  if (handle >= 0) constrained.push_back(handle);
  std::sort(constrained.begin(), constrained.end());
  Eigen::MatrixX3d targets(static_cast<Eigen::Index>(constrained.size()), 3);
  for (std::size_t k = 0; k < constrained.size(); ++k) {
    targets.row(static_cast<Eigen::Index>(k)) = m.V.row(constrained[k]);
    if (constrained[k] == handle) targets(static_cast<Eigen::Index>(k), 0) += 0.1 * diagonal;
  }
  ResolvedConstraints rc;
  rc.vertices = constrained;
  rc.targets = targets;

  // Every corner at one point: refused by validate_deformable_mesh before any method's own checks.
  bool collapsed = true;
  for (Eigen::Index f = 0; f < m.F.rows() && collapsed; ++f)
    for (int k = 0; k < 3; ++k) collapsed = collapsed && (m.V.row(m.F(f, k)).array() == m.V.row(m.F(0, 0)).array()).all();
  bool closed = true;
  try {
    require_closed(m, "fuzz");
  } catch (const MeshError&) {
    closed = false;
  }
  struct Run {
    Method method;
    VolumeConstraint volume;
  };
  for (const Run run : {Run{Method::Lse, VolumeConstraint::Off}, Run{Method::Arap, VolumeConstraint::Off},
                        Run{Method::Arap, VolumeConstraint::Global}}) {
    DeformOptions o;
    o.method = run.method;
    o.volume = run.volume;
    SolveOptions so;
    so.iterations = 2;
    bool refused_as_open = false;
    try {
      const DeformResult r = deform(m, rc, o, so);
      FUZZ_CHECK(r.U.rows() == m.V.rows() && r.U.allFinite());
      FUZZ_CHECK(r.solve.handle_error <= 1e-9 * diagonal);
      for (int v = 0; v < m.vertex_count(); ++v)
        if (!referenced[v]) FUZZ_CHECK((r.U.row(v).array() == m.V.row(v).array()).all());  // unreferenced: kept
    } catch (const MeshError&) {
      refused_as_open = true;
    } catch (const Error&) {
      // InvalidInput / SolverError: a clean refusal (e.g. a zero enclosed volume).
    }
    // Only the volume constraint refuses a mesh (MeshError), and it always refuses an open,
    // non-manifold or inconsistently oriented one (a closed one only when it encloses no volume),
    // unless every method refused it first: a mesh collapsed to one point (InvalidInput).
    if (refused_as_open) FUZZ_CHECK(run.volume == VolumeConstraint::Global);
    if (run.volume == VolumeConstraint::Global && !closed && !collapsed) FUZZ_CHECK(refused_as_open);
  }
}

/// The whole path of one mesh reader.
using Reader = MeshFile (*)(std::string_view, const std::filesystem::path&);
inline int run_mesh_reader(Reader read, const char* path, const std::uint8_t* data, std::size_t size) {
  MeshFile file;
  try {
    file = read(as_text(data, size), path);
  } catch (const Error&) {
    return 0;  // refused with a message: the expected outcome for most inputs
  }
  check_mesh_file(file);
  check_diagnostics(file.mesh);
  check_round_trips(file);
  check_deformations(file.mesh);
  return 0;
}

// --- the constraints JSON (fuzz_constraints): parse_constraints, the JSON round trip,
// resolve_constraints on a small capsule, then lse and arap under the result.

// z from -1 to 5; the seeds select its base (z <= 0) and top (z >= 4).
inline const Mesh& constraints_capsule() {
  static const Mesh m = make_capsule(1.0, 4.0, 8, 4);
  return m;
}

inline void check_resolved(const ConstraintSet& set, const ResolvedConstraints& rc, const Mesh& m) {
  FUZZ_CHECK(!rc.vertices.empty());
  FUZZ_CHECK(rc.targets.rows() == static_cast<Eigen::Index>(rc.vertices.size()));
  FUZZ_CHECK(rc.group.size() == rc.vertices.size());
  FUZZ_CHECK(rc.group_sizes.size() == set.groups.size());
  for (std::size_t k = 0; k < rc.vertices.size(); ++k) {
    FUZZ_CHECK(rc.vertices[k] >= 0 && rc.vertices[k] < m.vertex_count());
    if (k > 0) FUZZ_CHECK(rc.vertices[k - 1] < rc.vertices[k]);
    FUZZ_CHECK(rc.group[k] >= 0 && static_cast<std::size_t>(rc.group[k]) < set.groups.size());
  }
  for (int size : rc.group_sizes) FUZZ_CHECK(size > 0);
  // A resolved target is a point one can move a vertex to.
  FUZZ_CHECK(rc.targets.allFinite());
  // A rotation is a rigid motion: the distance to its center is kept (relative to the
  // numbers involved, which may be large).
  for (std::size_t k = 0; k < rc.vertices.size(); ++k) {
    const ConstraintGroup& g = set.groups[static_cast<std::size_t>(rc.group[k])];
    if (!g.motion || !g.motion->rotate) continue;
    const Eigen::Vector3d c = g.motion->rotate->center;
    const Eigen::Vector3d p = m.V.row(rc.vertices[k]).transpose();
    const Eigen::Vector3d q = rc.targets.row(static_cast<Eigen::Index>(k)).transpose() - g.motion->translate;
    const double scale = 1 + c.norm() + p.norm() + g.motion->translate.norm();
    if (!std::isfinite(scale) || scale > 1e100) continue;
    FUZZ_CHECK(std::abs((q - c).norm() - (p - c).norm()) <= 1e-9 * scale);
  }
}

// targets_part_way (deform's steps): the whole way is the targets to the bit, no way the
// rest positions (up to the rounding of R(0)(x − c) + c), and every step finite.
inline void check_part_way(const ConstraintSet& set, const ResolvedConstraints& rc, const Mesh& m) {
  FUZZ_CHECK(rc.motions.size() == set.groups.size());
  FUZZ_CHECK(targets_part_way(rc, m.V, 1.0) == rc.targets);
  const Eigen::MatrixX3d start = targets_part_way(rc, m.V, 0.0);
  for (std::size_t k = 0; k < rc.vertices.size(); ++k) {
    const Eigen::Vector3d p = m.V.row(rc.vertices[k]).transpose();
    const std::optional<Motion>& motion = rc.motions[static_cast<std::size_t>(rc.group[k])];
    const double scale = 1 + p.norm() + (motion && motion->rotate ? motion->rotate->center.norm() : 0.0);
    if (!std::isfinite(scale) || scale > 1e100) continue;
    FUZZ_CHECK((start.row(static_cast<Eigen::Index>(k)).transpose() - p).norm() <= 1e-12 * scale);
  }
  for (const double t : {0.25, 0.5, 0.999}) FUZZ_CHECK(targets_part_way(rc, m.V, t).allFinite());
}

inline int run_constraints(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  ConstraintSet set;
  try {
    set = parse_constraints(text, "fuzz.json");
  } catch (const Error&) {
    return 0;
  }
  FUZZ_CHECK(!set.groups.empty());
  // The JSON form reads back (a single box and sphere per group round-trip exactly).
  try {
    const ConstraintSet back = parse_constraints(constraints_to_json(set), "round trip");
    FUZZ_CHECK(back.groups.size() == set.groups.size());
  } catch (const Error&) {
    FUZZ_CHECK(false && "constraints_to_json wrote JSON that parse_constraints refuses");
  }

  const Mesh& m = constraints_capsule();
  ResolvedConstraints rc;
  try {
    rc = resolve_constraints(set, m.V, "fuzz.json");
  } catch (const Error&) {
    return 0;
  }
  check_resolved(set, rc, m);
  check_part_way(set, rc, m);

  const double scale = bounding_box_diagonal(m.V) + rc.targets.cwiseAbs().maxCoeff();
  for (const Method method : {Method::Lse, Method::Arap}) {
    DeformOptions o;
    o.method = method;
    SolveOptions so;
    so.iterations = 2;
    try {
      const DeformResult r = deform(m, rc, o, so);
      FUZZ_CHECK(r.U.allFinite());
      FUZZ_CHECK(r.solve.handle_error <= 1e-9 * scale);
    } catch (const Error&) {
      // e.g. a component without a constraint, or targets so far that the solve overflows
    }
  }
  return 0;
}

// --- the skeleton JSON (fuzz_skeleton): parse_skeleton, correlate_skeleton on a small
// capsule, then skeleton-arap under the capsule bend.

// z from -1 to 5, axis (0,0,0)-(0,0,4) (the seeds' skeleton).
inline const Mesh& skeleton_capsule() {
  static const Mesh m = make_capsule(1.0, 4.0, 12, 8);
  return m;
}

inline const ResolvedConstraints& skeleton_capsule_bend() {
  static const ResolvedConstraints rc = resolve_constraints(parse_constraints(R"({"groups":[
      {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,4],"max":[2,2,6]}},"translate":[2,0,-1]}]})"),
                                                            skeleton_capsule().V);
  return rc;
}

inline double mean_edge_length(const Mesh& m) {
  double sum = 0;
  const std::vector<Edge> edges = unique_edges(m.F);
  for (const Edge& e : edges) sum += (m.V.row(e[0]) - m.V.row(e[1])).norm();
  return sum / static_cast<double>(edges.size());
}

inline void check_skeleton_edges(const SkeletonEdges& s, const Skeleton& skeleton, const Mesh& m,
                                 const SkeletonOptions& options) {
  const Eigen::Index points = s.points.rows();
  FUZZ_CHECK(points > 0 && s.points.allFinite());
  FUZZ_CHECK(s.point_bone.size() == static_cast<std::size_t>(points));
  FUZZ_CHECK(s.edge_begin.size() == static_cast<std::size_t>(points) + 1);
  FUZZ_CHECK(s.edge_begin.front() == 0 && s.edge_begin.back() == static_cast<int>(s.edges.size()));
  for (Eigen::Index p = 0; p < points; ++p) {
    FUZZ_CHECK(s.edge_begin[p] <= s.edge_begin[p + 1]);
    FUZZ_CHECK(s.point_bone[p] >= 0 && static_cast<std::size_t>(s.point_bone[p]) < skeleton.bones.size());
  }
  for (const SkeletonEdge& e : s.edges) {
    FUZZ_CHECK(e.point >= 0 && e.point < points && e.vertex >= 0 && e.vertex < m.vertex_count());
    FUZZ_CHECK(e.weight >= options.min_weight && e.weight <= options.max_weight);
  }
  FUZZ_CHECK(s.dropped_points == s.dropped_by_reason.total());
  FUZZ_CHECK(s.bone_radius.size() == skeleton.bones.size());
}

inline int run_skeleton(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  Skeleton skeleton;
  try {
    skeleton = parse_skeleton(text, "fuzz.skeleton.json");
  } catch (const Error&) {
    return 0;
  }
  FUZZ_CHECK(!skeleton.bones.empty() && skeleton.joints.allFinite());

  // The correlation samples length / spacing points per bone (bounded by the library at
  // 1e7); keep the executions fast by correlating only skeletons of a sensible size.
  const Mesh& m = skeleton_capsule();
  const SkeletonOptions options;
  static const double spacing = mean_edge_length(m);
  double points = 0;
  for (const Edge& b : skeleton.bones)
    points += std::max(1.0, std::round((skeleton.joints.row(b[0]) - skeleton.joints.row(b[1])).norm() / spacing));
  if (!(points <= 2000)) return 0;

  SkeletonEdges edges;
  try {
    edges = correlate_skeleton(m, skeleton, options);
  } catch (const Error&) {
    return 0;
  }
  check_skeleton_edges(edges, skeleton, m, options);

  DeformOptions o;
  o.method = Method::SkeletonArap;
  SolveOptions so;
  so.iterations = 2;
  try {
    Deformer deformer(m, o, &edges);
    deformer.set_constraints(skeleton_capsule_bend().vertices);
    Eigen::MatrixX3d U;
    const SolveReport r = deformer.solve(skeleton_capsule_bend().targets, U, so);
    FUZZ_CHECK(U.allFinite() && deformer.skeleton_positions().allFinite());
    FUZZ_CHECK(r.handle_error <= 1e-9 * bounding_box_diagonal(m.V));
  } catch (const Error&) {
  }
  return 0;
}

/// Runs one input through the harness of `target` (obj, off, ply, stl, constraints,
/// skeleton), as the fuzz target of that name does. Returns false for an unknown target.
inline bool run_target(std::string_view target, const std::uint8_t* data, std::size_t size) {
  if (target == "obj") {
    run_mesh_reader(detail::read_obj, "fuzz.obj", data, size);
  } else if (target == "off") {
    run_mesh_reader(detail::read_off, "fuzz.off", data, size);
  } else if (target == "ply") {
    run_mesh_reader(detail::read_ply, "fuzz.ply", data, size);
  } else if (target == "stl") {
    run_mesh_reader(detail::read_stl, "fuzz.stl", data, size);
  } else if (target == "constraints") {
    run_constraints(data, size);
  } else if (target == "skeleton") {
    run_skeleton(data, size);
  } else {
    return false;
  }
  return true;
}

}  // namespace skelarap::fuzz

#ifndef SKELARAP_FUZZ_CHECKS_THROW
// One thread per fuzz target: the library's parallel loops run on oneTBB, which starts a
// worker per core on first use (the skeleton harness's deformation reaches them) and
// reads no environment variable such as OMP_NUM_THREADS; skelarap::ThreadLimit is its
// limit. The same code runs, on the calling thread, and the machine may be shared. (Defined here,
// not inline: each fuzz_<target>.cpp is the one file of its program, and libFuzzer looks
// this function up by name.)
extern "C" int LLVMFuzzerInitialize(int* /*argc*/, char*** /*argv*/) {
  static const skelarap::ThreadLimit one_thread(1);
  return 0;
}
#endif
