// Tests of the procedural shapes: every closed shape must be a closed, manifold,
// outward-oriented surface with the volume it promises; the cactus (implicit
// surface meshed by marching tetrahedra) must also have well-shaped triangles and
// contain its skeleton.

#include <skelarap/errors.h>
#include <skelarap/shapes.h>

#include "detail/implicit_mesher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace skelarap {
namespace {

constexpr double kPi = std::numbers::pi;

Eigen::Vector3d corner(const Mesh& m, int f, int k) { return m.V.row(m.F(f, k)).transpose(); }

/// Number of faces around every undirected edge.
std::map<Edge, int> edge_face_counts(const Mesh& m) {
  std::map<Edge, int> count;
  for (int f = 0; f < m.face_count(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = m.F(f, k), b = m.F(f, (k + 1) % 3);
      ++count[{std::min(a, b), std::max(a, b)}];
    }
  return count;
}

int boundary_edge_count(const Mesh& m) {
  int boundary = 0;
  for (const auto& [edge, faces] : edge_face_counts(m)) boundary += faces == 1;
  return boundary;
}

/// Checks the mesh is a closed oriented 2-manifold: every edge has exactly two
/// faces that traverse it in opposite directions, and the faces around every vertex
/// form a single fan.
void expect_closed_manifold(const Mesh& m) {
  ASSERT_GT(m.face_count(), 0);
  int bad_edges = 0;
  for (const auto& [edge, faces] : edge_face_counts(m)) bad_edges += faces != 2;
  EXPECT_EQ(bad_edges, 0) << "edges without exactly two faces";

  std::set<std::pair<int, int>> directed;
  int repeated = 0;
  for (int f = 0; f < m.face_count(); ++f)
    for (int k = 0; k < 3; ++k) repeated += !directed.insert({m.F(f, k), m.F(f, (k + 1) % 3)}).second;
  EXPECT_EQ(repeated, 0) << "directed edges used twice (inconsistent orientation)";

  // Around vertex v each face (v, a, b) links a to b; a single fan is a single cycle.
  std::vector<std::map<int, int>> next(static_cast<size_t>(m.vertex_count()));
  for (int f = 0; f < m.face_count(); ++f)
    for (int k = 0; k < 3; ++k) next[m.F(f, k)][m.F(f, (k + 1) % 3)] = m.F(f, (k + 2) % 3);
  int bad_vertices = 0;
  for (const auto& fan : next) {
    if (fan.empty()) continue;
    size_t steps = 0;
    int at = fan.begin()->first;
    do {
      const auto it = fan.find(at);
      if (it == fan.end()) break;
      at = it->second;
      ++steps;
    } while (at != fan.begin()->first && steps <= fan.size());
    bad_vertices += at != fan.begin()->first || steps != fan.size();
  }
  EXPECT_EQ(bad_vertices, 0) << "vertices whose faces are not a single fan";
}

int euler_characteristic(const Mesh& m) {
  return m.vertex_count() - static_cast<int>(unique_edges(m.F).size()) + m.face_count();
}

struct AngleStats {
  double min_degrees = 180;
  double fraction_below_10 = 0;  ///< fraction of all triangle corners under 10 degrees
};

AngleStats angle_stats(const Mesh& m) {
  AngleStats s;
  int below = 0;
  for (int f = 0; f < m.face_count(); ++f)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d u = corner(m, f, (k + 1) % 3) - corner(m, f, k);
      const Eigen::Vector3d v = corner(m, f, (k + 2) % 3) - corner(m, f, k);
      const double degrees = std::atan2(u.cross(v).norm(), u.dot(v)) * 180 / kPi;
      s.min_degrees = std::min(s.min_degrees, degrees);
      below += degrees < 10;
    }
  s.fraction_below_10 = double(below) / (3.0 * m.face_count());
  return s;
}

/// Generalized winding number of the mesh around p (1 inside a closed outward mesh,
/// 0 outside), from the solid angles of the triangles (Van Oosterom & Strackee).
double winding_number(const Mesh& m, const Eigen::Vector3d& p) {
  double sum = 0;
  for (int f = 0; f < m.face_count(); ++f) {
    const Eigen::Vector3d a = corner(m, f, 0) - p, b = corner(m, f, 1) - p, c = corner(m, f, 2) - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double numerator = a.dot(b.cross(c));
    const double denominator = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    sum += 2 * std::atan2(numerator, denominator);
  }
  return sum / (4 * kPi);
}

/// Monte-Carlo volume of {field < 0} in its bounding box (fixed seed: deterministic).
double monte_carlo_volume(const detail::CapsuleUnion& field, int samples) {
  const Eigen::Vector3d lo = field.bounds_min(), hi = field.bounds_max();
  std::mt19937 rng(20240517);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int inside = 0;
  for (int i = 0; i < samples; ++i) {
    const Eigen::Vector3d p(lo.x() + unit(rng) * (hi.x() - lo.x()), lo.y() + unit(rng) * (hi.y() - lo.y()),
                            lo.z() + unit(rng) * (hi.z() - lo.z()));
    inside += field(p) < 0;
  }
  return (hi - lo).prod() * inside / samples;
}

// ---------------------------------------------------------------------------
// Cactus
// ---------------------------------------------------------------------------

/// The default cactus is used by several tests; build it once.
const Mesh& default_cactus() {
  static const Mesh mesh = make_cactus();
  return mesh;
}

TEST(ShapesCactus, IsClosedManifoldSphere) {
  const Mesh& m = default_cactus();
  expect_closed_manifold(m);
  EXPECT_EQ(euler_characteristic(m), 2);  // genus 0: the arms do not touch the trunk
}

TEST(ShapesCactus, IsOneComponent) {
  const Mesh& m = default_cactus();
  EXPECT_EQ(connected_components(m.vertex_count(), m.F).count, 1);
}

TEST(ShapesCactus, DefaultSizeIsAFewThousandVertices) {
  const Mesh& m = default_cactus();
  EXPECT_GE(m.vertex_count(), 2000);
  EXPECT_LE(m.vertex_count(), 15000);
  EXPECT_EQ(m.face_count(), 2 * m.vertex_count() - 4);  // closed genus-0 triangle mesh
}

TEST(ShapesCactus, VolumeMatchesImplicitFunction) {
  const Mesh& m = default_cactus();
  const double volume = signed_volume(m.V, m.F);
  const double expected = monte_carlo_volume(detail::cactus_field(), 400000);  // ~0.3% noise
  EXPECT_GT(volume, 0);
  EXPECT_NEAR(volume, expected, 0.02 * expected);
  // Sanity bound: at least the trunk capsule, far less than the bounding box.
  EXPECT_GT(volume, kPi * 8 + 4.0 / 3.0 * kPi);
}

TEST(ShapesCactus, VerticesOnSurfaceAndFacesOutward) {
  const Mesh& m = default_cactus();
  const detail::CapsuleUnion field = detail::cactus_field();
  double worst_value = 0;
  for (int v = 0; v < m.vertex_count(); ++v)
    worst_value = std::max(worst_value, std::abs(field(m.V.row(v).transpose())));
  EXPECT_LT(worst_value, 1e-6);
  // Each face normal agrees with the field's gradient (the outward surface normal).
  int tilted = 0;
  for (int f = 0; f < m.face_count(); ++f) {
    const Eigen::Vector3d a = corner(m, f, 0), b = corner(m, f, 1), c = corner(m, f, 2);
    Eigen::Vector3d gradient;
    field((a + b + c) / 3, &gradient);
    tilted += (b - a).cross(c - a).normalized().dot(gradient.normalized()) < 0.5;  // > 60 degrees off
  }
  EXPECT_EQ(tilted, 0);
}

TEST(ShapesCactus, NoDegenerateTriangles) {
  // Measured for the default resolution: min angle 27 degrees, no angle below 10.
  const AngleStats s = angle_stats(default_cactus());
  EXPECT_GT(s.min_degrees, 15);
  EXPECT_EQ(s.fraction_below_10, 0);
}

TEST(ShapesCactus, OtherResolutionsAreCleanToo) {
  // Measured min angles: 28 (4), 16 (6), 25 (8), 21 (16) degrees.
  for (int resolution : {4, 6, 8, 16}) {
    SCOPED_TRACE("resolution " + std::to_string(resolution));
    const Mesh m = make_cactus(resolution);
    expect_closed_manifold(m);
    EXPECT_EQ(euler_characteristic(m), 2);
    EXPECT_EQ(connected_components(m.vertex_count(), m.F).count, 1);
    EXPECT_GT(signed_volume(m.V, m.F), 0);
    EXPECT_GT(angle_stats(m).min_degrees, 10);
  }
}

TEST(ShapesCactus, FinerGridConvergesToTheVolume) {
  const Mesh coarse_mesh = make_cactus(6), fine_mesh = make_cactus(16);
  const double coarse = signed_volume(coarse_mesh.V, coarse_mesh.F);
  const double fine = signed_volume(fine_mesh.V, fine_mesh.F);
  const double expected = monte_carlo_volume(detail::cactus_field(), 400000);
  EXPECT_LT(std::abs(fine - expected), std::abs(coarse - expected));
}

TEST(ShapesCactus, IsDeterministic) {
  const Mesh a = make_cactus(8), b = make_cactus(8);
  ASSERT_EQ(a.V.rows(), b.V.rows());
  ASSERT_EQ(a.F.rows(), b.F.rows());
  EXPECT_TRUE(a.V == b.V);
  EXPECT_TRUE(a.F == b.F);
}

TEST(ShapesCactus, RejectsTooCoarseResolution) {
  EXPECT_THROW(make_cactus(3), InvalidInput);
  EXPECT_THROW(make_cactus(kMaxCactusResolution + 1), InvalidInput);  // 10^6 asked for a vector beyond max_size()
  EXPECT_THROW(make_cactus(0), InvalidInput);
}

TEST(ShapesCactusSkeleton, IsAValidTree) {
  const Skeleton s = cactus_skeleton();
  ASSERT_EQ(s.joints.rows(), 8);
  ASSERT_EQ(s.bones.size(), 7u);
  for (const Edge& bone : s.bones) {
    for (int j : bone) {
      EXPECT_GE(j, 0);
      EXPECT_LT(j, s.joints.rows());
    }
    EXPECT_GT((s.joints.row(bone[0]) - s.joints.row(bone[1])).norm(), 0.5);
  }
  // Connected with #bones = #joints - 1: a tree.
  EXPECT_EQ(connected_components(static_cast<int>(s.joints.rows()), s.bones).count, 1);
  // The trunk joints of the brief.
  for (int j = 0; j < 4; ++j) EXPECT_EQ(s.joints(j, 0), 0);
  EXPECT_EQ(s.joints(0, 2), 0);
  EXPECT_EQ(s.joints(1, 2), 3);
  EXPECT_EQ(s.joints(2, 2), 5);
  EXPECT_EQ(s.joints(3, 2), 8);
}

TEST(ShapesCactusSkeleton, BonesLieInsideTheSurface) {
  const Skeleton s = cactus_skeleton();
  const detail::CapsuleUnion field = detail::cactus_field();
  const Mesh& m = default_cactus();
  for (size_t i = 0; i < s.bones.size(); ++i) {
    const Eigen::Vector3d a = s.joints.row(s.bones[i][0]).transpose(), b = s.joints.row(s.bones[i][1]).transpose();
    for (int k = 0; k <= 20; ++k) {
      const Eigen::Vector3d p = a + (b - a) * (k / 20.0);
      SCOPED_TRACE("bone " + std::to_string(i) + " sample " + std::to_string(k));
      EXPECT_LT(field(p), -0.5);  // at least the arm radius minus a margin inside
      if (k % 5 == 0) EXPECT_NEAR(winding_number(m, p), 1.0, 1e-6);  // inside the mesh too
    }
  }
  EXPECT_NEAR(winding_number(m, Eigen::Vector3d(0, 0, 20)), 0.0, 1e-6);
  EXPECT_NEAR(winding_number(m, Eigen::Vector3d(-1.6, 0, 5)), 0.0, 1e-6);  // between arm and trunk
}

TEST(ShapesCapsuleUnion, BlendOnlyLowersTheField) {
  const detail::Capsule x{Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d(1, 0, 0), 0.5};
  const detail::Capsule y{Eigen::Vector3d(0, -1, 0), Eigen::Vector3d(0, 1, 0), 0.5};
  const detail::CapsuleUnion hard({x, y}, 0), smooth({x, y}, 0.3);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coordinate(-2.0, 2.0);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p(coordinate(rng), coordinate(rng), coordinate(rng));
    EXPECT_LE(smooth(p), hard(p) + 1e-15);
    EXPECT_GE(smooth(p), hard(p) - 0.3 / 4 - 1e-15);
    // The analytic gradient matches central differences.
    Eigen::Vector3d g;
    smooth(p, &g);
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d h = 1e-6 * Eigen::Vector3d::Unit(k);
      EXPECT_NEAR(g[k], (smooth(p + h) - smooth(p - h)) / 2e-6, 1e-5);
    }
  }
}

