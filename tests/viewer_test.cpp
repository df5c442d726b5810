// Tests of `skelarap render` and `skelarap view` (apps/viewer), through the CLI
// binary: the viewer is optional, so the test target does not link it. The render
// tests skip when the viewer is not built or no OpenGL context can be made; the
// view tests also need Xvfb.

#include "scene_fixtures.h"
#include "test_util.h"

#include <skelarap/skeleton_extraction.h>

#if SKELARAP_HAVE_ASSIMP
#include <assimp/Exporter.hpp>
#endif
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cerrno>
#include <complex>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>
#include <sys/wait.h>
#include <tuple>
#include <unistd.h>
#include <utility>

#if __has_include(<stb/stb_image.h>)
#define SKELARAP_TEST_HAVE_STB 1
#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wsign-compare"
#include <stb/stb_image.h>
#pragma GCC diagnostic pop
#endif

namespace fs = std::filesystem;

namespace {

using skelarap::test::CliRun;
using skelarap::test::cli;
using skelarap::test::quote;
CliRun run(const std::string& command) { return skelarap::test::run_command(command); }

// Skips unless the CLI has the render subcommand.
#define REQUIRE_VIEWER_CLI()                                                                 \
  do {                                                                                       \
    if (std::string(SKELARAP_CLI_PATH).empty()) GTEST_SKIP() << "the CLI is not built";      \
    if (cli("--help").output.find("render") == std::string::npos)                          \
      GTEST_SKIP() << "the CLI is built without the viewer";                                 \
  } while (0)

// Skips the test when the run failed for the lack of an OpenGL context.
#define SKIP_WITHOUT_GL(run_result)                                                                    \
  do {                                                                                                 \
    const CliRun& gl_ = (run_result);                                                                  \
    if (gl_.status != 0 && gl_.output.find("no OpenGL") != std::string::npos) GTEST_SKIP() << gl_.output; \
  } while (0)

// Skips when the failure is the lack of an OpenGL context, else expects success (a
// render, or a viewer session).
#define EXPECT_RENDERED(run_result)          \
  do {                                       \
    const CliRun& rr_ = (run_result);        \
    SKIP_WITHOUT_GL(rr_);                    \
    ASSERT_EQ(rr_.status, 0) << rr_.output;  \
  } while (0)

struct Png {
  int width = 0, height = 0;
  std::vector<unsigned char> rgb;
  bool ok() const { return width > 0; }
  // Share of pixels that are not the white background.
  double covered() const {
    size_t n = 0;
    for (size_t i = 0; i + 2 < rgb.size(); i += 3)
      if (rgb[i] < 250 || rgb[i + 1] < 250 || rgb[i + 2] < 250) ++n;
    return double(n) / (double(width) * height);
  }
};

Png read_png(const fs::path& path) {
  Png png;
#ifdef SKELARAP_TEST_HAVE_STB
  int channels = 0;
  unsigned char* data = stbi_load(path.c_str(), &png.width, &png.height, &channels, 3);
  if (!data) return Png{};
  png.rgb.assign(data, data + size_t(png.width) * png.height * 3);
  stbi_image_free(data);
#else
  (void)path;
#endif
  return png;
}

// Share of pixels that differ clearly between two images of the same size.
double differing_share(const Png& a, const Png& b) {
  if (a.width != b.width || a.height != b.height) return 1;
  size_t n = 0;
  for (size_t i = 0; i + 2 < a.rgb.size(); i += 3)
    if (std::abs(int(a.rgb[i]) - b.rgb[i]) + std::abs(int(a.rgb[i + 1]) - b.rgb[i + 1]) +
            std::abs(int(a.rgb[i + 2]) - b.rgb[i + 2]) > 30)
      ++n;
  return double(n) / (double(a.width) * a.height);
}

struct CapsuleFiles {
  fs::path mesh, constraints, skeleton;
};

#define REQUIRE_CAPSULE(files)                                                                         \
  const fs::path bench_ = ::skelarap::test::shared_dir() / "bench";                                    \
  const CapsuleFiles files{bench_ / "meshes/capsule_1794.off", bench_ / "capsule_bend.constraints.json", \
                           bench_ / "capsule.skeleton.json"};                                          \
  for (const fs::path& p_ : {files.mesh, files.constraints, files.skeleton})                          \
    if (!fs::exists(p_)) GTEST_SKIP() << "missing " << p_

#define REQUIRE_PNG_READER() \
  if (!read_png_available()) GTEST_SKIP() << "no stb_image.h to read PNG files"

bool read_png_available() {
#ifdef SKELARAP_TEST_HAVE_STB
  return true;
#else
  return false;
#endif
}

// The capsule's top turned 360 degrees about its axis (its targets: its rest positions).
fs::path write_twist360(const fs::path& dir) {
  const fs::path twist = dir / "twist.json";
  std::ofstream(twist) << R"({ "groups": [
    { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
    { "name": "top", "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } },
      "rotate": { "axis": [0, 0, 1], "degrees": 360, "center": [0, 0, 8] } } ] })";
  return twist;
}

}  // namespace

TEST(Render, RestCapsuleHasTheSizeAndASaneCoverage) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  skelarap::test::TempDir tmp;
  const fs::path out = tmp / "rest.png";
  EXPECT_RENDERED(cli("render " + quote(files.mesh) + " -o " + quote(out) + " --size 320x240"));
  const Png png = read_png(out);
  ASSERT_TRUE(png.ok());
  EXPECT_EQ(png.width, 320);
  EXPECT_EQ(png.height, 240);
  EXPECT_GT(png.covered(), 0.05);
  EXPECT_LT(png.covered(), 0.80);
  // Written through a temporary file that is renamed: nothing else is left behind.
  EXPECT_EQ(std::distance(fs::directory_iterator(tmp.path), fs::directory_iterator()), 1);
}

TEST(Render, LseAndSkeletonArapBendsDiffer) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  skelarap::test::TempDir tmp;
  const std::string common = "render " + quote(files.mesh) + " -c " + quote(files.constraints) + " -s " +
                             quote(files.skeleton) + " -n 20 --size 400x300 --frame union";
  EXPECT_RENDERED(cli(common + " -m lse -o " + quote(tmp / "lse.png")));
  EXPECT_RENDERED(cli(common + " -m skeleton-arap -o " + quote(tmp / "skel.png")));
  EXPECT_RENDERED(cli("render " + quote(files.mesh) + " --size 400x300 -o " + quote(tmp / "rest.png")));
  const Png lse = read_png(tmp / "lse.png"), skel = read_png(tmp / "skel.png"), rest = read_png(tmp / "rest.png");
  ASSERT_TRUE(lse.ok() && skel.ok() && rest.ok());
  for (const Png* p : {&lse, &skel}) {
    EXPECT_GT(p->covered(), 0.05);
    EXPECT_LT(p->covered(), 0.80);
  }
  // LSE thins the bent tube; skeleton-ARAP keeps its cross sections.
  EXPECT_GT(differing_share(lse, skel), 0.005);
  EXPECT_GT(skel.covered(), lse.covered());
  EXPECT_GT(differing_share(rest, skel), 0.02);
}

TEST(Render, StepsShowTheTwistThatOneSolveCannotSee) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  skelarap::test::TempDir tmp;
  const fs::path twist = write_twist360(tmp.path);
  const std::string common = "render " + quote(files.mesh) + " -c " + quote(twist) + " -s " + quote(files.skeleton) +
                             " -m skeleton-arap -n 10 --size 400x300 --view iso --wireframe";
  EXPECT_RENDERED(cli("render " + quote(files.mesh) + " --size 400x300 --view iso --wireframe -o " + quote(tmp / "rest.png")));
  EXPECT_RENDERED(cli(common + " -o " + quote(tmp / "once.png")));
  EXPECT_RENDERED(cli(common + " --steps 36 -o " + quote(tmp / "steps.png")));
  const Png rest = read_png(tmp / "rest.png"), once = read_png(tmp / "once.png"), steps = read_png(tmp / "steps.png");
  ASSERT_TRUE(rest.ok() && once.ok() && steps.ok());
  EXPECT_LT(differing_share(rest, once), 0.001);  // one solve: the rest shape
  EXPECT_GT(differing_share(rest, steps), 0.01);  // in steps: twisted
  EXPECT_EQ(cli(common + " --steps 0 -o " + quote(tmp / "bad.png")).status, 1);
}

TEST(Render, PrintsTheDeformationsWarningsAsDeformDoes) {
  // render deformed the mesh and dropped the report's warnings: a U-turn that LSE pinches
  // and folds (the report's folded_edges) rendered with exit 0 and only "wrote ...".
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  skelarap::test::TempDir tmp;
  const fs::path u_turn = tmp / "u_turn.json";
  std::ofstream(u_turn) << R"({"groups": [
      {"name": "base", "select": {"box": {"min": [-2, -2, -2], "max": [2, 2, 0]}}},
      {"name": "top", "select": {"box": {"min": [-2, -2, 8], "max": [2, 2, 10]}},
       "rotate": {"axis": [0, 1, 0], "degrees": 180, "center": [0, 0, 8]}, "translate": [4, 0, -4]}]})";
  const auto folded = [&](const std::string& method) {
    const CliRun d = cli("deform " + quote(files.mesh) + " -c " + quote(u_turn) + " -m " + method + " -n 10 --report " +
                         quote(tmp / (method + ".json")) + " -o " + quote(tmp / (method + ".obj")));
    EXPECT_EQ(d.status, 0) << d.output;
    return nlohmann::json::parse(std::ifstream(tmp / (method + ".json"))).at("folded_edges").get<int>();
  };
  const int lse = folded("lse"), arap = folded("arap");
  ASSERT_GT(lse, 0);
  const std::string common = "render " + quote(files.mesh) + " -c " + quote(u_turn) + " -n 10 --size 200x150";
  const CliRun one = cli(common + " -m lse -o " + quote(tmp / "lse.png"));
  EXPECT_RENDERED(one);
  EXPECT_THAT(one.output, ::testing::HasSubstr("warning: " + std::to_string(lse) + " surface edges folded"));
  // In a strip, each panel's warnings are named by the panel.
  const CliRun strip = cli(common + " --panels rest,lse,arap -o " + quote(tmp / "strip.png"));
  EXPECT_RENDERED(strip);
  EXPECT_THAT(strip.output, ::testing::HasSubstr("warning: lse panel: " + std::to_string(lse) + " surface edges folded"));
  if (arap > 0)
    EXPECT_THAT(strip.output, ::testing::HasSubstr("warning: arap panel: " + std::to_string(arap) + " surface edge"));
  EXPECT_THAT(strip.output, ::testing::Not(::testing::HasSubstr("rest panel")));
  // The skeleton-arap and skeleton-edges panels show one deformation: its warnings once,
  // named by the first of them (they were printed for both).
  const fs::path long_skeleton = tmp / "long.skeleton.json";  // its first joint below the capsule
  std::ofstream(long_skeleton) << R"({"joints": [[0, 0, -3], [0, 0, 8]], "bones": [[0, 1]]})";
  const CliRun skeleton_strip = cli("render " + quote(files.mesh) + " -c " + quote(files.constraints) + " -s " +
                                    quote(long_skeleton) + " -n 5 --size 200x150 --panels rest,skeleton-arap,skeleton-edges -o " +
                                    quote(tmp / "skeleton_strip.png"));
  EXPECT_RENDERED(skeleton_strip);
  EXPECT_THAT(skeleton_strip.output, ::testing::HasSubstr("warning: skeleton-arap panel: "));
  EXPECT_THAT(skeleton_strip.output, ::testing::HasSubstr("lies outside the surface"));
  EXPECT_THAT(skeleton_strip.output, ::testing::Not(::testing::HasSubstr("skeleton-edges panel")));
  // The protocol's bend folds nothing with LSE on this capsule: no warning.
  const CliRun bend = cli("render " + quote(files.mesh) + " -c " + quote(files.constraints) +
                          " -m lse --size 200x150 -o " + quote(tmp / "bend.png"));
  EXPECT_RENDERED(bend);
  EXPECT_THAT(bend.output, ::testing::Not(::testing::HasSubstr("warning")));
}

