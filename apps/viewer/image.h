#pragma once
/// \file image.h
/// RGBA8 images: PNG output (atomic) and the pixel statistics the tests check.

#include <cstdint>
#include <filesystem>
#include <vector>

namespace skelarap::viewer {

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;  ///< width*height*4, top row first

  /// Share of pixels that differ from `background` by more than a few levels.
  double covered_fraction(const std::uint8_t background[3]) const;
};

/// Writes a PNG atomically (write_text_file_atomically: a temporary file in the same
/// folder, then a rename), so a failure never leaves a partial image. Throws IoError.
void write_png(const std::filesystem::path& path, const Image& image);

/// Places images side by side (same height, padded with `background`).
Image hstack(const std::vector<Image>& images, const std::uint8_t background[3]);

}  // namespace skelarap::viewer
