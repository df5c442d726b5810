// detail::closest_rotation (Horn's quaternion method) against the JacobiSVD reference
// detail::closest_rotation_svd.

#include "detail/rotation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

using skelarap::detail::closest_rotation;
using skelarap::detail::closest_rotation_svd;
using skelarap::detail::RotationStats;
using skelarap::detail::to_string;

namespace {

using Edges = std::vector<Eigen::Vector3d>;

Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> g;
  return Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
}

Eigen::Vector3d gaussian_vector(std::mt19937& rng) {
  std::normal_distribution<double> g;
  return {g(rng), g(rng), g(rng)};
}

// S = Σ e e'ᵀ (rest edge times deformed edge transposed), e' = map(e).
template <class Map>
Eigen::Matrix3d covariance(const Edges& rest, Map map) {
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& e : rest) S += e * map(e).transpose();
  return S;
}

enum class Kind { General, Planar, RankOne, Reflected, NearIdentity, Gaussian, Count };

// One random covariance of the given kind, times a scale of 1, 1e-8 or 1e8.
Eigen::Matrix3d random_covariance(std::mt19937& rng, Kind kind) {
  std::normal_distribution<double> g;
  std::uniform_int_distribution<int> edge_count(3, 10);
  const Eigen::Matrix3d R0 = random_rotation(rng);
  const Eigen::Matrix3d stretch = Eigen::Matrix3d::Identity() + 0.2 * Eigen::Matrix3d::NullaryExpr([&] { return g(rng); });
  Edges rest(edge_count(rng));
  Eigen::Matrix3d S;
  switch (kind) {
    case Kind::General:  // a stretched rotation of a 3D edge set, plus noise
      for (Eigen::Vector3d& e : rest) e = gaussian_vector(rng);
      S = covariance(rest, [&](const Eigen::Vector3d& e) { return (R0 * stretch * e + 0.1 * gaussian_vector(rng)).eval(); });
      break;
    case Kind::Planar: {  // rest edges in a plane (a flat one-ring): rank 2
      const Eigen::Matrix3d frame = random_rotation(rng);
      for (Eigen::Vector3d& e : rest) e = frame * Eigen::Vector3d(g(rng), g(rng), 0);
      S = covariance(rest, [&](const Eigen::Vector3d& e) { return (R0 * stretch * e).eval(); });
      break;
    }
    case Kind::RankOne: {  // all rest edges parallel: the rotation is not unique
      const Eigen::Vector3d d = gaussian_vector(rng);
      for (Eigen::Vector3d& e : rest) e = g(rng) * d;
      S = covariance(rest, [&](const Eigen::Vector3d& e) { return (R0 * stretch * e + 0.1 * gaussian_vector(rng)).eval(); });
      break;
    }
    case Kind::Reflected: {  // deformed edges mirrored: det S < 0
      for (Eigen::Vector3d& e : rest) e = gaussian_vector(rng);
      const Eigen::Vector3d n = gaussian_vector(rng).normalized();
      const Eigen::Matrix3d mirror = Eigen::Matrix3d::Identity() - 2 * n * n.transpose();
      S = covariance(rest, [&](const Eigen::Vector3d& e) { return (mirror * R0 * stretch * e).eval(); });
      break;
    }
    case Kind::NearIdentity: {  // tiny rotations and stretches, as in a converged solve
      const double angle = std::pow(10.0, std::uniform_real_distribution<double>(-12, -2)(rng));
      const Eigen::Matrix3d small = Eigen::AngleAxisd(angle, gaussian_vector(rng).normalized()).toRotationMatrix();
      const Eigen::Matrix3d tiny_stretch = Eigen::Matrix3d::Identity() + angle * Eigen::Matrix3d::NullaryExpr([&] { return g(rng); });
      for (Eigen::Vector3d& e : rest) e = gaussian_vector(rng);
      S = covariance(rest, [&](const Eigen::Vector3d& e) { return (small * tiny_stretch * e).eval(); });
      break;
    }
    default:  // no structure at all
      S = Eigen::Matrix3d::NullaryExpr([&] { return g(rng); });
  }
  const double scales[] = {1.0, 1e-8, 1e8};
  return scales[std::uniform_int_distribution<int>(0, 2)(rng)] * S;
}

void expect_proper_rotation(const Eigen::Matrix3d& R, double tolerance) {
  EXPECT_LE((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), tolerance) << R;
  EXPECT_NEAR(R.determinant(), 1.0, tolerance) << R;
}

}  // namespace

