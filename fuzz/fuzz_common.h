#pragma once
// Shared by the fuzz targets. The contract being fuzzed: for any input, the library
// either succeeds with a consistent result or throws a skelarap::Error. Anything else
// is a finding: a sanitizer report, a crash, an escaping exception of another type
// (libFuzzer reports it as a deadly signal), or a violated invariant (FUZZ_CHECK aborts).
//
// Every successfully read mesh then goes through what the commands do with it: the
// `info` diagnostics, a write + read round trip in memory, and (small meshes only, to
// keep the executions fast) lse, arap and, for closed meshes, arap with the volume
// constraint, each checked for finite results and handles on their targets.

#include "detail/io_common.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>
#include <vector>

namespace skelarap::fuzz {

[[noreturn]] inline void invariant_failed(const char* condition, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: fuzz invariant violated: %s\n", file, line, condition);
  std::abort();
}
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
  // require_closed agrees with the diagnostics.
  bool closed = true;
  try {
    require_closed(m, "fuzz");
  } catch (const MeshError&) {
    closed = false;
  }
  FUZZ_CHECK(closed == d.closed);
}

/// Same polygons and positions (the writers keep the vertex order and the faces).
inline bool same_faces(const MeshFile& a, const MeshFile& b) {
  return a.polygons == b.polygons && a.mesh.V.rows() == b.mesh.V.rows() &&
         (a.mesh.V.array() == b.mesh.V.array()).all();
}

/// The writers' output reads back to the same mesh (OBJ: with its attributes).
inline void check_round_trips(const MeshFile& file) {
  const std::filesystem::path path = "roundtrip";
  const Eigen::MatrixX3d& V = file.mesh.V;
  {
    const MeshFile back = detail::read_obj(detail::format_obj(file, file.polygons, V), path);
    FUZZ_CHECK(same_faces(file, back));
    FUZZ_CHECK(back.texcoords.size() == file.texcoords.size() && back.normals.size() == file.normals.size());
    FUZZ_CHECK(back.polygon_texcoords == file.polygon_texcoords && back.polygon_normals == file.polygon_normals);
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
    // Only the volume constraint refuses a mesh (MeshError), and it always refuses an open
    // or non-manifold one (a closed one only when it encloses no volume).
    if (refused_as_open) FUZZ_CHECK(run.volume == VolumeConstraint::Global);
    if (run.volume == VolumeConstraint::Global && !closed) FUZZ_CHECK(refused_as_open);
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

}  // namespace skelarap::fuzz
