#include "detail/curve_skeleton.h"

#include <skelarap/errors.h>

#ifdef SKELARAP_HAVE_CGAL
// Before any CGAL header: CGAL's polyhedron orders its edges by address (see
// ordered_arena.h), so its memory comes from an arena that makes the order repeat.
#include "detail/ordered_arena.h"
#define CGAL_ALLOCATOR(T) skelarap::detail::OrderedAllocator<T>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/extract_mean_curvature_flow_skeleton.h>
#endif

#include <cmath>
#include <string>

namespace skelarap::detail {

#ifdef SKELARAP_HAVE_CGAL

bool have_curve_skeleton() { return true; }

CurveSkeleton mean_curvature_flow_skeleton(const Mesh& mesh) {
  using Kernel = CGAL::Simple_cartesian<double>;
  using Point = Kernel::Point_3;
  using SurfaceMesh = CGAL::Surface_mesh<Point>;
  using Skeletonization = CGAL::Mean_curvature_flow_skeletonization<SurfaceMesh>;
  const OrderedArenaScope arena;  // first: everything CGAL allocates below is freed inside it
  SurfaceMesh sm;
  std::vector<SurfaceMesh::Vertex_index> vertex(mesh.vertex_count());
  for (int i = 0; i < mesh.vertex_count(); ++i) vertex[i] = sm.add_vertex(Point(mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)));
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    if (sm.add_face(vertex[mesh.F(f, 0)], vertex[mesh.F(f, 1)], vertex[mesh.F(f, 2)]) == SurfaceMesh::null_face())
      throw MeshError("skeleton extraction: face " + std::to_string(f) + " cannot be added to a manifold surface");
  Skeletonization::Skeleton skeleton;
  try {
    CGAL::extract_mean_curvature_flow_skeleton(sm, skeleton);
  } catch (const std::exception& e) {
    throw Error(std::string("skeleton extraction (CGAL mean curvature flow) failed: ") + e.what());
  }
  const int n = static_cast<int>(num_vertices(skeleton));
  CurveSkeleton c;
  c.points.resize(n, 3);
  c.radius.assign(n, 0);
  c.centroid.resize(n, 3);
  std::vector<int> covered(n, 0);
  for (const auto v : CGAL::make_range(vertices(skeleton))) {
    const int i = static_cast<int>(v);
    const Point& p = skeleton[v].point;
    c.points.row(i) << p.x(), p.y(), p.z();
    double sum = 0;
    Eigen::RowVector3d centroid = Eigen::RowVector3d::Zero();
    for (const auto sv : skeleton[v].vertices) {
      const Point& q = sm.point(sv);
      sum += std::sqrt(CGAL::squared_distance(p, q));
      centroid += Eigen::RowVector3d(q.x(), q.y(), q.z());
    }
    covered[i] = static_cast<int>(skeleton[v].vertices.size());
    if (covered[i] > 0) c.radius[i] = sum / covered[i];
    c.centroid.row(i) = covered[i] > 0 ? Eigen::RowVector3d(centroid / covered[i]) : Eigen::RowVector3d(c.points.row(i));
  }
  for (const auto e : CGAL::make_range(edges(skeleton)))
    c.edges.push_back({static_cast<int>(source(e, skeleton)), static_cast<int>(target(e, skeleton))});
  // Points standing for no surface vertex take their neighbours' mean radius (a few
  // sweeps: they come in short runs).
  for (int sweep = 0; sweep < n; ++sweep) {
    bool missing = false;
    std::vector<double> sum(n, 0);
    std::vector<int> count(n, 0);
    for (const Edge& e : c.edges)
      for (int k = 0; k < 2; ++k)
        if (covered[e[k]] == 0 && c.radius[e[1 - k]] > 0) sum[e[k]] += c.radius[e[1 - k]], ++count[e[k]];
    for (int i = 0; i < n; ++i) {
      if (c.radius[i] > 0) continue;
      if (count[i] > 0) c.radius[i] = sum[i] / count[i];
      else missing = true;
    }
    if (!missing) break;
  }
  if (n == 0 || c.edges.empty()) throw Error("skeleton extraction: the mean curvature flow gave no skeleton edges");
  for (double& r : c.radius)
    if (!(r > 0)) r = 1e-300;  // isolated: only the simplification's scale, never a length
  return c;
}

#else

bool have_curve_skeleton() { return false; }

CurveSkeleton mean_curvature_flow_skeleton(const Mesh&) {
  throw Error("skeleton extraction needs CGAL, and this skelarap was built without it (install libcgal-dev and rebuild), "
              "or give a skeleton file with -s SKELETON.json");
}

#endif

}  // namespace skelarap::detail
