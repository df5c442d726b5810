// Robustness (issue 7): quirky meshes built in code, seeded random drags on real shapes,
// the output safety of the CLI, and the inputs kept from fuzzing (tests/regression_inputs/,
// replayed through the fuzz harnesses of fuzz/fuzz_common.h).
//
// The rule everywhere: every command either works correctly (finite results, handles on
// their targets, tolerances relative to the bounding-box diagonal) or refuses with a
// skelarap::Error whose message names the problem and the element.

#include "test_util.h"

#define SKELARAP_FUZZ_CHECKS_THROW 1
#include "../fuzz/fuzz_common.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/skeleton.h>
#include <skelarap/skeleton_extraction.h>

#include <nlohmann/json.hpp>

#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <regex>
#include <sstream>
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace skelarap;
using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::ThrowsMessage;

namespace {

// --- building quirky meshes -------------------------------------------------------------

Mesh translated(Mesh m, const Eigen::RowVector3d& t) {
  m.V.rowwise() += t;
  return m;
}

Mesh scaled(Mesh m, double s) {
  m.V *= s;
  return m;
}

Mesh with_faces(const Mesh& m, const std::vector<Eigen::Vector3i>& faces) {
  Mesh out;
  out.V = m.V;
  out.F.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f) out.F.row(static_cast<Eigen::Index>(f)) = faces[f].transpose();
  return out;
}

std::vector<Eigen::Vector3i> faces_of(const Mesh& m) {
  std::vector<Eigen::Vector3i> faces;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) faces.push_back(m.F.row(f).transpose());
  return faces;
}

Mesh reversed(Mesh m) {
  m.F.col(1).swap(m.F.col(2));
  return m;
}

Mesh with_extra_vertices(const Mesh& m, const Eigen::MatrixX3d& extra) {
  Mesh out = m;
  out.V.resize(m.V.rows() + extra.rows(), 3);
  out.V << m.V, extra;
  return out;
}

/// The capsule of the tests: radius 1, z from -1 to 9, 16 x 24 (418 vertices).
Mesh capsule() { return make_capsule(1, 8, 16, 24); }

/// Writes `m` in the temp folder as `name` and reads it back with read_mesh, as the
/// commands would, checking that nothing was lost on the way.
Mesh through_file(const Mesh& m, const test::TempDir& dir, const std::string& name) {
  const fs::path path = dir / name;
  write_mesh(path, m);
  const MeshFile file = read_mesh(path);
  EXPECT_EQ(file.mesh.V.rows(), m.V.rows()) << name;
  EXPECT_EQ(file.mesh.F, m.F) << name;
  EXPECT_EQ(test::max_distance(file.mesh.V, m.V), 0.0) << name;
  return file.mesh;
}

/// A constraints file as the CLI reads it: `groups` are JSON group objects.
ResolvedConstraints constraints_on(const Mesh& m, const std::string& groups) {
  return resolve_constraints(parse_constraints(R"({"groups":[)" + groups + "]}"), m.V);
}

/// The capsule bend scaled by `s` (the protocol's boxes and translation).
ResolvedConstraints capsule_bend_scaled(const Mesh& m, double s) {
  auto num = [](double x) {
    std::ostringstream o;
    o.precision(17);
    o << x;
    return o.str();
  };
  const std::string base = "{\"name\":\"base\",\"select\":{\"box\":{\"min\":[" + num(-2 * s) + "," + num(-2 * s) + "," +
                           num(-2 * s) + "],\"max\":[" + num(2 * s) + "," + num(2 * s) + ",0]}}}";
  const std::string top = "{\"name\":\"top\",\"select\":{\"box\":{\"min\":[" + num(-2 * s) + "," + num(-2 * s) + "," +
                          num(8 * s) + "],\"max\":[" + num(2 * s) + "," + num(2 * s) + "," + num(10 * s) +
                          "]}},\"translate\":[" + num(5 * s) + ",0," + num(-3 * s) + "]}";
  return constraints_on(m, base + "," + top);
}

// --- running every command on a mesh ----------------------------------------------------

/// The outcome of one deformation: a result, or the skelarap::Error it was refused with.
struct Attempt {
  bool ok = false;
  std::string error;  ///< the message when refused
  std::string kind;   ///< MeshError, InvalidInput, SolverError, IoError or Error
  DeformResult result;
};

struct Job {
  Method method = Method::Arap;
  VolumeConstraint volume = VolumeConstraint::Off;
  FreeComponents free_components = FreeComponents::Follow;
  std::string name() const {
    return to_string(method) + (volume == VolumeConstraint::Global ? " --volume global" : "");
  }
};
const std::vector<Job> all_runs = {{Method::Lse, VolumeConstraint::Off},
                                   {Method::Arap, VolumeConstraint::Off},
                                   {Method::SkeletonArap, VolumeConstraint::Off},
                                   {Method::Arap, VolumeConstraint::Global}};

Attempt attempt(const Mesh& m, const ResolvedConstraints& c, const Job& run, const Skeleton* skeleton = nullptr,
                int iterations = 5) {
  DeformOptions o;
  o.method = run.method;
  o.volume = run.volume;
  o.free_components = run.free_components;
  SolveOptions so;
  so.iterations = iterations;
  Attempt a;
  try {
    a.result = deform(m, c, o, so, skeleton);
    a.ok = true;
  } catch (const MeshError& e) {
    a.error = e.what(), a.kind = "MeshError";
  } catch (const InvalidInput& e) {
    a.error = e.what(), a.kind = "InvalidInput";
  } catch (const SolverError& e) {
    a.error = e.what(), a.kind = "SolverError";
  } catch (const Error& e) {
    a.error = e.what(), a.kind = "Error";
  }
  return a;
}

/// A deformation that worked: finite, handles on their targets (relative to the bbox
/// diagonal), unreferenced vertices unconstrained stay where they are, and the volume
/// held when asked.
void expect_good(const Mesh& m, const ResolvedConstraints& c, const Job& run, const Attempt& a,
                 const std::string& label) {
  ASSERT_TRUE(a.ok) << label << " " << run.name() << ": refused (" << a.kind << "): " << a.error;
  const DeformResult& r = a.result;
  const double diagonal = bounding_box_diagonal(m.V);
  ASSERT_EQ(r.U.rows(), m.V.rows());
  EXPECT_TRUE(r.U.allFinite()) << label << " " << run.name();
  EXPECT_LE(r.solve.handle_error, 1e-9 * diagonal) << label << " " << run.name();
  EXPECT_LE(max_target_error(r.U, c.vertices, c.targets), 1e-9 * diagonal) << label << " " << run.name();
  // Nothing flies away: every vertex stays within a few diagonals of where it was.
  EXPECT_LE((r.U - m.V).rowwise().norm().maxCoeff(), 5 * diagonal) << label << " " << run.name();
  std::vector<char> used(static_cast<size_t>(m.vertex_count()), 0), constrained(used.size(), 0);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) used[m.F(f, k)] = 1;
  for (int v : c.vertices) constrained[v] = 1;
  for (int v = 0; v < m.vertex_count(); ++v)
    if (!used[v] && !constrained[v])
      EXPECT_EQ(r.U.row(v), m.V.row(v)) << label << " " << run.name() << ": unreferenced vertex " << v << " moved";
  if (run.volume == VolumeConstraint::Global)
    EXPECT_NEAR(r.errors.volume / r.errors.volume_rest, 1.0, 1e-8) << label << " " << run.name();
  if (run.method == Method::SkeletonArap) EXPECT_TRUE(r.skeleton_positions.allFinite()) << label;
  // A rest mesh that encloses no volume (open, non-manifold, flat) has no volume change to
  // report: the open capsule's "volume error" was 0.107, a flat grid's 0 (a division by
  // zero), both without a word. Now none, and a warning that says why.
  const std::string no_volume = volume_problem(m);
  EXPECT_EQ(r.errors.volume_defined, no_volume.empty()) << label << " " << run.name();
  if (!no_volume.empty()) {
    EXPECT_EQ(r.errors.volume_error, 0) << label << " " << run.name();
    EXPECT_TRUE(std::any_of(r.warnings.begin(), r.warnings.end(), [&](const std::string& w) {
      return w == "the report's volume_rest, volume and volume_error are null: " + no_volume;
    })) << label << " " << run.name() << ": " << no_volume;
  }
}

/// A refusal of the given kind whose message has every piece.
void expect_refused(const Attempt& a, const std::string& kind, const std::vector<std::string>& pieces,
                    const std::string& label) {
  ASSERT_FALSE(a.ok) << label << ": expected a " << kind << ", it worked";
  EXPECT_EQ(a.kind, kind) << label << ": " << a.error;
  for (const std::string& p : pieces) EXPECT_THAT(a.error, HasSubstr(p)) << label;
}

/// True when the diagnostics list a problem line with every piece.
bool has_problem(const MeshDiagnostics& d, const std::vector<std::string>& pieces) {
  for (const std::string& line : d.problems) {
    bool all = true;
    for (const std::string& p : pieces) all = all && line.find(p) != std::string::npos;
    if (all) return true;
  }
  return false;
}

std::string problems_of(const MeshDiagnostics& d) {
  std::string s;
  for (const std::string& p : d.problems) s += "\n  " + p;
  return s;
}

}  // namespace

// === quirky meshes ========================================================================

TEST(RobustMesh, OpenSurfaceWithHoles) {
  const test::TempDir dir;
  // Three holes in the capsule's side: every face around three vertices removed.
  Mesh closed = capsule();
  const std::array<int, 3> centres = {1 + 16 * 8 + 3, 1 + 16 * 14 + 9, 1 + 16 * 20 + 12};
  std::vector<Eigen::Vector3i> kept;
  for (const Eigen::Vector3i& f : faces_of(closed))
    if (std::none_of(centres.begin(), centres.end(), [&](int c) { return (f.array() == c).any(); })) kept.push_back(f);
  const Mesh m = through_file(with_faces(closed, kept), dir, "holes.obj");

  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_FALSE(d.closed);
  EXPECT_EQ(d.boundary_loops, 3);
  EXPECT_EQ(d.boundary_edges, 3 * 6);
  EXPECT_EQ(d.unreferenced_vertices, 3);  // the hole centres
  EXPECT_TRUE(has_problem(d, {"vertex " + std::to_string(centres[0]), "not used by any face"})) << problems_of(d);

  const ResolvedConstraints c = test::capsule_bend(m);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) {
    const Attempt a = attempt(m, c, run, &skeleton);
    if (run.volume == VolumeConstraint::Global)
      expect_refused(a, "MeshError", {"the volume constraint needs a closed mesh", "18 boundary edges", "e.g. edge ("},
                     "holes");
    else
      expect_good(m, c, run, a, "holes");
  }
}

TEST(RobustMesh, NonManifoldEdge) {
  const test::TempDir dir;
  // A fin: a third triangle on one edge of the capsule, to a new vertex outside.
  Mesh closed = capsule();
  const int a = closed.F(100, 0), b = closed.F(100, 1);
  Eigen::MatrixX3d extra(1, 3);
  extra.row(0) = 0.5 * (closed.V.row(a) + closed.V.row(b)) * 1.5;
  Mesh m = with_extra_vertices(closed, extra);
  std::vector<Eigen::Vector3i> faces = faces_of(closed);
  faces.emplace_back(a, b, static_cast<int>(closed.V.rows()));
  m = through_file(with_faces(m, faces), dir, "fin.off");

  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.non_manifold_edges, 1);
  EXPECT_FALSE(d.closed);
  EXPECT_FALSE(d.manifold);
  EXPECT_TRUE(has_problem(d, {"edge (" + std::to_string(std::min(a, b)) + ", " + std::to_string(std::max(a, b)) + ")",
                              "has 3 faces"}))
      << problems_of(d);

  const ResolvedConstraints c = test::capsule_bend(m);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) {
    const Attempt at = attempt(m, c, run, &skeleton);
    if (run.volume == VolumeConstraint::Global)
      expect_refused(at, "MeshError", {"needs a closed mesh", "1 non-manifold edges", "e.g. edge ("}, "fin");
    else
      expect_good(m, c, run, at, "fin");
  }
}

