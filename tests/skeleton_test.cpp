#include "test_util.h"

#include <gtest/gtest.h>
#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/shapes.h>
#include <skelarap/skeleton.h>

#include "detail/skeleton_fan.h"

#include <Eigen/Geometry>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <numbers>

using namespace skelarap;

namespace {

// --- helpers --------------------------------------------------------------------

// The message of the InvalidInput thrown by parse_skeleton (fails the test if none).
std::string parse_error(const std::string& text) {
  try {
    parse_skeleton(text, "bad.json");
  } catch (const InvalidInput& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InvalidInput for: " << text;
  return {};
}

double mean_edge_length(const Mesh& m) {
  double sum = 0;
  const auto edges = unique_edges(m.F);
  for (const Edge& e : edges) sum += (m.V.row(e[0]) - m.V.row(e[1])).norm();
  return sum / static_cast<double>(edges.size());
}

// Closed surface of a union of cubes of side h (outward faces, welded vertices);
// `inside(i, j, k)` says whether cell [i, i+1] x [j, j+1] x [k, k+1] (times h) is solid.
Mesh voxel_mesh(std::array<int, 3> lo, std::array<int, 3> hi, double h,
                const std::function<bool(int, int, int)>& inside) {
  std::map<std::array<int, 3>, int> index;
  std::vector<Eigen::Vector3d> V;
  std::vector<Eigen::Vector3i> F;
  auto vertex = [&](std::array<int, 3> g) {
    auto [it, added] = index.emplace(g, static_cast<int>(V.size()));
    if (added) V.emplace_back(h * g[0], h * g[1], h * g[2]);
    return it->second;
  };
  auto solid = [&](std::array<int, 3> c) {
    for (int a = 0; a < 3; ++a)
      if (c[a] < lo[a] || c[a] >= hi[a]) return false;
    return inside(c[0], c[1], c[2]);
  };
  for (int i = lo[0]; i < hi[0]; ++i)
    for (int j = lo[1]; j < hi[1]; ++j)
      for (int k = lo[2]; k < hi[2]; ++k) {
        const std::array<int, 3> c{i, j, k};
        if (!solid(c)) continue;
        for (int axis = 0; axis < 3; ++axis)
          for (int side = 0; side < 2; ++side) {
            std::array<int, 3> n = c;
            n[axis] += side ? 1 : -1;
            if (solid(n)) continue;
            const int u = (axis + 1) % 3, w = (axis + 2) % 3;  // u x w = +axis
            auto at = [&](int du, int dw) {
              std::array<int, 3> g = c;
              g[axis] += side;
              g[u] += du;
              g[w] += dw;
              return vertex(g);
            };
            const int p00 = at(0, 0), p10 = at(1, 0), p11 = at(1, 1), p01 = at(0, 1);
            if (side) {
              F.emplace_back(p00, p10, p11), F.emplace_back(p00, p11, p01);
            } else {
              F.emplace_back(p00, p11, p10), F.emplace_back(p00, p01, p11);
            }
          }
      }
  Mesh m;
  m.V.resize(static_cast<Eigen::Index>(V.size()), 3);
  for (size_t v = 0; v < V.size(); ++v) m.V.row(static_cast<Eigen::Index>(v)) = V[v].transpose();
  m.F.resize(static_cast<Eigen::Index>(F.size()), 3);
  for (size_t f = 0; f < F.size(); ++f) m.F.row(static_cast<Eigen::Index>(f)) = F[f].transpose();
  return m;
}

// A T of square tubes, cells of 0.25: trunk [-1,1]^2 x [0,10], and an arm along +x
// from the trunk to x = 5, centred on y = 0 and z = 6, of half-width arm_cells / 4.
Mesh make_t_shape(int arm_cells = 4) {
  return voxel_mesh({-4, -4, 0}, {20, 4, 40}, 0.25, [=](int i, int j, int k) {
    return i < 4 || (j >= -arm_cells && j < arm_cells && k >= 24 - arm_cells && k < 24 + arm_cells);
  });
}

// Its skeleton: trunk 0-1-2 along the z axis, arm 1-3 along +x; joint 1 is shared by 3 bones.
Skeleton t_skeleton() {
  Skeleton s;
  s.joints.resize(4, 3);
  s.joints << 0, 0, 0.5,  //
      0, 0, 6,            //
      0, 0, 9.5,          //
      4.5, 0, 6;
  s.bones = {{0, 1}, {1, 2}, {1, 3}};
  return s;
}

bool mentions(const std::vector<std::string>& warnings, const std::string& text) {
  return std::any_of(warnings.begin(), warnings.end(),
                     [&](const std::string& w) { return w.find(text) != std::string::npos; });
}

// Properties every correlation result must have, whatever the mesh.
void expect_consistent(const SkeletonEdges& r, const Mesh& m, const SkeletonOptions& o = {}) {
  const auto S = static_cast<size_t>(r.points.rows());
  ASSERT_EQ(r.point_bone.size(), S);
  ASSERT_EQ(r.edge_begin.size(), S + 1);
  EXPECT_EQ(r.edge_begin.back(), static_cast<int>(r.edges.size()));
  EXPECT_EQ(r.dropped_points, r.dropped_by_reason.total());
  for (size_t s = 0; s < S; ++s) {
    EXPECT_GE(r.edge_begin[s + 1] - r.edge_begin[s], 3) << "point " << s;
    for (int e = r.edge_begin[s]; e < r.edge_begin[s + 1]; ++e) {
      const SkeletonEdge& edge = r.edges[e];
      EXPECT_EQ(edge.point, static_cast<int>(s));
      EXPECT_GE(edge.vertex, 0);
      EXPECT_LT(edge.vertex, m.vertex_count());
      EXPECT_GE(edge.weight, o.min_weight);
      EXPECT_LE(edge.weight, o.max_weight);
      EXPECT_EQ(edge.weight, std::clamp(edge.raw_weight, o.min_weight, o.max_weight));
    }
  }
}

constexpr double kPi = std::numbers::pi;

}  // namespace

// --- parsing --------------------------------------------------------------------

TEST(SkeletonParse, ReadsJointsAndBones) {
  const Skeleton s = parse_skeleton(R"({"joints": [[0,0,0],[0,0,8],[1,0,4.5]], "bones": [[0,1],[2,1]]})");
  ASSERT_EQ(s.joints.rows(), 3);
  EXPECT_DOUBLE_EQ(s.joints(2, 0), 1.0);
  EXPECT_DOUBLE_EQ(s.joints(2, 2), 4.5);
  ASSERT_EQ(s.bones.size(), 2u);
  EXPECT_EQ(s.bones[1], (Edge{2, 1}));  // kept as written
}

TEST(SkeletonParse, ACommentIsIgnoredButMustBeAString) {
  const Skeleton s = parse_skeleton(R"({"comment": "extracted, then moved by hand", "joints": [[0,0,0],[0,0,8]], "bones": [[0,1]]})");
  EXPECT_EQ(s.joints.rows(), 2);
  EXPECT_EQ(s.bones.size(), 1u);
  EXPECT_NE(parse_error(R"({"comment": ["a"], "joints": [[0,0,0],[0,0,8]], "bones": [[0,1]]})").find("bad.json: comment: must be a string"),
            std::string::npos);
}

TEST(SkeletonParse, ErrorsNameTheFileAndTheElement) {
  struct Case {
    const char* text;
    std::vector<std::string> expected;  // substrings of the message
  };
  const std::vector<Case> cases = {
      {R"({"joints": [[0,0,0]], "bones": [[0,1]] )", {"bad.json", "not valid JSON", "column"}},
      {"", {"bad.json", "not valid JSON"}},
      {R"([1, 2])", {"bad.json", "expected an object"}},
      {R"({"bones": [[0,1]]})", {"bad.json", "missing \"joints\""}},
      {R"({"joints": [[0,0,0],[0,0,1]]})", {"missing \"bones\""}},
      {R"({"joints": {"a": 1}, "bones": [[0,1]]})", {"\"joints\" must be an array"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": 3})", {"\"bones\" must be an array"}},
      {R"({"joints": [[0,0,0],[0,1]], "bones": [[0,1]]})", {"joint 1", "3 numbers"}},
      {R"({"joints": [[0,0,0],[0,"a",1]], "bones": [[0,1]]})", {"joint 1", "3 numbers"}},
      {R"({"joints": [[0,0,0],[1e999,0,1]], "bones": [[0,1]]})", {"bad.json", "line 1, column 22: the number 1e999 is not a finite number"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1],[0]]})", {"bone 1", "2 integer joint indices"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1.5]]})", {"bone 0", "integer"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1.0]]})", {"bone 0", "integer", "(1.0 is written as a fraction: write 1)"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1],[1,2]]})", {"bone 1", "joint index 2 out of range", "2 joints"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[-1,1]]})", {"bone 0", "joint index -1 out of range"}},
      {R"({"joints": [[0,0,0],[0,0,1],[0,0,2]], "bones": [[1,2],[2,3]]})",
       {"bone 1", "joint index 3 out of range (3 joints)", "count from 0", "run from 1 to 3", "numbered from 1?"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,99999999999]]})", {"bone 0", "99999999999 out of range"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1],[1,1]]})", {"bone 1 [1, 1]", "joins joint 1 to itself"}},
      {R"({"joints": [[0,0,0],[0,0,1],[0,0,1]], "bones": [[0,1],[1,2]]})", {"bone 1 [1, 2]", "zero length"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1],[1,0]]})", {"bone 1 [1, 0]", "duplicates bone 0"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": []})", {"bad.json", "no bones"}},
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1]], "radii": [1]})", {"bad.json", "unknown key \"radii\" (expected joints, bones)"}},
      {R"({"joints": [[0,0,0],[0,0,1],[0,0,2]], "bones": [[0,1],[0,2]]})", {"bone 1 [0, 2]", "overlaps bone 0", "joint 0"}},
      // The parser kept the last one, silently.
      {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1]], "joints": [[0,0,0],[0,0,2]]})",
       {"bad.json: the key \"joints\" is given twice"}},
  };
  for (const Case& c : cases) {
    const std::string message = parse_error(c.text);
    for (const std::string& part : c.expected)
      EXPECT_NE(message.find(part), std::string::npos) << "input: " << c.text << "\nmessage: " << message
                                                       << "\nexpected: " << part;
  }
}

