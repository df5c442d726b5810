#include "detail/implicit_mesher.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <limits>
#include <numbers>
#include <queue>
#include <tuple>
#include <unordered_map>
#include <utility>

namespace skelarap::detail {

// ---------------------------------------------------------------------------
// Capsule union
// ---------------------------------------------------------------------------

namespace {

double capsule_distance(const Capsule& c, const Eigen::Vector3d& p, Eigen::Vector3d* gradient) {
  const Eigen::Vector3d ab = c.b - c.a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - c.a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  const Eigen::Vector3d d = p - (c.a + t * ab);
  const double dist = d.norm();
  if (gradient) *gradient = dist > 0 ? Eigen::Vector3d(d / dist) : Eigen::Vector3d::Zero();
  return dist - c.radius;
}

}  // namespace

CapsuleUnion::CapsuleUnion(std::vector<Capsule> capsules, double blend)
    : capsules_(std::move(capsules)), blend_(std::max(0.0, blend)) {
  if (capsules_.empty()) throw InvalidInput("CapsuleUnion: no capsules");
}

double CapsuleUnion::operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
  Eigen::Vector3d g, gi;
  double value = capsule_distance(capsules_[0], p, gradient ? &g : nullptr);
  for (size_t i = 1; i < capsules_.size(); ++i) {
    const double d = capsule_distance(capsules_[i], p, gradient ? &gi : nullptr);
    // Polynomial smooth minimum (h = weight of `value`). At this h the derivative of the
    // blend term cancels, so ∇smin = h ∇value + (1 - h) ∇d exactly.
    const double h = blend_ > 0 ? std::clamp(0.5 + 0.5 * (d - value) / blend_, 0.0, 1.0)
                                : (value < d ? 1.0 : 0.0);
    value = d + h * (value - d) - blend_ * h * (1 - h);
    if (gradient) g = h * g + (1 - h) * gi;
  }
  if (gradient) *gradient = g;
  return value;
}

Eigen::Vector3d CapsuleUnion::bounds_min() const {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  for (const Capsule& c : capsules_)
    lo = lo.cwiseMin(c.a.cwiseMin(c.b) - Eigen::Vector3d::Constant(c.radius + blend_ / 4));
  return lo;
}

Eigen::Vector3d CapsuleUnion::bounds_max() const {
  Eigen::Vector3d hi = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  for (const Capsule& c : capsules_)
    hi = hi.cwiseMax(c.a.cwiseMax(c.b) + Eigen::Vector3d::Constant(c.radius + blend_ / 4));
  return hi;
}

// ---------------------------------------------------------------------------
// Mesher
// ---------------------------------------------------------------------------

namespace {

using Tri = std::array<int, 3>;

/// The mesh while it is being built and cleaned (cheap to edit).
struct WorkMesh {
  std::vector<Eigen::Vector3d> V;
  std::vector<Tri> F;
};

/// Newton steps along the gradient onto {f = 0}. Each step is capped at `max_step`
/// so that a weak gradient (deep in a blend) cannot throw the point away.
Eigen::Vector3d project(const ImplicitFunction& f, Eigen::Vector3d p, double max_step) {
  for (int iteration = 0; iteration < 5; ++iteration) {
    Eigen::Vector3d g;
    const double value = f(p, &g);
    const double g2 = g.squaredNorm();
    if (std::abs(value) < 1e-12 || g2 < 1e-12) break;
    Eigen::Vector3d step = value / g2 * g;
    const double length = step.norm();
    if (length > max_step) step *= max_step / length;
    p -= step;
  }
  return p;
}

Eigen::Vector3d normal_of(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  return (b - a).cross(c - a);
}

/// Smallest interior angle of a triangle, in radians (atan2 stays accurate near 0 and π).
double min_angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  auto angle = [](const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
    return std::atan2(u.cross(v).norm(), u.dot(v));
  };
  return std::min({angle(b - a, c - a), angle(c - b, a - b), angle(a - c, b - c)});
}

bool has_vertex(const Tri& t, int v) { return t[0] == v || t[1] == v || t[2] == v; }

