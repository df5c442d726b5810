// subdivide_midpoint: counts, the same surface and volume, topology kept.

#include "test_util.h"

#include <skelarap/mesh.h>
#include <skelarap/shapes.h>

#include <algorithm>

using namespace skelarap;

namespace {

double max_edge_length(const Mesh& m) {
  double longest = 0;
  for (const Edge& e : unique_edges(m.F)) longest = std::max(longest, (m.V.row(e[0]) - m.V.row(e[1])).norm());
  return longest;
}

// The subdivided mesh's counts follow from the original's: #V + #E vertices,
// 2 #E + 3 #F edges, 4 #F faces.
void expect_counts(const Mesh& before, const Mesh& after) {
  const auto edges = static_cast<int>(unique_edges(before.F).size());
  EXPECT_EQ(after.vertex_count(), before.vertex_count() + edges);
  EXPECT_EQ(after.face_count(), 4 * before.face_count());
  EXPECT_EQ(static_cast<int>(unique_edges(after.F).size()), 2 * edges + 3 * before.face_count());
}

}  // namespace

TEST(SubdivideMidpoint, ClosedMeshStaysClosedWithTheSameVolume) {
  for (const Mesh& mesh : {make_icosphere(1.0, 1), make_capsule(0.5, 2.0, 12, 8), make_cactus(8)}) {
    const Mesh once = subdivide_midpoint(mesh);
    const Mesh twice = subdivide_midpoint(once);
    expect_counts(mesh, once);
    expect_counts(once, twice);
    const double volume = signed_volume(mesh.V, mesh.F);
    ASSERT_GT(volume, 0);
    EXPECT_NEAR(signed_volume(once.V, once.F), volume, 1e-12 * volume);
    EXPECT_NEAR(signed_volume(twice.V, twice.F), volume, 1e-12 * volume);
    for (const Mesh* m : {&once, &twice}) {
      EXPECT_NO_THROW(require_closed(*m, "test"));  // closed and consistently oriented
      const MeshDiagnostics d = diagnose_mesh(*m);
      EXPECT_TRUE(d.closed);
      EXPECT_TRUE(d.manifold);
      EXPECT_EQ(d.components, 1);
      EXPECT_EQ(d.degenerate_faces, 0);
    }
    // Planar split: the old vertices stay, the new ones sit on the old edges' midpoints.
    EXPECT_EQ(once.V.topRows(mesh.vertex_count()), mesh.V);
    EXPECT_NEAR(max_edge_length(once), 0.5 * max_edge_length(mesh), 1e-12);
  }
}

TEST(SubdivideMidpoint, MidpointsOfTheSortedEdges) {
  const Mesh mesh = make_icosphere(1.0, 0);
  const Mesh once = subdivide_midpoint(mesh);
  const std::vector<Edge> edges = unique_edges(mesh.F);
  for (size_t e = 0; e < edges.size(); ++e) {
    const Eigen::RowVector3d expected = 0.5 * (mesh.V.row(edges[e][0]) + mesh.V.row(edges[e][1]));
    EXPECT_LT((once.V.row(mesh.vertex_count() + static_cast<Eigen::Index>(e)) - expected).norm(), 1e-15);
  }
}

TEST(SubdivideMidpoint, OpenGridKeepsItsBoundaryAndArea) {
  const Mesh grid = make_grid(3);
  const Mesh once = subdivide_midpoint(grid);
  expect_counts(grid, once);
  const MeshDiagnostics before = diagnose_mesh(grid), after = diagnose_mesh(once);
  EXPECT_FALSE(after.closed);
  EXPECT_EQ(after.boundary_loops, 1);
  EXPECT_EQ(after.boundary_edges, 2 * before.boundary_edges);
  auto area = [](const Mesh& m) {
    double a = 0;
    for (Eigen::Index f = 0; f < m.F.rows(); ++f)
      a += 0.5 * (m.V.row(m.F(f, 1)) - m.V.row(m.F(f, 0))).cross(m.V.row(m.F(f, 2)) - m.V.row(m.F(f, 0))).norm();
    return a;
  };
  EXPECT_NEAR(area(once), area(grid), 1e-12);
}

TEST(SubdivideMidpoint, RealCactusKeepsItsVolume) {
  SKELARAP_SHARED_MESH(cactus, "meshes/cactus.off");
  const Mesh once = subdivide_midpoint(cactus);
  const double volume = signed_volume(cactus.V, cactus.F);
  EXPECT_EQ(once.vertex_count(), 620 + 1854);
  EXPECT_NEAR(signed_volume(once.V, once.F), volume, 1e-12 * std::abs(volume));
  EXPECT_NO_THROW(require_closed(once, "test"));
}
