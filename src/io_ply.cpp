// Stanford PLY, ASCII and binary (little and big endian). The vertex element must have
// scalar x, y, z; the face element a list `vertex_indices` (or `vertex_index`). Any other
// property or element is read past and ignored. Written as binary_little_endian with
// double x y z (exact round trips) and the polygons.

#include "detail/io_common.h"

#include <skelarap/errors.h>

#include <climits>
#include <cmath>
#include <limits>

namespace skelarap::detail {
namespace {

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

std::optional<PlyType> ply_type(std::string_view name) {
  struct Name {
    std::string_view name;
    PlyType type;
  };
  static constexpr Name names[] = {
      {"char", PlyType::Int8},     {"int8", PlyType::Int8},       {"uchar", PlyType::UInt8},
      {"uint8", PlyType::UInt8},   {"short", PlyType::Int16},     {"int16", PlyType::Int16},
      {"ushort", PlyType::UInt16}, {"uint16", PlyType::UInt16},   {"int", PlyType::Int32},
      {"int32", PlyType::Int32},   {"uint", PlyType::UInt32},     {"uint32", PlyType::UInt32},
      {"float", PlyType::Float32}, {"float32", PlyType::Float32}, {"double", PlyType::Float64},
      {"float64", PlyType::Float64}};
  for (const Name& n : names)
    if (n.name == name) return n.type;
  return std::nullopt;
}

std::size_t type_size(PlyType type) {
  switch (type) {
    case PlyType::Int8:
    case PlyType::UInt8: return 1;
    case PlyType::Int16:
    case PlyType::UInt16: return 2;
    case PlyType::Int32:
    case PlyType::UInt32:
    case PlyType::Float32: return 4;
    case PlyType::Float64: return 8;
  }
  return 1;
}

bool is_integer_type(PlyType type) { return type != PlyType::Float32 && type != PlyType::Float64; }

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::Float32;  // the item type for a list
  bool is_list = false;
  PlyType count_type = PlyType::UInt8;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
  std::size_t header_line = 0;  // for messages about the element
};

enum class PlyEncoding { Ascii, BinaryLittleEndian, BinaryBigEndian };

/// The header, and where in it the properties the reader needs are.
struct PlyHeader {
  PlyEncoding encoding = PlyEncoding::Ascii;
  std::vector<PlyElement> elements;
  std::size_t data_offset = 0;  // first byte after end_header
  int vertex_element = -1, face_element = -1;
  int xyz_property[3] = {-1, -1, -1};
  int indices_property = -1;
  int vertex_count = 0, face_count = 0;
};

std::uint64_t read_element_count(TextReader& in) {
  const std::string_view t = in.token();
  const std::optional<long long> count = parse_integer(t);
  if (!count || *count < 0) in.fail("malformed element count " + quoted(t));
  return static_cast<std::uint64_t>(*count);
}

PlyType read_type(TextReader& in, std::string_view t) {
  const std::optional<PlyType> type = ply_type(t);
  if (!type) in.fail("unknown property type " + quoted(t));
  return *type;
}

constexpr const char* axis_names[3] = {"x", "y", "z"};

/// Finds the vertex and face elements and the properties used; fails naming the header
/// line of the element at fault (or `in`'s line, end_header, for a missing element).
void locate_mesh_properties(PlyHeader& h, const TextReader& in, const std::filesystem::path& path) {
  for (std::size_t e = 0; e < h.elements.size(); ++e) {
    const PlyElement& element = h.elements[e];
    auto fail = [&](const std::string& message) { fail_at_line(path, element.header_line, message); };
    if (element.name == "vertex") {
      if (h.vertex_element >= 0) fail("a second vertex element");
      h.vertex_element = static_cast<int>(e);
      for (std::size_t p = 0; p < element.properties.size(); ++p)
        for (int axis = 0; axis < 3; ++axis)
          if (element.properties[p].name == axis_names[axis]) {
            if (element.properties[p].is_list) fail("vertex property " + element.properties[p].name + " is a list");
            h.xyz_property[axis] = static_cast<int>(p);
          }
      for (int axis = 0; axis < 3; ++axis)
        if (h.xyz_property[axis] < 0) fail(std::string("the vertex element has no property ") + axis_names[axis]);
      if (element.count > INT_MAX) fail("vertex count " + std::to_string(element.count) + " out of range");
      h.vertex_count = static_cast<int>(element.count);
    } else if (element.name == "face") {
      if (h.face_element >= 0) fail("a second face element");
      h.face_element = static_cast<int>(e);
      for (std::size_t p = 0; p < element.properties.size(); ++p) {
        const PlyProperty& property = element.properties[p];
        if (property.name != "vertex_indices" && property.name != "vertex_index") continue;
        if (!property.is_list) fail("face property " + property.name + " is not a list");
        if (!is_integer_type(property.count_type) || !is_integer_type(property.type))
          fail("face property " + property.name + " must have integer count and index types");
        h.indices_property = static_cast<int>(p);
      }
      if (h.indices_property < 0) fail("the face element has no vertex_indices list");
      if (element.count > INT_MAX) fail("face count " + std::to_string(element.count) + " out of range");
      h.face_count = static_cast<int>(element.count);
    }
  }
  if (h.vertex_element < 0) in.fail("no vertex element in the header");
  if (h.face_element < 0) in.fail("no face element in the header (the mesh has no faces)");
}

PlyHeader read_header(TextReader& in, const std::filesystem::path& path) {
  PlyHeader h;
  if (in.size() == 0) throw InvalidInput(path.string() + ": empty file (expected a PLY header)");  // not "<file>:0:"
  if (!in.next_line() || in.token() != "ply" || in.line_has_token()) in.fail("not a PLY file (expected 'ply')");
  bool has_format = false;
  while (true) {
    if (!in.next_line()) in.fail("the header has no end_header line");
    const std::string_view keyword = in.token();
    if (keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "end_header") break;
    if (keyword == "format") {
      const std::string_view encoding = in.token();
      if (encoding == "ascii") h.encoding = PlyEncoding::Ascii;
      else if (encoding == "binary_little_endian") h.encoding = PlyEncoding::BinaryLittleEndian;
      else if (encoding == "binary_big_endian") h.encoding = PlyEncoding::BinaryBigEndian;
      else in.fail("unknown PLY format " + quoted(encoding));
      has_format = true;
    } else if (keyword == "element") {
      PlyElement element;
      element.name = in.token();
      if (element.name.empty()) in.fail("element without a name");
      element.count = read_element_count(in);
      element.header_line = in.line_number();
      h.elements.push_back(std::move(element));
    } else if (keyword == "property") {
      if (h.elements.empty()) in.fail("property before the first element");
      PlyProperty property;
      std::string_view type = in.token();
      if (type == "list") {
        property.is_list = true;
        property.count_type = read_type(in, in.token());
        if (!is_integer_type(property.count_type)) in.fail("the count type of a list must be an integer type");
        type = in.token();
      }
      property.type = read_type(in, type);
      property.name = in.token();
      if (property.name.empty()) in.fail("property without a name");
      h.elements.back().properties.push_back(std::move(property));
    } else {
      in.fail("unknown header line " + quoted(keyword));
    }
  }
  if (!has_format) in.fail("the header has no format line");
  locate_mesh_properties(h, in, path);
  h.data_offset = in.next_line_offset();
  return h;
}

/// Property values from ASCII data: numbers separated by blanks and line breaks.
class AsciiValues {
 public:
  explicit AsciiValues(TextReader& in) : in_(in) {}
  void begin_element(const char*, std::size_t) {}
  double value(PlyType) {
    const std::string_view t = in_.token_across_lines();
    if (t.empty()) in_.fail("unexpected end of file: fewer elements than the header declares");
    const std::optional<double> v = parse_double(t);
    if (!v) in_.fail("malformed number " + quoted(t));
    return *v;
  }
  /// A list count or an index: an integral value.
  long long integer(PlyType type, const char* what) {
    const double v = value(type);
    if (!(std::abs(v) < 9e18) || v != std::floor(v)) in_.fail(std::string(what) + " is not an integer");
    return static_cast<long long>(v);
  }
  void skip(PlyType type, std::uint64_t count) {
    for (std::uint64_t i = 0; i < count; ++i) value(type);
  }
  /// Fails when data remains after the last element.
  void expect_end() {
    if (!in_.token_across_lines().empty()) in_.fail("unexpected data after the elements declared in the header");
  }
  const InputPosition& position() const { return in_; }