std::uint64_t edge_key(int a, int b, std::uint64_t vertex_count) {
  if (a > b) std::swap(a, b);
  return static_cast<std::uint64_t>(a) * vertex_count + static_cast<std::uint64_t>(b);
}

// --- marching tetrahedra ----------------------------------------------------

// Cube corners are numbered by bits x = 1, y = 2, z = 4. The cube is split into 6
// tetrahedra around its main diagonal 0-7: (0, a, a|b, 7) for each ordering (a, b, c)
// of the axes, with the last two corners swapped for odd orderings so that every
// tetrahedron is positively oriented. Adjacent cubes then split their shared face
// along the same diagonal (Freudenthal triangulation), so the surface has no cracks.
constexpr std::array<std::array<int, 4>, 6> kCubeTets = {{
    {0, 1, 3, 7},  // x y z
    {0, 2, 7, 3},  // y x z (odd)
    {0, 1, 7, 5},  // x z y (odd)
    {0, 4, 5, 7},  // z x y
    {0, 2, 6, 7},  // y z x
    {0, 4, 7, 6},  // z y x (odd)
}};

// For a positively oriented tetrahedron (v0, v1, v2, v3) and an even permutation
// (i, j, k, l) of it, the triangle (p_ij, p_ik, p_il) of the crossings on the edges
// from v_i faces away from v_i, and the quad (p_ik, p_il, p_jl, p_jk) separating
// {v_i, v_j} from {v_k, v_l} faces towards {v_k, v_l}.
constexpr std::array<std::array<int, 4>, 4> kLoneCorner = {{
    {0, 1, 2, 3}, {1, 0, 3, 2}, {2, 0, 1, 3}, {3, 0, 2, 1}}};

/// Even permutation (i, j, k, l) with {i, j} = the corners set in a two-bit mask.
std::array<int, 4> pair_permutation(int mask) {
  switch (mask) {
    case 0b0011: return {0, 1, 2, 3};
    case 0b0101: return {0, 2, 3, 1};
    case 0b1001: return {0, 3, 1, 2};
    case 0b0110: return {1, 2, 0, 3};
    case 0b1010: return {1, 3, 2, 0};
    default: return {2, 3, 0, 1};  // 0b1100
  }
}