TEST(Render, SkeletonEdgesAreDrawn) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  skelarap::test::TempDir tmp;
  const std::string common = "render " + quote(files.mesh) + " -c " + quote(files.constraints) + " -s " +
                             quote(files.skeleton) + " -m skeleton-arap -n 10 --size 400x300";
  EXPECT_RENDERED(cli(common + " -o " + quote(tmp / "plain.png")));
  EXPECT_RENDERED(cli(common + " --skeleton-edges -o " + quote(tmp / "edges.png")));
  const Png plain = read_png(tmp / "plain.png"), edges = read_png(tmp / "edges.png");
  ASSERT_TRUE(plain.ok() && edges.ok());
  EXPECT_GT(edges.covered(), 0.05);
  EXPECT_GT(differing_share(plain, edges), 0.01);
  // Orange-red lines: pixels clearly redder than the blue-grey mesh.
  size_t red = 0;
  for (size_t i = 0; i + 2 < edges.rgb.size(); i += 3)
    if (edges.rgb[i] > edges.rgb[i + 2] + 40) ++red;
  EXPECT_GT(red, 200u);
}

TEST(Render, ReportsBadInputsAsErrors) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  skelarap::test::TempDir tmp;
  CliRun r = cli("render " + quote(tmp / "missing.off") + " -o " + quote(tmp / "x.png"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("error: "));
  r = cli("render " + quote(files.mesh) + " --size 12x9000 -o " + quote(tmp / "x.png"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("bad image size"));
  r = cli("render " + quote(files.mesh) + " -o " + quote(tmp / "no/such/folder/x.png"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("does not exist"));
  r = cli("render " + quote(files.mesh) + " -c " + quote(files.constraints) + " -m skeleton-arap -o " + quote(tmp / "x.png"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("needs a skeleton"));
  r = cli("render " + quote(files.mesh) + " --view sideways -o " + quote(tmp / "x.png"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("unknown view"));
  // --size is each panel's: five of 8192 made a strip 40,960 wide, written.
  r = cli("render " + quote(files.mesh) + " -c " + quote(files.constraints) +
          " --panels rest,lse,arap,rest,lse --size 8192x16 -o " + quote(tmp / "x.png"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("5 panels make a strip 40960 pixels wide, more than 16384; give a width of at most 3276"));
  r = cli("render " + quote(files.mesh) + " --panels '' -o " + quote(tmp / "x.png"));  // (taken for no --panels)
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("--panels: must list panels"));
  if (skelarap::skeleton_extraction_available()) {
    // -s auto on an open mesh: the refusal names the mesh's file, as deform's does.
    const fs::path open = tmp / "grid.obj";
    skelarap::write_mesh(open, skelarap::make_grid(5));
    r = cli("render " + quote(open) + " -s auto --skeleton-edges -o " + quote(tmp / "x.png"));
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr(open.string() + ": skeleton extraction needs a closed, manifold"));
  }
  EXPECT_FALSE(fs::exists(tmp / "x.png"));
}

TEST(Render, RefusesAnImageOntoAnInputOrNotNamedPng) {
  // render -o cap.off used to replace the input mesh with a PNG, and -o x.jpg wrote PNG
  // data under a JPEG name; an error was also printed twice ("error: Runtime error").
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  skelarap::test::TempDir tmp;
  const fs::path mesh = tmp / "capsule.off";
  const fs::path constraints = tmp / "bend.png";  // a PNG name, to reach the same-file check
  fs::copy_file(files.mesh, mesh);
  fs::copy_file(files.constraints, constraints);
  const auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const std::string before = bytes(mesh);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {"-o " + quote(mesh), "image " + mesh.string() + ": it is written as PNG, so its name must end in .png"},
      {"-c " + quote(constraints) + " -o " + quote(constraints), "image " + constraints.string() + " is the constraints file"},
      {"-o " + quote(tmp / "x.jpg"), "image " + (tmp / "x.jpg").string() + ": it is written as PNG"},
      {"-c " + quote(files.constraints) + " -n -5 -o " + quote(tmp / "x.png"), "--iterations: must be an integer >= 0, got -5"}};
  for (const auto& [args, message] : runs) {
    const CliRun r = cli("render " + quote(mesh) + " " + args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr("error: " + message)) << args;
    EXPECT_THAT(r.output, ::testing::Not(::testing::HasSubstr("Runtime error"))) << args;
  }
  EXPECT_EQ(bytes(mesh), before);
  EXPECT_EQ(bytes(constraints), bytes(files.constraints));
  EXPECT_FALSE(fs::exists(tmp / "x.jpg"));
  EXPECT_FALSE(fs::exists(tmp / "x.png"));
}

#if SKELARAP_HAVE_ASSIMP
TEST(Render, RefusesAnImageOntoATextureOfItsGltf) {
  // A .gltf reads its images too: render -o onto one would replace the model's texture.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  skelarap::test::TempDir tmp;
  const fs::path model = tmp / "model.gltf", texture = tmp / "skin.png";
  ASSERT_EQ(cli("convert " + quote(files.mesh) + " -o " + quote(model)).status, 0);
  nlohmann::json gltf = nlohmann::json::parse(std::ifstream(model));
  gltf["images"] = nlohmann::json::array({{{"uri", "skin.png"}}});
  std::ofstream(model) << gltf.dump();
  std::ofstream(texture) << "not really a png";
  const CliRun r = cli("render " + quote(model) + " -o " + quote(texture));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("error: image " + texture.string() + " is a file that the input mesh " +
                                             model.string() + " reads: an output may not replace an input; give another file name"));
  std::ifstream in(texture);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), "not really a png");
}
#endif

// --- skelarap view, driven by --script in a real window under Xvfb ------------------

namespace {

// A command prefix that gives the viewer a display: xvfb-run (a private server per
// run), else the current $DISPLAY. Empty when neither exists.
std::string display_prefix() {
  if (run("command -v xvfb-run").status == 0) return "xvfb-run -a -s '-screen 0 1280x1024x24' ";
  const char* d = std::getenv("DISPLAY");
  if (d && *d) return " ";
  return "";
}

CliRun view_script(const std::string& args, const std::string& script, const fs::path& dir) {
  const fs::path script_path = dir / "script.txt";
  std::FILE* f = std::fopen(script_path.c_str(), "w");
  std::fputs(script.c_str(), f);
  std::fclose(f);
  // The viewer's own exit status goes to a file: xvfb-run replaces it with 5 when it
  // fails to remove its temporary folder afterwards ("problem while cleaning up
  // temporary directory", seen in CI under ctest -j2), whatever the viewer returned.
  const fs::path status_path = dir / "view.status";
  const std::string viewer =
      quote(std::string(SKELARAP_CLI_PATH)) + " view " + args + " --size 640x480 --script " + quote(script_path);
  const std::string command = display_prefix() + "sh -c " + quote(viewer + "; echo $? > " + quote(status_path));
  const auto run_viewer = [&] {
    fs::remove(status_path);
    CliRun r = run(command);
    if (std::FILE* s = std::fopen(status_path.c_str(), "r")) {
      if (std::fscanf(s, "%d", &r.status) != 1) r.status = -1;
      std::fclose(s);
    }
    return r;
  };
  // Parallel test processes can race for the same display number in xvfb-run -a.
  CliRun r = run_viewer();
  for (int retry = 0; retry < 3 && r.output.find("Xvfb failed to start") != std::string::npos; ++retry) r = run_viewer();
  return r;
}

#define REQUIRE_DISPLAY()                                                             \
  if (display_prefix().empty()) GTEST_SKIP() << "neither xvfb-run nor a $DISPLAY";

// A viewer session: as a render (the window cannot get a GL context: skip).
#define EXPECT_VIEWED(run_result) EXPECT_RENDERED(run_result)

// Holds the bottom cap, drags the top cap right and down (640x480 window, front
// view: the capsule stands along z and fills the height).
std::string bend_script(const fs::path& dir, const std::string& method) {
  const std::string d = dir.string() + "/";
  return "# bend the capsule\n"
         "method " + method + "\n"
         "screenshot " + d + "rest.png\n"
         "select-box anchors 0 430 640 480\n"
         "new-group top\n"
         "select-box top 0 0 640 50\n"
         "drag top 160 90\n"
         "wait-converged\n"
         "screenshot " + d + "bent.png\n"
         "save-constraints " + d + "saved.json\n"
         "save-mesh " + d + "viewer.obj\n"
         "quit\n";
}

}  // namespace

