// diagnose_mesh: topology and quality report of a triangle mesh (`skelarap info`).
//
// Rules:
// - A face with a vertex index out of range is reported and left out of every other check.
// - Edges are grouped from the faces' directed edges: 1 face = boundary, more than 2 =
//   non-manifold, 2 faces going the same direction = inconsistently oriented.
// - Boundary loops are the connected components of the boundary edges (two holes touching
//   at a vertex count as one loop).
// - A vertex is non-manifold when its faces form more than one fan, i.e. more than one
//   group of faces connected through edges at the vertex (e.g. two cones touching at
//   their tips). Unreferenced vertices are counted separately.
// - A face is degenerate when its area is <= 1e-12 * (its corners' largest coordinate
//   difference)^2: corners on a line or a point, to round-off (faces repeating a vertex
//   too), whatever the mesh's size and wherever its other vertices are.
// - Duplicate faces have the same vertex set as an earlier face (in any order/orientation).
// - Coincident vertices: used vertices at bitwise the same position as an earlier one.
// - `problems` lists defects only; boundaries and several components are not defects.
//   At most 10 lines per kind are listed, then "... and N more ...".

#include <skelarap/mesh.h>

#include "detail/coincident_vertices.h"
#include "detail/duplicate_faces.h"
#include "detail/edge_lengths.h"
#include "detail/nested_parts.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

namespace skelarap {
namespace {

// A face's area, at most this in units of the square of its corners' largest coordinate
// difference, is zero area.
constexpr double degenerate_area_factor = 1e-12;

/// Lines of one kind of problem; lists the first few and counts the rest.
class ProblemListing {
 public:
  explicit ProblemListing(std::string plural) : plural_(std::move(plural)) {}

  /// Counts a problem; `make_line` is called only when the line is listed.
  template <class MakeLine>
  void report(MakeLine&& make_line) {
    if (++total_ <= max_listed) lines_.push_back(make_line());
  }
  void append_to(std::vector<std::string>& problems) const {
    problems.insert(problems.end(), lines_.begin(), lines_.end());
    if (total_ > max_listed)
      problems.push_back("... and " + std::to_string(total_ - max_listed) + " more " + plural_);
  }