// 100k random covariances of every kind: the fast result is a proper rotation, reaches
// the SVD method's optimum of tr(R S), and equals its rotation wherever that is unique
// (well conditioned); the fast path (not the fallback) handles all but the degenerate.
TEST(Rotation, MatchesSvdOnRandomCovariances) {
  std::mt19937 rng(20240611);
  constexpr int kCases = 100000;
  const int kinds = static_cast<int>(Kind::Count);
  RotationStats stats;
  int compared = 0, well_conditioned_fallbacks = 0;
  double worst_objective = 0, worst_matrix = 0, worst_orthonormality = 0;
  for (int c = 0; c < kCases; ++c) {
    const Kind kind = static_cast<Kind>(c % kinds);
    const Eigen::Matrix3d S = random_covariance(rng, kind);
    const long fallbacks_before = stats.fallbacks;
    const Eigen::Matrix3d R = closest_rotation(S, stats);
    const Eigen::Matrix3d Rsvd = closest_rotation_svd(S);

    const double orthonormality = std::max((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(),
                                           std::abs(R.determinant() - 1));
    worst_orthonormality = std::max(worst_orthonormality, orthonormality);
    ASSERT_LE(orthonormality, 1e-12) << "case " << c << "\nS =\n" << S << "\nR =\n" << R;

    // The optimum tr(R S) is always well defined, even where R is not unique.
    const double objective = std::abs((R * S).trace() - (Rsvd * S).trace()) / S.norm();
    worst_objective = std::max(worst_objective, objective);
    ASSERT_LE(objective, 1e-12) << "case " << c << "\nS =\n" << S;

    // R itself is unique, with a sensitivity to rounding ~ ε σ₁ / (σ₂ + sign(det S) σ₃),
    // wherever that gap is not tiny.
    const Eigen::Vector3d sigma = Eigen::JacobiSVD<Eigen::Matrix3d>(S).singularValues();
    const double gap = sigma[1] + (S.determinant() < 0 ? -sigma[2] : sigma[2]);
    if (gap >= 1e-5 * sigma[0]) {
      ++compared;
      const double difference = (R - Rsvd).cwiseAbs().maxCoeff();
      worst_matrix = std::max(worst_matrix, difference);
      ASSERT_LE(difference, 1e-9) << "case " << c << "\nS =\n" << S << "\nR =\n" << R << "\nRsvd =\n" << Rsvd;
    }
    if (gap >= 1e-3 * sigma[0] && stats.fallbacks > fallbacks_before) ++well_conditioned_fallbacks;
  }
  EXPECT_EQ(well_conditioned_fallbacks, 0);
  // Only the rank-1 kind (one case in six) is degenerate.
  EXPECT_GE(compared, kCases * 4 / 5);
  RecordProperty("fallback_rate", std::to_string(static_cast<double>(stats.fallbacks) / kCases));
  std::printf("[ rotation ] %d cases: fallbacks %ld (%.2f%%), R compared %d, worst |R - Rsvd| %.2e, "
              "worst objective %.2e, worst orthonormality %.2e, mean Halley iterations %.2f\n",
              kCases, stats.fallbacks, 100.0 * static_cast<double>(stats.fallbacks) / kCases, compared, worst_matrix,
              worst_objective, worst_orthonormality, static_cast<double>(stats.root_iterations) / kCases);
}

TEST(Rotation, ZeroAndDenormalGiveIdentity) {
  EXPECT_EQ(closest_rotation(Eigen::Matrix3d::Zero()), Eigen::Matrix3d::Identity());
  const Eigen::Matrix3d denormal = Eigen::Matrix3d::Constant(std::numeric_limits<double>::denorm_min());
  EXPECT_EQ(closest_rotation(denormal), Eigen::Matrix3d::Identity());
}

// S built from deformed edges e' = R0 e exactly: R0 comes back, for 3D, planar (rank-2:
// a flat one-ring) and two-edge sets, any scale, and half turns (quaternion w = 0).
// (The planar sets are well conditioned: nearly parallel edges would make R0 itself
// sensitive to rounding, for the SVD method too.)
TEST(Rotation, RecoversExactRotations) {
  std::mt19937 rng(7);
  std::normal_distribution<double> g;
  std::vector<Eigen::Matrix3d> rotations = {Eigen::Matrix3d::Identity()};
  for (int axis = 0; axis < 3; ++axis) rotations.push_back(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::Unit(axis)).toRotationMatrix());
  rotations.push_back(Eigen::AngleAxisd(M_PI, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix());
  rotations.push_back(Eigen::AngleAxisd(1e-9, Eigen::Vector3d(3, -1, 2).normalized()).toRotationMatrix());
  for (int i = 0; i < 2000; ++i) rotations.push_back(random_rotation(rng));

  for (size_t r = 0; r < rotations.size(); ++r) {
    const Eigen::Matrix3d& R0 = rotations[r];
    const Eigen::Matrix3d frame = random_rotation(rng);
    const std::vector<Edges> edge_sets = {
        {gaussian_vector(rng), gaussian_vector(rng), gaussian_vector(rng), gaussian_vector(rng)},
        {frame * Eigen::Vector3d(1, 0, 0), frame * Eigen::Vector3d(0.5, 0.8, 0), frame * Eigen::Vector3d(-0.5, 0.8, 0),
         frame * Eigen::Vector3d(-1, 0, 0), frame * Eigen::Vector3d(-0.5, -0.8, 0), frame * Eigen::Vector3d(0.5, -0.8, 0)},
        {frame * Eigen::Vector3d(1, 0, 0), frame * Eigen::Vector3d(0.3, 0.7, 0)}};
    for (const Edges& rest : edge_sets)
      for (const double scale : {1.0, 1e-8, 1e8}) {
        const Eigen::Matrix3d S = scale * covariance(rest, [&](const Eigen::Vector3d& e) { return (R0 * e).eval(); });
        const Eigen::Matrix3d R = closest_rotation(S);
        EXPECT_LE((R - R0).cwiseAbs().maxCoeff(), 1e-12) << "rotation " << r << " scale " << scale << "\nR0 =\n"
                                                         << R0 << "\nR =\n" << R;
      }
  }
}

// det S < 0 (mirrored deformed edges): a proper rotation, the SVD method's one, which
// gives up the smallest singular direction; never the reflection.
TEST(Rotation, ReflectionGivesProperRotation) {
  std::mt19937 rng(11);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Matrix3d U = random_rotation(rng), V = random_rotation(rng);
    const Eigen::Matrix3d S = U * Eigen::Vector3d(3, 2, -1).asDiagonal() * V.transpose();
    ASSERT_LT(S.determinant(), 0);
    const Eigen::Matrix3d R = closest_rotation(S);
    expect_proper_rotation(R, 1e-12);
    EXPECT_LE((R - closest_rotation_svd(S)).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_NEAR((R * S).trace(), 3 + 2 - 1, 1e-12);  // σ₁ + σ₂ − σ₃
  }
  // A point reflection of a planar set stays rank 2: the in-plane half turn.
  const Eigen::Matrix3d S = -Eigen::Vector3d(2, 1, 0).asDiagonal().toDenseMatrix();
  const Eigen::Matrix3d R = closest_rotation(S);
  EXPECT_LE((R - Eigen::Vector3d(-1, -1, 1).asDiagonal().toDenseMatrix()).cwiseAbs().maxCoeff(), 1e-12) << R;
}

// Degenerate covariances, whose optimal rotation is not unique (rank 1; det < 0 with
// σ₂ = σ₃; a negated identity), still give a proper rotation reaching the optimum.
TEST(Rotation, DegenerateCovariancesReachTheOptimum) {
  std::mt19937 rng(13);
  const std::vector<Eigen::Vector3d> spectra = {{1, 0, 0}, {1, 1e-9, 0}, {1, 0.5, -0.5}, {1, 1, -1}, {2, 1, -(1 - 1e-7)}};
  for (const Eigen::Vector3d& sigma : spectra)
    for (int i = 0; i < 200; ++i) {
      const Eigen::Matrix3d S = random_rotation(rng) * sigma.asDiagonal() * random_rotation(rng);
      const Eigen::Matrix3d R = closest_rotation(S);
      expect_proper_rotation(R, 1e-12);
      EXPECT_NEAR((R * S).trace(), sigma.sum(), 1e-12 * sigma.norm()) << sigma.transpose();
    }
}

TEST(Rotation, ScaleInvariant) {
  std::mt19937 rng(17);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Matrix3d S = random_covariance(rng, Kind::General);
    const Eigen::Matrix3d R = closest_rotation(S);
    for (const double scale : {1e-150, 1e-8, 3.0, 1e8, 1e150})
      EXPECT_LE((closest_rotation(scale * S) - R).cwiseAbs().maxCoeff(), 1e-12) << scale;
  }
}