// ---------------------------------------------------------------------------
// The other shapes of shapes.cpp
// ---------------------------------------------------------------------------

TEST(ShapesCapsule, ClosedOutwardWithCapsuleVolume) {
  const double r = 1, length = 8;
  const Mesh m = make_capsule(r, length);
  expect_closed_manifold(m);
  EXPECT_EQ(euler_characteristic(m), 2);
  EXPECT_EQ(connected_components(m.vertex_count(), m.F).count, 1);
  const double analytic = kPi * r * r * length + 4.0 / 3.0 * kPi * r * r * r;
  const double volume = signed_volume(m.V, m.F);
  EXPECT_GT(volume, 0);
  EXPECT_NEAR(volume, analytic, 0.015 * analytic);
  // Its extent: z from -r to length + r.
  EXPECT_NEAR(m.V.col(2).minCoeff(), -r, 1e-12);
  EXPECT_NEAR(m.V.col(2).maxCoeff(), length + r, 1e-12);
}

TEST(ShapesCapsule, OtherProportions) {
  const Mesh m = make_capsule(0.5, 3, 24, 12);
  expect_closed_manifold(m);
  const double analytic = kPi * 0.25 * 3 + 4.0 / 3.0 * kPi * 0.125;
  EXPECT_NEAR(signed_volume(m.V, m.F), analytic, 0.02 * analytic);
}

