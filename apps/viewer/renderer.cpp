#include "renderer.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace skelarap::viewer {

namespace {

using Eigen::Vector3f;

// Horizontal direction of the "front" eye for each up axis; "right" is up x front.
Vector3f front_direction(int up) {
  if (up == 2) return -Vector3f::UnitY();
  if (up == 1) return Vector3f::UnitZ();
  return Vector3f::UnitY();
}
Vector3f axis(int i) { return Vector3f::Unit(i); }

const char* kMeshVertex = R"(#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec3 color;
uniform mat4 view;
uniform mat4 projection;
out vec3 view_position;
out vec3 view_normal;
out vec3 vertex_color;
void main() {
  vec4 p = view * vec4(position, 1.0);
  view_position = p.xyz;
  view_normal = mat3(view) * normal;  // the view matrix is a rotation + translation
  vertex_color = color;
  gl_Position = projection * p;
}
)";

// Two-sided Blinn-Phong with a key light and a fill light fixed to the camera, so
// every view is lit the same way. Flat shading takes the face normal from the
// screen-space derivatives of the position (no duplicated vertices needed).
const char* kMeshFragment = R"(#version 330 core
in vec3 view_position;
in vec3 view_normal;
in vec3 vertex_color;
uniform bool flat_shading;
uniform bool use_override;
uniform vec3 override_color;
uniform float alpha;
out vec4 frag_color;
void main() {
  if (use_override) { frag_color = vec4(override_color, 1.0); return; }
  vec3 n = flat_shading ? cross(dFdx(view_position), dFdy(view_position)) : view_normal;
  n = normalize(n);
  vec3 to_eye = normalize(-view_position);
  if (dot(n, to_eye) < 0.0) n = -n;
  vec3 key = normalize(vec3(-0.35, 0.55, 0.75));
  vec3 fill = normalize(vec3(0.6, -0.2, 0.5));
  float diffuse = 0.72 * max(dot(n, key), 0.0) + 0.25 * max(dot(n, fill), 0.0);
  float specular = pow(max(dot(n, normalize(key + to_eye)), 0.0), 48.0);
  vec3 c = vertex_color * (0.18 + diffuse) + vec3(0.22 * specular);
  frag_color = vec4(min(c, vec3(0.97)), alpha);
}
)";

const char* kOverlayVertex = R"(#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 color;
uniform mat4 view;
uniform mat4 projection;
uniform float point_size;
uniform float depth_bias;
out vec3 overlay_color;
void main() {
  gl_Position = projection * view * vec4(position, 1.0);
  gl_Position.z -= depth_bias * gl_Position.w;  // draw on top of the surface it sits on
  gl_PointSize = point_size;
  overlay_color = color;
}
)";

const char* kOverlayFragment = R"(#version 330 core
in vec3 overlay_color;
uniform bool round_points;
out vec4 frag_color;
void main() {
  if (round_points && length(gl_PointCoord - vec2(0.5)) > 0.5) discard;
  frag_color = vec4(overlay_color, 1.0);
}
)";

void set_matrices(const Program& p, const Camera& camera, float aspect) {
  const Eigen::Matrix4f view = camera.view(), projection = camera.projection(aspect);
  glUniformMatrix4fv(p.uniform("view"), 1, GL_FALSE, view.data());
  glUniformMatrix4fv(p.uniform("projection"), 1, GL_FALSE, projection.data());
}

// Interleaved position + colour for the overlay buffers.
std::vector<float> interleave(const std::vector<Vector3f>& positions, const std::vector<Vector3f>& colors) {
  std::vector<float> data;
  data.reserve(positions.size() * 6);
  for (size_t i = 0; i < positions.size(); ++i) {
    const Vector3f c = i < colors.size() ? colors[i] : Vector3f(0, 0, 0);
    data.insert(data.end(), {positions[i].x(), positions[i].y(), positions[i].z(), c.x(), c.y(), c.z()});
  }
  return data;
}

void overlay_layout(GLuint vao, GLuint vbo) {
  glBindVertexArray(vao);
  glBindBuffer(GL_ARRAY_BUFFER, vbo);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float), nullptr);
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float), reinterpret_cast<void*>(3 * sizeof(float)));
}

}  // namespace

// --- camera ----------------------------------------------------------------------

Vector3f Camera::back() const {
  const Vector3f f = front_direction(up), r = axis(up).cross(f);
  return std::cos(pitch) * (std::cos(yaw) * f + std::sin(yaw) * r) + std::sin(pitch) * axis(up);
}

Vector3f Camera::right() const {
  const Vector3f f = front_direction(up), r = axis(up).cross(f);
  return std::cos(yaw) * r - std::sin(yaw) * f;
}

Vector3f Camera::screen_up() const { return back().cross(right()); }