 private:
  static constexpr std::size_t max_listed = 10;
  std::string plural_;
  std::vector<std::string> lines_;
  std::size_t total_ = 0;
};

std::string edge_name(int a, int b) { return "edge (" + std::to_string(a) + ", " + std::to_string(b) + ")"; }

/// A directed edge of a face, sorted by its undirected key.
struct HalfEdge {
  Edge key;  // (min, max) of the ends
  int from, face;
  bool operator<(const HalfEdge& o) const { return key != o.key ? key < o.key : face < o.face; }
};

/// Per vertex, the faces using it (compressed rows).
struct VertexFaces {
  std::vector<int> start, faces;
  VertexFaces(int vertex_count, const Eigen::MatrixX3i& F, const std::vector<int>& face_ids)
      : start(vertex_count + 1, 0) {
    for (int f : face_ids)
      for (int k = 0; k < 3; ++k) ++start[F(f, k) + 1];
    std::partial_sum(start.begin(), start.end(), start.begin());
    faces.resize(start.back());
    std::vector<int> next(start.begin(), start.end() - 1);
    for (int f : face_ids)
      for (int k = 0; k < 3; ++k) faces[next[F(f, k)]++] = f;
  }
  int degree(int v) const { return start[v + 1] - start[v]; }
};

/// Number of fans around `v`: groups of its faces connected through edges at v.
int count_fans(int v, const Eigen::MatrixX3i& F, const VertexFaces& incidence) {
  const int begin = incidence.start[v];
  const int n = incidence.degree(v);
  std::vector<int> parent(n);  // union-find over the faces at v, numbered 0..n-1
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  // (other end of an edge at v, face): faces with the same other end share that edge.
  std::vector<std::pair<int, int>> spokes;
  for (int i = 0; i < n; ++i) {
    const int f = incidence.faces[begin + i];
    for (int k = 0; k < 3; ++k)
      if (F(f, k) != v) spokes.emplace_back(F(f, k), i);
  }
  std::sort(spokes.begin(), spokes.end());
  for (std::size_t s = 1; s < spokes.size(); ++s)
    if (spokes[s].first == spokes[s - 1].first) parent[find(spokes[s].second)] = find(spokes[s - 1].second);
  int fans = 0;
  for (int i = 0; i < n; ++i) fans += find(i) == i;
  return fans;
}

// The inside-out parts of a mesh of consistently oriented parts, said (empty without
// them). The rays run only where closed parts enclose volumes of both signs.
std::string inside_out_parts(const Mesh& mesh, const MeshDiagnostics& d) {
  if (d.components < 2 || d.inconsistently_oriented_edges > 0 || !std::isfinite(d.volume) || !mesh.V.allFinite()) return {};
  return detail::inside_out_parts_text(mesh);
}
}  // namespace

MeshDiagnostics diagnose_mesh(const Mesh& mesh) {
  const Eigen::MatrixX3d& V = mesh.V;
  const Eigen::MatrixX3i& F = mesh.F;
  const int vertex_count = mesh.vertex_count();
  MeshDiagnostics d;
  d.vertices = vertex_count;
  d.faces = mesh.face_count();
  if (vertex_count > 0) {
    d.bbox_min = V.colwise().minCoeff().transpose();
    d.bbox_max = V.colwise().maxCoeff().transpose();
  }

  ProblemListing bad_indices("faces with an index out of range"), non_finite("non-finite or too distant vertices"),
      non_manifold_edges("non-manifold edges"), non_manifold_vertices("non-manifold vertices"),
      inconsistent("inconsistently oriented edges"), degenerate("zero-area faces"),
      duplicates("duplicate faces"), unreferenced("unreferenced vertices"),
      coincident("vertices at the position of another");

  // Faces whose indices are all in range; the others are only reported.
  std::vector<int> faces;
  faces.reserve(static_cast<std::size_t>(F.rows()));
  for (int f = 0; f < d.faces; ++f) {
    const bool in_range = (F.row(f).array() >= 0).all() && (F.row(f).array() < vertex_count).all();
    if (in_range)
      faces.push_back(f);
    else
      bad_indices.report([&] {
        return "face " + std::to_string(f) + " has a vertex index out of range (" + std::to_string(F(f, 0)) + ", " +
               std::to_string(F(f, 1)) + ", " + std::to_string(F(f, 2)) + ")";
      });
  }
  Eigen::MatrixX3i valid_F(static_cast<Eigen::Index>(faces.size()), 3);
  for (std::size_t i = 0; i < faces.size(); ++i) valid_F.row(static_cast<Eigen::Index>(i)) = F.row(faces[i]);
  for (int v = 0; v < vertex_count; ++v)
    if (!V.row(v).allFinite())
      non_finite.report([&] { return "vertex " + std::to_string(v) + " has a non-finite coordinate"; });
    else if (V.row(v).cwiseAbs().maxCoeff() > kMaxCoordinate)  // areas and volumes overflow from about 1e154
      non_finite.report([&] {
        return "vertex " + std::to_string(v) + " has a coordinate beyond ±1e100, too large to deform in double precision";
      });

  // Edges, from the directed edges of the faces.
  std::vector<HalfEdge> half_edges;
  half_edges.reserve(faces.size() * 3);
  for (int f : faces)
    for (int k = 0; k < 3; ++k)
      if (const int a = F(f, k), b = F(f, (k + 1) % 3); a != b)
        half_edges.push_back({{std::min(a, b), std::max(a, b)}, a, f});
  std::sort(half_edges.begin(), half_edges.end());
  std::vector<Edge> boundary;
  detail::EdgeLengthSummary lengths;
  lengths.reserve(half_edges.size() / 2);
  for (std::size_t begin = 0, end; begin < half_edges.size(); begin = end) {
    const Edge key = half_edges[begin].key;
    for (end = begin + 1; end < half_edges.size() && half_edges[end].key == key;) ++end;
    const std::size_t count = end - begin;
    ++d.edges;
    lengths.add(key, (V.row(key[0]) - V.row(key[1])).norm());
    if (count == 1) {
      boundary.push_back(key);
    } else if (count == 2) {
      const HalfEdge &a = half_edges[begin], &b = half_edges[begin + 1];
      if (a.from == b.from) {
        ++d.inconsistently_oriented_edges;
        inconsistent.report([&] {
          return edge_name(key[0], key[1]) + " is traversed in the same direction by faces " + std::to_string(a.face) +
                 " and " + std::to_string(b.face) + " (inconsistent orientation)";
        });
      }
    } else {
      ++d.non_manifold_edges;
      non_manifold_edges.report([&] {
        std::string line = edge_name(key[0], key[1]) + " has " + std::to_string(count) + " faces:";
        for (std::size_t i = begin; i < end && i < begin + 10; ++i)
          line += (i == begin ? " " : ", ") + std::to_string(half_edges[i].face);
        return line + (count > 10 ? ", ..." : "");
      });
    }
  }
  const detail::EdgeLengths summary = lengths.summary();
  d.mean_edge_length = summary.mean, d.median_edge_length = summary.median;
  d.longest_edge_length = summary.longest, d.longest_edge = summary.longest_edge;
  d.boundary_edges = static_cast<int>(boundary.size());
  if (!boundary.empty()) {
    const Components loops = connected_components(vertex_count, boundary);
    std::vector<char> is_loop(static_cast<std::size_t>(loops.count), 0);
    for (const Edge& e : boundary) is_loop[loops.of_vertex[e[0]]] = 1;
    d.boundary_loops = static_cast<int>(std::count(is_loop.begin(), is_loop.end(), 1));
  }

  // Vertices: unreferenced, non-manifold.
  const VertexFaces incidence(vertex_count, F, faces);
  for (int v = 0; v < vertex_count; ++v) {
    if (incidence.degree(v) == 0) {
      ++d.unreferenced_vertices;
      unreferenced.report([&] { return "vertex " + std::to_string(v) + " is not used by any face"; });
      continue;
    }
    const int fans = count_fans(v, F, incidence);
    if (fans > 1) {
      ++d.non_manifold_vertices;
      non_manifold_vertices.report([&] {
        return "vertex " + std::to_string(v) + " is non-manifold: its faces form " + std::to_string(fans) +
               " separate fans";
      });
    }
  }

  // Faces: degenerate, duplicate. A face is degenerate when its area is next to nothing
  // for its own edges (corners on a line or on one point, to round-off): against the
  // bounding box, one stray vertex 1e8 away from a capsule made all its faces "zero
  // area". The edges are taken in units of the longest coordinate difference, so that
  // the products cannot overflow.
  for (int f : faces) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    const double unit = std::max((b - a).cwiseAbs().maxCoeff(), (c - a).cwiseAbs().maxCoeff());
    if (!std::isfinite(unit)) continue;  // a corner beyond the double range, reported above
    const double relative_area = unit > 0 ? 0.5 * ((b - a) / unit).cross((c - a) / unit).norm() : 0;
    if (relative_area <= degenerate_area_factor) {
      const double area = 0.5 * (b - a).cross(c - a).norm();
      ++d.degenerate_faces;
      degenerate.report([&] {
        std::ostringstream s;
        s << "face " << f << " has zero area (" << area << ")";
        return s.str();
      });
    }
  }
  for (const auto& [f, original] : detail::duplicate_faces(F, faces)) {
    ++d.duplicate_faces;
    duplicates.report([&, f = f, original = original] {
      std::array<int, 3> c = {F(f, 0), F(f, 1), F(f, 2)};
      std::sort(c.begin(), c.end());
      return "face " + std::to_string(f) + " duplicates face " + std::to_string(original) + " (vertices " +
             std::to_string(c[0]) + ", " + std::to_string(c[1]) + ", " + std::to_string(c[2]) + ")";
    });
  }

