// STL, ASCII and binary. A file is binary when its size is 84 + 50 n for the n in its
// header (ASCII and binary files may both start with "solid"). STL is a triangle soup:
// corners are welded into shared vertices when their coordinates are bitwise equal
// after parsing (-0 and +0 count as equal). Written as binary with computed normals.

#include "detail/io_common.h"

#include <skelarap/errors.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <climits>
#include <cmath>
#include <cstring>
#include <unordered_map>

namespace skelarap::detail {
namespace {

constexpr std::size_t binary_header_size = 84;  // 80-byte comment + uint32 triangle count
constexpr std::size_t binary_triangle_size = 50;  // normal, 3 corners (float32 x 12), uint16 attribute

/// Welds triangle corners by exact position, in order of first occurrence.
class Welder {
 public:
  explicit Welder(std::size_t expected_corners) { index_.reserve(expected_corners / 4); }

  int vertex(const double p[3]) {
    Key key;
    for (int k = 0; k < 3; ++k) {
      const double normalized = p[k] + 0.0;  // -0 becomes +0
      std::memcpy(&key[k], &normalized, sizeof(double));
    }
    const auto [it, inserted] = index_.emplace(key, static_cast<int>(xyz_.size() / 3));
    if (inserted) xyz_.insert(xyz_.end(), p, p + 3);
    ++corners_;
    return it->second;
  }

  /// Adds a triangle by the rule of every reader (add_polygon): one whose corners
  /// welded together is dropped, a zero-area sliver of the soup.
  void add_triangle(MeshFile& file, const int corners[3], const InputPosition& where) {
    triangle_.assign(corners, corners + 3);
    add_polygon(file, triangle_, nullptr, nullptr, where, dropped_);
  }

  MeshFile finish(MeshFile file, const std::filesystem::path& path) const {
    const std::size_t vertices = xyz_.size() / 3;
    if (corners_ > vertices)
      file.warnings.push_back(path.string() + ": welded " + std::to_string(corners_) + " triangle corners into " +
                              std::to_string(vertices) + " vertices (" + std::to_string(corners_ - vertices) +
                              " duplicates merged)");
    return finish_mesh(std::move(file), xyz_, path, dropped_);
  }

 private:
  using Key = std::array<std::uint64_t, 3>;
  struct KeyHash {
    std::size_t operator()(const Key& k) const {
      std::uint64_t h = 0;
      for (std::uint64_t v : k) {  // splitmix64 of each coordinate, combined
        v += 0x9e3779b97f4a7c15ull;
        v = (v ^ (v >> 30)) * 0xbf58476d1ce4e5b9ull;
        v = (v ^ (v >> 27)) * 0x94d049bb133111ebull;
        h = (h ^ v ^ (v >> 31)) * 0x100000001b3ull;
      }
      return static_cast<std::size_t>(h);
    }
  };
  std::unordered_map<Key, int, KeyHash> index_;
  std::vector<double> xyz_;
  std::size_t corners_ = 0;
  std::vector<int> triangle_;
  DroppedFaces dropped_;
};

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i]))) return false;
  return true;
}

/// Text starting with "solid" (after a byte order mark) and without control bytes
/// (binary data has plenty).
bool looks_like_ascii(std::string_view data) {
  std::size_t start = utf8_bom_length(data);
  while (start < data.size() && std::isspace(static_cast<unsigned char>(data[start]))) ++start;
  if (!iequals(data.substr(start, 5), "solid")) return false;
  for (char c : data) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (u < 0x20 && u != '\n' && u != '\r' && u != '\t' && u != '\v' && u != '\f') return false;
  }
  return true;
}

class AsciiStl {
 public:
  AsciiStl(std::string_view data, const std::filesystem::path& path) : in_(data, path), path_(path) {}

  MeshFile read() {
    MeshFile file;
    Welder welder(in_.size() / 64);
    expect("solid");
    in_.next_line();  // the rest of the line is the solid's name
    for (std::string_view t = in_.token_across_lines(); !t.empty(); t = in_.token_across_lines()) {
      if (iequals(t, "endsolid") || iequals(t, "solid")) {  // a file may hold several solids
        in_.next_line();
        continue;
      }
      if (!iequals(t, "facet")) in_.fail("expected 'facet' or 'endsolid', got " + quoted(t));
      expect("normal");
      for (int k = 0; k < 3; ++k) number("facet normal");  // recomputed from the corners when needed
      expect("outer");
      expect("loop");
      int corners[3];
      for (int c = 0; c < 3; ++c) {
        expect("vertex");
        double p[3];
        for (double& x : p) x = finite_number("vertex coordinate");
        corners[c] = welder.vertex(p);
      }
      welder.add_triangle(file, corners, in_);  // names the facet's last vertex line
      expect("endloop");
      expect("endfacet");
    }
    return welder.finish(std::move(file), path_);
  }

