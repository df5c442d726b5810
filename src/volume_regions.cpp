#include <skelarap/errors.h>
#include <skelarap/volume_regions.h>

#include "detail/argument_checks.h"
#include "detail/volume_sum.h"

#include <algorithm>
#include <limits>

namespace skelarap {

namespace {
// Index of the point among `candidates` nearest to p (brute force: a few hundred points).
int nearest_point(const Eigen::MatrixX3d& points, const std::vector<int>& candidates, const Eigen::Vector3d& p) {
  int best = candidates.front();
  double best_d2 = std::numeric_limits<double>::infinity();
  for (int s : candidates) {
    const double d2 = (points.row(s).transpose() - p).squaredNorm();
    if (d2 < best_d2) best_d2 = d2, best = s;
  }
  return best;
}

// The connected part of the mesh of each skeleton point: the one most of its fan's
// vertices lie in (-1: a point without edges).
std::vector<int> point_parts(const SkeletonEdges& skeleton, const Components& parts) {
  const int S = static_cast<int>(skeleton.points.rows());
  std::vector<int> point_part(static_cast<size_t>(S), -1);
  if (skeleton.edge_begin.size() != static_cast<size_t>(S) + 1) return point_part;
  std::vector<int> votes(static_cast<size_t>(parts.count), 0);
  for (int s = 0; s < S; ++s) {
    const int begin = std::max(0, skeleton.edge_begin[s]);
    const int end = std::min(skeleton.edge_begin[s + 1], static_cast<int>(skeleton.edges.size()));
    auto part_of = [&](int k) {
      const int v = skeleton.edges[k].vertex;
      return v >= 0 && v < static_cast<int>(parts.of_vertex.size()) ? parts.of_vertex[v] : -1;
    };
    int& best = point_part[s];
    for (int k = begin; k < end; ++k) {
      const int part = part_of(k);
      if (part < 0) continue;
      ++votes[part];
      if (best < 0 || votes[part] > votes[best]) best = part;
    }
    for (int k = begin; k < end; ++k)
      if (const int part = part_of(k); part >= 0) votes[part] = 0;
  }
  return point_part;
}

double triple(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) { return a.dot(b.cross(c)); }
}  // namespace

VolumeRegions bone_volume_regions(const Mesh& mesh, const SkeletonEdges& skeleton) {
  if (skeleton.points.rows() == 0) throw InvalidInput("the per-bone volume constraint needs a skeleton with at least one point");
  // Every point's bone names its region: one non-negative bone index per point, and
  // finite points (a NaN point is nobody's nearest, and its faces would go to point 0).
  if (skeleton.point_bone.size() != static_cast<size_t>(skeleton.points.rows()))
    throw InvalidInput("the per-bone volume constraint needs the bone of every skeleton point (SkeletonEdges::point_bone): " +
                       std::to_string(skeleton.point_bone.size()) + " for " + std::to_string(skeleton.points.rows()) + " points");
  for (Eigen::Index s = 0; s < skeleton.points.rows(); ++s) {
    if (skeleton.point_bone[static_cast<size_t>(s)] < 0)
      throw InvalidInput("the per-bone volume constraint: skeleton point " + std::to_string(s) + " has the bone index " +
                         std::to_string(skeleton.point_bone[static_cast<size_t>(s)]) + " (SkeletonEdges::point_bone), not a bone");
    if (!skeleton.points.row(s).allFinite())
      throw InvalidInput("the per-bone volume constraint: skeleton point " + std::to_string(s) + " has a non-finite coordinate");
  }
  require_closed(mesh, "the per-bone volume constraint");
  VolumeRegions r;
  detail::require_faces_in_range(mesh.F, mesh.V.rows(), "the per-bone volume constraint");
  r.frame = detail::corner_median_frame(mesh.V, mesh.F);
  const Eigen::Index nf = mesh.F.rows();

  // Faces to bones: a face goes to the bone of the nearest skeleton point of its own
  // connected part, so that no region reaches from one separate solid into another (two
  // capsules side by side, a bone in each: 17% of the thick one's faces went to the thin
  // one's bone, and 0.43% of the thin one's volume moved to the thick one). Regions are
  // the (bone, part) pairs that own faces, in bone order, then part order: one region per
  // bone on a mesh of one part. A part without a point of its own (a prop, an eye) has
  // its faces in the region of the point nearest each: it shares that region's volume, so
  // that a part that follows the rest rigidly (DeformOptions::free_components), whose
  // volume cannot change, leaves the scaled volume to the rest of its region.
  const Components parts = connected_components(mesh.vertex_count(), mesh.F);
  const std::vector<int> point_part = point_parts(skeleton, parts);
  // (A part without points of its own looks among the points that have a part, if any:
  // a point without edges would make it a region of its own.)
  std::vector<std::vector<int>> part_points(static_cast<size_t>(parts.count));
  std::vector<int> fallback_points, points_with_part;
  for (int s = 0; s < static_cast<int>(skeleton.points.rows()); ++s) {
    fallback_points.push_back(s);
    if (point_part[s] >= 0) part_points[point_part[s]].push_back(s), points_with_part.push_back(s);
  }
  if (!points_with_part.empty()) fallback_points.swap(points_with_part);
  std::vector<std::pair<int, int>> face_key(static_cast<size_t>(nf));  // (bone, part)
  for (Eigen::Index f = 0; f < nf; ++f) {
    const Eigen::Vector3d centroid = (mesh.V.row(mesh.F(f, 0)) + mesh.V.row(mesh.F(f, 1)) + mesh.V.row(mesh.F(f, 2))).transpose() / 3;
    const int part = parts.of_vertex[mesh.F(f, 0)];
    const std::vector<int>& candidates = part_points[part].empty() ? fallback_points : part_points[part];
    const int s = nearest_point(skeleton.points, candidates, centroid);
    face_key[f] = {skeleton.point_bone[s], point_part[s]};
  }
  std::vector<std::pair<int, int>> keys = face_key;
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  r.count = static_cast<int>(keys.size());
  std::vector<int> lowest_vertex(static_cast<size_t>(parts.count), -1);
  for (int v = mesh.vertex_count() - 1; v >= 0; --v) lowest_vertex[parts.of_vertex[v]] = v;
  for (const auto& [bone, part] : keys) {
    r.region_bone.push_back(bone);
    r.region_part_vertex.push_back(part >= 0 ? lowest_vertex[part] : -1);
  }
  r.face_region.resize(static_cast<size_t>(nf));
  for (Eigen::Index f = 0; f < nf; ++f)
    r.face_region[f] = static_cast<int>(std::lower_bound(keys.begin(), keys.end(), face_key[f]) - keys.begin());

  // Cut edges: edges whose two faces (closed mesh: exactly two, opposite directions)
  // lie in different regions. half[k] = (min, max, face, from-vertex).
  struct HalfEdge {
    int lo, hi, face, from, to;
  };
  std::vector<HalfEdge> half;
  half.reserve(static_cast<size_t>(nf) * 3);
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.F(f, k), b = mesh.F(f, (k + 1) % 3);
      half.push_back({std::min(a, b), std::max(a, b), static_cast<int>(f), a, b});
    }
  std::sort(half.begin(), half.end(), [](const HalfEdge& x, const HalfEdge& y) { return x.lo != y.lo ? x.lo < y.lo : x.hi < y.hi; });
  // Cut edges, as u→v in the face of the lower of their two regions (the other sees v→u).
  struct CutEdge {
    Edge edge;
    int lower, upper;
  };
  std::vector<CutEdge> cuts;
  for (size_t k = 0; k + 1 < half.size(); k += 2) {
    const HalfEdge &x = half[k], &y = half[k + 1];
    const int rx = r.face_region[x.face], ry = r.face_region[y.face];
    if (rx == ry) continue;
    const HalfEdge& lower = rx < ry ? x : y;
    cuts.push_back({{lower.from, lower.to}, std::min(rx, ry), std::max(rx, ry)});
  }

