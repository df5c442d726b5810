#include "detail/volume_terms.h"
#include "test_util.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>

#include <random>
#include <utility>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {
DeformOptions volume_options(Method m, double scale = 1.0) {
  DeformOptions o;
  o.method = m;
  o.volume = VolumeConstraint::Global;
  o.volume_scale = scale;
  return o;
}
}  // namespace

TEST(Volume, HeldAfterEveryIterationOnSeveralShapes) {
  const Mesh capsule = make_capsule(1, 8, 16, 24);
  for (const Mesh& m : {capsule, make_icosphere(1, 2), make_box({0, 0, 0}, {3, 1, 1}, 4)}) {
    const double rest = signed_volume(m.V, m.F);
    // Pull one end: the anchors are the lowest 10% along the longest axis.
    Eigen::Index axis;
    (m.V.colwise().maxCoeff() - m.V.colwise().minCoeff()).maxCoeff(&axis);
    const double lo = m.V.col(axis).minCoeff(), hi = m.V.col(axis).maxCoeff();
    std::vector<int> c;
    Eigen::MatrixX3d targets(0, 3);
    for (int i = 0; i < m.vertex_count(); ++i) {
      const double t = (m.V(i, axis) - lo) / (hi - lo);
      if (t > 0.1 && t < 0.9) continue;
      c.push_back(i);
      targets.conservativeResize(targets.rows() + 1, 3);
      const Eigen::RowVector3d pull = t > 0.5 ? Eigen::RowVector3d(0.5 * (hi - lo), 0.4 * (hi - lo), 0.3 * (hi - lo)) : Eigen::RowVector3d(0, 0, 0);
      targets.row(targets.rows() - 1) = m.V.row(i) + pull;
    }
    Deformer d(m, volume_options(Method::Arap));
    d.set_constraints(c);
    Eigen::MatrixX3d U;
    SolveOptions so;
    so.iterations = 1;
    for (int it = 0; it < 15; ++it) {
      d.solve(targets, U, so);
      so.warm_start = true;
      EXPECT_NEAR(signed_volume(U, m.F) / rest, 1.0, 1e-10) << "iteration " << it;
    }
  }
}

TEST(Volume, ScaleGivesThatMultipleOfTheVolume) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  for (double scale : {1.1, 0.9}) {
    const DeformResult r = deform(m, c, volume_options(Method::Arap, scale));
    EXPECT_NEAR(r.errors.volume / r.errors.volume_rest, scale, 1e-10);
    EXPECT_LT(r.volume_target_error, 1e-10);
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
    EXPECT_LT(r.errors.handle_error, 1e-9);
  }
}

// With every vertex constrained nothing can move to hold the volume. This crashed (the
// re-projection after Anderson's combination solved a system of no unknowns); now the
// result is the targets, and a warning says why the volume is off.
TEST(Volume, EveryVertexConstrainedGivesTheTargetsAndAWarning) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  ResolvedConstraints c;
  for (int i = 0; i < m.vertex_count(); ++i) c.vertices.push_back(i);
  c.targets = m.V.rowwise() + Eigen::RowVector3d(1, 0, 0);
  for (VolumeConstraint v : {VolumeConstraint::Global, VolumeConstraint::PerBone}) {
    DeformOptions o = volume_options(v == VolumeConstraint::Global ? Method::Arap : Method::SkeletonArap, 1.1);
    o.volume = v;
    const Skeleton skeleton = capsule_skeleton(8);
    const DeformResult r = deform(m, c, o, {}, &skeleton);
    ASSERT_TRUE(r.U.allFinite()) << to_string(v);
    EXPECT_LT(test::max_distance(r.U, c.targets), 1e-12) << to_string(v);
    EXPECT_NEAR(r.volume_target_error, 1 - 1 / 1.1, 1e-9) << to_string(v);
    ASSERT_FALSE(r.warnings.empty()) << to_string(v);
    EXPECT_THAT(r.warnings.front(), HasSubstr("every vertex is constrained")) << to_string(v);
  }
}

