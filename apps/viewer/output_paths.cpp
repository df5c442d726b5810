#include "output_paths.h"

#include <skelarap/errors.h>
#include <skelarap/io.h>

namespace skelarap::viewer {

void check_png_name(const std::filesystem::path& image) {
  if (lowercase_extension(image) != ".png")
    throw InvalidInput("image " + image.string() + ": it is written as PNG, so its name must end in .png");
}

void check_not_an_input(const std::filesystem::path& output, const std::string& what, const std::vector<NamedInput>& inputs) {
  for (const NamedInput& input : inputs)
    if (!input.path.empty() && same_file(output, input.path))
      throw InvalidInput(what + " " + output.string() + " is the " + input.what + ": give another file name");
}

std::vector<NamedInput> mesh_inputs(const std::string& mesh) {
  if (mesh.empty()) return {};
  std::vector<NamedInput> inputs = {{mesh, "input mesh"}};
  for (const std::filesystem::path& read : files_read_by_read_mesh(mesh))
    inputs.push_back({read.string(), "file that the input mesh " + mesh + " reads"});
  return inputs;
}

std::string skeleton_file(const std::string& spec) { return spec == "auto" || spec == "rig" ? "" : spec; }

}  // namespace skelarap::viewer