Eigen::Matrix4f Camera::view() const {
  Eigen::Matrix3f R;
  R.row(0) = right();
  R.row(1) = screen_up();
  R.row(2) = back();
  Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
  m.topLeftCorner<3, 3>() = R;
  m.topRightCorner<3, 1>() = -R * eye();
  return m;
}

Eigen::Matrix4f Camera::projection(float aspect) const {
  const float reach = 3 * std::max(scene_radius, 1e-6f);
  const float near_plane = std::max(distance - reach, distance * 1e-3f);
  const float far_plane = distance + reach;
  const float t = 1.0f / std::tan(fov_y / 2);
  Eigen::Matrix4f p = Eigen::Matrix4f::Zero();
  p(0, 0) = t / aspect;
  p(1, 1) = t;
  p(2, 2) = -(far_plane + near_plane) / (far_plane - near_plane);
  p(2, 3) = -2 * far_plane * near_plane / (far_plane - near_plane);
  p(3, 2) = -1;
  return p;
}

void Camera::frame(const Vector3f& lo, const Vector3f& hi, float aspect) {
  target = (lo + hi) / 2;
  scene_radius = std::max((hi - lo).norm() / 2, 1e-6f);
  // The smallest distance at which every box corner is inside the view, with a margin.
  const float margin = 1.06f;
  const float tan_y = std::tan(fov_y / 2), tan_x = tan_y * aspect;
  const Vector3f r = right(), u = screen_up(), b = back();
  float d = 0;
  for (int k = 0; k < 8; ++k) {
    const Vector3f q((k & 1) ? hi.x() : lo.x(), (k & 2) ? hi.y() : lo.y(), (k & 4) ? hi.z() : lo.z());
    const Vector3f v = q - target;
    d = std::max(d, margin * std::abs(v.dot(r)) / tan_x + v.dot(b));
    d = std::max(d, margin * std::abs(v.dot(u)) / tan_y + v.dot(b));
  }
  distance = std::max(d, 1e-5f);
}

void Camera::set_view(const std::string& name) {
  const float pi = 3.14159265f, top = 1.5533f;  // 89 degrees: keeps the frame defined
  if (name == "front") yaw = 0, pitch = 0;
  else if (name == "back") yaw = pi, pitch = 0;
  else if (name == "right" || name == "side") yaw = pi / 2, pitch = 0;
  else if (name == "left") yaw = -pi / 2, pitch = 0;
  else if (name == "top") yaw = 0, pitch = top;
  else if (name == "bottom") yaw = 0, pitch = -top;
  else if (name == "iso") yaw = pi / 5, pitch = pi / 7;
  else throw InvalidInput("unknown view '" + name + "' (choose front, back, left, right, side, top, bottom, iso)");
}

Vector3f Camera::project(const Vector3f& p, int width, int height) const {
  const Eigen::Vector4f clip = projection(float(width) / float(height)) * view() * p.homogeneous();
  if (clip.w() <= 0) return Vector3f(0, 0, 2);
  const Eigen::Vector3f ndc = clip.head<3>() / clip.w();
  return Vector3f((ndc.x() + 1) / 2 * width, (1 - ndc.y()) / 2 * height, ndc.z());
}

std::vector<Vector3f> Camera::project(const Eigen::MatrixX3d& points, int width, int height) const {
  const Eigen::Matrix4f m = projection(float(width) / float(height)) * view();
  std::vector<Vector3f> pixels(points.rows());
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const Eigen::Vector4f clip = m * points.row(i).transpose().cast<float>().homogeneous();
    if (clip.w() <= 0) {
      pixels[i] = Vector3f(0, 0, 2);
      continue;
    }
    const Vector3f ndc = clip.head<3>() / clip.w();
    pixels[i] = Vector3f((ndc.x() + 1) / 2 * width, (1 - ndc.y()) / 2 * height, ndc.z());
  }
  return pixels;
}

float Camera::pixel_size_at(const Vector3f& p, int height) const {
  const float depth = std::max((eye() - p).dot(back()), 1e-6f);
  return 2 * depth * std::tan(fov_y / 2) / float(height);
}

int parse_axis(const std::string& s) {
  if (s == "x") return 0;
  if (s == "y") return 1;
  if (s == "z") return 2;
  throw InvalidInput("unknown up axis '" + s + "' (choose x, y or z)");
}

void bounds(const Eigen::MatrixX3d& V, Vector3f& lo, Vector3f& hi) {
  if (V.rows() == 0) {
    lo = hi = Vector3f::Zero();
    return;
  }
  lo = V.colwise().minCoeff().transpose().cast<float>();
  hi = V.colwise().maxCoeff().transpose().cast<float>();
}

// --- renderer --------------------------------------------------------------------