// A part without constraints follows the rest rigidly and keeps its rest volume. With
// soft constraints it is in the solve, held at rest, and the volume's direction also
// moved it; moving it into place undid that and left the whole off its target (3e-4 at a
// volume scale of 1.3, a warning said so; found by fuzz/random_configurations.py). Hard
// constraints fix it; now soft ones do too, and the other parts hold the target.
TEST(Volume, AFreePartThatFollowsKeepsItsVolumeAndTheWholeMeetsTheTarget) {
  const Mesh capsule = make_capsule(1, 8, 12, 20), sphere = make_icosphere(0.3, 1);
  Mesh both;
  both.V.resize(capsule.V.rows() + sphere.V.rows(), 3);
  both.V << capsule.V, (sphere.V.rowwise() + Eigen::RowVector3d(0, 2, 4));
  both.F.resize(capsule.F.rows() + sphere.F.rows(), 3);
  both.F << capsule.F, (sphere.F.array() + static_cast<int>(capsule.V.rows())).matrix();
  const auto bend = test::capsule_bend(capsule);  // on the capsule's vertices, numbered first
  const Skeleton skeleton = capsule_skeleton(8);
  const double sphere_rest = signed_volume(sphere.V, sphere.F);
  for (VolumeConstraint v : {VolumeConstraint::Global, VolumeConstraint::PerBone})
    for (double w : {0.0, 0.01, 1.0}) {
      DeformOptions o = volume_options(v == VolumeConstraint::Global ? Method::Arap : Method::SkeletonArap, 1.3);
      o.volume = v;
      o.constraint_weight = w;
      const DeformResult r = deform(both, bend, o, {}, &skeleton);
      const std::string what = to_string(v) + ", w " + std::to_string(w);
      EXPECT_LT(r.volume_target_error, 1e-10) << what;
      for (const std::string& warning : r.warnings) EXPECT_THAT(warning, ::testing::Not(HasSubstr("off its target"))) << what;
      const Eigen::MatrixX3d moved_sphere = r.U.bottomRows(sphere.V.rows());
      EXPECT_NEAR(signed_volume(moved_sphere, sphere.F), sphere_rest, 1e-12 * sphere_rest) << what;
    }
}

// The volume sums take the positions about the frame's origin, fixed at the rest
// shape, and their terms grow as |x|³ there: the capsule moved 1e4 times its size (every
// constrained vertex by one translation, the moved rest shape the exact answer) came out
// with its volume 0.2% off the target, and 1e6 times its size blew the solve up (edge
// error 15, volume 2,000 times off). The frame now follows the constrained vertices'
// mean motion in whole units of it; per bone too.
TEST(Volume, AShapeMovedFarFromItsRestFrameKeepsItsVolumesDigits) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const double size = bounding_box_diagonal(m.V);
  const Skeleton skeleton = capsule_skeleton(8);
  ResolvedConstraints c = test::capsule_bend(m);
  for (double far : {1e2, 1e4, 1e6})
    for (VolumeConstraint v : {VolumeConstraint::Global, VolumeConstraint::PerBone}) {
      const Eigen::RowVector3d shift = far * size * Eigen::RowVector3d(0.7, -0.3, 0.5);
      for (Eigen::Index k = 0; k < c.targets.rows(); ++k) c.targets.row(k) = m.V.row(c.vertices[static_cast<size_t>(k)]) + shift;
      DeformOptions o = volume_options(v == VolumeConstraint::Global ? Method::Arap : Method::SkeletonArap);
      o.volume = v;
      const DeformResult r = deform(m, c, o, {}, &skeleton);
      const std::string what = to_string(v) + " at " + std::to_string(far) + " sizes";
      // (1e6 sizes out, the coordinates themselves keep about 1e-10 of the shape's size,
      // and the report measures the volume from them.)
      EXPECT_LT(r.volume_target_error, far < 1e5 ? 1e-10 : 1e-8) << what;
      EXPECT_LT(test::max_distance(r.U, m.V.rowwise() + shift), 1e-6 * far * size) << what;  // the digits |x| leaves
      EXPECT_LT(test::max_distance(r.U, m.V.rowwise() + shift), 1e-3 * size) << what;
    }
}

