#include "test_util.h"

#include <skelarap/errors.h>

#include <fstream>
#include <functional>
#include <limits>

using namespace skelarap;
using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::ThrowsMessage;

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
  m.rotate = Rotation{Eigen::Vector3d(0, 0, 2), 90, Eigen::Vector3d(1, 0, 0), {}};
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

TEST(Constraints, BoneSelectorsAndBoneCenters) {
  const ConstraintSet c = parse_constraints(R"({ "groups": [
    { "name": "a", "select": { "bone": "hip" } },
    { "name": "b", "select": { "bone": [ {"name": "arm", "min_weight": 0.25}, "hand" ], "vertices": [1] },
      "rotate": { "axis": [1,0,0], "degrees": 30, "center": "elbow" } }
  ] })");
  ASSERT_EQ(c.groups[0].select.bones.size(), 1u);
  EXPECT_EQ(c.groups[0].select.bones[0].bone, "hip");
  EXPECT_EQ(c.groups[0].select.bones[0].min_weight, 0.5);
  ASSERT_EQ(c.groups[1].select.bones.size(), 2u);
  EXPECT_EQ(c.groups[1].select.bones[0].min_weight, 0.25);
  EXPECT_EQ(c.groups[1].motion->rotate->center_bone, "elbow");
  const ConstraintSet d = parse_constraints(constraints_to_json(c));  // round trip
  ASSERT_EQ(d.groups[1].select.bones.size(), 2u);
  EXPECT_EQ(d.groups[1].select.bones[1].bone, "hand");
  EXPECT_EQ(d.groups[1].select.bones[0].min_weight, 0.25);
  EXPECT_EQ(d.groups[1].motion->rotate->center_bone, "elbow");

  // Resolved with a rig: the weights pick the vertices, the bone's origin is the center.
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  SkinWeights skin;
  skin.bones = {{"hip", Eigen::Vector3d(0, 0, 0), {{0, 1.0}, {3, 0.4}}},
                {"arm", Eigen::Vector3d(0, 0, 0), {{2, 0.3}}},
                {"hand", Eigen::Vector3d(0, 0, 0), {{3, 0.2}}},
                {"elbow", Eigen::Vector3d(0, 1, 0), {}}};
  const ResolvedConstraints r = resolve_constraints(c, V, "c.json", &skin);
  EXPECT_EQ(r.vertices, (std::vector<int>{0, 1, 2}));  // 3 is under every threshold
  EXPECT_TRUE(r.targets.row(2).isApprox(Eigen::RowVector3d(0, 1, 0)));  // vertex 2 sits on the elbow's origin
  EXPECT_FALSE(r.targets.row(1).isApprox(V.row(1)));

  // Without a rig, or with a bone the rig lacks: named.
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"bone":"hip"}}]})", V), HasSubstr("has no rig"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"bone":"hip"}}]})", V), HasSubstr("not a bone of the -s skeleton"));
  try {
    resolve_constraints(parse_constraints(R"({"groups":[{"name":"g","select":{"bone":"tail"}}]})"), V, "c.json", &skin);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("group \"g\" asks for bone \"tail\""));
    EXPECT_THAT(e.what(), HasSubstr("its bones: hip, arm, hand, elbow"));
  }
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"bone":{"name":"hip","min_weight":0}}}]})", V),
              HasSubstr("min_weight must be in (0, 1]"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"bone":{"name":"hip","weight":1}}}]})", V),
              HasSubstr("unknown key \"weight\""));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"bone":[]}}]})", V), HasSubstr("lists no bone"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"bone":7}}]})", V), HasSubstr("must be a bone name"));
}