 private:
  TextReader& in_;
};

/// Property values from binary data in the file's byte order.
class BinaryValues {
 public:
  explicit BinaryValues(BinaryReader& in) : in_(in) {}
  void begin_element(const char* name, std::size_t index) { in_.set_element(name, index); }
  double value(PlyType type) {
    switch (type) {
      case PlyType::Int8: return in_.read<std::int8_t>();
      case PlyType::UInt8: return in_.read<std::uint8_t>();
      case PlyType::Int16: return in_.read<std::int16_t>();
      case PlyType::UInt16: return in_.read<std::uint16_t>();
      case PlyType::Int32: return in_.read<std::int32_t>();
      case PlyType::UInt32: return in_.read<std::uint32_t>();
      case PlyType::Float32: return in_.read<float>();
      case PlyType::Float64: return in_.read<double>();
    }
    return 0;
  }
  /// A list count or an index (the header allows only integer types for them).
  long long integer(PlyType type, const char*) { return static_cast<long long>(value(type)); }
  void skip(PlyType type, std::uint64_t count) {
    if (count > in_.remaining() / type_size(type))
      in_.fail("unexpected end of file (truncated): a list of " + std::to_string(count) + " items does not fit");
    in_.skip(static_cast<std::size_t>(count) * type_size(type));
  }
  void expect_end() {
    in_.set_element(nullptr, 0);
    if (in_.remaining() > 0)
      in_.fail(std::to_string(in_.remaining()) + " bytes of unexpected data after the elements declared in the header");
  }
  const InputPosition& position() const { return in_; }

