#include "output_paths.h"

#include <skelarap/errors.h>
#include <skelarap/io.h>

namespace skelarap::viewer {

void check_png_name(const std::filesystem::path& image) {
  if (lowercase_extension(image) != ".png")
    throw InvalidInput("image " + image.string() + ": it is written as PNG, so its name must end in .png");
}

}  // namespace skelarap::viewer
