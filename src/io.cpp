// Format dispatch, input checks before writing, and atomic writes. The formats
// themselves are in io_obj.cpp, io_off.cpp, io_ply.cpp and io_stl.cpp, and the scene
// formats of assimp in io_scene.cpp.

#include <skelarap/errors.h>
#include <skelarap/io.h>

#include "detail/io_common.h"
#include "detail/json_util.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <sstream>
#include <tuple>

namespace skelarap {

namespace fs = std::filesystem;
using detail::Polygons;

namespace {

std::optional<MeshFormat> format_of_extension(const std::string& extension) {
  if (extension == ".obj") return MeshFormat::Obj;
  if (extension == ".off") return MeshFormat::Off;
  if (extension == ".ply") return MeshFormat::Ply;
  if (extension == ".stl") return MeshFormat::Stl;
  if (detail::is_scene_extension(extension)) return MeshFormat::Scene;
  return std::nullopt;
}

}  // namespace

MeshFormat mesh_format_from_path(const fs::path& path) {
  if (const std::optional<MeshFormat> format = format_of_extension(lowercase_extension(path))) return *format;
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

/// What is at a path that is written to, following links.
enum class Target { Nothing, File, InPlace, Folder, BlockDevice, Socket };

Target target_at(const fs::path& path) {
  struct stat status {};
  if (::stat(path.c_str(), &status) != 0) return Target::Nothing;  // (or a dangling link, replaced as a file is)
  if (S_ISREG(status.st_mode)) return Target::File;
  if (S_ISCHR(status.st_mode) || S_ISFIFO(status.st_mode)) return Target::InPlace;
  if (S_ISDIR(status.st_mode)) return Target::Folder;
  return S_ISBLK(status.st_mode) ? Target::BlockDevice : Target::Socket;
}

/// Why no file can be written at `path`, for check_output_path and the writers: `text`
/// says it of the path itself ("a folder", after "<path> is") or of its folder.
struct OutputProblem {
  bool of_the_path = false;
  std::string text;
};

std::optional<OutputProblem> output_problem(const fs::path& path) {
  switch (target_at(path)) {
    case Target::Folder: return OutputProblem{true, "a folder"};
    case Target::BlockDevice: return OutputProblem{true, "a block device, not a file"};
    case Target::Socket: return OutputProblem{true, "a socket, not a file"};
    case Target::InPlace: return std::nullopt;  // written in place: its folder does not matter
    case Target::Nothing:
    case Target::File: break;
  }
  std::error_code error;
  const fs::path parent = fs::absolute(path, error).parent_path();
  if (error) return OutputProblem{false, error.message()};
  if (fs::exists(parent, error) && !fs::is_directory(parent, error)) return OutputProblem{false, parent.string() + " is not a folder"};
  if (!fs::is_directory(parent, error)) return OutputProblem{false, "the folder " + parent.string() + " does not exist"};
  if (::access(parent.c_str(), W_OK) != 0) return OutputProblem{false, "the folder " + parent.string() + " is not writable"};
  const long name_max = ::pathconf(parent.c_str(), _PC_NAME_MAX);
  const std::size_t length = path.filename().string().size();
  if (name_max > 0 && length > static_cast<std::size_t>(name_max))
    return OutputProblem{false, "the name is " + std::to_string(length) + " bytes long, and the folder " + parent.string() +
                                    " takes at most " + std::to_string(name_max)};
  return std::nullopt;
}

}  // namespace

bool detail::written_in_place(const fs::path& path) { return target_at(path) == Target::InPlace; }

namespace {

/// Throws the writers' IoError when no file can be written at `path`.
void require_output_path(const fs::path& path) {
  if (const std::optional<OutputProblem> problem = output_problem(path))
    fail_write(path, problem->of_the_path ? "it is " + problem->text : problem->text);
}

void check_finite(const fs::path& path, const Eigen::MatrixX3d& V) {
  const std::string vertex = "cannot write " + path.string() + ": vertex";
  for (Eigen::Index v = 0; v < V.rows(); ++v) detail::require_finite(vertex, static_cast<std::size_t>(v), V.row(v).transpose());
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
  check_mesh_output_name(path);
  const MeshFormat format = mesh_format_from_path(path);
  check_finite(path, V);
  check_faces(path, polygons, V.rows());
  require_output_path(path);  // before the formatting's work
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

/// Writes all of `text` to `fd`; 0, or the errno of the write that failed.
int write_all(int fd, const std::string& text) {
  for (std::size_t written = 0; written < text.size();) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno;
    if (n == 0) return EIO;
    written += static_cast<std::size_t>(n);
  }
  return 0;
}

/// A character device or a pipe: written as it is (a rename would replace the device).
void write_in_place(const fs::path& path, const std::string& text) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) fail_write(path, std::strerror(errno));
  int error = write_all(fd, text);
  if (::close(fd) != 0 && error == 0) error = errno;
  if (error != 0) fail_write(path, std::strerror(error));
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

OrientedFaces orient_mesh_file(MeshFile& file) {
  if (file.scene)
    throw InvalidInput(file.source.string() + ": a scene's meshes are written with their faces as read, so they cannot be " +
                       "reoriented; convert it to OBJ, PLY or OFF first, and orient that");
  OrientedFaces oriented = orient_faces(file.mesh);
  const size_t polygons = file.polygons.size();
  std::vector<int> turned(polygons, 0), triangles(polygons, 0);
  for (size_t f = 0; f < file.triangle_polygon.size(); ++f) {
    ++triangles[static_cast<size_t>(file.triangle_polygon[f])];
    turned[static_cast<size_t>(file.triangle_polygon[f])] += oriented.reversed[f];
  }
  // (first corner kept: the fan from it is the same triangles, each turned)
  const auto turn = [](std::vector<int>& corners) {
    if (corners.size() > 2) std::reverse(corners.begin() + 1, corners.end());
  };
  bool turned_normals = false;
  std::vector<char> polygon_turned(polygons, 0);
  for (size_t p = 0; p < polygons; ++p) {
    if (!(2 * turned[p] > triangles[p])) continue;
    polygon_turned[p] = 1;
    turn(file.polygons[p]);
    if (p < file.polygon_texcoords.size()) turn(file.polygon_texcoords[p]);
    if (p < file.polygon_normals.size() && !file.polygon_normals[p].empty()) {
      turn(file.polygon_normals[p]);
      turned_normals = turned_normals || std::any_of(file.polygon_normals[p].begin(), file.polygon_normals[p].end(), [](int n) { return n >= 0; });
    }
  }
  // The triangles follow their polygon (a polygon folded over itself could have split).
  oriented.reversed_count = 0;
  for (size_t f = 0; f < file.triangle_polygon.size(); ++f) {
    const bool reversed = polygon_turned[static_cast<size_t>(file.triangle_polygon[f])];
    Eigen::Index row = static_cast<Eigen::Index>(f);
    oriented.F.row(row) = file.mesh.F.row(row);
    if (reversed) std::swap(oriented.F(row, 1), oriented.F(row, 2));
    oriented.reversed[f] = reversed;
    oriented.reversed_count += reversed;
  }
  file.mesh.F = oriented.F;
  if (turned_normals)
    oriented.notes.push_back("the file's normals (vn) are kept as read: those of the turned faces may point inward");
  return oriented;
}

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
  if (!is_line_set_name(path))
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
  require_output_path(path);
  if (target_at(path) == Target::InPlace) return write_in_place(path, text);
  fs::path temporary;
  const int fd = create_temporary_beside(path, temporary);
  if (const int error = write_all(fd, text); error != 0) discard_temporary(fd, temporary, path, std::strerror(error));
  // On the disk before the rename, so that the name never shows a file that a crash left
  // empty; a full disk or a failing device may only say so here.
  if (::fsync(fd) != 0) discard_temporary(fd, temporary, path, std::strerror(errno));
  if (::close(fd) != 0) discard_temporary(-1, temporary, path, std::strerror(errno));
  std::error_code ec;
  fs::rename(temporary, path, ec);  // atomic: readers see the old file or the new one
  if (ec) discard_temporary(-1, temporary, path, ec.message());
}