TEST(ShapesCapsule, SkeletonIsTheAxis) {
  const Skeleton s = capsule_skeleton(8);
  ASSERT_EQ(s.joints.rows(), 2);
  ASSERT_EQ(s.bones.size(), 1u);
  EXPECT_EQ(s.joints.row(0), Eigen::RowVector3d(0, 0, 0));
  EXPECT_EQ(s.joints.row(1), Eigen::RowVector3d(0, 0, 8));
}

TEST(ShapesSphere, ClosedOutwardWithSphereVolume) {
  const Mesh m = make_sphere(2.0);
  expect_closed_manifold(m);
  EXPECT_EQ(euler_characteristic(m), 2);
  const double analytic = 4.0 / 3.0 * kPi * 8;
  const double volume = signed_volume(m.V, m.F);
  EXPECT_GT(volume, 0);
  EXPECT_NEAR(volume, analytic, 0.02 * analytic);
  for (int v = 0; v < m.vertex_count(); ++v) EXPECT_NEAR(m.V.row(v).norm(), 2.0, 1e-12);
}

TEST(ShapesIcosphere, ClosedOutwardAtEveryLevel) {
  for (int levels = 0; levels <= 3; ++levels) {
    SCOPED_TRACE("levels " + std::to_string(levels));
    const Mesh m = make_icosphere(1.5, levels);
    expect_closed_manifold(m);
    EXPECT_EQ(euler_characteristic(m), 2);
    EXPECT_EQ(m.face_count(), 20 << (2 * levels));
    EXPECT_GT(signed_volume(m.V, m.F), 0);
    for (int v = 0; v < m.vertex_count(); ++v) EXPECT_NEAR(m.V.row(v).norm(), 1.5, 1e-12);
  }
  const Mesh m = make_icosphere(1.5, 3);
  const double analytic = 4.0 / 3.0 * kPi * 1.5 * 1.5 * 1.5;
  EXPECT_NEAR(signed_volume(m.V, m.F), analytic, 0.02 * analytic);
}