TEST(Viewer, ScriptedDragBendsTheCapsuleAndSavesWhatDeformReproduces) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  EXPECT_VIEWED(view_script(quote(files.mesh) + " -s " + quote(files.skeleton), bend_script(tmp.path, "arap"), tmp.path));
  const Png rest = read_png(tmp / "rest.png"), bent = read_png(tmp / "bent.png");
  ASSERT_TRUE(rest.ok() && bent.ok());
  EXPECT_EQ(rest.width, 640);
  EXPECT_EQ(rest.height, 480);
  EXPECT_EQ(bent.width, 640);
  EXPECT_EQ(bent.height, 480);
  for (const Png* p : {&rest, &bent}) {
    EXPECT_GT(p->covered(), 0.05);
    EXPECT_LT(p->covered(), 0.80);
  }
  EXPECT_GT(differing_share(rest, bent), 0.02);

  // The saved constraints hold both caps (anchors, a moved handle) ...
  const skelarap::ConstraintSet saved = skelarap::read_constraints(tmp / "saved.json");
  ASSERT_EQ(saved.groups.size(), 2u);
  EXPECT_FALSE(saved.groups[0].motion.has_value());
  ASSERT_TRUE(saved.groups[1].motion.has_value());
  EXPECT_GT(saved.groups[1].motion->translate.norm(), 1.0);
  EXPECT_GT(saved.groups[0].select.vertices.size(), 20u);
  EXPECT_GT(saved.groups[1].select.vertices.size(), 20u);
  // ... and `skelarap deform` reproduces the viewer's converged mesh from them.
  const CliRun deformed = cli("deform " + quote(files.mesh) + " -c " + quote(tmp / "saved.json") +
                              " -m arap -n 300 -o " + quote(tmp / "cli.obj"));
  ASSERT_EQ(deformed.status, 0) << deformed.output;
  const skelarap::Mesh a = skelarap::read_mesh(tmp / "viewer.obj").mesh, b = skelarap::read_mesh(tmp / "cli.obj").mesh;
  ASSERT_EQ(a.V.rows(), b.V.rows());
  const skelarap::Mesh rest_mesh = skelarap::read_mesh(files.mesh).mesh;
  EXPECT_GT(skelarap::test::max_distance(a.V, rest_mesh.V), 1.0);  // it did bend
  EXPECT_LT(skelarap::test::max_distance(a.V, b.V), 2e-3 * skelarap::bounding_box_diagonal(rest_mesh.V));
}

TEST(Viewer, LseScriptMatchesDeformExactly) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  EXPECT_VIEWED(view_script(quote(files.mesh), bend_script(tmp.path, "lse"), tmp.path));
  const CliRun deformed = cli("deform " + quote(files.mesh) + " -c " + quote(tmp / "saved.json") + " -m lse -o " +
                              quote(tmp / "cli.obj"));
  ASSERT_EQ(deformed.status, 0) << deformed.output;
  const skelarap::Mesh a = skelarap::read_mesh(tmp / "viewer.obj").mesh, b = skelarap::read_mesh(tmp / "cli.obj").mesh;
  ASSERT_EQ(a.V.rows(), b.V.rows());
  EXPECT_LT(skelarap::test::max_distance(a.V, b.V), 1e-6);
}

TEST(Viewer, SkeletonArapRotationAndLoadedConstraints) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string d = tmp.path.string() + "/";
  // Starts from the bench constraints, then twists the moved cap in the view plane.
  const std::string script = "wait-converged\n"
                             "screenshot " + d + "loaded.png\n"
                             "rotate top 60\n"
                             "wait-converged\n"
                             "screenshot " + d + "rotated.png\n"
                             "save-constraints " + d + "saved.json\n"
                             "quit\n";
  EXPECT_VIEWED(view_script(quote(files.mesh) + " -c " + quote(files.constraints) + " -s " + quote(files.skeleton) +
                                " -m skeleton-arap",
                            script, tmp.path));
  const Png loaded = read_png(tmp / "loaded.png"), rotated = read_png(tmp / "rotated.png");
  ASSERT_TRUE(loaded.ok() && rotated.ok());
  EXPECT_GT(loaded.covered(), 0.05);
  EXPECT_GT(differing_share(loaded, rotated), 0.01);
  const skelarap::ConstraintSet saved = skelarap::read_constraints(tmp / "saved.json");
  ASSERT_EQ(saved.groups.size(), 2u);
  EXPECT_EQ(saved.groups[1].name, "top");
  ASSERT_TRUE(saved.groups[1].motion && saved.groups[1].motion->rotate);
  EXPECT_NEAR(std::abs(saved.groups[1].motion->rotate->degrees), 60, 1e-3);
}

namespace {

// The editor against deform: the capsule bend with skeleton-ARAP, the script that applies
// `settings` and saves the settled mesh, the mesh `deform` gives after 300 iterations, and
// the largest distance between two meshes over the diagonal.
std::string skeleton_bend(const CapsuleFiles& files) {
  return quote(files.mesh) + " -c " + quote(files.constraints) + " -s " + quote(files.skeleton) + " -m skeleton-arap";
}
std::string settle_and_save(const std::string& settings, const fs::path& dir) {
  return settings + "wait-converged\nsave-mesh " + (dir / "viewer.obj").string() + "\nquit\n";
}
skelarap::Mesh deformed(const std::string& args, const fs::path& dir, const std::string& name) {
  const CliRun r = cli("deform " + args + " -n 300 -o " + quote(dir / name));
  EXPECT_EQ(r.status, 0) << r.output;
  return skelarap::read_mesh(dir / name).mesh;
}
double relative_distance(const skelarap::Mesh& a, const skelarap::Mesh& b) {
  EXPECT_EQ(a.V.rows(), b.V.rows());
  if (a.V.rows() != b.V.rows()) return std::numeric_limits<double>::infinity();
  return skelarap::test::max_distance(a.V, b.V) / skelarap::bounding_box_diagonal(a.V);
}

}  // namespace

namespace {
// A method setting of the editor's script gives what deform gives with the same flag,
// and a bad value fails at its line, naming the setting (`bad_message`).
void expect_setting_matches_deform(const std::string& setting, const std::string& flag, const std::string& bad_setting,
                                   const std::string& bad_message) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string args = skeleton_bend(files);
  EXPECT_VIEWED(view_script(args, settle_and_save(setting + "\n", tmp.path), tmp.path));
  const skelarap::Mesh viewer = skelarap::read_mesh(tmp / "viewer.obj").mesh;
  EXPECT_LT(relative_distance(viewer, deformed(args + " " + flag, tmp.path, "cli.obj")), 2e-3);
  const CliRun bad = view_script(args, "wait-frames 1\n" + bad_setting + "\nquit\n", tmp.path);
  EXPECT_EQ(bad.status, 1) << bad.output;
  EXPECT_THAT(bad.output, ::testing::HasSubstr("line 2"));
  EXPECT_THAT(bad.output, ::testing::HasSubstr(bad_message));
}
}  // namespace

TEST(Viewer, AxisWeightSettingMatchesDeform) {
  expect_setting_matches_deform("axis-weight 10", "--axis-weight 10", "axis-weight -1", "axis weight");
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const CliRun zero = view_script(skeleton_bend(files), "skeleton-weight 0\nquit\n", tmp.path);
  EXPECT_EQ(zero.status, 1) << zero.output;
  EXPECT_THAT(zero.output, ::testing::HasSubstr("skeleton weight"));
}

TEST(Viewer, KnotSpacingSettingMatchesDeform) {
  expect_setting_matches_deform("knot-spacing 0", "--knot-spacing 0", "knot-spacing -1", "knot spacing");
}

// The correlation options reach the editor: a user who trades volume for time there
// (--spacing-factor 4: fewer skeleton points, less fill) gets what deform gives. The
// editor solves a few iterations per frame; with the handle still, each frame's warm
// start continues the last one's Anderson history (SolveOptions::warm_start), so it
// lands where one accelerated solve does. (With the fan scales the energy moves with the
// shape and has more than one fixed point: the plain scheme settles at another one, 6.8%
// of the diagonal away, energies 4.677 and 4.480 (docs/methods.md, volume constraint), where
// the editor landed while the history restarted at every frame.)
TEST(Viewer, SpacingFactorMatchesDeform) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string args = skeleton_bend(files);
  EXPECT_VIEWED(view_script(args + " --spacing-factor 4", settle_and_save("", tmp.path), tmp.path));
  const skelarap::Mesh viewer = skelarap::read_mesh(tmp / "viewer.obj").mesh;
  EXPECT_LT(relative_distance(viewer, deformed(args + " --spacing-factor 4", tmp.path, "wide.obj")), 2e-3);
  // ... and it is not the default spacing's shape (8.5% of the diagonal away).
  EXPECT_GT(relative_distance(viewer, deformed(args, tmp.path, "dense.obj")), 1e-2);
}

TEST(Viewer, CorrelationOptionsAreCheckedAndUnusedOnesWarned) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  skelarap::test::TempDir tmp;
  const std::string inputs = quote(files.mesh) + " -s " + quote(files.skeleton);
  for (const std::string& command : {"view " + inputs, "render " + inputs + " -o " + quote(tmp / "x.png")}) {
    SCOPED_TRACE(command);
    CliRun r = cli(command + " --spacing-factor 0");
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr("--spacing-factor: must be a finite number > 0, got 0"));
    r = cli(command + " --rays 2");
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr("--rays: must be an integer from 3 to 4096, got 2"));
  }
  EXPECT_FALSE(fs::exists(tmp / "x.png"));
  // Without a skeleton there is nothing to sample: said, not silently ignored.
  const CliRun r = cli("render " + quote(files.mesh) + " --spacing-factor 4 --size 64x48 -o " + quote(tmp / "rest.png"));
  EXPECT_THAT(r.output, ::testing::HasSubstr("warning: --spacing-factor is not used: there is no skeleton"));
  EXPECT_EQ(cli("render " + quote(files.mesh) + " -m lse --skeleton-weight 0 -o " + quote(tmp / "y.png")).status, 1);
}