TEST(Volume, KeepsMoreVolumeThanPlainArapOnTheBend) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  DeformOptions plain;
  const DeformResult a = deform(m, c, plain), v = deform(m, c, volume_options(Method::Arap));
  EXPECT_GT(a.errors.volume_error, 0.05);
  EXPECT_LT(v.errors.volume_error, 1e-10);
  EXPECT_TRUE(v.U.allFinite());
}

TEST(Volume, RigidMotionStaysRigid) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::rigid_motion_of_capsule_ends(m, 3, Eigen::RowVector3d(1, 2, 3));
  Deformer d(m, volume_options(Method::Arap));
  EXPECT_LT(test::max_distance(test::solve_to_convergence(d, c), c.expected), 1e-6 * bounding_box_diagonal(m.V));
}

TEST(Volume, OpenMeshIsRefusedWithAClearMessage) {
  const Mesh grid = make_grid(6);
  try {
    Deformer d(grid, volume_options(Method::Arap));
    FAIL() << "expected MeshError";
  } catch (const MeshError& e) {
    EXPECT_THAT(e.what(), HasSubstr("needs a closed mesh"));
    EXPECT_THAT(e.what(), HasSubstr("boundary edges"));
  }
  EXPECT_THROW(Deformer(make_icosphere(1, 1), volume_options(Method::Lse)), InvalidInput);
}

TEST(Volume, RefreshBelowOneIsRefusedAsTheFanRefreshIs) {
  // volume_refresh 0 (or -3) used to be taken silently as "every step".
  for (int refresh : {0, -3}) {
    DeformOptions o = volume_options(Method::Arap);
    o.volume_refresh = refresh;
    try {
      Deformer d(make_icosphere(1, 1), o);
      FAIL() << "expected InvalidInput for volume_refresh " << refresh;
    } catch (const InvalidInput& e) {
      EXPECT_THAT(e.what(), HasSubstr("the volume refresh must be at least 1"));
      EXPECT_THAT(e.what(), HasSubstr("got " + std::to_string(refresh)));
    }
  }
  DeformOptions o = volume_options(Method::Arap);
  o.volume_refresh = 1;
  EXPECT_NO_THROW(Deformer(make_icosphere(1, 1), o));
}

TEST(Volume, RandomDragsStayFiniteAndAtTheTarget) {
  const Mesh m = make_capsule(1, 8, 16, 24);
  const auto c = test::capsule_bend(m);
  const double rest = signed_volume(m.V, m.F), diag = bounding_box_diagonal(m.V);
  Deformer d(m, volume_options(Method::Arap));
  d.set_constraints(c.vertices);
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::MatrixX3d U;
  SolveOptions so;
  so.iterations = 10;
  for (int drag = 0; drag < 50; ++drag) {
    Eigen::RowVector3d t(u(rng), u(rng), u(rng));
    t *= 0.5 * diag * std::abs(u(rng)) / std::max(1e-12, t.norm());
    Eigen::MatrixX3d targets = c.targets;
    for (size_t k = 0; k < c.vertices.size(); ++k)
      if (m.V(c.vertices[k], 2) > 4) targets.row(static_cast<Eigen::Index>(k)) = m.V.row(c.vertices[k]) + t;
    d.solve(targets, U, so);
    so.warm_start = true;
    ASSERT_TRUE(U.allFinite()) << "drag " << drag;
    EXPECT_NEAR(signed_volume(U, m.F) / rest, 1.0, 1e-10) << "drag " << drag;
  }
}