TEST(ShapesBox, ClosedOutwardWithExactVolume) {
  const Eigen::Vector3d lo(-1, 0, 2), hi(2, 0.5, 4);
  for (int n : {1, 4}) {
    SCOPED_TRACE("n " + std::to_string(n));
    const Mesh m = make_box(lo, hi, n);
    expect_closed_manifold(m);
    EXPECT_EQ(euler_characteristic(m), 2);
    EXPECT_EQ(m.face_count(), 12 * n * n);
    EXPECT_EQ(m.vertex_count(), 6 * n * n + 2);
    EXPECT_NEAR(signed_volume(m.V, m.F), 3 * 0.5 * 2, 1e-12);
  }
}

TEST(ShapesGrid, IsAnOpenUpwardSheet) {
  const int n = 10;
  const Mesh m = make_grid(n);
  EXPECT_EQ(m.vertex_count(), (n + 1) * (n + 1));
  EXPECT_EQ(m.face_count(), 2 * n * n);
  EXPECT_EQ(boundary_edge_count(m), 4 * n);
  EXPECT_EQ(connected_components(m.vertex_count(), m.F).count, 1);
  for (int f = 0; f < m.face_count(); ++f) {  // counter-clockwise seen from +z
    const Eigen::Vector3d normal = (corner(m, f, 1) - corner(m, f, 0)).cross(corner(m, f, 2) - corner(m, f, 0));
    EXPECT_GT(normal.z(), 0);
  }
}

// ---------------------------------------------------------------------------
// Parameters out of range: InvalidInput naming the parameter, never a bad mesh
// (negative counts made out-of-range faces, zero or NaN sizes degenerate or NaN vertices)
// ---------------------------------------------------------------------------

