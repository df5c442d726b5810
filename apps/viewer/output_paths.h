#pragma once
/// \file output_paths.h
/// Checks on the files `render` and `view` write, made before writing: an image's name
/// ends in .png, and no output replaces one of the inputs it was made from.

#include <filesystem>
#include <string>
#include <vector>

namespace skelarap::viewer {

/// A file a command read, by what its errors call it ("input mesh"); an empty path is none.
struct NamedInput {
  std::string path;
  std::string what;
};

/// Refuses (InvalidInput) an image name that does not end in .png: the image is PNG
/// whatever its name (`render -o cap.off` replaced the input mesh with one).
void check_png_name(const std::filesystem::path& image);

/// Refuses (InvalidInput) an output that is one of `inputs` (by same_file): "<what>
/// <output> is the input mesh: give another file name".
void check_not_an_input(const std::filesystem::path& output, const std::string& what, const std::vector<NamedInput>& inputs);

/// The input mesh and the files reading it reads (a .gltf's buffers and images), as
/// inputs no output may replace.
std::vector<NamedInput> mesh_inputs(const std::string& mesh);

/// The file a skeleton argument names: none for `auto` and `rig`, which are not files.
std::string skeleton_file(const std::string& spec);

}  // namespace skelarap::viewer