// The hint about numbering from 1 is given only when the indices do run from 1 to #J.
TEST(SkeletonParse, OutOfRangeIndexHintsAtOneBasedNumberingOnlyWhenItFits) {
  for (const char* text : {R"({"joints": [[0,0,0],[0,0,1]], "bones": [[0,1],[1,2]]})",    // uses joint 0
                           R"({"joints": [[0,0,0],[0,0,1],[0,0,2]], "bones": [[1,2],[2,4]]})",  // up to 4
                           R"({"joints": [[0,0,0],[0,0,1]], "bones": [[1,-1]]})"}) {
    const std::string message = parse_error(text);
    EXPECT_NE(message.find("out of range"), std::string::npos) << message;
    EXPECT_EQ(message.find("numbered from 1"), std::string::npos) << message;
  }
}

TEST(SkeletonParse, ReadErrorsAreIoErrorsNamingThePath) {
  const std::filesystem::path missing = std::filesystem::temp_directory_path() / "skelarap_no_such.skeleton.json";
  try {
    read_skeleton(missing);
    FAIL() << "no IoError";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(missing.string()), std::string::npos) << e.what();
    // and why, as the mesh readers say it
    EXPECT_NE(std::string(e.what()).find(": No such file or directory"), std::string::npos) << e.what();
  }
  EXPECT_THROW(read_skeleton(std::filesystem::temp_directory_path()), IoError);
}

TEST(SkeletonParse, ReadsAFileAndNamesItInErrors) {
  const auto dir = std::filesystem::temp_directory_path();
  const auto good = dir / "skelarap_test_good.skeleton.json", bad = dir / "skelarap_test_bad.skeleton.json";
  std::ofstream(good) << R"({"joints": [[0,0,0],[0,0,8]], "bones": [[0,1]]})";
  std::ofstream(bad) << R"({"joints": [[0,0,0],[0,0,8]], "bones": [[0,2]]})";
  EXPECT_EQ(read_skeleton(good).bones.size(), 1u);
  try {
    read_skeleton(bad);
    FAIL() << "no InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find(bad.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bone 0"), std::string::npos) << e.what();
  }
  std::filesystem::remove(good);
  std::filesystem::remove(bad);
}

TEST(SkeletonParse, ValidateChecksSkeletonsBuiltInCode) {
  Skeleton s = capsule_skeleton(8);
  EXPECT_NO_THROW(validate_skeleton(s));
  s.bones.push_back({1, 5});
  EXPECT_THROW(validate_skeleton(s), InvalidInput);
  s = capsule_skeleton(8);
  s.joints(1, 2) = std::nan("");
  try {
    validate_skeleton(s, "code");
    FAIL() << "no InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("code: joint 1 has a non-finite coordinate"), std::string::npos) << e.what();
  }
  // Joints at ±1e300 read as coinciding (their distance overflowed): named as too far.
  s = capsule_skeleton(8);
  s.joints.row(0) << -1e300, 0, 0;
  s.joints.row(1) << 1e300, 0, 0;
  EXPECT_THAT([&] { validate_skeleton(s, "code"); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr("code: joint 0 has a non-finite coordinate or one beyond ±1e100 (-1e+300, 0, 0)")));
}

// A joint nested 100,000 arrays deep overflowed the stack while its message quoted it
// (nlohmann's dump recurses): a segfault of the CLI and of the Python interpreter.
TEST(SkeletonParse, ADeeplyNestedEntryIsQuotedShortWithoutRecursingThroughIt) {
  constexpr int depth = 100000;
  const std::string nested = std::string(depth, '[') + "0" + std::string(depth, ']');
  const std::string joints = parse_error(R"({"joints": [)" + nested + R"(, [0,0,8]], "bones": [[0,1]]})");
  EXPECT_THAT(joints, ::testing::HasSubstr("bad.json: joint 0 must be [x, y, z] (3 numbers), got [[[[[[[[[...]]]]]]]]]"));
  const std::string bones = parse_error(R"({"joints": [[0,0,0], [0,0,8]], "bones": [)" + nested + "]}");
  EXPECT_THAT(bones, ::testing::HasSubstr("bad.json: bone 0 must be [i, j] (2 integer joint indices), got [[[[[[[[[...]]]]]]]]]"));
  // Long but shallow: cut at 60 characters as before.
  const std::string wide = parse_error(R"({"joints": [[0,0,0,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18,19,20,21,22]], "bones": [[0,1]]})");
  EXPECT_THAT(wide, ::testing::HasSubstr("got [0,0,0,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17,18,19,20..."));
}

// "Zero length" and "at the same place" were measured against the box of every joint: one
// that no bone uses, 1e13 away, made the bone of a capsule's axis "zero length".
TEST(SkeletonParse, AJointNoBoneUsesDoesNotSetTheScaleOfZeroLength) {
  const Skeleton s = parse_skeleton(R"({"joints": [[0,0,0], [0,0,8], [1e13,0,0]], "bones": [[0,1]]})");
  EXPECT_EQ(s.bones.size(), 1u);
  const SkeletonEdges r = correlate_skeleton(make_capsule(1, 8, 16, 24), s);
  EXPECT_GT(r.points.rows(), 10);
  EXPECT_THAT(parse_error(R"({"joints": [[0,0,0], [0,0,0], [0,0,8]], "bones": [[0,1]]})"),
              ::testing::HasSubstr("has zero length"));  // a bone of zero length is still one
}

// --- fan geometry -----------------------------------------------------------------

TEST(SkeletonFan, RegularPolygonWeightIsTanPiOverN) {
  // Both angles opposite a spoke are (π − 2π/n)/2, so W = cot(π/2 − π/n) = tan(π/n).
  for (int n : {3, 4, 5, 6, 16, 64}) {
    const Eigen::Vector3d center(0.3, -0.2, 1.7);  // anywhere, any radius
    std::vector<Eigen::Vector3d> fan;
    for (int k = 0; k < n; ++k)
      fan.push_back(center + 2.5 * Eigen::Vector3d(std::cos(2 * kPi * k / n), std::sin(2 * kPi * k / n), 0));
    const std::vector<double> w = detail::fan_cotangent_weights(center, fan);
    ASSERT_EQ(w.size(), static_cast<size_t>(n));
    for (double wi : w) EXPECT_NEAR(wi, std::tan(kPi / n), 1e-12) << "n = " << n;
    EXPECT_TRUE(detail::fan_is_star_shaped(center, Eigen::Vector3d::UnitZ(), fan));
  }
}

TEST(SkeletonFan, DegenerateTriangleGivesAFiniteWeight) {
  // fan[1] lies on the segment center-fan[0] direction: a flat triangle.
  const std::vector<Eigen::Vector3d> fan = {{1, 0, 0}, {2, 0, 0}, {0, 1, 0}, {-1, -1, 0}};
  for (double w : detail::fan_cotangent_weights(Eigen::Vector3d::Zero(), fan)) EXPECT_TRUE(std::isfinite(w));
}

TEST(SkeletonFan, StarShapeNeedsOneCounterClockwiseTurn) {
  const Eigen::Vector3d c = Eigen::Vector3d::Zero(), z = Eigen::Vector3d::UnitZ();
  auto at = [](double degrees, double height = 0) {
    return Eigen::Vector3d(std::cos(degrees * kPi / 180), std::sin(degrees * kPi / 180), height);
  };
  // Heights off the plane do not matter (projected on the cross section).
  EXPECT_TRUE(detail::fan_is_star_shaped(c, z, {at(0, 0.1), at(100, -0.1), at(200), at(300)}));
  EXPECT_FALSE(detail::fan_is_star_shaped(c, z, {at(0), at(200), at(100), at(300)}));   // out of order
  EXPECT_FALSE(detail::fan_is_star_shaped(c, z, {at(0), at(300), at(200), at(100)}));   // clockwise
  EXPECT_FALSE(detail::fan_is_star_shaped(c, z, {at(0), at(30), at(60)}));              // one side only
  EXPECT_FALSE(detail::fan_is_star_shaped(c, z, {at(0), at(190), at(270)}));            // a step > π
  EXPECT_FALSE(detail::fan_is_star_shaped(c, z, {at(0), at(120), Eigen::Vector3d(0, 0, 1)}));  // on the axis
  EXPECT_FALSE(detail::fan_is_star_shaped(c, z, {at(0), at(120)}));                     // too few
}

TEST(SkeletonFan, DistinctFanKeepsFirstOccurrences) {
  EXPECT_EQ(detail::distinct_fan({4, 4, 7, 9, 9, 4}), (std::vector<int>{4, 7, 9}));  // consecutive + wrap-around
  EXPECT_EQ(detail::distinct_fan({1, 2, 1, 3}), (std::vector<int>{1, 2, 3}));        // any earlier one
  EXPECT_EQ(detail::distinct_fan({5, 5, 5}), (std::vector<int>{5}));
}

TEST(SkeletonFan, CornersStackedAlongTheAxisAreOneDirection) {
  const Eigen::Vector3d c = Eigen::Vector3d::Zero(), z = Eigen::Vector3d::UnitZ();
  auto at = [](double degrees, double height = 0) {
    return Eigen::Vector3d(std::cos(degrees * kPi / 180), std::sin(degrees * kPi / 180), height);
  };
  // Two corners at one angle, one above the other (a ray's hit midway between two rings
  // names either): the second is dropped, here and across the wrap-around.
  EXPECT_EQ(detail::unstacked_fan(c, z, {at(0, -0.1), at(0, 0.1), at(120), at(240)}), (std::vector<int>{0, 2, 3}));
  EXPECT_EQ(detail::unstacked_fan(c, z, {at(0), at(120), at(240), at(360, 0.2)}), (std::vector<int>{0, 1, 2}));
  // Distinct angles, however close, a vertex on the axis, and a turn back stay for the star test.
  EXPECT_EQ(detail::unstacked_fan(c, z, {at(0), at(1e-6), at(120), at(240)}).size(), 4u);
  EXPECT_EQ(detail::unstacked_fan(c, z, {at(0), Eigen::Vector3d(0, 0, 1), at(120), at(240)}).size(), 4u);
  EXPECT_EQ(detail::unstacked_fan(c, z, {at(0), at(200), at(100), at(300)}).size(), 4u);
}