TEST(RobustMesh, NonManifoldVertexWhereTwoSpheresTouch) {
  const test::TempDir dir;
  // Two UV spheres, the upper one's south pole welded onto the lower one's north pole:
  // closed (every edge has two faces) but pinched at one vertex.
  const Mesh a = make_sphere(1, 16, 8);
  Eigen::Index north = 0, south = 0;
  a.V.col(2).maxCoeff(&north);
  a.V.col(2).minCoeff(&south);
  Mesh m = test::concatenate(a, translated(a, Eigen::RowVector3d(0, 0, 2)));
  const int welded = static_cast<int>(a.V.rows() + south);
  for (Eigen::Index f = a.F.rows(); f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (m.F(f, k) == welded) m.F(f, k) = static_cast<int>(north);
  m = through_file(m, dir, "pinched.ply");  // the welded-away pole stays, unreferenced

  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_TRUE(d.closed);
  EXPECT_FALSE(d.manifold);
  EXPECT_EQ(d.non_manifold_vertices, 1);
  EXPECT_EQ(d.components, 2);  // the pinched pair, and the unreferenced pole
  EXPECT_TRUE(has_problem(d, {"vertex " + std::to_string(north) + " is non-manifold", "2 separate fans"}))
      << problems_of(d);

  // Hold the lower sphere's bottom, push the upper sphere's top sideways.
  const ResolvedConstraints c = constraints_on(m, R"({"name":"bottom","select":{"box":{"min":[-2,-2,-2],"max":[2,2,-0.7]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,2.7],"max":[2,2,4]}},"translate":[0.8,0,0]})");
  Skeleton skeleton;  // through both centres and the pinch
  skeleton.joints.resize(3, 3);
  skeleton.joints << 0, 0, 0, 0, 0, 1, 0, 0, 2;
  skeleton.bones = {{0, 1}, {1, 2}};
  for (const Job& run : all_runs) {
    const Attempt at = attempt(m, c, run, &skeleton);
    if (run.method == Method::SkeletonArap && !at.ok)
      expect_refused(at, "InvalidInput", {"skeleton", "bone"}, "pinched");  // may not fit: then named
    else
      expect_good(m, c, run, at, "pinched");
  }
}

TEST(RobustMesh, SeveralComponentsSomeWithoutAConstraint) {
  const test::TempDir dir;
  const Mesh cap = capsule();
  const Mesh m = through_file(test::concatenate(cap, translated(make_icosphere(1, 2), Eigen::RowVector3d(6, 0, 4))), dir,
                              "two_parts.off");
  EXPECT_EQ(diagnose_mesh(m).components, 2);
  const Skeleton skeleton = capsule_skeleton(8);

  // The bend constrains only the capsule: the energy leaves the sphere's position
  // undetermined. Refused on request, naming the sphere...
  const ResolvedConstraints bend = test::capsule_bend(m);
  const Eigen::Index sphere_rows = m.V.rows() - cap.V.rows();
  const Eigen::MatrixX3d sphere_rest = m.V.bottomRows(sphere_rows);
  for (Job run : all_runs) {
    run.free_components = FreeComponents::Error;
    expect_refused(attempt(m, bend, run, &skeleton), "InvalidInput",
                   {"connected component 1", "including vertex " + std::to_string(cap.V.rows()),
                    "has no constrained vertex", "follow"},
                   "sphere without constraint, " + run.name());
  }
  // ... and by default it follows the capsule rigidly, with a warning naming it: it keeps
  // its shape, and its distance to the nearest capsule vertex about stays.
  const auto nearest_capsule_distance = [&](const Eigen::MatrixX3d& U) {
    const Eigen::RowVector3d centroid = U.bottomRows(sphere_rows).colwise().mean();
    return (U.topRows(cap.V.rows()).rowwise() - centroid).rowwise().norm().minCoeff();
  };
  for (const Job& run : all_runs) {
    const Attempt a = attempt(m, bend, run, &skeleton);
    expect_good(m, bend, run, a, "sphere following the capsule");
    if (!a.ok) continue;
    const Eigen::MatrixX3d sphere = a.result.U.bottomRows(sphere_rows);
    double worst = 0;
    for (Eigen::Index i = 0; i < sphere_rows; i += 7)
      for (Eigen::Index j = 0; j < sphere_rows; j += 5)
        worst = std::max(worst, std::abs((sphere.row(i) - sphere.row(j)).norm() - (sphere_rest.row(i) - sphere_rest.row(j)).norm()));
    EXPECT_LT(worst, 1e-9) << run.name();
    EXPECT_GT((sphere - sphere_rest).rowwise().norm().minCoeff(), 0.5) << run.name();  // it moved with the bend
    EXPECT_NEAR(nearest_capsule_distance(a.result.U), nearest_capsule_distance(m.V), 0.25) << run.name();
    const std::vector<std::string> warnings = a.result.all_warnings();
    EXPECT_TRUE(std::any_of(warnings.begin(), warnings.end(), [](const std::string& w) {
      return w.find("connected component 1") != std::string::npos && w.find("follows the nearest") != std::string::npos;
    })) << run.name();
  }
  // A bone inside the free sphere: its skeleton points join the sphere's part (two-way
  // coupling) and go with it, keeping their places inside it.
  {
    Skeleton with_ball = skeleton;
    const Eigen::Index j = with_ball.joints.rows();
    with_ball.joints.conservativeResize(j + 2, 3);
    with_ball.joints.row(j) << 6, 0, 3.5;
    with_ball.joints.row(j + 1) << 6, 0, 4.5;
    with_ball.bones.push_back({static_cast<int>(j), static_cast<int>(j + 1)});
    DeformOptions o;
    o.method = Method::SkeletonArap;
    const DeformResult r = deform(m, bend, o, {}, &with_ball);
    ASSERT_TRUE(r.U.allFinite());
    // The warning counts the sphere's vertices as vertices and its points as points (it
    // said "(" + sphere + points + " vertices" with the points counted in).
    int ball_points = 0;
    for (int bone : r.skeleton.point_bone) ball_points += bone == static_cast<int>(with_ball.bones.size()) - 1;
    const std::vector<std::string> ball_warnings = r.all_warnings();
    const std::string counted = "(" + std::to_string(sphere_rows) + " vertices, including vertex " +
                                std::to_string(cap.V.rows()) + ", and " + std::to_string(ball_points) + " skeleton point";
    EXPECT_TRUE(std::any_of(ball_warnings.begin(), ball_warnings.end(),
                            [&](const std::string& w) { return w.find(counted) != std::string::npos; }))
        << counted << "\n" << testing::PrintToString(ball_warnings);
    const Eigen::MatrixX3d sphere = r.U.bottomRows(sphere_rows);
    const Eigen::RowVector3d centre = sphere.colwise().mean(), rest_centre = sphere_rest.colwise().mean();
    int inside = 0;
    for (Eigen::Index s = 0; s < r.skeleton.points.rows(); ++s) {
      if (r.skeleton.point_bone[static_cast<size_t>(s)] != static_cast<int>(with_ball.bones.size()) - 1) continue;
      ++inside;
      EXPECT_NEAR((r.skeleton_positions.row(s) - centre).norm(), (r.skeleton.points.row(s) - rest_centre).norm(), 1e-9);
    }
    EXPECT_GT(inside, 0);
    EXPECT_LT(std::abs((sphere.row(0) - sphere.row(sphere_rows - 1)).norm() -
                       (sphere_rest.row(0) - sphere_rest.row(sphere_rows - 1)).norm()), 1e-9);
  }
  // A rigid motion of the capsule's constraints moves the sphere by the same motion.
  for (const Job& run : all_runs) {
    if (run.method == Method::Lse) continue;  // LSE is not rotation invariant
    const test::RigidMotionCase rigid = test::rigid_motion_of_capsule_ends(m, 11, Eigen::RowVector3d(1, -2, 3));
    const Attempt a = attempt(m, ResolvedConstraints{rigid.vertices, rigid.targets}, run, &skeleton, 400);
    ASSERT_TRUE(a.ok) << run.name() << ": " << a.error;
    EXPECT_LT((a.result.U - rigid.expected).rowwise().norm().maxCoeff(), 1e-6) << run.name();
  }

  // With an anchor on the sphere every method works, and the sphere stays put.
  const ResolvedConstraints both = constraints_on(m, R"({"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[5,0,-3]},
      {"name":"sphere top","select":{"box":{"min":[5,-1,4.7],"max":[7,1,5.1]}},"translate":[0,0,0.5]})");
  for (const Job& run : all_runs) {
    const Attempt a = attempt(m, both, run, &skeleton);
    expect_good(m, both, run, a, "two parts");
    if (a.ok && run.volume == VolumeConstraint::Off) {
      // The sphere is a part of its own: all its constraints move by (0, 0, 0.5), so it
      // moves rigidly by that, whatever happens to the capsule (the volume constraint,
      // one multiplier for the whole mesh, would couple the parts).
      const Eigen::MatrixX3d sphere = a.result.U.bottomRows(m.V.rows() - cap.V.rows());
      const Eigen::MatrixX3d rest = m.V.bottomRows(m.V.rows() - cap.V.rows());
      EXPECT_LE((sphere.rowwise() - Eigen::RowVector3d(0, 0, 0.5) - rest).rowwise().norm().maxCoeff(),
                1e-9 * bounding_box_diagonal(m.V))
          << run.name();
    }
  }
}

TEST(RobustMesh, DuplicateFacesAndVertices) {
  const test::TempDir dir;
  const Mesh closed = capsule();
  // Five faces repeated (non-manifold edges), three vertices repeated at the same
  // positions (unreferenced copies), and one face moved onto a copy of its corner (a
  // crack between two coincident vertices).
  std::vector<Eigen::Vector3i> faces = faces_of(closed);
  for (int f = 200; f < 205; ++f) faces.push_back(faces[f]);
  Eigen::MatrixX3d copies(4, 3);
  copies << closed.V.row(10), closed.V.row(11), closed.V.row(12), closed.V.row(closed.F(300, 0));
  const int crack = static_cast<int>(closed.V.rows()) + 3;
  faces[300][0] = crack;
  const Mesh m = through_file(with_faces(with_extra_vertices(closed, copies), faces), dir, "duplicates.obj");

  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.duplicate_faces, 5);
  EXPECT_TRUE(has_problem(d, {"face " + std::to_string(closed.F.rows()), "duplicates face 200"})) << problems_of(d);
  EXPECT_EQ(d.unreferenced_vertices, 3);
  EXPECT_GT(d.non_manifold_edges, 0);
  EXPECT_EQ(d.boundary_loops, 1);  // the crack
  EXPECT_FALSE(d.closed);

  const ResolvedConstraints c = test::capsule_bend(m);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) {
    const Attempt a = attempt(m, c, run, &skeleton);
    if (run.volume == VolumeConstraint::Global)
      expect_refused(a, "MeshError", {"needs a closed mesh", "boundary edges", "non-manifold edges"}, "duplicates");
    else
      expect_good(m, c, run, a, "duplicates");
  }

  // Duplicate vertices alone (unreferenced copies) keep the surface closed: the volume works.
  const Mesh copied = with_extra_vertices(closed, copies);
  const ResolvedConstraints cc = test::capsule_bend(copied);
  for (const Job& run : all_runs) expect_good(copied, cc, run, attempt(copied, cc, run, &skeleton), "copied vertices");
}

TEST(RobustMesh, ZeroAreaAndNeedleTriangles) {
  const test::TempDir dir;
  Mesh m = capsule();
  // A zero-length edge: vertex 150 moved onto its ring neighbour 151 (two zero-area faces).
  m.V.row(150) = m.V.row(151);
  // A needle: vertex 180 moved to within 1e-9 of the diagonal of its neighbour 181.
  const double diagonal = bounding_box_diagonal(m.V);
  m.V.row(180) = m.V.row(181) + Eigen::RowVector3d(0, 0, 1e-9 * diagonal);
  // A flat (collinear) triangle: a corner moved onto the midpoint of the opposite side.
  const Eigen::Vector3i flat = m.F.row(260);
  m.V.row(flat[0]) = 0.5 * (m.V.row(flat[1]) + m.V.row(flat[2]));
  m = through_file(m, dir, "degenerate.ply");

  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_TRUE(d.closed);
  EXPECT_GE(d.degenerate_faces, 3);
  EXPECT_TRUE(has_problem(d, {"face 260 has zero area"})) << problems_of(d);

  const ResolvedConstraints c = test::capsule_bend(m);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) expect_good(m, c, run, attempt(m, c, run, &skeleton), "degenerate");

  // An open grid with a collapsed row (a line of zero-area triangles) and a needle row.
  Mesh grid = make_grid(12);
  for (Eigen::Index v = 0; v < grid.V.rows(); ++v) {
    if (std::abs(grid.V(v, 1) - 6.0 / 12) < 1e-9) grid.V(v, 1) = 5.0 / 12;             // row 6 onto row 5
    if (std::abs(grid.V(v, 1) - 9.0 / 12) < 1e-9) grid.V(v, 1) = 8.0 / 12 + 1e-10;   // row 9 onto row 8
  }
  grid = through_file(grid, dir, "flat_grid.obj");
  EXPECT_GT(diagnose_mesh(grid).degenerate_faces, 0);
  const ResolvedConstraints gc = constraints_on(grid, R"({"name":"left","select":{"box":{"min":[-1,-1,-1],"max":[0.01,2,1]}}},
      {"name":"right","select":{"box":{"min":[0.99,-1,-1],"max":[2,2,1]}},"translate":[0,0,0.4]})");
  for (const Job& run : {all_runs[0], all_runs[1]}) expect_good(grid, gc, run, attempt(grid, gc, run), "flat grid");
}

TEST(RobustMesh, AMeshCollapsedToAPointIsRefusedNamingThePoint) {
  // Every vertex at one point: deform wrote a "result" with exit 0, no warning and edge
  // error 0 (every edge of zero rest length is left out of it). Now refused by every
  // method, and by the skeleton's correlation.
  Mesh m = make_icosphere(1, 1);
  m.V.rowwise() = Eigen::RowVector3d(1, 2, 3);
  const ResolvedConstraints c = constraints_on(m, R"({"name":"a","select":{"vertices":[0]}},)"
                                                  R"({"name":"h","select":{"vertices":[1]},"translate":[1,0,0]})");
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs)
    expect_refused(attempt(m, c, run, &skeleton), "InvalidInput",
                   {"every corner of its faces is at one point (1, 2, 3)", "the mesh is collapsed"}, run.name());
  // One face's corners at one point is no collapse: the capsule with its top fan's corners
  // merged still deforms.
  Mesh pinched = capsule();
  pinched.V.row(pinched.F(0, 1)) = pinched.V.row(pinched.F(0, 0));
  pinched.V.row(pinched.F(0, 2)) = pinched.V.row(pinched.F(0, 0));
  EXPECT_TRUE(attempt(pinched, test::capsule_bend(pinched), all_runs[1]).ok);
}

TEST(RobustMesh, TwoVerticesATinyDistanceApartDoNotSwampTheEdgeError) {
  // A vertex of the capsule's middle moved to 1e-12 from its ring neighbour. The energy
  // does not hold that edge (its cotangent weight is clamped), and the bend left it
  // ~2e-7 long: its relative change, 2e5, made the reported edge error 3100 (ARAP) and
  // 48,881 (LSE) where the same bend with the two vertices at one place gives 0.056.
  const Mesh base = capsule();
  Eigen::Index a = -1, b = -1;
  for (Eigen::Index f = 0; f < base.F.rows() && a < 0; ++f)
    if (std::abs(base.V(base.F(f, 0), 2) - 4) < 0.5 && std::abs(base.V(base.F(f, 1), 2) - 4) < 0.5)
      a = base.F(f, 0), b = base.F(f, 1);
  ASSERT_GE(a, 0);
  auto with_gap = [&](double gap) {
    Mesh m = base;
    m.V.row(a) = m.V.row(b) + gap * (base.V.row(a) - base.V.row(b)).normalized();
    return m;
  };
  const Mesh close = with_gap(1e-12), together = with_gap(0);
  const ResolvedConstraints c = test::capsule_bend(close);
  ASSERT_EQ(c.vertices, test::capsule_bend(together).vertices);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) {
    const Attempt near = attempt(close, c, run, &skeleton, 30), at_one_place = attempt(together, c, run, &skeleton, 30);
    expect_good(close, c, run, near, "1e-12 apart");
    ASSERT_TRUE(at_one_place.ok) << at_one_place.error;
    // The same shape to the eye: the edge error of the other edges, not of the tiny one.
    EXPECT_LT(near.result.errors.edge_error, 1.2 * at_one_place.result.errors.edge_error) << run.name();
    EXPECT_GT(near.result.errors.edge_error, 0.8 * at_one_place.result.errors.edge_error) << run.name();
  }
  // The rule itself: an edge of 1e-4 of the mean length or less is left out, a longer one kept.
  Eigen::MatrixX3d rest(4, 3), bent(4, 3);
  rest << 0, 0, 0, 1, 0, 0, 1, 1, 0, 1, 1, 1e-5;
  bent << 0, 0, 0, 2, 0, 0, 2, 1, 0, 2, 1, 1;
  const std::vector<Edge> edges = {{0, 1}, {2, 3}};  // mean 0.500005: the short one is 2e-5 of it
  EXPECT_DOUBLE_EQ(edge_length_error(rest, bent, edges), 1.0);  // (2 - 1) / 1, alone
  rest(3, 2) = bent(3, 2) = 0.5;
  EXPECT_DOUBLE_EQ(edge_length_error(rest, bent, edges), std::sqrt(0.5));  // both: (1² + 0²) / 2
}

TEST(RobustMesh, UnreferencedVertices) {
  const test::TempDir dir;
  // Five loose vertices: two inside the constraint boxes (constrained, without edges:
  // they go to their targets), three elsewhere (they stay where they are).
  Eigen::MatrixX3d loose(5, 3);
  loose << 0, 0, -0.5, 0.2, 0.1, 9.5, 3, 3, 3, -4, 0, 5, 0, 0, 4;
  const Mesh m = through_file(with_extra_vertices(capsule(), loose), dir, "loose.off");
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.unreferenced_vertices, 5);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(has_problem(d, {"vertex " + std::to_string(m.V.rows() - 1), "not used by any face"})) << problems_of(d);

  const ResolvedConstraints c = test::capsule_bend(m);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) expect_good(m, c, run, attempt(m, c, run, &skeleton), "loose");  // checks both kinds
}

TEST(RobustMesh, InvertedOrientation) {
  const test::TempDir dir;
  const Mesh outward = capsule();
  const Mesh m = through_file(reversed(outward), dir, "inverted.off");
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_LT(d.volume, 0);
  EXPECT_TRUE(has_problem(d, {"oriented inward", "signed volume"})) << problems_of(d);

  const ResolvedConstraints c = test::capsule_bend(m);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) {
    const Attempt a = attempt(m, c, run, &skeleton);
    expect_good(m, c, run, a, "inverted");
    // The weights and rotations do not depend on the orientation: same result as outward.
    const Attempt b = attempt(outward, c, run, &skeleton);
    ASSERT_TRUE(b.ok) << b.error;
    if (a.ok) EXPECT_LE(test::max_distance(a.result.U, b.result.U), 1e-8 * bounding_box_diagonal(m.V)) << run.name();
  }
}

