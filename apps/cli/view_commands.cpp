// The `view` and `render` subcommands (apps/viewer), registered on the CLI by main.

#include "view_commands.h"

#include "cli_options.h"

#include "render_command.h"
#include "viewer_app.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>
#include <memory>

namespace {

// Runs a subcommand body from its CLI11 callback (inside app.parse). Errors become
// `error: ...` and exit status 1, like the other subcommands, whatever main catches
// around parse.
template <class F>
void run_reporting_errors(F&& body) {
  try {
    body();
  } catch (const CLI::Error&) {
    throw;
  } catch (const skelarap::viewer::Interrupted& e) {
    std::cerr << "error: " << e.what() << "\n";
    throw CLI::RuntimeError(128 + e.signal());  // as a shell reports a command its signal ended: 130 for SIGINT
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    throw CLI::RuntimeError(1);
  }
}

// --spacing, --spacing-factor and --rays shape the skeleton correlation: without -s
// there is none, and they would be silently ignored.
void warn_unused_correlation_flags(const CLI::App* command, const std::string& skeleton) {
  using skelarap::cli::SkeletonCorrelationFlags;
  if (skeleton.empty()) skelarap::cli::warn_unused(SkeletonCorrelationFlags::given(command), "there is no skeleton (-s)");
}

}  // namespace