#if SKELARAP_HAVE_ASSIMP
TEST(Viewer, BonesSelectGroupsThatTurnAboutTheirJoint) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path rigged = tmp / "rigged.glb";
  Assimp::Exporter exporter;
  ASSERT_EQ(exporter.Export(skelarap::test::rigged_capsule().get(), "glb2", rigged.string()), aiReturn_SUCCESS);
  const std::string d = tmp.path.string() + "/";
  const std::string script = "select-bone anchors hip\n"
                             "new-group top\n"
                             "select-bone top head\n"
                             "rotate top 60\n"
                             "wait-converged\n"
                             "save-constraints " + d + "saved.json\n"
                             "save-mesh " + d + "posed.glb\n"
                             "quit\n";
  EXPECT_VIEWED(view_script(quote(rigged), script, tmp.path));
  const skelarap::MeshFile file = skelarap::read_mesh(rigged);
  int hip = 0, head = 0;
  for (Eigen::Index v = 0; v < file.mesh.V.rows(); ++v) hip += file.mesh.V(v, 2) < 2, head += file.mesh.V(v, 2) >= 6;
  const skelarap::ConstraintSet saved = skelarap::read_constraints(tmp / "saved.json");
  ASSERT_EQ(saved.groups.size(), 2u);
  EXPECT_EQ(saved.groups[0].select.vertices.size(), static_cast<size_t>(hip));
  EXPECT_EQ(saved.groups[1].select.vertices.size(), static_cast<size_t>(head));
  // The head group turned about its bone's joint, the head bone's origin (0, 0, 8): its
  // motion leaves that point in place (a turn about the group's centroid would move it).
  ASSERT_TRUE(saved.groups[1].motion.has_value());
  const skelarap::ResolvedConstraints resolved = skelarap::resolve_constraints(saved, file);  // (a bone centre's origin)
  ASSERT_TRUE(resolved.motions[1].has_value());
  const Eigen::Vector3d joint(0, 0, 8);
  EXPECT_LT((resolved.motions[1]->apply(joint) - joint).norm(), 1e-5);
  EXPECT_GT((resolved.motions[1]->apply(Eigen::Vector3d(0, 0, 9)) - Eigen::Vector3d(0, 0, 9)).norm(), 0.5);
  // Saved as a turn about the joint, by the bone's name, not about the group's centroid
  // with a translation making up for it: `deform --steps` then turns it about the joint
  // all the way (the joint slid away from it half way).
  ASSERT_TRUE(saved.groups[1].motion->rotate.has_value());
  EXPECT_EQ(saved.groups[1].motion->rotate->center_bone, "head");
  EXPECT_LT(saved.groups[1].motion->translate.norm(), 1e-9);
  for (double t : {0.25, 0.5, 0.75})
    EXPECT_LT((resolved.motions[1]->apply_part(joint, t) - joint).norm(), 1e-9) << t;
  EXPECT_EQ(skelarap::read_mesh(tmp / "posed.glb").mesh.V.rows(), file.mesh.V.rows());
  // A bone the rig lacks is named.
  const CliRun bad = view_script(quote(rigged), "select-bone anchors tail\nquit\n", tmp.path);
  EXPECT_EQ(bad.status, 1) << bad.output;
  EXPECT_THAT(bad.output, ::testing::HasSubstr("no bone \"tail\""));
}
#endif

TEST(Viewer, ScriptFailsWhenTheDeformationFails) {
  // A deformation that fails in the deformation thread (here: nothing is constrained)
  // is reported by the script's wait-converged (before, the script went on as if it had
  // worked).
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  CliRun r = view_script(quote(files.mesh), "wait-frames 1\nwait-converged 60\nquit\n", tmp.path);
  SKIP_WITHOUT_GL(r);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 2 (wait-converged): the deformation failed: nothing is constrained"));
  // The volume constraint on an open mesh is refused by the core when the deformation
  // takes it up: at the setting's line.
  skelarap::Mesh open = skelarap::read_mesh(files.mesh).mesh;
  open.F.conservativeResize(open.F.rows() - 2, 3);  // a hole
  skelarap::write_mesh(tmp / "open.off", open);
  r = view_script(quote(tmp / "open.off") + " -c " + quote(files.constraints), "volume global\nwait-converged 60\nquit\n",
                  tmp.path);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 1 (volume): "));
  EXPECT_THAT(r.output, ::testing::HasSubstr("closed mesh"));
}

TEST(Viewer, ScriptErrorsNameTheLine) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  CliRun r = view_script(quote(files.mesh), "wait-frames 1\nfly-away 3\n", tmp.path);
  SKIP_WITHOUT_GL(r);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 2"));
  EXPECT_THAT(r.output, ::testing::HasSubstr("unknown command"));
  r = view_script(quote(files.mesh), "drag anchors 10 10\n", tmp.path);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("anchor"));
  r = view_script(quote(files.mesh), "select-box nosuch 0 0 10 10\n", tmp.path);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("no group 'nosuch'"));
  r = view_script(quote(files.mesh), "iterations 10abc\nquit\n", tmp.path);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("'10abc' is not an integer"));
}

TEST(Render, FigureStripHasOnePanelPerEntry) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  skelarap::test::TempDir tmp;
  const CliRun run = cli("render " + quote(files.mesh) + " -c " + quote(files.constraints) + " -s " + quote(files.skeleton) +
                         " -n 5 --size 160x240 --frame union --panels rest,lse,arap,skeleton-arap,skeleton-edges -o " +
                         quote(tmp / "strip.png"));
  EXPECT_RENDERED(run);
  // The skeleton-arap and skeleton-edges panels show one deformation: three solves, not
  // four (the second skeleton-ARAP solve doubled a 250k-vertex strip's time).
  EXPECT_THAT(run.output, ::testing::HasSubstr("covered; 3 deformations;"));
  const Png strip = read_png(tmp / "strip.png");
  ASSERT_TRUE(strip.ok());
  EXPECT_EQ(strip.width, 5 * 160);
  EXPECT_EQ(strip.height, 240);
  EXPECT_GT(strip.covered(), 0.05);
  EXPECT_LT(strip.covered(), 0.80);
  const CliRun bad = cli("render " + quote(files.mesh) + " --panels rest,lse -o " + quote(tmp / "bad.png"));
  EXPECT_EQ(bad.status, 1) << bad.output;
  EXPECT_THAT(bad.output, ::testing::HasSubstr("needs constraints"));
}

TEST(Viewer, BrushAddsAndRemovesVertices) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string d = tmp.path.string() + "/";
  const std::string script = "brush anchors 320 460 40\n"
                             "select-vertices handle 1790 1791\n"
                             "save-constraints " + d + "a.json\n"
                             "unbrush anchors 320 460 40\n"
                             "save-constraints " + d + "b.json\n"
                             "quit\n";
  EXPECT_VIEWED(view_script(quote(files.mesh), script, tmp.path));
  const skelarap::ConstraintSet a = skelarap::read_constraints(tmp / "a.json"), b = skelarap::read_constraints(tmp / "b.json");
  ASSERT_EQ(a.groups.size(), 2u);
  EXPECT_EQ(a.groups[0].name, "anchors");
  EXPECT_GT(a.groups[0].select.vertices.size(), 10u);
  ASSERT_EQ(b.groups.size(), 1u);  // the emptied anchor group is not written
  EXPECT_EQ(b.groups[0].name, "handle");
  EXPECT_EQ(b.groups[0].select.vertices, (std::vector<int>{1790, 1791}));
}

namespace {

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

TEST(Viewer, UndoAndRedoStepThroughTheGroupEdits) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string d = tmp.path.string() + "/";
  const std::string script = "select-vertices anchors 0 1 2\n"
                             "new-group top\n"
                             "select-vertices top 1790 1791\n"
                             "drag top 40 0\n"
                             "save-constraints " + d + "moved.json\n"
                             "undo\n"  // the drag
                             "save-constraints " + d + "unmoved.json\n"
                             "redo\n"
                             "save-constraints " + d + "redone.json\n"
                             "undo\nundo\nundo\n"  // the drag, the selection, the new group
                             "save-constraints " + d + "anchors.json\n"
                             "load-constraints " + d + "moved.json\n"
                             "undo\n"  // the load
                             "save-constraints " + d + "unloaded.json\n"
                             "select-vertices handle 5\n"  // a new edit: nothing left to redo
                             "save-constraints " + d + "branch.json\n"
                             "quit\n";
  EXPECT_VIEWED(view_script(quote(files.mesh), script, tmp.path));
  using skelarap::ConstraintSet;
  const ConstraintSet moved = skelarap::read_constraints(tmp / "moved.json");
  ASSERT_EQ(moved.groups.size(), 2u);
  EXPECT_EQ(moved.groups[1].name, "top");
  ASSERT_TRUE(moved.groups[1].motion.has_value());
  EXPECT_GT(moved.groups[1].motion->translate.norm(), 0.1);

  const ConstraintSet unmoved = skelarap::read_constraints(tmp / "unmoved.json");
  ASSERT_EQ(unmoved.groups.size(), 2u);
  EXPECT_EQ(unmoved.groups[1].select.vertices, (std::vector<int>{1790, 1791}));
  ASSERT_TRUE(unmoved.groups[1].motion.has_value());
  EXPECT_EQ(unmoved.groups[1].motion->translate.norm(), 0.0);

  EXPECT_EQ(file_bytes(tmp / "redone.json"), file_bytes(tmp / "moved.json"));

