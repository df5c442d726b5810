#include "detail/curve_skeleton.h"

#include <skelarap/errors.h>

#ifdef SKELARAP_HAVE_CGAL
// Before any CGAL header: CGAL's polyhedron orders its edges by address (see
// ordered_arena.h), so its memory comes from an arena that makes the order repeat.
#include "detail/ordered_arena.h"
#define CGAL_ALLOCATOR(T) skelarap::detail::OrderedAllocator<T>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Mean_curvature_flow_skeletonization.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Bounded_normal_change_placement.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Edge_length_cost.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Edge_length_stop_predicate.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/LindstromTurk_placement.h>
#include <CGAL/Surface_mesh_simplification/Edge_collapse_visitor_base.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>
#endif

#include <skelarap/mesh.h>

#include <algorithm>
#include <exception>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

namespace skelarap::detail {

#ifdef SKELARAP_HAVE_CGAL

bool have_curve_skeleton() { return true; }

namespace {
using Kernel = CGAL::Simple_cartesian<double>;
using Point = Kernel::Point_3;
using SurfaceMesh = CGAL::Surface_mesh<Point>;
using Skeletonization = CGAL::Mean_curvature_flow_skeletonization<SurfaceMesh>;

// The flow works at the scale of its min_edge_length (0.002 × the bounding-box
// diagonal: its remeshing collapses shorter edges). On surfaces finer than that it left
// a skeleton of 2 points at one end (measured: capsules of 261k and 295k vertices; a
// 29,906-vertex rod of radius 0.1 whose edges are 0.8× that length, its area down to
// 0.5% in two iterations) or of half the axis (a 73,602-vertex capsule whose edges
// along the axis are a third of those around it). So when more than kFineEdgeFraction
// of the edges are shorter than that length, the edges shorter than kCoarseEdgeLength ×
// it are collapsed before the flow (CGAL's edge collapse, shortest first, Lindstrom–Turk
// placement, no face allowed to flip): each of those meshes then gave its whole axis,
// in 0.6–7.2 s instead of 3–68 s (docs/methods.md, skeleton extraction). Meshes below the fraction (at most 7% on
// every model in ../shared) run on their own surface, bit for bit as before.
constexpr double kFlowEdgeLength = 0.002;  // CGAL's default min_edge_length, × the diagonal
constexpr double kFineEdgeFraction = 0.1;
constexpr double kCoarseEdgeLength = 1.5;

// What the caller's progress throws during the preparation, carried through CGAL's
// code (which the preparation runs in) as a type that in_cgal below does not catch.
struct PreparationStopped {
  std::exception_ptr what;
};

// progress(0) every kCollapsesPerCheck edge collapses: the coarsening of a fine mesh is
// most of its extraction (a 319,602-vertex capsule: 8.3 s of 8.9 before the flow's first
// step), and a Ctrl-C waited for it.
constexpr int kCollapsesPerCheck = 2000;
struct CollapseVisitor : CGAL::Surface_mesh_simplification::Edge_collapse_visitor_base<SurfaceMesh> {
  const FlowProgress* progress = nullptr;
  int collapses = 0;
  void OnCollapsed(const Profile&, const vertex_descriptor&) {
    if (++collapses % kCollapsesPerCheck != 0 || !progress || !*progress) return;
    try {
      (*progress)(0);
    } catch (...) {
      throw PreparationStopped{std::current_exception()};
    }
  }
};

void coarsen_if_finer_than_the_flow(SurfaceMesh& sm, double diagonal, const FlowProgress& progress) {
  namespace SMS = CGAL::Surface_mesh_simplification;
  const double flow_edge = kFlowEdgeLength * diagonal;
  std::size_t short_edges = 0;
  for (const auto e : sm.edges())
    short_edges += CGAL::squared_distance(sm.point(sm.vertex(e, 0)), sm.point(sm.vertex(e, 1))) < flow_edge * flow_edge;
  if (short_edges <= kFineEdgeFraction * static_cast<double>(sm.number_of_edges())) return;
  const SMS::Edge_length_stop_predicate<double> stop(kCoarseEdgeLength * flow_edge);
  CollapseVisitor visitor;
  visitor.progress = &progress;
  SMS::edge_collapse(sm, stop,
                     CGAL::parameters::get_cost(SMS::Edge_length_cost<SurfaceMesh>())
                         .get_placement(SMS::Bounded_normal_change_placement<SMS::LindstromTurk_placement<SurfaceMesh>>())
                         .visitor(visitor));
  sm.collect_garbage();
}

// The other end: on a surface of a few long triangles the flow has too few vertices to
// contract evenly. The 42-vertex cylinder of ../shared (edges a fifth of the diagonal,
// long slivers along its axis) gave a bone of 0.107 on an axis of 1.6, one skeleton
// point for skeleton-ARAP; splitting every triangle in four kept the slivers and did not
// help (0.57, 0.066, 0.21 after 1, 2, 3 splits). So when the median edge is longer than
// kCoarseMedianEdge × the diagonal, the surface is first remeshed into even triangles of
// kRefinedEdge × it (CGAL's isotropic remeshing, which keeps the vertices on the input
// surface). The models of ../shared are all below: at most 0.078 (cylinder.obj).
constexpr double kCoarseMedianEdge = 0.1;
constexpr double kRefinedEdge = 0.03;

void refine_if_coarser_than_the_flow(SurfaceMesh& sm, double diagonal) {
  std::vector<double> lengths;
  lengths.reserve(sm.number_of_edges());
  for (const auto e : sm.edges())
    lengths.push_back(std::sqrt(CGAL::squared_distance(sm.point(sm.vertex(e, 0)), sm.point(sm.vertex(e, 1)))));
  if (lengths.empty()) return;
  std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
  if (!(lengths[lengths.size() / 2] > kCoarseMedianEdge * diagonal)) return;
  CGAL::Polygon_mesh_processing::isotropic_remeshing(faces(sm), kRefinedEdge * diagonal, sm,
                                                     CGAL::parameters::number_of_iterations(3));
  sm.collect_garbage();
}
}  // namespace

CurveSkeleton mean_curvature_flow_skeleton(const Mesh& mesh, const FlowProgress& progress) {
  const OrderedArenaScope arena;  // first: everything CGAL allocates below is freed inside it
  SurfaceMesh sm;
  std::vector<SurfaceMesh::Vertex_index> vertex(mesh.vertex_count());
  for (int i = 0; i < mesh.vertex_count(); ++i) vertex[i] = sm.add_vertex(Point(mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)));
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    if (sm.add_face(vertex[mesh.F(f, 0)], vertex[mesh.F(f, 1)], vertex[mesh.F(f, 2)]) == SurfaceMesh::null_face())
      throw MeshError("skeleton extraction: face " + std::to_string(f) + " cannot be added to a manifold surface");
  // CGAL's failures become an Error; what `progress` throws passes through as it is.
  auto in_cgal = [](auto&& step) {
    try {
      step();
    } catch (const std::exception& e) {
      throw Error(std::string("skeleton extraction (CGAL mean curvature flow) failed: ") + e.what());
    }
  };
  std::optional<Skeletonization> flow;  // on the stack, as in CGAL's one-call form
  // The preparation calls progress(0) between its parts and while it coarsens (each
  // part runs in CGAL's code, whose failures in_cgal turns into an Error).
  const auto preparing = [&] {
    if (progress) progress(0);
  };
  try {
    const double diagonal = bounding_box_diagonal(mesh.V);
    preparing();
    in_cgal([&] { coarsen_if_finer_than_the_flow(sm, diagonal, progress); });
    preparing();
    in_cgal([&] { refine_if_coarser_than_the_flow(sm, diagonal); });
    preparing();
    in_cgal([&] { flow.emplace(sm); });
    preparing();
  } catch (PreparationStopped& stopped) {
    std::rethrow_exception(stopped.what);
  }
  // Skeletonization::contract_until_convergence, step by step so that `progress` can
  // stop it: the same steps and the same test (the change of the meso-skeleton's area
  // over the input's, below area_variation_factor), bit for bit the same curve.
  double original_area = 0, last_area = 0;
  in_cgal([&] { original_area = CGAL::Polygon_mesh_processing::area(flow->meso_skeleton()); });
  for (std::size_t steps = 1;; ++steps) {
    double area = 0;
    in_cgal([&] {
      flow->contract();
      area = CGAL::Polygon_mesh_processing::area(flow->meso_skeleton());
    });
    if (progress) progress(static_cast<int>(steps));
    if (std::abs(last_area - area) / original_area < flow->area_variation_factor()) break;
    last_area = area;
    if (steps >= flow->max_iterations()) break;
  }
  Skeletonization::Skeleton skeleton;
  in_cgal([&] { flow->convert_to_skeleton(skeleton); });
  const int n = static_cast<int>(num_vertices(skeleton));
  CurveSkeleton c;
  c.flow_vertices = static_cast<int>(sm.number_of_vertices());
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

CurveSkeleton mean_curvature_flow_skeleton(const Mesh&, const FlowProgress&) {
  throw Error("skeleton extraction needs CGAL, and this skelarap was built without it (install libcgal-dev and rebuild), "
              "or give a skeleton file with -s SKELETON.json");
}

#endif

}  // namespace skelarap::detail