std::string read_text_input(const fs::path& path) {
  std::string text = detail::read_text_file(path);
  text.erase(0, detail::utf8_bom_length(text));
  return text;
}

// OBJ text under another format's name would mislead its readers.
bool is_line_set_name(const fs::path& path) { return lowercase_extension(path) == ".obj"; }

namespace {

// An output written in one format is named for it (`named_for_it`).
void check_output_name(const fs::path& path, const std::string& what, bool named_for_it, const char* format,
                       const char* extension) {
  if (path.empty() || named_for_it) return;
  throw InvalidInput(what + " " + path.string() + ": it is written as " + format + ", so its name must end in " + extension);
}

}  // namespace

void check_json_output_name(const fs::path& path, const std::string& what) {
  // A device or a pipe (--report /dev/stdout, /dev/null) is no file of another format to replace.
  check_output_name(path, what, target_at(path) == Target::InPlace || lowercase_extension(path) == ".json", "JSON", ".json");
}

void check_line_set_output_name(const fs::path& path, const std::string& what) {
  check_output_name(path, what, is_line_set_name(path), "an OBJ line set", ".obj");
}

void check_mesh_output_name(const fs::path& path) {
  const std::optional<MeshFormat> format = format_of_extension(lowercase_extension(path));
  std::error_code ec;
  if (!format && fs::is_directory(path, ec))  // (-o out/: "unknown mesh format ''" said less)
    throw InvalidInput("cannot write " + path.string() + ": it is a folder; give the file's name in it (" +
                       (path / "bent.obj").string() + ")");
  if (!format)
    throw InvalidInput("cannot write " + path.string() + ": unknown mesh format " +
                       detail::quoted(path.extension().string()) + " (skelarap writes .obj, .off, .ply, .stl" +
                       (have_scene_formats() ? " and the scene formats " + detail::scene_writer_extensions()
                                             : "; this build has no assimp for scene formats") +
                       ")");
  if (*format == MeshFormat::Scene) detail::check_scene_output_name(path);
}