WorkMesh marching_tetrahedra(const ImplicitFunction& f, const Eigen::Vector3d& box_lo,
                             const Eigen::Vector3d& box_hi, double cell) {
  // One spare cell on each side, so that the outermost grid vertices are outside.
  const Eigen::Vector3d lo = box_lo - Eigen::Vector3d::Constant(cell);
  std::array<int, 3> n{};
  for (int k = 0; k < 3; ++k) n[k] = static_cast<int>(std::ceil((box_hi[k] - lo[k]) / cell)) + 2;
  const std::int64_t nx = n[0], ny = n[1], nz = n[2], total = nx * ny * nz;
  auto grid_id = [&](std::int64_t i, std::int64_t j, std::int64_t k) { return i + nx * (j + ny * k); };
  auto grid_point = [&](std::int64_t id) {
    return Eigen::Vector3d(lo + cell * Eigen::Vector3d(double(id % nx), double((id / nx) % ny),
                                                      double(id / (nx * ny))));
  };

  // Grid values, pushed at least `snap` away from zero (keeping their sign). Every
  // crossing then sits at least snap / |f_a - f_b| of an edge away from both grid
  // vertices, i.e. >= 0.05 / sqrt(3) for a 1-Lipschitz field (distances and their smooth
  // minimum): no coincident or nearly coincident surface vertices. As the
  // crossings are still exact for the (modified) piecewise-linear field, each piece stays
  // a planar polygon with the right orientation; the projection later removes the offset.
  const double snap = 0.05 * cell;
  std::vector<double> value(static_cast<size_t>(total));
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::int64_t id = grid_id(i, j, k);
        double v = f(grid_point(id), nullptr);
        const bool boundary = i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
        if (boundary && v <= 0)
          throw InvalidInput("mesh_implicit: the surface is not inside the given box");
        if (std::abs(v) < snap) v = v < 0 ? -snap : snap;
        value[static_cast<size_t>(id)] = v;
      }

  WorkMesh mesh;
  // Surface vertices are keyed by their grid edge, so neighbouring tetrahedra share them.
  std::unordered_map<std::uint64_t, int> vertex_of_edge;
  vertex_of_edge.reserve(static_cast<size_t>(total) / 4);
  auto crossing = [&](std::int64_t a, std::int64_t b) {
    if (a > b) std::swap(a, b);
    const auto [it, inserted] = vertex_of_edge.try_emplace(
        static_cast<std::uint64_t>(a) * static_cast<std::uint64_t>(total) + static_cast<std::uint64_t>(b),
        static_cast<int>(mesh.V.size()));
    if (inserted) {
      const double va = value[static_cast<size_t>(a)], vb = value[static_cast<size_t>(b)];
      const double t = va / (va - vb);  // the signs differ, so 0 < t < 1
      const Eigen::Vector3d pa = grid_point(a), pb = grid_point(b);
      mesh.V.push_back(pa + t * (pb - pa));
    }
    return it->second;
  };

  for (std::int64_t k = 0; k + 1 < nz; ++k)
    for (std::int64_t j = 0; j + 1 < ny; ++j)
      for (std::int64_t i = 0; i + 1 < nx; ++i) {
        std::array<std::int64_t, 8> corner{};
        int inside_corners = 0;
        for (int c = 0; c < 8; ++c) {
          corner[c] = grid_id(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
          inside_corners += value[static_cast<size_t>(corner[c])] < 0;
        }
        if (inside_corners == 0 || inside_corners == 8) continue;

        for (const auto& tet : kCubeTets) {
          std::array<std::int64_t, 4> v{};
          int mask = 0;
          for (int c = 0; c < 4; ++c) {
            v[c] = corner[tet[c]];
            if (value[static_cast<size_t>(v[c])] < 0) mask |= 1 << c;
          }
          const int inside = std::popcount(static_cast<unsigned>(mask));
          if (inside == 0 || inside == 4) continue;
          if (inside == 1 || inside == 3) {
            // The odd corner out: the inside one, or the outside one.
            const int lone_mask = inside == 1 ? mask : (~mask & 0xF);
            const auto& p = kLoneCorner[std::countr_zero(static_cast<unsigned>(lone_mask))];
            const int a = crossing(v[p[0]], v[p[1]]), b = crossing(v[p[0]], v[p[2]]),
                      c = crossing(v[p[0]], v[p[3]]);
            // The triangle faces away from the lone corner: outward iff that corner is inside.
            if (inside == 1) mesh.F.push_back({a, b, c});
            else mesh.F.push_back({a, c, b});
          } else {
            const auto p = pair_permutation(mask);
            const std::array<int, 4> q = {crossing(v[p[0]], v[p[2]]), crossing(v[p[0]], v[p[3]]),
                                          crossing(v[p[1]], v[p[3]]), crossing(v[p[1]], v[p[2]])};
            // Split the (planar, convex) quad along its shorter diagonal.
            if ((mesh.V[q[0]] - mesh.V[q[2]]).squaredNorm() <= (mesh.V[q[1]] - mesh.V[q[3]]).squaredNorm()) {
              mesh.F.push_back({q[0], q[1], q[2]});
              mesh.F.push_back({q[0], q[2], q[3]});
            } else {
              mesh.F.push_back({q[1], q[2], q[3]});
              mesh.F.push_back({q[1], q[3], q[0]});
            }
          }
        }
      }
  return mesh;
}

// --- clean-up ---------------------------------------------------------------

std::vector<std::vector<int>> faces_of_vertices(const WorkMesh& m) {
  std::vector<std::vector<int>> faces(m.V.size());
  for (size_t f = 0; f < m.F.size(); ++f)
    for (int v : m.F[f]) faces[static_cast<size_t>(v)].push_back(static_cast<int>(f));
  return faces;
}