TEST(RobustMesh, InconsistentOrientation) {
  const test::TempDir dir;
  // The upper half of the capsule's faces reversed: closed, but no consistent outside.
  Mesh m = capsule();
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    if (m.V(m.F(f, 0), 2) + m.V(m.F(f, 1), 2) + m.V(m.F(f, 2), 2) > 3 * 4.0) std::swap(m.F(f, 1), m.F(f, 2));
  m = through_file(m, dir, "inconsistent.obj");
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_TRUE(d.closed);
  EXPECT_GT(d.inconsistently_oriented_edges, 0);
  EXPECT_TRUE(has_problem(d, {"is traversed in the same direction", "inconsistent orientation"})) << problems_of(d);

  const ResolvedConstraints c = test::capsule_bend(m);
  const Skeleton skeleton = capsule_skeleton(8);
  for (const Job& run : all_runs) {
    const Attempt a = attempt(m, c, run, &skeleton);
    if (run.volume == VolumeConstraint::Global)
      // The signed volume of such a surface means nothing: refused, naming an edge.
      expect_refused(a, "MeshError", {"consistently oriented", "e.g. edge ("}, "inconsistent");
    else if (run.method == Method::SkeletonArap && !a.ok)
      expect_refused(a, "InvalidInput", {"skeleton", "bone 0"}, "inconsistent");
    else
      expect_good(m, c, run, a, "inconsistent");
  }
}

TEST(RobustMesh, HugeAndTinyScalesGiveTheSameShape) {
  const test::TempDir dir;
  const Mesh unit = capsule();
  const double diagonal = bounding_box_diagonal(unit.V);
  const Skeleton unit_skeleton = capsule_skeleton(8);
  std::map<std::string, Eigen::MatrixX3d> reference;
  for (const Job& run : all_runs) {
    const ResolvedConstraints c = capsule_bend_scaled(unit, 1);
    const Attempt a = attempt(unit, c, run, &unit_skeleton);
    expect_good(unit, c, run, a, "unit");
    if (a.ok) reference[run.name()] = a.result.U;
  }
  // 1e18 and 1e-19: beyond single precision's comfort (Embree's rays abort the process from
  // 1.8e18, and its edge tests underflowed at 1e-19: the skeleton "lay outside the mesh").
  for (const double s : {1e8, 1e-8, 1e18, 1e-19, 1e50, 1e-50}) {
    const std::string label = (std::ostringstream() << "scale " << s).str();
    const Mesh m = through_file(scaled(unit, s), dir, "scaled.off");
    const MeshDiagnostics d = diagnose_mesh(m);
    EXPECT_TRUE(d.problems.empty()) << label << problems_of(d);
    EXPECT_EQ(d.degenerate_faces, 0) << label;
    EXPECT_NEAR(d.volume / (signed_volume(unit.V, unit.F) * s * s * s), 1.0, 1e-12) << label;
    Skeleton skeleton = unit_skeleton;
    skeleton.joints *= s;
    const ResolvedConstraints c = capsule_bend_scaled(m, s);
    ASSERT_EQ(c.vertices, capsule_bend_scaled(unit, 1).vertices) << label;
    for (const Job& run : all_runs) {
      const Attempt a = attempt(m, c, run, &skeleton);
      expect_good(m, c, run, a, label);
      if (a.ok && reference.count(run.name()))
        EXPECT_LE(test::max_distance(a.result.U / s, reference[run.name()]), 1e-6 * diagonal) << label << " " << run.name();
    }
  }
}

TEST(RobustMesh, AStrayVertexFarAwayIsNamedNotBlamedOnTheSkeleton) {
  // One vertex of the capsule pulled 1e8 away (a spike of the surface). The ray caster's
  // frame came from the bounding box: its floats rounded the capsule to units of 4, every
  // joint read as outside, and correlate_skeleton blamed the skeleton; the zero-area test
  // against the box's diagonal called every face zero area.
  // (Vertex 200 is at x = -0.92: pulled to -x, the spike points out of the capsule.)
  Mesh m = capsule();
  const int stray = 200;
  m.V(stray, 0) = -1e8;
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.degenerate_faces, 0) << problems_of(d);
  // The skeleton keeps its points but for the one or two whose rays run up the spike (in
  // its own far floats), where they were.
  SkeletonOptions o;
  o.spacing = 0.5;  // (the default, the mean edge length, is the spike's)
  const SkeletonEdges spiked = correlate_skeleton(m, capsule_skeleton(8), o);
  const SkeletonEdges plain = correlate_skeleton(capsule(), capsule_skeleton(8), o);
  EXPECT_GE(spiked.points.rows(), plain.points.rows() - 2);
  for (Eigen::Index p = 0; p < spiked.points.rows(); ++p)
    EXPECT_LT((plain.points.rowwise() - spiked.points.row(p)).rowwise().norm().minCoeff(), 1e-6) << p;
  // Beyond what the deformation takes, the vertex is the fault named.
  m.V(stray, 0) = 1e200;
  EXPECT_THAT([&] { correlate_skeleton(m, capsule_skeleton(8), o); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr("vertex 200 has a coordinate beyond ±1e100")));
}

TEST(RobustSkeleton, ASpacingBeyondTheLongestBoneIsTakenAsItsLength) {
  // Every bone gets one point either way, but the fan normalization scales the spokes by
  // the spacing: 1e15 gave an energy that rose between iterations, 1e17 a failed
  // factorization. Now the same skeleton edges as a spacing of the bone's length.
  const Mesh m = capsule();
  SkeletonOptions at_length, beyond;
  at_length.spacing = 8, beyond.spacing = 1e15;
  const SkeletonEdges a = correlate_skeleton(m, capsule_skeleton(8), at_length);
  const SkeletonEdges b = correlate_skeleton(m, capsule_skeleton(8), beyond);
  EXPECT_EQ(b.spacing, 8);
  ASSERT_EQ(a.edges.size(), b.edges.size());
  for (size_t k = 0; k < a.edges.size(); ++k) EXPECT_EQ(a.edges[k].weight, b.edges[k].weight) << k;
  ASSERT_FALSE(b.warnings.empty());
  EXPECT_THAT(b.warnings.back(), ::testing::HasSubstr("spacing 1e+15 is longer than the longest bone (8): taken as 8"));
  EXPECT_TRUE(a.warnings.empty() || a.warnings.back().find("longest bone") == std::string::npos);
}

TEST(RobustSkeleton, ADefaultSpacingInflatedByAFewLongEdgesIsNamed) {
  // The default spacing is the mean edge length: one vertex pulled 1e3 out made it 54
  // times the median edge, and the skeleton came down to one point with only "spacing ...
  // is longer than the longest bone" to say why. The cause is now said first.
  const Mesh m = capsule();
  EXPECT_TRUE(correlate_skeleton(m, capsule_skeleton(8)).warnings.empty());
  Mesh spiked = m;
  Eigen::Index top = 0;
  spiked.V.col(2).maxCoeff(&top);
  spiked.V.row(top).array() += 1e3;
  const SkeletonEdges s = correlate_skeleton(spiked, capsule_skeleton(8));
  ASSERT_GE(s.warnings.size(), 2u);
  EXPECT_THAT(s.warnings[0], ::testing::MatchesRegex(".*the default spacing \\(1 x the mean surface edge length, .*\\) is "
                                                     "inflated by a few long edges: the mean is .* x the median edge "
                                                     "length \\(.*\\), and the longest edge, between vertices [0-9]+ and "
                                                     "[0-9]+, is .* long; give the spacing \\(--spacing\\)"));
  EXPECT_THAT(s.warnings[0], ::testing::ContainsRegex("vertices ([0-9]+ and )?" + std::to_string(top) + "[ ,]"));
  EXPECT_THAT(s.warnings[1], ::testing::HasSubstr("is longer than the longest bone"));
  SkeletonOptions given;
  given.spacing = 0.2;  // a spacing given: no word on the mean
  for (const std::string& w : correlate_skeleton(spiked, capsule_skeleton(8), given).warnings)
    EXPECT_THAT(w, ::testing::Not(::testing::HasSubstr("inflated")));
}

namespace {

/// A torus (major radius 3, minor 1) of n x m vertices, as polygons of mixed sizes:
/// mostly quads, every 7th split into two triangles, and pairs of quads merged into
/// hexagons along every 5th ring. Outward oriented.
std::vector<std::vector<int>> torus_polygons(int n, int m, Eigen::MatrixX3d& V) {
  V.resize(n * m, 3);
  auto id = [&](int i, int j) { return ((i % n + n) % n) * m + ((j % m + m) % m); };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) {
      const double u = 2 * std::numbers::pi * i / n, v = 2 * std::numbers::pi * j / m;
      V.row(id(i, j)) << (3 + std::cos(v)) * std::cos(u), (3 + std::cos(v)) * std::sin(u), std::sin(v);
    }
  std::vector<std::vector<int>> polygons;
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) {
      if (j % 5 == 0 && i % 2 == 0) {  // a hexagon over quads (i, j) and (i + 1, j)
        polygons.push_back({id(i, j), id(i + 1, j), id(i + 2, j), id(i + 2, j + 1), id(i + 1, j + 1), id(i, j + 1)});
        ++i;
      } else if ((i + j) % 7 == 0) {
        polygons.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
        polygons.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
      } else {
        polygons.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
      }
    }
  return polygons;
}

template <class T>
void put(std::string& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));  // little endian (x86, and the test checks below)
}

}  // namespace

TEST(RobustPly, LargeBinaryWithExtraPropertiesAndMixedPolygons) {
  static_assert(std::endian::native == std::endian::little);
  const test::TempDir dir;
  Eigen::MatrixX3d V;
  std::vector<std::vector<int>> polygons = torus_polygons(256, 200, V);  // 51,200 vertices
  {  // orient outward
    Mesh fan;
    fan.V = V;
    std::vector<Eigen::Vector3i> tris;
    for (const auto& p : polygons)
      for (size_t k = 1; k + 1 < p.size(); ++k) tris.emplace_back(p[0], p[k], p[k + 1]);
    fan = with_faces(fan, tris);
    if (signed_volume(fan.V, fan.F) < 0)
      for (auto& p : polygons) std::reverse(p.begin(), p.end());
  }
  std::map<size_t, int> sizes;
  for (const auto& p : polygons) ++sizes[p.size()];
  ASSERT_EQ(sizes.size(), 3u);  // triangles, quads, hexagons

  // Vertices: float x y z, float normals, uchar colours and alpha, a double quality;
  // an extra element between vertices and faces; faces: the list, then a flags byte.
  std::string ply = "ply\nformat binary_little_endian 1.0\ncomment robustness test\nelement vertex " +
                    std::to_string(V.rows()) +
                    "\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\n"
                    "property float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                    "property uchar alpha\nproperty double quality\nelement material 2\nproperty uchar kind\n"
                    "property list uchar float values\nelement face " +
                    std::to_string(polygons.size()) +
                    "\nproperty list uchar int vertex_indices\nproperty uchar flags\nend_header\n";
  Eigen::MatrixX3d Vf(V.rows(), 3);
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    for (int k = 0; k < 3; ++k) {
      put(ply, static_cast<float>(V(v, k)));
      Vf(v, k) = static_cast<float>(V(v, k));
    }
    const Eigen::Vector3f normal = V.row(v).cast<float>().normalized();
    for (int k = 0; k < 3; ++k) put(ply, normal[k]);
    for (int k = 0; k < 4; ++k) put(ply, static_cast<std::uint8_t>((v * 37 + k * 91) % 256));
    put(ply, static_cast<double>(v) / V.rows());
  }
  for (int e = 0; e < 2; ++e) {
    put(ply, static_cast<std::uint8_t>(e));
    put(ply, static_cast<std::uint8_t>(2));
    put(ply, 0.5f);
    put(ply, 1.5f);
  }
  for (const auto& p : polygons) {
    put(ply, static_cast<std::uint8_t>(p.size()));
    for (int i : p) put(ply, static_cast<std::int32_t>(i));
    put(ply, static_cast<std::uint8_t>(p.size() == 6));
  }
  const fs::path path = dir / "torus.ply";
  std::ofstream(path, std::ios::binary) << ply;

  const MeshFile file = read_mesh(path);
  EXPECT_TRUE(file.warnings.empty());
  ASSERT_EQ(file.mesh.V.rows(), 51200);
  EXPECT_EQ(file.mesh.V, Vf);
  EXPECT_EQ(file.polygons, polygons);
  size_t triangles = 0;
  for (const auto& p : polygons) triangles += p.size() - 2;
  EXPECT_EQ(static_cast<size_t>(file.mesh.F.rows()), triangles);

  const MeshDiagnostics d = diagnose_mesh(file.mesh);
  EXPECT_TRUE(d.closed && d.manifold) << problems_of(d);
  EXPECT_TRUE(d.problems.empty()) << problems_of(d);
  EXPECT_EQ(d.components, 1);
  EXPECT_NEAR(d.volume / (2 * std::numbers::pi * std::numbers::pi * 3), 1.0, 1e-3);  // 2π² R r²

  // Hold the ring at u = 0, lift the one opposite (u = π).
  const ResolvedConstraints c = constraints_on(file.mesh, R"({"name":"held","select":{"box":{"min":[1.9,-0.2,-2],"max":[4.1,0.2,2]}}},
      {"name":"lifted","select":{"box":{"min":[-4.1,-0.2,-2],"max":[-1.9,0.2,2]}},"translate":[0,0,1.5]})");
  for (const Job& run : {all_runs[0], all_runs[1], all_runs[3]})
    expect_good(file.mesh, c, run, attempt(file.mesh, c, run, nullptr, 3), "torus");

  // Written back, the polygons stay polygons and the positions are kept exactly.
  write_mesh(dir / "torus_out.ply", file, file.mesh.V);
  const MeshFile back = read_mesh(dir / "torus_out.ply");
  EXPECT_EQ(back.polygons, polygons);
  EXPECT_EQ(back.mesh.V, file.mesh.V);
}

// === constraints at the limits of double ===================================================

TEST(RobustConstraints, HugeAxesAndAnglesStillRotate) {
  Eigen::MatrixX3d V(2, 3);
  V << 0, 1, 0, 0, 0, 0;
  // An axis whose squared norm overflows, and one that underflows to a refusal.
  const ResolvedConstraints r = resolve_constraints(parse_constraints(R"({"groups":[
      {"name":"spin","select":{"vertices":[0]},"rotate":{"axis":[1e200,0,0],"degrees":90}}]})"), V);
  EXPECT_LE((r.targets.row(0) - Eigen::RowVector3d(0, 0, 1)).norm(), 1e-15);
  // Angles far beyond a turn: whole turns do nothing, nothing overflows.
  for (const char* degrees : {"450", "-270", "1e20", "1e308", "-1.7e308"}) {
    const ResolvedConstraints t = resolve_constraints(
        parse_constraints(std::string(R"({"groups":[{"name":"spin","select":{"vertices":[0]},"rotate":{"axis":[1,0,0],"degrees":)") +
                          degrees + "}}]}"),
        V);
    EXPECT_TRUE(t.targets.allFinite()) << degrees;
    EXPECT_NEAR(t.targets.row(0).norm(), 1.0, 1e-12) << degrees;  // a rotation about the origin
  }
  EXPECT_LE((resolve_constraints(parse_constraints(R"({"groups":[{"name":"spin","select":{"vertices":[0]},
      "rotate":{"axis":[1,0,0],"degrees":450}}]})"), V).targets.row(0) - Eigen::RowVector3d(0, 0, 1)).norm(), 1e-12);
}

TEST(RobustConstraints, NonFiniteTargetsAreRefusedNamingTheGroupAndVertex) {
  Eigen::MatrixX3d V(2, 3);
  V << 1e99, 0, 0, 0, 0, 0;
  try {
    resolve_constraints(parse_constraints(R"({"groups":[{"name":"held","select":{"vertices":[1]}},
        {"name":"far","select":{"vertices":[0]},"translate":[1.7e308,0,0]}]})"), V, "c.json");
    ADD_FAILURE() << "a target at infinity was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("c.json: group \"far\" moves vertex 0 to a non-finite position"));
  }
}