  // Back to the start's groups: the anchors' three vertices and the empty "handle".
  const ConstraintSet anchors = skelarap::read_constraints(tmp / "anchors.json");
  ASSERT_EQ(anchors.groups.size(), 1u);
  EXPECT_EQ(anchors.groups[0].name, "anchors");
  EXPECT_EQ(anchors.groups[0].select.vertices, (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(file_bytes(tmp / "unloaded.json"), file_bytes(tmp / "anchors.json"));

  const ConstraintSet branch = skelarap::read_constraints(tmp / "branch.json");
  ASSERT_EQ(branch.groups.size(), 2u);
  EXPECT_EQ(branch.groups[1].name, "handle");
  EXPECT_EQ(branch.groups[1].select.vertices, (std::vector<int>{5}));

  // With nothing to undo or redo, the line fails by name (the start is no step).
  for (const auto& [lines, line, message] :
       {std::tuple<std::string, int, std::string>{"undo\n", 1, "nothing to undo"},
        {"select-vertices handle 7\nundo\nundo\n", 3, "nothing to undo"},
        {"select-vertices handle 7\nundo\nredo\nredo\n", 4, "nothing to redo"},
        {"select-vertices handle 7\nundo\nnew-group x\nredo\n", 4, "nothing to redo"}}) {
    const CliRun bad = view_script(quote(files.mesh), lines + "quit\n", tmp.path);
    SKIP_WITHOUT_GL(bad);
    EXPECT_NE(bad.status, 0) << lines;
    EXPECT_THAT(bad.output, ::testing::HasSubstr("line " + std::to_string(line) + " (")) << lines << bad.output;
    EXPECT_THAT(bad.output, ::testing::HasSubstr(message)) << lines << bad.output;
  }
}

TEST(Viewer, ATurnIsSavedAsItWasMadeBeyondHalfATurn) {
  // The rotation matrix alone says at most 180 degrees: 300 degrees were saved as 60 the
  // other way, which `deform --steps` then turned the short way round.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string d = tmp.path.string() + "/";
  const std::string script = "select-box anchors 0 430 640 480\n"
                             "new-group top\n"
                             "select-box top 0 0 640 50\n"
                             "rotate top 200\nrotate top 100\n"
                             "save-constraints " + d + "turned.json\n"
                             "load-constraints " + d + "turned.json\n"
                             "save-constraints " + d + "again.json\n"
                             "rotate top 60\n"  // a whole turn: the positions are the rest ones, the turn is kept
                             "save-constraints " + d + "whole.json\n"
                             "quit\n";
  EXPECT_VIEWED(view_script(quote(files.mesh), script, tmp.path));
  const skelarap::ConstraintSet turned = skelarap::read_constraints(tmp / "turned.json");
  ASSERT_EQ(turned.groups.size(), 2u);
  ASSERT_TRUE(turned.groups[1].motion && turned.groups[1].motion->rotate);
  EXPECT_NEAR(std::abs(turned.groups[1].motion->rotate->degrees), 300, 1e-9);
  EXPECT_EQ(file_bytes(tmp / "again.json"), file_bytes(tmp / "turned.json"));  // loaded as saved
  const skelarap::ConstraintSet whole = skelarap::read_constraints(tmp / "whole.json");
  ASSERT_TRUE(whole.groups[1].motion && whole.groups[1].motion->rotate);
  EXPECT_NEAR(std::abs(whole.groups[1].motion->rotate->degrees), 360, 1e-9);
}

TEST(Viewer, DragInFollowsTheMotionsAsDeformStepsDoes) {
  // Loaded, a 360-degree turn of the top is its rest positions: the editor showed the rest
  // shape. drag-in takes the handles there in steps, and skeleton-ARAP keeps the twist.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path twist = write_twist360(tmp.path);
  const std::string d = tmp.path.string() + "/";
  const std::string script = "wait-converged\nsave-mesh " + d + "loaded.obj\n"
                             "drag-in 24\nwait-converged\nsave-mesh " + d + "dragged.obj\n"
                             "save-constraints " + d + "saved.json\nquit\n";
  EXPECT_VIEWED(view_script(quote(files.mesh) + " -c " + quote(twist) + " -s " + quote(files.skeleton) + " -m skeleton-arap",
                            script, tmp.path));
  const skelarap::Mesh rest = skelarap::read_mesh(files.mesh).mesh;
  const skelarap::Mesh loaded = skelarap::read_mesh(tmp / "loaded.obj").mesh, dragged = skelarap::read_mesh(tmp / "dragged.obj").mesh;
  const double diagonal = skelarap::bounding_box_diagonal(rest.V);
  EXPECT_LT(skelarap::test::max_distance(loaded.V, rest.V), 1e-3 * diagonal);
  std::complex<double> ring = 0;
  for (Eigen::Index v = 0; v < rest.V.rows(); ++v)
    if (std::abs(rest.V(v, 2) - 4) < 0.3)
      ring += std::complex<double>(dragged.V(v, 0), dragged.V(v, 1)) / std::complex<double>(rest.V(v, 0), rest.V(v, 1));
  EXPECT_GT(std::abs(std::arg(ring)) * 180 / M_PI, 90);
  // The motions are unchanged by the drag-in: the file saved is the one loaded.
  const skelarap::ConstraintSet saved = skelarap::read_constraints(tmp / "saved.json");
  ASSERT_EQ(saved.groups.size(), 2u);
  ASSERT_TRUE(saved.groups[1].motion && saved.groups[1].motion->rotate);
  EXPECT_NEAR(saved.groups[1].motion->rotate->degrees, 360, 1e-9);

  for (const auto& [lines, message] : {std::pair<std::string, std::string>{"drag-in 0\n", "1 to 10000 steps"},
                                       {"drag-in 5\n", "nothing to drag in"}}) {
    const CliRun bad = view_script(quote(files.mesh), lines + "quit\n", tmp.path);
    SKIP_WITHOUT_GL(bad);
    EXPECT_NE(bad.status, 0) << lines;
    EXPECT_THAT(bad.output, ::testing::HasSubstr("line 1 (drag-in)")) << bad.output;
    EXPECT_THAT(bad.output, ::testing::HasSubstr(message)) << bad.output;
  }
}

TEST(Viewer, ScriptOutputsNeverReplaceAnInput) {
  // `screenshot victim.obj` replaced the loaded mesh with PNG data, `save-constraints
  // victim.obj` with JSON, a screenshot named after the script replaced the script, and
  // `screenshot shot.jpg` wrote PNG under a JPEG name: the checks `render` makes.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path mesh = tmp / "victim.off", constraints = tmp / "bend.png", skeleton = tmp / "capsule.skeleton.json";
  const fs::path script = tmp / "script.txt";  // where view_script writes it
  fs::copy_file(files.mesh, mesh);
  fs::copy_file(files.constraints, constraints);  // a PNG name, to reach the same-file check
  fs::copy_file(files.skeleton, skeleton);
  const std::string args = quote(mesh) + " -c " + quote(constraints) + " -s " + quote(skeleton);
  const std::vector<std::pair<std::string, std::string>> lines = {
      {"screenshot " + mesh.string(), "image " + mesh.string() + ": it is written as PNG, so its name must end in .png"},
      {"screenshot " + (tmp / "shot.jpg").string(), "image " + (tmp / "shot.jpg").string() + ": it is written as PNG"},
      {"screenshot " + script.string(), "image " + script.string() + ": it is written as PNG"},
      {"screenshot " + constraints.string(), "image " + constraints.string() + " is the constraints file"},
      {"screenshot-window " + constraints.string(), "image " + constraints.string() + " is the constraints file"},
      {"save-mesh " + mesh.string(), "mesh " + mesh.string() + " is the input mesh"},
      {"save-constraints " + mesh.string(), "constraints " + mesh.string() + ": it is written as JSON, so its name must end in .json"},
      {"save-constraints " + skeleton.string(), "constraints " + skeleton.string() + " is the skeleton file"},
      {"save-constraints " + script.string(), "constraints " + script.string() + ": it is written as JSON"}};
  for (const auto& [line, message] : lines) {
    SCOPED_TRACE(line);
    const std::string text = "wait-frames 1\n" + line + "\nquit\n";
    const CliRun r = view_script(args, text, tmp.path);
    SKIP_WITHOUT_GL(r);
    EXPECT_EQ(r.status, 1) << r.output;
    const std::string command = line.substr(0, line.find(' '));
    EXPECT_THAT(r.output, ::testing::HasSubstr("line 2 (" + command + "): " + message));
    EXPECT_EQ(file_bytes(script), text);
  }
  EXPECT_EQ(file_bytes(mesh), file_bytes(files.mesh));
  EXPECT_EQ(file_bytes(constraints), file_bytes(files.constraints));
  EXPECT_EQ(file_bytes(skeleton), file_bytes(files.skeleton));
  EXPECT_FALSE(fs::exists(tmp / "shot.jpg"));

  // Other names are written, each through a temporary file renamed into place: the
  // folder holds the three outputs and nothing else.
  const fs::path out = tmp / "out";
  fs::create_directory(out);
  EXPECT_VIEWED(view_script(args,
                            "screenshot " + (out / "a.png").string() + "\nsave-mesh " + (out / "a.obj").string() +
                                "\nsave-constraints " + (out / "a.json").string() + "\nquit\n",
                            tmp.path));
  std::vector<std::string> written;
  for (const auto& entry : fs::directory_iterator(out)) written.push_back(entry.path().filename().string());
  std::sort(written.begin(), written.end());
  EXPECT_EQ(written, (std::vector<std::string>{"a.json", "a.obj", "a.png"}));
}

TEST(Viewer, ScriptOutputsAreCheckedBeforeItRuns) {
  // A save into a missing folder or in a format that is not written failed only when its
  // line ran, after the work of the lines before it (here an unknown command, which fails
  // when it runs, comes first); an output onto the input mesh named it once, whatever the
  // spelling. Now each fails before the script starts, at its line, naming the files.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path mesh = tmp / "victim.off", loaded = tmp / "loaded.json", missing = tmp / "missing";
  fs::copy_file(files.mesh, mesh);
  fs::copy_file(files.constraints, loaded);
  const fs::path respelled = tmp.path / "." / "victim.off";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"save-mesh " + (missing / "x.obj").string(), "line 3 (save-mesh): mesh " + (missing / "x.obj").string() +
                                                       ": the folder " + missing.string() + " does not exist"},
      {"screenshot " + (missing / "x.png").string(), "line 3 (screenshot): image " + (missing / "x.png").string() +
                                                        ": the folder " + missing.string() + " does not exist"},
      {"save-mesh " + (tmp / "x.xyz").string(), "line 3 (save-mesh): cannot write " + (tmp / "x.xyz").string() +
                                                   ": unknown mesh format '.xyz'"},
      {"save-mesh " + respelled.string(), "line 3 (save-mesh): mesh " + respelled.string() + " is the input mesh " +
                                             mesh.string() + ": an output may not replace an input"}};
  for (const auto& [lines, message] : cases) {
    SCOPED_TRACE(lines);
    const CliRun r = view_script(quote(mesh), "wait-frames 1\nfly-away 3\n" + lines + "\nquit\n", tmp.path);
    SKIP_WITHOUT_GL(r);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr("error: script " + (tmp / "script.txt").string() + " " + message));
    EXPECT_THAT(r.output, ::testing::Not(::testing::HasSubstr("unknown command")));
  }
  EXPECT_EQ(file_bytes(mesh), file_bytes(files.mesh));
  EXPECT_EQ(file_bytes(loaded), file_bytes(files.constraints));
  EXPECT_FALSE(fs::exists(missing));
  EXPECT_FALSE(fs::exists(tmp / "x.xyz"));
  // Saved before it is loaded, a file is written, then read back.
  EXPECT_VIEWED(view_script(quote(mesh) + " -c " + quote(files.constraints),
                            "save-constraints " + (tmp / "round.json").string() + "\nload-constraints " +
                                (tmp / "round.json").string() + "\nquit\n",
                            tmp.path));
  EXPECT_EQ(skelarap::read_constraints(tmp / "round.json").groups.size(), 2u);
}

