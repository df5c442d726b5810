#include "render_command.h"

#include "offscreen.h"
#include "renderer.h"

#include <skelarap/deform.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>

#include <filesystem>

namespace fs = std::filesystem;

namespace skelarap::viewer {

RenderSummary run_render(const RenderRequest& r) {
  int width = 0, height = 0;
  parse_size(r.size, width, height);
  Camera camera;
  camera.up = parse_axis(r.up);
  camera.set_view(r.view);
  if (r.frame != "rest" && r.frame != "deformed" && r.frame != "union")
    throw InvalidInput("unknown --frame '" + r.frame + "' (choose rest, deformed or union)");
  if (r.output.empty()) throw InvalidInput("no output image: -o OUT.png");
  const fs::path out_dir = fs::absolute(fs::path(r.output)).parent_path();
  if (!fs::is_directory(out_dir)) throw IoError("image " + r.output + ": the folder " + out_dir.string() + " does not exist");

  // Everything the core computes comes first: a bad input fails before any GL work.
  const MeshFile file = read_mesh(r.mesh);
  const Mesh& mesh = file.mesh;
  Eigen::MatrixX3d U = mesh.V;
  Overlay overlay;
  const Method method = parse_method(r.method);
  if (method == Method::SkeletonArap && r.skeleton.empty() && !r.constraints.empty())
    throw InvalidInput("the skeleton-arap method needs a skeleton: -s SKELETON.json");
  if (r.skeleton_edges && r.skeleton.empty()) throw InvalidInput("--skeleton-edges needs a skeleton: -s SKELETON.json");
  Skeleton skeleton;
  if (!r.skeleton.empty()) skeleton = read_skeleton(r.skeleton);
  if (!r.constraints.empty()) {
    const ResolvedConstraints constraints = resolve_constraints(read_constraints(r.constraints), mesh.V, r.constraints);
    DeformOptions options;
    options.method = method;
    options.coupling = parse_coupling(r.coupling);
    options.skeleton_weight = r.skeleton_weight;
    options.volume = parse_volume_constraint(r.volume);
    SolveOptions solve;
    solve.iterations = r.iterations;
    const DeformResult result =
        deform(mesh, constraints, options, solve, method == Method::SkeletonArap ? &skeleton : nullptr);
    U = result.U;
    if (r.skeleton_edges) {
      if (method != Method::SkeletonArap)
        throw InvalidInput("--skeleton-edges of a deformed mesh needs -m skeleton-arap (only it moves the skeleton points)");
      overlay.add_skeleton(result.skeleton, U, result.skeleton_positions);
    }
  } else if (r.skeleton_edges) {
    const SkeletonEdges edges = correlate_skeleton(mesh, skeleton);
    overlay.add_skeleton(edges, U, edges.points);
  }

  Eigen::Vector3f lo, hi, lo2, hi2;
  bounds(r.frame == "rest" ? mesh.V : U, lo, hi);
  if (r.frame == "union") {
    bounds(mesh.V, lo2, hi2);
    lo = lo.cwiseMin(lo2), hi = hi.cwiseMax(hi2);
  }
  camera.frame(lo, hi, float(width) / float(height));

  OffscreenContext context;
  Framebuffer framebuffer(width, height);
  Renderer renderer;
  renderer.set_triangles(mesh.F);
  renderer.set_positions(U);
  overlay.upload(renderer);
  DrawStyle style;
  style.flat = r.flat;
  style.wireframe = r.wireframe;
  if (r.skeleton_edges) style.mesh_alpha = 0.3f, style.point_size = 4;
  framebuffer.bind();
  renderer.draw(camera, width, height, style);
  const Image image = framebuffer.read();
  write_png(r.output, image);

  const std::uint8_t bg[3] = {255, 255, 255};
  return {width, height, image.covered_fraction(bg), context.description()};
}

}  // namespace skelarap::viewer