  // Used vertices at exactly one position: the faces around them do not share them, so
  // the surface is cut there (an unwelded mesh, a vertex per triangle corner, is all cuts).
  std::vector<int> by_position;
  for (int v = 0; v < vertex_count; ++v)
    if (incidence.degree(v) > 0 && V.row(v).allFinite()) by_position.push_back(v);
  detail::for_each_coincident_vertex(V, std::move(by_position), [&](int v, int w) {
    ++d.coincident_vertices;
    coincident.report([&] {
      // Corners of one face: that face's edge between them has zero length (a collapsed
      // face, not a cut).
      const int* w_faces = incidence.faces.data() + incidence.start[w];
      int shared = -1;
      for (int k = incidence.start[v]; k < incidence.start[v + 1] && shared < 0; ++k)
        if (std::find(w_faces, w_faces + incidence.degree(w), incidence.faces[k]) != w_faces + incidence.degree(w))
          shared = incidence.faces[k];
      return "vertex " + std::to_string(v) + " is at the position of vertex " + std::to_string(w) +
             (shared >= 0 ? ": their edge in face " + std::to_string(shared) + " has zero length"
                          : " without sharing its faces (an unwelded mesh?)");
    });
  });

  d.components = connected_components(vertex_count, valid_F).count;
  d.closed = !faces.empty() && d.boundary_edges == 0 && d.non_manifold_edges == 0;
  d.manifold = d.non_manifold_edges == 0 && d.non_manifold_vertices == 0;
  d.volume = signed_volume(V, valid_F);

  for (const ProblemListing* listing : {&bad_indices, &non_finite, &non_manifold_edges, &non_manifold_vertices,
                                        &inconsistent, &degenerate, &duplicates, &unreferenced, &coincident})
    listing->append_to(d.problems);
  const double diagonal = bounding_box_diagonal(V);
  if (d.closed && d.inconsistently_oriented_edges == 0 && !std::isfinite(d.volume)) {
    // (coordinates far beyond what the deformation takes, kMaxCoordinate: the volume
    // overflows the double range)
    std::ostringstream s;
    s << "the enclosed volume is beyond the double range (" << d.volume << "): the coordinates are too large";
    d.problems.push_back(s.str());
  } else if (d.closed && d.inconsistently_oriented_edges == 0 && encloses_no_volume(d.volume, diagonal)) {
    // (a flat closed surface: its volume error is 0 whatever it becomes, and the volume
    // constraint and the skeleton extraction refuse it)
    std::ostringstream s;
    s << "the surface is closed but encloses no volume (" << d.volume << "): " << why_no_volume(Mesh{V, valid_F});
    d.problems.push_back(s.str());
  } else if (const std::string inside_out = inside_out_parts(Mesh{V, valid_F}, d); !inside_out.empty()) {
    d.problems.push_back(inside_out);  // (the sign of the whole's volume says nothing then)
  } else if (d.closed && d.inconsistently_oriented_edges == 0 && d.volume < 0) {
    std::ostringstream s;
    s << "the surface is oriented inward (signed volume " << d.volume << " < 0)";
    d.problems.push_back(s.str());
  }
  return d;
}

}  // namespace skelarap