TEST(Viewer, ConstraintsAreSavedOverTheFileTheyWereReadFrom) {
  // The panel loads and saves constraints under one name: the constraints file read in
  // (-c, or loaded) is the document being edited, and saving over it is allowed (whole or
  // not at all); it was refused as an input.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path given = tmp / "given.json", loaded = tmp / "loaded.json";
  fs::copy_file(files.constraints, given);
  std::ofstream(loaded) << R"({"groups": [{"name": "tip", "select": {"vertices": [0, 1]}}]})";
  EXPECT_VIEWED(view_script(quote(files.mesh) + " -c " + quote(given),
                            "new-group extra\nselect-vertices extra 5 6 7\nsave-constraints " + given.string() +
                                "\nload-constraints " + loaded.string() + "\nnew-group more\nselect-vertices more 8\n"
                                "save-constraints " + loaded.string() +
                                "\nquit\n",
                            tmp.path));
  EXPECT_EQ(skelarap::read_constraints(given).groups.size(), 3u);   // the file's two and "extra"
  EXPECT_EQ(skelarap::read_constraints(loaded).groups.size(), 2u);  // "tip" and "more"
}

TEST(Viewer, AFailedScriptTakesBackWhatItWrote) {
  // The screenshot, mesh and constraints written before a later line failed stayed, and
  // the mesh had replaced the file there: a script's outputs are now all or none, as a
  // CLI run's are.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path out = tmp / "out";
  fs::create_directory(out);
  std::ofstream(out / "a.obj") << "the mesh that was there\n";
  const std::string writes = "select-vertices handle 1790 1791\nscreenshot " + (out / "a.png").string() + "\nsave-mesh " +
                             (out / "a.obj").string() + "\nsave-constraints " + (out / "a.json").string() +
                             "\nsave-mesh " + (out / "a.obj").string() + "\nwait-frames 2\n";
  const CliRun r = view_script(quote(files.mesh), writes + "fly-away 3\nquit\n", tmp.path);
  SKIP_WITHOUT_GL(r);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 7 (fly-away): unknown command 'fly-away' (the files the script wrote are taken back)"));
  EXPECT_EQ(skelarap::test::folder_entries(out), std::vector<std::string>{"a.obj"});
  EXPECT_TRUE(file_bytes(out / "a.obj") == "the mesh that was there\n") << "a.obj was replaced";
  // Run to its end, the script keeps them all, and nothing else is left in the folder.
  EXPECT_VIEWED(view_script(quote(files.mesh), writes + "quit\n", tmp.path));
  EXPECT_EQ(skelarap::test::folder_entries(out), (std::vector<std::string>{"a.json", "a.obj", "a.png"}));
  EXPECT_EQ(skelarap::read_mesh(out / "a.obj").mesh.V.rows(), skelarap::read_mesh(files.mesh).mesh.V.rows());
}

#if SKELARAP_HAVE_ASSIMP
TEST(Viewer, SaveMeshNeverReplacesAFileItsGltfReads) {
  // save-mesh data.gltf wrote data.bin, the buffer that the loaded model.gltf reads: the
  // input then read as the saved mesh. The editor checks the files written with its
  // output as the CLI does (files_written_by_write_mesh against files_read_by_read_mesh).
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path model = tmp / "model.gltf", data = tmp / "data.bin";
  ASSERT_EQ(cli("convert " + quote(files.mesh) + " -o " + quote(model)).status, 0);
  fs::rename(tmp / "model.bin", data);
  nlohmann::json gltf = nlohmann::json::parse(std::ifstream(model));
  gltf["buffers"][0]["uri"] = "data.bin";
  std::ofstream(model) << gltf.dump();
  const std::string before = file_bytes(data);
  const CliRun r = view_script(quote(model), "wait-frames 1\nsave-mesh " + (tmp / "data.gltf").string() + "\nquit\n", tmp.path);
  SKIP_WITHOUT_GL(r);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 2 (save-mesh): " + data.string() + " (written with the mesh " +
                                             (tmp / "data.gltf").string() + ") is a file that the input mesh " +
                                             model.string() + " reads: an output may not replace an input"));
  EXPECT_EQ(file_bytes(data), before);
  EXPECT_FALSE(fs::exists(tmp / "data.gltf"));
  // Another name is written with its own buffer, the two all or none.
  EXPECT_VIEWED(view_script(quote(model), "save-mesh " + (tmp / "posed.gltf").string() + "\nquit\n", tmp.path));
  EXPECT_TRUE(fs::exists(tmp / "posed.bin"));
  EXPECT_EQ(file_bytes(data), before);
}

TEST(Viewer, LoadedRotationAboutABoneTurnsAboutThatBone) {
  // `"center": "spine"` was read as the origin: the editor's head ended 3.46 from the
  // targets `skelarap deform` meets, and save-constraints wrote "center": [0, 0, 0].
  REQUIRE_VIEWER_CLI();
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path rigged = tmp / "rigged.glb", constraints = tmp / "rig.constraints.json";
  Assimp::Exporter exporter;
  ASSERT_EQ(exporter.Export(skelarap::test::rigged_capsule().get(), "glb2", rigged.string()), aiReturn_SUCCESS);
  std::ofstream(constraints) << R"({ "groups": [
  { "name": "base", "select": { "bone": "hip" } },
  { "name": "head", "select": { "bone": "head" }, "rotate": { "axis": [0,1,0], "degrees": 60, "center": "spine" } }
] })";
  const std::string d = tmp.path.string() + "/";
  EXPECT_VIEWED(view_script(quote(rigged) + " -c " + quote(constraints),
                            "iterations 10\nwait-converged 60\nsave-mesh " + d + "viewer.obj\nsave-constraints " + d +
                                "saved.json\nquit\n",
                            tmp.path));
  const skelarap::MeshFile file = skelarap::read_mesh(rigged);
  const skelarap::ResolvedConstraints wanted = skelarap::resolve_constraints(skelarap::read_constraints(constraints), file);
  // The head turned about the spine's joint (0, 0, 4): the editor's mesh meets the
  // targets the library resolves (hard constraints, as deform meets them).
  const skelarap::Mesh viewer = skelarap::read_mesh(tmp / "viewer.obj").mesh;
  ASSERT_EQ(viewer.V.rows(), file.mesh.V.rows());
  double off = 0;
  for (size_t k = 0; k < wanted.vertices.size(); ++k)
    off = std::max(off, (viewer.V.row(wanted.vertices[k]) - wanted.targets.row(Eigen::Index(k))).norm());
  EXPECT_LT(off, 1e-6);
  // The saved file keeps the bone's name, so deform resolves it to the same targets.
  const skelarap::ConstraintSet saved = skelarap::read_constraints(tmp / "saved.json");
  ASSERT_EQ(saved.groups.size(), 2u);
  ASSERT_TRUE(saved.groups[1].motion && saved.groups[1].motion->rotate);
  EXPECT_EQ(saved.groups[1].motion->rotate->center_bone, "spine");
  const skelarap::ResolvedConstraints again = skelarap::resolve_constraints(saved, file);
  ASSERT_EQ(again.vertices, wanted.vertices);
  EXPECT_LT(skelarap::test::max_distance(again.targets, wanted.targets), 1e-9);
}
#endif

TEST(Viewer, BadSettingsFailAtTheirOwnLine) {
  // poisson-ratio 0.7, volume per-bone without skeleton-arap and volume global after
  // method lse were taken: the worker's Deformer refused them later, so the script ended
  // with the mesh at rest and exit 0, or failed at a later wait-converged line. The
  // messages are the core's (the ranges live there), the line is the setting's.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string args = skeleton_bend(files);  // starts with skeleton-arap
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"poisson-ratio 0.7", "line 2 (poisson-ratio): the Poisson ratio must be a number from 0 (off) to 0.5 (incompressible)"},
      {"poisson-ratio -0.1", "line 2 (poisson-ratio): the Poisson ratio must be a number from 0 (off) to 0.5"},
      {"method arap\nvolume per-bone", "line 3 (volume): the per-bone volume constraint needs the skeleton-arap method"},
      {"volume per-bone\nmethod arap", "line 3 (method): the per-bone volume constraint needs the skeleton-arap method"},
      {"method lse\nvolume global", "line 3 (volume): the volume constraint applies to arap and skeleton-arap, not to lse"},
      {"volume global\nmethod lse", "line 3 (method): the volume constraint applies to arap and skeleton-arap, not to lse"},
      {"volume everywhere", "line 2 (volume): "}};
  for (const auto& [settings, message] : cases) {
    SCOPED_TRACE(settings);
    const CliRun r = view_script(args, "wait-frames 1\n" + settings + "\nwait-converged 60\nquit\n", tmp.path);
    SKIP_WITHOUT_GL(r);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr(message));
  }
  // The bounds themselves are taken.
  EXPECT_VIEWED(view_script(args, "poisson-ratio 0.5\npoisson-ratio 0\nquit\n", tmp.path));
}

TEST(Viewer, PerBoneVolumeMatchesDeform) {
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string args = skeleton_bend(files);
  EXPECT_VIEWED(view_script(args, settle_and_save("volume per-bone\n", tmp.path), tmp.path));
  const skelarap::Mesh viewer = skelarap::read_mesh(tmp / "viewer.obj").mesh;
  EXPECT_LT(relative_distance(viewer, deformed(args + " --volume per-bone", tmp.path, "cli.obj")), 2e-3);
  // ... and it is not the shape without the constraint.
  EXPECT_GT(relative_distance(viewer, deformed(args, tmp.path, "off.obj")), 1e-3);
}

TEST(Viewer, AFailedScreenshotNamesItsLine) {
  // save-mesh named its line when it failed; a screenshot, written at the end of the
  // frame, failed with the bare error.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path shot = tmp / "no/such/folder/x.png";
  const CliRun r = view_script(quote(files.mesh), "wait-frames 1\nscreenshot " + shot.string() + "\nquit\n", tmp.path);
  SKIP_WITHOUT_GL(r);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 2 (screenshot): image " + shot.string()));
  EXPECT_THAT(r.output, ::testing::HasSubstr("does not exist"));
}

