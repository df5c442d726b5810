#include "test_util.h"

#include <skelarap/laplacian.h>

#include <cmath>
#include <limits>
#include <random>

using namespace skelarap;

TEST(Laplacian, CotangentOfKnownAngles) {
  const Eigen::Vector3d o(0, 0, 0), x(1, 0, 0), y(0, 1, 0);
  EXPECT_NEAR(cotangent(o, x, y), 0.0, 1e-15);                        // right angle
  EXPECT_NEAR(cotangent(x, o, y), 1.0, 1e-15);                        // 45 degrees
  const Eigen::Vector3d e(0.5, std::sqrt(3.0) / 2, 0);
  EXPECT_NEAR(cotangent(o, x, e), 1.0 / std::sqrt(3.0), 1e-15);       // 60 degrees
  EXPECT_NEAR(cotangent(o, x, Eigen::Vector3d(-1, 1e-3, 0)), -1000.0, 1e-3);  // obtuse, nearly flat
}

TEST(Laplacian, CotangentIsTheSameAtEveryScale) {
  // |u × v| squared overflowed beyond lengths of 1e77 (the weight came out 0) and
  // underflowed below 1e-77; the sides are now scaled by a power of two first, which
  // changes no bit at ordinary scales.
  const Eigen::Vector3d o(0.1, -0.2, 0.3), p(1.3, 0.4, -0.2), q(-0.5, 1.1, 0.7);
  const double unit = cotangent(o, p, q);
  for (const double k : {1e-150, 1e-100, 1e-80, 1e-8, 1e8, 1e80, 1e100, 1e150}) {
    const double scaled = cotangent(o * k, p * k, q * k);
    EXPECT_NEAR(scaled, unit, 1e-14 * std::abs(unit)) << k;
  }
  EXPECT_EQ(cotangent(o * 1024, p * 1024, q * 1024), unit);  // a power of two: to the bit
  EXPECT_EQ(cotangent(o, o, q), 0.0);                         // a side of zero length
}

// The cotangent as it was first written: ldexp/ilogb for the scale, the floor's two
// square roots always taken. The library's shortcuts (the scale from the exponent
// bits, the floor only near it) must give the same double, bit for bit, or every
// weight and so every result would move.
static double reference_cotangent(const Eigen::Vector3d& apex, const Eigen::Vector3d& p, const Eigen::Vector3d& q) {
  const double largest = std::max((p - apex).cwiseAbs().maxCoeff(), (q - apex).cwiseAbs().maxCoeff());
  if (!(largest > 0)) return 0;
  const double scale = std::ldexp(1.0, -std::ilogb(largest));
  const Eigen::Vector3d u = (p - apex) * scale, v = (q - apex) * scale;
  const double floor = 1e-12 * u.norm() * v.norm();
  const double sine = std::max(u.cross(v).norm(), floor);
  if (sine == 0) return 0;
  return u.dot(v) / sine;
}

TEST(Laplacian, CotangentIsTheReferenceFormulaBitForBit) {
  std::mt19937_64 rng(34);
  std::uniform_real_distribution<double> unit(-1, 1);
  std::uniform_int_distribution<int> exponent(-300, 300);
  auto point = [&](double s) -> Eigen::Vector3d { return Eigen::Vector3d(unit(rng), unit(rng), unit(rng)) * s; };
  auto same = [](double a, double b) { return a == b || (std::isnan(a) && std::isnan(b)); };
  int checked = 0, near_floor = 0;
  for (int t = 0; t < 200000; ++t) {
    const double s = std::ldexp(1.0, exponent(rng));
    Eigen::Vector3d o = point(s), p = point(s), q = point(s);
    switch (t % 8) {
      case 1: q = o + (p - o) * (1 + 1e-13 * unit(rng)) + point(s * 1e-14); break;  // nearly flat: at the floor
      case 2: q = o + (p - o) * 0.5 + point(s * 1e-12); break;                     // the floor's neighbourhood
      case 3: p = o + point(s * 1e-9); break;                                      // one side tiny against the other
      case 4: q = p; break;                                                        // two corners at one point
      case 5: o = p; break;                                                        // a side of zero length
      case 6: o = point(std::numeric_limits<double>::denorm_min() * 64), p = point(4e-320), q = point(1e-321); break;
      case 7: o = point(1e307), p = point(1.7e308), q = point(1e308); break;      // near the top of the range
      default: break;
    }
    const double expected = reference_cotangent(o, p, q), got = cotangent(o, p, q);
    ASSERT_TRUE(same(got, expected)) << "t " << t << ": " << got << " vs " << expected;
    ++checked;
    const Eigen::Vector3d u = p - o, v = q - o;
    if (u.cross(v).norm() < 2e-12 * u.norm() * v.norm() && u.norm() > 0 && v.norm() > 0) ++near_floor;
  }
  EXPECT_EQ(checked, 200000);
  EXPECT_GT(near_floor, 10000);  // the floor's side of the shortcut was exercised
}