// --- correlation ------------------------------------------------------------------

TEST(SkeletonCorrelate, CapsuleFansAreCrossSections) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8));
  expect_consistent(r, m);
  EXPECT_EQ(r.dropped_points, 0);
  EXPECT_TRUE(r.warnings.empty()) << ::testing::PrintToString(r.warnings);
  ASSERT_EQ(r.bone_radius.size(), 1u);
  EXPECT_NEAR(r.bone_radius[0], 1.0, 1e-3);
  ASSERT_GT(r.points.rows(), 0);
  const double ring_spacing = 8.0 / 64;
  for (Eigen::Index s = 0; s < r.points.rows(); ++s) {
    const Eigen::Vector3d p = r.points.row(s);
    EXPECT_NEAR(p.head<2>().norm(), 0, 1e-12);
    EXPECT_GT(p.z(), 0);
    EXPECT_LT(p.z(), 8);
    // 16 rays, 32 segments: the rays hit at vertex angles, so all 16 vertices are distinct.
    EXPECT_EQ(r.edge_begin[s + 1] - r.edge_begin[s], 16);
    for (int e = r.edge_begin[s]; e < r.edge_begin[s + 1]; ++e) {
      const Eigen::Vector3d v = m.V.row(r.edges[e].vertex);
      EXPECT_NEAR(v.head<2>().norm(), 1.0, 1e-9);              // on the cylinder
      EXPECT_LE(std::abs(v.z() - p.z()), ring_spacing / 2 + 1e-6);  // the nearest ring
      // Nearly planar regular 16-gon: W close to tan(π/16), well inside the clamp range.
      EXPECT_NEAR(r.edges[e].raw_weight, std::tan(kPi / 16), 0.02);
    }
  }
}

TEST(SkeletonCorrelate, DefaultSpacingIsTheMeanEdgeLength) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  const double h = mean_edge_length(m);
  const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8));
  EXPECT_DOUBLE_EQ(r.spacing, h);
  const int n = static_cast<int>(std::round(8 / h));
  ASSERT_EQ(r.points.rows(), n);
  for (int k = 0; k < n; ++k) EXPECT_NEAR(r.points(k, 2), 8.0 * (k + 0.5) / n, 1e-12);  // mid-intervals

  SkeletonOptions o;
  o.spacing = 1.0;
  EXPECT_EQ(correlate_skeleton(m, capsule_skeleton(8), o).points.rows(), 8);
  o.spacing = 100;  // longer than the bone: still one point, at its middle
  const SkeletonEdges one = correlate_skeleton(m, capsule_skeleton(8), o);
  ASSERT_EQ(one.points.rows(), 1);
  EXPECT_NEAR(one.points(0, 2), 4.0, 1e-12);

  // spacing_factor scales the mean edge length; an absolute spacing overrides it.
  o = {};
  o.spacing_factor = 4;
  const SkeletonEdges wide = correlate_skeleton(m, capsule_skeleton(8), o);
  EXPECT_DOUBLE_EQ(wide.spacing, 4 * h);
  EXPECT_EQ(wide.points.rows(), static_cast<int>(std::round(8 / (4 * h))));
  o.spacing = 1.0;
  EXPECT_DOUBLE_EQ(correlate_skeleton(m, capsule_skeleton(8), o).spacing, 1.0);
}

TEST(SkeletonCorrelate, RaysFollowTheOption) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  SkeletonOptions o;
  o.rays = 8;
  const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8), o);
  expect_consistent(r, m, o);
  for (size_t s = 0; s + 1 < r.edge_begin.size(); ++s) EXPECT_EQ(r.edge_begin[s + 1] - r.edge_begin[s], 8);
  // More rays than segments: repeats are removed, the fan has at most 32 vertices.
  o.rays = 100;
  const SkeletonEdges dense = correlate_skeleton(m, capsule_skeleton(8), o);
  expect_consistent(dense, m, o);
  for (size_t s = 0; s + 1 < dense.edge_begin.size(); ++s) {
    const int count = dense.edge_begin[s + 1] - dense.edge_begin[s];
    EXPECT_GE(count, 3);
    EXPECT_LE(count, 64);  // two rings of 32
  }
}

TEST(SkeletonCorrelate, ManyRaysDoNotMakeARoundFanIrregular) {
  // On the protocol's 1,794-vertex capsule a skeleton point lies midway between two rings
  // (z = 4): a ray's hit there is as near the corner below as the one above, and the face
  // the ray hit named either. From 64 rays on, two of the fan's vertices stood at one
  // angle, a zero turn, and the point was dropped as an irregular fan.
  SKELARAP_SHARED_MESH(m, "bench/meshes/capsule_1794.off");
  for (int rays : {16, 64, 128, 1024}) {
    SCOPED_TRACE(rays);
    SkeletonOptions o;
    o.rays = rays;
    const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8), o);
    EXPECT_EQ(r.dropped_points, 0);
    expect_consistent(r, m, o);
    for (size_t s = 0; s + 1 < r.edge_begin.size(); ++s) EXPECT_LE(r.edge_begin[s + 1] - r.edge_begin[s], 64);
  }
}

TEST(SkeletonCorrelate, APartInsideAnotherIsNeitherJoinedNorReadAsTheOutside) {
  // An eye: a small sphere inside the capsule, facing outward as the capsule does. The
  // rays of the points near it hit the eye first: off the axis they read its surface as
  // the mesh's outside (3 points dropped), on the axis the points inside the eye were
  // joined to the eye alone (48 skeleton edges to it), and a joint in the eye read as
  // outside the mesh. The rays now see the surface around it alone.
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  const int capsule_vertices = capsule.vertex_count();
  const SkeletonEdges plain = correlate_skeleton(capsule, capsule_skeleton(8));
  for (const Eigen::RowVector3d& at : {Eigen::RowVector3d(0.55, 0, 4), Eigen::RowVector3d(0, 0, 4)}) {
    SCOPED_TRACE(testing::Message() << "eye at " << at);
    Mesh eye = make_icosphere(0.3, 2);
    eye.V.rowwise() += at;
    const Mesh m = test::concatenate(capsule, eye);
    SkeletonOptions o;
    o.spacing = plain.spacing;  // (the eye's short edges are left out of the default's mean too)
    const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8), o);
    EXPECT_EQ(r.dropped_points, 0);
    EXPECT_EQ(r.points.rows(), plain.points.rows());
    for (const SkeletonEdge& e : r.edges) ASSERT_LT(e.vertex, capsule_vertices);
    EXPECT_EQ(r.edges.size(), plain.edges.size());
    EXPECT_EQ(correlate_skeleton(m, capsule_skeleton(8)).spacing, plain.spacing);
    ASSERT_FALSE(r.warnings.empty());
    EXPECT_THAT(r.warnings.front(), ::testing::HasSubstr("1 part of the mesh lies inside another part (the part of vertex " +
                                              std::to_string(capsule_vertices)));
    // A joint in the eye is inside the mesh.
    const SkeletonEdges two = correlate_skeleton(m, test::z_axis_chain({0, 4, 8}), o);
    for (const std::string& w : two.warnings) EXPECT_THAT(w, ::testing::Not(::testing::HasSubstr("outside"))) << w;
  }
  // A cavity (the sphere facing inward) is the solid's own surface: the rays still see it.
  Mesh cavity = make_icosphere(0.3, 2);
  cavity.V.rowwise() += Eigen::RowVector3d(0.55, 0, 4);
  cavity.F = cavity.F.rowwise().reverse().eval();
  const SkeletonEdges hollow = correlate_skeleton(test::concatenate(capsule, cavity), capsule_skeleton(8));
  for (const std::string& w : hollow.warnings) EXPECT_THAT(w, ::testing::Not(::testing::HasSubstr("inside another part")));
}

TEST(SkeletonCorrelate, PartsThatTouchOverlapOrSitInACavityAreNotInsideEachOther) {
  // Judged by one face centroid against each other part alone, these were "inside": the
  // upper of two stacked cubes (its bottom on the lower's top: 4 of 8 points dropped),
  // both of two overlapping cubes (no faces left: "the mesh has no edges"), a ball in a
  // hollow shell (its own bone's points then outside).
  auto box = [](double x0, double z0, double x1, double z1) {
    return make_box(Eigen::Vector3d(x0, -1, z0), Eigen::Vector3d(x1, 1, z1), 4);
  };
  auto no_inner_part = [](const SkeletonEdges& r) {
    for (const std::string& w : r.warnings) EXPECT_THAT(w, ::testing::Not(::testing::HasSubstr("inside another part")));
  };
  const SkeletonEdges stacked = correlate_skeleton(test::concatenate(box(-1, 0, 1, 2), box(-1, 2, 1, 4)), test::z_axis_chain({0.2, 3.8}));
  no_inner_part(stacked);
  const SkeletonEdges overlapping =
      correlate_skeleton(test::concatenate(box(-1, 0, 1, 2), box(-0.5, 1, 1.5, 3)), test::z_axis_chain({0.2, 1.8}));
  no_inner_part(overlapping);
  Mesh hollow = make_icosphere(2, 3), cavity = make_icosphere(1.5, 3);
  cavity.F = cavity.F.rowwise().reverse().eval();
  const Mesh rattle = test::concatenate(test::concatenate(hollow, cavity), make_icosphere(0.5, 3));
  const SkeletonEdges ball = correlate_skeleton(rattle, test::z_axis_chain({-0.3, 0.3}));
  no_inner_part(ball);
  for (const std::string& w : ball.warnings) EXPECT_THAT(w, ::testing::Not(::testing::HasSubstr("outside"))) << w;
  // An open part (a ground quad) whose "volume" outweighs the closed parts' does not turn
  // them into cavities: the eye is still found.
  Mesh ground;
  ground.V.resize(4, 3);
  ground.V << -10, -10, -1.5, 10, -10, -1.5, 10, 10, -1.5, -10, 10, -1.5;
  ground.F.resize(2, 3);
  ground.F << 0, 1, 2, 0, 2, 3;
  Mesh eye = make_icosphere(0.3, 2);
  eye.V.rowwise() += Eigen::RowVector3d(0.55, 0, 4);
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  for (const bool up : {true, false}) {
    Mesh quad = ground;
    if (!up) quad.F = quad.F.rowwise().reverse().eval();
    const SkeletonEdges r = correlate_skeleton(test::concatenate(test::concatenate(capsule, eye), quad), capsule_skeleton(8));
    EXPECT_TRUE(std::any_of(r.warnings.begin(), r.warnings.end(),
                            [](const std::string& w) { return w.find("1 part of the mesh lies inside") != std::string::npos; }))
        << (up ? "quad facing up" : "quad facing down");
  }
  for (const SkeletonEdge& e : ball.edges) EXPECT_GE(e.vertex, hollow.vertex_count() + cavity.vertex_count());
}