Renderer::Renderer()
    : mesh_program_(kMeshVertex, kMeshFragment, "mesh"), overlay_program_(kOverlayVertex, kOverlayFragment, "overlay") {
  glGenVertexArrays(1, &mesh_vao_);
  GLuint buffers[4];
  glGenBuffers(4, buffers);
  position_vbo_ = buffers[0], normal_vbo_ = buffers[1], color_vbo_ = buffers[2], index_ebo_ = buffers[3];
  glBindVertexArray(mesh_vao_);
  const GLuint vbos[3] = {position_vbo_, normal_vbo_, color_vbo_};
  for (GLuint i = 0; i < 3; ++i) {
    glBindBuffer(GL_ARRAY_BUFFER, vbos[i]);
    glEnableVertexAttribArray(i);
    glVertexAttribPointer(i, 3, GL_FLOAT, GL_FALSE, 0, nullptr);
  }
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, index_ebo_);
  glGenVertexArrays(1, &points_vao_);
  glGenBuffers(1, &points_vbo_);
  overlay_layout(points_vao_, points_vbo_);
  glGenVertexArrays(1, &lines_vao_);
  glGenBuffers(1, &lines_vbo_);
  overlay_layout(lines_vao_, lines_vbo_);
  glBindVertexArray(0);
  check_gl("renderer set-up");
}

Renderer::~Renderer() {
  const GLuint vaos[3] = {mesh_vao_, points_vao_, lines_vao_};
  glDeleteVertexArrays(3, vaos);
  const GLuint buffers[6] = {position_vbo_, normal_vbo_, color_vbo_, index_ebo_, points_vbo_, lines_vbo_};
  glDeleteBuffers(6, buffers);
}

void Renderer::set_triangles(const Eigen::MatrixX3i& F) {
  F_ = F;
  // Row-major copy: Eigen stores F column by column.
  std::vector<GLuint> indices(size_t(F.rows()) * 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int c = 0; c < 3; ++c) indices[size_t(f) * 3 + c] = GLuint(F(f, c));
  glBindVertexArray(mesh_vao_);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, index_ebo_);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, GLsizeiptr(indices.size() * sizeof(GLuint)), indices.data(), GL_STATIC_DRAW);
  glBindVertexArray(0);
}

void Renderer::set_positions(const Eigen::MatrixX3d& V) {
  const int n = int(V.rows());
  if (n != vertex_count_) colors_dirty_ = true;
  vertex_count_ = n;
  std::vector<Vector3f> positions(n), normals(n, Vector3f::Zero());
  for (int i = 0; i < n; ++i) positions[i] = V.row(i).transpose().cast<float>();
  // Area-weighted vertex normals (the cross product's length is twice the area).
  for (Eigen::Index f = 0; f < F_.rows(); ++f) {
    const int a = F_(f, 0), b = F_(f, 1), c = F_(f, 2);
    if (a >= n || b >= n || c >= n) continue;
    const Vector3f fn = (positions[b] - positions[a]).cross(positions[c] - positions[a]);
    normals[a] += fn, normals[b] += fn, normals[c] += fn;
  }
  for (Vector3f& v : normals) v = v.norm() > 0 ? Vector3f(v.normalized()) : Vector3f::UnitZ();
  glBindBuffer(GL_ARRAY_BUFFER, position_vbo_);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(n * sizeof(Vector3f)), positions.data(), GL_DYNAMIC_DRAW);
  glBindBuffer(GL_ARRAY_BUFFER, normal_vbo_);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(n * sizeof(Vector3f)), normals.data(), GL_DYNAMIC_DRAW);
}

void Renderer::set_vertex_colors(const std::vector<Vector3f>& colors) {
  vertex_colors_ = colors;
  colors_dirty_ = true;
}

void Renderer::upload_colors() {
  std::vector<Vector3f> colors(vertex_count_, last_mesh_color_);
  for (int i = 0; i < vertex_count_ && i < int(vertex_colors_.size()); ++i) colors[i] = vertex_colors_[i];
  glBindBuffer(GL_ARRAY_BUFFER, color_vbo_);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(colors.size() * sizeof(Vector3f)), colors.data(), GL_DYNAMIC_DRAW);
  colors_dirty_ = false;
}

void Renderer::set_points(const std::vector<Vector3f>& positions, const std::vector<Vector3f>& colors) {
  const std::vector<float> data = interleave(positions, colors);
  glBindBuffer(GL_ARRAY_BUFFER, points_vbo_);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(data.size() * sizeof(float)), data.data(), GL_DYNAMIC_DRAW);
  point_count_ = GLsizei(positions.size());
}

void Renderer::set_lines(const std::vector<Vector3f>& endpoints, const std::vector<Vector3f>& colors) {
  const std::vector<float> data = interleave(endpoints, colors);
  glBindBuffer(GL_ARRAY_BUFFER, lines_vbo_);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(data.size() * sizeof(float)), data.data(), GL_DYNAMIC_DRAW);
  line_vertex_count_ = GLsizei(endpoints.size() / 2 * 2);
}

