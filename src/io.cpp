// Format dispatch, input checks before writing, and atomic writes. The formats
// themselves are in io_obj.cpp, io_off.cpp, io_ply.cpp and io_stl.cpp, and the scene
// formats of assimp in io_scene.cpp.

#include <skelarap/errors.h>
#include <skelarap/io.h>

#include "detail/io_common.h"

#include <fcntl.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstring>
#include <sstream>

namespace skelarap {

namespace fs = std::filesystem;
using detail::Polygons;

MeshFormat mesh_format_from_path(const fs::path& path) {
  const std::string extension = lowercase_extension(path);
  if (extension == ".obj") return MeshFormat::Obj;
  if (extension == ".off") return MeshFormat::Off;
  if (extension == ".ply") return MeshFormat::Ply;
  if (extension == ".stl") return MeshFormat::Stl;
  if (detail::is_scene_extension(extension)) return MeshFormat::Scene;
  throw InvalidInput(path.string() + ": unknown mesh format " + detail::quoted(path.extension().string()) +
                     (have_scene_formats()
                          ? " (expected .obj, .off, .ply, .stl, or a scene format that assimp reads: .gltf, "
                            ".glb, .fbx, .dae, .3ds, .blend, …)"
                          : " (expected .obj, .off, .ply or .stl; this build has no assimp for scene formats "
                            "such as .gltf, .glb, .fbx)"));
}

std::vector<int> SkinWeights::Bone::vertices_bound(double min_weight) const {
  std::vector<int> out;
  for (const auto& [v, w] : weights)
    if (w >= min_weight) out.push_back(v);
  return out;  // ascending: weights are sorted by vertex
}

const SkinWeights::Bone* SkinWeights::find(const std::string& name) const {
  for (const Bone& b : bones)
    if (b.name == name) return &b;
  return nullptr;
}

MeshFile read_mesh(const fs::path& path) {
  const MeshFormat format = mesh_format_from_path(path);
  if (format == MeshFormat::Scene) return detail::read_scene(path);  // assimp reads the file itself
  const std::string data = detail::read_file_contents(path);
  switch (format) {
    case MeshFormat::Obj: return detail::read_obj(data, path);
    case MeshFormat::Off: return detail::read_off(data, path);
    case MeshFormat::Ply: return detail::read_ply(data, path);
    case MeshFormat::Stl: return detail::read_stl(data, path);
    case MeshFormat::Scene: break;
  }
  throw InvalidInput(path.string() + ": unknown mesh format");
}

namespace {

[[noreturn]] void fail_write(const fs::path& path, const std::string& reason) {
  throw IoError("cannot write " + path.string() + ": " + reason);
}

void check_finite(const fs::path& path, const Eigen::MatrixX3d& V) {
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (!V.row(v).allFinite()) {
      std::ostringstream s;
      s << "cannot write " << path.string() << ": vertex " << v << " has a non-finite coordinate (" << V(v, 0)
        << ", " << V(v, 1) << ", " << V(v, 2) << ")";
      throw InvalidInput(s.str());
    }
}

void check_faces(const fs::path& path, const Polygons& polygons, Eigen::Index vertex_count) {
  for (std::size_t p = 0; p < polygons.size(); ++p) {
    if (polygons[p].size() < 3)
      throw InvalidInput("cannot write " + path.string() + ": face " + std::to_string(p) + " has " +
                         std::to_string(polygons[p].size()) + " vertices, at least 3 are needed");
    for (int index : polygons[p])
      if (index < 0 || index >= vertex_count)
        throw InvalidInput("cannot write " + path.string() + ": face " + std::to_string(p) + " has vertex index " +
                           std::to_string(index) + " out of range [0, " + std::to_string(vertex_count) + ")");
  }
}

/// Checks everything (so that a failure leaves no file behind), formats, then writes.
/// `attributes` supplies the OBJ texture coordinates, normals and verbatim lines, or the scene.
void write_faces(const fs::path& path, const MeshFile& attributes, const Polygons& polygons,
                 const Eigen::MatrixX3d& V) {
  const MeshFormat format = mesh_format_from_path(path);
  check_finite(path, V);
  check_faces(path, polygons, V.rows());
  std::string contents;
  try {
    switch (format) {
      case MeshFormat::Obj: contents = detail::format_obj(attributes, polygons, V); break;
      case MeshFormat::Off: contents = detail::format_off(polygons, V); break;
      case MeshFormat::Ply: contents = detail::format_ply(polygons, V); break;
      case MeshFormat::Stl: contents = detail::format_stl(polygons, V); break;
      case MeshFormat::Scene: detail::write_scene(path, attributes, polygons, V); return;  // (writes its own files)
    }
  } catch (const InvalidInput& e) {  // the formatters do not know the file: name it
    throw InvalidInput("cannot write " + path.string() + ": " + e.what());
  }
  write_text_file_atomically(path, contents);
}

/// Closes (fd >= 0) and removes the temporary file, then fails naming `path`.
[[noreturn]] void discard_temporary(int fd, const fs::path& temporary, const fs::path& path,
                                    const std::string& reason) {
  if (fd >= 0) ::close(fd);
  ::unlink(temporary.c_str());
  fail_write(path, reason);
}

/// Creates a new, uniquely named file beside `path` (O_EXCL: never an existing file).
/// Returns its descriptor and fills `temporary`.
int create_temporary_beside(const fs::path& path, fs::path& temporary) {
  int fd = -1;
  temporary = detail::create_beside(path, ".tmp-", [&](const fs::path& candidate) {
    fd = ::open(candidate.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0 && errno != EEXIST) fail_write(path, std::strerror(errno));
    return fd >= 0;
  });
  return fd;
}

}  // namespace

void write_mesh(const fs::path& path, const MeshFile& file, const Eigen::MatrixX3d& V) {
  if (V.rows() != file.mesh.V.rows())
    throw InvalidInput("cannot write " + path.string() + ": " + std::to_string(V.rows()) +
                       " positions given for a mesh of " + std::to_string(file.mesh.V.rows()) + " vertices");
  if (file.polygons.empty())
    write_faces(path, file, detail::triangles_as_polygons(file.mesh.F), V);
  else
    write_faces(path, file, file.polygons, V);
}

void write_mesh(const fs::path& path, const Mesh& mesh) {
  write_faces(path, MeshFile{}, detail::triangles_as_polygons(mesh.F), mesh.V);
}

void write_line_set(const fs::path& path, const Eigen::MatrixX3d& points, const std::vector<Edge>& segments) {
  if (lowercase_extension(path) != ".obj")  // OBJ text under another format's name would mislead readers
    throw InvalidInput("cannot write " + path.string() + ": a line set is written as OBJ, so its name must end in .obj");
  check_finite(path, points);
  std::string out = "# written by skelarap: " + std::to_string(points.rows()) + " points, " +
                    std::to_string(segments.size()) + " segments\n";
  for (Eigen::Index v = 0; v < points.rows(); ++v) {
    out += 'v';
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      detail::append_number(out, points(v, k));
    }
    out += '\n';
  }
  for (std::size_t s = 0; s < segments.size(); ++s) {
    for (int end : segments[s])
      if (end < 0 || end >= points.rows())
        throw InvalidInput("cannot write " + path.string() + ": segment " + std::to_string(s) + " has point index " +
                           std::to_string(end) + " out of range [0, " + std::to_string(points.rows()) + ")");
    out += "l ";
    detail::append_number(out, segments[s][0] + 1);
    out += ' ';
    detail::append_number(out, segments[s][1] + 1);
    out += '\n';
  }
  write_text_file_atomically(path, out);
}

