// diagnose_mesh on closed, open, multi-component and defective meshes.

#include <gmock/gmock.h>
#include "test_util.h"
#include <skelarap/errors.h>
#include <skelarap/mesh.h>
#include <skelarap/metrics.h>
#include <skelarap/shapes.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>
#include <numbers>

using namespace skelarap;

namespace {

Mesh with_face(Mesh m, int a, int b, int c) {
  m.F.conservativeResize(m.F.rows() + 1, 3);
  m.F.row(m.F.rows() - 1) << a, b, c;
  return m;
}

/// A tetrahedron with outward faces, translated by `offset`.
Mesh tetrahedron(const Eigen::RowVector3d& offset = Eigen::RowVector3d::Zero()) {
  Mesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  m.V.rowwise() += offset;
  m.F.resize(4, 3);
  m.F << 0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2;
  return m;
}

bool has_problem(const MeshDiagnostics& d, const std::string& piece) {
  return std::any_of(d.problems.begin(), d.problems.end(),
                     [&](const std::string& p) { return p.find(piece) != std::string::npos; });
}

std::string all_problems(const MeshDiagnostics& d) {
  std::string s;
  for (const std::string& p : d.problems) s += p + "\n";
  return s;
}

}  // namespace

TEST(MeshDiagnostics, ClosedSphere) {
  const Mesh sphere = make_icosphere(2.0, 3);
  const MeshDiagnostics d = diagnose_mesh(sphere);
  EXPECT_EQ(d.vertices, sphere.vertex_count());
  EXPECT_EQ(d.faces, sphere.face_count());
  EXPECT_EQ(d.edges, 3 * d.faces / 2);
  EXPECT_EQ(d.vertices - d.edges + d.faces, 2);
  EXPECT_NEAR(d.bbox_min.minCoeff(), -2.0, 1e-9);
  EXPECT_NEAR(d.bbox_max.maxCoeff(), 2.0, 1e-9);
  EXPECT_EQ(d.components, 1);
  EXPECT_EQ(d.boundary_edges, 0);
  EXPECT_EQ(d.boundary_loops, 0);
  EXPECT_EQ(d.non_manifold_edges, 0);
  EXPECT_EQ(d.non_manifold_vertices, 0);
  EXPECT_EQ(d.degenerate_faces, 0);
  EXPECT_EQ(d.duplicate_faces, 0);
  EXPECT_EQ(d.unreferenced_vertices, 0);
  EXPECT_EQ(d.inconsistently_oriented_edges, 0);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(d.manifold);
  EXPECT_NEAR(d.volume, 4.0 / 3.0 * std::numbers::pi * 8.0, 0.05 * 4.0 / 3.0 * std::numbers::pi * 8.0);
  EXPECT_TRUE(d.problems.empty()) << all_problems(d);
}

TEST(MeshDiagnostics, BoxIsClosedWithTheExactVolume) {
  const MeshDiagnostics d = diagnose_mesh(make_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 2, 3), 3));
  EXPECT_TRUE(d.closed);
  EXPECT_NEAR(d.volume, 6.0, 1e-12);
  EXPECT_TRUE(d.problems.empty()) << all_problems(d);
}