TEST(Constraints, OneBasedIndicesAreToldTheyCountFromZero) {
  // Indices copied 1-based (from a tool that counts from 1, or OBJ's own face lines) end
  // at the vertex count: the message said only that the mesh has that many vertices.
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[1, 2, 3, 4]}}]})", V),
              HasSubstr("group \"g\" selects vertex 4, but the mesh has 4 vertices (indices count from 0: the last is 3)"));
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
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[1.5]}}]})", V), Not(HasSubstr("write")));
  // A float with no fraction (Python's json.dumps of a float array) says how to write it.
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0, 3.0]}}]})", V),
              HasSubstr("element 1 is not an integer vertex index (3.0 is written as a fraction: write 3)"));
  // A mask (Python's json.dumps of a boolean array) is named as one.
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[false, true]}}]})", V),
              HasSubstr("select.vertices: element 0 is false, not an integer vertex index: a mask of the vertices?"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"box":{"min":[0,0],"max":[1,1,1]}}}]})", V),
              HasSubstr("select.box.min"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"cone":{}}}]})", V), HasSubstr("unknown selector"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},"translate":[1,"x",0]}]})", V),
              HasSubstr("translate"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},"rotate":{"axis":[0,0,0],"degrees":3}}]})", V),
              HasSubstr("axis must not be zero"));
  // A tiny axis is a direction still (its norm underflowed to 0: "must not be zero").
  EXPECT_EQ(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},"rotate":{"axis":[1e-200,0,0],"degrees":3}}]})", V), "");
  // A vertex beyond ±1e100 is the mesh's fault, anchor or not (it blamed "the motion").
  Eigen::MatrixX3d far = V;
  far(1, 0) = 1e200;
  EXPECT_THAT(error_of(R"({"groups":[{"name":"a","select":{"vertices":[1]}}]})", far),
              HasSubstr("group \"a\" selects vertex 1, at (1e+200, 0, 0), beyond ±1e100: too large to deform"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},"tranlsate":[1,0,0]}]})", V),
              HasSubstr("unknown key \"tranlsate\""));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0,1]}},
                                     {"name":"b","select":{"vertices":[1]},"translate":[1,0,0]}]})", V),
              HasSubstr("vertex 1 is in group \"a\" and in group \"b\""));
  // The same vertex in two groups with the same target is fine.
  EXPECT_EQ(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0,1]}},{"name":"b","select":{"vertices":[1]}}]})", V), "");
  // On a mesh of size 1e-12, half its size apart is a conflict too (the tolerance was
  // 1e-12 absolute below size 1).
  const Eigen::MatrixX3d tiny = 1e-12 * V;
  EXPECT_THAT(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0,1]}},
                                     {"name":"h","select":{"vertices":[1,3]},"translate":[0,0,5e-13]}]})", tiny),
              HasSubstr("vertex 1 is in group \"a\" and in group \"h\" with different targets"));
  // Equal up to round-off is the same target, far from the mesh too: a full turn about z
  // puts vertex 1 where it was (but for round-off) before the same translation.
  EXPECT_EQ(error_of(R"({"groups":[{"name":"a","select":{"vertices":[1]},"translate":[1e6,0,0]},
                                   {"name":"b","select":{"vertices":[1]},"rotate":{"axis":[0,0,1],"degrees":360},"translate":[1e6,0,0]}]})", V), "");
}

TEST(Constraints, UnknownKeysInsideRotationsAndSelectorsAreErrors) {
  // A typo there used to be ignored: "centre" rotated about the origin without a word.
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]},
                          "rotate":{"axis":[0,0,1],"degrees":90,"centre":[1,0,0]}}]})", V),
              HasSubstr("group \"g\".rotate: unknown key \"centre\" (expected axis, degrees, center)"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"box":{"min":[0,0,0],"max":[1,1,1],"mx":[2,2,2]}}}]})", V),
              HasSubstr("group \"g\".select.box: unknown key \"mx\""));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"sphere":{"center":[0,0,0],"radius":1,"radiuss":5}}}]})", V),
              HasSubstr("group \"g\".select.sphere: unknown key \"radiuss\""));
  EXPECT_EQ(error_of(R"({"groups":[{"name":"g","select":{"sphere":{"center":[0,0,0],"radius":1}},
                         "rotate":{"axis":[0,0,1],"degrees":90,"center":[1,0,0]}}]})", V), "");
  // And beside "groups": an option put there by mistake does nothing otherwise.
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[0]}}],"iterations":50})", V),
              HasSubstr("unknown key \"iterations\" (expected groups)"));
}

