#include "detail/io_common.h"
#include "detail/rotation.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <array>
#include <cfloat>
#include <random>
#include <sstream>
#include <cstdio>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <fstream>
#include <system_error>

#include <unistd.h>

namespace skelarap::detail {

std::string read_file_contents(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw IoError("cannot read " + path.string() + ": it is a folder");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open " + path.string() + ": " + std::generic_category().message(errno));
  std::string data;
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size > 0) {
    data.resize(static_cast<std::size_t>(size));
    in.seekg(0, std::ios::beg);
    in.read(data.data(), size);
  }
  if (!in) throw IoError("cannot read " + path.string());
  return data;
}

std::string quoted(std::string_view token) {
  constexpr std::size_t max_shown = 40;
  std::string out = "'";
  for (std::size_t i = 0; i < token.size() && i < max_shown; ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (token.size() > max_shown) out += "...";
  return out + "'";
}

namespace {
// from_chars takes no leading '+'; strip one, but not before another sign ("+-1").
bool strip_plus(std::string_view& token) {
  if (!token.empty() && token.front() == '+') {
    token.remove_prefix(1);
    if (!token.empty() && (token.front() == '+' || token.front() == '-')) return false;
  }
  return !token.empty();
}

template <class T>
std::optional<T> parse_whole(std::string_view token) {
  if (!strip_plus(token)) return std::nullopt;
  T value{};
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (ec != std::errc() || end != token.data() + token.size()) return std::nullopt;
  return value;
}
}  // namespace

std::optional<double> parse_double(std::string_view token) { return parse_whole<double>(token); }
std::optional<long long> parse_integer(std::string_view token) { return parse_whole<long long>(token); }

void append_number(std::string& out, double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  out.append(buffer, result.ptr);
}

void append_number(std::string& out, long long value) {
  char buffer[24];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  out.append(buffer, result.ptr);
}

// --- positions and messages ---------------------------------------------------------------

void require_finite(const std::string& what, std::size_t index, const Eigen::Vector3d& v) {
  if (v.allFinite()) return;
  std::ostringstream s;  // (std::to_string has no nan)
  s << what << " " << index << " has a non-finite coordinate (" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  throw InvalidInput(s.str());
}

Eigen::Vector3d unit_direction(const Eigen::Vector3d& normal) {
  // Over the largest coordinate first: Eigen's stableNormalized multiplies it back into
  // the norm, which overflowed for 1.7e308 per axis (and gave a zero vector).
  const double largest = normal.cwiseAbs().maxCoeff();
  if (!(largest > 0) || !std::isfinite(largest)) return normal;  // zero stays; NaN, inf: refused when written
  return (normal / largest).normalized();
}

void fail_at_line(const std::filesystem::path& path, std::size_t line, const std::string& message) {
  throw InvalidInput(path.string() + ":" + std::to_string(line) + ": " + message);
}

void InputPosition::fail(const std::string& message) const { throw InvalidInput(where() + ": " + message); }

void InputPosition::warn(MeshFile& file, const std::string& message) const {
  file.warnings.push_back(where() + ": " + message);
}

std::size_t utf8_bom_length(std::string_view text) { return text.starts_with("\xef\xbb\xbf") ? 3 : 0; }

TextReader::TextReader(std::string_view text, const std::filesystem::path& path, char comment)
    : text_(text), path_(path.string()), comment_(comment), next_(utf8_bom_length(text)) {}

bool TextReader::next_line() {
  if (next_ >= text_.size()) {
    rest_ = {};
    return false;
  }
  const std::size_t newline = text_.find('\n', next_);
  const std::size_t end = newline == std::string_view::npos ? text_.size() : newline;
  std::string_view line = text_.substr(next_, end - next_);
  next_ = newline == std::string_view::npos ? text_.size() : newline + 1;
  ++line_number_;
  if (comment_ != '\0') {
    const std::size_t comment = line.find(comment_);
    if (comment != std::string_view::npos) line = line.substr(0, comment);
  }
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  rest_ = line;
  return true;
}

bool TextReader::next_nonblank_line() {
  while (next_line())
    if (line_has_token()) return true;
  return false;
}

namespace {
bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }
}  // namespace

bool TextReader::line_has_token() {
  std::size_t i = 0;
  while (i < rest_.size() && is_blank(rest_[i])) ++i;
  rest_.remove_prefix(i);
  return !rest_.empty();
}