// The batched closest_rotations, every kernel this CPU runs, against closest_rotation
// one by one: all kinds of random covariances (rank 1, rank 2, reflections, tiny and
// huge scales), zero, denormal and non-finite ones, counts that leave a short batch.
TEST(Rotation, BatchMatchesScalar) {
  using skelarap::detail::closest_rotations;
  using skelarap::detail::RotationKernel;
  std::mt19937 rng(23);
  std::vector<Eigen::Matrix3d> S;
  const int kinds = static_cast<int>(Kind::Count);
  for (int c = 0; c < 20000; ++c) S.push_back(random_covariance(rng, static_cast<Kind>(c % kinds)));
  // Special cases spread over lanes: zero, denormal, a rank-1 and a rank-2 one, a point
  // reflection, ± identity, huge and tiny scales, NaN.
  const double denormal = std::numeric_limits<double>::denorm_min();
  const std::vector<Eigen::Matrix3d> special = {
      Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Constant(denormal), Eigen::Vector3d(1, 0, 0) * Eigen::RowVector3d(0.3, 0.2, 0.1),
      Eigen::Vector3d(2, 1, 0).asDiagonal().toDenseMatrix(), -Eigen::Vector3d(2, 1, 0).asDiagonal().toDenseMatrix(),
      Eigen::Matrix3d::Identity(), -Eigen::Matrix3d::Identity(), 1e200 * random_covariance(rng, Kind::General),
      1e-200 * random_covariance(rng, Kind::General), Eigen::Matrix3d::Constant(std::nan(""))};
  for (size_t k = 0; k < special.size(); ++k) S.insert(S.begin() + static_cast<long>(7 * k + k % 3), special[k]);
  std::vector<Eigen::Matrix3d> scalar(S.size());
  for (size_t i = 0; i < S.size(); ++i) scalar[i] = closest_rotation(S[i]);
  for (RotationKernel kernel : {RotationKernel::Scalar, RotationKernel::Avx2, RotationKernel::Avx512}) {
    if (!skelarap::detail::rotation_kernel_supported(kernel)) {
      std::printf("[ rotation ] kernel %s not supported here, skipped\n", to_string(kernel));
      continue;
    }
    for (int count : {static_cast<int>(S.size()), 1, 3, 5, 13}) {
      std::vector<Eigen::Matrix3d> R(count);
      closest_rotations(S.data(), R.data(), count, kernel);
      double worst = 0;
      for (int i = 0; i < count; ++i) {
        if (!S[i].allFinite()) {
          EXPECT_EQ(R[i].allFinite(), scalar[i].allFinite()) << i;
          continue;
        }
        expect_proper_rotation(R[i], 1e-12);
        const double objective = std::abs((R[i] * S[i]).trace() - (scalar[i] * S[i]).trace()) / std::max(S[i].norm(), 1e-300);
        ASSERT_LE(objective, 1e-12) << to_string(kernel) << " " << i << "\nS =\n" << S[i];
        const Eigen::Vector3d sigma = Eigen::JacobiSVD<Eigen::Matrix3d>(S[i]).singularValues();
        const double gap = sigma[1] + (S[i].determinant() < 0 ? -sigma[2] : sigma[2]);
        if (gap >= 1e-3 * sigma[0]) {
          const double d = (R[i] - scalar[i]).cwiseAbs().maxCoeff();
          worst = std::max(worst, d);
          ASSERT_LE(d, 1e-12) << to_string(kernel) << " " << i << "\nS =\n" << S[i];
          ASSERT_LE((R[i] - closest_rotation_svd(S[i])).cwiseAbs().maxCoeff(), 1e-9) << to_string(kernel) << " " << i;
        }
      }
      if (count == static_cast<int>(S.size()))
        std::printf("[ rotation ] kernel %s: worst |R_batch - R_scalar| %.2e on well-conditioned S\n", to_string(kernel), worst);
    }
    // In place (R = S).
    std::vector<Eigen::Matrix3d> inplace(S.begin(), S.begin() + 100);
    closest_rotations(inplace.data(), inplace.data(), 100, kernel);
    for (int i = 0; i < 100; ++i) {
      if (!scalar[i].allFinite()) {  // a non-finite covariance: NaN out, in place too
        EXPECT_FALSE(inplace[i].allFinite()) << i;
        continue;
      }
      EXPECT_LE((inplace[i] - scalar[i]).cwiseAbs().maxCoeff(), 1e-9) << i;
    }
  }
  EXPECT_TRUE(skelarap::detail::rotation_kernel_supported(skelarap::detail::rotation_kernel()));
}