/// Sorted neighbours of v, given the faces around it.
std::vector<int> one_ring(const WorkMesh& m, const std::vector<int>& faces, int v) {
  std::vector<int> ring;
  for (int f : faces)
    for (int u : m.F[static_cast<size_t>(f)])
      if (u != v) ring.push_back(u);
  std::sort(ring.begin(), ring.end());
  ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
  return ring;
}

/// Drops dead faces and the vertices no face uses any more.
void compact(WorkMesh& m, const std::vector<char>& dead_face) {
  std::vector<Tri> faces;
  std::vector<int> remap(m.V.size(), -1);
  for (size_t f = 0; f < m.F.size(); ++f)
    if (!dead_face[f]) {
      faces.push_back(m.F[f]);
      for (int v : m.F[f]) remap[static_cast<size_t>(v)] = 0;
    }
  std::vector<Eigen::Vector3d> vertices;
  for (size_t v = 0; v < m.V.size(); ++v)
    if (remap[v] == 0) {
      remap[v] = static_cast<int>(vertices.size());
      vertices.push_back(m.V[v]);
    }
  for (Tri& t : faces)
    for (int& v : t) v = remap[static_cast<size_t>(v)];
  m.V = std::move(vertices);
  m.F = std::move(faces);
}

/// Collapses every edge shorter than `min_length`, shortest first (a min-heap, so
/// the edges a collapse shortens are handled in turn). The merged vertex goes to the
/// projected midpoint. A collapse is refused when it would change the topology (link
/// condition), leave a vertex with two faces, tilt a surrounding face by more than
/// 60 degrees, or create an edge longer than `max_length`.
int collapse_short_edges(WorkMesh& m, const ImplicitFunction& f, double min_length,
                         double max_length, double max_step) {
  auto vertex_faces = faces_of_vertices(m);
  std::vector<char> dead(m.F.size(), 0);

  struct Candidate {
    double length;
    int a, b;
    bool operator>(const Candidate& o) const { return std::tie(length, a, b) > std::tie(o.length, o.a, o.b); }
  };
  std::priority_queue<Candidate, std::vector<Candidate>, std::greater<>> queue;
  auto offer = [&](int a, int b) {
    if (a > b) std::swap(a, b);
    const double length = (m.V[a] - m.V[b]).norm();
    if (length < min_length) queue.push({length, a, b});
  };
  for (const Tri& t : m.F)
    for (int k = 0; k < 3; ++k)
      if (t[k] < t[(k + 1) % 3]) offer(t[k], t[(k + 1) % 3]);  // each edge once

  auto remove_face = [&](int v, int g) {
    auto& faces = vertex_faces[v];
    faces.erase(std::find(faces.begin(), faces.end(), g));
  };

  int collapsed = 0;
  while (!queue.empty()) {
    const Candidate e = queue.top();
    queue.pop();
    const int a = e.a, b = e.b;
    // Stale entry: a vertex was merged away, or the edge moved since it was queued
    // (the length is recomputed by the same expression, so equality is exact).
    if (vertex_faces[a].empty() || vertex_faces[b].empty() || (m.V[a] - m.V[b]).norm() != e.length) continue;
    const auto& faces_a = vertex_faces[a];
    const auto& faces_b = vertex_faces[b];
    std::array<int, 2> shared{};
    int shared_count = 0;
    for (int g : faces_a)
      if (has_vertex(m.F[g], b)) {
        if (shared_count < 2) shared[shared_count] = g;
        ++shared_count;
      }
    if (shared_count != 2) continue;  // not an edge any more
    const auto ring_a = one_ring(m, faces_a, a), ring_b = one_ring(m, faces_b, b);
    std::vector<int> common;
    std::set_intersection(ring_a.begin(), ring_a.end(), ring_b.begin(), ring_b.end(),
                          std::back_inserter(common));
    if (common.size() != 2) continue;  // link condition
    if (vertex_faces[common[0]].size() <= 3 || vertex_faces[common[1]].size() <= 3) continue;

    const Eigen::Vector3d p = project(f, 0.5 * (m.V[a] + m.V[b]), max_step);
    bool ok = true;
    for (const auto* faces : {&faces_a, &faces_b}) {
      for (int g : *faces) {
        if (g == shared[0] || g == shared[1]) continue;
        std::array<Eigen::Vector3d, 3> corners;
        for (int k = 0; k < 3; ++k) {
          const int v = m.F[g][k];
          corners[k] = (v == a || v == b) ? p : m.V[v];
          if (v != a && v != b && (m.V[v] - p).norm() > max_length) ok = false;
        }
        const Eigen::Vector3d before = normal_of(m.V[m.F[g][0]], m.V[m.F[g][1]], m.V[m.F[g][2]]);
        const Eigen::Vector3d after = normal_of(corners[0], corners[1], corners[2]);
        if (after.dot(before) <= 0.5 * after.norm() * before.norm()) ok = false;
      }
      if (!ok) break;
    }
    if (!ok) continue;

    // Merge b into a: b's faces move to a, the two faces of the edge disappear.
    for (int g : shared) {
      dead[g] = 1;
      for (int v : m.F[g])
        if (v != b) remove_face(v, g);
    }
    for (int g : vertex_faces[b]) {
      if (dead[g]) continue;
      for (int& v : m.F[g])
        if (v == b) v = a;
      vertex_faces[a].push_back(g);
    }
    vertex_faces[b].clear();
    m.V[a] = p;
    ++collapsed;
    for (int v : one_ring(m, vertex_faces[a], a)) offer(a, v);
  }
  compact(m, dead);
  return collapsed;
}