TEST(Viewer, NegativeFrameCountsAndBrushRadiiFailNamingTheLine) {
  // wait-frames -1 waited no frame and brush with a radius of -5 selected nothing, both
  // without a word, and the script went on (exit code 0): a mistyped argument.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"wait-frames -1", "line 2 (wait-frames): the number of frames must be 0 or more, got '-1'"},
      {"brush handle 400 300 -5", "line 2 (brush): the brush radius must be a number of pixels above 0, got '-5'"},
      {"unbrush handle 400 300 0", "line 2 (unbrush): the brush radius must be a number of pixels above 0, got '0'"}};
  for (const auto& [line, message] : cases) {
    SCOPED_TRACE(line);
    const CliRun r = view_script(quote(files.mesh), "wait-frames 1\n" + line + "\nquit\n", tmp.path);
    SKIP_WITHOUT_GL(r);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr(message));
  }
  // Zero frames is no wait, and a positive radius brushes.
  EXPECT_VIEWED(view_script(quote(files.mesh), "wait-frames 0\nbrush handle 400 300 30\nquit\n", tmp.path));
}

TEST(Viewer, WaitConvergedTimeoutIsBounded) {
  // wait-converged 10000000000 timed out at once: now + 1e13 ms overflowed the clock.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string args = quote(files.mesh) + " -c " + quote(files.constraints);
  for (const std::string timeout : {"10000000000", "1e10", "86401", "0", "-5"}) {
    SCOPED_TRACE(timeout);
    const CliRun r = view_script(args, "wait-frames 1\nwait-converged " + timeout + "\nquit\n", tmp.path);
    SKIP_WITHOUT_GL(r);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr("line 2 (wait-converged): the timeout must be a number of seconds above 0 "
                                               "and at most 86400 (a day), got '" + timeout + "'"));
    EXPECT_THAT(r.output, ::testing::Not(::testing::HasSubstr("timed out")));
  }
  // The longest one is a wait like any other.
  EXPECT_VIEWED(view_script(args, "wait-converged 86400\nsave-mesh " + (tmp / "bent.obj").string() + "\nquit\n", tmp.path));
  EXPECT_TRUE(fs::exists(tmp / "bent.obj"));
}

TEST(Viewer, AFolderGivenAsTheScriptIsRefused) {
  // --script DIR opened the folder, read no line and ran an empty script: the window stayed
  // open, interactive, with no error. Refused before any window, as -c DIR is (no display
  // needed: the check comes first).
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  skelarap::test::TempDir tmp;
  const fs::path folder = tmp / "sdir";
  fs::create_directory(folder);
  const CliRun r = run("env -u DISPLAY " + quote(std::string(SKELARAP_CLI_PATH)) + " view " + quote(files.mesh) +
                       " --script " + quote(folder));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("error: script " + folder.string() + ": is a directory, not a file"));
  EXPECT_EQ(skelarap::test::folder_entries(tmp.path), std::vector<std::string>{"sdir"});
}

TEST(Viewer, AScriptsByteOrderMarkIsSkipped) {
  // A script saved with a UTF-8 byte order mark (Windows editors) failed at once with
  // "line 1 (\xef\xbb\xbfnew-group): unknown command", the mark invisible in the message.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string bom = "\xef\xbb\xbf";
  EXPECT_VIEWED(view_script(quote(files.mesh),
                            bom + "new-group tip\nselect-vertices tip 1790 1791\nsave-constraints " +
                                (tmp / "c.json").string() + "\nquit\n",
                            tmp.path));
  const skelarap::ConstraintSet saved = skelarap::read_constraints(tmp / "c.json");
  ASSERT_EQ(saved.groups.size(), 1u);
  EXPECT_EQ(saved.groups[0].name, "tip");
  // The lines are counted as before: the mark is on line 1.
  const CliRun bad = view_script(quote(files.mesh), bom + "wait-frames 1\nfly-away 3\n", tmp.path);
  EXPECT_EQ(bad.status, 1) << bad.output;
  EXPECT_THAT(bad.output, ::testing::HasSubstr("line 2 (fly-away): unknown command 'fly-away'"));
}

TEST(Viewer, ConstraintsAreSavedOnlyUnderAJsonName) {
  // save-constraints c.obj wrote JSON into c.obj, where the CLI refuses a JSON output not
  // named .json. The script's check before it runs and the panel's save are one check.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path obj = tmp / "c.obj";
  std::ofstream(obj) << "ORIGINAL\n";
  const CliRun r = view_script(quote(files.mesh) + " -c " + quote(files.constraints),
                               "wait-frames 1\nsave-constraints " + obj.string() + "\nquit\n", tmp.path);
  SKIP_WITHOUT_GL(r);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 2 (save-constraints): constraints " + obj.string() +
                                             ": it is written as JSON, so its name must end in .json"));
  EXPECT_EQ(file_bytes(obj), "ORIGINAL\n");
  // Any case of .json is taken, and so is a device, written in place.
  EXPECT_VIEWED(view_script(quote(files.mesh) + " -c " + quote(files.constraints),
                            "save-constraints " + (tmp / "C.JSON").string() + "\nsave-constraints /dev/null\nquit\n",
                            tmp.path));
  EXPECT_EQ(skelarap::read_constraints(tmp / "C.JSON").groups.size(), 2u);
}

TEST(Viewer, AFailedScriptSaysItTookFilesBackOnlyWhenItDid) {
  // "(the files the script wrote are taken back)" ended the error of a script whose only
  // write had failed: a first save-constraints with no group vertices, a save-mesh onto a
  // link to /dev/full.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  fs::create_symlink("/dev/full", tmp / "full.obj");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"save-constraints " + (tmp / "c.json").string(), "line 1 (save-constraints): nothing to save: no group has vertices"},
      {"save-mesh " + (tmp / "full.obj").string(), "line 1 (save-mesh): "}};
  for (const auto& [line, message] : cases) {
    SCOPED_TRACE(line);
    const CliRun r = view_script(quote(files.mesh), line + "\nquit\n", tmp.path);
    SKIP_WITHOUT_GL(r);
    EXPECT_EQ(r.status, 1) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr(message));
    EXPECT_THAT(r.output, ::testing::Not(::testing::HasSubstr("taken back")));
  }
  EXPECT_EQ(skelarap::test::folder_entries(tmp.path), (std::vector<std::string>{"full.obj", "script.txt", "view.status"}));
  // When a write is taken back, it is said (Viewer.AFailedScriptTakesBackWhatItWrote).
  const CliRun r = view_script(quote(files.mesh), "select-vertices handle 1\nsave-constraints " + (tmp / "c.json").string() +
                                                      "\nsave-mesh " + (tmp / "full.obj").string() + "\nquit\n",
                               tmp.path);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("line 3 (save-mesh): "));
  EXPECT_THAT(r.output, ::testing::HasSubstr("(the files the script wrote are taken back)"));
  EXPECT_FALSE(fs::exists(tmp / "c.json"));
}

namespace {

// `view ARGS --script` with `script`, sent `signal` once `ready` (a file the script
// writes) exists: the viewer alone, or its whole process group (xvfb-run and its X server
// too) as Ctrl+C in a terminal and `timeout -s INT` send it. The viewer runs in a child
// whose SIGINT is the default, as a terminal's foreground job: a test run in the
// background inherits it ignored, and the viewer keeps an ignored signal ignored. Returns
// its output and its own exit status (-1 when the group's shell died with it, or when it
// did not end within a minute of the signal: then it is killed).
CliRun interrupt_view(const std::string& args, const std::string& script, const fs::path& dir, const fs::path& ready,
                      int signal, bool whole_group = false) {
  const fs::path script_path = dir / "script.txt", pid_path = dir / "pid", status_path = dir / "status", log = dir / "log";
  std::ofstream(script_path) << script;
  for (const fs::path& p : {pid_path, status_path, log, ready}) fs::remove(p);
  const std::string viewer = "echo $$ > " + quote(pid_path) + "; exec " + quote(std::string(SKELARAP_CLI_PATH)) +
                             " view " + args + " --size 640x480 --script " + quote(script_path);
  const std::string command = display_prefix() + "sh -c " + quote("sh -c " + quote(viewer) + "; echo $? > " + quote(status_path)) +
                              " > " + quote(log) + " 2>&1";
  const pid_t child = fork();
  if (child == 0) {
    setpgid(0, 0);
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
    execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  bool child_ended = false;
  const auto poll_child = [&] { return child_ended = child_ended || waitpid(child, nullptr, WNOHANG) == child; };
  int pid = 0;
  const auto viewer_gone = [&](double seconds) {  // (not our child: kill(pid, 0) until it is no more)
    for (int k = 0; k < seconds * 20; ++k) {
      poll_child();
      if (kill(pid, 0) != 0 && errno == ESRCH) return true;
      usleep(50000);
    }
    return false;
  };
  CliRun r;
  for (int k = 0; k < 1200 && !poll_child(); ++k) {  // a minute for the window to open and the script to get there
    if (fs::exists(ready) && fs::exists(pid_path)) {
      usleep(300000);  // on to the next line
      std::ifstream(pid_path) >> pid;
      if (pid <= 0 || kill(whole_group ? -child : pid, signal) != 0) break;
      if (!viewer_gone(60)) {
        kill(-child, SIGKILL);
        viewer_gone(10);
        return r;
      }
      break;
    }
    usleep(50000);
  }
  for (int k = 0; k < 1200 && !poll_child(); ++k) usleep(50000);  // the shells after it
  if (!child_ended) kill(-child, SIGKILL), waitpid(child, nullptr, 0);
  std::ifstream(status_path) >> r.status;
  r.output = file_bytes(log);
  return r;
}

}  // namespace

TEST(Viewer, AnInterruptedScriptFailsAndTakesBackWhatItWrote) {
  // Ctrl+C (SIGINT) during a script killed the viewer where it stood: the mesh it had
  // saved over keep.obj, its screenshot and a hidden `.keep.obj.keep-<hex>` stayed. An
  // interrupted script now fails as a failed script does (its writes taken back), with
  // 128 + the signal as its exit status; a session past its script's end closes as when
  // its window is closed.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const fs::path keep = tmp / "keep.obj", shot = tmp / "new.png";
  const std::string script = "save-mesh " + keep.string() + "\nscreenshot " + shot.string() + "\nwait-frames 100000000\nquit\n";
  for (const auto& [signal, name] : {std::pair<int, std::string>{SIGINT, "SIGINT"}, {SIGTERM, "SIGTERM"}}) {
    SCOPED_TRACE(name);
    std::ofstream(keep) << "ORIGINAL\n";
    const CliRun r = interrupt_view(quote(files.mesh), script, tmp.path, shot, signal);
    SKIP_WITHOUT_GL(r);
    EXPECT_EQ(r.status, 128 + signal) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr("line 3 (wait-frames): interrupted by " + name +
                                               " before the script's end (the files the script wrote are taken back)"));
    EXPECT_TRUE(file_bytes(keep) == "ORIGINAL\n") << "keep.obj was replaced";
    EXPECT_EQ(skelarap::test::folder_entries(tmp.path),
              (std::vector<std::string>{"keep.obj", "log", "pid", "script.txt", "status"}));
  }
  // Ctrl+C in a terminal, or timeout -s INT, signals the whole group: xvfb-run then stops
  // its X server, and Xlib ends the viewer from inside its next X call (exit()), unless the
  // viewer noticed the signal first. Either way, the same end (the status is lost with the
  // shells that the signal ended).
  std::ofstream(keep) << "ORIGINAL\n";
  const CliRun group = interrupt_view(quote(files.mesh), script, tmp.path, shot, SIGINT, true);
  EXPECT_THAT(group.output, ::testing::HasSubstr("line 3 (wait-frames): interrupted by SIGINT before the script's end (the "
                                                 "files the script wrote are taken back)"));
  EXPECT_TRUE(file_bytes(keep) == "ORIGINAL\n") << "keep.obj was replaced";
  std::vector<std::string> left = skelarap::test::folder_entries(tmp.path);
  left.erase(std::remove(left.begin(), left.end(), "status"), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"keep.obj", "log", "pid", "script.txt"}));
  // The script ran to its end (its outputs are kept): the window left open is closed.
  const fs::path saved = tmp / "saved.obj";
  const CliRun r = interrupt_view(quote(files.mesh), "save-mesh " + saved.string() + "\n", tmp.path, saved, SIGINT);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, ::testing::Not(::testing::HasSubstr("error")));
  EXPECT_EQ(skelarap::read_mesh(saved).mesh.V.rows(), skelarap::read_mesh(files.mesh).mesh.V.rows());
  EXPECT_EQ(skelarap::test::folder_entries(tmp.path),
            (std::vector<std::string>{"keep.obj", "log", "pid", "saved.obj", "script.txt", "status"}));
}