std::string_view TextReader::token() {
  if (!line_has_token()) return {};
  std::size_t end = 0;
  while (end < rest_.size() && !is_blank(rest_[end])) ++end;
  const std::string_view token = rest_.substr(0, end);
  rest_.remove_prefix(end);
  return token;
}

std::string_view TextReader::token_across_lines() {
  while (!line_has_token())
    if (!next_line()) return {};
  return token();
}

double TextReader::read_double(std::string_view what) {
  const std::string_view t = token();
  if (t.empty()) fail("missing " + std::string(what));
  const std::optional<double> value = parse_double(t);
  if (!value) fail("malformed number " + quoted(t) + " for " + std::string(what));
  return *value;
}

double TextReader::read_finite_double(std::string_view what) {
  const double value = read_double(what);
  if (!std::isfinite(value)) fail("non-finite " + std::string(what));
  return value;
}

long long TextReader::read_integer(std::string_view what) {
  const std::string_view t = token();
  if (t.empty()) fail("missing " + std::string(what));
  const std::optional<long long> value = parse_integer(t);
  if (!value) fail("malformed integer " + quoted(t) + " for " + std::string(what));
  return *value;
}

std::string TextReader::where() const { return path_ + ":" + std::to_string(line_number_); }

BinaryReader::BinaryReader(std::string_view data, std::size_t offset, const std::filesystem::path& path,
                           bool big_endian)
    : data_(data), path_(path.string()), offset_(std::min(offset, data.size())),
      swap_(big_endian != (std::endian::native == std::endian::big)) {}

void BinaryReader::require(std::size_t bytes) const {
  if (bytes > remaining())
    fail("unexpected end of file (truncated): " + std::to_string(bytes) + " more bytes needed, " +
         std::to_string(remaining()) + " left");
}

std::string BinaryReader::where() const {
  std::string s = path_ + ": byte " + std::to_string(offset_);
  if (element_ != nullptr) s += " (" + std::string(element_) + " " + std::to_string(element_index_) + ")";
  return s;
}

// --- polygons -------------------------------------------------------------------------

namespace {
// Removes entry i of each non-null per-corner list.
void erase_corner(std::size_t i, std::vector<int>& corners, std::vector<int>* texcoords,
                  std::vector<int>* normals) {
  corners.erase(corners.begin() + static_cast<std::ptrdiff_t>(i));
  if (texcoords != nullptr) texcoords->erase(texcoords->begin() + static_cast<std::ptrdiff_t>(i));
  if (normals != nullptr) normals->erase(normals->begin() + static_cast<std::ptrdiff_t>(i));
}
}  // namespace

bool add_polygon(MeshFile& file, std::vector<int>& corners, std::vector<int>* texcoords,
                 std::vector<int>* normals, const InputPosition& where, DroppedFaces& dropped) {
  if (corners.size() < 3)
    where.fail("face has " + std::to_string(corners.size()) + " vertices, at least 3 are needed");
  const std::size_t original_size = corners.size();
  for (std::size_t i = 0; i < corners.size() && corners.size() > 1;) {
    const std::size_t next = (i + 1) % corners.size();
    if (corners[i] == corners[next])
      erase_corner(next == 0 ? i : next, corners, texcoords, normals);  // keep the first corner
    else
      ++i;
  }
  if (corners.size() < 3) {
    if (dropped.count++ == 0) dropped.first = where.where();
    return false;
  }
  if (corners.size() > 3) {  // a triangle is simple once consecutive repeats are gone
    std::vector<int> sorted = corners;
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
      where.fail("face uses a vertex twice (not a simple polygon)");
  }
  if (corners.size() != original_size)
    where.warn(file, "face repeats consecutive vertices; collapsed from " + std::to_string(original_size) +
                         " to " + std::to_string(corners.size()) + " corners");
  file.polygons.push_back(corners);
  if (texcoords != nullptr) file.polygon_texcoords.push_back(*texcoords);
  if (normals != nullptr) file.polygon_normals.push_back(*normals);
  return true;
}

