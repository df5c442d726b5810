#include <skelarap/errors.h>
#include <skelarap/mesh.h>

#include "detail/argument_checks.h"
#include "detail/duplicate_faces.h"
#include "detail/volume_sum.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numeric>
#include <sstream>
#include <utility>
#include <vector>

namespace skelarap {

std::vector<Edge> unique_edges(const Eigen::MatrixX3i& F) {
  std::vector<Edge> edges;
  edges.reserve(static_cast<size_t>(F.rows()) * 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      int a = F(f, k), b = F(f, (k + 1) % 3);
      if (a < 0 || b < 0)
        throw InvalidInput("unique_edges: face " + std::to_string(f) + " has vertex index " + std::to_string(std::min(a, b)) +
                           ", below 0");
      if (a == b) continue;
      edges.push_back({std::min(a, b), std::max(a, b)});
    }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  return edges;
}

namespace {
struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(int a, int b) { parent[find(a)] = find(b); }
};

Components label_components(UnionFind& uf, int n) {
  Components c;
  c.of_vertex.assign(n, -1);
  std::vector<int> label(n, -1);
  for (int v = 0; v < n; ++v) {
    int r = uf.find(v);
    if (label[r] < 0) label[r] = c.count++;
    c.of_vertex[v] = label[r];
  }
  return c;
}
}  // namespace

Components connected_components(int vertex_count, const Eigen::MatrixX3i& F) {
  detail::require_faces_in_range(F, vertex_count, "connected_components");  // (the union-find wrote out of bounds)
  UnionFind uf(vertex_count);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    uf.unite(F(f, 0), F(f, 1));
    uf.unite(F(f, 1), F(f, 2));
  }
  return label_components(uf, vertex_count);
}

Components connected_components(int node_count, const std::vector<Edge>& edges) {
  for (const Edge& e : edges)
    for (int end : e) detail::require_index(end, node_count, "connected_components", "an edge has the node", "nodes");
  UnionFind uf(node_count);
  for (const Edge& e : edges) uf.unite(e[0], e[1]);
  return label_components(uf, node_count);
}

namespace detail {
VolumeFrame frame_of_box(const Eigen::RowVector3d& lo, const Eigen::RowVector3d& hi, const Eigen::RowVector3d& origin) {
  VolumeFrame frame;
  frame.origin = origin;
  // Halves first: hi − lo can overflow near the double range.
  const double half_extent = (0.5 * hi - 0.5 * lo).maxCoeff();
  // 2^±1000 at most, so that the scale and its inverse are normal doubles.
  if (half_extent > 0) frame.scale = std::ldexp(1.0, std::clamp(-(std::ilogb(half_extent) + 1), -1000, 1000));
  return frame;
}

Eigen::RowVector3d median_corner(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F) {
  // The first corner of kMedianSample faces spread evenly over F (all of them when
  // fewer): a spike's few faces cannot move the median, and a selection over a fixed
  // sample costs the same at any size (on the stack: the meter calls it every frame).
  constexpr Eigen::Index kMedianSample = 1023;
  const Eigen::Index m = F.rows(), count = std::min(m, kMedianSample);
  Eigen::RowVector3d median = Eigen::RowVector3d::Zero();
  if (count == 0) return median;
  std::array<double, kMedianSample> column;
  for (int k = 0; k < 3; ++k) {
    for (Eigen::Index i = 0; i < count; ++i) column[static_cast<size_t>(i)] = V(F(i * m / count, 0), k);
    auto middle = column.begin() + count / 2;  // the upper median: one of the values, no rounding
    std::nth_element(column.begin(), middle, column.begin() + count);
    median[k] = *middle;
  }
  return median;
}

double volume_sum(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame) {
  double sum = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = (V.row(F(f, 0)) - frame.origin) * frame.scale, b = (V.row(F(f, 1)) - frame.origin) * frame.scale,
                          c = (V.row(F(f, 2)) - frame.origin) * frame.scale;
    sum += a.dot(b.cross(c));
  }
  return sum;
}

double volume_in_units(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame) {
  return volume_sum(V, F, frame) / 6.0 / frame.scale / frame.scale / frame.scale;
}
}  // namespace detail

namespace {
// The bounding box of the corners of F.
std::pair<Eigen::RowVector3d, Eigen::RowVector3d> corner_box(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F) {
  Eigen::RowVector3d lo = V.row(F(0, 0)), hi = lo;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      lo = lo.cwiseMin(V.row(F(f, k)));
      hi = hi.cwiseMax(V.row(F(f, k)));
    }
  return {lo, hi};
}

// volume_frame without its check.
VolumeFrame frame_of_corners(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F) {
  if (F.rows() == 0) return VolumeFrame{};
  const auto [lo, hi] = corner_box(V, F);
  return detail::frame_of_box(lo, hi, detail::median_corner(V, F));
}
}  // namespace