namespace {

/// The JSON of a glTF file: the whole .gltf, or a .glb's first chunk. Null when it is
/// not there or not JSON (read_mesh says why).
nlohmann::json gltf_json(const fs::path& path, const std::string& extension) {
  std::ifstream in(path, std::ios::binary);
  std::string text;
  if (extension == ".gltf") {
    text.assign(std::istreambuf_iterator<char>(in), {});
  } else {  // GLB: a 12-byte header, then chunks of (length, type, data), the JSON first
    char header[20];
    if (!in.read(header, sizeof header) || std::memcmp(header, "glTF", 4) != 0 || std::memcmp(header + 16, "JSON", 4) != 0)
      return nullptr;
    std::uint32_t length = 0;
    std::memcpy(&length, header + 12, sizeof length);  // little-endian, as the machines here
    text.resize(std::min<std::size_t>(length, 1u << 28));
    if (!in.read(text.data(), static_cast<std::streamsize>(text.size()))) return nullptr;
  }
  return nlohmann::json::parse(text, nullptr, false);  // a discarded value when malformed
}

}  // namespace

std::vector<fs::path> files_read_by_read_mesh(const fs::path& path) {
  std::vector<fs::path> files = {path};
  const std::string extension = lowercase_extension(path);
  if (extension != ".gltf" && extension != ".glb") return files;
  const nlohmann::json gltf = gltf_json(path, extension);
  if (!gltf.is_object()) return files;
  // assimp opens "<folder of path>/<uri>" as written, without decoding %-escapes.
  const std::string folder = path.has_parent_path() ? path.parent_path().string() + "/" : "";
  for (const char* list : {"buffers", "images"}) {
    const auto it = gltf.find(list);
    if (it == gltf.end() || !it->is_array()) continue;
    for (const nlohmann::json& entry : *it) {
      if (!entry.is_object() || !entry.contains("uri") || !entry["uri"].is_string()) continue;
      const std::string& uri = entry["uri"].get_ref<const std::string&>();
      if (!uri.empty() && uri.rfind("data:", 0) != 0) files.push_back(folder + uri);
    }
  }
  return files;
}

std::vector<fs::path> files_written_by_write_mesh(const fs::path& path, const MeshFile& file) {
  std::vector<fs::path> files = {path};
  if (format_of_extension(lowercase_extension(path)) == MeshFormat::Scene)
    for (fs::path& companion : detail::scene_companions(path, file)) files.push_back(std::move(companion));
  return files;
}

// --- a front end's checks before the work ------------------------------------------------

