#pragma once
/// \file output_paths.h
/// The one check on the files `render` and `view` write that is theirs alone: an image's
/// name ends in .png. The others (a folder that is missing or read-only, an output that is
/// one of the inputs it was made from, or a folder) are the library's check_run_files
/// (skelarap/io.h), which the CLI and the Python module make too.

#include <filesystem>

namespace skelarap::viewer {

/// Refuses (InvalidInput) an image name that does not end in .png: the image is PNG
/// whatever its name (`render -o cap.off` replaced the input mesh with one).
void check_png_name(const std::filesystem::path& image);

}  // namespace skelarap::viewer