// Summed about the coordinates' origin, the triple products a·(b × c) cancel down to the
// volume from terms of |x|³: the protocol capsule moved by (5e6, 5e6, 0) had a volume of
// 28.4032 instead of 28.41834 (skelarap info) and the constraint ended 0.47% off its
// target with a warning; at 1e7 the volume was 3.8% off. The sums now take the positions
// about the mesh (VolumeFrame), so the bend gives the same figures anywhere. Compared with
// the same geometry at the origin (moving the capsule rounds its coordinates by up to
// 1e-9: its volume changes by 1.4e-9), the solves are the same: the deformer works
// relative to a point of the mesh (Deformer::Impl::origin; in absolute coordinates plain
// ARAP's positions differed by up to 1e-6 at 1e7, about cond(A) ε |x|), so what is left
// is the rounding of the result's coordinates, ulp(1e7) = 1.9e-9.
TEST(Volume, FarFromTheOriginTheVolumesAndTheConstraintAreTheSame) {
  SKELARAP_SHARED_MESH(capsule, "bench/meshes/capsule_434.off");
  const ResolvedConstraints bend = test::capsule_bend(capsule);
  EXPECT_NEAR(signed_volume(capsule.V, capsule.F), 28.41834, 1e-5);
  for (const double offset : {5e6, 1e7}) {
    SCOPED_TRACE(offset);
    const Eigen::RowVector3d t(offset, offset, 0);
    const Mesh far = test::translated(capsule, t);
    const Mesh back = test::translated(far, -t);  // the same geometry at the origin (x − t is exact here)
    const double volume = signed_volume(back.V, back.F);
    EXPECT_NEAR(diagnose_mesh(far).volume / volume, 1.0, 1e-14);
    EXPECT_NEAR(volume / signed_volume(capsule.V, capsule.F), 1.0, 1e-8);
    const ResolvedConstraints c = test::translated(bend, t);
    const DeformResult plain = deform(back, bend, DeformOptions{}), p = deform(far, c, DeformOptions{});
    EXPECT_NEAR(p.errors.volume_rest / volume, 1.0, 1e-14);
    EXPECT_NEAR(p.errors.volume_error, plain.errors.volume_error, 1e-8);
    EXPECT_LT(test::max_distance(p.U.rowwise() - t, plain.U), 4e-9);
    const DeformResult held = deform(back, bend, volume_options(Method::Arap)), h = deform(far, c, volume_options(Method::Arap));
    EXPECT_LT(h.volume_target_error, 1e-10);
    EXPECT_NEAR(h.errors.volume_error, held.errors.volume_error, 1e-10);
    EXPECT_TRUE(h.warnings.empty()) << h.warnings.front();
    EXPECT_LT(test::max_distance(h.U.rowwise() - t, held.U), 4e-9);
  }
}

// One corner pulled far out (a spike 1e6–1e8 times the capsule's size, along (1, 1, 1)):
// with the frame's origin at its bounding box's centre, the rest of the surface lay far
// from it, its coordinates there rounded to ulp(5e6), and the volume lost digits (0.7%,
// 40% and 30-fold off). The origin is now the median of a sample of corners, inside the
// surface: 3e-15 at most. Checked against the same sum taken in long double about a
// vertex of the capsule.
TEST(Volume, OneCornerFarOutDoesNotCostTheVolumeItsDigits) {
  SKELARAP_SHARED_MESH(capsule, "bench/meshes/capsule_1794.off");
  Eigen::Index top = 0;
  capsule.V.col(2).maxCoeff(&top);
  for (const double out : {1e6, 1e7, 1e8}) {
    SCOPED_TRACE(out);
    Mesh spiked = capsule;
    spiked.V.row(top).array() += out;
    long double sum = 0;
    const Eigen::RowVector3d o = spiked.V.row(0);
    for (Eigen::Index f = 0; f < spiked.F.rows(); ++f) sum += test::long_double_triple(spiked.V, spiked.F, f, o);
    const double expected = static_cast<double>(sum / 6);
    EXPECT_NEAR(signed_volume(spiked.V, spiked.F) / expected, 1.0, 1e-9);
    const DeformationErrors measured = DeformationMeter(spiked).measure(spiked.V, {}, Eigen::MatrixX3d(0, 3));
    EXPECT_EQ(measured.volume, signed_volume(spiked.V, spiked.F));  // the meter's frame is the same, to the bit
    EXPECT_EQ(measured.volume_rest, measured.volume);
  }
}