MeshFile finish_mesh(MeshFile file, const std::vector<double>& xyz, const std::filesystem::path& path,
                     const DroppedFaces& dropped) {
  const std::string dropped_note =
      dropped.count == 0 ? std::string()
                         : std::to_string(dropped.count) + (dropped.count == 1 ? " face" : " faces") +
                               " with fewer than 3 distinct vertices dropped (the first at " + dropped.first + ")";
  const std::size_t vertex_count = xyz.size() / 3;
  if (vertex_count == 0) throw InvalidInput(path.string() + ": the mesh has no vertices");
  if (file.polygons.empty())
    throw InvalidInput(path.string() + ": the mesh has no faces" + (dropped_note.empty() ? "" : ": " + dropped_note));
  if (!dropped_note.empty()) file.warnings.push_back(path.string() + ": " + dropped_note);
  file.mesh.V.resize(static_cast<Eigen::Index>(vertex_count), 3);
  for (std::size_t v = 0; v < vertex_count; ++v)
    for (int k = 0; k < 3; ++k) file.mesh.V(static_cast<Eigen::Index>(v), k) = xyz[3 * v + k];

  std::size_t triangle_count = 0;
  for (const auto& polygon : file.polygons) triangle_count += polygon.size() - 2;
  file.mesh.F.resize(static_cast<Eigen::Index>(triangle_count), 3);
  file.triangle_polygon.resize(triangle_count);
  Eigen::Index t = 0;
  for (std::size_t p = 0; p < file.polygons.size(); ++p) {
    const auto& polygon = file.polygons[p];
    for (std::size_t k = 1; k + 1 < polygon.size(); ++k, ++t) {  // fan from the first corner
      file.mesh.F.row(t) << polygon[0], polygon[k], polygon[k + 1];
      file.triangle_polygon[static_cast<std::size_t>(t)] = static_cast<int>(p);
    }
  }
  file.source = path;
  validate_mesh(file.mesh, path.string());
  return file;
}

std::filesystem::path folder_of(const std::filesystem::path& path) {
  return path.parent_path().empty() ? std::filesystem::path(".") : path.parent_path();
}

std::filesystem::path create_beside(const std::filesystem::path& path, const char* tag,
                                    const std::function<bool(const std::filesystem::path&)>& try_create) {
  const std::filesystem::path folder = folder_of(path);
  // The hidden name is longer than the file's own: a name that the folder just takes
  // (255 bytes, mostly) is cut short, still recognisable by its start.
  constexpr std::size_t suffix_length = 16;
  const long name_max = ::pathconf(folder.c_str(), _PC_NAME_MAX);
  const std::size_t limit = name_max > 0 ? static_cast<std::size_t>(name_max) : 255;
  const std::size_t reserved = std::strlen(tag) + suffix_length;
  std::string start = ".";
  start += path.filename().string();
  start.resize(std::min(start.size(), limit > reserved + 1 ? limit - reserved : 1));
  std::random_device seed;
  std::mt19937_64 random(seed());
  for (int attempt = 0; attempt < 100; ++attempt) {
    char suffix[suffix_length + 1];
    std::snprintf(suffix, sizeof suffix, "%016llx", static_cast<unsigned long long>(random()));
    std::string name = start;
    name += tag;
    name += suffix;
    const std::filesystem::path candidate = folder / name;
    if (try_create(candidate)) return candidate;
  }
  throw IoError("cannot write " + path.string() + ": cannot find a free temporary name beside it");
}

std::vector<Eigen::Matrix3d> fitted_vertex_rotations(const Mesh& rest, const Eigen::MatrixX3d& deformed) {
  const auto n = static_cast<std::size_t>(rest.V.rows());
  if (deformed.rows() != rest.V.rows() || deformed == rest.V) return std::vector<Eigen::Matrix3d>(n, Eigen::Matrix3d::Identity());
  std::vector<Eigen::Matrix3d> S(n, Eigen::Matrix3d::Zero());
  for (const Edge& e : unique_edges(rest.F)) {
    const Eigen::Vector3d r = rest.V.row(e[1]) - rest.V.row(e[0]);
    const Eigen::Vector3d d = deformed.row(e[1]) - deformed.row(e[0]);
    const Eigen::Matrix3d outer = r * d.transpose();
    S[static_cast<std::size_t>(e[0])] += outer;
    S[static_cast<std::size_t>(e[1])] += outer;
  }
  for (Eigen::Matrix3d& m : S) m = closest_rotation(m);
  return S;
}

Polygons triangles_as_polygons(const Eigen::MatrixX3i& F) {
  Polygons faces(static_cast<std::size_t>(F.rows()));
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    faces[static_cast<std::size_t>(f)] = {F(f, 0), F(f, 1), F(f, 2)};
  return faces;
}