TEST(Constraints, AKeyGivenTwiceInAnObjectIsAnError) {
  // The parser kept the last one: a second "groups" array dropped the first groups, a
  // second "translate" moved the group elsewhere, without a word.
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  EXPECT_EQ(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0]}}],
                         "groups":[{"name":"b","select":{"vertices":[1]}}]})", V),
            "c.json: the key \"groups\" is given twice (a key may appear once in an object: which one was meant?)");
  EXPECT_THAT(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0]}},
                          {"name":"b","select":{"vertices":[1]},"translate":[1,0,0],"translate":[0,1,0]}]})", V),
              HasSubstr("c.json: groups[1]: the key \"translate\" is given twice"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0],"box":{"min":[0,0,0],"max":[1,1,1],"min":[2,2,2]}}}]})", V),
              HasSubstr("c.json: groups[0].select.box: the key \"min\" is given twice"));
  // Nested arrays count their elements, objects and numbers alike.
  EXPECT_THAT(error_of(R"({"comment":"x","groups":[{"name":"a","select":{"vertices":[0]},"rotate":{"axis":[0,0,1],"degrees":9}},
                          {"name":"b","select":{"vertices":[1, 2]},"rotate":{"axis":[0,0,1],"degrees":9,"degrees":9}}]})", V),
              HasSubstr("c.json: groups[1].rotate: the key \"degrees\" is given twice"));
  // The same key in two objects is no repetition.
  EXPECT_EQ(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0]}},{"name":"b","select":{"vertices":[1]}}]})", V), "");
}

TEST(Constraints, TwoGroupsOfOneNameAreAnError) {
  // Allowed, they made messages such as `vertex 0 is in group "a" and in group "a" with
  // different targets`.
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  EXPECT_EQ(error_of(R"({"groups":[{"name":"a","select":{"vertices":[0]}},{"name":"b","select":{"vertices":[1]}},
                                   {"name":"a","select":{"vertices":[0]},"translate":[1,0,0]}]})", V),
            "c.json: groups[2]: its name \"a\" is also the name of groups[0]: give each group a name of its own (the "
            "messages name groups by it)");
  // An unnamed group is named by its place, which a named one may have taken.
  EXPECT_THAT(error_of(R"({"groups":[{"name":"group 1","select":{"vertices":[0]}},{"select":{"vertices":[1]}}]})", V),
              HasSubstr("c.json: groups[1]: it has no name, and its name \"group 1\" is also the name of groups[0]"));
  EXPECT_EQ(error_of(R"({"groups":[{"select":{"vertices":[0]}},{"select":{"vertices":[1]}}]})", V), "");
}