TEST(SkeletonCorrelate, APropBesideTheBodyLeavesTheDefaultSpacingAndTheBodysDeformation) {
  // A finely tessellated ball beside the capsule, that no ray reaches: the default
  // spacing was the mean edge of the whole mesh, 0.104 instead of the capsule's 0.185, so
  // the prop gave the capsule 77 points instead of 43 and another deformation (0.25 apart
  // after the bend's 10 iterations; on the 4,034-vertex capsule the volume lost was 1.3%
  // instead of 3.9%). It is now the mean edge of the parts the rays reach.
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  const Mesh with_prop = test::concatenate(capsule, test::translated(make_icosphere(0.3, 4), Eigen::RowVector3d(5, 0, 4)));
  const Skeleton skeleton = capsule_skeleton(8);
  const SkeletonEdges alone = correlate_skeleton(capsule, skeleton), beside = correlate_skeleton(with_prop, skeleton);
  EXPECT_EQ(beside.spacing, alone.spacing);
  EXPECT_EQ(beside.points.rows(), alone.points.rows());
  EXPECT_EQ(beside.edges.size(), alone.edges.size());
  EXPECT_LT(diagnose_mesh(with_prop).mean_edge_length, 0.8 * alone.spacing);  // (what the whole mesh's mean gave)
  EXPECT_FALSE(mentions(beside.warnings, "inflated")) << ::testing::PrintToString(beside.warnings);  // (the prop's short edges made the mean 4x the median)
  // A part that the rays reach counts: the same ball around the capsule's middle, cut
  // by the capsule (a collar), is joined and makes the spacing finer.
  const Mesh collar = test::concatenate(capsule, test::translated(make_icosphere(1.2, 4), Eigen::RowVector3d(0, 0, 4)));
  EXPECT_LT(correlate_skeleton(collar, skeleton).spacing, alone.spacing);

  // Nor does a prop far away make the skeleton small for the mesh: it was 8% of the
  // size of the capsule with a ball 100 away ("is it this mesh's skeleton?").
  const Mesh far_prop = test::concatenate(capsule, test::translated(make_icosphere(0.3, 2), Eigen::RowVector3d(100, 0, 0)));
  EXPECT_FALSE(mentions(correlate_skeleton(far_prop, skeleton).warnings, "this mesh's skeleton"));
  Skeleton tiny = skeleton;
  tiny.joints.row(1) << 0, 0, 0.5;  // (a skeleton much smaller than the parts it is in still is)
  EXPECT_TRUE(mentions(correlate_skeleton(far_prop, tiny).warnings, "of the size of the parts its rays reach"));

  const ResolvedConstraints bend = test::capsule_bend(capsule);  // (the prop's vertices come after, free)
  DeformOptions o;
  o.method = Method::SkeletonArap;  // (10 iterations)
  const Eigen::MatrixX3d U = deform(capsule, bend, o, {}, &skeleton).U;
  const Eigen::MatrixX3d U_beside = deform(with_prop, bend, o, {}, &skeleton).U;
  EXPECT_LT((U_beside.topRows(capsule.vertex_count()) - U).cwiseAbs().maxCoeff(), 1e-6);  // (before: 0.25; now the round-off of another order)
}

TEST(SkeletonCorrelate, APartExportedInsideOutKeepsItsPointsAndTheOthers) {
  // The capsule beside a sphere whose faces wind inward. The orientation was the whole
  // mesh's: with the larger sphere the capsule read as a cavity and all points were
  // dropped ("lies outside the mesh"); with the smaller, the sphere's bone lost its
  // points. Each solid now faces out as its outermost part does.
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  const int capsule_vertices = capsule.vertex_count();
  Skeleton s;
  s.joints.resize(4, 3);
  s.joints << 0, 0, 0, 0, 0, 8, 10, 0, 3.5, 10, 0, 4.5;
  s.bones = {{0, 1}, {2, 3}};
  for (const double radius : {1.5, 3.0}) {
    SCOPED_TRACE(testing::Message() << "sphere of radius " << radius);
    Mesh sphere = test::translated(make_icosphere(radius, 3), Eigen::RowVector3d(10, 0, 4));
    const Mesh outward = test::concatenate(capsule, sphere);
    sphere.F = sphere.F.rowwise().reverse().eval();
    const Mesh m = test::concatenate(capsule, sphere);
    SkeletonOptions o;
    o.spacing = 0.25;
    const SkeletonEdges r = correlate_skeleton(m, s, o), right = correlate_skeleton(outward, s, o);
    EXPECT_EQ(r.dropped_points, 0);
    EXPECT_EQ(r.points.rows(), right.points.rows());
    EXPECT_EQ(r.edges.size(), right.edges.size());
    int sphere_points = 0;
    for (int bone : r.point_bone) sphere_points += bone == 1;
    EXPECT_GT(sphere_points, 0);
    EXPECT_TRUE(mentions(r.warnings, "1 part of the mesh is inside-out (the part of vertex " + std::to_string(capsule_vertices) +
                                         ", 642 vertices)")) << ::testing::PrintToString(r.warnings);
    EXPECT_FALSE(mentions(right.warnings, "inside-out"));
  }
  // An eye in a head, both exported inside-out (a mirror takes the parts inside along),
  // is an eye; a nub half out of the capsule winding inward is no cavity (around half its
  // vertices, it was one, without a word).
  Mesh head = test::translated(make_icosphere(3, 3), Eigen::RowVector3d(10, 0, 4));
  Mesh eye = test::translated(make_icosphere(0.5, 2), Eigen::RowVector3d(11, 0, 4));
  head.F = head.F.rowwise().reverse().eval(), eye.F = eye.F.rowwise().reverse().eval();
  const SkeletonEdges with_eye = correlate_skeleton(test::concatenate(test::concatenate(capsule, head), eye), s);
  EXPECT_TRUE(mentions(with_eye.warnings, "1 part of the mesh lies inside another part (the part of vertex " +
                                              std::to_string(capsule_vertices + 642))) << ::testing::PrintToString(with_eye.warnings);
  EXPECT_TRUE(mentions(with_eye.warnings, "1 part of the mesh is inside-out (the part of vertex " + std::to_string(capsule_vertices) + ","));
  Mesh nub = test::translated(make_icosphere(0.4, 2), Eigen::RowVector3d(1, 0, 4));
  nub.F = nub.F.rowwise().reverse().eval();
  const SkeletonEdges with_nub = correlate_skeleton(test::concatenate(capsule, nub), capsule_skeleton(8));
  EXPECT_TRUE(mentions(with_nub.warnings, "1 part of the mesh is inside-out (the part of vertex " + std::to_string(capsule_vertices)))
      << ::testing::PrintToString(with_nub.warnings);
  // Faces that all wind inward are the mesh's orientation, not a part inside out.
  Mesh inverted = test::concatenate(capsule, test::translated(make_icosphere(3, 3), Eigen::RowVector3d(10, 0, 4)));
  inverted.F = inverted.F.rowwise().reverse().eval();
  const SkeletonEdges r = correlate_skeleton(inverted, s);
  EXPECT_EQ(r.dropped_by_reason.outside, 0);
  EXPECT_FALSE(mentions(r.warnings, "inside-out"));
}

TEST(SkeletonCorrelate, InnerPartsAreFoundAmongManyPartsOpenOnesAndNestedOnes) {
  // Found by an audit: the inner-part test was off above 64 parts and on any mesh with an
  // open part (a hat), and a part inside two surfaces (a pupil in an eye in the head)
  // read as outside by the parity of both; an overlapping helmet made the head's joint
  // read as outside. Each part is now judged against each closed part on its own.
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  Mesh eye = make_icosphere(0.3, 2), pupil = make_icosphere(0.1, 1);
  eye.V.rowwise() += Eigen::RowVector3d(0.55, 0, 4);
  pupil.V.rowwise() += Eigen::RowVector3d(0.6, 0, 4);
  Mesh m = test::concatenate(test::concatenate(capsule, eye), pupil);
  for (int k = 0; k < 70; ++k) {  // buttons on the outside
    Mesh button = make_icosphere(0.05, 0);
    button.V.rowwise() += Eigen::RowVector3d(1.1 * std::cos(0.3 * k), 1.1 * std::sin(0.3 * k), 0.1 * k);
    m = test::concatenate(m, button);
  }
  Mesh hat = make_sphere(1.2, 16, 8);  // a hemisphere above the top: open
  Eigen::MatrixX3i upper(0, 3);
  for (Eigen::Index f = 0; f < hat.F.rows(); ++f)
    if ((hat.V.row(hat.F(f, 0)) + hat.V.row(hat.F(f, 1)) + hat.V.row(hat.F(f, 2)))(2) > 0)
      upper.conservativeResize(upper.rows() + 1, 3), upper.row(upper.rows() - 1) = hat.F.row(f);
  hat.F = upper;
  hat.V.col(2).array() += 8.5;
  m = test::concatenate(m, hat);
  const SkeletonEdges r = correlate_skeleton(m, test::z_axis_chain({0, 4, 8}));
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_THAT(r.warnings.front(), ::testing::HasSubstr("2 parts of the mesh lie inside another part (the part of vertex " +
                                                       std::to_string(capsule.vertex_count()) + ", 162 vertices; the part of vertex " +
                                                       std::to_string(capsule.vertex_count() + 162) + ", 42 vertices)"));
  EXPECT_EQ(r.dropped_by_reason.outside, 0);
  for (const SkeletonEdge& e : r.edges) ASSERT_LT(e.vertex, capsule.vertex_count());
  // A helmet overlapping the head: the joint inside both is inside.
  Mesh helmet = make_icosphere(1.3, 3);
  helmet.V.rowwise() += Eigen::RowVector3d(0, 0, 8.5);
  const SkeletonEdges helmeted = correlate_skeleton(test::concatenate(capsule, helmet), test::z_axis_chain({0, 4, 8}));
  for (const std::string& w : helmeted.warnings) EXPECT_THAT(w, ::testing::Not(::testing::HasSubstr("joint 2")));
}