// The edge lengths: the mean is the default skeleton spacing's unit, so info shows it,
// with the median and the longest edge that would tell a spike.
TEST(MeshDiagnostics, EdgeLengthsGiveTheMeanTheMedianAndTheLongestEdge) {
  // A 1 x 2 x 3 box split 3 ways along each side: the cube's grid edges are 1/3, 2/3 and
  // 1 long, and each square's diagonal is longer.
  const Mesh box = make_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 2, 3), 3);
  const MeshDiagnostics d = diagnose_mesh(box);
  const std::vector<Edge> edges = unique_edges(box.F);
  ASSERT_EQ(static_cast<int>(edges.size()), d.edges);
  std::vector<double> lengths;
  for (const Edge& e : edges) lengths.push_back((box.V.row(e[0]) - box.V.row(e[1])).norm());
  double sum = 0;
  for (double l : lengths) sum += l;
  EXPECT_NEAR(d.mean_edge_length, sum / static_cast<double>(lengths.size()), 1e-14);
  std::sort(lengths.begin(), lengths.end());
  EXPECT_EQ(d.median_edge_length, lengths[lengths.size() / 2]);
  EXPECT_EQ(d.longest_edge_length, lengths.back());
  EXPECT_DOUBLE_EQ((box.V.row(d.longest_edge[0]) - box.V.row(d.longest_edge[1])).norm(), lengths.back());
  // One corner pulled far out: its edge is the longest, and the mean leaves the median.
  Mesh spiked = make_capsule(1, 8, 16, 24);
  Eigen::Index top = 0;
  spiked.V.col(2).maxCoeff(&top);
  spiked.V(top, 2) += 1e3;
  const MeshDiagnostics s = diagnose_mesh(spiked);
  EXPECT_TRUE(s.longest_edge[0] == top || s.longest_edge[1] == top) << s.longest_edge[0] << " " << s.longest_edge[1];
  EXPECT_GT(s.longest_edge_length, 1e3);
  EXPECT_GT(s.mean_edge_length, 10 * s.median_edge_length);
  // Edges with a non-finite end are left out; no edge at all gives zeros.
  Mesh broken = tetrahedron();
  broken.V(3, 0) = std::numeric_limits<double>::quiet_NaN();
  const MeshDiagnostics b = diagnose_mesh(broken);
  EXPECT_TRUE(std::isfinite(b.mean_edge_length) && std::isfinite(b.longest_edge_length));
  EXPECT_GT(b.longest_edge_length, 0);
  EXPECT_TRUE(b.longest_edge[0] != 3 && b.longest_edge[1] != 3);
  const MeshDiagnostics none = diagnose_mesh(Mesh{});
  EXPECT_EQ(none.mean_edge_length, 0);
  EXPECT_EQ(none.longest_edge_length, 0);
}

TEST(MeshDiagnostics, OpenGridHasOneBoundaryLoop) {
  const MeshDiagnostics d = diagnose_mesh(make_grid(5));
  EXPECT_EQ(d.boundary_edges, 4 * 5);
  EXPECT_EQ(d.boundary_loops, 1);
  EXPECT_FALSE(d.closed);
  EXPECT_TRUE(d.manifold);
  EXPECT_EQ(d.components, 1);
  EXPECT_TRUE(d.problems.empty()) << all_problems(d);  // a boundary is not a defect
}

TEST(MeshDiagnostics, TwoGridsHaveTwoLoopsAndTwoComponents) {
  Mesh second = make_grid(3);
  second.V.col(2).array() += 1.0;
  const MeshDiagnostics d = diagnose_mesh(test::concatenate(make_grid(3), second));
  EXPECT_EQ(d.boundary_loops, 2);
  EXPECT_EQ(d.components, 2);
}

TEST(MeshDiagnostics, TwoComponents) {
  const MeshDiagnostics d =
      diagnose_mesh(test::concatenate(make_icosphere(1, 1), make_box(Eigen::Vector3d(3, 3, 3), Eigen::Vector3d(4, 4, 4), 2)));
  EXPECT_EQ(d.components, 2);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(d.manifold);
  EXPECT_TRUE(d.problems.empty()) << all_problems(d);
}

TEST(MeshDiagnostics, NonManifoldEdge) {
  Mesh fin;  // three triangles sharing the edge (0, 1)
  fin.V.resize(5, 3);
  fin.V << 0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0, 0.5, 0, 1;
  fin.F.resize(3, 3);
  fin.F << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  const MeshDiagnostics d = diagnose_mesh(fin);
  EXPECT_EQ(d.non_manifold_edges, 1);
  EXPECT_FALSE(d.manifold);
  EXPECT_FALSE(d.closed);
  EXPECT_EQ(d.boundary_edges, 6);
  EXPECT_TRUE(has_problem(d, "edge (0, 1) has 3 faces: 0, 1, 2")) << all_problems(d);
}