/// Runs `make` and expects InvalidInput with a message containing `text`.
template <class Make>
void expect_refused(Make&& make, const std::string& text) {
  try {
    make();
    ADD_FAILURE() << "no exception; expected one mentioning \"" << text << "\"";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

TEST(ShapesParameters, CapsuleRanges) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  expect_refused([] { make_capsule(1, 8, -5, 8); }, "make_capsule: segments must be at least 3");
  expect_refused([] { make_capsule(1, 8, 2, 8); }, "segments must be at least 3");
  expect_refused([] { make_capsule(1, 8, 16, 0); }, "make_capsule: rings must be at least 1");
  expect_refused([] { make_capsule(-1, 8); }, "make_capsule: radius must be a finite number > 0, got -1");
  expect_refused([] { make_capsule(0, 8); }, "radius must be a finite number > 0");
  expect_refused([&] { make_capsule(nan, 8); }, "radius must be a finite number > 0, got nan");
  expect_refused([&] { make_capsule(1, inf); }, "make_capsule: length must be a finite number > 0, got inf");
  expect_refused([] { make_capsule(1, 0); }, "length must be a finite number > 0");
  expect_refused([] { make_capsule(1, 8, 1 << 20, 1 << 12); }, "faces, more than the 2147483647");
  // Both at INT_MAX: the count overflowed a long long (undefined; it came out as bad_alloc).
  constexpr int most = std::numeric_limits<int>::max();
  expect_refused([] { make_capsule(1, 8, most, most); }, "faces, more than the 2147483647");
  expect_refused([] { make_sphere(1, most, most); }, "faces, more than the 2147483647");
  // The smallest accepted counts still make a closed surface.
  const Mesh m = make_capsule(1, 8, 3, 1);
  expect_closed_manifold(m);
  EXPECT_GT(signed_volume(m.V, m.F), 0);
}

TEST(ShapesParameters, CapsuleSkeletonLength) {
  expect_refused([] { capsule_skeleton(0); }, "capsule_skeleton: length must be a finite number > 0, got 0");
  expect_refused([] { capsule_skeleton(-8); }, "length must be a finite number > 0");
  expect_refused([] { capsule_skeleton(std::numeric_limits<double>::quiet_NaN()); }, "got nan");
  EXPECT_NO_THROW(validate_skeleton(capsule_skeleton(0.5)));
}

TEST(ShapesParameters, SphereRanges) {
  expect_refused([] { make_sphere(1, -4, 16); }, "make_sphere: segments must be at least 3");
  expect_refused([] { make_sphere(1, 32, 1); }, "make_sphere: rings must be at least 2");
  expect_refused([] { make_sphere(-2); }, "make_sphere: radius must be a finite number > 0, got -2");
  expect_refused([] { make_sphere(std::numeric_limits<double>::infinity()); }, "radius must be a finite number > 0");
  const Mesh m = make_sphere(1, 3, 2);  // the smallest: a triangular bipyramid
  expect_closed_manifold(m);
  EXPECT_EQ(m.vertex_count(), 5);
}

TEST(ShapesParameters, IcosphereRanges) {
  expect_refused([] { make_icosphere(1, -1); }, "make_icosphere: levels must be in [0, 13]");
  expect_refused([] { make_icosphere(1, 14); }, "levels must be in [0, 13]");
  expect_refused([] { make_icosphere(0, 1); }, "make_icosphere: radius must be a finite number > 0");
}

TEST(ShapesParameters, BoxRanges) {
  expect_refused([] { make_box({0, 0, 0}, {1, 1, 1}, 0); }, "make_box: n must be at least 1");
  expect_refused([] { make_box({0, 0, 0}, {1, 0, 1}, 2); }, "make_box: min must be below max on every axis");
  expect_refused([] { make_box({0, 0, 0}, {1, 1, std::numeric_limits<double>::quiet_NaN()}, 2); }, "axis 2");
  expect_refused([] { make_box({0, 0, 0}, {1, 1, 1}, 20000); }, "faces, more than");
}

TEST(ShapesParameters, GridRanges) {
  expect_refused([] { make_grid(-3); }, "make_grid: n must be at least 1");
  expect_refused([] { make_grid(0); }, "make_grid: n must be at least 1");
  expect_refused([] { make_grid(40000); }, "make_grid: n = 40000 give 3200000000 faces");
  const Mesh m = make_grid(1);
  EXPECT_EQ(m.face_count(), 2);
  EXPECT_TRUE(m.V.allFinite());
  EXPECT_NO_THROW(validate_mesh(m));
}

}  // namespace
}  // namespace skelarap