TEST(Laplacian, WeightsOfTwoTrianglesSharingAnEdge) {
  // A unit square split along its diagonal (0,2): both angles opposite the diagonal are
  // right angles (cot 0), so the diagonal gets the lower clamp; each side is opposite a
  // 45-degree angle in one triangle: w = ½ cot 45 = ½.
  Mesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 0, 2, 3;
  int clamped = -1;
  const auto edges = edge_weights(m, Weighting::Cotangent, &clamped);
  ASSERT_EQ(edges.size(), 5u);
  for (const auto& e : edges) {
    if (e.a == 0 && e.b == 2)
      EXPECT_DOUBLE_EQ(e.weight, kMinCotangentWeight);
    else
      EXPECT_NEAR(e.weight, 0.5, 1e-15);
  }
  EXPECT_EQ(clamped, 1);
  for (const auto& e : edge_weights(m, Weighting::Uniform)) EXPECT_EQ(e.weight, 1.0);
}

TEST(Laplacian, EquilateralTriangleWeights) {
  Mesh m;
  m.V.resize(3, 3);
  m.V << 0, 0, 0, 2, 0, 0, 1, std::sqrt(3.0), 0;
  m.F.resize(1, 3);
  m.F << 0, 1, 2;
  for (const auto& e : edge_weights(m, Weighting::Cotangent)) EXPECT_NEAR(e.weight, 0.5 / std::sqrt(3.0), 1e-15);
}

TEST(Laplacian, GraphLaplacianIsSymmetricWithConstantsInItsKernel) {
  const Mesh m = make_capsule(1, 8, 16, 20);
  const auto L = graph_laplacian(m.vertex_count(), edge_weights(m, Weighting::Cotangent));
  const Eigen::SparseMatrix<double> Lt = L.transpose();
  EXPECT_NEAR((L - Lt).norm(), 0.0, 1e-12);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(m.vertex_count());
  EXPECT_LT((L * ones).cwiseAbs().maxCoeff(), 1e-12);
  // Positive semidefinite: xᵀ L x = Σ w (x_i − x_j)² >= 0 for weights clamped positive.
  const Eigen::VectorXd x = Eigen::VectorXd::Random(m.vertex_count());
  EXPECT_GT(x.dot(L * x), 0.0);
}

TEST(Laplacian, ZeroAreaTriangleGivesFiniteWeights) {
  Mesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 1, 0, 0, 2, 0, 0, 1, 1, 0;  // triangle (0,1,2) is flat
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 0, 3, 2;
  for (const auto& e : edge_weights(m, Weighting::Cotangent)) {
    EXPECT_TRUE(std::isfinite(e.weight));
    EXPECT_GE(e.weight, kMinCotangentWeight);
    EXPECT_LE(e.weight, kMaxCotangentWeight);
  }
}

TEST(MeshGeometry, VolumesOfKnownShapes) {
  EXPECT_NEAR(signed_volume(make_box({0, 0, 0}, {1, 2, 3}).V, make_box({0, 0, 0}, {1, 2, 3}).F), 6.0, 1e-12);
  const Mesh capsule = make_capsule(1, 8, 64, 64);
  const double exact = M_PI * 8 + 4.0 / 3.0 * M_PI;
  EXPECT_NEAR(signed_volume(capsule.V, capsule.F), exact, 0.01 * exact);
  EXPECT_LT(signed_volume(capsule.V, capsule.F), exact);  // inscribed polygons
  const Mesh sphere = make_icosphere(2.0, 4);
  EXPECT_NEAR(signed_volume(sphere.V, sphere.F), 4.0 / 3.0 * M_PI * 8, 0.01 * 4.0 / 3.0 * M_PI * 8);
  // Flipping every face flips the sign.
  Mesh flipped = sphere;
  flipped.F.col(1).swap(flipped.F.col(2));
  EXPECT_NEAR(signed_volume(flipped.V, flipped.F), -signed_volume(sphere.V, sphere.F), 1e-12);
}

TEST(MeshGeometry, VolumeGradientMatchesFiniteDifferences) {
  const Mesh m = make_icosphere(1.0, 1);
  const Eigen::MatrixX3d G = signed_volume_gradient(m.V, m.F);
  const double h = 1e-6;
  for (int v : {0, 5, 17})
    for (int k = 0; k < 3; ++k) {
      Eigen::MatrixX3d Vp = m.V, Vm = m.V;
      Vp(v, k) += h;
      Vm(v, k) -= h;
      EXPECT_NEAR((signed_volume(Vp, m.F) - signed_volume(Vm, m.F)) / (2 * h), G(v, k), 1e-8);
    }
}
