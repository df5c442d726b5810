#pragma once
/// \file renderer.h
/// The mesh renderer shared by `skelarap render` (offscreen) and `skelarap view`
/// (window): a fixed orbit camera that frames a bounding box, a shaded mesh
/// (smooth or flat, optional wireframe and per-vertex tint), points and lines.

#include "gl_util.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace skelarap::viewer {

/// An orbit camera about `target`: the eye sits at `distance` along the direction
/// given by yaw (about the world up axis) and pitch (above the horizon).
struct Camera {
  Eigen::Vector3f target = Eigen::Vector3f::Zero();
  float distance = 5;
  float yaw = 0, pitch = 0;   ///< radians; yaw 0, pitch 0 is the "front" view
  int up = 2;                 ///< world up axis: 0 x, 1 y, 2 z
  float fov_y = 0.5236f;      ///< 30 degrees
  float scene_radius = 1;     ///< for the clip planes

  /// Unit vector from the target to the eye.
  Eigen::Vector3f back() const;
  Eigen::Vector3f eye() const { return target + distance * back(); }
  /// Camera frame in world coordinates (right, up), orthonormal with back().
  Eigen::Vector3f right() const;
  Eigen::Vector3f screen_up() const;
  Eigen::Matrix4f view() const;
  Eigen::Matrix4f projection(float aspect) const;

  /// Moves target and distance so the box fills the view (angles kept).
  void frame(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, float aspect);
  /// Named view: front, back, left, right (= side), top, bottom, iso. Throws InvalidInput.
  void set_view(const std::string& name);

  /// Window pixel (x right, y down, from the top-left corner) of a world point;
  /// z is the NDC depth (behind the eye: z > 1).
  Eigen::Vector3f project(const Eigen::Vector3f& p, int width, int height) const;
  /// The same for many points: the matrices are built once.
  std::vector<Eigen::Vector3f> project(const Eigen::MatrixX3d& points, int width, int height) const;
  /// World length of one pixel at the depth of `p`.
  float pixel_size_at(const Eigen::Vector3f& p, int height) const;
};

/// Parses "x", "y", "z" into an axis index. Throws InvalidInput.
int parse_axis(const std::string& s);

struct DrawStyle {
  bool flat = false;          ///< flat (per-face) instead of smooth shading
  bool wireframe = false;     ///< overlay the triangle edges
  float mesh_alpha = 1;       ///< < 1: translucent (to show what is inside)
  Eigen::Vector3f mesh_color{0.62f, 0.70f, 0.84f};
  Eigen::Vector3f background{1, 1, 1};
  float point_size = 6;       ///< pixels
};

/// GPU buffers and programs for one mesh and its overlays. Needs a current
/// OpenGL 3.3 core context for its whole life.
class Renderer {
 public:
  Renderer();
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// Sets the triangles (once per mesh).
  void set_triangles(const Eigen::MatrixX3i& F);
  /// Sets the vertex positions (every frame that changed); normals follow.
  void set_positions(const Eigen::MatrixX3d& V);
  /// Per-vertex colours (#V, or empty for the style's mesh colour).
  void set_vertex_colors(const std::vector<Eigen::Vector3f>& colors);
  /// Points drawn as discs, and line segments (pairs of endpoints), each with a colour.
  void set_points(const std::vector<Eigen::Vector3f>& positions, const std::vector<Eigen::Vector3f>& colors);
  void set_lines(const std::vector<Eigen::Vector3f>& endpoints, const std::vector<Eigen::Vector3f>& colors);

  /// Clears and draws into the bound framebuffer of size width x height.
  void draw(const Camera& camera, int width, int height, const DrawStyle& style);

 private:
  void upload_colors();

  Program mesh_program_, overlay_program_;
  GLuint mesh_vao_ = 0, position_vbo_ = 0, normal_vbo_ = 0, color_vbo_ = 0, index_ebo_ = 0;
  GLuint points_vao_ = 0, points_vbo_ = 0, lines_vao_ = 0, lines_vbo_ = 0;
  Eigen::MatrixX3i F_;
  int vertex_count_ = 0;
  std::vector<Eigen::Vector3f> vertex_colors_;
  bool colors_dirty_ = true;
  Eigen::Vector3f last_mesh_color_ = Eigen::Vector3f::Constant(-1);
  GLsizei point_count_ = 0, line_vertex_count_ = 0;
};

/// Axis-aligned bounds of the rows of V (float).
void bounds(const Eigen::MatrixX3d& V, Eigen::Vector3f& lo, Eigen::Vector3f& hi);

}  // namespace skelarap::viewer

namespace skelarap {
struct SkeletonEdges;
}

namespace skelarap::viewer {

/// Overlay geometry: skeleton edges (point to vertex) as lines and skeleton points
/// as discs, at surface positions U and skeleton point positions `points`.
struct Overlay {
  std::vector<Eigen::Vector3f> line_endpoints, line_colors, points, point_colors;
  void add_skeleton(const SkeletonEdges& skeleton, const Eigen::MatrixX3d& U, const Eigen::MatrixX3d& points);
  void upload(Renderer& renderer) const;
};

/// Parses "WxH" (both 16..8192). Throws InvalidInput.
void parse_size(const std::string& s, int& width, int& height);

}  // namespace skelarap::viewer