std::string RunFile::as_output() const {
  return comes_with.empty() ? what + " " + path.string()
                            : path.string() + " (written with the " + what + " " + comes_with.string() + ")";
}

std::string RunFile::as_input() const {
  return comes_with.empty() ? "the " + what + " " + path.string() : "a file that the " + what + " " + comes_with.string() + " reads";
}

namespace {

/// `files` (the main one first) in the role `what`, the others as its companions.
std::vector<RunFile> with_companions(const fs::path& path, const std::string& what, const std::vector<fs::path>& files) {
  std::vector<RunFile> all;
  if (path.empty()) return all;
  for (std::size_t k = 0; k < files.size(); ++k) all.push_back({files[k], what, k == 0 ? fs::path() : path});
  return all;
}

}  // namespace

std::vector<RunFile> mesh_input_files(const fs::path& path, const std::string& what) {
  return with_companions(path, what, path.empty() ? std::vector<fs::path>{} : files_read_by_read_mesh(path));
}

std::vector<RunFile> mesh_output_files(const fs::path& path, const std::string& what, const MeshFile& file) {
  return with_companions(path, what, path.empty() ? std::vector<fs::path>{} : files_written_by_write_mesh(path, file));
}

void check_output_path(const RunFile& out) {
  const std::optional<OutputProblem> problem = output_problem(out.path);
  if (!problem) return;
  if (!problem->of_the_path) throw IoError(out.as_output() + ": " + problem->text);
  throw IoError(out.as_output() + " is " + problem->text + (target_at(out.path) == Target::Folder ? ": give a file name" : ""));
}

namespace {
/// A file's identity, as one key: two paths are one file when their keys are equal (an
/// existing file by its device and inode, another by its weakly canonical path; one that
/// cannot be resolved, told apart by `unique`, is no other's). By key, the check of a run's files is a sort,
/// not every pair: 1,200 frames of --frames took 44 s of path resolving before any work.
using FileKey = std::tuple<int, dev_t, ino_t, std::string>;
FileKey file_key(const fs::path& path, std::size_t unique) {
  struct stat s {};
  if (::stat(path.c_str(), &s) == 0) return {0, s.st_dev, s.st_ino, {}};
  std::error_code error;
  const fs::path canonical = fs::weakly_canonical(fs::absolute(path), error);
  if (error) return {2, 0, static_cast<ino_t>(unique), {}};
  return {1, 0, 0, canonical.string()};
}
}  // namespace

bool same_file(const fs::path& a, const fs::path& b) { return file_key(a, 0) == file_key(b, 1); }

void check_run_files(const std::vector<RunFile>& inputs, const std::vector<RunFile>& outputs) {
  std::map<FileKey, std::size_t> input_at, output_at;  // each key's first file
  for (std::size_t k = 0; k < inputs.size(); ++k)
    if (!inputs[k].path.empty()) input_at.emplace(file_key(inputs[k].path, k), k);
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const RunFile& out = outputs[i];
    if (out.path.empty()) continue;
    check_output_path(out);
    const FileKey key = file_key(out.path, inputs.size() + i);
    if (const auto in = input_at.find(key); in != input_at.end())
      throw InvalidInput(out.as_output() + " is " + inputs[in->second].as_input() +
                         ": an output may not replace an input; give another file name");
    if (const auto earlier = output_at.find(key); earlier != output_at.end()) {
      const RunFile& other = outputs[earlier->second];
      throw InvalidInput(out.as_output() + " is also " +
                         (other.comes_with.empty() ? "the " + other.what + " " + other.path.string()
                                                   : "written with the " + other.what + " " + other.comes_with.string()) +
                         ": one would replace the other; give two file names");
    }
    output_at.emplace(key, i);
  }
}

// --- all or nothing -----------------------------------------------------------------------