TEST(Constraints, CommentsAreIgnoredAnywhereButMustBeStrings) {
  // As the project's own data files (data/*.json) note where they came from.
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  const std::string commented = R"({"comment": "made by hand", "groups": [
      {"comment": "the base", "name": "a", "select": {"comment": "one corner", "box": {"min": [0,0,0], "max": [0,0,0], "comment": "x"}}},
      {"name": "b", "select": {"vertices": [3], "sphere": {"center": [0,1,0], "radius": 0, "comment": ""}},
       "rotate": {"axis": [0,0,1], "degrees": 90, "comment": "a quarter turn"}}]})";
  const ConstraintSet with = parse_constraints(commented, "c.json");
  const ConstraintSet without = parse_constraints(R"({"groups": [
      {"name": "a", "select": {"box": {"min": [0,0,0], "max": [0,0,0]}}},
      {"name": "b", "select": {"vertices": [3], "sphere": {"center": [0,1,0], "radius": 0}}, "rotate": {"axis": [0,0,1], "degrees": 90}}]})", "c.json");
  const ResolvedConstraints rw = resolve_constraints(with, V), ro = resolve_constraints(without, V);
  EXPECT_EQ(rw.vertices, (std::vector<int>{0, 2, 3}));
  EXPECT_EQ(rw.vertices, ro.vertices);
  EXPECT_EQ(rw.targets, ro.targets);
  // A comment that is not a string is refused (an object put there as data by mistake),
  // and a selection of nothing but a comment still selects nothing.
  EXPECT_THAT(error_of(R"({"comment": 3, "groups": [{"name":"g","select":{"vertices":[0]}}]})", V),
              HasSubstr("c.json: comment: must be a string (a note, ignored)"));
  EXPECT_THAT(error_of(R"({"groups": [{"name":"g","select":{"vertices":[0]},"comment":{"translate":[1,0,0]}}]})", V),
              HasSubstr("group \"g\".comment: must be a string"));
  EXPECT_THAT(error_of(R"({"groups": [{"name":"g","select":{"comment":"the tip"}}]})", V), HasSubstr("selects nothing"));
  EXPECT_THAT(error_of(R"({"groups": [{"name":"g","select":{"vertices":[0]},"comments":"x"}]})", V),
              HasSubstr("unknown key \"comments\""));
}

TEST(Constraints, AVertexIndexBeyondInt64IsNamedAsWritten) {
  // 2^64 - 1 is an unsigned JSON integer; read as a long long it was "vertex index -1".
  Eigen::MatrixX3d V(3, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[18446744073709551615]}}]})", V),
              HasSubstr("vertex index 18446744073709551615 out of range"));
  EXPECT_THAT(error_of(R"({"groups":[{"name":"g","select":{"vertices":[4294967296]}}]})", V),
              HasSubstr("vertex index 4294967296 out of range"));
}

