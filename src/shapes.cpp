#include <skelarap/errors.h>
#include <skelarap/shapes.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <iomanip>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

namespace skelarap {
namespace {

// The checks of the parameters (shapes.h gives the ranges): a negative count made
// out-of-range faces, a zero or NaN size degenerate or NaN vertices.
void require_size(const char* shape, const char* name, double value) {
  if (value > 0 && std::isfinite(value)) return;
  std::ostringstream s;  // (std::to_string writes -1 as -1.000000)
  s << shape << ": " << name << " must be a finite number > 0, got " << value;
  throw InvalidInput(s.str());
}

void require_at_least(const char* shape, const char* name, int value, int least, const char* why) {
  if (value < least)
    throw InvalidInput(std::string(shape) + ": " + name + " must be at least " + std::to_string(least) + " (" + why +
                       "), got " + std::to_string(value));
}

// Face and vertex indices are ints: larger counts would wrap around. The count is
// computed in double by the callers: in long long, 2 segments (2 cap_rings + rings) with
// both at INT_MAX overflowed too (and came out as bad_alloc).
void require_face_count(const char* shape, const std::string& parameters, double faces) {
  if (faces > std::numeric_limits<int>::max()) {
    std::ostringstream s;
    s << shape << ": " << parameters << " give " << std::fixed << std::setprecision(0) << faces << " faces, more than the " << std::numeric_limits<int>::max()
      << " an int index addresses";
    throw InvalidInput(s.str());
  }
}

// Closed surface of revolution about +z from a profile of (z, r) that starts and
// ends at a pole (r = 0). Faces point outward.
Mesh revolve(const std::vector<std::pair<double, double>>& profile, int segments) {
  const int rings = static_cast<int>(profile.size()) - 2;  // rings between the two poles
  Mesh m;
  m.V.resize(2 + rings * segments, 3);
  m.V.row(0) << 0, 0, profile.front().first;
  for (int r = 0; r < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      const double t = 2 * std::numbers::pi * s / segments;
      const auto [z, rad] = profile[r + 1];
      m.V.row(1 + r * segments + s) << rad * std::cos(t), rad * std::sin(t), z;
    }
  const int top = 1 + rings * segments;
  m.V.row(top) << 0, 0, profile.back().first;
  std::vector<Eigen::Vector3i> faces;
  auto ring = [&](int r, int s) { return 1 + r * segments + (s % segments); };
  for (int s = 0; s < segments; ++s) faces.emplace_back(0, ring(0, s + 1), ring(0, s));
  for (int r = 0; r + 1 < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      faces.emplace_back(ring(r, s), ring(r, s + 1), ring(r + 1, s + 1));
      faces.emplace_back(ring(r, s), ring(r + 1, s + 1), ring(r + 1, s));
    }
  for (int s = 0; s < segments; ++s) faces.emplace_back(top, ring(rings - 1, s), ring(rings - 1, s + 1));
  m.F.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f) m.F.row(static_cast<Eigen::Index>(f)) = faces[f].transpose();
  return m;
}

}  // namespace

Mesh make_capsule(double radius, double length, int segments, int rings) {
  require_size("make_capsule", "radius", radius);
  require_size("make_capsule", "length", length);  // 0 would stack the cylinder's rings on one another
  require_at_least("make_capsule", "segments", segments, 3, "around the axis");
  require_at_least("make_capsule", "rings", rings, 1, "along the cylinder");
  const int cap_rings = std::max(2, segments / 4);
  require_face_count("make_capsule", "segments = " + std::to_string(segments) + " and rings = " + std::to_string(rings),
                     2.0 * segments * (2.0 * cap_rings + rings - 1));
  std::vector<std::pair<double, double>> profile;
  for (int i = 0; i <= cap_rings; ++i) {  // bottom hemisphere, pole first
    const double a = std::numbers::pi / 2 * (1.0 - double(i) / cap_rings);
    profile.emplace_back(-radius * std::sin(a), radius * std::cos(a));
  }
  for (int i = 1; i < rings; ++i) profile.emplace_back(length * i / rings, radius);
  for (int i = 0; i <= cap_rings; ++i) {  // top hemisphere, equator first
    const double a = std::numbers::pi / 2 * double(i) / cap_rings;
    profile.emplace_back(length + radius * std::sin(a), radius * std::cos(a));
  }
  return revolve(profile, segments);
}

Skeleton capsule_skeleton(double length) {
  require_size("capsule_skeleton", "length", length);  // the bone must not have zero length
  Skeleton s;
  s.joints.resize(2, 3);
  s.joints << 0, 0, 0, 0, 0, length;
  s.bones = {{0, 1}};
  return s;
}