// The constraint's sums grow as the mesh's size L: volumes as L³, the cubic's leading
// coefficient vol(A⁻¹ ∇vol) as L⁶. Scaled by 1e20–1e50 the icosphere's volume ended
// 4.4e-6 off its target ("cannot reach it"; Newton stopped on an absolute step size),
// and from about 1e55 the solve raised "non-finite positions", where plain ARAP holds
// to 1e80 and coordinates up to 1e100 are accepted. The sums are now in units of the
// rest mesh's size (VolumeFrame), the same at every scale.
TEST(Volume, HeldAtEveryScaleOfTheCoordinates) {
  // (One vertex dragged by 0.3, a neighbour held. Beyond 1e77 the plain ARAP of this drag
  // ended 1% off its shape at unit size as well: the cotangent weights' cross products
  // overflowed, Laplacian.CotangentIsTheSameAtEveryScale.)
  const Mesh sphere = make_icosphere(1, 2);
  Eigen::MatrixX3d unit_result;
  for (const double k : {1.0, 1e-100, 1e-30, 1e10, 1e20, 1e50, 1e55, 1e80, 1e100}) {
    SCOPED_TRACE(k);
    const Mesh m{sphere.V * k, sphere.F};
    ResolvedConstraints c;
    c.vertices = {0, 1};
    c.targets = m.V.topRows(2);
    c.targets(0, 0) += 0.3 * k;
    const DeformResult r = deform(m, c, volume_options(Method::Arap));
    ASSERT_TRUE(r.U.allFinite());
    EXPECT_LT(r.volume_target_error, 1e-10);
    EXPECT_NEAR(signed_volume(r.U, m.F) / signed_volume(m.V, m.F), 1.0, 1e-10);
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
    if (k == 1.0) unit_result = r.U;
    EXPECT_LT(test::max_distance(r.U / k, unit_result), 1e-9);
  }
}

// The cubic's face sums (detail/volume_terms.h, vectorized) against the triple
// products written out, on a random mesh with random directions, at every block
// boundary the kernel can see (odd and even face counts, an empty range).
TEST(Volume, FaceTermsMatchTheTripleProducts) {
  const Mesh m = make_capsule(1, 8, 13, 17);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-2, 2);
  Eigen::MatrixX3d X = m.V, D(m.vertex_count(), 3);
  for (Eigen::Index i = 0; i < X.rows(); ++i)
    for (int c = 0; c < 3; ++c) X(i, c) += 0.1 * u(rng), D(i, c) = u(rng);
  std::vector<detail::Row4> x(X.rows()), d(X.rows());
  detail::pack_rows(X, 0, static_cast<int>(X.rows()), false, x.data());
  detail::pack_rows(D, 0, static_cast<int>(X.rows()), true, d.data());
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(x[5].v[i], X(5, i));
    EXPECT_EQ(d[5].v[i], D(5, (i + 2) % 3));  // (z, x, y)
  }
  EXPECT_EQ(x[5].v[3], 0.0);
  const int *f0 = m.F.col(0).data(), *f1 = m.F.col(1).data(), *f2 = m.F.col(2).data();
  const int faces = static_cast<int>(m.F.rows());
  for (auto [lo, hi] : {std::pair{0, faces}, std::pair{1, faces}, std::pair{7, 8}, std::pair{4, 4}}) {
    double volume = 0, slope = 0;
    for (int f = lo; f < hi; ++f) {
      const Eigen::Vector3d a = X.row(f0[f]), b = X.row(f1[f]), c = X.row(f2[f]);
      const Eigen::Vector3d al = D.row(f0[f]), be = D.row(f1[f]), ga = D.row(f2[f]);
      volume += a.dot(b.cross(c));
      slope += al.dot(b.cross(c)) + be.dot(c.cross(a)) + ga.dot(a.cross(b));
    }
    const auto terms = detail::face_volume_terms(f0, f1, f2, lo, hi, x.data(), d.data());
    const double scale = 1 + std::abs(volume) + std::abs(slope);
    EXPECT_NEAR(terms[0], volume, 1e-12 * scale) << lo << ".." << hi;
    EXPECT_NEAR(terms[1], slope, 1e-12 * scale) << lo << ".." << hi;
  }
  // The terms are 6 vol and the derivative of 6 vol along D.
  const double h = 1e-6;
  const auto terms = detail::face_volume_terms(f0, f1, f2, 0, faces, x.data(), d.data());
  EXPECT_NEAR(terms[0], 6 * signed_volume(X, m.F), 1e-10 * std::abs(terms[0]));
  const Eigen::MatrixX3d Xp = X + h * D, Xm = X - h * D;
  EXPECT_NEAR(terms[1], 6 * (signed_volume(Xp, m.F) - signed_volume(Xm, m.F)) / (2 * h), 1e-5 * (1 + std::abs(terms[1])));
}