TEST(Constraints, ANumberBeyondADoubleIsNamedWithItsLine) {
  // nlohmann's parser reports it without a position ("number overflow parsing '1e400'"):
  // the line is found again, past a string and a longer number that hold the same digits.
  Eigen::MatrixX3d V(3, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  const std::string text = "{\"groups\": [\n  {\"name\": \"1e400\", \"select\": {\"vertices\": [0]},\n"
                           "   \"translate\": [21e400, 0,\n                 1e400]}\n]}";
  EXPECT_THAT(error_of(text, V), HasSubstr("c.json: line 3, column 18: the number 21e400 is not a finite number"));
  const std::string later = "{\"groups\": [\n  {\"name\": \"1e400\", \"translate\": [0, 0,\n    1e400]}]}";
  EXPECT_THAT(error_of(later, V), HasSubstr("c.json: line 3, column 5: the number 1e400 is not a finite number"));
}

TEST(Constraints, ASetReadEarlierIsNamedByItsFileWhenResolved) {
  // Resolved later without a name (as Python's ConstraintSet.resolve does), the messages
  // said "constraints" rather than the file at fault.
  const test::TempDir dir;
  const std::filesystem::path path = dir.path / "bend.json";
  std::ofstream(path) << R"({"groups":[{"name":"far","select":{"box":{"min":[5,5,5],"max":[6,6,6]}}}]})";
  const ConstraintSet set = read_constraints(path);
  EXPECT_EQ(set.source, path.string());
  Eigen::MatrixX3d V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  EXPECT_THAT([&] { resolve_constraints(set, V); },
              ThrowsMessage<InvalidInput>(HasSubstr(path.string() + ": group \"far\" selects no vertex")));
  // A name given still wins, and a set made in code is "constraints".
  EXPECT_THAT([&] { resolve_constraints(set, V, "given"); }, ThrowsMessage<InvalidInput>(HasSubstr("given: group \"far\"")));
  ConstraintSet made = set;
  made.source.clear();
  EXPECT_THAT([&] { resolve_constraints(made, V); }, ThrowsMessage<InvalidInput>(HasSubstr("constraints: group \"far\"")));
}

TEST(Constraints, AFolderGivenAsTheFileIsNamedAsSuch) {
  // It used to read as an empty file: "not valid JSON ... unexpected end of input".
  const test::TempDir dir;
  try {
    read_constraints(dir.path);
    FAIL() << "no IoError";
  } catch (const IoError& e) {
    EXPECT_THAT(e.what(), HasSubstr(dir.path.string() + ": is a directory"));
  }
}

TEST(Constraints, ADeviceThatNeverEndsOrABinaryFileIsNotReadAsText) {
  // -c /dev/zero was read until the memory ran out (and the error then named the mesh).
  // Reading stops at the first NUL byte, which no text input holds; a skeleton and the
  // editor's script are read the same way (read_text_input).
  const auto io_error_of = [](const std::function<void()>& read) -> std::string {
    try {
      read();
    } catch (const IoError& e) {
      return e.what();
    }
    return "no IoError";
  };
  for (const std::string device : {"/dev/zero", "/dev/urandom"}) {
    if (!std::filesystem::exists(device)) continue;
    EXPECT_THAT(io_error_of([&] { read_constraints(device); }), HasSubstr(device + ": not a text file (a NUL byte at byte "));
    EXPECT_THAT(io_error_of([&] { read_skeleton(device); }), HasSubstr(device + ": not a text file"));
    EXPECT_THAT(io_error_of([&] { read_text_input(device); }), HasSubstr(device + ": not a text file"));
  }
  const test::TempDir dir;
  const std::filesystem::path file = dir.path / "c.json";
  std::ofstream(file, std::ios::binary) << std::string("{\"groups\": []}\0junk", 19);
  EXPECT_THAT(io_error_of([&] { read_constraints(file); }), HasSubstr(file.string() + ": not a text file (a NUL byte at byte 14)"));
}

TEST(Constraints, ValuesThatAreNotFiniteAreNotWritten) {
  // constraints_to_json wrote NaN and infinity as null ("translate": [null, 0, 0]), a file
  // that no reader takes back (the editor saves its groups' motions through it).
  const ConstraintSet good = parse_constraints(R"({ "groups": [
    { "name": "base", "select": { "box": { "min": [-2,-2,-2], "max": [2,2,0] } } },
    { "name": "tip", "select": { "sphere": { "center": [0,0,9], "radius": 0.5 } },
      "rotate": { "axis": [0,0,1], "degrees": 30, "center": [0,0,8] }, "translate": [1,0,0] } ] })");
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const std::vector<std::pair<std::function<void(ConstraintSet&)>, std::string>> cases = {
      {[&](ConstraintSet& c) { c.groups[1].motion->translate.x() = nan; }, "group \"tip\" has translate (nan, 0, 0)"},
      {[&](ConstraintSet& c) { c.groups[1].motion->rotate->degrees = inf; }, "group \"tip\" has the rotation degrees inf"},
      {[&](ConstraintSet& c) { c.groups[1].motion->rotate->center.z() = -inf; }, "group \"tip\" has the rotation center (0, 0, -inf)"},
      {[&](ConstraintSet& c) { c.groups[1].motion->rotate->axis.y() = nan; }, "group \"tip\" has the rotation axis (0, nan, 1)"},
      {[&](ConstraintSet& c) { c.groups[1].select.spheres[0].radius = nan; }, "group \"tip\" has a sphere radius nan"},
      {[&](ConstraintSet& c) { c.groups[0].select.boxes[0].max.y() = inf; }, "group \"base\" has a box max (2, inf, 0)"}};
  for (const auto& [spoil, message] : cases) {
    SCOPED_TRACE(message);
    ConstraintSet bad = good;
    spoil(bad);
    try {
      const std::string text = constraints_to_json(bad);
      ADD_FAILURE() << "written:\n" << text;
    } catch (const InvalidInput& e) {
      EXPECT_THAT(e.what(), HasSubstr("cannot write the constraints: " + message + ", which is not a finite number"));
    }
  }
  EXPECT_EQ(parse_constraints(constraints_to_json(good)).groups.size(), 2u);
}

