#pragma once
/// \file io_common.h
/// Building blocks shared by the mesh readers and writers (src/io*.cpp): the file
/// is read into memory once, then parsed by a line/token reader or a bounds-checked
/// binary reader. Both report errors as InvalidInput prefixed with their position,
/// "<file>:<line>: ..." or "<file>: byte <offset> (<element> <index>): ...", so
/// every reader names the file and the place at fault the same way.

#include <skelarap/io.h>

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace skelarap::detail {

/// The whole file. Throws IoError naming the path when it is missing or unreadable.
std::string read_file_contents(const std::filesystem::path& path);


/// Whether write_text_file_atomically writes `path` in place: a character device or a pipe
/// (/dev/null, a FIFO, a link to one), which a rename would replace.
bool written_in_place(const std::filesystem::path& path);

/// The folder `path` is in ("." for a bare file name).
std::filesystem::path folder_of(const std::filesystem::path& path);

/// Makes something new beside `path` under a fresh hidden name ".<file name><tag><random>",
/// named after the target for whoever finds a leftover (its start only, when the whole
/// would be longer than the folder's names may be): `try_create(candidate)` returns
/// true when it created it, false when the name was taken (the next one is tried), and
/// throws for any other failure. Returns the name it made; IoError after 100 taken names.
std::filesystem::path create_beside(const std::filesystem::path& path, const char* tag,
                                    const std::function<bool(const std::filesystem::path&)>& try_create);

/// `token` for an error message: in quotes, shortened, non-printable bytes as '?'
/// (the input may be arbitrary bytes).
std::string quoted(std::string_view token);

/// A whole token as a number (std::from_chars; a leading '+' is accepted). nullopt when
/// the token is not a number or is out of range. "nan"/"inf" parse: callers check finiteness.
std::optional<double> parse_double(std::string_view token);
std::optional<long long> parse_integer(std::string_view token);

/// Appends the shortest decimal text that reads back to exactly `value`.
void append_number(std::string& out, double value);
void append_number(std::string& out, long long value);
inline void append_number(std::string& out, int value) { append_number(out, static_cast<long long>(value)); }

/// For the writers: throws InvalidInput "<what> <index> has a non-finite coordinate (x, y, z)"
/// unless `v` is finite. No format's reader takes NaN or infinity back.
void require_finite(const std::string& what, std::size_t index, const Eigen::Vector3d& v);

/// A normal's direction as a unit vector, so that turning it cannot overflow (a normal of
/// 1.7e308 per axis was written turned as `vn 1.7e+308 5.98e+292 inf`). Zero stays zero;
/// a non-finite one stays as it is.
Eigen::Vector3d unit_direction(const Eigen::Vector3d& normal);

/// Throws InvalidInput "<file>:<line>: message" (for checks made after the line was read).
[[noreturn]] void fail_at_line(const std::filesystem::path& path, std::size_t line, const std::string& message);

/// Appends `value` in little-endian byte order (binary PLY and STL).
template <class T>
void append_little_endian(std::string& out, T value) {
  static_assert(std::is_arithmetic_v<T>);
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(bytes, bytes + sizeof(T));
  out.append(bytes, sizeof(T));
}

/// Something that can say where in the input the parser is, to prefix messages.
class InputPosition {
 public:
  virtual ~InputPosition() = default;
  /// "<file>:<line>" or "<file>: byte <offset> (<element> <index>)".
  virtual std::string where() const = 0;
  [[noreturn]] void fail(const std::string& message) const;
  /// Adds "<where>: message" to `file.warnings`.
  void warn(MeshFile& file, const std::string& message) const;
};

/// 3 when `text` starts with a UTF-8 byte order mark (EF BB BF, which Windows editors
/// put first), else 0: the text readers skip it, or its bytes would be the first token.
std::size_t utf8_bom_length(std::string_view text);

/// Reads text line by line, and tokens (separated by blanks) within a line. Lines end
/// at '\n'; a trailing '\r' is dropped, and so is everything from `comment` on. A
/// leading UTF-8 byte order mark is skipped (offsets still count it).
class TextReader : public InputPosition {
 public:
  TextReader(std::string_view text, const std::filesystem::path& path, char comment = '\0');

  /// Moves to the next line. False at the end of the text.
  bool next_line();
  /// Moves to the next line that has a token. False at the end of the text.
  bool next_nonblank_line();
  /// Next token of the current line; empty at the end of the line.
  std::string_view token();
  /// Next token, moving on to the following lines as needed; empty at the end of the text.
  std::string_view token_across_lines();
  /// Whether the current line has another token (does not consume it).
  bool line_has_token();
  /// The unread rest of the current line.
  std::string_view rest_of_line() const { return rest_; }

  /// Next token of the line as a number; fails naming `what` when missing or malformed.
  double read_double(std::string_view what);
  /// Same, but a finite number (coordinates).
  double read_finite_double(std::string_view what);
  long long read_integer(std::string_view what);

  std::size_t line_number() const { return line_number_; }
  /// Byte offset where the next line starts (where binary data follows a text header).
  std::size_t next_line_offset() const { return next_; }
  bool at_end() const { return next_ >= text_.size(); }
  std::size_t size() const { return text_.size(); }

  std::string where() const override;

 private:
  std::string_view text_;
  std::string path_;
  char comment_;
  std::size_t next_ = 0;  // start of the next line
  std::size_t line_number_ = 0;
  std::string_view rest_;  // unread part of the current line
};

/// Reads fixed-size values from binary data, failing (not reading past the end) with
/// the byte offset and the current element when the data is truncated.
class BinaryReader : public InputPosition {
 public:
  BinaryReader(std::string_view data, std::size_t offset, const std::filesystem::path& path,
               bool big_endian);

  std::size_t offset() const { return offset_; }
  std::size_t remaining() const { return data_.size() - offset_; }

  /// Names the element being read in messages, e.g. ("face", 12).
  void set_element(const char* name, std::size_t index) {
    element_ = name;
    element_index_ = index;
  }

  template <class T>
  T read() {
    static_assert(std::is_arithmetic_v<T>);
    require(sizeof(T));
    unsigned char bytes[sizeof(T)];
    std::memcpy(bytes, data_.data() + offset_, sizeof(T));
    if (swap_)
      for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(bytes[i], bytes[sizeof(T) - 1 - i]);
    offset_ += sizeof(T);
    T value;
    std::memcpy(&value, bytes, sizeof(T));
    return value;
  }
  void skip(std::size_t bytes) {
    require(bytes);
    offset_ += bytes;
  }
  /// Fails unless `bytes` more bytes are available.
  void require(std::size_t bytes) const;

  std::string where() const override;

 private:
  std::string_view data_;
  std::string path_;
  std::size_t offset_;
  bool swap_;
  const char* element_ = nullptr;
  std::size_t element_index_ = 0;
};

/// Reserve for a count read from a header, capped by what the file could hold so that a
/// corrupt header cannot trigger a huge allocation; the parse then fails normally.
template <class T>
void reserve_capped(std::vector<T>& v, std::size_t declared, std::size_t max_possible) {
  v.reserve(std::min(declared, max_possible));
}

/// The faces add_polygon dropped, for one warning per file (a mesh from a careless
/// exporter may have thousands of them) naming how many and where the first was.
struct DroppedFaces {
  std::size_t count = 0;
  std::string first;  ///< InputPosition::where() of the first one
};

/// The repeated-vertex rule of every reader (OBJ, OFF, PLY, STL, scenes): repeated
/// consecutive corners (cyclically, e.g. `f 1 2 2 3`) are collapsed with a warning;
/// a face left with fewer than 3 distinct corners (`f 1 1 2`, or an STL triangle whose
/// corners weld together) has no area and no topology and is dropped, counted in
/// `dropped`; a face in which a vertex still occurs twice (e.g. `f 1 2 1 3`, not a
/// simple polygon) is an error. Collapsing the per-corner attribute lists (`texcoords`,
/// `normals`, may be null) follows the corners.
/// Kept faces are appended to `file.polygons` (and the attribute lists, when given, to
/// `file.polygon_texcoords` / `polygon_normals`); `where` names the face in messages.
/// Returns whether the face was kept.
bool add_polygon(MeshFile& file, std::vector<int>& corners, std::vector<int>* texcoords,
                 std::vector<int>* normals, const InputPosition& where, DroppedFaces& dropped);

/// Completes a parsed file: stores the positions (x y z per vertex), warns of the
/// dropped faces, fails for an empty mesh, fan-triangulates the polygons (filling
/// mesh.F and triangle_polygon), and runs validate_mesh as a last safety net.
MeshFile finish_mesh(MeshFile file, const std::vector<double>& xyz, const std::filesystem::path& path,
                     const DroppedFaces& dropped);

using Polygons = std::vector<std::vector<int>>;

/// Per vertex, the rotation that best maps its rest one-ring edges onto the deformed
/// ones (the ARAP local step with uniform weights): normals and tangents written with
/// deformed positions turn by it. Identity for every vertex when `deformed` equals the
/// rest positions bitwise, so that writing unchanged positions changes nothing.
std::vector<Eigen::Matrix3d> fitted_vertex_rotations(const Mesh& rest, const Eigen::MatrixX3d& deformed);

/// Each triangle as a polygon (to write a MeshFile or Mesh that has no polygon list).
Polygons triangles_as_polygons(const Eigen::MatrixX3i& F);

/// How a format stores a coordinate: as a float (STL, glTF, GLB, COLLADA), or as a
/// float printed with 6 decimal places (assimp 5.2's ASCII FBX and X3D writers, printf's
/// "%f": steps of 1e-6 whatever the size, so a mesh of size 1e-6 collapses to a point).
enum class StoredCoordinates { float32, float32_six_decimals };

/// For the writers of single-precision formats (STL, the scenes): throws InvalidInput
/// "<format>: ..." for positions that the format cannot keep, so that nothing is written:
/// a coordinate beyond the float range (it would be written as infinity), or triangles
/// (the polygons' fans) whose shape rounding to float destroys (collapsed, flattened or
/// turned over) while they are no slivers in double precision (detail far finer than the distance from the origin, e.g.
/// unit-size triangles at 1e12, or coordinates below the smallest float): a reader drops
/// them, or finds no faces at all. With StoredCoordinates::float32_six_decimals the
/// rounding is the printed one (a mesh too small for 6 decimals). The message names the
/// first vertex at fault (as `vertex_names[row]` when given) or the number of such
/// triangles and the first, and the formats that keep more.
void require_single_precision(const std::string& format, const Polygons& polygons, const Eigen::MatrixX3d& V,
                              const std::vector<int>* vertex_names = nullptr,
                              StoredCoordinates stored = StoredCoordinates::float32);

// --- the formats (src/io_obj.cpp, io_off.cpp, io_ply.cpp, io_stl.cpp) --------------------
// Readers parse the whole file contents; writers return the file contents, which the
// caller writes atomically. Writers get checked input (indices in range, V finite).

MeshFile read_obj(std::string_view data, const std::filesystem::path& path);
MeshFile read_off(std::string_view data, const std::filesystem::path& path);
MeshFile read_ply(std::string_view data, const std::filesystem::path& path);
MeshFile read_stl(std::string_view data, const std::filesystem::path& path);

/// OBJ keeps `file`'s texture coordinates, normals and verbatim lines; the faces are
/// `polygons`.
std::string format_obj(const MeshFile& file, const Polygons& polygons, const Eigen::MatrixX3d& V);
std::string format_off(const Polygons& polygons, const Eigen::MatrixX3d& V);
std::string format_ply(const Polygons& polygons, const Eigen::MatrixX3d& V);
std::string format_stl(const Polygons& polygons, const Eigen::MatrixX3d& V);

// --- scene formats through assimp (src/io_scene.cpp) --------------------------------------

/// Whether assimp reads files with this (lowercase, with the dot) extension. False in a
/// build without assimp.
bool is_scene_extension(const std::string& extension);
/// ".gltf, .glb, …": the scene formats skelarap writes.
std::string scene_writer_extensions();
/// Throws InvalidInput naming `path` unless skelarap writes its scene format.
void check_scene_output_name(const std::filesystem::path& path);
/// The files that assimp's exporter for `path`'s format writes beside it when it writes
/// `file`'s scene (or a scene of one mesh, for a file without one): see
/// files_written_by_write_mesh.
std::vector<std::filesystem::path> scene_companions(const std::filesystem::path& path, const MeshFile& file);
MeshFile read_scene(const std::filesystem::path& path);
/// Writes `file`'s scene with the positions V (a scene of one mesh with `polygons` when
/// `file` has none), atomically: the exporter's files (a .gltf and its .bin) are made in
/// a fresh folder beside `path` and renamed into place, all of them or none. Refuses
/// positions that single precision cannot hold (require_single_precision) before writing
/// anything; its InvalidInput messages leave naming the file to the caller, as the
/// formatters' do.
void write_scene(const std::filesystem::path& path, const MeshFile& file, const Polygons& polygons,
                 const Eigen::MatrixX3d& V);

}  // namespace skelarap::detail