TEST(SkeletonCorrelate, SkeletonOutsideTheMeshThrows) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  Skeleton s = capsule_skeleton(8);
  s.joints.col(0).array() += 5;  // beside the capsule
  try {
    correlate_skeleton(m, s);
    FAIL() << "no InvalidInput";
  } catch (const InvalidInput& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("lies outside the mesh"), std::string::npos) << message;
    EXPECT_NE(message.find("bone 0 [0, 1]"), std::string::npos) << message;
    EXPECT_NE(message.find("joint 0"), std::string::npos) << message;
  }
}

TEST(SkeletonCorrelate, PartlyOutsideSkeletonWarnsAndKeepsTheInsidePoints) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  Skeleton s = capsule_skeleton(8);
  s.joints.row(1) << 0, 0, 12;  // the top joint is 3 beyond the cap
  SkeletonOptions o;
  o.spacing = 0.25;
  const SkeletonEdges r = correlate_skeleton(m, s, o);
  expect_consistent(r, m, o);
  EXPECT_GT(r.dropped_by_reason.outside, 0);
  EXPECT_TRUE(mentions(r.warnings, "joint 1")) << "warnings: " << r.warnings.size();
  EXPECT_TRUE(mentions(r.warnings, "outside the surface"));
  EXPECT_FALSE(mentions(r.warnings, "joint 0"));
  for (Eigen::Index k = 0; k < r.points.rows(); ++k) EXPECT_LT(r.points(k, 2), 9.0);
}

TEST(SkeletonCorrelate, MostJointsOutsideAsksWhetherItIsThisMeshsSkeleton) {
  // A skeleton used on a moved or scaled copy of its mesh (or on another model) gave only
  // the per-joint and per-bone warnings; now the first says what they point to. One joint
  // out of two outside (the test above) is a skeleton of this mesh that overreaches: no
  // such warning.
  const Mesh m = test::translated(make_capsule(1, 8, 32, 64), Eigen::RowVector3d(0, 0, 5.5));  // z from 4.5 to 14.5
  const Skeleton s = test::z_axis_chain({0, 2, 4, 6, 8});  // joints 0, 2, 4 below it
  SkeletonOptions o;
  o.spacing = 0.25;
  const SkeletonEdges r = correlate_skeleton(m, s, o);
  ASSERT_GT(r.points.rows(), 0);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.front().find("3 of its 5 joints lie outside the surface: is it this mesh's skeleton"),
            std::string::npos) << r.warnings.front();
  const SkeletonEdges fits = correlate_skeleton(make_capsule(1, 8, 32, 64), s, o);
  EXPECT_FALSE(mentions(fits.warnings, "this mesh's skeleton")) << ::testing::PrintToString(fits.warnings);
}

TEST(SkeletonCorrelate, BranchedSkeletonKeepsJointsClear) {
  const Mesh m = make_t_shape();
  const Skeleton s = t_skeleton();
  const SkeletonEdges r = correlate_skeleton(m, s);
  expect_consistent(r, m);
  const Eigen::Vector3d shared = s.joints.row(1);
  std::vector<int> per_bone(3, 0);
  for (Eigen::Index k = 0; k < r.points.rows(); ++k) {
    ++per_bone[r.point_bone[k]];
    // The trunk and the arm are 2 wide and meet at 90°: each bone's cross sections
    // (half-width 1, up to √2 across the corners) stay out of the others' territory
    // only from distance 1 · cot(45°) = 1 on.
    EXPECT_GE((r.points.row(k).transpose() - shared).norm(), 1.0 - 1e-9) << "point " << k;
  }
  for (int b = 0; b < 3; ++b) EXPECT_GT(per_bone[b], 0) << "bone " << b;
  EXPECT_GT(r.dropped_by_reason.near_joint, 0);
  EXPECT_TRUE(mentions(r.warnings, "near a shared joint"));
  // The fan vertices of an arm point lie on the arm's walls, in its cross-section plane.
  for (size_t k = 0; k < r.point_bone.size(); ++k) {
    if (r.point_bone[k] != 2) continue;
    for (int e = r.edge_begin[k]; e < r.edge_begin[k + 1]; ++e)
      EXPECT_NEAR(m.V(r.edges[e].vertex, 0), r.points(static_cast<Eigen::Index>(k), 0), 0.25 / 2 + 1e-6);
  }
}

// Axis edges: consecutive kept points of a bone, and across a joint the end points of
// every two bones meeting there, so the skeleton points form one connected graph.
TEST(SkeletonCorrelate, AxisEdgesJoinThePointsAlongTheSkeletonAndAcrossJoints) {
  const Mesh m = make_t_shape();
  const Skeleton s = t_skeleton();
  const SkeletonEdges r = correlate_skeleton(m, s);
  const int S = static_cast<int>(r.points.rows());
  ASSERT_GT(S, 3);
  int within = 0, across = 0;
  for (const Edge& e : r.axis_edges) {
    ASSERT_GE(e[0], 0);
    ASSERT_LT(e[1], S);
    ASSERT_LT(e[0], e[1]);
    if (r.point_bone[e[0]] == r.point_bone[e[1]]) {
      ++within;
      EXPECT_EQ(e[1], e[0] + 1) << "consecutive points of a bone";
      EXPECT_NEAR((r.points.row(e[1]) - r.points.row(e[0])).norm(), r.spacing, 0.5 * r.spacing);
    } else {
      ++across;
      // Both ends are the points of their bones nearest to the shared joint 1.
      for (int end : {e[0], e[1]}) {
        const double d = (r.points.row(end) - s.joints.row(1)).norm();
        for (int k = 0; k < S; ++k)
          if (r.point_bone[k] == r.point_bone[end]) EXPECT_LE(d, (r.points.row(k) - s.joints.row(1)).norm() + 1e-12);
      }
    }
  }
  EXPECT_EQ(within, S - 3);  // three bones, all with kept points
  EXPECT_EQ(across, 3);      // the three pairs of bones at joint 1
  EXPECT_EQ(connected_components(S, r.axis_edges).count, 1);

  // A bone with no kept point (here: shorter than the joint rule's margin) is bridged.
  Skeleton split = s;
  split.joints.conservativeResize(5, 3);
  split.joints.row(4) << 0, 0, 6.3;
  split.bones = {{0, 1}, {1, 4}, {4, 2}, {1, 3}};
  const SkeletonEdges b = correlate_skeleton(m, split);
  std::vector<int> per_bone(4, 0);
  for (int bone : b.point_bone) ++per_bone[bone];
  ASSERT_EQ(per_bone[1], 0) << "the short bone keeps no point";
  EXPECT_EQ(connected_components(static_cast<int>(b.points.rows()), b.axis_edges).count, 1);
}

// A hand-written skeleton that repeats the branch joint's coordinates for the arm's chain
// (joint 4 at joint 1's place, no bone between them) means one joint: the correlation is
// that of the skeleton with one joint, with a warning naming the pair. Apart, the arm's
// cross sections fanned into the trunk's (no separating plane at an unshared joint) and
// no axis edge crossed the joint.
TEST(SkeletonCorrelate, JointsAtTheSamePlaceAreOneJoint) {
  const Mesh m = make_t_shape();
  const Skeleton one = t_skeleton();
  Skeleton repeated = one;
  repeated.source = "hand.json";
  repeated.joints.conservativeResize(6, 3);
  repeated.joints.row(4) = one.joints.row(1);
  repeated.joints.row(5) << 2, 2, 2;  // used by no bone: ignored
  repeated.bones = {{0, 1}, {1, 2}, {4, 3}};
  const SkeletonEdges a = correlate_skeleton(m, one), b = correlate_skeleton(m, repeated);
  expect_consistent(b, m);
  ASSERT_EQ(b.points.rows(), a.points.rows());
  EXPECT_EQ(b.points, a.points);
  EXPECT_EQ(b.point_bone, a.point_bone);
  EXPECT_EQ(b.edge_begin, a.edge_begin);
  ASSERT_EQ(b.edges.size(), a.edges.size());
  for (size_t e = 0; e < a.edges.size(); ++e) {
    EXPECT_EQ(b.edges[e].vertex, a.edges[e].vertex);
    EXPECT_EQ(b.edges[e].weight, a.edges[e].weight);
  }
  EXPECT_EQ(b.axis_edges, a.axis_edges);
  EXPECT_EQ(b.dropped_by_reason.near_joint, a.dropped_by_reason.near_joint);
  EXPECT_TRUE(mentions(b.warnings, "hand.json: 1 joint is at the same place as another and taken as one"));
  EXPECT_TRUE(mentions(b.warnings, "joint 4 = joint 1"));
  EXPECT_FALSE(mentions(a.warnings, "at the same place"));

  // Taken as one, two bones can become one: refused, naming the bones and the joints.
  Skeleton twice;
  twice.source = "twice.json";
  twice.joints.resize(4, 3);
  twice.joints << 0, 0, 0.5, 0, 0, 9.5, 0, 0, 0.5, 0, 0, 9.5;
  twice.bones = {{0, 1}, {2, 3}};
  try {
    correlate_skeleton(m, twice);
    ADD_FAILURE() << "no InvalidInput for a bone repeated through joints at the same place";
  } catch (const InvalidInput& e) {
    const std::string message = e.what();
    for (const char* part : {"twice.json", "bone 1 [0, 1] duplicates bone 0", "joint 2 = joint 0", "joint 3 = joint 1"})
      EXPECT_NE(message.find(part), std::string::npos) << message << "\nexpected: " << part;
  }
}