namespace detail {
Eigen::RowVector3d median_of_corners(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F) {
  std::vector<char> corner(static_cast<size_t>(V.rows()), 0);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) corner[static_cast<size_t>(F(f, k))] = 1;
  std::vector<Eigen::Index> corners;
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (corner[static_cast<size_t>(v)]) corners.push_back(v);
  Eigen::RowVector3d median = Eigen::RowVector3d::Zero();
  if (corners.empty()) return median;
  std::vector<double> column(corners.size());
  for (int k = 0; k < 3; ++k) {
    for (size_t i = 0; i < corners.size(); ++i) column[i] = V(corners[i], k);
    const auto middle = column.begin() + static_cast<std::ptrdiff_t>(column.size() / 2);
    std::nth_element(column.begin(), middle, column.end());
    median[k] = *middle;
  }
  return median;
}

VolumeFrame corner_median_frame(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F) {
  if (F.rows() == 0) return VolumeFrame{};
  const auto [lo, hi] = corner_box(V, F);
  return frame_of_box(lo, hi, median_of_corners(V, F));
}
}  // namespace detail

VolumeFrame volume_frame(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F) {
  detail::require_faces_in_range(F, V.rows(), "volume_frame");
  return frame_of_corners(V, F);
}

double signed_volume(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F, const VolumeFrame& frame) {
  detail::require_faces_in_range(F, V.rows(), "signed_volume");
  return detail::volume_sum(V, F, frame) / 6.0;
}

double signed_volume(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F) {
  detail::require_faces_in_range(F, V.rows(), "signed_volume");  // once (it took three passes over F)
  return detail::volume_in_units(V, F, frame_of_corners(V, F));
}

Eigen::MatrixX3d signed_volume_gradient(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F) {
  Eigen::MatrixX3d G(V.rows(), 3);
  signed_volume_gradient(V, F, G);
  return G;
}

void signed_volume_gradient(const Eigen::Ref<const Eigen::MatrixX3d>& V, const Eigen::MatrixX3i& F, Eigen::Ref<Eigen::MatrixX3d> G) {
  detail::require_faces_in_range(F, V.rows(), "signed_volume_gradient");
  detail::require_rows(G.rows(), V.rows(), "signed_volume_gradient", "G", "one row per position");
  const VolumeFrame frame = frame_of_corners(V, F);
  const double length = 1 / frame.scale;  // exact: the frame's units back to V's (twice, for an area)
  G.setZero();
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = (V.row(F(f, 0)) - frame.origin) * frame.scale, b = (V.row(F(f, 1)) - frame.origin) * frame.scale,
                          c = (V.row(F(f, 2)) - frame.origin) * frame.scale;
    G.row(F(f, 0)) += b.cross(c) / 6 * length * length;
    G.row(F(f, 1)) += c.cross(a) / 6 * length * length;
    G.row(F(f, 2)) += a.cross(b) / 6 * length * length;
  }
}

Mesh subdivide_midpoint(const Mesh& mesh) {
  detail::require_faces_in_range(mesh.F, mesh.V.rows(), "subdivide_midpoint");
  const std::vector<Edge> edges = unique_edges(mesh.F);
  const int n = mesh.vertex_count();
  Mesh out;
  out.V.resize(n + static_cast<Eigen::Index>(edges.size()), 3);
  out.V.topRows(n) = mesh.V;
  for (size_t e = 0; e < edges.size(); ++e)
    out.V.row(n + static_cast<Eigen::Index>(e)) = 0.5 * (mesh.V.row(edges[e][0]) + mesh.V.row(edges[e][1]));
  // The midpoint vertex of edge (a, b): its index in the sorted edge list, after the old vertices.
  auto mid = [&](int a, int b) {
    const Edge key{std::min(a, b), std::max(a, b)};
    return n + static_cast<int>(std::lower_bound(edges.begin(), edges.end(), key) - edges.begin());
  };
  out.F.resize(4 * mesh.F.rows(), 3);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    const int a = mesh.F(f, 0), b = mesh.F(f, 1), c = mesh.F(f, 2);
    const int ab = mid(a, b), bc = mid(b, c), ca = mid(c, a);
    out.F.row(4 * f + 0) << a, ab, ca;
    out.F.row(4 * f + 1) << ab, b, bc;
    out.F.row(4 * f + 2) << ca, bc, c;
    out.F.row(4 * f + 3) << ab, bc, ca;
  }
  return out;
}