/// Flips edges while that raises the smallest angle of their two triangles (Lawson's
/// criterion; it gives the Delaunay triangulation in the plane), but only between
/// nearly coplanar triangles so that the shape is kept. Each flip strictly raises the
/// sorted list of triangle minimum angles, so this terminates; `max_flips` is a guard.
int flip_edges(WorkMesh& m, int max_flips) {
  const auto n = static_cast<std::uint64_t>(m.V.size());
  // The two faces of every edge (a closed manifold has exactly two).
  std::unordered_map<std::uint64_t, std::array<int, 2>> faces_of_edge;
  faces_of_edge.reserve(m.F.size() * 2);
  std::vector<std::uint64_t> queue;
  for (size_t f = 0; f < m.F.size(); ++f)
    for (int k = 0; k < 3; ++k) {
      const std::uint64_t key = edge_key(m.F[f][k], m.F[f][(k + 1) % 3], n);
      auto [it, inserted] = faces_of_edge.try_emplace(key, std::array<int, 2>{static_cast<int>(f), -1});
      if (inserted) queue.push_back(key);
      else it->second[1] = static_cast<int>(f);
    }
  std::sort(queue.begin(), queue.end());
  std::reverse(queue.begin(), queue.end());  // popped from the back: ascending order

  const double cos_max_dihedral = std::cos(30.0 * std::numbers::pi / 180.0);
  int flips = 0;
  while (!queue.empty() && flips < max_flips) {
    const std::uint64_t key = queue.back();
    queue.pop_back();
    const auto it = faces_of_edge.find(key);
    if (it == faces_of_edge.end()) continue;  // flipped away meanwhile
    const auto [f1, f2] = it->second;
    if (f2 < 0) continue;
    // f1 = (a, b, c) and, consistently oriented, f2 = (b, a, d).
    const int u = static_cast<int>(key / n), w = static_cast<int>(key % n);
    auto on_edge = [&](int v) { return v == u || v == w; };
    int k = 0;
    while (!(on_edge(m.F[f1][k]) && on_edge(m.F[f1][(k + 1) % 3]))) ++k;
    const int a = m.F[f1][k], b = m.F[f1][(k + 1) % 3], c = m.F[f1][(k + 2) % 3];
    int d = -1;
    for (int v : m.F[f2])
      if (v != a && v != b) d = v;
    if (d < 0 || c == d || faces_of_edge.count(edge_key(c, d, n))) continue;

    const Eigen::Vector3d &pa = m.V[a], &pb = m.V[b], &pc = m.V[c], &pd = m.V[d];
    const Eigen::Vector3d n1 = normal_of(pa, pb, pc).normalized(), n2 = normal_of(pb, pa, pd).normalized();
    if (n1.dot(n2) < cos_max_dihedral) continue;
    const Eigen::Vector3d mean = n1 + n2;
    if (normal_of(pa, pd, pc).dot(mean) <= 0 || normal_of(pd, pb, pc).dot(mean) <= 0) continue;
    const double before = std::min(min_angle(pa, pb, pc), min_angle(pb, pa, pd));
    const double after = std::min(min_angle(pa, pd, pc), min_angle(pd, pb, pc));
    if (after <= before + 1e-6) continue;

    // (a, b, c) + (b, a, d) -> (a, d, c) + (d, b, c); edges b-c and a-d change face.
    m.F[f1] = {a, d, c};
    m.F[f2] = {d, b, c};
    faces_of_edge.erase(it);
    faces_of_edge.emplace(edge_key(c, d, n), std::array<int, 2>{f1, f2});
    for (auto& g : faces_of_edge.at(edge_key(b, c, n)))
      if (g == f1) g = f2;
    for (auto& g : faces_of_edge.at(edge_key(a, d, n)))
      if (g == f2) g = f1;
    for (const std::uint64_t side : {edge_key(a, c, n), edge_key(c, b, n), edge_key(b, d, n), edge_key(d, a, n)})
      queue.push_back(side);
    ++flips;
  }
  return flips;
}