// Two bones drawn across each other (an X in the capsule, no joint in common) fan the
// same surface from two points: warned about, naming the pair. Bones of two pieces end to
// end, and a chain, are not crossings.
// A branch joint repeated a little apart for each chain (1e-4) was neither joined nor
// warned about: the chains stayed unjoined.
TEST(SkeletonCorrelate, JointsNearlyAtOnePlaceWithoutABoneBetweenAreWarnedAbout) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  Skeleton apart;
  apart.source = "apart.json";
  apart.joints.resize(4, 3);
  apart.joints << 0, 0, 0, 0, 0, 4, 0, 0, 4.0001, 0, 0, 8;
  apart.bones = {{0, 1}, {2, 3}};
  const SkeletonEdges r = correlate_skeleton(m, apart);
  EXPECT_TRUE(mentions(r.warnings, "apart.json: 1 pair of joints lie closer than a tenth of the point spacing")) << ::testing::PrintToString(r.warnings);
  EXPECT_TRUE(mentions(r.warnings, "joints 1 and 2 (0.0001 apart)"));
  Skeleton chained = apart;  // the same joints with a (short) bone between them: meant
  chained.bones = {{0, 1}, {1, 2}, {2, 3}};
  EXPECT_FALSE(mentions(correlate_skeleton(m, chained).warnings, "closer than a tenth"));
  Skeleton far = apart;  // a gap of two tenths of the spacing and more: two pieces, as drawn
  far.joints.row(2) << 0, 0, 4.5;
  EXPECT_FALSE(mentions(correlate_skeleton(m, far).warnings, "closer than a tenth"));
}

// A bone of 1e-9 at the capsule's middle joint made it a branch of three: the joint rule
// dropped 15 points there, with no word of the stub.
TEST(SkeletonCorrelate, AStubBoneIsWarnedAbout) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  Skeleton stub;
  stub.source = "stub.json";
  stub.joints.resize(4, 3);
  stub.joints << 0, 0, 0, 0, 0, 4, 1e-9, 0, 4, 0, 0, 8;
  stub.bones = {{0, 1}, {1, 2}, {1, 3}};
  const SkeletonEdges r = correlate_skeleton(m, stub);
  EXPECT_TRUE(mentions(r.warnings, "under a thousandth of the median bone: a stub")) << ::testing::PrintToString(r.warnings);
  EXPECT_TRUE(mentions(r.warnings, "bone 1")) << ::testing::PrintToString(r.warnings);
  Skeleton chain = stub;
  chain.bones = {{0, 1}, {1, 3}};
  EXPECT_FALSE(mentions(correlate_skeleton(m, chain).warnings, "a stub"));
}

TEST(SkeletonCorrelate, CrossingBonesAreWarnedAbout) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  Skeleton x;
  x.source = "x.json";
  x.joints.resize(4, 3);
  x.joints << -0.5, 0, 0.5, 0.5, 0, 7.5, 0.5, 0, 0.5, -0.5, 0, 7.5;
  x.bones = {{0, 1}, {2, 3}};
  const SkeletonEdges r = correlate_skeleton(m, x);
  EXPECT_TRUE(mentions(r.warnings, "x.json: 1 pair of bones cross or touch (one's end inside the other) within their radius")) << ::testing::PrintToString(r.warnings);
  EXPECT_TRUE(mentions(r.warnings, "bones 0 and 1 (0 apart at (0, 0, 4))")) << ::testing::PrintToString(r.warnings);

  Skeleton pieces;  // two pieces with a gap, each straight along the axis
  pieces.joints.resize(4, 3);
  pieces.joints << 0, 0, 0, 0, 0, 3.5, 0, 0, 4.5, 0, 0, 8;
  pieces.bones = {{0, 1}, {2, 3}};
  Skeleton chain = pieces;  // and a chain of three
  chain.bones = {{0, 1}, {1, 2}, {2, 3}};
  for (const Skeleton* s : {&pieces, &chain})
    EXPECT_FALSE(mentions(correlate_skeleton(m, *s).warnings, "cross")) << s->joints;

  // Three bones through one place, listed against the order of their spans along the
  // axis (the search sweeps along it): the three pairs, named in the order of the bones.
  Skeleton star;
  star.source = "star.json";
  star.joints.resize(6, 3);
  star.joints << 0, -0.5, 0.6, 0, 0.5, 7.4, 0.5, 0, 0.5, -0.5, 0, 7.5, -0.5, 0, 0.4, 0.5, 0, 7.6;
  star.bones = {{0, 1}, {2, 3}, {4, 5}};
  const SkeletonEdges three = correlate_skeleton(m, star);
  EXPECT_TRUE(mentions(three.warnings, "star.json: 3 pairs of bones cross or touch (one's end inside the other) within their radius")) << ::testing::PrintToString(three.warnings);
  std::string named;
  for (const std::string& w : three.warnings)
    if (w.find("cross or touch") != std::string::npos) named = w;
  const size_t first = named.find("bones 0 and 1"), second = named.find("bones 0 and 2"), third = named.find("bones 1 and 2");
  ASSERT_NE(first, std::string::npos) << named;
  ASSERT_NE(second, std::string::npos) << named;
  ASSERT_NE(third, std::string::npos) << named;
  EXPECT_LT(first, second);
  EXPECT_LT(second, third);

  // A branch started in the middle of a bone without a joint there (a T), and a bone
  // lying along another: no warning until session 50, and the T folded 10 edges of the
  // capsule bend.
  Skeleton t;
  t.source = "t.json";
  t.joints.resize(4, 3);
  t.joints << 0, 0, 0, 0, 0, 8, 0, 0, 4, 0.9, 0, 4;
  t.bones = {{0, 1}, {2, 3}};
  EXPECT_TRUE(mentions(correlate_skeleton(m, t).warnings, "t.json: 1 pair of bones cross or touch"));
  Skeleton along = t;
  along.joints.row(2) << 0, 0, 2;
  along.joints.row(3) << 0, 0, 5;
  EXPECT_TRUE(mentions(correlate_skeleton(m, along).warnings, "t.json: 1 pair of bones cross or touch"));
  Skeleton joined = t;  // the same T with its joint: a branch, no warning
  joined.bones = {{0, 2}, {2, 1}, {2, 3}};
  EXPECT_FALSE(mentions(correlate_skeleton(m, joined).warnings, "cross or touch"));
  // Nor bones joined through one short bone: a neck of 0.1 between the chest, where a
  // clavicle leaves, and the head's bone (a junction; the joint rule drops its sections).
  Skeleton neck;
  neck.joints.resize(5, 3);
  neck.joints << 0, 0, 0, 0, 0, 4, 0, 0, 4.1, 0, 0, 8, 0.9, 0, 4.3;  // (the clavicle rising: 0.095 from the head bone's end)
  neck.bones = {{0, 1}, {1, 2}, {2, 3}, {1, 4}};
  EXPECT_FALSE(mentions(correlate_skeleton(m, neck).warnings, "cross or touch")) << ::testing::PrintToString(correlate_skeleton(m, neck).warnings);
}

// A skeleton a small part of the mesh's size (another model's, or in other units) held a
// few rings of the surface without a word; a polyline of many bones far shorter than the
// spacing got a point a bone, far denser than the spacing, with a note on the spacing only.
TEST(SkeletonCorrelate, ASkeletonTooSmallOrOfManyTinyBonesIsWarnedAbout) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  Skeleton small = test::z_axis_chain({3.9, 4.1});
  small.source = "small.json";
  const SkeletonEdges tiny = correlate_skeleton(m, small);
  EXPECT_TRUE(mentions(tiny.warnings, "small.json: its joints span 0.2, 2% of the mesh's size")) << ::testing::PrintToString(tiny.warnings);
  EXPECT_TRUE(mentions(tiny.warnings, "is it this mesh's skeleton, in the mesh's units?"));
  // One the extraction made (a finely tessellated cone flows to its apex) is no other
  // model's: the warning says what happened to it instead.
  small.source = "extracted skeleton";
  const SkeletonEdges collapsed = correlate_skeleton(m, small);
  EXPECT_TRUE(mentions(collapsed.warnings, "the mean curvature flow collapsed the shape")) << ::testing::PrintToString(collapsed.warnings);
  EXPECT_FALSE(mentions(collapsed.warnings, "in the mesh's units"));
  Skeleton whole = test::z_axis_chain({0, 4, 8});
  EXPECT_FALSE(mentions(correlate_skeleton(m, whole).warnings, "of the mesh's size"));

  std::vector<double> heights;
  for (int k = 0; k <= 400; ++k) heights.push_back(0.5 + 7.0 * k / 400);
  Skeleton polyline = test::z_axis_chain(heights);
  polyline.source = "polyline.json";
  const SkeletonEdges dense = correlate_skeleton(m, polyline);
  EXPECT_TRUE(mentions(dense.warnings, "polyline.json: spacing")) << ::testing::PrintToString(dense.warnings);
  EXPECT_TRUE(mentions(dense.warnings, "its 400 bones, 7 long in all, take 400 points where the spacing asked for would place about"));
  EXPECT_TRUE(mentions(dense.warnings, "join chains of short bones into longer ones"));
  EXPECT_FALSE(mentions(correlate_skeleton(m, whole).warnings, "join chains"));
}