TEST(RobustConstraints, TargetsTooFarForDoublePrecisionAreRefused) {
  // A translate of 1e300 is finite, but the energies (sums of squared lengths) are not:
  // it ran with exit 0 and reported null energies and edge error. Refused as the
  // constraints are resolved, and by the deformer for targets given directly.
  const Mesh m = make_capsule(1, 8, 8, 8);
  const auto far = [](const std::string& x) {
    return parse_constraints(std::string(R"({"groups":[{"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
        {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[)") + x + R"(,0,0]}]})");
  };
  EXPECT_NO_THROW(resolve_constraints(far("1e90"), m.V, "c.json"));
  try {
    resolve_constraints(far("1e300"), m.V, "c.json");
    ADD_FAILURE() << "a target 1e300 away was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("c.json: group \"top\" moves vertex"));
    EXPECT_THAT(e.what(), HasSubstr("beyond ±1e100"));
  }
  ResolvedConstraints c = resolve_constraints(far("1"), m.V);
  c.targets(0, 0) = 1e300;
  Deformer d(m);
  d.set_constraints(c.vertices);
  Eigen::MatrixX3d U;
  EXPECT_THAT([&] { d.solve(c.targets, U); }, ThrowsMessage<InvalidInput>(HasSubstr("beyond ±1e100")));
  Mesh huge = m;
  huge.V(3, 1) = -1e120;
  EXPECT_THAT([&] { Deformer{huge}; }, ThrowsMessage<InvalidInput>(HasSubstr("rest mesh: vertex 3 has a coordinate beyond ±1e100")));
}

TEST(RobustConstraints, AHandleFarBeyondTheShapesReachIsWarnedAbout) {
  // The capsule's top moved 10 and 100 bounding-box diagonals: every method gives a
  // finite result on its targets, a stretched one (edge error 7-84), which only LSE's
  // and ARAP's folded edges, when there were any, warned about. Now the stretch is
  // named; the protocol's bend (edge error 0.06-0.15) gets no such warning.
  const Mesh m = capsule();
  const Skeleton skeleton = capsule_skeleton(8);
  const double diagonal = bounding_box_diagonal(m.V);
  auto stretched = [](const Attempt& a) {
    for (const std::string& w : a.result.warnings)
      if (w.find("the surface is stretched") != std::string::npos) return true;
    return false;
  };
  for (const double far : {10.0, 100.0}) {
    std::ostringstream groups;
    groups.precision(17);
    groups << R"({"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},)"
           << R"({"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[)" << far * diagonal
           << ",0,0]}";
    const ResolvedConstraints c = constraints_on(m, groups.str());
    for (const Job& run : all_runs) {
      const Attempt a = attempt(m, c, run, &skeleton, 10);
      ASSERT_TRUE(a.ok) << a.error;
      EXPECT_TRUE(a.result.U.allFinite()) << run.name();
      EXPECT_LE(a.result.errors.handle_error, 1e-9 * far * diagonal) << run.name();
      EXPECT_GT(a.result.errors.edge_error, 0.5) << run.name();
      EXPECT_TRUE(stretched(a)) << far << " diagonals, " << run.name();
    }
  }
  const ResolvedConstraints bend = test::capsule_bend(m);
  for (const Job& run : all_runs) {
    const Attempt a = attempt(m, bend, run, &skeleton, 10);
    ASSERT_TRUE(a.ok) << a.error;
    EXPECT_LT(a.result.errors.edge_error, 0.5) << run.name();
    EXPECT_FALSE(stretched(a)) << run.name();
  }
  // 1e20 away: the percentage went through lround, which overflowed past 9e16 and said
  // "its edges change length by -9223372036854775808%".
  const ResolvedConstraints very_far = constraints_on(
      m, R"({"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},)"
         R"({"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[1e20,0,-3]})");
  const Attempt a = attempt(m, very_far, all_runs.front(), &skeleton, 3);
  ASSERT_TRUE(a.ok) << a.error;
  ASSERT_GT(a.result.errors.edge_error, 1e17);
  bool named = false;
  for (const std::string& w : a.result.warnings) {
    const std::string lead = "its edges change length by ";
    if (const size_t at = w.find(lead); at != std::string::npos) {
      named = true;
      const double percent = std::stod(w.substr(at + lead.size()));
      EXPECT_NEAR(percent / (100 * a.result.errors.edge_error), 1.0, 0.01) << w;
    }
  }
  EXPECT_TRUE(named);
}

// The volume constraint puts back what the method loses, along its one direction: with a
// stiff skeleton and the least-squares step the bend loses a fifth of its volume, and
// putting it back stretched the 1,794-vertex capsule's edges by 371% (λ = 100), under a
// warning that blamed only the handles. It now names the constraint too.
TEST(RobustConstraints, AStretchUnderTheVolumeConstraintNamesItToo) {
  const Mesh m = make_capsule(1, 8, 24, 48);
  const Skeleton skeleton = capsule_skeleton(8);
  DeformOptions o;
  o.method = Method::SkeletonArap;
  o.skeleton_weight = 100;
  o.global_step = GlobalStep::LeastSquares;
  o.volume = VolumeConstraint::Global;
  const ResolvedConstraints bend = test::capsule_bend(m);
  SolveOptions so;
  so.iterations = 10;
  const DeformResult r = deform(m, bend, o, so, &skeleton);
  ASSERT_GT(r.errors.edge_error, 0.5);
  EXPECT_LT(r.volume_target_error, 1e-10);
  const auto warned = std::find_if(r.warnings.begin(), r.warnings.end(),
                                   [](const std::string& w) { return w.find("the surface is stretched") != std::string::npos; });
  ASSERT_NE(warned, r.warnings.end());
  EXPECT_THAT(*warned, HasSubstr("or the volume constraint puts back more volume than the method's weights let it move"));
  o.volume = VolumeConstraint::Off;  // without it: no stretch, and no such clause anywhere
  const DeformResult alone = deform(m, bend, o, so, &skeleton);
  EXPECT_LT(alone.errors.edge_error, 0.5);
  for (const std::string& w : alone.warnings) EXPECT_THAT(w, ::testing::Not(HasSubstr("volume constraint puts back")));
}

// === stress: seeded random drags ==========================================================

namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr bool sanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool sanitized = true;
#else
constexpr bool sanitized = false;
#endif
#else
constexpr bool sanitized = false;
#endif
/// Drags per method and shape: 1000, or 100 in a sanitizer build (ten times slower).
constexpr int drags_per_method = sanitized ? 100 : 1000;

struct StressShape {
  std::string name;
  Mesh mesh;
  ResolvedConstraints constraints;
  Skeleton skeleton;
};

/// Rotation by `angle` about a random axis.
Eigen::Matrix3d random_turn(std::mt19937& rng, double max_angle) {
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  return Eigen::AngleAxisd(max_angle * u(rng), axis).toRotationMatrix();
}

/// Drags the handles (the constrained vertices whose target is not their rest position)
/// along a seeded random walk of translations and rotations, with a jump every 100
/// drags; a warm-started Deformer, 3 iterations per drag, for every method.
void random_drags(const StressShape& s, unsigned seed) {
  const Mesh& m = s.mesh;
  const ResolvedConstraints& c = s.constraints;
  const double diagonal = bounding_box_diagonal(m.V);
  std::vector<Eigen::Index> handles;
  Eigen::RowVector3d centre = Eigen::RowVector3d::Zero();
  for (Eigen::Index k = 0; k < c.targets.rows(); ++k)
    if ((c.targets.row(k) - m.V.row(c.vertices[k])).norm() > 0) {
      handles.push_back(k);
      centre += c.targets.row(k);
    }
  ASSERT_FALSE(handles.empty()) << s.name;
  centre /= static_cast<double>(handles.size());

  for (const Method method : {Method::Lse, Method::Arap, Method::SkeletonArap}) {
    const std::string label = s.name + " " + to_string(method);
    const auto start = std::chrono::steady_clock::now();
    DeformOptions o;
    o.method = method;
    SkeletonEdges edges;
    if (method == Method::SkeletonArap) edges = correlate_skeleton(m, s.skeleton);
    Deformer d(m, o, method == Method::SkeletonArap ? &edges : nullptr);
    d.set_constraints(c.vertices);
    Eigen::MatrixX3d U;
    SolveOptions first;
    first.iterations = 3;
    d.solve(c.targets, U, first);
    SolveOptions frame;
    frame.iterations = 3;
    frame.warm_start = true;
    frame.final_energy = false;

    std::mt19937 rng(seed + static_cast<unsigned>(method));
    std::uniform_real_distribution<double> uni(-1, 1);
    Eigen::RowVector3d offset = Eigen::RowVector3d::Zero();
    Eigen::Matrix3d turn = Eigen::Matrix3d::Identity();
    Eigen::MatrixX3d targets = c.targets;
    int failures = 0;
    double worst_handle = 0, worst_move = 0;
    for (int drag = 0; drag < drags_per_method; ++drag) {
      const Eigen::RowVector3d step(uni(rng), uni(rng), uni(rng));
      if (drag % 100 == 99) {  // a jump: a far target, a large turn
        offset = 0.4 * diagonal * step;
        turn = random_turn(rng, 1.0);
      } else {
        offset += 0.02 * diagonal * step;
        turn = turn * random_turn(rng, 0.05);
      }
      if (offset.norm() > 0.5 * diagonal) offset *= 0.5 * diagonal / offset.norm();
      for (Eigen::Index k : handles)
        targets.row(k) = centre + (c.targets.row(k) - centre) * turn.transpose() + offset;
      try {
        const SolveReport r = d.solve(targets, U, frame);
        const double move = (U - m.V).rowwise().norm().maxCoeff();
        worst_handle = std::max(worst_handle, r.handle_error);
        worst_move = std::max(worst_move, move);
        const bool ok = U.allFinite() && d.skeleton_positions().allFinite() && r.handle_error <= 1e-9 * diagonal &&
                        move <= 5 * diagonal;
        if (!ok && failures++ < 3)
          ADD_FAILURE() << label << ", drag " << drag << ": finite " << U.allFinite() << ", handle error "
                        << r.handle_error << ", largest move " << move << " (diagonal " << diagonal << ")";
      } catch (const Error& e) {
        if (failures++ < 3) ADD_FAILURE() << label << ", drag " << drag << ": " << e.what();
      }
    }
    EXPECT_EQ(failures, 0) << label;
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("[ stress   ] %-22s %d drags x 3 iterations: %.2f s, worst handle error %.2g, largest move %.2g "
                "diagonals\n",
                label.c_str(), drags_per_method, seconds, worst_handle, worst_move / diagonal);
  }
}

fs::path source_data(const std::string& name) { return fs::path(SKELARAP_SOURCE_DIR) / "data" / name; }

}  // namespace

TEST(RobustStress, RandomDragsOnTheCapsule) {
  const fs::path bench = test::shared_dir() / "bench";
  StressShape s;
  if (fs::exists(bench / "meshes" / "capsule_1794.off")) {
    s.name = "capsule_1794";
    s.mesh = read_mesh(bench / "meshes" / "capsule_1794.off").mesh;
    s.constraints = resolve_constraints(read_constraints(bench / "capsule_bend.constraints.json"), s.mesh.V);
    s.skeleton = read_skeleton(bench / "capsule.skeleton.json");
  } else {
    s.name = "make_capsule";
    s.mesh = make_capsule(1, 8, 32, 56);
    s.constraints = test::capsule_bend(s.mesh);
    s.skeleton = capsule_skeleton(8);
  }
  random_drags(s, 7001);
}

TEST(RobustStress, RandomDragsOnTheCactus) {
  SKELARAP_SHARED_MESH(mesh, "meshes/cactus.off");
  StressShape s{"cactus", mesh, resolve_constraints(read_constraints(source_data("cactus.constraints.json")), mesh.V),
                read_skeleton(source_data("cactus_trunk.skeleton.json"))};
  random_drags(s, 7002);
}

TEST(RobustStress, RandomDragsOnTheHorse) {
  SKELARAP_SHARED_MESH(mesh, "meshes/horse_tri.off");
  StressShape s{"horse", mesh, resolve_constraints(read_constraints(source_data("horse.constraints.json")), mesh.V),
                read_skeleton(source_data("horse.skeleton.json"))};
  random_drags(s, 7003);
}

// === output safety of the CLI ============================================================

namespace {

using test::CliRun;
using test::cli;
using test::quote;

#define REQUIRE_CLI() \
  if (std::string(SKELARAP_CLI_PATH).empty()) GTEST_SKIP() << "the CLI is not built"

std::string read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void write_bytes(const fs::path& path, const std::string& bytes) { std::ofstream(path, std::ios::binary) << bytes; }

/// A small capsule, its bend, its skeleton, in a fresh folder.
struct CliInputs {
  test::TempDir dir;
  fs::path mesh = dir / "capsule.off", bend = dir / "bend.json", skeleton = dir / "capsule.skeleton.json";
  CliInputs() {
    write_mesh(mesh, make_capsule(1, 8, 8, 8));
    write_bytes(bend, R"({"groups":[{"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
        {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[5,0,-3]}]})");
    write_bytes(skeleton, R"({"joints":[[0,0,0],[0,0,8]],"bones":[[0,1]]})");
  }
  std::string deform(const std::string& extra) const {
    return "deform " + quote(mesh) + " -c " + quote(bend) + " " + extra;
  }
};

}  // namespace

namespace {
// The error columns of `skelarap demo`'s tables (volume, edge and handle error, folded
// edges; not the times), by "shape/method": from its output, or from the README's copy of it.
std::map<std::string, std::array<double, 4>> demo_table(const std::string& text) {
  static const std::regex shape_line(R"(^(\w+) \(\d+ vertices\), \d+ iterations:)");
  static const std::regex row(R"(^  (\S+(?: \S+)*?)\s{2,}([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)\s+(\d+)\s+[0-9.]+\s*$)");
  std::map<std::string, std::array<double, 4>> table;
  std::istringstream in(text);
  std::string line, shape;
  std::smatch m;
  while (std::getline(in, line)) {
    if (std::regex_search(line, m, shape_line)) shape = m[1];
    else if (!shape.empty() && std::regex_match(line, m, row))
      table[shape + "/" + m[1].str()] = {std::stod(m[2]), std::stod(m[3]), std::stod(m[4]), std::stod(m[5])};
  }
  return table;
}
}  // namespace