  // Loops: the connected components of all cut edges together, whichever regions they
  // part. A region's cut edges are a cycle (the boundary of a set of faces of a closed
  // mesh), and so are those of them in any one component: the fan of a region's edges of
  // a component to one apex closes it, and each region is a closed surface whose volume
  // is the same about any point. (Until session 45 the loops were per pair of regions:
  // where three regions meet, at a branch, a region's boundary went through two loops,
  // fanned to two apexes, and was left open.)
  std::vector<Edge> cut_edges;
  cut_edges.reserve(cuts.size());
  for (const CutEdge& c : cuts) cut_edges.push_back(c.edge);
  const int n = mesh.vertex_count();
  const Components comp = connected_components(n, cut_edges);
  std::vector<int> loop_of_component(static_cast<size_t>(comp.count), -1);
  std::vector<std::vector<int>> loops;
  std::vector<char> seen(static_cast<size_t>(n), 0);
  for (const CutEdge& c : cuts) {
    int& l = loop_of_component[comp.of_vertex[c.edge[0]]];
    if (l < 0) l = static_cast<int>(loops.size()), loops.emplace_back();
    for (int v : c.edge)
      if (!seen[v]) seen[v] = 1, loops[l].push_back(v);
    r.fan_edges.push_back({c.lower, c.edge[0], c.edge[1], l});
    r.fan_edges.push_back({c.upper, c.edge[1], c.edge[0], l});
  }
  r.loop_begin.push_back(0);
  for (const auto& loop : loops) {
    r.loop_vertex.insert(r.loop_vertex.end(), loop.begin(), loop.end());
    r.loop_begin.push_back(static_cast<int>(r.loop_vertex.size()));
  }
  return r;
}

