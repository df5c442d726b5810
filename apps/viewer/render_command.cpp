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

/// Each method's deformation, run once however many panels show it (a strip's
/// skeleton-arap and skeleton-edges panels are one deformation: at 250k vertices the
/// second solve took as long as the first).
using Deformations = std::map<Method, DeformResult>;

Panel make_panel(const Inputs& in, const RenderRequest& r, Method method, bool deformed, bool skeleton_edges,
                 Deformations& done) {
  const Mesh& mesh = in.file.mesh;
  Panel panel;
  panel.U = mesh.V;
  panel.translucent = skeleton_edges;
  if (skeleton_edges && !in.skeleton) throw InvalidInput("skeleton edges need a skeleton: -s SKELETON.json");
  if (!deformed) {
    if (skeleton_edges) {
      const SkeletonEdges edges = correlate_skeleton(mesh, *in.skeleton, r.skeleton_options);
      panel.overlay.add_skeleton(edges, panel.U, edges.points);
    }
    return panel;
  }
  if (method == Method::SkeletonArap && !in.skeleton)
    throw InvalidInput("the skeleton-arap method needs a skeleton: -s SKELETON.json");
  if (skeleton_edges && method != Method::SkeletonArap)
    throw InvalidInput("--skeleton-edges of a deformed mesh needs -m skeleton-arap (only it moves the skeleton points)");
  DeformOptions options;
  options.method = method;
  options.coupling = parse_coupling(r.coupling);
  options.skeleton_weight = r.skeleton_weight;
  options.volume = parse_volume_constraint(r.volume);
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
  if (skeleton_edges) panel.overlay.add_skeleton(result.skeleton, panel.U, result.skeleton_positions);
  return panel;
}

}  // namespace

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
  const Method method = parse_method(r.method);

  // Everything the core computes comes first: a bad input fails before any GL work.
  Inputs in;
  in.file = read_mesh(r.mesh);
  if (!r.skeleton.empty()) in.skeleton = load_or_extract_skeleton(r.skeleton, in.file);
  if (!r.constraints.empty())
    in.constraints = resolve_constraints(read_constraints(r.constraints), in.file, r.constraints);
  const bool deformed = in.constraints.has_value();

  std::vector<Panel> panels;
  Deformations done;
  if (r.panels.empty()) {
    panels.push_back(make_panel(in, r, method, deformed, r.skeleton_edges, done));
  } else {
    for (const std::string& kind : split_list(r.panels)) {
      if (kind == "rest") {
        panels.push_back(make_panel(in, r, method, false, false, done));
      } else if (kind == "skeleton-edges") {
        panels.push_back(make_panel(in, r, Method::SkeletonArap, deformed, true, done));
      } else {
        if (kind != "lse" && kind != "arap" && kind != "skeleton-arap")
          throw InvalidInput("--panels: unknown panel '" + kind + "' (expected rest, skeleton-edges, lse, arap or skeleton-arap)");
        if (!deformed) throw InvalidInput("panel '" + kind + "' needs constraints: -c CONSTRAINTS.json");
        panels.push_back(make_panel(in, r, parse_method(kind), true, false, done));
      }
      panels.back().name = kind;
    }
    if (panels.empty()) throw InvalidInput("--panels lists no panel");
  }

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
