// Object File Format: `[ST][C][N]OFF` header, counts on the header line or the next,
// one vertex per line (x y z, then normals / colours / texture coordinates, ignored),
// one face per line (`n i0 .. in-1`, then an optional colour of 1 to 4 numbers,
// ignored). `#` starts a comment; blank lines are skipped.

#include "detail/io_common.h"

#include <skelarap/errors.h>

#include <climits>

namespace skelarap::detail {
namespace {

/// Whether `keyword` is OFF with the optional ST (texture), C (colour), N (normal)
/// prefixes. 4OFF / nOFF (other dimensions) are not surfaces in 3D and are rejected.
bool is_off_keyword(std::string_view keyword) {
  for (std::string_view prefix : {"ST", "C", "N"})
    if (keyword.substr(0, prefix.size()) == prefix) keyword.remove_prefix(prefix.size());
  return keyword == "OFF";
}

int read_count(TextReader& in, const char* what) {
  const long long count = in.read_integer(what);
  if (count < 0 || count > INT_MAX) in.fail(std::string(what) + " " + std::to_string(count) + " out of range");
  return static_cast<int>(count);
}

}  // namespace

MeshFile read_off(std::string_view data, const std::filesystem::path& path) {
  TextReader in(data, path, '#');
  if (!in.next_nonblank_line()) throw InvalidInput(path.string() + ": empty file (expected an OFF header)");
  const std::string_view keyword = in.token();
  if (!is_off_keyword(keyword)) in.fail("expected an OFF header (OFF, COFF, NOFF, CNOFF, STOFF), got " + quoted(keyword));
  if (in.line_has_token() && in.rest_of_line().substr(0, 6) == "BINARY") in.fail("binary OFF is not supported");
  if (!in.line_has_token() && !in.next_nonblank_line()) in.fail("missing the vertex and face counts");
  const int vertex_count = read_count(in, "vertex count");
  const int face_count = read_count(in, "face count");  // an edge count may follow; it is unused

  MeshFile file;
  std::vector<double> xyz;
  reserve_capped(xyz, 3 * static_cast<std::size_t>(vertex_count), data.size() / 2);
  for (int v = 0; v < vertex_count; ++v) {
    if (!in.next_nonblank_line())
      in.fail("the file ends after " + std::to_string(v) + " of the " + std::to_string(vertex_count) +
              " vertices declared in the header");
    for (const char* axis : {"vertex x coordinate", "vertex y coordinate", "vertex z coordinate"})
      xyz.push_back(in.read_finite_double(axis));
    // (Text there was taken silently: a line of another format, or a merged line.)
    if (in.line_has_token() && file.unkept.empty()) file.unkept.push_back("vertex data after x y z (normals, colours or texture coordinates)");
    while (in.line_has_token()) in.read_double("vertex data after x y z (a normal, colour or texture coordinates: numbers)");
  }

  reserve_capped(file.polygons, static_cast<std::size_t>(face_count), data.size() / 8);
  std::vector<int> corners;
  DroppedFaces dropped;
  for (int f = 0; f < face_count; ++f) {
    if (!in.next_nonblank_line())
      in.fail("the file ends after " + std::to_string(f) + " of the " + std::to_string(face_count) +
              " faces declared in the header");
    const long long size = in.read_integer("face vertex count");
    if (size < 3) in.fail("face has " + std::to_string(size) + " vertices, at least 3 are needed");
    corners.clear();
    for (long long k = 0; k < size; ++k) {  // ends at the end of the line for a too large size
      const long long index = in.read_integer("face vertex index");
      if (index < 0 || index >= vertex_count)
        in.fail("face vertex index " + std::to_string(index) + " out of range [0, " +
                std::to_string(vertex_count) + ")");
      corners.push_back(static_cast<int>(index));
    }
    // After the indices OFF has room for a colour only: a colormap index, RGB or RGBA.
    constexpr int kMaxColourNumbers = 4;
    if (in.line_has_token() && (file.unkept.empty() || file.unkept.back() != "face colours")) file.unkept.push_back("face colours");
    for (int k = 0; in.line_has_token(); ++k) {
      if (k == kMaxColourNumbers)
        in.fail("more than " + std::to_string(kMaxColourNumbers) + " numbers after the face's " + std::to_string(size) +
                " vertex indices (OFF has room for a colour only there: a colormap index, RGB or RGBA); is the face's "
                "vertex count right?");
      in.read_double("face colour after the vertex indices (a colormap index, RGB or RGBA: numbers)");
    }
    add_polygon(file, corners, nullptr, nullptr, in, dropped);
  }
  if (in.next_nonblank_line())
    in.fail("unexpected content after the " + std::to_string(vertex_count) + " vertices and " +
            std::to_string(face_count) + " faces declared in the header");
  return finish_mesh(std::move(file), xyz, path, dropped);
}

std::string format_off(const Polygons& polygons, const Eigen::MatrixX3d& V) {
  std::string out;
  out.reserve(static_cast<std::size_t>(V.rows()) * 60 + polygons.size() * 24);
  out += "OFF\n";
  append_number(out, static_cast<long long>(V.rows()));
  out += ' ';
  append_number(out, static_cast<long long>(polygons.size()));
  out += " 0\n";
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    for (int k = 0; k < 3; ++k) {
      if (k > 0) out += ' ';
      append_number(out, V(v, k));
    }
    out += '\n';
  }
  for (const auto& polygon : polygons) {
    append_number(out, static_cast<long long>(polygon.size()));
    for (int index : polygon) {
      out += ' ';
      append_number(out, index);
    }
    out += '\n';
  }
  return out;
}

}  // namespace skelarap::detail