TEST(MeshDiagnostics, NonManifoldVertexWhereTwoSolidsTouch) {
  Mesh touching = tetrahedron();
  const Mesh other = tetrahedron(Eigen::RowVector3d(-1, -1, -1));
  touching = test::concatenate(touching, other);
  touching.F = touching.F.unaryExpr([](int i) { return i == 4 ? 0 : i; });  // share vertex 0 instead of 4
  touching.V.row(4) = Eigen::RowVector3d(5, 5, 5);                          // now unreferenced
  const MeshDiagnostics d = diagnose_mesh(touching);
  EXPECT_EQ(d.non_manifold_vertices, 1);
  EXPECT_EQ(d.non_manifold_edges, 0);
  EXPECT_TRUE(d.closed);
  EXPECT_FALSE(d.manifold);
  EXPECT_EQ(d.unreferenced_vertices, 1);
  EXPECT_TRUE(has_problem(d, "vertex 0 is non-manifold: its faces form 2 separate fans")) << all_problems(d);
  EXPECT_TRUE(has_problem(d, "vertex 4 is not used by any face")) << all_problems(d);
}

TEST(MeshDiagnostics, DuplicateFace) {
  const Mesh sphere = make_icosphere(1, 1);
  const MeshDiagnostics d = diagnose_mesh(with_face(sphere, sphere.F(5, 1), sphere.F(5, 2), sphere.F(5, 0)));
  EXPECT_EQ(d.duplicate_faces, 1);
  EXPECT_EQ(d.non_manifold_edges, 3);  // the copy adds a third face to each edge
  EXPECT_TRUE(has_problem(d, "face " + std::to_string(sphere.face_count()) + " duplicates face 5")) << all_problems(d);
}

// The volume constraint's refusal of an exporter's repeated triangle: the surface is
// closed, only its edges have three faces; the message said "an open surface" and did
// not name the duplicate.
TEST(RequireClosed, ARepeatedFaceIsNamedNotCalledAnOpenSurface) {
  const Mesh sphere = make_icosphere(1, 1);
  const Mesh m = with_face(sphere, sphere.F(5, 2), sphere.F(5, 1), sphere.F(5, 0));  // the copy turned over, too
  try {
    require_closed(m, "the volume constraint");
    FAIL() << "not refused";
  } catch (const MeshError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("0 boundary edges and 3 non-manifold edges"), std::string::npos) << what;
    EXPECT_EQ(what.find("open surface"), std::string::npos) << what;
    EXPECT_NE(what.find("1 face duplicates another (face " + std::to_string(sphere.face_count()) + " duplicates face 5)"),
              std::string::npos)
        << what;
  }
  try {  // a hole as well: open, and the duplicate still named
    Mesh holed = m;
    holed.F.row(0) = holed.F.row(holed.F.rows() - 2);
    require_closed(holed, "the volume constraint");
    FAIL() << "not refused";
  } catch (const MeshError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("an open surface"), std::string::npos) << what;
    EXPECT_NE(what.find("duplicates face"), std::string::npos) << what;
  }
}

TEST(MeshDiagnostics, ZeroAreaFace) {
  Mesh m = make_grid(2);
  const int v = m.vertex_count();
  m.V.conservativeResize(v + 1, 3);
  m.V.row(v) = 0.5 * (m.V.row(0) + m.V.row(1));  // on the segment between vertices 0 and 1
  m = with_face(m, 0, 1, v);
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.degenerate_faces, 1);
  EXPECT_TRUE(has_problem(d, "face " + std::to_string(m.face_count() - 1) + " has zero area")) << all_problems(d);

  Mesh repeated = with_face(make_grid(2), 0, 0, 1);  // a repeated index is zero area too
  EXPECT_EQ(diagnose_mesh(repeated).degenerate_faces, 1);
}

TEST(MeshDiagnostics, UnreferencedVertex) {
  Mesh m = make_icosphere(1, 1);
  m.V.conservativeResize(m.V.rows() + 1, 3);
  m.V.row(m.V.rows() - 1) << 9, 9, 9;
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.unreferenced_vertices, 1);
  EXPECT_EQ(d.components, 2);  // an isolated vertex is a component of its own
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(has_problem(d, "vertex " + std::to_string(m.vertex_count() - 1) + " is not used by any face"));
}