void write_text_file_atomically(const fs::path& path, const std::string& text) {
  if (path.filename().empty()) fail_write(path, "not a file name");
  fs::path temporary;
  const int fd = create_temporary_beside(path, temporary);
  for (std::size_t written = 0; written < text.size();) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) discard_temporary(fd, temporary, path, n < 0 ? std::strerror(errno) : "nothing written");
    written += static_cast<std::size_t>(n);
  }
  if (::close(fd) != 0) discard_temporary(-1, temporary, path, std::strerror(errno));
  std::error_code ec;
  fs::rename(temporary, path, ec);  // atomic: readers see the old file or the new one
  if (ec) discard_temporary(-1, temporary, path, ec.message());
}

bool same_file(const fs::path& a, const fs::path& b) {
  std::error_code ec_a, ec_b;
  if (fs::exists(a, ec_a) && fs::exists(b, ec_b)) return fs::equivalent(a, b, ec_a);
  const fs::path ca = fs::weakly_canonical(fs::absolute(a), ec_a), cb = fs::weakly_canonical(fs::absolute(b), ec_b);
  return !ec_a && !ec_b && ca == cb;
}

std::string lowercase_extension(const fs::path& path) {
  std::string extension = path.extension().string();
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return extension;
}

}  // namespace skelarap