namespace {

/// A hidden second name for the file at `path`, beside it, that keeps its contents when
/// `path` is replaced: a hard link (nothing is copied), or a copy where the file system
/// has no links. linkat without AT_SYMLINK_FOLLOW: a symbolic link is kept as a link.
fs::path keep_aside(const fs::path& path) {
  return detail::create_beside(path, ".keep-", [&](const fs::path& candidate) {
    if (::linkat(AT_FDCWD, path.c_str(), AT_FDCWD, candidate.c_str(), 0) == 0) return true;
    if (errno == EEXIST) return false;
    std::error_code error;
    if (fs::is_symlink(fs::symlink_status(path, error)))
      fs::copy_symlink(path, candidate, error);
    else
      fs::copy_file(path, candidate, error);  // never over an existing file
    if (!error) return true;
    if (error == std::errc::file_exists) return false;
    fail_write(path, "cannot keep the file that is there for a rollback (" + error.message() + ")");
  });
}

/// Whether `a` and `b` are two names of one file (links not followed): rename(2) of one
/// onto the other does nothing and succeeds, so it cannot take the kept name away.
bool same_inode(const fs::path& a, const fs::path& b) {
  struct stat sa {}, sb {};
  return ::lstat(a.c_str(), &sa) == 0 && ::lstat(b.c_str(), &sb) == 0 && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

}  // namespace

const fs::path& OutputTransaction::will_write(const fs::path& path) {
  std::error_code error;
  switch (target_at(path)) {
    case Target::Folder: fail_write(path, "it is a folder");
    case Target::BlockDevice: fail_write(path, "it is a block device, not a file");
    case Target::Socket: fail_write(path, "it is a socket, not a file");
    case Target::InPlace: kept_.push_back({path, fs::path(), true}); return path;  // written in place, not taken back
    case Target::Nothing:
    case Target::File: break;
  }
  // Named again (a script that saves one file twice): what was there before the first
  // write is kept already, and is what a rollback puts back. (By name: another name of the
  // file, a hard link, is kept on its own.)
  const fs::path name = fs::absolute(path, error).lexically_normal();
  for (const Kept& k : kept_)
    if (!error && fs::absolute(k.path, error).lexically_normal() == name) return path;
  error.clear();
  const fs::file_status status = fs::symlink_status(path, error);
  if (error && error != std::errc::no_such_file_or_directory) fail_write(path, error.message());
  kept_.push_back({path, fs::exists(status) ? keep_aside(path) : fs::path()});
  return path;
}

void OutputTransaction::will_write(const std::vector<fs::path>& paths) {
  for (const fs::path& path : paths) will_write(path);
}

void OutputTransaction::create_folders(const fs::path& folder) {
  std::vector<fs::path> missing;  // deepest first
  for (fs::path p = fs::absolute(folder); p.has_relative_path() && !fs::exists(p); p = p.parent_path())
    missing.push_back(p);
  std::error_code error;
  fs::create_directories(folder, error);
  if (error) throw IoError("cannot create the folder " + folder.string() + ": " + error.message());
  created_folders_.insert(created_folders_.end(), missing.rbegin(), missing.rend());
}

void OutputTransaction::commit() {
  for (const Kept& k : kept_)
    if (!k.copy.empty()) ::unlink(k.copy.c_str());
  kept_.clear();
  created_folders_.clear();
  committed_ = true;
}

OutputTransaction::~OutputTransaction() {
  if (!committed_) roll_back();
}

bool OutputTransaction::roll_back() {
  bool took_back = false;
  // Best effort, in reverse order: a copy that cannot be put back stays beside the file,
  // under its hidden name, rather than being lost.
  for (auto k = kept_.rbegin(); k != kept_.rend(); ++k) {
    if (k->in_place) continue;
    if (k->copy.empty())
      took_back |= ::unlink(k->path.c_str()) == 0;  // (no file: its write failed before the rename)
    else if (same_inode(k->copy, k->path))
      ::unlink(k->copy.c_str());  // never replaced (its write failed): the hard link only has to go
    else
      took_back |= ::rename(k->copy.c_str(), k->path.c_str()) == 0;
  }
  for (auto f = created_folders_.rbegin(); f != created_folders_.rend(); ++f) took_back |= ::rmdir(f->c_str()) == 0;
  kept_.clear();
  created_folders_.clear();
  committed_ = true;  // (done: the destructor has nothing left to do)
  return took_back;
}

namespace {

/// The length of the well-formed UTF-8 sequence at text[i] (Unicode's table 3-7: no
/// overlong forms, no surrogates, nothing above U+10FFFF); 0 when there is none.
std::size_t utf8_sequence_length(std::string_view text, std::size_t i) {
  const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(text[k]); };
  const unsigned char lead = byte(i);
  if (lead < 0x80) return 1;
  std::size_t length = 0;
  unsigned char low = 0x80, high = 0xbf;  // the range of the second byte
  if (lead >= 0xc2 && lead <= 0xdf) length = 2;
  else if (lead >= 0xe0 && lead <= 0xef) length = 3, low = lead == 0xe0 ? 0xa0 : 0x80, high = lead == 0xed ? 0x9f : 0xbf;
  else if (lead >= 0xf0 && lead <= 0xf4) length = 4, low = lead == 0xf0 ? 0x90 : 0x80, high = lead == 0xf4 ? 0x8f : 0xbf;
  else return 0;
  if (i + length > text.size() || byte(i + 1) < low || byte(i + 1) > high) return 0;
  for (std::size_t k = 2; k < length; ++k)
    if (byte(i + k) < 0x80 || byte(i + k) > 0xbf) return 0;
  return length;
}

}  // namespace

