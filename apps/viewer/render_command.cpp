#include "render_command.h"

#include "offscreen.h"
#include "output_paths.h"
#include "renderer.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/skeleton_extraction.h>

#include <algorithm>
#include <map>
#include <sstream>

namespace skelarap::viewer {

namespace {

/// One picture: surface positions, overlay lines/points, and whether the mesh is a veil.
struct Panel {
  Eigen::MatrixX3d U;
  Overlay overlay;
  bool translucent = false;
  std::string name;                   ///< its entry of --panels
  std::vector<std::string> warnings;  ///< its deformation's
};

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> items;
  std::stringstream in(s);
  for (std::string item; std::getline(in, item, ',');)
    if (!item.empty()) items.push_back(item);
  return items;
}

/// The inputs, read once and shared by the panels.
struct Inputs {
  MeshFile file;
  std::optional<ResolvedConstraints> constraints;
  std::optional<Skeleton> skeleton;
};

/// One picture of the image: an entry of --panels, or the single panel.
struct PanelSpec {
  std::string name;  ///< its entry of --panels ("" for the single panel)
  bool deformed = false;
  bool skeleton_edges = false;
  Method method = Method::Arap;  ///< of a deformed panel
};

/// The panels and the deformations they show, from the request alone.
struct Layout {
  std::vector<PanelSpec> panels;
  RenderPlan plan;
};

/// The methods that take `volume`, for messages ("arap and skeleton-arap").
std::string methods_taking(VolumeConstraint volume) {
  std::string names;
  for (const Method m : {Method::Lse, Method::Arap, Method::SkeletonArap})
    if (takes_volume_constraint(m, volume)) names += (names.empty() ? "" : " and ") + to_string(m);
  return names;
}

Layout layout(const RenderRequest& r) {
  Layout out;
  const bool deformed = !r.constraints.empty();
  const Method method = parse_method(r.method);  // (checked with --panels too)
  if (r.panels.empty()) {
    out.panels.push_back({"", deformed, r.skeleton_edges, method});
  } else {
    for (const std::string& kind : split_list(r.panels)) {
      if (kind == "rest") {
        out.panels.push_back({kind, false, false, method});
      } else if (kind == "skeleton-edges") {
        out.panels.push_back({kind, deformed, true, Method::SkeletonArap});
      } else {
        if (kind != "lse" && kind != "arap" && kind != "skeleton-arap")
          throw InvalidInput("--panels: unknown panel '" + kind + "' (expected rest, skeleton-edges, lse, arap or skeleton-arap)");
        if (!deformed) throw InvalidInput("panel '" + kind + "' needs constraints: -c CONSTRAINTS.json");
        out.panels.push_back({kind, true, false, parse_method(kind)});
      }
    }
    if (out.panels.empty()) throw InvalidInput("--panels lists no panel");
  }
  DeformOptions base;
  base.coupling = parse_coupling(r.coupling);
  base.skeleton_weight = r.skeleton_weight;
  base.volume = parse_volume_constraint(r.volume);
  std::vector<std::string> shown_by;  // the first panel that shows each deformation
  for (const PanelSpec& p : out.panels) {
    out.plan.skeleton_drawn = out.plan.skeleton_drawn || p.skeleton_edges;
    const auto same = [&](const DeformOptions& o) { return o.method == p.method; };
    if (!p.deformed || std::any_of(out.plan.deformations.begin(), out.plan.deformations.end(), same)) continue;
    out.plan.deformations.push_back(base);
    out.plan.deformations.back().method = p.method;
    shown_by.push_back(p.name);
  }
  // A strip compares methods: the volume constraint goes to the panels whose method takes
  // it, and the others are drawn as they are (a single panel is the core's to refuse).
  auto& runs = out.plan.deformations;
  const auto takes = [&](const DeformOptions& o) { return takes_volume_constraint(o.method, o.volume); };
  if (!r.panels.empty() && !runs.empty() && base.volume != VolumeConstraint::Off) {
    const std::string takers = methods_taking(base.volume);
    if (std::none_of(runs.begin(), runs.end(), takes))
      throw InvalidInput("--volume " + r.volume + " applies to the " + takers + " panels, and --panels " + r.panels +
                         " has none");
    for (size_t k = 0; k < runs.size(); ++k)
      if (!takes(runs[k])) {
        runs[k].volume = VolumeConstraint::Off;
        out.plan.notes.push_back(shown_by[k] + " panel: drawn without --volume " + r.volume + ", which applies to " + takers);
      }
  }
  return out;
}

/// Each method's deformation, run once however many panels show it (a strip's
/// skeleton-arap and skeleton-edges panels are one deformation: at 250k vertices the
/// second solve took as long as the first).
using Deformations = std::map<Method, DeformResult>;

Panel make_panel(const Inputs& in, const RenderRequest& r, const PanelSpec& spec, const RenderPlan& plan, Deformations& done) {
  const Mesh& mesh = in.file.mesh;
  const Method method = spec.method;
  Panel panel;
  panel.U = mesh.V;
  panel.translucent = spec.skeleton_edges;
  panel.name = spec.name;
  if (spec.skeleton_edges && !in.skeleton) throw InvalidInput("skeleton edges need a skeleton: -s SKELETON.json");
  if (!spec.deformed) {
    if (spec.skeleton_edges) {
      const SkeletonEdges edges = correlate_skeleton(mesh, *in.skeleton, r.skeleton_options);
      panel.overlay.add_skeleton(edges, panel.U, edges.points);
    }
    return panel;
  }
  if (method == Method::SkeletonArap && !in.skeleton)
    throw InvalidInput("the skeleton-arap method needs a skeleton: -s SKELETON.json");
  if (spec.skeleton_edges && method != Method::SkeletonArap)
    throw InvalidInput("--skeleton-edges of a deformed mesh needs -m skeleton-arap (only it moves the skeleton points)");
  const DeformOptions& options =
      *std::find_if(plan.deformations.begin(), plan.deformations.end(), [&](const DeformOptions& o) { return o.method == method; });
  SolveOptions solve;
  solve.iterations = r.iterations;
  auto found = done.find(method);
  const bool solved_here = found == done.end();
  if (solved_here)
    found = done.emplace(method, deform(mesh, *in.constraints, options, solve,
                                        method == Method::SkeletonArap ? &*in.skeleton : nullptr, r.skeleton_options,
                                        DeformSteps{r.steps, {}}))
                .first;
  const DeformResult& result = found->second;
  panel.U = result.U;
  // A deformation's warnings once, named by the first panel that shows it (a strip's
  // skeleton-edges panel shows the skeleton-arap panel's deformation).
  if (solved_here) panel.warnings = result.all_warnings();
  if (spec.skeleton_edges) panel.overlay.add_skeleton(result.skeleton, panel.U, result.skeleton_positions);
  return panel;
}

}  // namespace