TEST(MeshDiagnostics, UnweldedVerticesAreNamed) {
  // Two triangles with a common edge by position but not by index: the surface is cut there.
  Mesh m;
  m.V.resize(6, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, /* second */ 1, 0, 0, 1, 1, 0, 0, 1, 0;
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 3, 4, 5;
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.coincident_vertices, 2);
  EXPECT_EQ(d.components, 2);
  EXPECT_TRUE(has_problem(d, "vertex 3 is at the position of vertex 1 without sharing its faces")) << all_problems(d);
  EXPECT_TRUE(has_problem(d, "vertex 5 is at the position of vertex 2")) << all_problems(d);
  // Corners of one face at one position do share it: its edge between them has zero
  // length (this was "without sharing its faces (an unwelded mesh?)" too).
  Mesh collapsed = tetrahedron();
  collapsed.V.row(1) = collapsed.V.row(0);
  EXPECT_TRUE(has_problem(diagnose_mesh(collapsed), "vertex 1 is at the position of vertex 0: their edge in face "))
      << all_problems(diagnose_mesh(collapsed));
  EXPECT_FALSE(has_problem(diagnose_mesh(collapsed), "without sharing")) << all_problems(diagnose_mesh(collapsed));
  // An unreferenced vertex at a used one's position is reported as unreferenced only.
  Mesh sphere = make_icosphere(1, 1);
  EXPECT_EQ(diagnose_mesh(sphere).coincident_vertices, 0);
  sphere.V.conservativeResize(sphere.V.rows() + 1, 3);
  sphere.V.row(sphere.V.rows() - 1) = sphere.V.row(0);
  EXPECT_EQ(diagnose_mesh(sphere).coincident_vertices, 0);
}

TEST(MeshDiagnostics, VerticesTooFarToDeformAreNamed) {
  Mesh m = tetrahedron();
  m.V.row(3) << 0, 0, 1e160;  // its faces' areas overflow: info printed "zero area (inf)" and a NaN volume
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_TRUE(has_problem(d, "vertex 3 has a coordinate beyond ±1e100, too large to deform")) << all_problems(d);
}

TEST(MeshDiagnostics, AClosedSurfaceThatEnclosesNoVolumeIsAProblem) {
  // A tetrahedron flattened into its base plane: closed and manifold, volume 0, and "problems:
  // none" until now (its volume error stays 0 whatever a deformation does).
  Mesh m = tetrahedron();
  m.V.row(3) << 0.3, 0.3, 0;
  m.V.col(2).setZero();
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(has_problem(d, "the surface is closed but encloses no volume")) << all_problems(d);
  EXPECT_FALSE(has_problem(diagnose_mesh(tetrahedron()), "encloses no volume"));
  // Scaled by 1e150 (beyond what deforms), the volume overflows: that is no flat surface
  // ("encloses no volume (inf): it is flat or collapsed" until now).
  const Mesh huge{tetrahedron().V * 1e150, tetrahedron().F};
  const MeshDiagnostics h = diagnose_mesh(huge);
  EXPECT_TRUE(has_problem(h, "the enclosed volume is beyond the double range")) << all_problems(h);
  EXPECT_FALSE(has_problem(h, "flat or collapsed")) << all_problems(h);
  // Nor is a large one that deforms (1e90: the box's diagonal cubed overflows, the volume not).
  const Mesh large{tetrahedron().V * 1e90, tetrahedron().F};
  EXPECT_FALSE(has_problem(diagnose_mesh(large), "volume")) << all_problems(diagnose_mesh(large));
}

TEST(MeshDiagnostics, TwoPartsThatCancelEachOthersVolumeAreNamed) {
  // Two capsules side by side, the second inside out: their volumes cancel, and the
  // message said "it is flat or collapsed", which neither is.
  const Mesh one = make_capsule(1, 4, 12, 16);
  const Eigen::Index n = one.V.rows();
  Mesh two{Eigen::MatrixX3d(2 * n, 3), Eigen::MatrixX3i(2 * one.F.rows(), 3)};
  two.V << one.V, one.V.rowwise() + Eigen::RowVector3d(5, 0, 0);
  two.F << one.F, (one.F.rowwise().reverse().array() + static_cast<int>(n)).matrix();
  const MeshDiagnostics d = diagnose_mesh(two);
  EXPECT_TRUE(has_problem(d, "its parts enclose volumes of opposite signs that cancel (the part of vertex 0: ")) << all_problems(d);
  const std::string inward = "the part of vertex " + std::to_string(n + one.F(0, 2)) + ": -";  // its first face's first corner, reversed
  EXPECT_TRUE(has_problem(d, inward)) << all_problems(d);
  EXPECT_FALSE(has_problem(d, "flat or collapsed")) << all_problems(d);
  EXPECT_THAT(volume_problem(two), ::testing::HasSubstr("one is inside out; reorient its faces"));
}

