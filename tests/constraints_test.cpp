#include "test_util.h"

#include <skelarap/errors.h>

using namespace skelarap;
using ::testing::HasSubstr;

namespace {
std::string error_of(const std::string& json, const Eigen::MatrixX3d& V) {
  try {
    resolve_constraints(parse_constraints(json, "c.json"), V, "c.json");
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Constraints, TheIssueExampleParsesAndResolves) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  const ConstraintSet c = parse_constraints(R"({ "groups": [
    { "name": "base", "select": { "box": { "min": [-2,-2,-2], "max": [2,2,0] } } },
    { "name": "top",  "select": { "box": { "min": [-2,-2,8], "max": [2,2,10] } }, "translate": [5,0,-3] },
    { "name": "arm",  "select": { "vertices": [300, 301, 302] }, "rotate": { "axis": [0,0,1], "degrees": 90, "center": [0,0,0] } },
    { "name": "tip",  "select": { "sphere": { "center": [0,0,9], "radius": 0.5 } }, "translate": [0,1,0] }
  ] })");
  ASSERT_EQ(c.groups.size(), 4u);
  EXPECT_FALSE(c.groups[0].motion.has_value());
  // "tip" lies inside "top" and gets another target: a conflict.
  EXPECT_THROW(resolve_constraints(c, m.V), InvalidInput);
  ConstraintSet without_tip = c;
  without_tip.groups.pop_back();
  const ResolvedConstraints r = resolve_constraints(without_tip, m.V);
  EXPECT_TRUE(std::is_sorted(r.vertices.begin(), r.vertices.end()));
  for (size_t k = 0; k < r.vertices.size(); ++k) {
    const Eigen::Vector3d p = m.V.row(r.vertices[k]);
    const Eigen::Vector3d t = r.targets.row(static_cast<Eigen::Index>(k));
    if (p.z() <= 0) EXPECT_EQ((t - p).norm(), 0.0);
    if (p.z() >= 8) EXPECT_NEAR((t - p - Eigen::Vector3d(5, 0, -3)).norm(), 0.0, 1e-14);
    if (r.vertices[k] == 300) EXPECT_NEAR((t - Eigen::Vector3d(-p.y(), p.x(), p.z())).norm(), 0.0, 1e-12);
  }
}

TEST(Constraints, RotateThenTranslate) {
  Motion m;
  m.rotate = Rotation{Eigen::Vector3d(0, 0, 2), 90, Eigen::Vector3d(1, 0, 0)};
  m.translate = Eigen::Vector3d(0, 0, 1);
  EXPECT_NEAR((m.apply(Eigen::Vector3d(2, 0, 0)) - Eigen::Vector3d(1, 1, 1)).norm(), 0.0, 1e-15);
}

TEST(Constraints, BoxesAreInclusive) {
  Eigen::MatrixX3d V(3, 3);
  V << 0, 0, 0, 1, 1, 1, 1.0000001, 0, 0;
  const auto r = resolve_constraints(parse_constraints(R"({"groups":[{"select":{"box":{"min":[0,0,0],"max":[1,1,1]}}}]})"), V);
  EXPECT_EQ(r.vertices, (std::vector<int>{0, 1}));
}

TEST(Constraints, TheSharedBenchFileWorksAsItIs) {
  const auto path = test::shared_dir() / "bench/capsule_bend.constraints.json";
  if (!std::filesystem::exists(path)) GTEST_SKIP();
  const Mesh m = make_capsule(1, 8, 32, 64);
  const auto r = resolve_constraints(read_constraints(path), m.V);
  EXPECT_GT(r.vertices.size(), 100u);
}

TEST(Constraints, RoundTripThroughJson) {
  const ConstraintSet c = parse_constraints(R"({ "groups": [
    { "name": "a", "select": { "box": { "min": [-2,-2,-2], "max": [2,2,0] } } },
    { "name": "b", "select": { "vertices": [3, 4] }, "rotate": { "axis": [1,0,0], "degrees": 30, "center": [0,1,0] }, "translate": [1,2,3] }
  ] })");
  const ConstraintSet d = parse_constraints(constraints_to_json(c));
  ASSERT_EQ(d.groups.size(), 2u);
  EXPECT_EQ(d.groups[1].select.vertices, (std::vector<int>{3, 4}));
  EXPECT_EQ(d.groups[1].motion->rotate->degrees, 30);
  EXPECT_EQ(d.groups[1].motion->translate, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(d.groups[0].select.boxes[0].max, Eigen::Vector3d(2, 2, 0));
}

TEST(Constraints, BadInputNamesTheGroup) {
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  EXPECT_THAT(error_of("{", V), HasSubstr("c.json: not valid JSON"));
  EXPECT_THAT(error_of("[]", V), HasSubstr("groups"));
  EXPECT_THAT(error_of(R"({"groups":[]})", V), HasSubstr("no groups"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g"}]})", V), HasSubstr("group \"g\": has no \"select\""));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"box":{"min":[5,5,5],"max":[6,6,6]}}}]})", V),
              HasSubstr("group \"g\" selects no vertex"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[9]}}]})", V), HasSubstr("vertex 9"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[-1]}}]})", V), HasSubstr("out of range"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[1.5]}}]})", V), HasSubstr("not an integer"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"box":{"min":[0,0],"max":[1,1,1]}}}]})", V),
              HasSubstr("select.box.min"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"cone":{}}}]})", V), HasSubstr("unknown selector"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},"translate":[1,"x",0]}]})", V),
              HasSubstr("translate"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},"rotate":{"axis":[0,0,0],"degrees":3}}]})", V),
              HasSubstr("axis must not be zero"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},"tranlsate":[1,0,0]}]})", V),
              HasSubstr("unknown key \"tranlsate\""));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0,1]}},
                                     {"name":"b","select":{"vertices":[1]},"translate":[1,0,0]}]})", V),
              HasSubstr("vertex 1 is in group \"a\" and in group \"b\""));
  // The same vertex in two groups with the same target is fine.
  EXPECT_EQ(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0,1]}},{"name":"b","select":{"vertices":[1]}}]})", V), "");
}
