// The three methods on one engine: LSE, ARAP and skeleton-ARAP bend the built-in capsule
// along its built-in skeleton (a quarter circle: base held, top moved by (5, 0, -3) as in
// the benchmark protocol and turned with the bend, so that no edge folds at the handle),
// each through the one-shot deform(), and print the report's figures.
// Exits 1 unless every handle is on its target and skeleton-ARAP keeps more volume
// than ARAP, the skeleton method's point.
#include <skelarap/deform.h>
#include <skelarap/shapes.h>

#include <cstdio>
#include <exception>

int main() try {
  const skelarap::Mesh capsule = skelarap::make_capsule();           // radius 1, z from -1 to 9
  const skelarap::Skeleton skeleton = skelarap::capsule_skeleton();  // its axis, (0,0,0)-(0,0,8)
  const auto bend = skelarap::resolve_constraints(skelarap::parse_constraints(R"({ "groups": [
      { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
      { "name": "top", "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } },
          "rotate": { "axis": [0, 1, 0], "degrees": 90, "center": [0, 0, 8] }, "translate": [5, 0, -3] } ] })"),
                                                  capsule.V);
  double volume_error[3] = {0, 0, 0};
  bool on_targets = true;
  const skelarap::Method methods[] = {skelarap::Method::Lse, skelarap::Method::Arap, skelarap::Method::SkeletonArap};
  for (int m = 0; m < 3; ++m) {
    skelarap::DeformOptions options;  // the defaults: cotangent weights, hard constraints
    options.method = methods[m];
    skelarap::SolveOptions solve;     // 10 iterations (LSE has none)
    const bool with_skeleton = methods[m] == skelarap::Method::SkeletonArap;
    const skelarap::DeformResult r = skelarap::deform(capsule, bend, options, solve, with_skeleton ? &skeleton : nullptr);
    volume_error[m] = r.errors.volume_error;
    on_targets = on_targets && r.errors.handle_error < 1e-9;
    std::printf("%-14s volume error %6.2f%%  edge error %6.2f%%  handle error %.1e  set-up %.1f ms, solve %.1f ms",
                skelarap::to_string(methods[m]).c_str(), 100 * r.errors.volume_error, 100 * r.errors.edge_error,
                r.errors.handle_error, 1e3 * r.setup_seconds, 1e3 * r.solve.seconds);
    if (with_skeleton) std::printf("  (%d skeleton points)", static_cast<int>(r.skeleton_positions.rows()));
    std::printf("\n");
    for (const std::string& w : r.all_warnings()) std::printf("  warning: %s\n", w.c_str());
  }
  return on_targets && volume_error[2] < volume_error[1] ? 0 : 1;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
