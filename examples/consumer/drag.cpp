// The README's Library example as a program: set up once (weights, ordering,
// factorization), solve, then a few warm-started iterations per frame as an editor does
// while a handle is dragged, and write the result.
//
//   drag MESH CONSTRAINTS.json OUT_MESH
//   drag OUT_MESH          (the built-in capsule, bent by a quarter circle)
//
// Exits 1 (with the library's message) on bad input, or unless the handles end on
// their targets.
#include <skelarap/deform.h>
#include <skelarap/io.h>
#include <skelarap/shapes.h>

#include <cstdio>
#include <exception>
#include <string>

int main(int argc, char** argv) try {
  if (argc != 2 && argc != 4) {
    std::fprintf(stderr, "usage: %s MESH CONSTRAINTS.json OUT_MESH | %s OUT_MESH\n", argv[0], argv[0]);
    return 1;
  }
  skelarap::MeshFile file;
  skelarap::ConstraintSet set;
  if (argc == 4) {
    file = skelarap::read_mesh(argv[1]);
    set = skelarap::read_constraints(argv[2]);
  } else {
    file.mesh = skelarap::make_capsule();
    set = skelarap::parse_constraints(R"({ "groups": [
        { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
        { "name": "top", "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } },
          "rotate": { "axis": [0, 1, 0], "degrees": 90, "center": [0, 0, 8] }, "translate": [5, 0, -3] } ] })");
  }
  const std::string out = argv[argc - 1];
  skelarap::check_mesh_output_name(out);  // a format that cannot be written fails before the work
  const skelarap::ResolvedConstraints constraints = skelarap::resolve_constraints(set, file.mesh.V);

  skelarap::DeformOptions options;                  // ARAP, cotangent, hard constraints
  skelarap::Deformer deformer(file.mesh, options);  // weights, adjacency
  deformer.set_constraints(constraints.vertices);   // ordering + factorization
  Eigen::MatrixX3d U;
  skelarap::SolveReport first = deformer.solve(constraints.targets, U);  // Laplace start + 10 iterations
  std::printf("one solve: %d iterations, %.3f ms each\n", first.iterations, 1e3 * first.seconds_per_iteration);

  // The drag: the handles from rest to their targets in 20 frames of 3 warm-started iterations.
  skelarap::SolveOptions frame;
  frame.iterations = 3;
  frame.warm_start = true;
  U = file.mesh.V;
  double frame_seconds = 0;
  for (int k = 1; k <= 20; ++k)
    frame_seconds += deformer.solve(skelarap::targets_part_way(constraints, file.mesh.V, k / 20.0), U, frame).seconds;
  // The handle stopped: a few more frames settle the shape.
  for (int k = 0; k < 5; ++k) frame_seconds += deformer.solve(constraints.targets, U, frame).seconds;

  const skelarap::DeformationErrors e = skelarap::measure_deformation(file.mesh, U, constraints.vertices, constraints.targets);
  std::printf("25 frames: %.3f ms each; volume error %.2f%%, edge error %.2f%%, handle error %.1e\n",
              1e3 * frame_seconds / 25, 100 * e.volume_error, 100 * e.edge_error, e.handle_error);
  skelarap::write_mesh(out, file, U);
  std::printf("wrote %s\n", out.c_str());
  return e.handle_error < 1e-9 ? 0 : 1;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