RenderPlan plan_render(const RenderRequest& request) { return layout(request).plan; }

RenderSummary run_render(const RenderRequest& r) {
  int width = 0, height = 0;
  parse_size(r.size, width, height);
  Camera camera;
  camera.up = parse_axis(r.up);
  camera.set_view(r.view);
  if (r.frame != "rest" && r.frame != "deformed" && r.frame != "union")
    throw InvalidInput("unknown --frame '" + r.frame + "' (choose rest, deformed or union)");
  if (r.output.empty()) throw InvalidInput("no output image: -o OUT.png");
  check_png_name(r.output);
  std::vector<RunFile> inputs = mesh_input_files(r.mesh);  // a .gltf's texture is as likely a .png as the image
  inputs.push_back({r.constraints, "constraints file"});
  inputs.push_back({skeleton_spec_file(r.skeleton), "skeleton file"});
  check_run_files(inputs, {{r.output, "image"}});  // and its folder, before any work
  if (r.iterations < 0) throw InvalidInput("--iterations must be >= 0, got " + std::to_string(r.iterations));
  const Layout laid_out = layout(r);
  // --size is each panel's: a strip of 5 at 8192x16 was 40,960 pixels wide (and 8192x8192
  // would have taken 1.3 GB).
  constexpr int kMaxStripWidth = 16384;
  if (const long strip = static_cast<long>(width) * static_cast<long>(laid_out.panels.size()); strip > kMaxStripWidth)
    throw InvalidInput("--size " + r.size + " is each panel's: " + std::to_string(laid_out.panels.size()) +
                       " panels make a strip " + std::to_string(strip) + " pixels wide, more than " +
                       std::to_string(kMaxStripWidth) + "; give a width of at most " +
                       std::to_string(kMaxStripWidth / static_cast<long>(laid_out.panels.size())));

  // Everything the core computes comes first: a bad input fails before any GL work.
  Inputs in;
  in.file = read_mesh(r.mesh);
  if (!r.skeleton.empty()) in.skeleton = load_or_extract_skeleton(r.skeleton, in.file);
  if (!r.constraints.empty())
    in.constraints = resolve_constraints(read_constraints(r.constraints), in.file, r.constraints);
  const bool deformed = in.constraints.has_value();

  std::vector<Panel> panels;
  Deformations done;
  for (const PanelSpec& spec : laid_out.panels) panels.push_back(make_panel(in, r, spec, laid_out.plan, done));

  // One camera for every panel, so that a strip compares like with like.
  Eigen::Vector3f lo, hi, plo, phi;
  bounds(in.file.mesh.V, lo, hi);
  const bool include_rest = r.frame != "deformed" || !deformed;
  bool first = !include_rest;
  for (const Panel& p : panels) {
    if (r.frame == "rest") break;
    bounds(p.U, plo, phi);
    lo = first ? plo : Eigen::Vector3f(lo.cwiseMin(plo)), hi = first ? phi : Eigen::Vector3f(hi.cwiseMax(phi));
    first = false;
  }
  camera.frame(lo, hi, float(width) / float(height));

  OffscreenContext context;
  Framebuffer framebuffer(width, height);
  Renderer renderer;
  renderer.set_triangles(in.file.mesh.F);
  std::vector<Image> images;
  for (const Panel& p : panels) {
    renderer.set_positions(p.U);
    p.overlay.upload(renderer);
    DrawStyle style;
    style.flat = r.flat;
    style.wireframe = r.wireframe;
    if (p.translucent) style.mesh_alpha = 0.3f, style.point_size = 4;
    framebuffer.bind();
    renderer.draw(camera, width, height, style);
    images.push_back(framebuffer.read());
  }
  const std::uint8_t background[3] = {255, 255, 255};
  const Image image = images.size() == 1 ? images.front() : hstack(images, background);
  write_png(r.output, image);
  RenderSummary summary{image.width, image.height, image.covered_fraction(background), context.description(), {},
                        static_cast<int>(done.size())};
  for (size_t k = 0; k < panels.size(); ++k)
    for (const std::string& w : panels[k].warnings) {
      const std::string named = r.panels.empty() ? w : panels[k].name + " panel: " + w;
      if (std::find(summary.warnings.begin(), summary.warnings.end(), named) == summary.warnings.end())
        summary.warnings.push_back(named);
    }
  return summary;
}

}  // namespace skelarap::viewer