 private:
  void expect(std::string_view keyword) {
    const std::string_view t = in_.token_across_lines();
    if (t.empty()) in_.fail("unexpected end of file, expected '" + std::string(keyword) + "'");
    if (!iequals(t, keyword)) in_.fail("expected '" + std::string(keyword) + "', got " + quoted(t));
  }
  double number(const char* what) {
    const std::string_view t = in_.token_across_lines();
    if (t.empty()) in_.fail(std::string("unexpected end of file, expected a ") + what);
    const std::optional<double> value = parse_double(t);
    if (!value) in_.fail("malformed number " + quoted(t) + " for " + what);
    return *value;
  }
  double finite_number(const char* what) {
    const double value = number(what);
    if (!std::isfinite(value)) in_.fail(std::string("non-finite ") + what);
    return value;
  }

  TextReader in_;
  std::filesystem::path path_;
};

MeshFile read_binary_stl(std::string_view data, const std::filesystem::path& path, std::uint32_t triangles) {
  BinaryReader in(data, binary_header_size, path, /*big_endian=*/false);
  MeshFile file;
  Welder welder(3 * static_cast<std::size_t>(triangles));
  file.polygons.reserve(triangles);
  for (std::uint32_t t = 0; t < triangles; ++t) {
    in.set_element("triangle", t);
    in.skip(3 * sizeof(float));  // the stored normal
    int corners[3];
    for (int c = 0; c < 3; ++c) {
      double p[3];
      for (double& x : p) x = in.read<float>();
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
        in.fail("non-finite vertex coordinate");
      corners[c] = welder.vertex(p);
    }
    in.skip(sizeof(std::uint16_t));  // attribute byte count
    welder.add_triangle(file, corners, in);
  }
  return welder.finish(std::move(file), path);
}

}  // namespace

MeshFile read_stl(std::string_view data, const std::filesystem::path& path) {
  if (data.size() >= binary_header_size) {
    const auto triangles = BinaryReader(data, 80, path, /*big_endian=*/false).read<std::uint32_t>();
    const std::uint64_t binary_size = binary_header_size + std::uint64_t{binary_triangle_size} * triangles;
    if (binary_size == data.size()) return read_binary_stl(data, path, triangles);
    if (!looks_like_ascii(data))
      throw InvalidInput(path.string() + ": byte 80: binary STL header declares " + std::to_string(triangles) +
                         " triangles (" + std::to_string(binary_size) + " bytes) but the file has " +
                         std::to_string(data.size()) + " bytes (truncated or corrupt)");
  } else if (!looks_like_ascii(data)) {
    throw InvalidInput(path.string() + ": not an STL file: neither ASCII ('solid ...') nor binary (" +
                       std::to_string(data.size()) + " bytes, less than the 84-byte header)");
  }
  return AsciiStl(data, path).read();
}

std::string format_stl(const Polygons& polygons, const Eigen::MatrixX3d& V) {
  require_single_precision("STL", polygons, V);
  std::size_t triangles = 0;
  for (const auto& polygon : polygons) triangles += polygon.size() - 2;
  if (triangles > UINT32_MAX) throw InvalidInput("STL: too many triangles");

  std::string out = "binary STL written by skelarap";  // must not start with "solid"
  out.resize(80, ' ');
  out.reserve(binary_header_size + triangles * binary_triangle_size);
  append_little_endian(out, static_cast<std::uint32_t>(triangles));
  for (const auto& polygon : polygons)
    for (std::size_t k = 1; k + 1 < polygon.size(); ++k) {  // the fan of read_mesh
      const Eigen::Vector3d a = V.row(polygon[0]), b = V.row(polygon[k]), c = V.row(polygon[k + 1]);
      const Eigen::Vector3d normal = (b - a).cross(c - a).stableNormalized();
      for (const Eigen::Vector3d* p : {&normal, &a, &b, &c})
        for (int i = 0; i < 3; ++i) append_little_endian(out, static_cast<float>((*p)[i]));
      append_little_endian(out, std::uint16_t{0});
    }
  return out;
}

}  // namespace skelarap::detail