TEST(MeshDiagnostics, PartsTooFarApartForTheirVolumeAreSaidSoNotFlat) {
  // A capsule and a small ball 1e5 away along (1, 0.7, 0.3): the sum over the whole mesh
  // holds the capsule's 29.1 to 5e-4, under 1e-12 of the box's diagonal cubed, so no
  // volume is measured; the reason given was "it is flat or collapsed".
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  const Mesh m = test::concatenate(capsule, test::translated(make_icosphere(0.1, 2), Eigen::RowVector3d(1e5, 7e4, 3e4)));
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_TRUE(has_problem(d, "its parts lie too far apart for their size")) << all_problems(d);
  EXPECT_TRUE(has_problem(d, "(the part of vertex 0 encloses 29.09")) << all_problems(d);
  EXPECT_FALSE(has_problem(d, "flat or collapsed")) << all_problems(d);
  EXPECT_THAT(volume_problem(m), ::testing::HasSubstr("move the parts closer"));
  // Nearer, the volume is measured and nothing is said.
  const Mesh near = test::concatenate(capsule, test::translated(make_icosphere(0.1, 2), Eigen::RowVector3d(100, 70, 30)));
  EXPECT_TRUE(diagnose_mesh(near).problems.empty()) << all_problems(diagnose_mesh(near));
}

TEST(MeshDiagnostics, APartExportedInsideOutIsNamedButNotACavity) {
  // A ball beside a sphere whose faces wind inward: "the surface is oriented inward" when
  // the sphere was the larger, nothing when the ball was. The part is now named.
  const Mesh ball = make_icosphere(1, 2);  // 162 vertices
  for (const double radius : {0.5, 1.5}) {
    SCOPED_TRACE(testing::Message() << "sphere of radius " << radius);
    Mesh sphere = test::translated(make_icosphere(radius, 2), Eigen::RowVector3d(5, 0, 0));
    sphere.F = sphere.F.rowwise().reverse().eval();
    const MeshDiagnostics d = diagnose_mesh(test::concatenate(ball, sphere));
    EXPECT_TRUE(has_problem(d, "1 part of the mesh is inside-out (the part of vertex 162, 162 vertices): its faces wind against the solid's"))
        << all_problems(d);
    EXPECT_FALSE(has_problem(d, "oriented inward")) << all_problems(d);
  }
  // A cavity (the inner sphere of a hollow shell, facing inward) is no defect; a ball in
  // it faces out again.
  Mesh cavity = make_icosphere(0.5, 2);
  cavity.F = cavity.F.rowwise().reverse().eval();
  const Mesh hollow = test::concatenate(ball, cavity);
  EXPECT_TRUE(diagnose_mesh(hollow).problems.empty()) << all_problems(diagnose_mesh(hollow));
  const Mesh rattle = test::concatenate(hollow, make_icosphere(0.2, 1));
  EXPECT_TRUE(diagnose_mesh(rattle).problems.empty()) << all_problems(diagnose_mesh(rattle));
  // The ball wound as the cavity is: inside-out, no cavity in a cavity (it was kept as one).
  Mesh inward_ball = make_icosphere(0.2, 1);
  inward_ball.F = inward_ball.F.rowwise().reverse().eval();
  const MeshDiagnostics turned_ball = diagnose_mesh(test::concatenate(hollow, inward_ball));
  EXPECT_TRUE(has_problem(turned_ball, "1 part of the mesh is inside-out (the part of vertex 324, 42 vertices)"))
      << all_problems(turned_ball);
  // All of it turned: the orientation, said as before.
  Mesh inverted = rattle;
  inverted.F = inverted.F.rowwise().reverse().eval();
  const MeshDiagnostics d = diagnose_mesh(inverted);
  EXPECT_TRUE(has_problem(d, "oriented inward")) << all_problems(d);
  EXPECT_FALSE(has_problem(d, "inside-out")) << all_problems(d);
}