std::string valid_utf8(std::string_view bytes) {
  std::string text;
  text.reserve(bytes.size());
  for (std::size_t i = 0; i < bytes.size();) {
    if (const std::size_t length = utf8_sequence_length(bytes, i); length > 0) {
      text.append(bytes.substr(i, length));
      i += length;
      continue;
    }
    char escaped[5];
    std::snprintf(escaped, sizeof escaped, "\\x%02x", static_cast<unsigned char>(bytes[i++]));
    text += escaped;
  }
  return text;
}

std::vector<std::string> valid_utf8(const std::vector<std::string>& texts) {
  std::vector<std::string> valid;
  valid.reserve(texts.size());
  for (const std::string& text : texts) valid.push_back(valid_utf8(text));
  return valid;
}

std::vector<std::string> write_mesh_notes(const fs::path& path, const MeshFile& file) {
  std::vector<std::string> notes;
  const std::string extension = lowercase_extension(path);
  if (!file.unkept.empty()) {
    std::string what;
    for (size_t k = 0; k < file.unkept.size(); ++k) what += (k ? "; " : "") + file.unkept[k];
    notes.push_back(path.string() + ": the " + what + " of " + file.source.string() +
                    " are not written (the writers keep positions and faces, and an OBJ file's own attributes)");
  }
  if (extension == ".dae" || extension == ".fbx") {
    // (Measured: the capsule of 434 vertices written to either and read back had 54 of
    // them under other numbers, each where the faces first use it.)
    const int n = file.mesh.vertex_count();
    std::vector<int> number(static_cast<size_t>(n), -1);
    int next = 0;
    const auto use = [&](int v) {
      if (v >= 0 && v < n && number[static_cast<size_t>(v)] < 0) number[static_cast<size_t>(v)] = next++;
    };
    if (!file.polygons.empty()) {
      for (const std::vector<int>& polygon : file.polygons)
        for (int v : polygon) use(v);
    } else {
      for (Eigen::Index f = 0; f < file.mesh.F.rows(); ++f)
        for (int c = 0; c < 3; ++c) use(file.mesh.F(f, c));
    }
    int moved = 0, first = -1;
    for (int v = 0; v < n; ++v)
      if (number[static_cast<size_t>(v)] != v && moved++ == 0) first = v;
    if (moved > 0) {
      std::ostringstream s;
      s << path.string() << ": " << (extension == ".dae" ? "COLLADA" : "FBX")
        << " is read back a vertex per face corner, welded in the order the faces first use them: " << moved
        << " of the " << n << " vertices come back under other numbers (the first, vertex " << first << ", as "
        << (number[static_cast<size_t>(first)] < 0 ? std::string("none: no face uses it")
                                                   : std::to_string(number[static_cast<size_t>(first)]))
        << "), so constraints that list this mesh's vertex numbers select other vertices there (boxes, spheres and "
           "bones do not depend on the numbering; .glb and .gltf keep it)";
      notes.push_back(s.str());
    }
  }
  if (extension == ".x3d" && !skin_weights(file).bones.empty())
    notes.push_back(path.string() + ": X3D keeps no skin: the rig's bones are not written (.glb, .gltf, .fbx and .dae "
                                    "keep them)");
  return notes;
}

std::string lowercase_extension(const fs::path& path) {
  std::string extension = path.extension().string();
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return extension;
}

}  // namespace skelarap