TEST(SkeletonCorrelate, ABoneWithoutPointsIsNamedWithWhatToDo) {
  // A short side bone whose cross sections all reach into the trunk's keeps no point:
  // named, and (session 47: the armadillo's extracted skeleton had 12 such, and kept less
  // volume than ARAP) what to do about it said once.
  const Mesh m = make_capsule(1, 8, 16, 24);
  Skeleton stub;
  stub.source = "stub.json";
  stub.joints.resize(3, 3);
  stub.joints << 0, 0, 0.5, 0, 0, 4, 0.3, 0, 4.2;
  stub.bones = {{0, 1}, {1, 2}};
  const SkeletonEdges r = correlate_skeleton(m, stub);
  EXPECT_TRUE(mentions(r.warnings, "stub.json: bone 1 [1, 2]: no skeleton point kept")) << ::testing::PrintToString(r.warnings);
  EXPECT_TRUE(mentions(r.warnings, "stub.json: 1 bone keeps no skeleton point (dropped by the rules above"))
      << ::testing::PrintToString(r.warnings);
  EXPECT_TRUE(mentions(r.warnings, "--joint-points on")) << ::testing::PrintToString(r.warnings);
  // A bone with points gets neither.
  EXPECT_FALSE(mentions(correlate_skeleton(m, capsule_skeleton(8)).warnings, "no skeleton point"));
}

TEST(SkeletonCorrelate, ThinBranchDropsOnlyWhatItsRadiusCovers) {
  // Arm of half-width 0.5 on the trunk of half-width 1. The trunk's cross sections
  // clear the arm's from the arm's wall on (0.5 from the joint), not from the
  // trunk's radius as the bisector would have it; the arm's start at the trunk wall.
  const Mesh m = make_t_shape(2);
  const Skeleton s = t_skeleton();
  SkeletonOptions o;
  o.spacing = 0.1;
  const SkeletonEdges r = correlate_skeleton(m, s, o);
  expect_consistent(r, m, o);
  const Eigen::Vector3d shared = s.joints.row(1);
  double nearest_trunk = INFINITY, nearest_arm = INFINITY;
  for (Eigen::Index k = 0; k < r.points.rows(); ++k) {
    const double d = (r.points.row(k).transpose() - shared).norm();
    double& nearest = r.point_bone[k] == 2 ? nearest_arm : nearest_trunk;
    nearest = std::min(nearest, d);
  }
  EXPECT_GE(nearest_trunk, 0.5 - 1e-9);
  EXPECT_LT(nearest_trunk, 0.5 + o.spacing);
  EXPECT_GE(nearest_arm, 1.0 - 1e-9);
  EXPECT_LT(nearest_arm, 1.0 + o.spacing);
  ASSERT_EQ(r.bone_radius.size(), 3u);
  EXPECT_NEAR(r.bone_radius[2] / r.bone_radius[0], 0.5, 0.05);
}

TEST(SkeletonCorrelate, DenseSpacingRunsInParallelWithTheSameRules) {
  // 4000 points x 16 rays: past the threshold where the points are spread over threads.
  const Mesh m = make_capsule(1, 8, 32, 64);
  SkeletonOptions o;
  o.spacing = 0.002;
  const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8), o);
  expect_consistent(r, m, o);
  ASSERT_EQ(r.points.rows(), 4000);
  EXPECT_EQ(r.dropped_points, 0);
  for (Eigen::Index k = 0; k < r.points.rows(); ++k) {
    EXPECT_NEAR(r.points(k, 2), 8.0 * (k + 0.5) / 4000, 1e-12);  // in order, whatever the threads
    EXPECT_EQ(r.edge_begin[k + 1] - r.edge_begin[k], 16);
  }
}

TEST(SkeletonCorrelate, StraightChainDropsNothingAtItsJoint) {
  // Two collinear bones: the bisector plane is the cross section at the joint itself.
  const Mesh m = make_capsule(1, 8, 32, 64);
  const Skeleton s = test::z_axis_chain({0, 4, 8});
  const SkeletonEdges r = correlate_skeleton(m, s);
  expect_consistent(r, m);
  EXPECT_EQ(r.dropped_points, 0);
}

// Joint points (SkeletonOptions::joint_points): the joint rule leaves the junction of the
// T's arm and trunk without a fan. With a point on the shared joint, every surface vertex
// near the joint is joined to a skeleton point, or has a neighbour that is; without it a
// patch around the joint is bare. The joint point stands on the joint, comes after the
// bones' points, takes the place of the bone ends' pairs across the joint in the axis
// edges, and its edges weigh the mean fan weight of the three bones.
TEST(SkeletonCorrelate, JointPointsCoverTheJunction) {
  const Mesh m = make_t_shape();
  const Skeleton s = t_skeleton();
  const Eigen::Vector3d shared = s.joints.row(1);
  std::vector<std::vector<int>> ring(static_cast<size_t>(m.vertex_count()));
  for (const Edge& e : unique_edges(m.F)) ring[e[0]].push_back(e[1]), ring[e[1]].push_back(e[0]);
  // Vertices within 1.6 of the joint (the trunk's walls there, 1 to √2 away, and the arm's
  // root) that neither are joined nor have a joined neighbour.
  const auto bare_near_joint = [&](const SkeletonEdges& r) {
    std::vector<char> joined(ring.size(), 0);
    for (const SkeletonEdge& e : r.edges) joined[e.vertex] = 1;
    int bare = 0;
    for (int v = 0; v < m.vertex_count(); ++v) {
      if ((m.V.row(v).transpose() - shared).norm() > 1.6 || joined[v]) continue;
      bare += std::none_of(ring[v].begin(), ring[v].end(), [&](int u) { return joined[u] != 0; });
    }
    return bare;
  };
  SkeletonOptions o;
  const SkeletonEdges off = correlate_skeleton(m, s, o);
  o.joint_points = true;
  const SkeletonEdges on = correlate_skeleton(m, s, o);
  expect_consistent(on, m, o);
  EXPECT_GT(bare_near_joint(off), 10) << "the joint rule alone leaves the junction bare";
  EXPECT_EQ(bare_near_joint(on), 0);
  EXPECT_EQ(off.joint_point_count, 0);
  ASSERT_EQ(on.joint_point_count, 1);
  const int S = static_cast<int>(on.points.rows()), j = S - 1;
  ASSERT_EQ(S, static_cast<int>(off.points.rows()) + 1);
  ASSERT_EQ(on.point_joint.size(), static_cast<size_t>(S));
  EXPECT_EQ(on.point_joint[j], 1);
  for (int k = 0; k < j; ++k) EXPECT_EQ(on.point_joint[k], -1);
  EXPECT_EQ(on.points.topRows(j), off.points);  // the bones' points are those without
  EXPECT_EQ((on.points.row(j).transpose() - shared).norm(), 0.0);
  // Its edges: more vertices than a fan, none of them a fan's, at the bones' mean weight.
  double mean = 0;
  for (const SkeletonEdge& e : off.edges) mean += e.weight / static_cast<double>(off.edges.size());
  std::vector<char> in_fans(ring.size(), 0);
  for (const SkeletonEdge& e : off.edges) in_fans[e.vertex] = 1;
  EXPECT_GT(on.edge_begin[j + 1] - on.edge_begin[j], 16);
  for (int e = on.edge_begin[j]; e < on.edge_begin[j + 1]; ++e) {
    EXPECT_NEAR(on.edges[e].weight, mean, 1e-12);
    EXPECT_FALSE(in_fans[on.edges[e].vertex]) << "vertex " << on.edges[e].vertex << " is a fan's";
    EXPECT_LT((m.V.row(on.edges[e].vertex).transpose() - shared).norm(), 2.5);
  }
  // Axis edges: the three bones' points nearest to the joint join the joint point, not
  // each other; the graph stays connected.
  int to_joint = 0;
  for (const Edge& e : on.axis_edges) {
    if (e[1] != j) {
      EXPECT_EQ(on.point_bone[e[0]], on.point_bone[e[1]]) << "no pair across the joint but through its point";
      continue;
    }
    ++to_joint;
    const double d = (on.points.row(e[0]).transpose() - shared).norm();
    for (int k = 0; k < j; ++k)
      if (on.point_bone[k] == on.point_bone[e[0]]) EXPECT_LE(d, (on.points.row(k).transpose() - shared).norm() + 1e-12);
  }
  EXPECT_EQ(to_joint, 3);
  EXPECT_EQ(connected_components(S, on.axis_edges).count, 1);
  // It is no cross section: no fan area (the bones' points keep theirs), so it does not
  // enter the report's cross_section_area_error.
  const Eigen::VectorXd area = cross_section_areas(on, m.V, on.points);
  EXPECT_EQ(area[j], 0.0);
  EXPECT_EQ(area.head(j), cross_section_areas(off, m.V, off.points));

  // Where nothing is left bare, nothing is added: a straight chain's joint, and the
  // capsule's single bone, give the same correlation with the option as without it.
  const Mesh capsule = make_capsule(1, 8, 32, 64);
  for (const Skeleton& chain : {test::z_axis_chain({0, 4, 8}), capsule_skeleton(8)}) {
    const SkeletonEdges a = correlate_skeleton(capsule, chain), b = correlate_skeleton(capsule, chain, o);
    EXPECT_EQ(b.joint_point_count, 0);
    EXPECT_EQ(b.points, a.points);
    EXPECT_EQ(b.edges.size(), a.edges.size());
    EXPECT_EQ(b.axis_edges, a.axis_edges);
  }
}

TEST(SkeletonCorrelate, ClampingRules) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  SkeletonOptions o;
  o.spacing = 1;
  o.min_weight = 0.5;  // every raw weight (≈ tan(π/16) ≈ 0.2) is below: all clamped
  o.max_weight = 2;
  EXPECT_THROW(correlate_skeleton(m, capsule_skeleton(8), o), InvalidInput);  // every point over-clamped
  o.max_clamped_fraction = 1;  // accept fully clamped fans
  const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8), o);
  expect_consistent(r, m, o);
  EXPECT_EQ(r.clamped_weights, static_cast<int>(r.edges.size()));
  for (const SkeletonEdge& e : r.edges) EXPECT_EQ(e.weight, 0.5);
}