void Renderer::draw(const Camera& camera, int width, int height, const DrawStyle& style) {
  if (style.mesh_color != last_mesh_color_) {
    last_mesh_color_ = style.mesh_color;
    colors_dirty_ = true;
  }
  if (colors_dirty_) upload_colors();
  const float aspect = float(width) / float(std::max(height, 1));
  glViewport(0, 0, width, height);
  glClearColor(style.background.x(), style.background.y(), style.background.z(), 1);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  glEnable(GL_PROGRAM_POINT_SIZE);
  glDisable(GL_CULL_FACE);
  glDisable(GL_BLEND);

  // Overlays first: with a translucent mesh they show through it.
  overlay_program_.use();
  set_matrices(overlay_program_, camera, aspect);
  glUniform1f(overlay_program_.uniform("depth_bias"), style.mesh_alpha < 1 ? 0.0f : 2e-4f);
  if (line_vertex_count_ > 0) {
    glUniform1i(overlay_program_.uniform("round_points"), 0);
    glBindVertexArray(lines_vao_);
    glDrawArrays(GL_LINES, 0, line_vertex_count_);
  }
  if (point_count_ > 0) {
    glUniform1i(overlay_program_.uniform("round_points"), 1);
    glUniform1f(overlay_program_.uniform("point_size"), style.point_size);
    glBindVertexArray(points_vao_);
    glDrawArrays(GL_POINTS, 0, point_count_);
  }

  if (F_.rows() > 0 && vertex_count_ > 0) {
    mesh_program_.use();
    set_matrices(mesh_program_, camera, aspect);
    glUniform1i(mesh_program_.uniform("flat_shading"), style.flat ? 1 : 0);
    glUniform1i(mesh_program_.uniform("use_override"), 0);
    glUniform1f(mesh_program_.uniform("alpha"), style.mesh_alpha);
    glBindVertexArray(mesh_vao_);
    const bool translucent = style.mesh_alpha < 1;
    if (translucent) {
      // Unsorted blending without depth writes: fine for a light veil over the overlays.
      glEnable(GL_BLEND);
      glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
      glDepthMask(GL_FALSE);
    }
    glEnable(GL_POLYGON_OFFSET_FILL);
    glPolygonOffset(1, 1);  // keeps the wireframe in front of its own faces
    glDrawElements(GL_TRIANGLES, GLsizei(F_.rows() * 3), GL_UNSIGNED_INT, nullptr);
    glDisable(GL_POLYGON_OFFSET_FILL);
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
    if (style.wireframe) {
      glUniform1i(mesh_program_.uniform("use_override"), 1);
      glUniform3f(mesh_program_.uniform("override_color"), 0.15f, 0.18f, 0.25f);
      glPolygonMode(GL_FRONT_AND_BACK, GL_LINE);
      glDrawElements(GL_TRIANGLES, GLsizei(F_.rows() * 3), GL_UNSIGNED_INT, nullptr);
      glPolygonMode(GL_FRONT_AND_BACK, GL_FILL);
    }
  }
  glBindVertexArray(0);
  check_gl("Renderer::draw");
}

}  // namespace skelarap::viewer

#include <skelarap/skeleton.h>

namespace skelarap::viewer {

void Overlay::add_skeleton(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& U, const Eigen::MatrixX3d& pts) {
  const Vector3f edge_color(0.85f, 0.35f, 0.10f), point_color(0.55f, 0.05f, 0.05f);
  for (const SkeletonEdge& e : skeleton.edges) {
    if (e.point >= pts.rows() || e.vertex >= U.rows()) continue;
    line_endpoints.push_back(pts.row(e.point).transpose().cast<float>());
    line_endpoints.push_back(U.row(e.vertex).transpose().cast<float>());
    line_colors.push_back(edge_color);
    line_colors.push_back(edge_color);
  }
  for (Eigen::Index s = 0; s < pts.rows(); ++s) {
    points.push_back(pts.row(s).transpose().cast<float>());
    point_colors.push_back(point_color);
  }
}

void Overlay::upload(Renderer& renderer) const {
  renderer.set_lines(line_endpoints, line_colors);
  renderer.set_points(points, point_colors);
}

void parse_size(const std::string& s, int& width, int& height) {
  int w = 0, h = 0;
  char x = 0, extra = 0;
  if (std::sscanf(s.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') || w < 16 || h < 16 ||
      w > 8192 || h > 8192)
    throw InvalidInput("bad image size '" + s + "': expected WxH, e.g. 800x600 (16 to 8192 pixels each)");
  width = w, height = h;
}

}  // namespace skelarap::viewer