TEST(OrientFaces, TurnsStrayFacesAndInsideOutPartsAndKeepsCavities) {
  // A hollow ball (its cavity facing inward) with 7 faces turned against their
  // neighbours, beside a sphere exported inside-out, beside a capsule.
  Mesh shell = make_icosphere(2, 2), cavity = make_icosphere(1, 2);
  cavity.F = cavity.F.rowwise().reverse().eval();
  Mesh sphere = test::translated(make_icosphere(1, 2), Eigen::RowVector3d(6, 0, 0));
  sphere.F = sphere.F.rowwise().reverse().eval();
  const Mesh clean = test::concatenate(test::concatenate(test::concatenate(shell, cavity), sphere),
                                       test::translated(make_capsule(1, 4, 12, 16), Eigen::RowVector3d(-6, 0, 0)));
  Mesh m = clean;
  for (int f : {0, 3, 17, 100, 330, 500, 1000}) std::swap(m.F(f, 1), m.F(f, 2));  // (none in the sphere)
  EXPECT_FALSE(diagnose_mesh(m).problems.empty());
  const OrientedFaces o = orient_faces(m);
  const Mesh oriented{m.V, o.F};
  EXPECT_TRUE(diagnose_mesh(oriented).problems.empty()) << all_problems(diagnose_mesh(oriented));
  EXPECT_EQ(o.reversed_count, 7 + sphere.F.rows());
  EXPECT_EQ(o.turned_parts, 1);
  EXPECT_TRUE(o.notes.empty()) << ::testing::PrintToString(o.notes);
  // The cavity still faces inward, the rest outward: the solid's volume, the sphere's added.
  const double expected = signed_volume(shell.V, shell.F) + signed_volume(cavity.V, cavity.F) - signed_volume(sphere.V, sphere.F) +
                          signed_volume(clean.V, clean.F.bottomRows(clean.F.rows() - shell.F.rows() - cavity.F.rows() - sphere.F.rows()));
  EXPECT_NEAR(signed_volume(oriented.V, oriented.F), expected, 1e-9);
  // Every face turned: all of it turns back; a clean mesh stays as it is.
  Mesh inverted = oriented;
  inverted.F = inverted.F.rowwise().reverse().eval();
  const OrientedFaces back = orient_faces(inverted);
  EXPECT_EQ(back.reversed_count, inverted.F.rows());
  EXPECT_EQ(orient_faces(clean).reversed_count, sphere.F.rows());
  EXPECT_EQ(orient_faces(oriented).reversed_count, 0);
  EXPECT_EQ(orient_faces(make_capsule(1, 4, 12, 16)).reversed_count, 0);
}

TEST(OrientFaces, SolidsTouchingAtAVertexOrCarryingAFinAreTurnedOnTheirOwn) {
  // Two tetrahedra sharing vertex 0, the small one inside-out: as one part, the sum of
  // their volumes decided, and nothing turned; an inside-out tetrahedron with a fin (a
  // third face on one of its edges) was "not closed", and stayed inside-out.
  Mesh bowtie = tetrahedron();
  Mesh small{tetrahedron().V * -0.5, tetrahedron().F};  // mirrored through vertex 0 (at the origin): inside-out
  bowtie = test::concatenate(bowtie, small);
  const int n = tetrahedron().vertex_count();
  for (Eigen::Index f = 4; f < 8; ++f)
    for (int k = 0; k < 3; ++k)
      if (bowtie.F(f, k) == n) bowtie.F(f, k) = 0;  // the shared vertex
  const OrientedFaces o = orient_faces(bowtie);
  EXPECT_EQ(o.reversed_count, 4);
  EXPECT_EQ(o.turned_parts, 1);
  for (Eigen::Index f = 4; f < 8; ++f) EXPECT_TRUE(o.reversed[f]) << f;
  EXPECT_NEAR(signed_volume(bowtie.V, o.F), 1.0 / 6 + 1.0 / 48, 1e-12);
  Mesh fin{tetrahedron().V, tetrahedron().F.rowwise().reverse()};
  fin.V.conservativeResize(5, 3);
  fin.V.row(4) << 2, 2, -1;
  fin = with_face(fin, fin.F(0, 0), fin.F(0, 1), 4);
  const OrientedFaces f = orient_faces(fin);
  EXPECT_NEAR(signed_volume(fin.V, f.F.topRows(4)), 1.0 / 6, 1e-12);
  ASSERT_EQ(f.notes.size(), 1u);
  EXPECT_THAT(f.notes.front(), ::testing::HasSubstr("at an edge of more than two faces"));
}