 private:
  BinaryReader& in_;
};

void skip_property(const PlyProperty& property, auto& values) {
  if (!property.is_list) {
    values.value(property.type);
    return;
  }
  const long long count = values.integer(property.count_type, "list count");
  if (count < 0) values.position().fail("negative list count " + std::to_string(count));
  values.skip(property.type, static_cast<std::uint64_t>(count));
}

/// Reads every element in header order, keeping positions and faces.
template <class Values>
void read_elements(const PlyHeader& h, Values& values, MeshFile& file, std::vector<double>& xyz,
                   DroppedFaces& dropped) {
  std::vector<int> corners;
  for (std::size_t e = 0; e < h.elements.size(); ++e) {
    const PlyElement& element = h.elements[e];
    if (element.properties.empty()) continue;  // nothing to read, whatever the count
    const bool is_vertex = static_cast<int>(e) == h.vertex_element;
    const bool is_face = static_cast<int>(e) == h.face_element;
    const char* name = is_vertex ? "vertex" : is_face ? "face" : element.name.c_str();
    for (std::uint64_t i = 0; i < element.count; ++i) {  // every element reads >= 1 byte or token
      values.begin_element(name, static_cast<std::size_t>(i));
      double position[3] = {0, 0, 0};
      for (std::size_t p = 0; p < element.properties.size(); ++p) {
        const PlyProperty& property = element.properties[p];
        if (is_vertex && !property.is_list) {
          const double v = values.value(property.type);
          for (int axis = 0; axis < 3; ++axis)
            if (h.xyz_property[axis] == static_cast<int>(p)) position[axis] = v;
        } else if (is_face && static_cast<int>(p) == h.indices_property) {
          const long long count = values.integer(property.count_type, "face vertex count");
          if (count < 3) values.position().fail("face has " + std::to_string(count) + " vertices, at least 3 are needed");
          corners.clear();
          for (long long k = 0; k < count; ++k) {  // each read checks the data is there
            const long long index = values.integer(property.type, "face vertex index");
            if (index < 0 || index >= h.vertex_count)
              values.position().fail("face vertex index " + std::to_string(index) + " out of range [0, " +
                                     std::to_string(h.vertex_count) + ")");
            corners.push_back(static_cast<int>(index));
          }
          add_polygon(file, corners, nullptr, nullptr, values.position(), dropped);
        } else {
          skip_property(property, values);
        }
      }
      if (is_vertex) {
        if (!std::isfinite(position[0]) || !std::isfinite(position[1]) || !std::isfinite(position[2]))
          values.position().fail("non-finite vertex coordinate");
        xyz.insert(xyz.end(), position, position + 3);
      }
    }
  }
  values.expect_end();
}

}  // namespace