std::uint64_t mesh_fingerprint(const Mesh& mesh) {
  // FNV-1a over the sizes and the bytes of V and F.
  std::uint64_t h = 14695981039346656037ull;
  const auto mix = [&h](const void* data, size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t k = 0; k < bytes; ++k) h = (h ^ p[k]) * 1099511628211ull;
  };
  const Eigen::Index sizes[2] = {mesh.V.rows(), mesh.F.rows()};
  mix(sizes, sizeof sizes);
  mix(mesh.V.data(), static_cast<size_t>(mesh.V.size()) * sizeof(double));
  mix(mesh.F.data(), static_cast<size_t>(mesh.F.size()) * sizeof(int));
  return h == 0 ? 1 : h;
}

double bounding_box_diagonal(const Eigen::MatrixX3d& V) {
  if (V.rows() == 0) return 0;
  return (V.colwise().maxCoeff() - V.colwise().minCoeff()).norm();
}

ClosedSurfaceCheck check_closed(const Mesh& mesh) {
  detail::require_faces_in_range(mesh.F, mesh.V.rows(), "check_closed");  // (a bad index read as boundary edges)
  // Undirected key of each directed edge, and whether it runs from the smaller index.
  std::vector<std::pair<Edge, bool>> half;
  half.reserve(static_cast<size_t>(mesh.F.rows()) * 3);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.F(f, k), b = mesh.F(f, (k + 1) % 3);
      half.push_back({{std::min(a, b), std::max(a, b)}, a < b});
    }
  std::sort(half.begin(), half.end());
  int boundary = 0, non_manifold = 0, same_direction = 0;
  Edge example{-1, -1}, same_example{-1, -1};
  for (size_t i = 0; i < half.size();) {
    size_t j = i;
    while (j < half.size() && half[j].first == half[i].first) ++j;
    if (j - i != 2) {
      (j - i == 1 ? boundary : non_manifold)++;
      if (example[0] < 0) example = half[i].first;
    } else if (half[i].second == half[i + 1].second) {  // both faces traverse it the same way
      ++same_direction;
      if (same_example[0] < 0) same_example = half[i].first;
    }
    i = j;
  }
  ClosedSurfaceCheck check;
  if (boundary == 0 && non_manifold == 0) {
    if (same_direction == 0) return check;
    std::ostringstream s;
    s << same_direction << " edges are traversed in the same direction by both their faces (e.g. edge ("
      << same_example[0] << ", " << same_example[1] << ")): the enclosed volume is not defined; reorient the faces (skelarap convert --orient)";
    check.requirement = "a consistently oriented closed mesh";
    check.problem = s.str();
    return check;
  }
  std::ostringstream s;
  s << "this one has " << boundary << " boundary edges and " << non_manifold << " non-manifold edges (e.g. edge ("
    << example[0] << ", " << example[1] << ")): ";
  if (boundary > 0) s << "an open surface encloses no volume";
  else s << "a surface with edges of more than two faces encloses no defined volume";
  // An exporter's repeated triangle (a closed mesh with each of its edges doubled) is
  // a common cause of non-manifold edges: name one.
  if (non_manifold > 0) {
    std::vector<int> all_faces(static_cast<size_t>(mesh.F.rows()));
    std::iota(all_faces.begin(), all_faces.end(), 0);
    const std::vector<std::pair<int, int>> repeated = detail::duplicate_faces(mesh.F, all_faces);
    if (!repeated.empty()) {
      const auto [face, original] = *std::min_element(repeated.begin(), repeated.end());  // the earliest repeat
      s << "; " << repeated.size() << (repeated.size() == 1 ? " face duplicates" : " faces duplicate")
        << " another (face " << face << " duplicates face " << original << "): remove the duplicate faces";
    }
  }
  check.requirement = "a closed mesh";
  check.problem = s.str();
  return check;
}

void require_closed(const Mesh& mesh, const std::string& purpose) {
  const ClosedSurfaceCheck check = check_closed(mesh);
  if (!check.closed()) throw MeshError(purpose + " needs " + check.requirement + ", but " + check.problem);
}

bool encloses_no_volume(double volume, double bounding_box_diagonal) {
  // (Divided, not d³: coordinates up to kMaxCoordinate would overflow it.)
  const double d = bounding_box_diagonal, relative = std::abs(volume) / d / d / d;
  return !(relative > 1e-12) || !std::isfinite(volume);
}

std::vector<Eigen::MatrixX3i> faces_by_component(const Mesh& mesh) {
  const Components parts = connected_components(static_cast<int>(mesh.V.rows()), mesh.F);
  std::vector<std::vector<int>> faces_of(static_cast<size_t>(parts.count));
  for (int f = 0; f < mesh.F.rows(); ++f) faces_of[static_cast<size_t>(parts.of_vertex[mesh.F(f, 0)])].push_back(f);
  std::vector<Eigen::MatrixX3i> out;
  for (const std::vector<int>& faces : faces_of) {
    if (faces.empty()) continue;
    Eigen::MatrixX3i F(static_cast<Eigen::Index>(faces.size()), 3);
    for (size_t k = 0; k < faces.size(); ++k) F.row(static_cast<Eigen::Index>(k)) = mesh.F.row(faces[k]);
    out.push_back(std::move(F));
  }
  return out;
}