TEST(OrientFaces, AOneSidedOrOpenSurfaceIsLeftAsItWasWithANote) {
  // A Moebius strip: 12 quads around, the last joined to the first with a half turn.
  Mesh strip;
  const int n = 12;
  strip.V.resize(2 * n, 3);
  for (int k = 0; k < n; ++k) {
    const double t = 2 * std::numbers::pi * k / n, h = 0.5 * std::numbers::pi * k / n;  // the half turn, spread
    for (int side = 0; side < 2; ++side) {
      const double w = side ? 0.3 : -0.3;
      strip.V.row(2 * k + side) << (2 + w * std::cos(h)) * std::cos(t), (2 + w * std::cos(h)) * std::sin(t), w * std::sin(h);
    }
  }
  strip.F.resize(2 * n, 3);
  for (int k = 0; k < n; ++k) {
    const int a = 2 * k, b = 2 * k + 1;
    const int c = k + 1 < n ? 2 * k + 2 : 1, d = k + 1 < n ? 2 * k + 3 : 0;  // (the last quad joins side 0 to side 1)
    strip.F.row(2 * k) << a, c, b;
    strip.F.row(2 * k + 1) << b, c, d;
  }
  const OrientedFaces o = orient_faces(strip);
  EXPECT_EQ(o.reversed_count, 0);
  ASSERT_FALSE(o.notes.empty());
  EXPECT_THAT(o.notes.front(), ::testing::HasSubstr("cannot all wind one way"));
  // An open grid with a face turned: turned back, with the note that it has no inside.
  Mesh grid = make_grid(6);
  std::swap(grid.F(5, 1), grid.F(5, 2));
  const OrientedFaces g = orient_faces(grid);
  EXPECT_EQ(g.reversed_count, 1);
  EXPECT_TRUE(g.reversed[5]);
  ASSERT_EQ(g.notes.size(), 1u);
  EXPECT_THAT(g.notes.front(), ::testing::HasSubstr("not closed"));
}

TEST(MeshDiagnostics, FlippedFace) {
  Mesh m = make_icosphere(1, 1);
  m.F.row(3) = m.F.row(3).reverse().eval();
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.inconsistently_oriented_edges, 3);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(d.manifold);
  EXPECT_TRUE(has_problem(d, "traversed in the same direction by faces")) << all_problems(d);
  EXPECT_EQ(d.problems.size(), 3u) << all_problems(d);
}

TEST(MeshDiagnostics, InwardOrientation) {
  Mesh m = make_icosphere(1, 1);
  m.F.col(1).swap(m.F.col(2));
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_EQ(d.inconsistently_oriented_edges, 0);
  EXPECT_LT(d.volume, 0);
  EXPECT_TRUE(has_problem(d, "oriented inward")) << all_problems(d);
}

TEST(MeshDiagnostics, ListingsAreCapped) {
  Mesh grid = make_grid(6);  // 72 triangles, each duplicated
  Mesh doubled = grid;
  doubled.F.resize(2 * grid.F.rows(), 3);
  doubled.F << grid.F, grid.F;
  const MeshDiagnostics d = diagnose_mesh(doubled);
  EXPECT_EQ(d.duplicate_faces, 72);
  int duplicate_lines = 0;
  for (const std::string& p : d.problems) duplicate_lines += p.find("duplicates face") != std::string::npos;
  EXPECT_EQ(duplicate_lines, 10);
  EXPECT_TRUE(has_problem(d, "... and 62 more duplicate faces")) << all_problems(d);
}

TEST(MeshDiagnostics, OutOfRangeIndicesAndEmptyMeshesDoNotCrash) {
  Mesh m = tetrahedron();
  m = with_face(m, 0, 1, 17);
  m = with_face(m, -1, 1, 2);
  const MeshDiagnostics d = diagnose_mesh(m);
  EXPECT_TRUE(has_problem(d, "face 4 has a vertex index out of range (0, 1, 17)")) << all_problems(d);
  EXPECT_TRUE(has_problem(d, "face 5 has a vertex index out of range")) << all_problems(d);
  EXPECT_TRUE(d.closed);  // judged on the valid faces

  const MeshDiagnostics empty = diagnose_mesh(Mesh{});
  EXPECT_EQ(empty.vertices, 0);
  EXPECT_FALSE(empty.closed);
  EXPECT_TRUE(empty.problems.empty());
}