TEST(RobustCli, DemoWritesEveryMethodAndItsReport) {
  // The README's first command ends in `skelarap demo`: every file it lists, and the
  // figures the README's table shows in kind (the volume held exactly with --volume,
  // skeleton-ARAP keeping more of it than ARAP).
  REQUIRE_CLI();
  test::TempDir tmp;
  const CliRun r = cli("demo " + quote(tmp.path));
  ASSERT_EQ(r.status, 0) << r.output;
  const bool extracted = skeleton_extraction_available();
  // The README prints this table: its errors must be what the demo gives (to the last
  // digit shown, with one unit of slack for another CPU's rounding).
  std::ifstream readme(fs::path(SKELARAP_SOURCE_DIR) / "README.md");
  ASSERT_TRUE(readme) << "README.md not found";
  const auto documented = demo_table(std::string(std::istreambuf_iterator<char>(readme), {}));
  const auto printed = demo_table(r.output);
  EXPECT_EQ(printed.size(), extracted ? 10u : 8u) << r.output;
  for (const auto& [key, errors] : printed) {
    ASSERT_TRUE(documented.count(key)) << key << " is not in the README's demo table";
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(errors[k], documented.at(key)[k], 1.5e-4) << key << " column " << k;
    EXPECT_EQ(errors[3], documented.at(key)[3]) << key << " folded edges";
  }
  for (const std::string shape : {"capsule", "cactus"}) {
    std::vector<std::string> files = {"rest.obj", "lse.obj", "arap.obj", "skeleton-arap.obj", "skeleton-arap-volume.obj",
                                      "skeleton-edges.obj", "constraints.json", "skeleton.json", "report.json"};
    if (extracted) files.insert(files.end(), {"skeleton-arap-extracted.obj", "extracted.skeleton.json"});
    for (const std::string& f : files) EXPECT_TRUE(fs::exists(tmp.path / shape / f)) << shape << "/" << f;
    std::ifstream in(tmp.path / shape / "report.json");
    const auto report = nlohmann::json::parse(in);
    const auto& runs = report.at("runs");
    ASSERT_EQ(runs.size(), extracted ? 5u : 4u) << shape;
    std::map<std::string, double> volume_error, edge_error;
    for (const auto& run : runs) {
      const std::string key = run.at("method").get<std::string>() + "/" + run.at("volume_constraint").get<std::string>();
      if (!run.contains("skeleton")) volume_error[key] = run.at("volume_error").get<double>();
      if (!run.contains("skeleton")) edge_error[key] = run.at("edge_error").get<double>();
      EXPECT_LT(run.at("handle_error").get<double>(), 1e-9) << shape << " " << key;
      // The demo's poses are sound ones (the cactus's top turned with its bend): the
      // rotation-aware methods leave no crease.
      if (key != "lse/off") EXPECT_EQ(run.at("folded_edges").get<int>(), 0) << shape << " " << key;
    }
    EXPECT_LT(volume_error.at("skeleton-arap/global"), 1e-10) << shape;
    EXPECT_LT(volume_error.at("skeleton-arap/off"), volume_error.at("arap/off")) << shape;
    EXPECT_LT(edge_error.at("arap/off"), edge_error.at("lse/off")) << shape;
    // The files it writes repeat its skeleton-ARAP run with `skelarap deform`.
    const fs::path dir = tmp.path / shape;
    const CliRun again = cli("deform " + quote(dir / "rest.obj") + " -c " + quote(dir / "constraints.json") +
                             " -m skeleton-arap -s " + quote(dir / "skeleton.json") + " -n 100 -o " + quote(dir / "again.obj"));
    ASSERT_EQ(again.status, 0) << again.output;
    const auto again_report = nlohmann::json::parse(again.output.substr(again.output.find('{')));
    EXPECT_NEAR(again_report.at("volume_error").get<double>(), volume_error.at("skeleton-arap/off"), 1e-9) << shape;
  }
}

TEST(RobustCli, ReportCountsTheAxisEdges) {
  REQUIRE_CLI();
  const CliInputs in;
  const std::string skeleton = "-m skeleton-arap -n 3 -s " + quote(in.skeleton) + " ";
  CliRun r = cli(in.deform(skeleton + "--axis-weight 10"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("\"axis_weight\": 10.0"));
  EXPECT_THAT(r.output, ::testing::ContainsRegex("\"axis_edges\": [1-9]"));
  r = cli(in.deform(skeleton));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("\"axis_edges\": 0"));
  r = cli(in.deform(skeleton + "--axis-weight -1"));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.output, HasSubstr("--axis-weight: must be 0 (no axis edges) or a number from 1e-6 to 1e6, got -1"));
}

TEST(RobustCli, ConvertOrientTurnsInsideOutPartsAndKeepsPolygonsAndAttributes) {
  REQUIRE_CLI();
  const CliInputs in;
  // A cube of quads with texture and normal indices, beside a tetrahedron exported
  // inside-out.
  const fs::path obj = in.dir / "parts.obj", fixed = in.dir / "fixed.obj";
  write_bytes(obj, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
                   "v 3 0 0\nv 4 0 0\nv 3 1 0\nv 3 0 1\nvt 0 0\nvn 0 0 1\n"
                   "f 1/1/1 4/1/1 3/1/1 2/1/1\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n"
                   "f 9 10 11\nf 9 12 10\nf 9 11 12\nf 10 12 11\n");
  CliRun r = cli("info " + quote(obj));
  EXPECT_THAT(r.output, HasSubstr("1 part of the mesh is inside-out (the part of vertex 8, 4 vertices)"));
  EXPECT_THAT(r.output, HasSubstr("skelarap convert --orient"));
  r = cli("convert " + quote(obj) + " --orient -o " + quote(fixed));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("oriented: 4 of 16 triangles turned (1 part turned whole)"));
  EXPECT_THAT(r.output, Not(HasSubstr("normals (vn)")));  // (the tetrahedron has none)
  r = cli("info " + quote(fixed));
  EXPECT_THAT(r.output, HasSubstr("problems:    none")) << r.output;
  const MeshFile back = read_mesh(fixed);
  ASSERT_EQ(back.polygons.size(), 10u);
  EXPECT_EQ(back.polygons[0], (std::vector<int>{0, 3, 2, 1}));  // the cube's quads as they were
  EXPECT_EQ(back.polygons[6], (std::vector<int>{8, 10, 9}));    // the tetrahedron's first, first corner kept
  EXPECT_EQ(back.polygon_normals[0], (std::vector<int>{0, 0, 0, 0}));
  // A turned face with normals is said to keep them as read; a scene is refused.
  const fs::path inverted = in.dir / "inverted.obj";
  write_bytes(inverted, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1 4 2\nf 1 3 4\nf 2 4 3\n");
  r = cli("convert " + quote(inverted) + " --orient -o " + quote(in.dir / "out.obj"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("oriented: 4 of 4 triangles turned"));
  EXPECT_THAT(r.output, HasSubstr("the file's normals (vn) are kept as read"));
  if (have_scene_formats()) {
    const fs::path glb = in.dir / "capsule.glb";
    ASSERT_EQ(cli("convert " + quote(in.mesh) + " -o " + quote(glb)).status, 0);
    r = cli("convert " + quote(glb) + " --orient -o " + quote(in.dir / "oriented.glb"));
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.output, HasSubstr("convert it to OBJ, PLY or OFF first"));
    EXPECT_FALSE(fs::exists(in.dir / "oriented.glb"));
  }
}

TEST(RobustCli, ConvertAndDeformAScene) {
  REQUIRE_CLI();
  if (!have_scene_formats()) GTEST_SKIP() << "built without assimp";
  const CliInputs in;
  const fs::path glb = in.dir / "capsule.glb", posed = in.dir / "posed.glb";
  CliRun r = cli("convert " + quote(in.mesh) + " -o " + quote(glb));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("wrote"));
  // The scene deforms as the mesh it came from does (single precision apart).
  r = cli("deform " + quote(glb) + " -c " + quote(in.bend) + " -m arap -n 5 -o " + quote(posed));
  ASSERT_EQ(r.status, 0) << r.output;
  const CliRun from_off = cli(in.deform("-m arap -n 5"));
  ASSERT_EQ(from_off.status, 0) << from_off.output;
  const auto volume_error = [](const std::string& report) {
    return nlohmann::json::parse(report.substr(report.find('{')))["volume_error"].get<double>();
  };
  EXPECT_NEAR(volume_error(r.output), volume_error(from_off.output), 1e-5);
  const MeshFile result = read_mesh(posed);
  EXPECT_EQ(result.mesh.V.rows(), read_mesh(in.mesh).mesh.V.rows());
  EXPECT_GT(result.mesh.V.col(0).maxCoeff(), 4.0);  // the top went to x ≈ 5
  // A scene without bones has no rig to take a skeleton from.
  for (const std::string& args : {"deform " + quote(glb) + " -c " + quote(in.bend) + " -m skeleton-arap -s rig",
                                  "extract-skeleton " + quote(glb) + " --from-rig -o " + quote(in.dir / "rig.json")}) {
    r = cli(args);
    EXPECT_EQ(r.status, 1) << args;
    EXPECT_THAT(r.output, HasSubstr("no mesh of the scene has bones")) << args;
  }
  EXPECT_FALSE(fs::exists(in.dir / "rig.json"));
  // convert refuses what it cannot write, and writes nothing.
  r = cli("convert " + quote(glb) + " -o " + quote(in.dir / "capsule.blend"));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.output, HasSubstr(".gltf, .glb"));
  EXPECT_FALSE(fs::exists(in.dir / "capsule.blend"));
}

TEST(RobustCli, OutputInAMissingFolderIsRefusedBeforeAnyWork) {
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path missing = in.dir / "missing";
  const std::string skeleton = "-m skeleton-arap -s " + quote(in.skeleton) + " ";
  for (const std::string& args :
       {in.deform("-o " + quote(missing / "out.obj")), in.deform("--report " + quote(missing / "report.json")),
        in.deform(skeleton + "--skeleton-edges " + quote(missing / "edges.obj")),
        "skeleton-edges " + quote(in.mesh) + " -s " + quote(in.skeleton) + " -o " + quote(missing / "edges.obj")}) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: "));
    EXPECT_THAT(r.output, HasSubstr(missing.string() + " does not exist")) << args;
    EXPECT_FALSE(fs::exists(missing));
  }
  // Before any work: with a missing input mesh too, the output folder is what is reported.
  const CliRun r = cli("deform " + quote(in.dir / "no-such-mesh.off") + " -c " + quote(in.bend) + " -o " +
                       quote(missing / "out.obj"));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.output, HasSubstr("does not exist"));
  EXPECT_THAT(r.output, ::testing::Not(HasSubstr("no-such-mesh")));
}

TEST(RobustCli, OutputWhoseParentIsAFileIsRefused) {
  REQUIRE_CLI();
  // The way to an unwritable output folder that stops root too (chmod does not).
  const CliInputs in;
  const fs::path file = in.dir / "notes.txt";
  write_bytes(file, "not a folder\n");
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  for (const std::string& args : {in.deform("-o " + quote(file / "out.obj")),
                                  in.deform("--report " + quote(file / "report.json")),
                                  "skeleton-edges " + quote(in.mesh) + " -s " + quote(in.skeleton) + " -o " +
                                      quote(file / "edges.obj")}) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: "));
    EXPECT_THAT(r.output, HasSubstr(file.string() + " is not a folder")) << args;
  }
  EXPECT_EQ(read_bytes(file), "not a folder\n");
  EXPECT_EQ(test::folder_entries(in.dir.path), before);
}

TEST(RobustCli, ExtractSkeletonWritesASkeletonThatDeformReads) {
  REQUIRE_CLI();
  if (!skeleton_extraction_available()) GTEST_SKIP() << "built without CGAL";
  const CliInputs in;
  const fs::path out = in.dir / "extracted.json";
  CliRun r = cli("extract-skeleton " + quote(in.mesh) + " -o " + quote(out));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("2 ends, 0 branch joints"));
  EXPECT_GE(read_skeleton(out).bones.size(), 1u);
  r = cli(in.deform("-m skeleton-arap -n 3 -s " + quote(out)));
  EXPECT_EQ(r.status, 0) << r.output;
  r = cli(in.deform("-m skeleton-arap -n 3 -s auto"));
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("\"skeleton_points\""));
  // An open mesh: refused, naming why, and no output file.
  const fs::path open = in.dir / "grid.obj", refused = in.dir / "refused.json";
  write_mesh(open, make_grid(5));
  r = cli("extract-skeleton " + quote(open) + " -o " + quote(refused));
  EXPECT_EQ(r.status, 1);
  // Naming the mesh's file, as the volume constraint's refusal does.
  EXPECT_THAT(r.output, HasSubstr("error: " + open.string() + ": skeleton extraction needs a closed, manifold triangle mesh"));
  EXPECT_FALSE(fs::exists(refused));
  const fs::path edges = in.dir / "refused.obj";
  r = cli("skeleton-edges " + quote(open) + " -s auto -o " + quote(edges));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.output, HasSubstr("error: " + open.string() + ": skeleton extraction needs a closed, manifold triangle mesh"));
  EXPECT_FALSE(fs::exists(edges));
}

TEST(RobustCli, ProgressNamesEachStepOfALongRun) {
  // A 1M-vertex deform sat silent through its set-up (24-48 s, LSE 2 min) and showed its
  // iterations only from -n 20, and only on a terminal. --progress prints each step and
  // its time, also into a pipe or a file (one line per iteration there).
  REQUIRE_CLI();
  const CliInputs in;
  CliRun r = cli(in.deform("-m arap -n 3 --progress -o " + quote(in.dir / "bent.obj")));
  ASSERT_EQ(r.status, 0) << r.output;
  for (const std::string& step : {"reading " + in.mesh.string() + " ... done (", std::string("setting up arap on "),
                                  std::string("weights, ordering and factorization) ... done ("),
                                  std::string("iteration 1/3  energy "), std::string("iteration 3/3  energy "),
                                  "writing " + (in.dir / "bent.obj").string() + " ... done ("})
    EXPECT_THAT(r.output, HasSubstr(step));
  r = cli(in.deform("-m lse --progress"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("solving lse on "));
  EXPECT_THAT(r.output, Not(HasSubstr("iteration 1/")));
  // A step that fails ends its line: the error starts one of its own.
  const fs::path outside = in.dir / "outside.json";
  write_bytes(outside, R"({"joints":[[10,10,0],[10,10,8]],"bones":[[0,1]]})");
  r = cli(in.deform("-m skeleton-arap -s " + quote(outside) + " --progress"));
  ASSERT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("factorization) ...\nerror: "));
  // Without it, a pipe gets no progress (a script's stderr: warnings and errors only).
  r = cli(in.deform("-m arap -n 30"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("iteration 1/")));
  EXPECT_THAT(r.output, Not(HasSubstr("setting up")));
  if (skeleton_extraction_available()) {
    r = cli("extract-skeleton " + quote(in.mesh) + " --progress -o " + quote(in.dir / "s.json"));
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("extracting a skeleton from "));
  }
}

TEST(RobustCli, RunningOutOfMemoryIsSaidSoNotAsStdBadAlloc) {
  // Under a memory limit (ulimit -v, as batch schedulers set it) a big mesh ended in
  // "error: std::bad_alloc". The limit here: the least that reads a small mesh (found by
  // bisection, so it follows this machine's libraries), plus 16 MB; the mesh read under
  // it needs some 60 MB more.
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path big = in.dir / "big.off";
  write_mesh(big, make_capsule(1, 8, 256, 384));  // 107k vertices, 8 MB
  const auto info_under = [&](long kb, const fs::path& mesh) {
    return test::run_command("ulimit -v " + std::to_string(kb) + " && " + quote(std::string(SKELARAP_CLI_PATH)) + " info " +
                       quote(mesh));
  };
  long lo = 1 << 14, hi = 1 << 22;  // 16 MB .. 4 GB
  if (info_under(hi, in.mesh).status != 0)
    GTEST_SKIP() << "the CLI does not run under ulimit -v 4 GB (a sanitizer's shadow memory?)";
  while (hi - lo > 2048) {
    const long mid = (lo + hi) / 2;
    (info_under(mid, in.mesh).status == 0 ? hi : lo) = mid;
  }
  const CliRun r = info_under(hi + 16 * 1024, big);
  ASSERT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("error: out of memory on " + big.string() + ": this run needs more memory than"));
  EXPECT_THAT(r.output, Not(HasSubstr("bad_alloc")));
}

TEST(RobustCli, OutputFolderWithoutWritePermission) {
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path locked = in.dir / "locked";
  fs::create_directories(locked);
  fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read |
                              fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
  if (access(locked.c_str(), W_OK) == 0) {  // root (or CAP_DAC_OVERRIDE): permissions do not stop it
    fs::permissions(locked, fs::perms::owner_all);
    GTEST_SKIP() << "running as root: a read-only folder is writable for this process; "
                    "RobustCli.OutputWhoseParentIsAFileIsRefused covers an unwritable output folder";
  }
  const CliRun r = cli(in.deform("-o " + quote(locked / "out.obj")));
  fs::permissions(locked, fs::perms::owner_all);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr(locked.string() + " is not writable"));
  EXPECT_TRUE(test::folder_entries(locked).empty());
}

