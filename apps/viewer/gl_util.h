#pragma once
/// \file gl_util.h
/// Thin OpenGL 3.3 core helpers shared by the offscreen renderer and the viewer:
/// the GL header, shader programs, error checks. Functions come straight from
/// libOpenGL (GLVND dispatches to whichever EGL or GLX context is current), so no
/// loader is needed.

#ifndef GL_GLEXT_PROTOTYPES
#define GL_GLEXT_PROTOTYPES 1
#endif
#include <GL/glcorearb.h>

#include <skelarap/errors.h>

#include <string>

namespace skelarap::viewer {

/// No OpenGL context could be created (no EGL device, no display). Derives from
/// skelarap::Error so the CLI prints it as `error: ...`; tests look for "no OpenGL".
class GlUnavailable : public Error {
 public:
  explicit GlUnavailable(const std::string& why) : Error("no OpenGL 3.3 context available: " + why) {}
};

/// Any other GL failure (shader compile, incomplete framebuffer).
class GlError : public Error {
 public:
  using Error::Error;
};

/// Compiles and links a vertex + fragment shader. Throws GlError with the info log.
GLuint make_program(const char* vertex_source, const char* fragment_source, const char* name);

/// Throws GlError naming `where` when glGetError reports an error.
void check_gl(const char* where);

/// A linked program with cached uniform lookup by name.
class Program {
 public:
  Program() = default;
  Program(const char* vs, const char* fs, const char* name) : id_(make_program(vs, fs, name)) {}
  ~Program();
  Program(const Program&) = delete;
  Program& operator=(const Program&) = delete;
  Program(Program&& o) noexcept : id_(o.id_) { o.id_ = 0; }
  Program& operator=(Program&& o) noexcept;

  void use() const { glUseProgram(id_); }
  GLint uniform(const char* name) const { return glGetUniformLocation(id_, name); }
  GLuint id() const { return id_; }

 private:
  GLuint id_ = 0;
};

}  // namespace skelarap::viewer
