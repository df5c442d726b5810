// Wavefront OBJ: `v`, `vt`, `vn`, `f` with `i`, `i/t`, `i//n`, `i/t/n` corners and
// negative (relative) indices. Groups, smoothing groups and materials are kept verbatim
// for writing back; point and line elements are skipped with a warning.

#include "detail/io_common.h"
#include "detail/rotation.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <climits>
#include <cmath>

namespace skelarap::detail {
namespace {

/// Vertex, texture coordinate and normal indices of one face corner (-1 when absent).
struct Corner {
  int vertex = -1, texcoord = -1, normal = -1;
};

/// Turns an OBJ index (1-based, or negative = relative to the `defined_so_far` elements
/// read before this line) into a 0-based index. The upper bound is checked once the
/// whole file is read, as positive indices may refer to elements defined later.
int resolve_index(std::string_view token, std::size_t defined_so_far, const char* kind, const TextReader& in) {
  const std::optional<long long> index = parse_integer(token);
  if (!index) in.fail(std::string("malformed ") + kind + " index " + quoted(token));
  if (*index == 0) in.fail(std::string(kind) + " index 0 (OBJ indices start at 1)");
  if (*index > INT_MAX) in.fail(std::string(kind) + " index " + std::to_string(*index) + " out of range");
  if (*index > 0) return static_cast<int>(*index - 1);
  const long long resolved = static_cast<long long>(defined_so_far) + *index;
  if (resolved < 0)
    in.fail("relative " + std::string(kind) + " index " + std::to_string(*index) + " refers before the first " +
            kind + " (only " + std::to_string(defined_so_far) + " defined)");
  return static_cast<int>(resolved);
}

/// Parses `v`, `v/t`, `v//n` or `v/t/n`.
Corner parse_corner(std::string_view token, std::size_t vertices, std::size_t texcoords, std::size_t normals,
                    const TextReader& in) {
  std::string_view parts[3];
  int part_count = 0;
  for (std::size_t start = 0;;) {
    const std::size_t slash = token.find('/', start);
    if (part_count == 3) in.fail("malformed face corner " + quoted(token) + " (more than two '/')");
    parts[part_count++] = token.substr(start, slash == std::string_view::npos ? slash : slash - start);
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  if (parts[0].empty()) in.fail("face corner " + quoted(token) + " has no vertex index");
  Corner corner;
  corner.vertex = resolve_index(parts[0], vertices, "vertex", in);
  if (!parts[1].empty()) corner.texcoord = resolve_index(parts[1], texcoords, "texture coordinate", in);
  if (!parts[2].empty()) corner.normal = resolve_index(parts[2], normals, "normal", in);
  return corner;
}

/// The per-corner list to keep for this face, or null while no face of the file has used
/// the attribute (the common case of plain `f 1 2 3` files keeps no lists). When a first
/// face uses it, the earlier polygons get lists of -1.
std::vector<int>* start_attribute_list(std::vector<std::vector<int>>& per_polygon, std::vector<int>& corners,
                                       const std::vector<std::vector<int>>& polygons) {
  if (per_polygon.empty()) {
    if (std::all_of(corners.begin(), corners.end(), [](int i) { return i < 0; })) return nullptr;
    for (const auto& polygon : polygons) per_polygon.emplace_back(polygon.size(), -1);
  }
  return &corners;
}

bool is_kept_statement(std::string_view keyword) {
  return keyword == "o" || keyword == "g" || keyword == "s" || keyword == "usemtl" || keyword == "mtllib";
}

/// Fails naming the face's line if a corner index is not below `count`.
void check_index_range(const std::vector<std::vector<int>>& per_polygon, std::size_t count, const char* kind,
                       const std::vector<int>& polygon_lines, const std::filesystem::path& path) {
  for (std::size_t p = 0; p < per_polygon.size(); ++p)
    for (int index : per_polygon[p])
      if (index >= 0 && static_cast<std::size_t>(index) >= count)
        fail_at_line(path, polygon_lines[p],
                     std::string(kind) + " index " + std::to_string(index + 1) + " out of range (the file has " +
                         std::to_string(count) + ")");
}

}  // namespace

MeshFile read_obj(std::string_view data, const std::filesystem::path& path) {
  TextReader in(data, path, '#');
  MeshFile file;
  std::vector<double> xyz;
  std::vector<int> polygon_lines;  // for the deferred index range checks
  std::vector<int> vertices, texcoords, normals;
  DroppedFaces dropped;
  std::size_t skipped_lines = 0;
  std::string first_skipped;

  while (in.next_line()) {
    const std::string_view keyword = in.token();
    if (keyword.empty()) continue;
    if (keyword == "v") {
      // Extra values (w, or r g b colours) are ignored.
      for (const char* axis : {"vertex x coordinate", "vertex y coordinate", "vertex z coordinate"})
        xyz.push_back(in.read_finite_double(axis));
    } else if (keyword == "vt") {
      Eigen::Vector3d uvw = Eigen::Vector3d::Zero();
      uvw[0] = in.read_finite_double("texture coordinate u");
      int dims = 1;  // u, u v or u v w; more values are ignored
      for (; dims < 3 && in.line_has_token(); ++dims) uvw[dims] = in.read_finite_double("texture coordinate");
      file.texcoords.push_back(uvw);
      file.texcoord_dims.push_back(dims);
    } else if (keyword == "vn") {
      Eigen::Vector3d n;
      for (int k = 0; k < 3; ++k) n[k] = in.read_finite_double("normal coordinate");
      file.normals.push_back(n);
    } else if (keyword == "f") {
      vertices.clear();
      texcoords.clear();
      normals.clear();
      for (std::string_view t = in.token(); !t.empty(); t = in.token()) {
        const Corner c = parse_corner(t, xyz.size() / 3, file.texcoords.size(), file.normals.size(), in);
        vertices.push_back(c.vertex);
        texcoords.push_back(c.texcoord);
        normals.push_back(c.normal);
      }
      if (add_polygon(file, vertices, start_attribute_list(file.polygon_texcoords, texcoords, file.polygons),
                      start_attribute_list(file.polygon_normals, normals, file.polygons), in, dropped))
        polygon_lines.push_back(static_cast<int>(in.line_number()));
    } else if (is_kept_statement(keyword)) {
      std::string text(keyword);
      if (in.line_has_token()) {
        text += ' ';
        text += in.rest_of_line();
      }
      while (!text.empty() && (text.back() == ' ' || text.back() == '\t')) text.pop_back();
      file.obj_statements.push_back({static_cast<int>(file.polygons.size()), std::move(text)});
    } else {  // l, p, curves, ...: not part of the surface
      if (skipped_lines++ == 0) first_skipped = in.where() + ": " + quoted(keyword);
    }
  }

  const std::size_t vertex_count = xyz.size() / 3;
  check_index_range(file.polygons, vertex_count, "vertex", polygon_lines, path);
  check_index_range(file.polygon_texcoords, file.texcoords.size(), "texture coordinate", polygon_lines, path);
  check_index_range(file.polygon_normals, file.normals.size(), "normal", polygon_lines, path);
  if (skipped_lines > 0)
    file.warnings.push_back(path.string() + ": skipped " + std::to_string(skipped_lines) +
                            " line(s) that are not vertices or faces (first at " + first_skipped + ")");
  return finish_mesh(std::move(file), xyz, path, dropped);
}

namespace {
void append_vector(std::string& out, const char* keyword, const Eigen::Vector3d& v, int dims) {
  out += keyword;
  for (int k = 0; k < dims; ++k) {
    out += ' ';
    append_number(out, v[k]);
  }
  out += '\n';
}

/// The per-corner attribute list of polygon p, or null when it does not match the polygon.
const std::vector<int>* corner_attributes(const std::vector<std::vector<int>>& per_polygon,
                                          const Polygons& polygons, std::size_t p) {
  if (per_polygon.size() != polygons.size() || per_polygon[p].size() != polygons[p].size()) return nullptr;
  return &per_polygon[p];
}

void check_attribute_indices(const std::vector<std::vector<int>>& per_polygon, std::size_t count,
                             const char* kind) {
  for (std::size_t p = 0; p < per_polygon.size(); ++p)
    for (int index : per_polygon[p])
      if (index >= 0 && static_cast<std::size_t>(index) >= count)
        throw InvalidInput("OBJ: polygon " + std::to_string(p) + " has " + kind + " index " +
                           std::to_string(index) + " out of range [0, " + std::to_string(count) + ")");
}

/// The file's normals turned with the surface: a normal used by the corners of several
/// vertices (a flat face's) turns by the rotation closest to the mean of theirs, so the
/// file keeps its normals and indices; where each vertex has its own normal, it turns
/// exactly with its one-ring. A turned normal is of unit length (unit_direction).
std::vector<Eigen::Vector3d> turned_normals(const MeshFile& file, const Polygons& polygons, const Eigen::MatrixX3d& V) {
  if (file.normals.empty() || V.rows() != file.mesh.V.rows() || V == file.mesh.V) return file.normals;
  const std::vector<Eigen::Matrix3d> vertex_rotation = fitted_vertex_rotations(file.mesh, V);
  std::vector<Eigen::Matrix3d> sum(file.normals.size(), Eigen::Matrix3d::Zero());
  for (std::size_t p = 0; p < polygons.size(); ++p) {
    const std::vector<int>* normals = corner_attributes(file.polygon_normals, polygons, p);
    if (normals == nullptr) continue;
    for (std::size_t k = 0; k < polygons[p].size(); ++k)
      if ((*normals)[k] >= 0) sum[static_cast<std::size_t>((*normals)[k])] += vertex_rotation[static_cast<std::size_t>(polygons[p][k])];
  }
  std::vector<Eigen::Vector3d> turned = file.normals;
  for (std::size_t n = 0; n < turned.size(); ++n)
    if (!sum[n].isZero()) turned[n] = closest_rotation(sum[n].transpose()) * unit_direction(file.normals[n]);  // unused normals stay
  return turned;
}

}  // namespace

std::string format_obj(const MeshFile& file, const Polygons& polygons, const Eigen::MatrixX3d& V) {
  check_attribute_indices(file.polygon_texcoords, file.texcoords.size(), "texture coordinate");
  check_attribute_indices(file.polygon_normals, file.normals.size(), "normal");
  std::string out;
  out.reserve(static_cast<std::size_t>(V.rows()) * 60 + polygons.size() * 30);
  out += "# written by skelarap\n";
  for (Eigen::Index v = 0; v < V.rows(); ++v) append_vector(out, "v", V.row(v).transpose(), 3);
  for (std::size_t t = 0; t < file.texcoords.size(); ++t) {
    const int dims = t < file.texcoord_dims.size() ? std::clamp(file.texcoord_dims[t], 1, 3) : 2;
    Eigen::Vector3d uvw = Eigen::Vector3d::Zero();  // what is written
    uvw.head(dims) = file.texcoords[t].head(dims);
    require_finite("texture coordinate", t, uvw);  // (set through the API: the reader refuses them)
    append_vector(out, "vt", uvw, dims);
  }
  const std::vector<Eigen::Vector3d> normals = turned_normals(file, polygons, V);
  for (std::size_t n = 0; n < normals.size(); ++n) {
    require_finite("normal", n, normals[n]);
    append_vector(out, "vn", normals[n], 3);
  }

  std::size_t next_statement = 0;
  auto write_statements_before = [&](std::size_t polygon) {
    for (; next_statement < file.obj_statements.size() &&
           static_cast<std::size_t>(std::max(0, file.obj_statements[next_statement].before_polygon)) <= polygon;
         ++next_statement)
      out += file.obj_statements[next_statement].text + '\n';
  };
  for (std::size_t p = 0; p < polygons.size(); ++p) {
    write_statements_before(p);
    const std::vector<int>* texcoords = corner_attributes(file.polygon_texcoords, polygons, p);
    const std::vector<int>* normals = corner_attributes(file.polygon_normals, polygons, p);
    out += 'f';
    for (std::size_t k = 0; k < polygons[p].size(); ++k) {
      const int t = texcoords != nullptr ? (*texcoords)[k] : -1;
      const int n = normals != nullptr ? (*normals)[k] : -1;
      out += ' ';
      append_number(out, polygons[p][k] + 1);
      if (t >= 0 || n >= 0) out += '/';
      if (t >= 0) append_number(out, t + 1);
      if (n >= 0) {
        out += '/';
        append_number(out, n + 1);
      }
    }
    out += '\n';
  }
  write_statements_before(SIZE_MAX);
  return out;
}

}  // namespace skelarap::detail