TEST(RobustCli, AnOutputThatIsAFolderIsRefusedBeforeAnyWork) {
  // The rename onto the folder failed after the work, and an earlier output of the run
  // had replaced its file by then: `-o keep.obj --report DIR` lost keep.obj, and
  // `extract-skeleton -o DIR --curve curve.obj` left curve.obj behind.
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path folder = in.dir / "taken.json", obj_folder = in.dir / "taken.obj", keep = in.dir / "keep.obj";
  for (const fs::path& f : {folder, obj_folder}) fs::create_directories(f / "inside");
  write_bytes(keep, "keep\n");
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const std::string skeleton = "-m skeleton-arap -n 2 -s " + quote(in.skeleton) + " ";
  const std::vector<std::pair<std::string, std::string>> runs = {
      {in.deform("-n 2 -o " + quote(keep) + " --report " + quote(folder)), "report " + folder.string()},
      {in.deform(skeleton + "-o " + quote(keep) + " --skeleton-edges " + quote(obj_folder)),
       "skeleton edges output " + obj_folder.string()},
      {in.deform("-n 2 -o " + quote(obj_folder)), "output mesh " + obj_folder.string()},
      {"extract-skeleton " + quote(in.mesh) + " -o " + quote(folder) + " --curve " + quote(in.dir / "curve.obj"),
       "output skeleton " + folder.string()},
      {"convert " + quote(in.mesh) + " -o " + quote(obj_folder), "output " + obj_folder.string()},
  };
  for (const auto& [args, subject] : runs) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: " + subject + " is a folder: give a file name")) << args;
    EXPECT_EQ(read_bytes(keep), "keep\n") << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
    for (const fs::path& f : {folder, obj_folder}) EXPECT_EQ(test::folder_entries(f), std::vector<std::string>{"inside"}) << args;
  }
  // Before any work: the missing constraints file is not what is reported.
  const CliRun r = cli("deform " + quote(in.mesh) + " -c " + quote(in.dir / "missing.json") + " --report " + quote(folder));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.output, HasSubstr("is a folder"));
}

TEST(RobustCli, TheDemoWritesAllItsFilesOrNone) {
  // Its second shape's first file is a folder: the first shape's files, written by then,
  // are taken back, and the folders the demo made.
  REQUIRE_CLI();
  test::TempDir tmp;
  fs::create_directories(tmp / "out" / "cactus" / "rest.obj");
  const CliRun r = cli("demo " + quote(tmp / "out"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("error: cannot write " + (tmp / "out" / "cactus" / "rest.obj").string() + ": it is a folder"));
  EXPECT_EQ(test::folder_entries(tmp / "out"), std::vector<std::string>{"cactus"});
  EXPECT_EQ(test::folder_entries(tmp / "out" / "cactus"), std::vector<std::string>{"rest.obj"});
}

TEST(RobustCli, ExistingOutputsAreUntouchedWhenTheRunFails) {
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path out = in.dir / "out.obj", report = in.dir / "report.json", edges = in.dir / "edges.obj";
  write_bytes(out, "precious mesh\n");
  write_bytes(report, "precious report\n");
  write_bytes(edges, "precious edges\n");
  // Inputs that fail at each stage: constraints, resolution, components, volume, mesh, skeleton.
  write_bytes(in.dir / "typo.json", R"({"groups":[{"name":"top","select":{"vertices":[1]},"tranlsate":[1,0,0]}]})");
  write_bytes(in.dir / "empty_group.json",
              R"({"groups":[{"name":"nowhere","select":{"box":{"min":[50,50,50],"max":[60,60,60]}}}]})");
  write_mesh(in.dir / "two_parts.off",
             test::concatenate(make_capsule(1, 8, 8, 8), translated(make_icosphere(1, 1), Eigen::RowVector3d(6, 0, 4))));
  {
    Mesh open = make_capsule(1, 8, 8, 8);
    open.F.conservativeResize(open.F.rows() - 1, 3);
    write_mesh(in.dir / "open.off", open);
  }
  write_bytes(in.dir / "garbage.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n");
  write_bytes(in.dir / "far.skeleton.json", R"({"joints":[[50,0,0],[50,0,8]],"bones":[[0,1]]})");
  const std::string outputs = "-o " + quote(out) + " --report " + quote(report);
  const std::string skeleton_outputs = outputs + " --skeleton-edges " + quote(edges);
  auto deform = [&](const std::string& mesh, const std::string& constraints, const std::string& extra) {
    return "deform " + quote(in.dir / mesh) + " -c " + quote(in.dir / constraints) + " " + extra;
  };
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {deform("capsule.off", "typo.json", outputs), "unknown key \"tranlsate\""},
      {deform("capsule.off", "empty_group.json", outputs), "group \"nowhere\" selects no vertex"},
      {deform("two_parts.off", "bend.json", outputs + " --free-components error"), "has no constrained vertex"},
      {deform("open.off", "bend.json", outputs + " --volume global"), "open.off: the volume constraint needs a closed mesh"},
      {deform("garbage.off", "bend.json", outputs), "garbage.off:"},
      {deform("capsule.off", "bend.json", skeleton_outputs + " -m skeleton-arap -s " + quote(in.dir / "far.skeleton.json")),
       "far.skeleton.json (bone 0 [0, 1]) lies outside the mesh"},  // names the file
      {deform("capsule.off", "bend.json", outputs + " -m nonsense"), "unknown method \"nonsense\""},
  };
  for (const auto& [args, message] : runs) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: ")) << args;
    EXPECT_THAT(r.output, HasSubstr(message)) << args;
    EXPECT_EQ(read_bytes(out), "precious mesh\n") << args;
    EXPECT_EQ(read_bytes(report), "precious report\n") << args;
    EXPECT_EQ(read_bytes(edges), "precious edges\n") << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }

  // A run that works replaces all three, and leaves nothing else behind.
  const CliRun r = cli(deform("capsule.off", "bend.json", skeleton_outputs + " -n 3 -m skeleton-arap -s " +
                                                             quote(in.skeleton)));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(read_mesh(out).mesh.V.rows(), make_capsule(1, 8, 8, 8).V.rows());
  EXPECT_THAT(read_bytes(report), HasSubstr("\"handle_error\""));
  EXPECT_THAT(read_bytes(edges), HasSubstr("l "));
  EXPECT_EQ(test::folder_entries(in.dir.path), before);
}

TEST(RobustCli, AWriteTheDiskRefusesLeavesTheFileThereAndNoHiddenCopy) {
  // `ulimit -f 0` (SIGXFSZ ignored: write(2) fails with EFBIG, as on a full disk): the
  // files were intact, but each left its hidden hard link `.<name>.keep-<hex>` beside it.
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path out = in.dir / "out.obj", report = in.dir / "report.json", skeleton = in.dir / "e.json";
  for (const fs::path& p : {out, report, skeleton}) write_bytes(p, "old\n");
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const auto limited = [](const std::string& args) {
    return test::run_command("trap '' XFSZ; ulimit -f 0; " + quote(std::string(SKELARAP_CLI_PATH)) + " " + args);
  };
  for (const std::string& args : {in.deform("-n 1 -o " + quote(out) + " --report " + quote(report)),
                                  in.deform("-n 1 --report " + quote(report)),
                                  "extract-skeleton " + quote(in.mesh) + " -o " + quote(skeleton)}) {
    const CliRun r = limited(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr(std::string(": ") + std::strerror(EFBIG))) << args;
    for (const fs::path& p : {out, report, skeleton}) EXPECT_EQ(read_bytes(p), "old\n") << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }
}

TEST(RobustCli, StepsWriteEveryFrameOrNone) {
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path frames = in.dir / "frames", out = in.dir / "out.obj", report = in.dir / "report.json";
  fs::create_directory(frames);
  const std::string pattern = (frames / "bend_##.obj").string();
  const CliRun r = cli(in.deform("-n 3 --steps 4 --frames " + quote(pattern) + " -o " + quote(out) + " --report " + quote(report)));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(test::folder_entries(frames), (std::vector<std::string>{"bend_01.obj", "bend_02.obj", "bend_03.obj", "bend_04.obj"}));
  EXPECT_EQ(read_bytes(frames / "bend_04.obj"), read_bytes(out));  // the last step is the result
  const Mesh rest = make_capsule(1, 8, 8, 8), first = read_mesh(frames / "bend_01.obj").mesh;
  // The top a quarter of the way (5, 0, -3) / 4 along its motion at the first step.
  int top = -1;
  for (int v = 0; v < rest.vertex_count() && top < 0; ++v) top = rest.V(v, 2) >= 8 ? v : -1;
  ASSERT_GE(top, 0);
  EXPECT_NEAR((first.V.row(top) - rest.V.row(top) - Eigen::RowVector3d(1.25, 0, -0.75)).norm(), 0.0, 1e-5);
  const std::string report_text = read_bytes(report);
  EXPECT_THAT(report_text, HasSubstr("\"steps\": 4"));
  EXPECT_THAT(report_text, HasSubstr("\"iterations\": 12"));  // 3 per step

  // Refused before any work, nothing written: no run of #, a frame onto another output, a
  // frame in a missing folder, a step count out of range.
  write_bytes(frames / "bend_01.obj", "precious frame\n");
  const std::vector<std::string> before = test::folder_entries(in.dir.path), frames_before = test::folder_entries(frames);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {in.deform("--steps 2 --frames " + quote(frames / "bend.obj")), "needs a run of # for the step number"},
      // (only the last run was numbered: f_#_1.obj; a # in the folder was said to be missing)
      {in.deform("--steps 2 --frames " + quote(frames / "f_#_#.obj")), "the file name has more than one run of #"},
      {in.deform("--steps 2 --frames " + quote(frames / "#" / "f.obj")), "(a # in the folder's name is not one)"},
      {in.deform("--steps 4 --frames " + quote(pattern) + " -o " + quote(frames / "bend_03.obj")), "is also the output mesh"},
      {in.deform("--steps 2 --frames " + quote(in.dir / "missing" / "f_#.obj")), "missing"},
      {in.deform("--steps 2 --frames " + quote(frames / "f_#.xyz")), "f_1.xyz"},
      {in.deform("--steps 0"), "--steps"},
      // f_100 after f_99 would sort before f_11 (the frames were written so, unpadded).
      {in.deform("-n 0 --steps 100 --frames " + quote(pattern)), "its run of 2 # holds step numbers up to 99, but --steps 100 needs 3 digits"},
      {"deform " + quote(in.mesh) + " -c " + quote(in.dir / "none.json") + " --steps 2 --frames " + quote(pattern), "none.json"},
  };
  for (const auto& [args, message] : runs) {
    const CliRun bad = cli(args);
    EXPECT_EQ(bad.status, 1) << args << "\n" << bad.output;
    EXPECT_THAT(bad.output, HasSubstr("error: ")) << args;
    EXPECT_THAT(bad.output, HasSubstr(message)) << args << "\n" << bad.output;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
    EXPECT_EQ(test::folder_entries(frames), frames_before) << args;
    EXPECT_EQ(read_bytes(frames / "bend_01.obj"), "precious frame\n") << args;
  }
  // A shorter run over a longer one's frames says that the later ones stay; --frames
  // without --steps says it writes one frame (both were silent).
  const CliRun shorter = cli(in.deform("-n 1 --steps 2 --frames " + quote(pattern)));
  EXPECT_EQ(shorter.status, 0) << shorter.output;
  EXPECT_THAT(shorter.output, HasSubstr("warning: " + (frames / "bend_03.obj").string() +
                                        " is there, from an earlier run of more steps: this run writes 2 frames"));
  const CliRun longest = cli(in.deform("-n 1 --steps 4 --frames " + quote(pattern)));
  EXPECT_THAT(longest.output, Not(HasSubstr("from an earlier run"))) << longest.output;
  const CliRun one = cli(in.deform("-n 1 --frames " + quote(in.dir / "single_#.obj")));
  EXPECT_EQ(one.status, 0) << one.output;
  EXPECT_THAT(one.output, HasSubstr("warning: --frames without --steps writes one frame, " + (in.dir / "single_1.obj").string()));
  // LSE is linear: the steps are allowed (the frames show the motion's way) and said to change nothing.
  const CliRun lse = cli(in.deform("-m lse --steps 2"));
  EXPECT_EQ(lse.status, 0) << lse.output;
  EXPECT_THAT(lse.output, HasSubstr("warning: --steps 2 with -m lse"));
  const CliRun lse_iterations = cli(in.deform("-m lse -n 50"));
  EXPECT_EQ(lse_iterations.status, 0) << lse_iterations.output;
  EXPECT_THAT(lse_iterations.output, HasSubstr("warning: --iterations is not used: -m lse is one linear solve"));
}

// Without iterations a warm start returns the shape it is given, so each step of
// --steps was the first step's initial guess with only the hard-constrained vertices
// moved on to the targets: -n 0 --steps 4 tore the capsule bend (edge error 1.98, 64
// folded edges; found by fuzz/random_configurations.py's at-rest runs). Each step is now
// the initial guess of its own targets, so the result is that of one step, and a warning
// says the steps change nothing.
TEST(RobustCli, StepsWithoutIterationsGiveTheInitialGuessOfTheTargets) {
  REQUIRE_CLI();
  const CliInputs in;
  for (const std::string& method : std::vector<std::string>{"arap", "skeleton-arap -s " + quote(in.skeleton)}) {
    const CliRun one = cli(in.deform("-m " + method + " -n 0 -o " + quote(in.dir / "one.obj")));
    const CliRun four = cli(in.deform("-m " + method + " -n 0 --steps 4 -o " + quote(in.dir / "four.obj")));
    ASSERT_EQ(one.status, 0) << one.output;
    ASSERT_EQ(four.status, 0) << four.output;
    EXPECT_EQ(read_bytes(in.dir / "four.obj"), read_bytes(in.dir / "one.obj")) << method;
    EXPECT_THAT(four.output, HasSubstr("warning: --steps 4 with -n 0: no iteration carries a step's shape")) << method;
    EXPECT_THAT(four.output, HasSubstr("\"folded_edges\": 0,")) << method;
    EXPECT_THAT(one.output, ::testing::Not(HasSubstr("--steps"))) << method;
  }
}

TEST(RobustCli, AnOutputOntoAnInputOrAnotherOutputIsRefused) {
  // These used to succeed: the report replaced the constraints file, the skeleton edges
  // (OBJ text) replaced the input .off mesh, and -o and --report wrote one file twice.
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path same = in.dir / "same.obj";
  const std::string skeleton = " -m skeleton-arap -n 2 -s " + quote(in.skeleton);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {in.deform("-n 2 -o " + quote(in.mesh)), "output mesh " + in.mesh.string() + " is the input mesh"},
      {in.deform("-n 2 -o " + quote(in.dir.path / "." / "capsule.off")), "is the input mesh"},
      {in.deform("-n 2 --report " + quote(in.bend)), "report " + in.bend.string() + " is the constraints file"},
      {in.deform(skeleton + " --report " + quote(in.skeleton)), "is the skeleton file"},
      // (Now refused by its name: a report is JSON.)
      {in.deform("-n 2 -o " + quote(same) + " --report " + quote(same)), "report " + same.string() + ": it is written as JSON"},
      {in.deform(skeleton + " -o " + quote(same) + " --skeleton-edges " + quote(same)), "is also the output mesh"},
      {"convert " + quote(in.mesh) + " -o " + quote(in.mesh), "is the input mesh"},
      {"skeleton-edges " + quote(in.mesh) + " -s " + quote(in.skeleton) + " -o " + quote(in.dir / "capsule.OBJ"), ""},
  };
  const std::string mesh_before = read_bytes(in.mesh), bend_before = read_bytes(in.bend), skeleton_before = read_bytes(in.skeleton);
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  for (const auto& [args, message] : runs) {
    const CliRun r = cli(args);
    if (message.empty()) {  // capsule.OBJ is another file than capsule.off: written
      EXPECT_EQ(r.status, 0) << args << "\n" << r.output;
      fs::remove(in.dir / "capsule.OBJ");
      continue;
    }
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: ")) << args;
    EXPECT_THAT(r.output, HasSubstr(message)) << args;
    EXPECT_EQ(read_bytes(in.mesh), mesh_before) << args;
    EXPECT_EQ(read_bytes(in.bend), bend_before) << args;
    EXPECT_EQ(read_bytes(in.skeleton), skeleton_before) << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }
}