Eigen::Vector3d loop_mean(const VolumeRegions& regions, const Eigen::MatrixX3d& M, int loop) {
  detail::require_index(loop, regions.loop_count(), "loop_mean", "the loop", "cut loops");
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  const int begin = regions.loop_begin[loop], end = regions.loop_begin[loop + 1];
  if (!(begin >= 0 && begin < end && end <= static_cast<int>(regions.loop_vertex.size())))
    throw InvalidInput("loop_mean: loop " + std::to_string(loop) + " spans [" + std::to_string(begin) + ", " +
                       std::to_string(end) + ") of the " + std::to_string(regions.loop_vertex.size()) + " loop vertices");
  for (int k = begin; k < end; ++k) detail::require_index(regions.loop_vertex[k], M.rows(), "loop_mean", "the loop has the vertex");
  for (int k = begin; k < end; ++k) sum += M.row(regions.loop_vertex[k]).transpose();
  return sum / (end - begin);
}

namespace {
// The regions' indices against V and F (InvalidInput naming the call `where`).
void require_regions_of(const VolumeRegions& regions, const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F, const char* where) {
  detail::require_rows(F.rows(), static_cast<Eigen::Index>(regions.face_region.size()), where, "F",
                       "the faces the regions were made of");
  detail::require_faces_in_range(F, V.rows(), where);
  for (int v : regions.loop_vertex) detail::require_index(v, V.rows(), where, "a cut loop has the vertex");
  for (int r : regions.face_region) detail::require_index(r, regions.count, where, "a face has the region", "regions");
  for (const auto& e : regions.fan_edges) {
    detail::require_index(e.region, regions.count, where, "a fan edge has the region", "regions");
    detail::require_index(e.loop, regions.loop_count(), where, "a fan edge has the loop", "cut loops");
    detail::require_index(e.u, V.rows(), where, "a fan edge has the vertex");
    detail::require_index(e.v, V.rows(), where, "a fan edge has the vertex");
  }
}
}  // namespace

