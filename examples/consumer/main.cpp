// Bends a procedural capsule with ARAP and prints the volume change: the smallest
// program that uses the library.
#include <skelarap/deform.h>
#include <skelarap/shapes.h>

#include <cstdio>

int main() {
  const skelarap::Mesh capsule = skelarap::make_capsule();
  const auto constraints = skelarap::resolve_constraints(skelarap::parse_constraints(R"({ "groups": [
      { "name": "base", "select": { "box": { "min": [-2, -2, -2], "max": [2, 2, 0] } } },
      { "name": "top", "select": { "box": { "min": [-2, -2, 8], "max": [2, 2, 10] } }, "translate": [5, 0, -3] } ] })"),
                                                         capsule.V);
  const skelarap::DeformResult r = skelarap::deform(capsule, constraints, skelarap::DeformOptions{});
  std::printf("arap: %d iterations, volume error %.4f, handle error %.2g\n", r.solve.iterations, r.errors.volume_error,
              r.errors.handle_error);
  return r.errors.handle_error < 1e-9 ? 0 : 1;
}