TEST(SkeletonCorrelate, OverClampedPointsAreCountedAndReported) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  SkeletonOptions o;
  o.min_weight = 0.5;
  try {
    correlate_skeleton(m, capsule_skeleton(8), o);
    FAIL() << "no InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("cotangent weights out of the clamp range"), std::string::npos) << e.what();
  }
}

TEST(SkeletonCorrelate, RejectsBadInput) {
  const Mesh m = make_capsule(1, 8, 16, 16);
  SkeletonOptions o;
  o.rays = 2;
  EXPECT_THROW(correlate_skeleton(m, capsule_skeleton(8), o), InvalidInput);
  o = {};
  o.min_weight = 3, o.max_weight = 1;
  EXPECT_THROW(correlate_skeleton(m, capsule_skeleton(8), o), InvalidInput);
  o = {};
  o.spacing = 1e-9;  // 8e9 points
  EXPECT_THROW(correlate_skeleton(m, capsule_skeleton(8), o), InvalidInput);
  // Below the 1e7 points once allowed, a spacing gave more points than the memory held
  // (4e-6: 2e6 points, aborted in the parallel loop). The limit is 2^22 rays in all.
  o.spacing = 4e-6;
  EXPECT_THAT([&] { correlate_skeleton(m, capsule_skeleton(8), o); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr(
                  "spacing 4e-06 gives 2e+06 skeleton points, more than the limit of 262144 (4194304 rays in all, at "
                  "16 rays a point); give a larger spacing (the longest bone, bone 0, is 8 long: are its joints where they "
                  "should be?)")));
  o.spacing = 0.007, o.rays = 4096;  // 1143 points of 4096 rays
  EXPECT_THAT([&] { correlate_skeleton(m, capsule_skeleton(8), o); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr("more than the limit of 1024 (4194304 rays in all, at 4096 rays a point)")));
  Skeleton from_file = capsule_skeleton(8);  // the message names the file, whose bone it names
  from_file.source = "capsule.json";
  EXPECT_THAT([&] { correlate_skeleton(m, from_file, o); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr("capsule.json: skeleton options: spacing")));
  o.spacing = 0.01, o.rays = 16;  // 800 points: fine
  EXPECT_GT(correlate_skeleton(m, capsule_skeleton(8), o).points.rows(), 700);
  o.spacing = -1;  // used to fall back silently to the mean edge length, as 0 does
  EXPECT_THAT([&] { correlate_skeleton(m, capsule_skeleton(8), o); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr("spacing must be a finite number >= 0")));
  for (double factor : {0.0, -2.0, std::numeric_limits<double>::quiet_NaN()}) {
    o = {};
    o.spacing_factor = factor;
    EXPECT_THAT([&] { correlate_skeleton(m, capsule_skeleton(8), o); },
                ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr("spacing_factor must be a finite number > 0")));
  }
  Skeleton bad = capsule_skeleton(8);
  bad.bones.push_back({0, 7});
  EXPECT_THROW(correlate_skeleton(m, bad), InvalidInput);
}

TEST(SkeletonCorrelate, InwardOrientedMeshWorksToo) {
  Mesh m = make_capsule(1, 8, 32, 64);
  m.F.col(1).swap(m.F.col(2));
  const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8));
  EXPECT_EQ(r.dropped_points, 0);
  EXPECT_GT(r.points.rows(), 0);
}

TEST(SkeletonCorrelate, BoxWithSkeletonAlongItsAxis) {
  // Square cross sections: fans of the 16 rays still turn once, weights stay in range.
  const Mesh m = make_box({-1, -1, -0.5}, {1, 1, 8.5}, 8);
  const SkeletonEdges r = correlate_skeleton(m, capsule_skeleton(8) /* (0,0,0)-(0,0,8) */);
  expect_consistent(r, m);
  EXPECT_GT(r.points.rows(), 0);
}

// --- real meshes (read_mesh is needed; skipped when it is unavailable) -----------------

TEST(SkeletonRealMesh, BenchCapsule4034) {
  const std::filesystem::path dir = SKELARAP_SHARED_DIR "/bench";
  const auto mesh_path = dir / "meshes/capsule_4034.off", skeleton_path = dir / "capsule.skeleton.json";
  if (!std::filesystem::exists(mesh_path) || !std::filesystem::exists(skeleton_path))
    GTEST_SKIP() << "no " << mesh_path;
  Mesh m;
  try {
    m = read_mesh(mesh_path).mesh;
  } catch (const std::exception& e) {
    GTEST_SKIP() << "read_mesh unavailable: " << e.what();
  }
  const Skeleton s = read_skeleton(skeleton_path);
  const auto start = std::chrono::steady_clock::now();
  const SkeletonEdges r = correlate_skeleton(m, s);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  expect_consistent(r, m);
  double lo = INFINITY, hi = -INFINITY;
  for (const SkeletonEdge& e : r.edges) lo = std::min(lo, e.raw_weight), hi = std::max(hi, e.raw_weight);
  std::printf("capsule_4034: %d vertices, spacing %.4f, %d points, %zu edges, %d dropped, %d clamped, "
              "raw weights [%.4f, %.4f], correlation %.2f ms\n",
              m.vertex_count(), r.spacing, static_cast<int>(r.points.rows()), r.edges.size(), r.dropped_points,
              r.clamped_weights, lo, hi, 1e3 * seconds);
  EXPECT_EQ(r.dropped_points, 0);
  for (Eigen::Index k = 0; k < r.points.rows(); ++k) {
    EXPECT_GT(r.points(k, 2), 0);
    EXPECT_LT(r.points(k, 2), 8);
  }
}

// Embree casts in single precision: given absolute coordinates, the protocol capsule 1e7
// from the origin lost 72 of its 288 skeleton edges (a float's step there is 1), and at
// 2e7 every point. The caster now works relative to the mesh's centre.
TEST(SkeletonRealMesh, FarFromTheOriginTheSameSkeletonEdges) {
  SKELARAP_SHARED_MESH(capsule, "bench/meshes/capsule_434.off");
  const Skeleton axis = test::z_axis_chain({0, 8});
  const SkeletonEdges near = correlate_skeleton(capsule, axis);
  EXPECT_EQ(near.edges.size(), 288u);
  for (const double offset : {1e7, 2e7, 1e9}) {
    SCOPED_TRACE(offset);
    const Eigen::RowVector3d t(offset, offset, 0);
    const SkeletonEdges r = correlate_skeleton(test::translated(capsule, t), test::translated(axis, t));
    EXPECT_EQ(r.dropped_points, near.dropped_points);
    ASSERT_EQ(r.edges.size(), near.edges.size());
    for (size_t k = 0; k < r.edges.size(); ++k) {
      EXPECT_EQ(r.edges[k].point, near.edges[k].point) << "edge " << k;
      EXPECT_EQ(r.edges[k].vertex, near.edges[k].vertex) << "edge " << k;
    }
    ASSERT_EQ(r.points.rows(), near.points.rows());
    EXPECT_LT(test::max_distance(r.points.rowwise() - t, near.points), 1e-6);
  }
}

TEST(SkeletonRealMesh, CactusTrunkOnly) {
  // A trunk-only skeleton on the paper's cactus: the fans at the arm junctions are
  // irregular (rays run into the arms), which the clamp has to absorb.
  const std::filesystem::path path = SKELARAP_SHARED_DIR "/meshes/cactus.off";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no " << path;
  Mesh m;
  try {
    m = read_mesh(path).mesh;
  } catch (const std::exception& e) {
    GTEST_SKIP() << "read_mesh unavailable: " << e.what();
  }
  Skeleton trunk;  // the trunk axis (+y), measured from vertex slices
  trunk.joints.resize(2, 3);
  trunk.joints << -0.02, -0.70, -0.01, -0.02, 0.49, -0.005;
  trunk.bones = {{0, 1}};
  const SkeletonEdges r = correlate_skeleton(m, trunk);
  expect_consistent(r, m);
  EXPECT_GT(r.points.rows(), 20);
  EXPECT_GT(r.clamped_weights, 0);
  double lo = INFINITY, hi = -INFINITY;
  for (const SkeletonEdge& e : r.edges) lo = std::min(lo, e.raw_weight), hi = std::max(hi, e.raw_weight);
  std::printf("cactus.off trunk: %d points, %zu edges, %d dropped, %d clamped, raw weights [%.3f, %.3f], radius %.4f\n",
              static_cast<int>(r.points.rows()), r.edges.size(), r.dropped_points, r.clamped_weights, lo, hi,
              r.bone_radius[0]);
}

// A joint on a vertex passed as inside (the parity test is a toss-up on the surface); it
// is now said to be on the surface, apart from the joints outside, which it does not
// count among (the "is it this mesh's skeleton?" majority).
TEST(SkeletonCorrelate, AJointOnTheSurfaceIsSaidToBeThereNotOutside) {
  const Mesh m = make_capsule(1, 8, 32, 64);
  Eigen::Index top = 0;
  m.V.col(2).maxCoeff(&top);  // the pole vertex
  Skeleton s;
  s.source = "pole.json";
  s.joints.resize(2, 3);
  s.joints << 0, 0, 1, m.V(top, 0), m.V(top, 1), m.V(top, 2);
  s.bones = {{0, 1}};
  const SkeletonEdges r = correlate_skeleton(m, s);
  EXPECT_TRUE(mentions(r.warnings, "pole.json: joint 1")) << ::testing::PrintToString(r.warnings);
  EXPECT_TRUE(mentions(r.warnings, "lies on the surface (within 1e-6 of the mesh's size)"));
  EXPECT_FALSE(mentions(r.warnings, "is it this mesh's skeleton"));
  EXPECT_FALSE(mentions(r.warnings, "lies outside the surface"));
}