TEST(RobustCli, TheFilesThatComeWithAGltfAreInputsAndOutputsToo) {
  // These exited 0: the output's .bin replaced the input's buffer (the input then read as
  // the deformed mesh), and the report replaced the output's .bin (the .gltf was broken).
  REQUIRE_CLI();
  if (!have_scene_formats()) GTEST_SKIP() << "built without assimp";
  const CliInputs in;
  const fs::path model = in.dir / "model.gltf", data = in.dir / "data.bin";
  CliRun r = cli("convert " + quote(in.mesh) + " -o " + quote(model));
  ASSERT_EQ(r.status, 0) << r.output;
  fs::rename(in.dir / "model.bin", data);
  std::string gltf = read_bytes(model);
  gltf.replace(gltf.find("\"model.bin\""), 11, "\"data.bin\"");
  write_bytes(model, gltf);
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const std::string data_before = read_bytes(data);
  const std::string deform_model = "deform " + quote(model) + " -c " + quote(in.bend) + " -n 2 ";
  const std::vector<std::pair<std::string, std::string>> runs = {
      {deform_model + "-o " + quote(in.dir / "data.gltf"),
       data.string() + " (written with the output mesh " + (in.dir / "data.gltf").string() +
           ") is a file that the input mesh " + model.string() + " reads: an output may not replace an input"},
      // (A report named .bin is now refused by its name: it is JSON.)
      {deform_model + "--report " + quote(data), "report " + data.string() + ": it is written as JSON, so its name must end in .json"},
      {in.deform("-n 2 -o " + quote(in.dir / "o.gltf") + " --report " + quote(in.dir / "o.bin")),
       "report " + (in.dir / "o.bin").string() + ": it is written as JSON"},
      {"convert " + quote(model) + " -o " + quote(in.dir / "data.GLTF"),
       data.string() + " (written with the output " + (in.dir / "data.GLTF").string() + ") is a file that the input mesh"},
  };
  for (const auto& [args, message] : runs) {
    r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: " + message)) << args;
    EXPECT_EQ(read_bytes(data), data_before) << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }
  // Another name is written, with its own buffer, and the input still reads as it was.
  r = cli(deform_model + "-o " + quote(in.dir / "posed.gltf"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::exists(in.dir / "posed.bin"));
  EXPECT_EQ(read_bytes(data), data_before);
  EXPECT_LT(test::max_distance(read_mesh(model).mesh.V, read_mesh(in.mesh).mesh.V), 1e-6);
}

TEST(RobustCli, AnUnwritableOutputFormatIsRefusedBeforeAnyWork) {
  // -o out.xyz and -o out.3ds failed only after the solve.
  REQUIRE_CLI();
  const CliInputs in;
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const std::string no_constraints = "deform " + quote(in.mesh) + " -c " + quote(in.dir / "missing.json");  // never read
  std::vector<std::pair<std::string, std::string>> runs = {
      {no_constraints + " -o " + quote(in.dir / "out.xyz"), "cannot write " + (in.dir / "out.xyz").string() + ": unknown mesh format '.xyz'"},
      {"convert " + quote(in.dir / "missing.off") + " -o " + quote(in.dir / "out.xyz"),
       "cannot write " + (in.dir / "out.xyz").string() + ": unknown mesh format '.xyz'"},
  };
  if (have_scene_formats())
    runs.push_back({no_constraints + " -o " + quote(in.dir / "out.3ds"),
                    "cannot write " + (in.dir / "out.3ds").string() + ": assimp reads .3ds but skelarap writes scenes only as"});
  for (const auto& [args, message] : runs) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: " + message)) << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }
}

TEST(RobustCli, AnyNameTheFolderTakesIsWritten) {
  // A 250-character name failed after the solve with "File name too long": the temporary
  // name beside it was 22 characters longer. One too long is refused before the work.
  REQUIRE_CLI();
  const CliInputs in;
  const long name_max = pathconf(in.dir.path.c_str(), _PC_NAME_MAX);
  if (name_max <= 0) GTEST_SKIP() << "the folder has no limit on names";
  const std::string longest(static_cast<std::size_t>(name_max) - 5, 'x');
  const fs::path mesh = in.dir / (longest + ".obj"), report = in.dir / (longest + ".json");
  write_bytes(mesh, "old\n");
  CliRun r = cli(in.deform("-n 2 -o " + quote(mesh) + " --report " + quote(report)));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(read_mesh(mesh).mesh.V.rows(), read_mesh(in.mesh).mesh.V.rows());
  EXPECT_THAT(read_bytes(report), HasSubstr("\"handle_error\""));
  const std::vector<std::string> after = test::folder_entries(in.dir.path);
  EXPECT_EQ(after.size(), 5u);  // the three inputs and the two outputs, no hidden file
  const fs::path too_long = in.dir / (longest + "x.json");
  r = cli("deform " + quote(in.mesh) + " -c " + quote(in.dir / "missing.json") + " --report " + quote(too_long));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.output, HasSubstr("error: report " + too_long.string() + ": the name is " + std::to_string(name_max + 1) +
                                  " bytes long, and the folder " + in.dir.path.string() + " takes at most " +
                                  std::to_string(name_max)));
  EXPECT_EQ(test::folder_entries(in.dir.path), after);
}

TEST(RobustCli, FileNamesThatAreNotUtf8AreReportedInTheJson) {
  // A warning that named `sk\xe9l2.json` failed the report after the solve (type_error.316),
  // and `info m\xe9sh.off --json` always failed.
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path skeleton = in.dir / "sk\xe9l2.json", mesh = in.dir / "m\xe9sh.off", report = in.dir / "report.json";
  write_bytes(skeleton, R"({"joints":[[0,0,0],[0,0,8],[0,5,8]],"bones":[[0,1],[1,2]]})");  // the second bone outside
  fs::copy_file(in.mesh, mesh);
  CliRun r = cli(in.deform("-m skeleton-arap -n 2 -s " + quote(skeleton) + " -o " + quote(in.dir / "o1.obj") + " --report " +
                           quote(report)));
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string escaped_skeleton = (in.dir / "sk").string() + "\\xe9l2.json";
  const auto warnings = nlohmann::json::parse(read_bytes(report)).at("warnings");
  EXPECT_TRUE(std::any_of(warnings.begin(), warnings.end(), [&](const nlohmann::json& w) {
    return w.get<std::string>().rfind(escaped_skeleton + ": ", 0) == 0;
  })) << warnings;
  EXPECT_TRUE(fs::exists(in.dir / "o1.obj"));
  r = cli("info " + quote(mesh) + " --json");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(nlohmann::json::parse(r.output).at("file").get<std::string>(), (in.dir / "m").string() + "\\xe9sh.off");
}

TEST(RobustCli, InfoGivesTheEdgeLengthsThatTheDefaultSpacingComesFrom) {
  // A user choosing --spacing needed the mean edge length, the default's unit, which only
  // deform's report gave afterwards ("spacing").
  REQUIRE_CLI();
  const CliInputs in;
  CliRun r = cli("info " + quote(in.mesh) + " --json");
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json lengths = nlohmann::json::parse(r.output).at("edge_length");
  const double mean = lengths.at("mean").get<double>();
  EXPECT_GT(mean, 0);
  EXPECT_LE(lengths.at("median").get<double>(), lengths.at("longest").get<double>());
  EXPECT_EQ(lengths.at("longest_edge").size(), 2u);
  const CliRun report = cli(in.deform("-m skeleton-arap -n 1 -s " + quote(in.skeleton) + " -o " + quote(in.dir / "o.obj")));
  ASSERT_EQ(report.status, 0) << report.output;
  EXPECT_NEAR(nlohmann::json::parse(report.output.substr(report.output.find('{'))).at("spacing").get<double>(), mean, 1e-12 * mean);
  r = cli("info " + quote(in.mesh));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, ::testing::ContainsRegex("\nedge length: mean [0-9.e+-]+, median [0-9.e+-]+, longest [0-9.e+-]+ "
                                                 "\\(vertices [0-9]+ and [0-9]+\\)\n"));
}

TEST(RobustCli, LineSetsAreRefusedUnderAnotherExtensionOrWithoutASkeleton) {
  // A line set is OBJ text: skeleton-edges -o edges.off used to write OBJ into a .off
  // file, and --skeleton-edges with -m arap an OBJ with no segment at all.
  REQUIRE_CLI();
  const CliInputs in;
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {"skeleton-edges " + quote(in.mesh) + " -s " + quote(in.skeleton) + " -o " + quote(in.dir / "edges.off"),
       "output " + (in.dir / "edges.off").string() + ": it is written as an OBJ line set, so its name must end in .obj"},
      {in.deform("-m skeleton-arap -n 2 -s " + quote(in.skeleton) + " --skeleton-edges " + quote(in.dir / "edges.ply")),
       "skeleton edges output " + (in.dir / "edges.ply").string() + ": it is written as an OBJ line set"},
      {"extract-skeleton " + quote(in.mesh) + " -o " + quote(in.dir / "s.json") + " --curve " + quote(in.dir / "curve.stl"),
       "curve skeleton output " + (in.dir / "curve.stl").string() + ": it is written as an OBJ line set"},
      {in.deform("-m arap -n 2 --skeleton-edges " + quote(in.dir / "edges.obj")), "--skeleton-edges needs -m skeleton-arap"},
  };
  for (const auto& [args, message] : runs) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: " + message)) << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }
  // A skeleton given to a method that does not use one is said to be unused.
  const CliRun r = cli(in.deform("-m arap -n 2 -s " + quote(in.skeleton)));
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("warning: -s " + in.skeleton.string() + " is not used"));
}

TEST(RobustCli, JsonOutputsAreRefusedUnderAnotherExtension) {
  // extract-skeleton -o sk.obj wrote JSON over a mesh, with exit 0; --report r.off too.
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path mesh = in.dir / "sk.obj";
  write_mesh(mesh, make_icosphere(1, 0));
  const std::string mesh_before = read_bytes(mesh);
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {"extract-skeleton " + quote(in.mesh) + " -o " + quote(mesh),
       "output skeleton " + mesh.string() + ": it is written as JSON, so its name must end in .json"},
      {"extract-skeleton " + quote(in.mesh) + " --from-rig -o " + quote(mesh), "output skeleton " + mesh.string() + ": it is written as JSON"},
      {in.deform("-n 1 --report " + quote(mesh)), "report " + mesh.string() + ": it is written as JSON, so its name must end in .json"},
      {in.deform("-n 1 --report " + quote(in.dir / "report")), "report " + (in.dir / "report").string() + ": it is written as JSON"},
  };
  for (const auto& [args, message] : runs) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: " + message)) << args;
    EXPECT_EQ(read_bytes(mesh), mesh_before) << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }
  // Any case of .json, and a device or a pipe, which is written in place.
  CliRun r = cli(in.deform("-n 1 --report " + quote(in.dir / "R.JSON")));
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::exists(in.dir / "R.JSON"));
  r = cli(in.deform("-n 1 --report /dev/null"));
  EXPECT_EQ(r.status, 0) << r.output;
}

TEST(RobustCli, SpacingFactorScalesTheSkeletonPointsApart) {
  REQUIRE_CLI();
  const CliInputs in;
  const std::string skeleton = "-m skeleton-arap -n 1 -s " + quote(in.skeleton) + " ";
  auto points = [](const std::string& output) {
    std::smatch m;
    static const std::regex count(R"("skeleton_points": (\d+))");
    return std::regex_search(output, m, count) ? std::stoi(m[1]) : -1;
  };
  const CliRun dense = cli(in.deform(skeleton)), wide = cli(in.deform(skeleton + "--spacing-factor 3"));
  ASSERT_EQ(dense.status, 0) << dense.output;
  ASSERT_EQ(wide.status, 0) << wide.output;
  ASSERT_GT(points(dense.output), 6);
  EXPECT_NEAR(points(wide.output), points(dense.output) / 3.0, 1.0);
  const CliRun both = cli(in.deform(skeleton + "--spacing 1 --spacing-factor 3"));
  EXPECT_EQ(both.status, 1);
  EXPECT_THAT(both.output, HasSubstr("excludes"));
  const CliRun zero = cli(in.deform(skeleton + "--spacing-factor 0"));
  EXPECT_EQ(zero.status, 1);
  EXPECT_THAT(zero.output, HasSubstr("--spacing-factor: must be a finite number > 0, got 0"));
  // The report says what was used, so that the run can be repeated.
  EXPECT_THAT(wide.output, ::testing::ContainsRegex("\"spacing\": [0-9]+\\.[0-9]"));
  EXPECT_THAT(wide.output, HasSubstr("\"rays\": 16"));
  EXPECT_THAT(wide.output, HasSubstr("\"skeleton\": \"" + in.skeleton.string() + "\""));
  EXPECT_THAT(wide.output, HasSubstr("\"tolerance\": "));
  // Options the chosen method does not use get a warning, not silence: the skeleton's
  // without a skeleton method, the two-way coupling's with one-way, the volume's without
  // --volume, the iterations' with LSE.
  const std::vector<std::pair<std::string, std::vector<std::string>>> unused = {
      {"-m arap -n 1 --rays 8 --spacing-factor 2", {"--rays is not used", "--spacing-factor is not used"}},
      {"-m arap -n 1 --coupling one-way --poisson-ratio 0.3 --volume-scale 1.2",
       {"--coupling is not used: only -m skeleton-arap has a skeleton", "--poisson-ratio is not used",
        "--volume-scale is not used: there is no volume constraint"}},
      {"-m lse --anderson 2 --initial-guess lse",
       {"--anderson is not used: -m lse is one linear solve", "--initial-guess is not used"}},
      {skeleton + "--coupling one-way --axis-weight 5", {"--axis-weight is not used: one-way coupling"}},
      {skeleton + "--volume-lag", {"--volume-lag is not used: there is no volume constraint"}},
      {"-m arap -n 1 --volume global --global-step least-squares --volume-lag",
       {"--volume-lag is not used: it applies to the classical global step"}},
  };
  for (const auto& [args, warnings] : unused) {
    const CliRun r = cli(in.deform(args));
    ASSERT_EQ(r.status, 0) << args << "\n" << r.output;
    for (const std::string& w : warnings) EXPECT_THAT(r.output, HasSubstr("warning: " + w)) << args;
    if (args.starts_with("-m arap")) EXPECT_THAT(r.output, ::testing::Not(HasSubstr("\"rays\""))) << args;
  }
  // Those the run uses get none.
  const CliRun used = cli(in.deform(skeleton + "--poisson-ratio 0.3 --volume global --volume-scale 1.2 --anderson 2 --volume-lag"));
  ASSERT_EQ(used.status, 0) << used.output;
  EXPECT_THAT(used.output, ::testing::Not(HasSubstr("is not used")));
  EXPECT_THAT(used.output, HasSubstr("\"volume_lag\": true"));
}

