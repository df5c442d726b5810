#include "image.h"

#include <skelarap/errors.h>
#include <skelarap/io.h>

#include <algorithm>
#include <cstdlib>
#include <string>

#define STB_IMAGE_WRITE_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#endif
#include <stb/stb_image_write.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

namespace fs = std::filesystem;

namespace skelarap::viewer {

double Image::covered_fraction(const std::uint8_t background[3]) const {
  if (width <= 0 || height <= 0) return 0;
  size_t covered = 0;
  for (size_t i = 0; i + 3 < rgba.size(); i += 4) {
    int d = 0;
    for (int c = 0; c < 3; ++c) d = std::max(d, std::abs(int(rgba[i + c]) - int(background[c])));
    if (d > 3) ++covered;
  }
  return double(covered) / (double(width) * height);
}

void write_png(const fs::path& path, const Image& image) {
  // Encoded in memory, then written as every output of the project is (a uniquely
  // named temporary file beside it, renamed into place), so a failure leaves no part;
  // write_text_file_atomically names the folder that is missing or read-only.
  std::string png;
  const auto append = [](void* context, void* data, int size) {
    static_cast<std::string*>(context)->append(static_cast<const char*>(data), size_t(size));
  };
  if (!stbi_write_png_to_func(append, &png, image.width, image.height, 4, image.rgba.data(), image.width * 4))
    throw IoError("image " + path.string() + ": cannot encode a " + std::to_string(image.width) + "x" +
                  std::to_string(image.height) + " PNG");
  write_text_file_atomically(path, png);
}

Image hstack(const std::vector<Image>& images, const std::uint8_t background[3]) {
  Image out;
  for (const Image& im : images) {
    out.width += im.width;
    out.height = std::max(out.height, im.height);
  }
  out.rgba.resize(size_t(out.width) * out.height * 4);
  for (size_t i = 0; i < out.rgba.size(); i += 4) {
    out.rgba[i] = background[0], out.rgba[i + 1] = background[1], out.rgba[i + 2] = background[2], out.rgba[i + 3] = 255;
  }
  int x0 = 0;
  for (const Image& im : images) {
    for (int y = 0; y < im.height; ++y)
      std::copy_n(&im.rgba[size_t(y) * im.width * 4], size_t(im.width) * 4, &out.rgba[(size_t(y) * out.width + x0) * 4]);
    x0 += im.width;
  }
  return out;
}

}  // namespace skelarap::viewer