Mesh region_surfaces(const VolumeRegions& regions, const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                     std::vector<int>& face_region) {
  require_regions_of(regions, V, F, "region_surfaces");
  Mesh out;
  out.V.resize(V.rows() + regions.loop_count(), 3);
  out.V.topRows(V.rows()) = V;
  for (int l = 0; l < regions.loop_count(); ++l) out.V.row(V.rows() + l) = loop_mean(regions, V, l).transpose();
  // Region by region: its faces of F, then its fans (v, u, apex), as region_volumes sums them.
  std::vector<int> begin(static_cast<size_t>(regions.count) + 1, 0);
  for (int r : regions.face_region) ++begin[static_cast<size_t>(r) + 1];
  for (const auto& e : regions.fan_edges) ++begin[static_cast<size_t>(e.region) + 1];
  for (int r = 0; r < regions.count; ++r) begin[r + 1] += begin[r];
  out.F.resize(begin.back(), 3);
  face_region.assign(static_cast<size_t>(begin.back()), 0);
  std::vector<int> next(begin.begin(), begin.end() - 1);
  const auto put = [&](int r, int a, int b, int c) {
    const int row = next[static_cast<size_t>(r)]++;
    out.F.row(row) << a, b, c;
    face_region[static_cast<size_t>(row)] = r;
  };
  for (Eigen::Index f = 0; f < F.rows(); ++f) put(regions.face_region[f], F(f, 0), F(f, 1), F(f, 2));
  for (const auto& e : regions.fan_edges) put(e.region, e.v, e.u, static_cast<int>(V.rows()) + e.loop);
  return out;
}

Eigen::VectorXd region_volumes(const VolumeRegions& regions, const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F,
                               const VolumeFrame& frame) {
  require_regions_of(regions, V, F, "region_volumes");
  // About the positions' own median corner, inside the surface (detail::median_of_corners:
  // about the vertices' mean, until session 46, a spike pulled the point far out), in
  // the frame's units: a closed region's volume is the same about any point, and the
  // terms are smallest about one inside it. (RegionCubics sums about the frame's origin,
  // the rest's median corner moved with the handles.)
  const Eigen::RowVector3d centre = detail::median_of_corners(V, F);
  const auto at = [&](int v) -> Eigen::Vector3d { return ((V.row(v) - centre) * frame.scale).transpose(); };
  Eigen::VectorXd vol = Eigen::VectorXd::Zero(regions.count);
  for (Eigen::Index f = 0; f < F.rows(); ++f) vol[regions.face_region[f]] += triple(at(F(f, 0)), at(F(f, 1)), at(F(f, 2)));
  std::vector<Eigen::Vector3d> apex(static_cast<size_t>(regions.loop_count()));  // once per loop, not per fan edge
  for (int l = 0; l < regions.loop_count(); ++l)
    apex[l] = (loop_mean(regions, V, l) - centre.transpose()) * frame.scale;
  for (const auto& e : regions.fan_edges) vol[e.region] += triple(at(e.v), at(e.u), apex[e.loop]);
  return vol / 6;
}

Eigen::VectorXd region_volumes(const VolumeRegions& regions, const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F) {
  const double scale = regions.frame.scale;
  return region_volumes(regions, V, F, regions.frame) / scale / scale / scale;  // each division exact
}

Eigen::VectorXd region_volume_errors(const VolumeRegions& regions, const Eigen::MatrixX3d& rest, const Eigen::MatrixX3d& V,
                                     const Eigen::MatrixX3i& F, double scale) {
  const Eigen::VectorXd target = scale * region_volumes(regions, rest, F);
  return (region_volumes(regions, V, F) - target).cwiseAbs().cwiseQuotient(target.cwiseAbs());
}

}  // namespace skelarap