TEST(Constraints, TargetsPartWayFollowTheMotions) {
  const Mesh m = make_capsule(1, 8, 16, 32);
  // The top turns 270 degrees about the axis and rises 2; the base stays.
  const ConstraintSet set = parse_constraints(R"({ "groups": [
    { "name": "base", "select": { "box": { "min": [-2,-2,-2], "max": [2,2,0] } } },
    { "name": "top",  "select": { "box": { "min": [-2,-2,8], "max": [2,2,10] } },
      "rotate": { "axis": [0,0,1], "degrees": 270, "center": [0,0,8] }, "translate": [0,0,2] } ] })");
  const ResolvedConstraints r = resolve_constraints(set, m.V);
  ASSERT_EQ(r.motions.size(), 2u);
  EXPECT_FALSE(r.motions[0].has_value());
  EXPECT_EQ(targets_part_way(r, m.V, 1.0), r.targets);  // exactly
  const Eigen::MatrixX3d start = targets_part_way(r, m.V, 0.0), third = targets_part_way(r, m.V, 1.0 / 3);
  for (size_t k = 0; k < r.vertices.size(); ++k) {
    const auto row = static_cast<Eigen::Index>(k);
    const Eigen::Vector3d p = m.V.row(r.vertices[k]);
    EXPECT_NEAR((start.row(row).transpose() - p).norm(), 0.0, 1e-14);
    // A third of the way: 90 degrees (not a third of the straight line to the target,
    // which would cut across the axis), risen 2/3.
    const Eigen::Vector3d expected = p.z() <= 0 ? p : Eigen::Vector3d(-p.y(), p.x(), p.z() + 2.0 / 3);
    EXPECT_NEAR((third.row(row).transpose() - expected).norm(), 0.0, 1e-12) << "vertex " << r.vertices[k];
  }
  // A whole turn goes round: half of 360 degrees is 180, where the target is the rest.
  ConstraintSet turn = set;
  turn.groups[1].motion->rotate->degrees = 360;
  turn.groups[1].motion->translate.setZero();
  const ResolvedConstraints whole = resolve_constraints(turn, m.V);
  const Eigen::MatrixX3d half = targets_part_way(whole, m.V, 0.5);
  for (size_t k = 0; k < whole.vertices.size(); ++k) {
    const Eigen::Vector3d p = m.V.row(whole.vertices[k]);
    if (p.z() >= 8) EXPECT_NEAR((half.row(static_cast<Eigen::Index>(k)).transpose() - Eigen::Vector3d(-p.x(), -p.y(), p.z())).norm(), 0.0, 1e-12);
  }
  // Made in code (no motions): the straight line from rest to target.
  ResolvedConstraints code;
  code.vertices = {0, 5};
  code.targets = m.V({0, 5}, Eigen::all);
  code.targets.row(1) += Eigen::RowVector3d(4, 0, 0);
  const Eigen::MatrixX3d quarter = targets_part_way(code, m.V, 0.25);
  EXPECT_NEAR((quarter.row(1) - m.V.row(5) - Eigen::RowVector3d(1, 0, 0)).norm(), 0.0, 1e-14);
  EXPECT_NEAR((quarter.row(0) - m.V.row(0)).norm(), 0.0, 0.0);
  for (double bad : {-0.1, 1.5, std::numeric_limits<double>::quiet_NaN()})
    EXPECT_THAT([&] { targets_part_way(r, m.V, bad); }, ThrowsMessage<InvalidInput>(HasSubstr("[0, 1]")));
  // A rest position that is not finite passed through into the targets.
  Eigen::MatrixX3d nan_rest = m.V;
  nan_rest(5, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT([&] { targets_part_way(code, nan_rest, 0.5); },
              ThrowsMessage<InvalidInput>(HasSubstr("constrained vertex 5 is at (")));
  code.vertices[1] = 100000;
  EXPECT_THAT([&] { targets_part_way(code, m.V, 0.5); }, ThrowsMessage<InvalidInput>(HasSubstr("vertex 100000")));
}