namespace {
// Whether rounding the triangle's corners to floats (`stored`: V so rounded) changes its
// normal (its area, its orientation) by more than half: it collapses, turns over, or
// flattens (unit-size detail 1e12 from the origin along one axis flattens the mesh into a
// plane). Not for slivers thinner than floats resolve (height under 1e-6 of the longest
// edge, where rounding changes the normal by a tenth at most): their shape is not the
// format's doing.
bool loses_its_shape_in_floats(const Eigen::MatrixX3d& V, const Eigen::MatrixX3f& stored, const std::array<int, 3>& corner) {
  const Eigen::Vector3d a = V.row(corner[0]), b = V.row(corner[1]), c = V.row(corner[2]);
  // Over the largest coordinate of the edges, so at any size: about the height over the
  // longest edge, along the normal.
  const double largest = std::max({(b - a).cwiseAbs().maxCoeff(), (c - a).cwiseAbs().maxCoeff(), (c - b).cwiseAbs().maxCoeff()});
  if (!(largest > 0)) return false;
  const auto normal = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& r) -> Eigen::Vector3d {
    return ((q - p) / largest).cross((r - p) / largest);
  };
  const auto rounded = [&](int v) -> Eigen::Vector3d { return stored.row(v).cast<double>().transpose(); };
  const Eigen::Vector3d exact = normal(a, b, c);
  return exact.norm() > 1e-6 && (normal(rounded(corner[0]), rounded(corner[1]), rounded(corner[2])) - exact).norm() > 0.5 * exact.norm();
}
}  // namespace

namespace {
// A float as "%f" prints it (6 decimal places), read back as a float.
float printed_with_six_decimals(float x) {
  char text[64];  // "%f" of FLT_MAX: 39 digits, the sign, the point and 6 decimals
  const auto printed = std::to_chars(text, text + sizeof text, static_cast<double>(x), std::chars_format::fixed, 6);
  float back = x;
  std::from_chars(text, printed.ptr, back);
  return back;
}
}  // namespace

void require_single_precision(const std::string& format, const Polygons& polygons, const Eigen::MatrixX3d& V,
                              const std::vector<int>* vertex_names, StoredCoordinates stored_as) {
  const auto name = [&](Eigen::Index row) { return vertex_names ? (*vertex_names)[static_cast<std::size_t>(row)] : row; };
  const std::string keep = format + " stores single precision; OBJ, OFF and PLY keep double precision";
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (V.row(v).cwiseAbs().maxCoeff() > FLT_MAX) {
      std::ostringstream s;
      s << format << ": vertex " << name(v) << " is outside the float range, at (" << V(v, 0) << ", " << V(v, 1) << ", "
        << V(v, 2) << ") (" << keep << ")";
      throw InvalidInput(s.str());
    }
  // Throws when the triangles lose their shape with the positions stored as `stored`.
  const auto require_shape = [&](const Eigen::MatrixX3f& stored, const char* rounded, const std::string& why) {
    std::size_t triangles = 0, lost = 0;
    std::array<int, 3> first{};
    for (const auto& polygon : polygons)
      for (std::size_t k = 1; k + 1 < polygon.size(); ++k, ++triangles) {  // the fan of read_mesh and of STL
        const std::array<int, 3> corner{polygon[0], polygon[k], polygon[k + 1]};
        if (loses_its_shape_in_floats(V, stored, corner) && lost++ == 0) first = corner;
      }
    if (lost == 0) return;
    std::ostringstream s;
    s << format << ": rounded to " << rounded << ", " << lost << " of the " << triangles
      << " triangles lose their shape (collapse, flatten or turn over; the first: vertices " << name(first[0]) << ", "
      << name(first[1]) << ", " << name(first[2]) << ", at (" << V(first[0], 0) << ", " << V(first[0], 1) << ", "
      << V(first[0], 2) << ")): " << why;
    throw InvalidInput(s.str());
  };
  // What the file holds, as floats in memory (rounded in registers and widened back at
  // once, GCC 12's vectorizer dropped the rounding).
  const Eigen::MatrixX3f stored = V.cast<float>();
  require_shape(stored, "single precision", "the detail is too fine for floats so far from the origin, or too small (" + keep + ")");
  if (stored_as == StoredCoordinates::float32_six_decimals)
    require_shape(stored.unaryExpr(&printed_with_six_decimals), "6 decimal places",
                  "the mesh is too small for steps of 1e-6 (" + format + " is written with 6 decimal places, assimp's " +
                      format + " writer; COLLADA keeps single precision at any size, GLB and glTF too but their "
                      "writer joins vertices closer than 1e-5, OBJ, OFF and PLY keep double precision)");
}

}  // namespace skelarap::detail