/// One Jacobi step of tangential Laplacian smoothing: every vertex moves by `lambda`
/// towards the centroid of its neighbours within its tangent plane (the normal is the
/// field's gradient), and is then projected back onto {f = 0}.
void relax(WorkMesh& m, const ImplicitFunction& f, double lambda, double max_step) {
  std::vector<std::vector<int>> neighbours(m.V.size());
  for (const Tri& t : m.F)
    for (int k = 0; k < 3; ++k) neighbours[t[k]].push_back(t[(k + 1) % 3]);  // each edge both ways
  std::vector<Eigen::Vector3d> moved(m.V.size());
  for (size_t v = 0; v < m.V.size(); ++v) {
    const Eigen::Vector3d& p = m.V[v];
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int u : neighbours[v]) centroid += m.V[u];
    centroid /= static_cast<double>(neighbours[v].size());
    Eigen::Vector3d g;
    f(p, &g);
    Eigen::Vector3d step = centroid - p;
    if (g.squaredNorm() > 0) step -= step.dot(g) / g.squaredNorm() * g;
    moved[v] = project(f, p + lambda * step, max_step);
  }
  m.V = std::move(moved);
}

}  // namespace

Mesh mesh_implicit(const ImplicitFunction& f, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                   const ImplicitMeshOptions& options) {
  const double cell = options.cell;
  if (!(cell > 0) || !((hi - lo).array() > 0).all())
    throw InvalidInput("mesh_implicit: the cell size and the box must be positive");
  WorkMesh m = marching_tetrahedra(f, lo, hi, cell);

  // Slivers and tiny triangles of marching tetrahedra have a short edge: collapse it.
  collapse_short_edges(m, f, options.collapse_ratio * cell, 1.5 * cell, cell);
  for (auto& p : m.V) p = project(f, p, cell);
  // Flat "caps" (an angle near 180 degrees) have no short edge: flips fix them,
  // relaxation evens out the rest.
  const int max_flips = 10 * static_cast<int>(m.F.size());
  for (int round = 0; round < options.relax_rounds; ++round) {
    flip_edges(m, max_flips);
    relax(m, f, 0.5, cell);
  }
  flip_edges(m, max_flips);

  Mesh out;
  out.V.resize(static_cast<Eigen::Index>(m.V.size()), 3);
  for (size_t v = 0; v < m.V.size(); ++v) out.V.row(static_cast<Eigen::Index>(v)) = m.V[v].transpose();
  out.F.resize(static_cast<Eigen::Index>(m.F.size()), 3);
  for (size_t t = 0; t < m.F.size(); ++t)
    out.F.row(static_cast<Eigen::Index>(t)) << m.F[t][0], m.F[t][1], m.F[t][2];
  return out;
}

}  // namespace skelarap::detail