TEST(Viewer, TheMeshAndScreenshotsSavedRightAfterADragShowTheDrag) {
  // save-mesh right after a drag saved the rest shape (the deformation had not answered the
  // drag yet), where save-constraints at the same line records the drag; a screenshot there
  // showed the rest shape too. They now wait until the shape is solved for the targets.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  REQUIRE_DISPLAY();
  skelarap::test::TempDir tmp;
  const std::string d = tmp.path.string() + "/";
  const std::string script = "screenshot " + d + "rest.png\n"
                             "select-box anchors 0 430 640 480\n"
                             "new-group top\n"
                             "select-box top 0 0 640 50\n"
                             "drag top 160 90\n"
                             "save-mesh " + d + "early.obj\n"
                             "screenshot " + d + "early.png\n"
                             "save-constraints " + d + "early.json\n"
                             "wait-converged\n"
                             "save-mesh " + d + "late.obj\n"
                             "quit\n";
  EXPECT_VIEWED(view_script(quote(files.mesh), script, tmp.path));
  const skelarap::MeshFile rest = skelarap::read_mesh(files.mesh);
  const skelarap::Mesh early = skelarap::read_mesh(tmp / "early.obj").mesh, late = skelarap::read_mesh(tmp / "late.obj").mesh;
  const double diagonal = skelarap::bounding_box_diagonal(rest.mesh.V);
  // The mesh saved meets the targets of the constraints saved with it (hard constraints) ...
  const skelarap::ResolvedConstraints saved =
      skelarap::resolve_constraints(skelarap::read_constraints(tmp / "early.json"), rest);
  ASSERT_GT(skelarap::test::max_distance(saved.targets, rest.mesh.V(saved.vertices, Eigen::all)), 0.1 * diagonal);
  EXPECT_LT(skelarap::test::max_distance(early.V(saved.vertices, Eigen::all), saved.targets), 1e-9 * diagonal);
  EXPECT_GT(skelarap::test::max_distance(early.V, rest.mesh.V), 0.1 * diagonal);
  EXPECT_GT(skelarap::test::max_distance(late.V, rest.mesh.V), 0.1 * diagonal);
  // ... and the screenshot shows it bent.
  const Png before = read_png(tmp / "rest.png"), after = read_png(tmp / "early.png");
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_GT(differing_share(before, after), 0.02);
}

TEST(Render, OptionsItsDeformationsDoNotUseAreWarnedAsDeformWarns) {
  // render took them in silence where deform warns: the skeleton's options with -m arap,
  // --volume without -c (nothing is deformed), --steps with LSE, and --skeleton-edges
  // beside --panels, which decides what is drawn. One rule for both commands.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  skelarap::test::TempDir tmp;
  const std::string mesh = quote(files.mesh), bend = " -c " + quote(files.constraints), skeleton = " -s " + quote(files.skeleton);
  const std::vector<std::pair<std::string, std::vector<std::string>>> cases = {
      {bend + " --coupling one-way --skeleton-weight 3",
       {"--coupling is not used: only -m skeleton-arap has a skeleton", "--skeleton-weight is not used: only -m skeleton-arap"}},
      {" --volume global -n 5", {"--volume is not used: there are no constraints (-c): nothing is deformed", "--iterations is not used"}},
      {bend + " -m lse --steps 3", {"--steps 3 with -m lse: the method is linear"}},
      {skeleton + " --panels rest --skeleton-edges", {"--skeleton-edges is not used: --panels says what is drawn",
                                                      "-s " + files.skeleton.string() + " is not used"}},
      {bend + " -m lse --panels rest,arap", {"--method is not used: --panels names the methods"}},
      {bend + skeleton + " --panels lse,arap",
       {"-s " + files.skeleton.string() + " is not used: only the skeleton-arap and skeleton-edges panels use a skeleton"}}};
  for (const auto& [args, warnings] : cases) {
    SCOPED_TRACE(args);
    const CliRun r = cli("render " + mesh + args + " --size 80x60 -o " + quote(tmp / "q.png"));
    EXPECT_RENDERED(r);
    for (const std::string& w : warnings) EXPECT_THAT(r.output, ::testing::HasSubstr("warning: " + w));
  }
  // Those the drawing uses get none.
  for (const std::string& args : {bend + skeleton + " -m skeleton-arap --coupling one-way --skeleton-weight 3 --steps 2 -n 2",
                                  skeleton + " --skeleton-edges --rays 8", bend + skeleton + " --panels lse,skeleton-edges --rays 8 -n 2"}) {
    SCOPED_TRACE(args);
    const CliRun r = cli("render " + mesh + args + " --size 80x60 -o " + quote(tmp / "q.png"));
    EXPECT_RENDERED(r);
    EXPECT_THAT(r.output, ::testing::Not(::testing::HasSubstr("is not used")));
  }
}

namespace {
// The columns [x0, x0 + width) of an image.
Png columns(const Png& p, int x0, int width) {
  Png out;
  out.width = width, out.height = p.height;
  for (int y = 0; y < p.height; ++y)
    out.rgb.insert(out.rgb.end(), p.rgb.begin() + 3 * (size_t(y) * p.width + x0), p.rgb.begin() + 3 * (size_t(y) * p.width + x0 + width));
  return out;
}
}  // namespace

TEST(Render, AStripsVolumeConstraintGoesToThePanelsThatTakeIt) {
  // --panels lse,arap --volume global failed ("the volume constraint applies to arap and
  // skeleton-arap, not to lse", no panel named), so no strip could compare LSE with ARAP
  // holding the volume. The panels whose method takes it get it, the others are drawn
  // without it with a note; only a strip where no panel takes it is refused.
  REQUIRE_VIEWER_CLI();
  REQUIRE_CAPSULE(files);
  REQUIRE_PNG_READER();
  skelarap::test::TempDir tmp;
  const std::string common = "render " + quote(files.mesh) + " -c " + quote(files.constraints) + " -n 10 --size 120x160 --frame rest";
  const CliRun strip = cli(common + " --panels lse,arap --volume global -o " + quote(tmp / "strip.png"));
  EXPECT_RENDERED(strip);
  EXPECT_THAT(strip.output, ::testing::HasSubstr("note: lse panel: drawn without --volume global, which applies to arap and skeleton-arap"));
  EXPECT_THAT(strip.output, ::testing::Not(::testing::HasSubstr("arap panel: drawn")));
  EXPECT_RENDERED(cli(common + " -m lse -o " + quote(tmp / "lse.png")));
  EXPECT_RENDERED(cli(common + " -m arap --volume global -o " + quote(tmp / "volume.png")));
  EXPECT_RENDERED(cli(common + " -m arap -o " + quote(tmp / "arap.png")));
  const Png s = read_png(tmp / "strip.png"), lse = read_png(tmp / "lse.png"), volume = read_png(tmp / "volume.png"),
            arap = read_png(tmp / "arap.png");
  ASSERT_TRUE(s.ok() && lse.ok() && volume.ok() && arap.ok());
  ASSERT_EQ(s.width, 240);
  EXPECT_EQ(columns(s, 0, 120).rgb, lse.rgb);
  EXPECT_EQ(columns(s, 120, 120).rgb, volume.rgb);
  EXPECT_NE(volume.rgb, arap.rgb);  // (the constraint shows)
  // per-bone: skeleton-arap alone; and a strip with no panel that takes it is refused, naming them.
  const CliRun none = cli(common + " --panels rest,lse --volume global -o " + quote(tmp / "none.png"));
  EXPECT_EQ(none.status, 1) << none.output;
  EXPECT_THAT(none.output, ::testing::HasSubstr("error: --volume global applies to the arap and skeleton-arap panels, and "
                                                "--panels rest,lse has none"));
  const CliRun per_bone = cli(common + " --panels lse,arap --volume per-bone -o " + quote(tmp / "none.png"));
  EXPECT_EQ(per_bone.status, 1) << per_bone.output;
  EXPECT_THAT(per_bone.output, ::testing::HasSubstr("error: --volume per-bone applies to the skeleton-arap panels, and "
                                                    "--panels lse,arap has none"));
  EXPECT_FALSE(fs::exists(tmp / "none.png"));
}
