#pragma once
/// \file offscreen.h
/// An OpenGL 3.3 core context without a window, and a multisampled framebuffer to
/// render into and read back. `skelarap render` and the tests use it; the viewer
/// reads its own window instead.

#include "gl_util.h"
#include "image.h"

#include <memory>
#include <string>

namespace skelarap::viewer {

/// Creates and makes current an offscreen GL context. Tries, in order: EGL on Mesa's
/// surfaceless platform (no display, no GPU needed: llvmpipe), the default EGL
/// display, then a hidden GLFW window when $DISPLAY is set. Throws GlUnavailable
/// naming why each way failed.
class OffscreenContext {
 public:
  OffscreenContext();
  ~OffscreenContext();
  OffscreenContext(const OffscreenContext&) = delete;
  OffscreenContext& operator=(const OffscreenContext&) = delete;

  /// How the context was made, e.g. "EGL surfaceless (llvmpipe ...)".
  const std::string& description() const { return description_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string description_;
};

/// A colour + depth framebuffer of a fixed size, multisampled when possible, with a
/// resolve step for reading the pixels.
class Framebuffer {
 public:
  Framebuffer(int width, int height, int samples = 4);
  ~Framebuffer();
  Framebuffer(const Framebuffer&) = delete;
  Framebuffer& operator=(const Framebuffer&) = delete;

  void bind() const;
  /// Resolves the samples and reads the image (top row first).
  Image read() const;
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  int width_, height_;
  GLuint draw_fbo_ = 0, color_rb_ = 0, depth_rb_ = 0;
  GLuint resolve_fbo_ = 0, resolve_rb_ = 0;
};

/// Reads the currently bound read framebuffer (e.g. a window's back buffer),
/// top row first.
Image read_pixels(int width, int height);

}  // namespace skelarap::viewer