TEST(Volume, FaceTermsOfSeveralDirectionsMatchOneAtATime) {
  // face_volume_terms_multi (the per-bone constraint's face pass) against the
  // one-direction kernel, for every count it takes.
  const Mesh m = make_capsule(1, 8, 13, 17);
  const int n = m.vertex_count(), faces = static_cast<int>(m.F.rows());
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-2, 2);
  Eigen::MatrixX3d X = m.V;
  std::vector<std::vector<detail::Row4>> d(detail::kMaxFaceDirections, std::vector<detail::Row4>(n));
  std::vector<const detail::Row4*> pointers;
  for (auto& rows : d) {
    Eigen::MatrixX3d D(n, 3);
    for (Eigen::Index i = 0; i < D.size(); ++i) D.data()[i] = u(rng);
    detail::pack_rows(D, 0, n, true, rows.data());
    pointers.push_back(rows.data());
  }
  std::vector<detail::Row4> x(n);
  detail::pack_rows(X, 0, n, false, x.data());
  const int *f0 = m.F.col(0).data(), *f1 = m.F.col(1).data(), *f2 = m.F.col(2).data();
  for (int count = 1; count <= detail::kMaxFaceDirections; ++count) {
    std::vector<double> sums(1 + count);
    detail::face_volume_terms_multi(f0, f1, f2, 3, faces, x.data(), pointers.data(), count, sums.data());
    for (int q = 0; q < count; ++q) {
      const auto one = detail::face_volume_terms(f0, f1, f2, 3, faces, x.data(), pointers[q]);
      EXPECT_NEAR(sums[0], one[0], 1e-12 * std::abs(one[0])) << count;
      EXPECT_NEAR(sums[1 + q], one[1], 1e-12 * (1 + std::abs(one[1]))) << count << " directions, direction " << q;
    }
  }
}

// Issue 4 bounds the edge error with the option at 1.1x that without it after 10
// iterations. The converged shapes themselves are further apart on the protocol's 434-
// and 1,794-vertex capsules (about 1.13x and 1.34x), and the ratio climbs from about
// 1.04 after the first iterations toward the converged one, the sooner the faster the
// iteration converges: the plain local-global scheme stays within the bound after 10
// iterations, the default Anderson-accelerated one is further along. A bound at a fixed
// iteration count below the converged ratio is met by converging slowly.
TEST(Volume, EdgeErrorRatioClimbsTowardTheConvergedShapesOne) {
  for (const char* name : {"capsule_434.off", "capsule_1794.off"}) {
    SCOPED_TRACE(name);
    SKELARAP_SHARED_MESH(m, std::filesystem::path("bench/meshes") / name);
    const auto c = test::capsule_bend(m);
    auto edge_error = [&](bool volume, int iterations, int anderson) {
      DeformOptions o = volume ? volume_options(Method::Arap) : DeformOptions{};
      SolveOptions so;
      so.iterations = iterations;
      so.anderson_window = anderson;
      return deform(m, c, o, so).errors.edge_error;
    };
    const double first = edge_error(true, 1, 0) / edge_error(false, 1, 0);
    const double plain_10 = edge_error(true, 10, 0) / edge_error(false, 10, 0);
    const double accelerated_10 = edge_error(true, 10, 4) / edge_error(false, 10, 4);
    const double converged = edge_error(true, 1000, 4) / edge_error(false, 1000, 4);
    std::printf("[ ratio    ] %s: edge error with / without the volume option: after 1 iteration %.3f, after 10 "
                "%.3f (plain) and %.3f (Anderson), converged %.3f\n",
                name, first, plain_10, accelerated_10, converged);
    EXPECT_LT(first, 1.1);
    EXPECT_LE(plain_10, 1.1);
    EXPECT_GT(converged, 1.1);
    EXPECT_LT(first, plain_10);
    EXPECT_LT(plain_10, accelerated_10);
    EXPECT_LT(accelerated_10, converged);
  }
}