void add_view_commands(CLI::App& app) {
  using skelarap::viewer::RenderRequest;
  using skelarap::viewer::ViewRequest;
  // Shared with the callbacks, which run after add_view_commands has returned.
  auto render = std::make_shared<RenderRequest>();
  auto view = std::make_shared<ViewRequest>();
  auto render_correlation = std::make_shared<skelarap::cli::SkeletonCorrelationFlags>();
  auto view_correlation = std::make_shared<skelarap::cli::SkeletonCorrelationFlags>();
  auto render_threads = std::make_shared<skelarap::cli::ThreadsFlag>();
  auto view_threads = std::make_shared<skelarap::cli::ThreadsFlag>();

  CLI::App* r = app.add_subcommand("render", "render a mesh (rest, or deformed with -c) to a PNG, offscreen");
  using skelarap::cli::non_empty_path;
  r->add_option("mesh", render->mesh, "input mesh (OBJ, OFF, PLY, STL; glTF, FBX, COLLADA, ... with assimp)")->required()->check(non_empty_path());
  r->add_option("-c,--constraints", render->constraints, "constraints JSON: render the deformed mesh")->check(non_empty_path());
  r->add_option("-s,--skeleton", render->skeleton, "skeleton JSON (skeleton-arap, --skeleton-edges), auto: extract one, or rig: the rigged scene's bones")
      ->check(non_empty_path());
  r->add_option("-m,--method", render->method, "lse | arap | skeleton-arap")->capture_default_str();
  r->add_option("-n,--iterations", render->iterations, "local-global iterations")
      ->capture_default_str()
      ->check(skelarap::cli::non_negative_integer());
  r->add_option("--steps", render->steps, "reach the targets in N steps of the motions, as deform --steps does")
      ->capture_default_str()
      ->check(skelarap::cli::number_in(1, 100000, false, true, "an integer from 1 to 100000"));
  r->add_option("--coupling", render->coupling, "skeleton coupling: two-way | one-way")->capture_default_str();
  r->add_option("--skeleton-weight", render->skeleton_weight, "lambda, the factor on skeleton edge weights")
      ->capture_default_str()
      ->check(skelarap::cli::weight_factor());
  r->add_option("--volume", render->volume, "volume constraint: off | global | per-bone (per-bone: -m skeleton-arap; closed meshes)")->capture_default_str();
  render_correlation->add_to(r);
  render_threads->add_to(r);
  r->add_option("-o,--output", render->output, "output PNG")->required()->check(non_empty_path());
  r->add_option("--size", render->size, "image size WxH (with --panels: each panel's; the strip at most 16384 wide)")->capture_default_str();
  r->add_option("--view", render->view, "front | back | left | right | side | top | bottom | iso")->capture_default_str();
  r->add_option("--up", render->up, "world up axis: x | y | z")->capture_default_str();
  r->add_option("--frame", render->frame, "box the camera frames: rest | deformed | union")->capture_default_str();
  r->add_flag("--skeleton-edges", render->skeleton_edges, "draw the skeleton edges through a translucent mesh");
  r->add_flag("--flat", render->flat, "flat shading");
  r->add_flag("--wireframe", render->wireframe, "overlay the triangle edges");
  r->add_option("--panels", render->panels,
                "figure strip, one camera: comma-separated rest,lse,arap,skeleton-arap,skeleton-edges")
      ->check(CLI::Validator(
          [](std::string& text) {  // ("" was taken for no --panels)
            return text.empty() ? std::string("must list panels (rest, lse, arap, skeleton-arap, skeleton-edges)") : std::string();
          },
          ""));
  r->callback([render, render_correlation, render_threads, r] {
    run_reporting_errors([&] {
      const auto thread_limit = render_threads->limit();
      render->skeleton_options = render_correlation->options();
      // The options its deformations leave unused are warned about as deform warns, before the work.
      const skelarap::viewer::RenderPlan plan = skelarap::viewer::plan_render(*render);
      skelarap::cli::warn_unused_options(r, {plan.deformations, render->steps, render->skeleton, plan.skeleton_drawn,
                                              render->iterations});
      if (!render->panels.empty()) {  // (render's own: the panels replace -m and --skeleton-edges)
        skelarap::cli::warn_unused(skelarap::cli::given_flags(r, {"--skeleton-edges"}),
                                   "--panels says what is drawn (a skeleton-edges panel draws them)");
        if (!plan.deformations.empty())
          skelarap::cli::warn_unused(skelarap::cli::given_flags(r, {"--method"}), "--panels names the methods");
      }
      for (const std::string& note : plan.notes) std::fprintf(stderr, "note: %s\n", note.c_str());
      const auto s = skelarap::viewer::run_render(*render);
      for (const std::string& w : s.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
      std::printf("wrote %s (%dx%d, %.1f%% covered; %d deformation%s; %s)\n", render->output.c_str(), s.width, s.height,
                  100 * s.covered, s.deformations, s.deformations == 1 ? "" : "s", s.context.c_str());
    });
  });

  CLI::App* v = app.add_subcommand("view", "interactive viewer: select handles, drag them, watch the deformation live");
  v->add_option("mesh", view->mesh, "input mesh (OBJ, OFF, PLY, STL; glTF, FBX, COLLADA, ... with assimp)")->required()->check(non_empty_path());
  v->add_option("-c,--constraints", view->constraints, "constraints JSON to start from")->check(non_empty_path());
  v->add_option("-s,--skeleton", view->skeleton, "skeleton JSON (skeleton-arap), auto: extract one, or rig: the rigged scene's bones")
      ->check(non_empty_path());
  v->add_option("-m,--method", view->method, "lse | arap | skeleton-arap")->capture_default_str();
  view_correlation->add_to(v);
  view_threads->add_to(v);
  v->add_option("--script", view->script, "run these commands, one per line (see apps/viewer/script.h)")->check(non_empty_path());
  v->add_option("--size", view->size, "window size WxH")->capture_default_str();
  v->add_option("--view", view->view, "initial view: front | back | left | right | top | bottom | iso")->capture_default_str();
  v->add_option("--up", view->up, "world up axis: x | y | z")->capture_default_str();
  v->callback([view, view_correlation, view_threads, v] {
    run_reporting_errors([&] {
      const auto thread_limit = view_threads->limit();
      view->skeleton_options = view_correlation->options();
      warn_unused_correlation_flags(v, view->skeleton);
      skelarap::viewer::run_view(*view);
    });
  });
}