std::string why_no_volume(const Mesh& mesh) {
  const double diagonal = bounding_box_diagonal(mesh.V);
  int outward = -1, inward = -1;  // the largest part of each sign, by a vertex of it
  double most_out = 0, most_in = 0;
  int own_size = -1;  // a part that encloses a volume for its own size, not the mesh's
  double own_volume = 0;
  for (const Eigen::MatrixX3i& F : faces_by_component(mesh)) {
    const double volume = signed_volume(mesh.V, F);  // (in the part's own frame: all its digits)
    if (encloses_no_volume(volume, diagonal)) {
      const auto [lo, hi] = corner_box(mesh.V, F);
      if (own_size < 0 && !encloses_no_volume(volume, (hi - lo).norm())) own_size = F(0, 0), own_volume = volume;
      continue;
    }
    if (volume > most_out) most_out = volume, outward = F(0, 0);
    if (volume < most_in) most_in = volume, inward = F(0, 0);
  }
  // Parts far apart for their size (a small body and a prop 1e5 sizes away): the sum
  // over the whole mesh has lost the volume's digits, which is no flat surface.
  if (own_size >= 0 && (outward < 0 || inward < 0)) {
    std::ostringstream s;
    s << "its parts lie too far apart for their size: the mesh's box is " << diagonal << " across, and a volume below "
      << "1e-12 of that cubed is round-off for one sum over the whole mesh (the part of vertex " << own_size
      << " encloses " << own_volume << " on its own); move the parts closer, or deform them as separate meshes";
    return s.str();
  }
  if (outward < 0 || inward < 0) return "it is flat or collapsed";
  std::ostringstream s;
  s << "its parts enclose volumes of opposite signs that cancel (the part of vertex " << outward << ": " << most_out
    << ", the part of vertex " << inward << ": " << most_in << "): one is inside out; reorient its faces (skelarap convert --orient)";
  return s.str();
}

void validate_mesh(const Mesh& mesh, const std::string& what) {
  if (mesh.V.rows() == 0) throw InvalidInput(what + ": the mesh has no vertices");
  if (mesh.F.rows() == 0) throw InvalidInput(what + ": the mesh has no faces");
  for (Eigen::Index v = 0; v < mesh.V.rows(); ++v)
    if (!mesh.V.row(v).allFinite()) {
      std::ostringstream s;
      s << what << ": vertex " << v << " has a non-finite coordinate (" << mesh.V(v, 0) << ", "
        << mesh.V(v, 1) << ", " << mesh.V(v, 2) << ")";
      throw InvalidInput(s.str());
    }
  const int n = mesh.vertex_count();
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    for (int k = 0; k < 3; ++k)
      if (mesh.F(f, k) < 0 || mesh.F(f, k) >= n) {
        std::ostringstream s;
        s << what << ": face " << f << " has vertex index " << mesh.F(f, k) << " out of range [0, "
          << n << ")";
        throw InvalidInput(s.str());
      }
    if (mesh.F(f, 0) == mesh.F(f, 1) || mesh.F(f, 1) == mesh.F(f, 2) || mesh.F(f, 0) == mesh.F(f, 2)) {
      std::ostringstream s;
      s << what << ": face " << f << " repeats a vertex (" << mesh.F(f, 0) << ", " << mesh.F(f, 1)
        << ", " << mesh.F(f, 2) << ")";
      throw InvalidInput(s.str());
    }
  }
}

void validate_deformable_mesh(const Mesh& mesh, const std::string& what) {
  validate_mesh(mesh, what);
  for (Eigen::Index v = 0; v < mesh.V.rows(); ++v)
    if (mesh.V.row(v).cwiseAbs().maxCoeff() > kMaxCoordinate)
      throw InvalidInput(what + ": vertex " + std::to_string(v) + " has a coordinate beyond ±1e100, too large to deform in double precision");
  // Every corner at one point: no edge has a length to keep, no face a normal (the
  // deformation would run and write a shape of nothing, its edge error 0 for want of edges).
  const Eigen::RowVector3d first = mesh.V.row(mesh.F(0, 0));
  bool one_point = true;
  for (Eigen::Index f = 0; f < mesh.F.rows() && one_point; ++f)
    for (int k = 0; k < 3; ++k) one_point = one_point && mesh.V.row(mesh.F(f, k)) == first;
  if (one_point) {
    std::ostringstream s;
    s << what << ": every corner of its faces is at one point (" << first(0) << ", " << first(1) << ", " << first(2)
      << "): the mesh is collapsed, with no edge length or shape to keep";
    throw InvalidInput(s.str());
  }
}

}  // namespace skelarap