TEST(Volume, TheIterationSettlesAtTheConstrainedMinimum) {
  // The volume direction's gradient is taken at the projected point, so the fixed
  // point is a KKT point of the energy on the volume's level set: the plain iteration
  // descends to it (its energy never rises) and Anderson ends at the same energy
  // without being pulled back up. With the gradient at the unconstrained solution the
  // plain iteration settled above the minimum on a slow climb (1,500 iterations on
  // the 4,034-vertex capsule: 599 rises), and Anderson rose back to it from below.
  const Mesh m = make_capsule(1, 8, 32, 64);
  const auto c = test::capsule_bend(m);
  Deformer d(m, volume_options(Method::Arap));
  d.set_constraints(c.vertices);
  auto solve = [&](int window) {
    SolveOptions so;
    so.iterations = 1500;
    so.anderson_window = window;
    Eigen::MatrixX3d U;
    return d.solve(c.targets, U, so);
  };
  const SolveReport plain = solve(0), accelerated = solve(4);
  auto rises = [](const std::vector<double>& e) {
    int count = 0;
    for (size_t k = 1; k < e.size(); ++k) count += e[k] > e[k - 1] * (1 + 1e-12);
    return count;
  };
  EXPECT_EQ(rises(plain.energy), 0);
  EXPECT_EQ(rises(accelerated.energy), 0);
  EXPECT_NEAR(accelerated.energy.back(), plain.energy.back(), 1e-8 * plain.energy.back());
  EXPECT_LE(accelerated.rejected_steps, 50);
}

TEST(Volume, BetweenRefreshesTheLaggedMultiplierConvergesAsARefreshAtEveryStepDoes) {
  // volume_lag: between the direction's refreshes the global step puts the last
  // multiplier's term into the right-hand side and corrects only the rest along the
  // kept direction. Without it the whole step goes along the stale direction: at a
  // volume scale of 1.5 Anderson takes 2-8x the iterations of a refresh at every step
  // (the cactus 795 against 122, the horse 627 against 87), its energy rising at the
  // refreshes.
  const Mesh m = make_capsule(1, 8, 24, 40);
  const auto c = test::capsule_bend(m);
  auto solve = [&](int refresh, int window, bool lag) {
    DeformOptions o = volume_options(Method::Arap, 1.5);
    o.volume_refresh = refresh;
    o.volume_lag = lag;
    Eigen::MatrixX3d U;
    return test::solve_until_converged(m, o, c, window, U);
  };
  auto rises = [](const std::vector<double>& e) {
    int count = 0;
    for (size_t k = 1; k < e.size(); ++k) count += e[k] > e[k - 1] * (1 + 1e-12);
    return count;
  };
  for (int window : {0, 4}) {
    SCOPED_TRACE(window);
    const SolveReport every = solve(1, window, false), tenth = solve(10, window, true);
    std::printf("[ refresh  ] window %d: iterations to a 1e-10 change %d (refresh every step), %d (every 10th, "
                "lagged); energy rises %d, %d\n",
                window, every.iterations, tenth.iterations, rises(every.energy), rises(tenth.energy));
    ASSERT_TRUE(every.converged);
    ASSERT_TRUE(tenth.converged);
    // (Measured: 491 against 465 plain, 142 against 146 with Anderson, 0 and 2 rises;
    // not lagged, 622 and 273, with 20 rises.)
    EXPECT_LE(tenth.iterations, (window == 0 ? 1.1 : 1.3) * every.iterations);
    EXPECT_LE(rises(tenth.energy), 5);
    EXPECT_NEAR(tenth.energy.back(), every.energy.back(), 1e-6 * every.energy.back());
  }
}