Mesh make_sphere(double radius, int segments, int rings) {
  require_size("make_sphere", "radius", radius);
  require_at_least("make_sphere", "segments", segments, 3, "around the axis");
  require_at_least("make_sphere", "rings", rings, 2, "from pole to pole");
  require_face_count("make_sphere", "segments = " + std::to_string(segments) + " and rings = " + std::to_string(rings),
                     2.0 * segments * (rings - 1.0));
  std::vector<std::pair<double, double>> profile;
  for (int i = 0; i <= rings; ++i) {
    const double a = std::numbers::pi * double(i) / rings;
    profile.emplace_back(-radius * std::cos(a), radius * std::sin(a));
  }
  return revolve(profile, segments);
}

Mesh make_icosphere(double radius, int levels) {
  require_size("make_icosphere", "radius", radius);
  if (levels < 0 || levels > kMaxIcosphereLevels)  // 20 x 4^levels faces
    throw InvalidInput("make_icosphere: levels must be in [0, " + std::to_string(kMaxIcosphereLevels) +
                       "] (20 x 4^levels faces must fit an int index), got " + std::to_string(levels));
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                    {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                    {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (auto& p : v) p.normalize();
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      auto key = std::minmax(a, b);
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return midpoint[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> next;
    for (const auto& tri : f) {
      const int a = mid(tri[0], tri[1]), b = mid(tri[1], tri[2]), c = mid(tri[2], tri[0]);
      next.emplace_back(tri[0], a, c);
      next.emplace_back(tri[1], b, a);
      next.emplace_back(tri[2], c, b);
      next.emplace_back(a, b, c);
    }
    f.swap(next);
  }
  Mesh m;
  m.V.resize(static_cast<Eigen::Index>(v.size()), 3);
  for (size_t i = 0; i < v.size(); ++i) m.V.row(static_cast<Eigen::Index>(i)) = radius * v[i].transpose();
  m.F.resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i) m.F.row(static_cast<Eigen::Index>(i)) = f[i].transpose();
  return m;
}

Mesh make_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, int n) {
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(lo[k]) || !std::isfinite(hi[k]) || !(lo[k] < hi[k])) {
      std::ostringstream s;
      s << "make_box: min must be below max on every axis, both finite; axis " << k << " has " << lo[k] << " and "
        << hi[k];
      throw InvalidInput(s.str());
    }
  require_at_least("make_box", "n", n, 1, "quads along each edge");
  require_face_count("make_box", "n = " + std::to_string(n), 12.0 * n * n);
  // Six n x n patches with shared vertices welded by their integer grid coordinates.
  std::map<std::array<int, 3>, int> index;
  std::vector<Eigen::Vector3d> v;
  std::vector<Eigen::Vector3i> f;
  auto vertex = [&](std::array<int, 3> g) {
    auto it = index.find(g);
    if (it != index.end()) return it->second;
    Eigen::Vector3d p;
    for (int k = 0; k < 3; ++k) p[k] = lo[k] + (hi[k] - lo[k]) * g[k] / n;
    v.push_back(p);
    return index[g] = static_cast<int>(v.size()) - 1;
  };
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u = (axis + 1) % 3, w = (axis + 2) % 3;
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          auto at = [&](int a, int b) {
            std::array<int, 3> g{};
            g[axis] = side * n;
            g[u] = a;
            g[w] = b;
            return vertex(g);
          };
          int p00 = at(i, j), p10 = at(i + 1, j), p11 = at(i + 1, j + 1), p01 = at(i, j + 1);
          // (u, w, axis) is right-handed, so (u x w) = +axis: counter-clockwise on the + side.
          if (side == 1) {
            f.emplace_back(p00, p10, p11);
            f.emplace_back(p00, p11, p01);
          } else {
            f.emplace_back(p00, p11, p10);
            f.emplace_back(p00, p01, p11);
          }
        }
    }
  Mesh m;
  m.V.resize(static_cast<Eigen::Index>(v.size()), 3);
  for (size_t i = 0; i < v.size(); ++i) m.V.row(static_cast<Eigen::Index>(i)) = v[i].transpose();
  m.F.resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i) m.F.row(static_cast<Eigen::Index>(i)) = f[i].transpose();
  return m;
}

Mesh make_grid(int n) {
  require_at_least("make_grid", "n", n, 1, "quads along each side");
  require_face_count("make_grid", "n = " + std::to_string(n), 2.0 * n * n);
  Mesh m;
  m.V.resize((n + 1) * (n + 1), 3);
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) m.V.row(i * (n + 1) + j) << double(j) / n, double(i) / n, 0;
  m.F.resize(2 * n * n, 3);
  int k = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const int a = i * (n + 1) + j, b = a + 1, c = a + n + 2, d = a + n + 1;
      m.F.row(k++) << a, b, c;
      m.F.row(k++) << a, c, d;
    }
  return m;
}

}  // namespace skelarap