TEST(RobustCli, MisusedOptionsAreErrorsWithExitCodeOne) {
  // -n -5 and --tolerance nan used to run (0 iterations, no tolerance), and CLI11's own
  // usage errors exited with 104-109 and no "error: " (docs/cli.md: "error: ...", exit 1).
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path out = in.dir / "out.obj";
  write_bytes(out, "precious mesh\n");
  const std::vector<std::pair<std::string, std::string>> runs = {
      {in.deform("-n -5 -o " + quote(out)), "error: --iterations: must be an integer >= 0, got -5"},
      {in.deform("--tolerance nan -o " + quote(out)), "error: --tolerance: must be a finite number >= 0, got nan"},
      {in.deform("--tolerance -1 -o " + quote(out)), "error: --tolerance: must be a finite number >= 0, got -1"},
      {in.deform("-n lots -o " + quote(out)), "error: --iterations: must be an integer >= 0, got lots"},
      {in.deform("--anderson 9 -o " + quote(out)), "error: --anderson: must be an integer from 0 to 8, got 9"},
      // CLI11's own checks said "Value 1.5 not in range 0 to 8", "Value 1e2 not in range 1
      // to 100000" and "Could not convert: --iterations = 1e3", and took 0x10 for 16.
      {in.deform("--anderson 1.5 -o " + quote(out)), "error: --anderson: must be an integer from 0 to 8, got 1.5"},
      {in.deform("--steps 1e2 -o " + quote(out)), "error: --steps: must be an integer from 1 to 100000, got 1e2"},
      {in.deform("-n 1e3 -o " + quote(out)), "error: --iterations: must be an integer >= 0, got 1e3"},
      {in.deform("-n 0x10 -o " + quote(out)), "error: --iterations: must be an integer >= 0, got 0x10"},
      {in.deform("-n 99999999999 -o " + quote(out)), "error: --iterations: must be an integer >= 0 of at most 2147483647, got 99999999999"},
      // An option of another command ("The following arguments were not expected: 0x0 --size").
      {in.deform("--size 640x480 -o " + quote(out)), "error: deform has no option --size"},
      {in.deform("-n 5 -n 6 -o " + quote(out)), "error: --iterations is given 2 times: give it once"},
      {in.deform("--no-such-option -o " + quote(out)), "error: deform has no option --no-such-option\nRun deform --help for its options."},
      {in.deform("--volume global --volume-refresh 0 -o " + quote(out)), "error: --volume-refresh: must be an integer >= 1, got 0"},
      {in.deform("--volume global --volume-scale nan -o " + quote(out)), "error: --volume-scale: must be a number from 1e-6 to 1e6, got nan"},
      {in.deform("--poisson-ratio 0.7 -o " + quote(out)), "error: --poisson-ratio: must be a number from 0 (off) to 0.5"},
      {in.deform("--rays 2 -o " + quote(out)), "error: --rays: must be an integer from 3 to 4096, got 2"},
      {in.deform("--constraint-weight -1 -o " + quote(out)), "error: --constraint-weight: must be 0 (hard constraints) or a number from 1e-6 to 1e6, got -1"},
      {in.deform("--constraint-weight 1e7 -o " + quote(out)), "error: --constraint-weight: must be 0 (hard constraints) or a number from 1e-6 to 1e6, got 1e7"},
      {in.deform("-m skeleton-arap -s " + quote(in.skeleton) + " --skeleton-weight 1e16 -o " + quote(out)), "error: --skeleton-weight: must be a number from 1e-6 to 1e6, got 1e16"},
      {"bogus " + quote(in.mesh), "error: unknown command \"bogus\" (expected one of: deform, info"},
      {"", "error: A subcommand is required"},
  };
  for (const auto& [args, message] : runs) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr(message)) << args;
    EXPECT_EQ(read_bytes(out), "precious mesh\n") << args;
  }
  EXPECT_EQ(cli("--help").status, 0);
  EXPECT_EQ(cli("deform --help").status, 0);
}

TEST(RobustCli, AnEmptyFileNameIsRefusedNamingTheOption) {
  // deform took -o "", --report "", --frames "" for "not given" (exit 0, nothing written),
  // and -c "" for a file named "" ("error: : cannot open file for reading").
  REQUIRE_CLI();
  const CliInputs in;
  const std::string mesh = quote(in.mesh), skeleton = quote(in.skeleton), out = quote(in.dir / "o.obj");
  const std::vector<std::string> before = test::folder_entries(in.dir.path);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {in.deform("-o ''"), "--output"},
      {in.deform("--report ''"), "--report"},
      {in.deform("--steps 2 --frames ''"), "--frames"},
      {in.deform("-m skeleton-arap -s " + skeleton + " --skeleton-edges ''"), "--skeleton-edges"},
      {in.deform("-m skeleton-arap -s ''"), "--skeleton"},
      {"deform " + mesh + " -c ''", "--constraints"},
      {"deform '' -c " + quote(in.bend), "mesh"},
      {"info ''", "mesh"},
      {"convert " + mesh + " -o ''", "--output"},
      {"convert '' -o " + out, "mesh"},
      {"skeleton-edges " + mesh + " -s " + skeleton + " -o ''", "--output"},
      {"skeleton-edges " + mesh + " -s '' -o " + out, "--skeleton"},
      {"extract-skeleton " + mesh + " -o ''", "--output"},
      {"extract-skeleton " + mesh + " -o " + quote(in.dir / "s.json") + " --curve ''", "--curve"},
      {"demo ''", "out_dir"},
  };
  for (const auto& [args, option] : runs) {
    const CliRun r = cli(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, HasSubstr("error: " + option + ": must not be empty: give a " +
                                    (option == "out_dir" ? "folder" : "file") + " name"))
        << args;
    EXPECT_EQ(test::folder_entries(in.dir.path), before) << args;
  }
}

// Ctrl+C (SIGINT) or kill (SIGTERM) during `deform --steps --frames` ended the run where
// it stood: the frames solved so far had replaced the old ones (a sequence of two runs
// mixed), with hidden kept copies and temporary files beside them. The run now stops at
// its next iteration, takes back what it wrote and exits with 128 + the signal.
TEST(RobustCli, AnInterruptedAnimationTakesBackItsFrames) {
  REQUIRE_CLI();
  const CliInputs in;
  const fs::path frames = in.dir / "frames";
  fs::create_directory(frames);
  for (const auto& [signal, name] : {std::pair<int, std::string>{SIGINT, "SIGINT"}, {SIGTERM, "SIGTERM"}}) {
    SCOPED_TRACE(name);
    write_bytes(frames / "f_00002.obj", "precious frame\n");
    const std::vector<std::string> before = test::folder_entries(frames);
    const fs::path log = in.dir / "log", third = frames / "f_00003.obj";
    const std::string cli_path = SKELARAP_CLI_PATH, mesh = in.mesh.string(), bend = in.bend.string(),
                      pattern = (frames / "f_#####.obj").string(), log_path = log.string();
    const pid_t child = fork();
    if (child == 0) {
      std::signal(SIGINT, SIG_DFL);  // (a test run in the background has SIGINT ignored, which the CLI keeps)
      std::signal(SIGTERM, SIG_DFL);
      const int out = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(out, 1);
      ::dup2(out, 2);
      // Long enough to be under way when the third frame appears: 20,000 steps.
      execl(cli_path.c_str(), cli_path.c_str(), "deform", mesh.c_str(), "-c", bend.c_str(), "-n", "5", "--steps", "20000",
            "--frames", pattern.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    ASSERT_GT(child, 0);
    bool under_way = false;
    for (int k = 0; k < 1200 && !under_way; ++k) {  // at most a minute
      under_way = fs::exists(third);
      if (!under_way) usleep(50000);
    }
    kill(child, under_way ? signal : SIGKILL);
    int status = 0;
    ASSERT_EQ(waitpid(child, &status, 0), child);
    ASSERT_TRUE(under_way) << "no third frame within a minute";
    const std::string output = read_bytes(log);
    ASSERT_TRUE(WIFEXITED(status)) << "ended by a signal\n" << output;
    EXPECT_EQ(WEXITSTATUS(status), 128 + signal) << output;
    EXPECT_THAT(output, HasSubstr("error: interrupted by " + name + " at step ")) << output;
    EXPECT_EQ(test::folder_entries(frames), before);
    EXPECT_EQ(read_bytes(frames / "f_00002.obj"), "precious frame\n");
  }
}

// The report's volume_target_error (1e-15) measures the double-precision result: an STL
// file of it was 5.7e-9 off the volume, without a word.
TEST(RobustCli, AVolumeHeldToRoundOffWrittenAsFloatsIsSaidToBeHeldToTheirRounding) {
  REQUIRE_CLI();
  const CliInputs in;
  const CliRun stl = cli(in.deform("-n 2 --volume global -o " + quote(in.dir / "held.stl")));
  EXPECT_EQ(stl.status, 0) << stl.output;
  EXPECT_THAT(stl.output, HasSubstr("warning: " + (in.dir / "held.stl").string() +
                                    ": this format keeps single-precision positions, so the file's shape holds the volume to their rounding"));
  for (const std::string& args : {in.deform("-n 2 --volume global -o " + quote(in.dir / "held.obj")),
                                  in.deform("-n 2 -o " + quote(in.dir / "free.stl"))}) {
    const CliRun run = cli(args);
    EXPECT_EQ(run.status, 0) << run.output;
    EXPECT_THAT(run.output, Not(HasSubstr("single-precision"))) << args;
  }
}

TEST(RobustCli, APrintoutThatCannotBeWrittenIsAnError) {
  // `info --json >/dev/full` and deform's report to a full disk exited 0, the printout lost.
  REQUIRE_CLI();
  if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  const CliInputs in;
  const auto to = [](const std::string& device, const std::string& args) {  // stderr still to the test
    return test::run_command("{ " + quote(std::string(SKELARAP_CLI_PATH)) + " " + args + " >" + device + "; }");
  };
  for (const std::string& args : {"info " + quote(in.mesh) + " --json", "info " + quote(in.mesh),
                                  in.deform("-n 1 -o " + quote(in.dir / "x.obj")), std::string("deform --help")}) {
    const CliRun full = to("/dev/full", args);
    EXPECT_EQ(full.status, 1) << args << "\n" << full.output;
    EXPECT_THAT(full.output, HasSubstr("error: cannot write the standard output")) << args;
    if (args.starts_with("info"))  // (the reason, when the last write is the one that failed)
      EXPECT_THAT(full.output, HasSubstr(std::string("standard output: ") + std::strerror(ENOSPC))) << args;
    const CliRun null = to("/dev/null", args);
    EXPECT_EQ(null.status, 0) << args << "\n" << null.output;
    EXPECT_EQ(null.output, "") << args;
  }
}

// `--volume global` works with every ARAP method (docs/cli.md: `-m arap --volume global`);
// only per-bone needs the skeleton. The help said "(skeleton-arap; closed meshes)" of
// the whole option.
TEST(RobustCli, HelpSaysOnlyPerBoneVolumeNeedsTheSkeletonMethod) {
  const CliRun help = cli("deform --help");
  ASSERT_EQ(help.status, 0);
  const size_t at = help.output.find("--volume TEXT");
  ASSERT_NE(at, std::string::npos) << help.output;
  const std::string line = help.output.substr(at, help.output.find('\n', help.output.find("volume constraint", at)) - at);
  EXPECT_THAT(line, HasSubstr("per-bone: -m skeleton-arap")) << line;
  EXPECT_THAT(line, ::testing::Not(HasSubstr("(skeleton-arap;"))) << line;
  test::TempDir dir;
  write_mesh(dir / "capsule.off", make_capsule(1, 8, 8, 12));
  write_text_file_atomically(dir / "bend.json", R"({"groups":[
      {"name":"base","select":{"box":{"min":[-2,-2,-2],"max":[2,2,0]}}},
      {"name":"top","select":{"box":{"min":[-2,-2,8],"max":[2,2,10]}},"translate":[5,0,-3]}]})");
  const std::string run = "deform " + quote(dir / "capsule.off") + " -c " + quote(dir / "bend.json") + " -n 2 ";
  EXPECT_EQ(cli(run + "-m arap --volume global").status, 0);
  const CliRun per_bone = cli(run + "-m arap --volume per-bone");
  EXPECT_EQ(per_bone.status, 1);
  EXPECT_THAT(per_bone.output, HasSubstr("skeleton-arap"));
}

// === inputs kept from fuzzing ============================================================

namespace {
const fs::path regression_inputs = fs::path(SKELARAP_SOURCE_DIR) / "tests" / "regression_inputs";
}

// Every file of tests/regression_inputs/, named <target>-<what>.<ext>, goes through the
// fuzz harness of <target> (the same checks as the fuzzer, failures reported here), and
// through the public reader by its file name.
TEST(RobustRegression, KeptFuzzInputsAreRefusedCleanlyOrWork) {
  ASSERT_TRUE(fs::is_directory(regression_inputs)) << regression_inputs;
  int count = 0;
  for (const auto& entry : fs::directory_iterator(regression_inputs)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_regular_file() || name == "README.md") continue;
    ++count;
    const std::string target = name.substr(0, name.find('-'));
    const std::string bytes = read_bytes(entry.path());
    try {
      EXPECT_TRUE(fuzz::run_target(target, reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()))
          << name << ": unknown target " << target << " (name the file <target>-<what>.<ext>)";
    } catch (const fuzz::InvariantViolated& e) {
      ADD_FAILURE() << name << ": " << e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << name << ": an exception that is not a skelarap::Error escaped: " << e.what();
    }
    try {  // the public entry points, by file name
      if (target == "constraints")
        resolve_constraints(read_constraints(entry.path()), make_capsule(1, 4, 8, 4).V, name);
      else if (target == "skeleton")
        correlate_skeleton(make_capsule(1, 4, 12, 8), read_skeleton(entry.path()));
      else
        diagnose_mesh(read_mesh(entry.path()).mesh);
    } catch (const Error&) {
      // refused with a message: fine
    } catch (const std::exception& e) {
      ADD_FAILURE() << name << ": an exception that is not a skelarap::Error escaped: " << e.what();
    }
  }
  EXPECT_GT(count, 0);
}

TEST(RobustCli, ThreadsCapTheRunAndLeaveItsResults) {
  REQUIRE_CLI();
  const CliInputs in;
  const std::string bend = "-m skeleton-arap -n 5 -s " + quote(in.skeleton) + " --volume global ";
  const CliRun all = cli(in.deform(bend + "-o " + quote(in.dir / "all.obj")));
  const CliRun one = cli(in.deform(bend + "--threads 1 -o " + quote(in.dir / "one.obj")));
  ASSERT_EQ(all.status, 0) << all.output;
  ASSERT_EQ(one.status, 0) << one.output;
  EXPECT_THAT(one.output, HasSubstr("\"threads\": 1,"));
  EXPECT_THAT(all.output, ::testing::ContainsRegex("\"threads\": [1-9]"));
  EXPECT_EQ(read_bytes(in.dir / "one.obj"), read_bytes(in.dir / "all.obj"));
  for (const std::string& value : {"-1", "1.5", "many"}) {
    const CliRun r = cli(in.deform("--threads " + value + " -o " + quote(in.dir / "never.obj")));
    EXPECT_EQ(r.status, 1) << value;
    EXPECT_THAT(r.output, HasSubstr("--threads: must be an integer from 0 to 4096, got " + value));
  }
  EXPECT_FALSE(fs::exists(in.dir / "never.obj"));
  // The other commands that deform or correlate take it too.
  const CliRun edges = cli("skeleton-edges " + quote(in.mesh) + " -s " + quote(in.skeleton) + " --threads 1 -o " +
                           quote(in.dir / "edges.obj"));
  EXPECT_EQ(edges.status, 0) << edges.output;
  for (const char* command : {"demo", "extract-skeleton"}) {
    const CliRun help = cli(std::string(command) + " --help");
    EXPECT_THAT(help.output, HasSubstr("--threads")) << command;
  }
}