MeshFile read_ply(std::string_view data, const std::filesystem::path& path) {
  TextReader in(data, path);
  const PlyHeader header = read_header(in, path);
  MeshFile file;
  for (std::size_t e = 0; e < header.elements.size(); ++e) {  // what is read past
    const PlyElement& element = header.elements[e];
    const bool vertex = static_cast<int>(e) == header.vertex_element, face = static_cast<int>(e) == header.face_element;
    if (!vertex && !face) {
      file.unkept.push_back("element " + element.name);
      continue;
    }
    std::string names;
    for (std::size_t p = 0; p < element.properties.size(); ++p) {
      const bool kept = vertex ? (static_cast<int>(p) == header.xyz_property[0] || static_cast<int>(p) == header.xyz_property[1] ||
                                  static_cast<int>(p) == header.xyz_property[2])
                               : static_cast<int>(p) == header.indices_property;
      if (!kept) names += (names.empty() ? "" : ", ") + element.properties[p].name;
    }
    if (!names.empty()) file.unkept.push_back(element.name + " properties " + names);
  }
  std::vector<double> xyz;
  DroppedFaces dropped;
  // Each vertex and face takes at least 3 bytes of data, so the file size bounds the reserve.
  reserve_capped(xyz, 3 * static_cast<std::size_t>(header.vertex_count), data.size());
  reserve_capped(file.polygons, static_cast<std::size_t>(header.face_count), data.size() / 4);
  if (header.encoding == PlyEncoding::Ascii) {
    AsciiValues values(in);
    read_elements(header, values, file, xyz, dropped);
  } else {
    BinaryReader reader(data, header.data_offset, path, header.encoding == PlyEncoding::BinaryBigEndian);
    BinaryValues values(reader);
    read_elements(header, values, file, xyz, dropped);
  }
  return finish_mesh(std::move(file), xyz, path, dropped);
}

std::string format_ply(const Polygons& polygons, const Eigen::MatrixX3d& V) {
  std::size_t largest = 0;
  for (const auto& polygon : polygons) largest = std::max(largest, polygon.size());
  const bool byte_counts = largest <= std::numeric_limits<std::uint8_t>::max();
  std::string out =
      "ply\nformat binary_little_endian 1.0\ncomment written by skelarap\nelement vertex " +
      std::to_string(V.rows()) + "\nproperty double x\nproperty double y\nproperty double z\nelement face " +
      std::to_string(polygons.size()) + "\nproperty list " + (byte_counts ? "uchar" : "int") +
      " int vertex_indices\nend_header\n";
  out.reserve(out.size() + static_cast<std::size_t>(V.rows()) * 24 + polygons.size() * 16);
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    for (int k = 0; k < 3; ++k) append_little_endian(out, V(v, k));
  for (const auto& polygon : polygons) {
    if (byte_counts)
      append_little_endian(out, static_cast<std::uint8_t>(polygon.size()));
    else
      append_little_endian(out, static_cast<std::int32_t>(polygon.size()));
    for (int index : polygon) append_little_endian(out, static_cast<std::int32_t>(index));
  }
  return out;
}

}  // namespace skelarap::detail
