// Mesh readers and writers: round trips, format variants, shared real meshes, error
// messages for bad input, and the atomic-write guarantees.

#include <gtest/gtest.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>
#include <skelarap/shapes.h>

#include "test_util.h"

#include <Eigen/Geometry>

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>

#include <array>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <functional>
#include <iomanip>
#include <limits>
#include <random>
#include <sstream>

namespace fs = std::filesystem;
using namespace skelarap;

namespace {

std::vector<RunFile> operator+(std::vector<RunFile> a, const std::vector<RunFile>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

const fs::path shared_meshes = fs::path(SKELARAP_SHARED_DIR) / "meshes";

// The tests on the real meshes skip without ../shared (the rest of the suite runs).
#define REQUIRE_SHARED(path) \
  if (!fs::exists(path)) GTEST_SKIP() << "missing " << (path)

std::string read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// Every test gets its own folder, removed afterwards.
class IoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("skelarap_io_" + std::string(info->name()) + "_" + std::to_string(std::random_device{}()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path write_file(const std::string& name, const std::string& contents) const {
    const fs::path path = dir_ / name;
    std::ofstream(path, std::ios::binary) << contents;
    return path;
  }
  /// Names in the test folder (to check that no temporary file was left behind).
  std::vector<std::string> folder_entries() const { return test::folder_entries(dir_); }

  fs::path dir_;
};

/// The message of the InvalidInput that read_mesh(path) throws ("" and a failure if none).
std::string invalid_input_message(const fs::path& path) {
  try {
    read_mesh(path);
  } catch (const InvalidInput& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << path << ": expected InvalidInput, got " << e.what();
    return "";
  }
  ADD_FAILURE() << path << ": expected InvalidInput, nothing thrown";
  return "";
}

/// The message of the InvalidInput that write_mesh(path, file, its positions) throws.
std::string invalid_write_message(const fs::path& path, const MeshFile& file) {
  try {
    write_mesh(path, file, file.mesh.V * Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix().transpose());
  } catch (const InvalidInput& e) {
    return e.what();
  }
  ADD_FAILURE() << path << ": written";
  return "";
}

void expect_contains(const std::string& text, const std::string& piece) {
  EXPECT_NE(text.find(piece), std::string::npos) << "'" << piece << "' not found in: " << text;
}

bool same_values(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && (a.array() == b.array()).all();
}

/// Little- or big-endian binary data, or ASCII values separated by blanks, for PLY files.
class PlyBody {
 public:
  enum class Encoding { Ascii, LittleEndian, BigEndian };
  explicit PlyBody(Encoding encoding) : encoding_(encoding) {}

  template <class T>
  PlyBody& operator()(T value) {
    if (encoding_ == Encoding::Ascii) {
      std::ostringstream s;
      s.precision(17);
      s << +value << ' ';
      data_ += s.str();
      return *this;
    }
    char bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    if ((encoding_ == Encoding::BigEndian) != (std::endian::native == std::endian::big))
      std::reverse(bytes, bytes + sizeof(T));
    data_.append(bytes, sizeof(T));
    return *this;
  }
  PlyBody& end_element() {
    if (encoding_ == Encoding::Ascii) data_ += '\n';
    return *this;
  }
  const char* format_name() const {
    return encoding_ == Encoding::Ascii          ? "ascii"
           : encoding_ == Encoding::LittleEndian ? "binary_little_endian"
                                                 : "binary_big_endian";
  }
  const std::string& data() const { return data_; }

 private:
  Encoding encoding_;
  std::string data_;
};

/// A square pyramid (quad base, four triangles) with many extra vertex and face
/// properties of every type, a list in the vertex element, and two extra elements.
std::string pyramid_ply(PlyBody::Encoding encoding) {
  PlyBody body(encoding);
  const float positions[5][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5f, 0.5f, 0.75f}};
  for (int v = 0; v < 5; ++v) {
    body(positions[v][0])(positions[v][1])(positions[v][2]);
    body(std::uint8_t(200))(std::uint8_t(100))(std::int8_t(-5))(std::int16_t(-300))(std::uint16_t(60000));
    body(std::int32_t(-70000))(std::uint32_t(4000000000u))(0.25 * v);
    body(std::uint8_t(2))(0.5f)(0.25f);  // texcoord list
    body.end_element();
  }
  body(std::int32_t(0))(std::int32_t(1)).end_element();  // two edges
  body(std::int32_t(1))(std::int32_t(2)).end_element();
  const std::vector<std::vector<int>> faces = {{0, 3, 2, 1}, {0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {3, 0, 4}};
  for (const auto& face : faces) {
    body(std::uint8_t(7));  // flags, before the index list
    body(static_cast<std::uint8_t>(face.size()));
    for (int i : face) body(std::int32_t(i));
    body(std::uint16_t(1))(1.5f);  // a list after the index list
    body.end_element();
  }
  body(std::int32_t(3))(std::uint8_t('a'))(std::uint8_t('b'))(std::uint8_t('c')).end_element();  // material
  return std::string("ply\nformat ") + body.format_name() +
         " 1.0\ncomment made by io_test\nobj_info extra elements and properties\n"
         "element vertex 5\nproperty float x\nproperty float32 y\nproperty float z\n"
         "property uchar red\nproperty uint8 green\nproperty char alpha\nproperty short s\n"
         "property ushort us\nproperty int i\nproperty uint ui\nproperty double quality\n"
         "property list uchar float texcoord\n"
         "element edge 2\nproperty int vertex1\nproperty int32 vertex2\n"
         "element face 5\nproperty uchar flags\nproperty list uchar int vertex_indices\n"
         "property list ushort float32 face_uv\n"
         "element material 1\nproperty list int uint8 name\n"
         "end_header\n" +
         body.data();
}

/// The OBJ, OFF and ASCII PLY texts of positions V and triangles `faces` (given as they
/// are, repeated corners too: the readers' input).
struct IndexedTexts {
  std::string obj, off, ply;
};
IndexedTexts indexed_texts(const Eigen::MatrixX3d& V, const std::vector<std::array<int, 3>>& faces) {
  const std::string counts = std::to_string(V.rows()) + " " + std::to_string(faces.size());
  IndexedTexts t{"", "OFF\n" + counts + " 0\n",
                 "ply\nformat ascii 1.0\nelement vertex " + std::to_string(V.rows()) +
                     "\nproperty double x\nproperty double y\nproperty double z\nelement face " +
                     std::to_string(faces.size()) + "\nproperty list uchar int vertex_indices\nend_header\n"};
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    std::ostringstream row;
    row << std::setprecision(17) << V(v, 0) << ' ' << V(v, 1) << ' ' << V(v, 2) << '\n';
    t.obj += "v " + row.str();
    t.off += row.str();
    t.ply += row.str();
  }
  for (const auto& [a, b, c] : faces) {
    t.obj += "f " + std::to_string(a + 1) + ' ' + std::to_string(b + 1) + ' ' + std::to_string(c + 1) + '\n';
    const std::string indexed = "3 " + std::to_string(a) + ' ' + std::to_string(b) + ' ' + std::to_string(c) + '\n';
    t.off += indexed;
    t.ply += indexed;
  }
  return t;
}
std::vector<std::array<int, 3>> face_list(const Eigen::MatrixX3i& F) {
  std::vector<std::array<int, 3>> faces;
  for (Eigen::Index f = 0; f < F.rows(); ++f) faces.push_back({F(f, 0), F(f, 1), F(f, 2)});
  return faces;
}

/// ASCII STL text of the triangles of `mesh` (the corners of each facet spelled out).
std::string ascii_stl(const Mesh& mesh) {
  std::ostringstream s;
  s.precision(17);
  s << "solid cube\n";
  for (int f = 0; f < mesh.face_count(); ++f) {
    s << "  facet normal 0 0 0\n    outer loop\n";
    for (int k = 0; k < 3; ++k)
      s << "      vertex " << mesh.V(mesh.F(f, k), 0) << ' ' << mesh.V(mesh.F(f, k), 1) << ' '
        << mesh.V(mesh.F(f, k), 2) << '\n';
    s << "    endloop\n  endfacet\n";
  }
  s << "endsolid cube\n";
  return s.str();
}

bool has_warning_containing(const MeshFile& file, const std::string& piece) {
  return std::any_of(file.warnings.begin(), file.warnings.end(),
                     [&](const std::string& w) { return w.find(piece) != std::string::npos; });
}

}  // namespace

// --- formats and round trips -------------------------------------------------------------

TEST_F(IoTest, FormatFollowsTheExtensionCaseInsensitively) {
  EXPECT_EQ(mesh_format_from_path("a/b.OBJ"), MeshFormat::Obj);
  EXPECT_EQ(mesh_format_from_path("b.Off"), MeshFormat::Off);
  EXPECT_EQ(mesh_format_from_path("b.pLy"), MeshFormat::Ply);
  EXPECT_EQ(mesh_format_from_path("b.stl"), MeshFormat::Stl);
  EXPECT_THROW(mesh_format_from_path("b.xyz"), InvalidInput);
  EXPECT_THROW(mesh_format_from_path("obj"), InvalidInput);
}

TEST_F(IoTest, RoundTripOfEveryFormat) {
  const Mesh sphere = make_icosphere(1.3, 2);  // irrational coordinates test the precision
  for (const char* name : {"sphere.obj", "sphere.off", "sphere.ply", "sphere.stl", "SPHERE.PLY"}) {
    SCOPED_TRACE(name);
    const fs::path path = dir_ / name;
    write_mesh(path, sphere);
    const MeshFile back = read_mesh(path);
    EXPECT_EQ(back.source, path);
    ASSERT_EQ(back.mesh.face_count(), sphere.face_count());
    ASSERT_EQ(back.mesh.vertex_count(), sphere.vertex_count());
    if (mesh_format_from_path(path) == MeshFormat::Stl) {
      // float32 corners, welded in order of first use: compare the triangles' corners.
      for (int f = 0; f < sphere.face_count(); ++f)
        for (int k = 0; k < 3; ++k)
          EXPECT_LT((back.mesh.V.row(back.mesh.F(f, k)) - sphere.V.row(sphere.F(f, k))).norm(), 1e-6);
      EXPECT_TRUE(has_warning_containing(back, "welded"));
    } else {
      EXPECT_TRUE(same_values(back.mesh.V, sphere.V));
      EXPECT_EQ(back.mesh.F, sphere.F);
      EXPECT_TRUE(back.warnings.empty());
    }
  }
}

TEST_F(IoTest, WriteMeshFileReplacesPositionsAndKeepsPolygons) {
  REQUIRE_SHARED(shared_meshes / "cylinder.obj");
  const MeshFile cylinder = read_mesh(shared_meshes / "cylinder.obj");
  const Eigen::MatrixX3d moved = cylinder.mesh.V * 2.5 + Eigen::MatrixX3d::Constant(cylinder.mesh.V.rows(), 3, 0.1);
  for (const char* name : {"moved.obj", "moved.off", "moved.ply"}) {
    SCOPED_TRACE(name);
    write_mesh(dir_ / name, cylinder, moved);
    const MeshFile back = read_mesh(dir_ / name);
    EXPECT_TRUE(same_values(back.mesh.V, moved));
    EXPECT_EQ(back.polygons, cylinder.polygons);
    EXPECT_EQ(back.mesh.F, cylinder.mesh.F);
    EXPECT_EQ(back.triangle_polygon, cylinder.triangle_polygon);
  }
  EXPECT_THROW(write_mesh(dir_ / "short.obj", cylinder, moved.topRows(10)), InvalidInput);
}

TEST_F(IoTest, WhatAReaderReadsPastIsNamedBeforeAWrite) {
  // A PLY file's vertex colours and an OFF file's face colours were dropped by every
  // write (convert, deform -o) without a word.
  const fs::path ply = write_file("colours.ply",
                                  "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                                  "property uchar red\nproperty uchar green\nproperty uchar blue\nelement face 4\n"
                                  "property list uchar int vertex_indices\nproperty uchar flags\nelement edge 0\n"
                                  "property int vertex1\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n0 0 1 9 9 9\n"
                                  "3 0 2 1 0\n3 0 1 3 0\n3 1 2 3 0\n3 0 3 2 0\n");
  const std::vector<std::string> ply_notes = write_mesh_notes(dir_ / "out.ply", read_mesh(ply));
  ASSERT_EQ(ply_notes.size(), 1u);
  EXPECT_THAT(ply_notes[0], ::testing::HasSubstr("the vertex properties red, green, blue; face properties flags; element edge of " +
                                                 ply.string() + " are not written"));
  const fs::path off = write_file("colours.off", "COFF\n4 4 0\n0 0 0 1 0 0 1\n1 0 0 1 0 0 1\n0 1 0 1 0 0 1\n0 0 1 1 0 0 1\n"
                                                 "3 0 2 1 1 0 0\n3 0 1 3\n3 1 2 3\n3 0 3 2\n");
  const std::vector<std::string> off_notes = write_mesh_notes(dir_ / "out.obj", read_mesh(off));
  ASSERT_EQ(off_notes.size(), 1u);
  EXPECT_THAT(off_notes[0], ::testing::HasSubstr("the vertex data after x y z (normals, colours or texture coordinates); face colours of"));
  // A file with nothing read past: no note.
  EXPECT_TRUE(write_mesh_notes(dir_ / "out.ply", read_mesh(write_file("plain.off", "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
                                                                                       "3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n")))
                  .empty());
}

TEST_F(IoTest, ObjCarriesTextureCoordinatesNormalsGroupsAndMaterials) {
  const fs::path path = write_file("attributes.obj",
                                   "# a quad and a triangle\n"
                                   "mtllib quad.mtl\n"
                                   "o thing\n"
                                   "v 0 0 0 1\n"            // w is ignored
                                   "v 1 0 0 0.5 0.5 0.5\n"  // so are colours
                                   "v 1 1 0\n"
                                   "v 0 1 0\n"
                                   "v 2 2 2\n"
                                   "vt 0 0\nvt 1 0\nvt 1 1 0.5\nvt 0.25\n"
                                   "vn 0 0 1\nvn 0 0 -1\n"
                                   "g front\nusemtl red\ns 1\n"
                                   "f 1/1/1 2/2/1 3/3/1 4/4/1\n"
                                   "l 1 2\n"
                                   "g back\n"
                                   "f -5//-1 -2//2 -1//2   # relative indices\n"
                                   "f 2 3 5\n"
                                   "f 3/3 4/4 5/1\n");
  const MeshFile file = read_mesh(path);
  EXPECT_EQ(file.mesh.vertex_count(), 5);
  EXPECT_EQ(file.polygons, (std::vector<std::vector<int>>{{0, 1, 2, 3}, {0, 3, 4}, {1, 2, 4}, {2, 3, 4}}));
  EXPECT_EQ(file.mesh.face_count(), 5);
  EXPECT_EQ(file.triangle_polygon, (std::vector<int>{0, 0, 1, 2, 3}));
  ASSERT_EQ(file.texcoords.size(), 4u);
  EXPECT_EQ(file.texcoord_dims, (std::vector<int>{2, 2, 3, 1}));
  EXPECT_EQ(file.texcoords[2], Eigen::Vector3d(1, 1, 0.5));
  ASSERT_EQ(file.normals.size(), 2u);
  EXPECT_EQ(file.normals[1], Eigen::Vector3d(0, 0, -1));
  EXPECT_EQ(file.polygon_texcoords,
            (std::vector<std::vector<int>>{{0, 1, 2, 3}, {-1, -1, -1}, {-1, -1, -1}, {2, 3, 0}}));
  EXPECT_EQ(file.polygon_normals, (std::vector<std::vector<int>>{{0, 0, 0, 0}, {1, 1, 1}, {-1, -1, -1}, {-1, -1, -1}}));
  ASSERT_EQ(file.obj_statements.size(), 6u);
  EXPECT_EQ(file.obj_statements[0].text, "mtllib quad.mtl");
  EXPECT_EQ(file.obj_statements[5].text, "g back");
  EXPECT_EQ(file.obj_statements[5].before_polygon, 1);
  EXPECT_TRUE(has_warning_containing(file, "skipped 1 line"));  // the `l` line

  // Written back with new positions: everything else is the same.
  const Eigen::MatrixX3d moved = file.mesh.V.array() + 0.125;
  write_mesh(dir_ / "moved.obj", file, moved);
  const MeshFile back = read_mesh(dir_ / "moved.obj");
  EXPECT_TRUE(same_values(back.mesh.V, moved));
  EXPECT_EQ(back.polygons, file.polygons);
  EXPECT_EQ(back.texcoords, file.texcoords);
  EXPECT_EQ(back.texcoord_dims, file.texcoord_dims);
  EXPECT_EQ(back.normals, file.normals);
  EXPECT_EQ(back.polygon_texcoords, file.polygon_texcoords);
  EXPECT_EQ(back.polygon_normals, file.polygon_normals);
  ASSERT_EQ(back.obj_statements.size(), file.obj_statements.size());
  for (std::size_t i = 0; i < file.obj_statements.size(); ++i) {
    EXPECT_EQ(back.obj_statements[i].text, file.obj_statements[i].text);
    EXPECT_EQ(back.obj_statements[i].before_polygon, file.obj_statements[i].before_polygon);
  }
  // Attributes go to OBJ only; other formats get the plain polygons.
  write_mesh(dir_ / "moved.off", file, moved);
  EXPECT_EQ(read_mesh(dir_ / "moved.off").polygons, file.polygons);
}

namespace {

/// Area-weighted vertex normals of a triangle mesh.
std::vector<Eigen::Vector3d> geometric_normals(const Eigen::MatrixX3d& V, const Eigen::MatrixX3i& F) {
  std::vector<Eigen::Vector3d> n(static_cast<std::size_t>(V.rows()), Eigen::Vector3d::Zero());
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    const Eigen::Vector3d area_normal = (b - a).cross(c - a);
    for (int k = 0; k < 3; ++k) n[static_cast<std::size_t>(F(f, k))] += area_normal;
  }
  for (Eigen::Vector3d& v : n) v.normalize();
  return n;
}

double mean_angle_degrees(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) {
  double sum = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    sum += std::acos(std::clamp(a[i].normalized().dot(b[i].normalized()), -1.0, 1.0));
  return sum / static_cast<double>(a.size()) * 180.0 / M_PI;
}

}  // namespace

TEST_F(IoTest, ObjNormalsTurnWithTheSurface) {
  // A flat-shaded cube: one normal per face, shared by its four corners.
  const fs::path cube = write_file("cube.obj",
                                   "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
                                   "vn 0 0 -1\nvn 0 0 1\nvn 0 -1 0\nvn 1 0 0\nvn 0 1 0\nvn -1 0 0\n"
                                   "f 1//1 4//1 3//1 2//1\nf 5//2 6//2 7//2 8//2\nf 1//3 2//3 6//3 5//3\n"
                                   "f 2//4 3//4 7//4 6//4\nf 3//5 4//5 8//5 7//5\nf 4//6 1//6 5//6 8//6\n");
  const MeshFile file = read_mesh(cube);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  write_mesh(dir_ / "turned.obj", file, (file.mesh.V * R.transpose()).rowwise() + Eigen::RowVector3d(3, 0, -1));
  const MeshFile turned = read_mesh(dir_ / "turned.obj");
  ASSERT_EQ(turned.normals.size(), 6u);  // still one per face, same indices
  EXPECT_EQ(turned.polygon_normals, file.polygon_normals);
  for (std::size_t n = 0; n < 6; ++n) EXPECT_LT((turned.normals[n] - R * file.normals[n]).norm(), 1e-12) << n;

  // A bent capsule with smooth normals (one per vertex): the turned normals follow the
  // bent surface's own normals; the rest normals, written unchanged, would not.
  MeshFile capsule;
  capsule.mesh = make_capsule(1.0, 8.0, 24, 48);
  for (Eigen::Index f = 0; f < capsule.mesh.F.rows(); ++f)
    capsule.polygons.push_back({capsule.mesh.F(f, 0), capsule.mesh.F(f, 1), capsule.mesh.F(f, 2)});
  capsule.normals = geometric_normals(capsule.mesh.V, capsule.mesh.F);
  capsule.polygon_normals = capsule.polygons;
  Eigen::MatrixX3d bent = capsule.mesh.V;  // 90° about y over the length, arc length kept
  const double radius = 8.0 / (M_PI / 2);
  for (Eigen::Index v = 0; v < bent.rows(); ++v) {
    const double z = std::clamp(capsule.mesh.V(v, 2), 0.0, 8.0), angle = z / radius;
    const double x = capsule.mesh.V(v, 0), beyond = capsule.mesh.V(v, 2) - z;
    bent(v, 0) = (radius - x) * -std::cos(angle) + radius + beyond * std::sin(angle);
    bent(v, 2) = (radius - x) * std::sin(angle) + beyond * std::cos(angle);
  }
  write_mesh(dir_ / "bent.obj", capsule, bent);
  const MeshFile written = read_mesh(dir_ / "bent.obj");
  const std::vector<Eigen::Vector3d> truth = geometric_normals(bent, capsule.mesh.F);
  const double turned_error = mean_angle_degrees(written.normals, truth);
  const double stale_error = mean_angle_degrees(capsule.normals, truth);
  EXPECT_LT(turned_error, 1.0) << "stale: " << stale_error;
  EXPECT_GT(stale_error, 20.0);
}

TEST_F(IoTest, ObjNormalsOfAnyLengthTurnWithoutOverflowAndNothingNonFiniteIsWritten) {
  // `vn 1.7e308 1.7e308 1.7e308` turned by 45° was written `vn 1.7e+308 5.98e+292 inf`.
  // A normal is a direction: it is turned as a unit vector, whatever its length.
  const std::string corners = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n";
  const MeshFile file = read_mesh(write_file("cube.obj", corners +
                                             "vn 1.7e308 1.7e308 1.7e308\nvn 0 0 1e-320\nvn 0 3 0\nvn 0 0 0\nvt 0.5 1\n"
                                             "f 1//1 4//1 3//1 2//1\nf 5//2 6//2 7//2 8//2\nf 1//3 2//3 6//3 5//3\n"
                                             "f 2/1/4 3/1/4 7/1/4 6/1/4\nf 3 4 8 7\nf 4 1 5 8\n"));
  const Eigen::Matrix3d R = Eigen::AngleAxisd(M_PI / 4, Eigen::Vector3d::UnitX()).toRotationMatrix();
  write_mesh(dir_ / "turned.obj", file, file.mesh.V * R.transpose());
  const MeshFile turned = read_mesh(dir_ / "turned.obj");  // (which refuses non-finite values)
  ASSERT_EQ(turned.normals.size(), 4u);
  const std::vector<Eigen::Vector3d> directions = {Eigen::Vector3d::Ones().normalized(), Eigen::Vector3d::UnitZ(),
                                                   Eigen::Vector3d::UnitY(), Eigen::Vector3d::Zero()};
  for (std::size_t n = 0; n < 4; ++n) EXPECT_LT((turned.normals[n] - R * directions[n]).norm(), 1e-12) << n;
  // Given through the API, a non-finite normal or texture coordinate is refused, naming it.
  MeshFile bad = file;
  bad.normals[2].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(invalid_write_message(dir_ / "bad.obj", bad), ::testing::HasSubstr("cannot write " + (dir_ / "bad.obj").string() +
                                                                              ": normal 2 has a non-finite coordinate ("));  // (as it would be written: turned)
  bad = file;
  bad.texcoords[0].x() = std::numeric_limits<double>::infinity();
  EXPECT_THAT(invalid_write_message(dir_ / "bad.obj", bad),
              ::testing::HasSubstr(": texture coordinate 0 has a non-finite coordinate (inf, 1, 0)"));
  EXPECT_FALSE(fs::exists(dir_ / "bad.obj"));
}

TEST_F(IoTest, ObjPolygonsOfTheSharedCylinderAreFanTriangulated) {
  REQUIRE_SHARED(shared_meshes / "cylinder.obj");
  const MeshFile cylinder = read_mesh(shared_meshes / "cylinder.obj");
  EXPECT_EQ(cylinder.mesh.vertex_count(), 220);
  ASSERT_EQ(cylinder.polygons.size(), 202u);
  int quads = 0, twenty_gons = 0;
  for (const auto& polygon : cylinder.polygons) {
    quads += polygon.size() == 4;
    twenty_gons += polygon.size() == 20;
  }
  EXPECT_EQ(quads, 200);
  EXPECT_EQ(twenty_gons, 2);
  EXPECT_EQ(cylinder.mesh.face_count(), 200 * 2 + 2 * 18);
  ASSERT_EQ(cylinder.triangle_polygon.size(), 436u);
  for (int t = 0; t < cylinder.mesh.face_count(); ++t) {  // each triangle fans its polygon
    const auto& polygon = cylinder.polygons[cylinder.triangle_polygon[t]];
    EXPECT_EQ(cylinder.mesh.F(t, 0), polygon[0]);
  }
  EXPECT_EQ(cylinder.texcoords.size(), 271u);
  EXPECT_EQ(cylinder.normals.size(), 260u);
  EXPECT_EQ(cylinder.polygon_texcoords.size(), 202u);
  const MeshDiagnostics d = diagnose_mesh(cylinder.mesh);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(d.manifold);
  EXPECT_EQ(d.inconsistently_oriented_edges, 0);

  REQUIRE_SHARED(shared_meshes / "horse_quad.obj");
  const MeshFile horse = read_mesh(shared_meshes / "horse_quad.obj");
  EXPECT_EQ(horse.mesh.vertex_count(), 2400);
  EXPECT_EQ(horse.polygons.size(), 2398u);
  EXPECT_EQ(horse.mesh.face_count(), 4796);
  EXPECT_TRUE(std::all_of(horse.polygons.begin(), horse.polygons.end(), [](const auto& p) { return p.size() == 4; }));
}

TEST_F(IoTest, OffReadsTheColouredCactus) {
  REQUIRE_SHARED(shared_meshes / "cactus.off");
  const MeshFile cactus = read_mesh(shared_meshes / "cactus.off");
  EXPECT_EQ(cactus.mesh.vertex_count(), 620);
  EXPECT_EQ(cactus.mesh.face_count(), 1236);
  EXPECT_EQ(cactus.mesh.V(0, 0), 0.0687881);  // the colour values are not taken as coordinates
  EXPECT_EQ(cactus.mesh.V(0, 2), -0.0243483);
  EXPECT_TRUE(diagnose_mesh(cactus.mesh).closed);
}

TEST_F(IoTest, OffVariantsCommentsAndLayout) {
  const std::string tetra_faces = "3 0 2 1\n3 0 1 3 255 0 0\n3 1 2 3 0.5 0.5 0.5 1\n3 0 3 2\n";
  const std::vector<std::pair<std::string, std::string>> variants = {
      {"plain.off", "OFF\r\n4 4 6\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n0 0 1\r\n" + tetra_faces},
      {"counts_on_header_line.off", "OFF 4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n" + tetra_faces},
      {"comments.off", "# a tetrahedron\n\nOFF # header\n\n# counts next\n4 4 0\n0 0 0 # first\n1 0 0\n\n"
                       "0 1 0\n0 0 1\n# faces\n" + tetra_faces + "\n\n"},
      {"normals.off", "NOFF\n4 4 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n0 0 1 0 0 1\n" + tetra_faces},
      {"colours.off", "COFF\n4 4 0\n0 0 0 1 0 0 1\n1 0 0 1 0 0 1\n0 1 0 1 0 0 1\n0 0 1 1 0 0 1\n" + tetra_faces},
      {"both.off", "CNOFF\n4 4 0\n0 0 0 0 0 1 9 9 9 9\n1 0 0 0 0 1 9 9 9 9\n0 1 0 0 0 1 9 9 9 9\n"
                   "0 0 1 0 0 1 9 9 9 9\n" + tetra_faces},
  };
  for (const auto& [name, contents] : variants) {
    SCOPED_TRACE(name);
    const MeshFile file = read_mesh(write_file(name, contents));
    ASSERT_EQ(file.mesh.vertex_count(), 4);
    EXPECT_EQ(file.mesh.V.row(3), Eigen::RowVector3d(0, 0, 1));
    EXPECT_EQ(file.polygons, (std::vector<std::vector<int>>{{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}}));
    EXPECT_TRUE(diagnose_mesh(file.mesh).closed);
  }
}

TEST_F(IoTest, PlyWithExtraPropertiesElementsAndMixedPolygons) {
  using Encoding = PlyBody::Encoding;
  for (Encoding encoding : {Encoding::Ascii, Encoding::LittleEndian, Encoding::BigEndian}) {
    SCOPED_TRACE(static_cast<int>(encoding));
    const MeshFile file = read_mesh(write_file("pyramid.ply", pyramid_ply(encoding)));
    ASSERT_EQ(file.mesh.vertex_count(), 5);
    EXPECT_EQ(file.mesh.V.row(4), Eigen::RowVector3d(0.5, 0.5, 0.75));
    EXPECT_EQ(file.mesh.V.row(2), Eigen::RowVector3d(1, 1, 0));
    EXPECT_EQ(file.polygons, (std::vector<std::vector<int>>{{0, 3, 2, 1}, {0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {3, 0, 4}}));
    EXPECT_EQ(file.triangle_polygon, (std::vector<int>{0, 0, 1, 2, 3, 4}));
    const MeshDiagnostics d = diagnose_mesh(file.mesh);
    EXPECT_TRUE(d.closed);
    EXPECT_GT(d.volume, 0);
  }
}

TEST_F(IoTest, PlyWrittenAsBinaryLittleEndianDoubles) {
  const MeshFile pyramid = read_mesh(write_file("pyramid.ply", pyramid_ply(PlyBody::Encoding::BigEndian)));
  const Eigen::MatrixX3d moved = pyramid.mesh.V / 3.0;
  write_mesh(dir_ / "out.ply", pyramid, moved);
  const std::string bytes = read_bytes(dir_ / "out.ply");
  expect_contains(bytes, "format binary_little_endian 1.0\n");
  expect_contains(bytes, "property double x\n");
  expect_contains(bytes, "property list uchar int vertex_indices\n");
  const MeshFile back = read_mesh(dir_ / "out.ply");
  EXPECT_TRUE(same_values(back.mesh.V, moved));
  EXPECT_EQ(back.polygons, pyramid.polygons);
}

TEST_F(IoTest, PlyIndexListTypesAndVertexIndexName) {
  PlyBody body(PlyBody::Encoding::LittleEndian);
  for (double x : {0.0, 1.0, 0.0}) body(x)(x * 2)(std::int16_t(3));
  body(std::uint16_t(3))(std::uint32_t(0))(std::uint32_t(1))(std::uint32_t(2));
  const MeshFile file = read_mesh(write_file(
      "types.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float64 x\nproperty double y\n"
                   "property int16 z\nelement face 1\nproperty list uint16 uint32 vertex_index\nend_header\n" +
                       body.data()));
  EXPECT_EQ(file.mesh.V.row(1), Eigen::RowVector3d(1, 2, 3));
  EXPECT_EQ(file.polygons, (std::vector<std::vector<int>>{{0, 1, 2}}));
}

TEST_F(IoTest, StlBinaryAndAsciiSoupsWeldToTheCube) {
  const Mesh cube = make_box(Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 2, 3), 1);
  ASSERT_EQ(cube.face_count(), 12);
  write_mesh(dir_ / "cube.stl", cube);
  EXPECT_EQ(fs::file_size(dir_ / "cube.stl"), 84u + 50u * 12u);
  const fs::path ascii = write_file("cube_ascii.STL", ascii_stl(cube));
  for (const fs::path& path : {dir_ / "cube.stl", ascii}) {
    SCOPED_TRACE(path.string());
    const MeshFile file = read_mesh(path);
    EXPECT_EQ(file.mesh.vertex_count(), 8);
    EXPECT_EQ(file.mesh.face_count(), 12);
    EXPECT_TRUE(has_warning_containing(file, "welded 36 triangle corners into 8 vertices (28 duplicates merged)"));
    const MeshDiagnostics d = diagnose_mesh(file.mesh);
    EXPECT_TRUE(d.closed);
    EXPECT_TRUE(d.manifold);
    EXPECT_NEAR(d.volume, 2 * 3 * 4, 1e-9);
  }
}

TEST_F(IoTest, StlBinaryWhoseHeaderStartsWithSolid) {
  write_mesh(dir_ / "cube.stl", make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1));
  std::string data = read_bytes(dir_ / "cube.stl");
  data.replace(0, 10, "solid cube");  // as some exporters write binary files
  EXPECT_EQ(read_mesh(write_file("solid.stl", data)).mesh.vertex_count(), 8);
}

TEST_F(IoTest, StlSliversWithCoincidentCornersAreDropped) {
  Mesh cube = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1);
  cube.F.conservativeResize(13, 3);
  cube.F.row(12) << 0, 0, 1;  // corners 0 and 1 weld together
  const MeshFile file = read_mesh(write_file("sliver.stl", ascii_stl(cube)));
  EXPECT_EQ(file.mesh.face_count(), 12);
  EXPECT_TRUE(has_warning_containing(file, "1 face with fewer than 3 distinct vertices dropped (the first at "));
}

TEST_F(IoTest, EveryReaderDropsFacesOfFewerThanThreeDistinctVertices) {
  // One rule for all formats: a face whose corners are fewer than 3 distinct vertices
  // has no area and no topology. STL dropped such slivers while OBJ, OFF and PLY refused
  // the whole file for one; now each drops them, with one warning per file naming how
  // many and the first, and the rest of the mesh is the same whatever the format.
  const Mesh cube = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1);
  std::vector<std::array<int, 3>> faces;
  for (Eigen::Index f = 0; f < 12; ++f) {
    faces.push_back({cube.F(f, 0), cube.F(f, 1), cube.F(f, 2)});
    if (f == 4) faces.push_back({2, 2, 5});  // consecutive repeat: 2 distinct corners
    if (f == 9) faces.push_back({3, 6, 3});  // cyclic repeat
  }
  const auto [obj, off, ply] = indexed_texts(cube.V, faces);
  Mesh slivers = cube;
  slivers.F.conservativeResize(14, 3);
  slivers.F.row(12) << 2, 2, 5;
  slivers.F.row(13) << 3, 6, 3;
  const std::vector<std::pair<std::string, std::string>> files = {
      {"slivers.obj", obj}, {"slivers.off", off}, {"slivers.ply", ply}, {"slivers.stl", ascii_stl(slivers)}};
  for (const auto& [name, text] : files) {
    SCOPED_TRACE(name);
    const MeshFile file = read_mesh(write_file(name, text));
    EXPECT_EQ(file.mesh.face_count(), 12);
    EXPECT_EQ(file.polygons.size(), 12u);
    EXPECT_TRUE(has_warning_containing(file, "2 faces with fewer than 3 distinct vertices dropped (the first at " +
                                                 (dir_ / name).string() + ":"));
    EXPECT_EQ(std::count_if(file.warnings.begin(), file.warnings.end(),
                            [](const std::string& w) { return w.find("dropped") != std::string::npos; }),
              1);
    const MeshDiagnostics d = diagnose_mesh(file.mesh);
    EXPECT_TRUE(d.closed);
    EXPECT_NEAR(d.volume, 1.0, 1e-12);
    if (name != "slivers.stl") {  // the indexed formats keep the vertex order: the same faces
      EXPECT_EQ(file.mesh.F, cube.F);
    }
  }
  // The OBJ names the line of the first one (8 vertices, 5 faces, then the sliver).
  EXPECT_TRUE(has_warning_containing(read_mesh(dir_ / "slivers.obj"), "slivers.obj:14)"));
  // A face that is not a simple polygon is still refused: it has area, but no one way to
  // triangulate it that the file meant.
  try {
    read_mesh(write_file("bowtie.obj", obj + "f 1 2 1 3\n"));
    ADD_FAILURE() << "no exception";
  } catch (const InvalidInput& e) {
    expect_contains(e.what(), "bowtie.obj:23: face uses a vertex twice (not a simple polygon)");
  }
}

TEST_F(IoTest, EveryTextReaderSkipsAByteOrderMark) {
  // A UTF-8 byte order mark (Windows editors write one) was part of the first token: an
  // OBJ lost its first vertex with only a warning, and its faces used the wrong vertices;
  // OFF, PLY and ASCII STL refused the file.
  const std::string bom = "\xef\xbb\xbf";
  const Mesh cube = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1);
  const auto [obj, off, ply] = indexed_texts(cube.V, face_list(cube.F));
  write_mesh(dir_ / "binary.ply", cube);  // a binary PLY's header is text too
  const std::vector<std::pair<std::string, std::string>> files = {
      {"m.obj", obj}, {"m.off", off}, {"m.ply", ply}, {"m.stl", ascii_stl(cube)}, {"b.ply", read_bytes(dir_ / "binary.ply")}};
  for (const auto& [name, text] : files) {
    SCOPED_TRACE(name);
    const MeshFile plain = read_mesh(write_file(name, text));
    const MeshFile marked = read_mesh(write_file("bom_" + name, bom + text));
    EXPECT_EQ(marked.mesh.V, plain.mesh.V);
    EXPECT_EQ(marked.mesh.F, plain.mesh.F);
    EXPECT_EQ(marked.warnings.size(), plain.warnings.size());  // (an STL's welding note)
  }
  // Lines are counted as before: the mark is on line 1.
  try {
    read_mesh(write_file("bad.obj", bom + "v 0 0 0\nv 1 x 0\n"));
    ADD_FAILURE() << "no exception";
  } catch (const InvalidInput& e) {
    expect_contains(e.what(), "bad.obj:2: malformed number 'x'");
  }
  // Only at the start: elsewhere it is no blank.
  EXPECT_THAT(invalid_input_message(write_file("late.off", "OFF\n" + bom + "8 12 0\n")), ::testing::HasSubstr("late.off:2:"));
}

TEST_F(IoTest, RepeatedConsecutiveVerticesAreCollapsedWithAWarning) {
  const MeshFile file = read_mesh(write_file("repeat.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 2 3 4 1\n"));
  EXPECT_EQ(file.polygons, (std::vector<std::vector<int>>{{0, 1, 2, 3}}));
  EXPECT_TRUE(has_warning_containing(file, "repeat.obj:5: face repeats consecutive vertices"));
}

// The front ends refuse an output that would replace an input by this test.
TEST_F(IoTest, SameFileKnowsAFileByItsIdentityAndAFileToBeByItsName) {
  const fs::path file = write_file("mesh.obj", "v 0 0 0\n");
  fs::create_directories(dir_ / "sub");
  fs::create_hard_link(file, dir_ / "link.obj");
  fs::create_symlink(file, dir_ / "symlink.obj");
  EXPECT_TRUE(same_file(file, dir_ / "sub" / ".." / "mesh.obj"));
  EXPECT_TRUE(same_file(file, dir_ / "link.obj"));
  EXPECT_TRUE(same_file(dir_ / "symlink.obj", file));
  EXPECT_FALSE(same_file(file, dir_ / "other.obj"));
  // Files still to be written are one when their names resolve to one.
  EXPECT_TRUE(same_file(dir_ / "new.obj", dir_ / "sub" / ".." / "new.obj"));
  EXPECT_FALSE(same_file(dir_ / "new.obj", dir_ / "new2.obj"));
  EXPECT_FALSE(same_file(dir_ / "new.obj", file));
}

// --- the shared meshes and speed ------------------------------------------------------------

TEST_F(IoTest, SharedMeshesHaveTheDocumentedCounts) {
  struct Expected {
    const char* name;
    int vertices, faces;  // faces as in the file (polygons)
  };
  for (const Expected& e : {Expected{"cactus.off", 620, 1236}, Expected{"cactus_5k.obj", 5261, 10518},
                            Expected{"horse_quad.obj", 2400, 2398}, Expected{"horse_tri.off", 2400, 4796},
                            Expected{"horse_6k.obj", 6013, 12022}, Expected{"decimated-knight.off", 502, 1000},
                            Expected{"armadillo.obj", 43243, 86482}, Expected{"cylinder.obj", 220, 202},
                            Expected{"xcylinder.obj", 42, 80}}) {
    SCOPED_TRACE(e.name);
    REQUIRE_SHARED(shared_meshes / e.name);
    const MeshFile file = read_mesh(shared_meshes / e.name);
    EXPECT_EQ(file.mesh.vertex_count(), e.vertices);
    EXPECT_EQ(static_cast<int>(file.polygons.size()), e.faces);
    EXPECT_TRUE(file.warnings.empty()) << file.warnings.front();
    const MeshDiagnostics d = diagnose_mesh(file.mesh);
    EXPECT_TRUE(d.closed);
    EXPECT_TRUE(d.manifold);
    EXPECT_EQ(d.components, 1);
    EXPECT_EQ(d.inconsistently_oriented_edges, 0);
    EXPECT_EQ(d.vertices - d.edges + d.faces, 2);  // Euler characteristic of a sphere
  }
}

// The large meshes read whole (their speed is the bench's business, not a test's).
TEST_F(IoTest, LargeMeshesAreReadWhole) {
  for (const auto& [path, vertices] :
       {std::pair{shared_meshes / "armadillo.obj", 43243},
        std::pair{fs::path(SKELARAP_SHARED_DIR) / "bench" / "meshes" / "capsule_70802.off", 70802}}) {
    REQUIRE_SHARED(path);
    const MeshFile file = read_mesh(path);
    EXPECT_EQ(file.mesh.vertex_count(), vertices) << path;
    EXPECT_TRUE(diagnose_mesh(file.mesh).closed) << path;
  }
}

// --- bad input --------------------------------------------------------------------------

TEST_F(IoTest, BadInputNamesTheFileAndThePlace) {
  struct Case {
    std::string name, contents;
    std::vector<std::string> expected;  // pieces of the message, besides the file name
  };
  const std::string triangle_v = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  const std::string ply_header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                 "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const std::string ply_vertices = "0 0 0\n1 0 0\n0 1 0\n";
  const std::vector<Case> cases = {
      // OBJ
      {"malformed.obj", "v 0 0 0\nv 1 0 x\n", {":2:", "malformed number 'x'"}},
      {"plus_minus.obj", "v 0 0 +-1\n", {":1:", "malformed number"}},
      {"missing_coordinate.obj", "v 0 0\n", {":1:", "missing vertex z coordinate"}},
      {"nan.obj", triangle_v + "v nan 0 0\nf 1 2 3\n", {":4:", "non-finite"}},
      {"inf.obj", "v 0 0 0\nv 1 -inf 0\n", {":2:", "non-finite"}},
      {"huge.obj", "v 0 0 1e999\n", {":1:", "malformed number '1e999'"}},
      {"index_out_of_range.obj", triangle_v + "f 1 2 4\n", {":4:", "vertex index 4 out of range"}},
      {"index_zero.obj", triangle_v + "f 1 0 2\n", {":4:", "index 0"}},
      {"bad_index.obj", triangle_v + "f 1 2 3x\n", {":4:", "malformed vertex index '3x'"}},
      {"relative_before_first.obj", triangle_v + "f -1 -2 -4\n", {":4:", "relative vertex index -4"}},
      {"two_vertices.obj", triangle_v + "\n\nf 1 2\n", {":6:", "face has 2 vertices"}},
      {"repeated.obj", triangle_v + "f 1 1 2\n",  // its only face dropped
       {"no faces: 1 face with fewer than 3 distinct vertices dropped (the first at ", "repeated.obj:4)"}},
      {"not_simple.obj", triangle_v + "v 1 1 0\nf 1 2 1 3\n", {":5:", "not a simple polygon"}},
      {"bad_corner.obj", triangle_v + "f 1/1/1/1 2 3\n", {":4:", "malformed face corner"}},
      {"bad_texcoord.obj", triangle_v + "vt 0 0\nf 1/1 2/2 3/1\n", {":5:", "texture coordinate index 2 out of range"}},
      {"bad_normal.obj", triangle_v + "f 1//1 2//1 3//1\n", {":4:", "normal index 1 out of range"}},
      {"empty.obj", "# nothing\n", {"no vertices"}},
      {"no_faces.obj", triangle_v, {"no faces"}},
      // OFF
      {"bad_header.off", "OFFX\n3 1 0\n", {":1:", "expected an OFF header"}},
      {"empty.off", "\n# only a comment\n", {"empty file"}},
      {"empty.ply", "", {"empty.ply: empty file (expected a PLY header)"}},  // was "empty.ply:0: not a PLY file"
      {"missing_counts.off", "OFF\n", {":1:", "missing the vertex and face counts"}},
      {"negative_count.off", "OFF\n-3 1 0\n", {":2:", "vertex count -3 out of range"}},
      {"malformed.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 abc 0\n3 0 1 2\n", {":5:", "malformed number 'abc'"}},
      {"nan.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 nan 0\n3 0 1 2\n", {":5:", "non-finite"}},
      {"few_vertices.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n", {":5:", "after 3 of the 4 vertices"}},
      {"few_faces.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", {":6:", "after 1 of the 2 faces"}},
      {"extra_content.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 2 1\n", {":7:", "unexpected content"}},
      {"index_out_of_range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", {":6:", "index 3 out of range"}},
      {"short_face.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", {":6:", "face has 2 vertices"}},
      // Text after a face's indices or a vertex's coordinates was taken silently; after the
      // indices OFF has room for a colour only (1 to 4 numbers).
      {"face_text.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 extra\n", {":6:", "malformed number 'extra' for face colour"}},
      {"face_numbers.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 1 1 1 1 1\n",
       {":6:", "more than 4 numbers after the face's 3 vertex indices"}},
      {"vertex_text.off", "OFF\n3 1 0\n0 0 0\n1 0 0 x\n0 1 0\n3 0 1 2\n", {":4:", "malformed number 'x' for vertex data after x y z"}},
      {"long_face.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", {":6:", "missing face vertex index"}},
      {"huge_face.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n99999999999 0 1 2\n", {":6:", "missing"}},
      {"huge_counts.off", "OFF\n2000000000 2000000000 0\n0 0 0\n", {":3:", "after 1 of the 2000000000 vertices declared"}},
      {"repeated.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 1\n", {"no faces: 1 face", "repeated.off:6)"}},
      {"no_faces.off", "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", {"no faces"}},
      // PLY (ASCII: lines, binary: byte offsets and elements)
      {"not_ply.ply", "plx\n", {":1:", "not a PLY file"}},
      {"unknown_type.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty flot x\n", {":4:", "unknown property type 'flot'"}},
      {"unknown_list_type.ply", "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar integer vertex_indices\n",
       {":4:", "unknown property type 'integer'"}},
      {"unknown_format.ply", "ply\nformat binary_middle_endian 1.0\n", {":2:", "unknown PLY format"}},
      {"no_end_header.ply", "ply\nformat ascii 1.0\nelement vertex 3\n", {"no end_header"}},
      {"no_z.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nelement face 1\n"
                   "property list uchar int vertex_indices\nend_header\n", {":3:", "no property z"}},
      {"no_faces.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                       "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n", {"no face element"}},
      {"float_indices.ply", "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar float vertex_indices\n"
                            "end_header\n", {":3:", "integer count and index types"}},
      {"malformed.ply", ply_header + "0 0 0\n1 zero 0\n", {":11:", "malformed number 'zero'"}},
      {"nan.ply", ply_header + "0 0 0\n1 nan 0\n", {":11:", "non-finite"}},
      {"missing_data.ply", ply_header + ply_vertices, {":12:", "fewer elements than the header declares"}},
      {"extra_data.ply", ply_header + ply_vertices + "3 0 1 2\n3 0 2 1\n", {":14:", "unexpected data"}},
      {"index_out_of_range.ply", ply_header + ply_vertices + "3 0 1 7\n", {":13:", "index 7 out of range"}},
      {"fractional_index.ply", ply_header + ply_vertices + "3 0 1 1.5\n", {":13:", "not an integer"}},
      {"short_face.ply", ply_header + ply_vertices + "2 0 1\n", {":13:", "face has 2 vertices"}},
      // STL
      {"tiny.stl", "xyz", {"not an STL file"}},
      {"truncated.stl", std::string(80, ' ') + std::string("\x02\0\0\0", 4) + std::string(60, '\0'),
       {"byte 80", "declares 2 triangles", "truncated"}},
      {"malformed.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 zero\n", {":4:", "malformed number 'zero'"}},
      {"nan.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 nan\n", {":4:", "non-finite vertex coordinate"}},
      {"keyword.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\n",
       {":6:", "expected 'vertex', got 'endloop'"}},
      {"ends_early.stl", "solid s\nfacet normal 0 0 1\n", {":2:", "unexpected end of file, expected 'outer'"}},
      {"empty.stl", "solid s\nendsolid s\n", {"no vertices"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const fs::path path = write_file(c.name, c.contents);
    const std::string message = invalid_input_message(path);
    expect_contains(message, path.string());
    for (const std::string& piece : c.expected) expect_contains(message, piece);
  }
}

TEST_F(IoTest, BadBinaryInputNamesTheByteOffsetAndElement) {
  const std::string header = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                             "property float y\nproperty float z\nelement face 1\n"
                             "property list uchar int vertex_indices\nend_header\n";
  auto vertices = [](float bad) {
    PlyBody body(PlyBody::Encoding::LittleEndian);
    body(0.f)(0.f)(0.f)(1.f)(bad)(0.f)(0.f)(1.f)(0.f);
    return body.data();
  };
  auto face = [](int last) {
    PlyBody body(PlyBody::Encoding::LittleEndian);
    body(std::uint8_t(3))(0)(1)(last);
    return body.data();
  };
  const std::string valid = header + vertices(0) + face(2);
  ASSERT_EQ(read_mesh(write_file("valid.ply", valid)).mesh.face_count(), 1);

  const std::size_t data_start = header.size();
  struct Case {
    std::string name, contents;
    std::vector<std::string> expected;
  };
  const std::vector<Case> cases = {
      {"truncated_vertex.ply", valid.substr(0, data_start + 20),
       {"byte " + std::to_string(data_start + 20), "(vertex 1)", "truncated"}},
      {"truncated_face.ply", valid.substr(0, valid.size() - 1), {"(face 0)", "truncated"}},
      {"nan_vertex.ply", header + vertices(std::numeric_limits<float>::quiet_NaN()) + face(2),
       {"(vertex 1)", "non-finite"}},
      {"index_out_of_range.ply", header + vertices(0) + face(3), {"(face 0)", "index 3 out of range"}},
      {"negative_index.ply", header + vertices(0) + face(-1), {"(face 0)", "index -1 out of range"}},
      {"trailing_bytes.ply", valid + "xx", {"byte " + std::to_string(valid.size()), "2 bytes of unexpected data"}},
      {"huge_count.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty double x\n"
                         "property double y\nproperty double z\nelement face 2000000000\n"
                         "property list uchar int vertex_indices\nend_header\nabc",
       {"(vertex 0)", "truncated"}},
      {"huge_list.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty double x\n"
                        "property double y\nproperty double z\nelement junk 1\nproperty list uint uint dummy\n"
                        "element face 0\nproperty list uchar int vertex_indices\nend_header\n\xff\xff\xff\xff",
       {"(junk 0)", "truncated"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const fs::path path = write_file(c.name, c.contents);
    const std::string message = invalid_input_message(path);
    expect_contains(message, path.string());
    for (const std::string& piece : c.expected) expect_contains(message, piece);
  }

  // Binary STL: non-finite coordinates name the triangle.
  write_mesh(dir_ / "cube.stl", make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1));
  std::string stl = read_bytes(dir_ / "cube.stl");
  const float inf = std::numeric_limits<float>::infinity();
  std::memcpy(stl.data() + 84 + 50 * 2 + 12, &inf, sizeof inf);  // triangle 2, first corner x
  const std::string message = invalid_input_message(write_file("inf.stl", stl));
  expect_contains(message, "(triangle 2)");
  expect_contains(message, "non-finite");
}

TEST_F(IoTest, MissingOrUnreadableFileIsAnIoError) {
  const fs::path missing = dir_ / "missing.obj";
  try {
    read_mesh(missing);
    FAIL() << "no exception";
  } catch (const IoError& e) {
    expect_contains(e.what(), missing.string());
  }
  fs::create_directory(dir_ / "folder.off");
  EXPECT_THROW(read_mesh(dir_ / "folder.off"), IoError);
  EXPECT_THROW(read_mesh(dir_ / "file.unknown"), InvalidInput);
}

TEST_F(IoTest, NoCrashOnTruncatedOrCorruptedFiles) {
  // A small fuzz: every prefix and random byte changes of a valid file of each kind must
  // either read or throw InvalidInput.
  const Mesh cube = make_box(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1);
  std::vector<fs::path> samples;
  for (const char* name : {"s.obj", "s.off", "s.ply", "s.stl"}) {
    write_mesh(dir_ / name, cube);
    samples.push_back(dir_ / name);
  }
  samples.push_back(write_file("ascii.ply", pyramid_ply(PlyBody::Encoding::Ascii)));
  samples.push_back(write_file("big.ply", pyramid_ply(PlyBody::Encoding::BigEndian)));
  samples.push_back(write_file("ascii.stl", ascii_stl(cube)));
  samples.push_back(write_file("attributes.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3//1\n"));
  std::mt19937 random(12345);
  for (const fs::path& sample : samples) {
    SCOPED_TRACE(sample.string());
    const std::string data = read_bytes(sample);
    std::vector<std::string> variants;
    for (std::size_t n = 0; n < data.size(); n += 1 + data.size() / 300) variants.push_back(data.substr(0, n));
    const char replacements[] = {'\0', '\n', ' ', '-', '9', '/', '\xff', 'e', '.'};
    for (int i = 0; i < 300; ++i) {
      std::string changed = data;
      changed[random() % changed.size()] = replacements[random() % sizeof replacements];
      variants.push_back(changed);
    }
    const fs::path path = dir_ / ("fuzz" + sample.extension().string());
    for (const std::string& variant : variants) {
      fs::remove(path);  // (rewriting a file in place is slow: the file system flushes it)
      std::ofstream(path, std::ios::binary) << variant;
      try {
        const MeshFile file = read_mesh(path);
        validate_mesh(file.mesh, "fuzzed");
      } catch (const InvalidInput&) {
      }
    }
  }
}

// --- writing safely -------------------------------------------------------------------------

TEST_F(IoTest, WritingIntoAMissingFolderIsAnIoErrorAndWritesNothing) {
  const fs::path path = dir_ / "no" / "such" / "folder" / "out.obj";
  for (const char* name : {"out.obj", "out.off", "out.ply", "out.stl"}) {
    const fs::path target = path.parent_path() / name;
    try {
      write_mesh(target, make_icosphere(1, 0));
      FAIL() << "no exception";
    } catch (const IoError& e) {
      expect_contains(e.what(), target.string());
    }
  }
  EXPECT_FALSE(fs::exists(dir_ / "no"));
  EXPECT_THROW(write_text_file_atomically(dir_ / "no" / "a.txt", "x"), IoError);
  EXPECT_THROW(write_line_set(dir_ / "no" / "a.obj", Eigen::MatrixX3d::Zero(2, 3), {{0, 1}}), IoError);
  EXPECT_TRUE(folder_entries().empty());
}

TEST_F(IoTest, AFailedWriteLeavesTheExistingFileUntouched) {
  const Mesh sphere = make_icosphere(1, 1);
  for (const char* name : {"keep.obj", "keep.off", "keep.ply", "keep.stl"}) {
    SCOPED_TRACE(name);
    const fs::path path = dir_ / name;
    write_mesh(path, sphere);
    const std::string before = read_bytes(path);
    const MeshFile file = read_mesh(path);

    Eigen::MatrixX3d bad = file.mesh.V;
    bad(7, 1) = std::numeric_limits<double>::quiet_NaN();
    try {
      write_mesh(path, file, bad);
      FAIL() << "no exception";
    } catch (const InvalidInput& e) {
      expect_contains(e.what(), path.string());
      expect_contains(e.what(), "vertex 7");
    }
    Mesh bad_faces = sphere;
    bad_faces.F(3, 2) = 1000;
    EXPECT_THROW(write_mesh(path, bad_faces), InvalidInput);
    EXPECT_EQ(read_bytes(path), before);
  }
  // A folder in the way of the rename: IoError, and the temporary file is removed.
  fs::create_directory(dir_ / "taken.obj");
  fs::create_directory(dir_ / "taken.obj" / "inside");
  EXPECT_THROW(write_mesh(dir_ / "taken.obj", sphere), IoError);
  EXPECT_EQ(folder_entries(), (std::vector<std::string>{"keep.obj", "keep.off", "keep.ply", "keep.stl", "taken.obj"}));
}

TEST_F(IoTest, AVertexOutsideTheFloatRangeIsRefusedNamingTheStlFile) {
  // The message was "cannot write STL: vertex 1 ...", without the file.
  const fs::path path = dir_ / "keep.stl";
  Mesh m = make_icosphere(1, 1);
  write_mesh(path, m);
  const std::string before = read_bytes(path);
  m.V(1, 0) = 1e300;  // finite, but no float holds it
  try {
    write_mesh(path, m);
    FAIL() << "no exception";
  } catch (const InvalidInput& e) {
    expect_contains(e.what(), "cannot write " + path.string() + ": STL: vertex 1 is outside the float range");
  }
  EXPECT_EQ(read_bytes(path), before);
  EXPECT_EQ(folder_entries(), (std::vector<std::string>{"keep.stl"}));
}

TEST_F(IoTest, StlRefusesGeometryThatSinglePrecisionCollapses) {
  // Unit-size triangles 1e12 from the origin (a float's step there is 65,536: the sphere
  // moved along x flattens into a plane, moved along every axis into a point), or a mesh of
  // size 1e-46 (below the smallest float): written with exit 0, read back as "dropped 2
  // triangles" or "no faces". Now refused, nothing written; the message says how many
  // triangles and where the double-precision formats are.
  const fs::path path = dir_ / "keep.stl";
  const Mesh sphere = make_icosphere(1, 1);
  write_mesh(path, sphere);
  const std::string before = read_bytes(path);
  const Mesh flat = test::translated(sphere, Eigen::RowVector3d(1e12, 0, 0));
  const Mesh point = test::translated(sphere, Eigen::RowVector3d(1e12, 1e12, 1e12));
  const Mesh tiny{sphere.V * 1e-46, sphere.F};
  for (const Mesh* m : {&flat, &point, &tiny}) {
    try {
      write_mesh(path, *m);
      ADD_FAILURE() << "no exception";
    } catch (const InvalidInput& e) {
      expect_contains(e.what(), "cannot write " + path.string() + ": STL: rounded to single precision, ");
      expect_contains(e.what(), " of the " + std::to_string(sphere.face_count()) + " triangles lose their shape");
      expect_contains(e.what(), "OBJ, OFF and PLY keep double precision");
    }
    EXPECT_TRUE(read_bytes(path) == before);
    EXPECT_EQ(folder_entries(), (std::vector<std::string>{"keep.stl"}));
  }
  // A sliver in double precision already is not the format's doing: written as it is.
  Mesh sliver = sphere;
  sliver.V.row(sphere.F(0, 2)) = 0.5 * (sphere.V.row(sphere.F(0, 0)) + sphere.V.row(sphere.F(0, 1)));
  EXPECT_NO_THROW(write_mesh(dir_ / "sliver.stl", sliver));
  // Far, but coarse enough for floats there: written.
  const Mesh coarse{sphere.V * 1e8, sphere.F};
  EXPECT_NO_THROW(write_mesh(dir_ / "coarse.stl", test::translated(coarse, Eigen::RowVector3d(1e12, 0, 0))));
}

TEST_F(IoTest, AtomicTextFilesAndLineSets) {
  const fs::path text = dir_ / "notes.txt";
  write_text_file_atomically(text, "first");
  write_text_file_atomically(text, std::string("second\0binary", 13));
  EXPECT_EQ(read_bytes(text), std::string("second\0binary", 13));

  Eigen::MatrixX3d points(3, 3);
  points << 0, 0, 0, 0.1, 0, 0, 0, 0, 1.0 / 3.0;
  write_line_set(dir_ / "skeleton.obj", points, {{0, 1}, {1, 2}});
  const std::string lines = read_bytes(dir_ / "skeleton.obj");
  expect_contains(lines, "\nv 0 0 0\nv 0.1 0 0\nv 0 0 0.3333333333333333\nl 1 2\nl 2 3\n");
  EXPECT_THROW(write_line_set(dir_ / "bad.obj", points, {{0, 3}}), InvalidInput);
  // OBJ text under another format's name is refused (Python's write_line_set("x.off") wrote it).
  try {
    write_line_set(dir_ / "lines.off", points, {{0, 1}});
    ADD_FAILURE() << "a line set named .off was written";
  } catch (const InvalidInput& e) {
    expect_contains(e.what(), "lines.off: a line set is written as OBJ, so its name must end in .obj");
  }
  points(1, 1) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(write_line_set(dir_ / "bad.obj", points, {{0, 1}}), InvalidInput);
  EXPECT_EQ(folder_entries(), (std::vector<std::string>{"notes.txt", "skeleton.obj"}));
}

TEST_F(IoTest, AMeshOutputNameIsCheckedBeforeAnyWork) {
  // `deform -o out.xyz` failed only after the solve, when write_mesh looked at the name.
  for (const char* name : {"out.obj", "OUT.OFF", "out.ply", "out.stl"}) EXPECT_NO_THROW(check_mesh_output_name(dir_ / name)) << name;
  // What no writer takes, and (with assimp) a scene format that assimp reads but skelarap
  // does not write.
  std::vector<std::pair<std::string, std::string>> refused = {{"out.xyz", "unknown mesh format '.xyz' (skelarap writes .obj"},
                                                              {"out", "unknown mesh format ''"}};
  if (have_scene_formats()) refused.push_back({"out.3ds", "assimp reads .3ds but skelarap writes scenes only as .gltf"});
  for (const auto& [name, message] : refused) {
    try {
      check_mesh_output_name(dir_ / name);
      ADD_FAILURE() << name << " was accepted";
    } catch (const InvalidInput& e) {
      expect_contains(e.what(), "cannot write " + (dir_ / name).string() + ": " + message);
    }
  }
  EXPECT_TRUE(folder_entries().empty());
  // A folder given as the output (-o out/) is called a folder, not a format ''.
  fs::create_directory(dir_ / "out");
  try {
    check_mesh_output_name(dir_ / "out");
    ADD_FAILURE() << "a folder was accepted";
  } catch (const InvalidInput& e) {
    expect_contains(e.what(), "cannot write " + (dir_ / "out").string() + ": it is a folder; give the file's name in it (" +
                                  (dir_ / "out" / "bent.obj").string() + ")");
  }
}

TEST_F(IoTest, TheFilesOfAGltfAreTheOnesItNames) {
  // An input .gltf reads its external buffers and images: an output onto one of them
  // rewrote the input's data (the CLI refuses it with this list).
  write_file("scene.gltf", R"({"asset":{"version":"2.0"},
      "buffers":[{"uri":"data.bin","byteLength":4},{"uri":"data:application/octet-stream;base64,AAAA","byteLength":3}],
      "images":[{"uri":"textures/skin.png"},{"bufferView":0,"mimeType":"image/png"}]})");
  EXPECT_EQ(files_read_by_read_mesh(dir_ / "scene.gltf"),
            (std::vector<fs::path>{dir_ / "scene.gltf", dir_ / "data.bin", dir_ / "textures/skin.png"}));
  // A .glb's first chunk is the same JSON.
  const std::string json = R"({"buffers":[{"byteLength":4},{"uri":"more.bin","byteLength":4}]})";
  std::string glb = "glTF";
  const auto u32 = [&](std::uint32_t v) { glb.append(reinterpret_cast<const char*>(&v), 4); };
  u32(2), u32(static_cast<std::uint32_t>(20 + json.size())), u32(static_cast<std::uint32_t>(json.size()));
  glb += "JSON" + json;
  write_file("scene.glb", glb);
  EXPECT_EQ(files_read_by_read_mesh(dir_ / "scene.glb"), (std::vector<fs::path>{dir_ / "scene.glb", dir_ / "more.bin"}));
  // Not glTF, not JSON, not there: the file alone (read_mesh says what is wrong).
  write_file("broken.gltf", "{ not json");
  for (const char* name : {"broken.gltf", "missing.gltf", "mesh.obj"})
    EXPECT_EQ(files_read_by_read_mesh(dir_ / name), std::vector<fs::path>{dir_ / name}) << name;
  EXPECT_EQ(files_written_by_write_mesh(dir_ / "out.obj"), std::vector<fs::path>{dir_ / "out.obj"});
}

TEST_F(IoTest, AFailedOutputTakesBackTheOutputsWrittenBeforeIt) {
  // `deform -o keep.obj --report DIR` replaced keep.obj, then failed on the report.
  const fs::path kept = write_file("keep.obj", "old mesh\n"), fresh = dir_ / "fresh.json", folder = dir_ / "report.json";
  fs::create_directory(folder);
  const std::vector<std::string> before = folder_entries();
  try {
    OutputTransaction written;
    write_mesh(written.will_write(kept), make_icosphere(1, 0));
    write_text_file_atomically(written.will_write(fresh), "new\n");
    written.create_folders(dir_ / "made" / "deeper");
    write_text_file_atomically(written.will_write(dir_ / "made" / "deeper" / "x.txt"), "x\n");
    write_text_file_atomically(written.will_write(folder), "report\n");  // a folder: refused
    ADD_FAILURE() << "a folder was written over";
  } catch (const IoError& e) {
    expect_contains(e.what(), "cannot write " + folder.string() + ": it is a folder");
  }
  EXPECT_EQ(read_bytes(kept), "old mesh\n");
  EXPECT_EQ(folder_entries(), before);  // the new file and folders gone, no hidden copy left
  // Committed, the new files stay and the old ones' copies go.
  {
    OutputTransaction written;
    write_text_file_atomically(written.will_write(kept), "new mesh\n");
    write_text_file_atomically(written.will_write(fresh), "new\n");
    written.commit();
  }
  EXPECT_EQ(read_bytes(kept), "new mesh\n");
  EXPECT_EQ(read_bytes(fresh), "new\n");
  EXPECT_EQ(folder_entries(), (std::vector<std::string>{"fresh.json", "keep.obj", "report.json"}));
  // A symbolic link is put back as the link it was, its target untouched.
  fs::create_symlink("fresh.json", dir_ / "link.json");
  {
    OutputTransaction written;
    write_text_file_atomically(written.will_write(dir_ / "link.json"), "replaced\n");
  }
  EXPECT_TRUE(fs::is_symlink(dir_ / "link.json"));
  EXPECT_EQ(read_bytes(dir_ / "link.json"), "new\n");
}

TEST_F(IoTest, AFailedWriteOverAFileLeavesNoHiddenCopyOfIt) {
  // The file was never replaced, so the rollback's rename of its hidden hard link onto it
  // did nothing (rename(2) of two names of one file): `.e.json.keep-<hex>` stayed.
  const fs::path mesh = write_file("e.obj", "old mesh\n"), text = write_file("e.json", "old\n");
  const std::vector<std::string> before = folder_entries();
  Eigen::MatrixX3d bad = make_icosphere(1, 0).V;
  bad(2, 0) = std::numeric_limits<double>::infinity();
  try {
    OutputTransaction written;
    write_mesh(written.will_write(mesh), Mesh{bad, make_icosphere(1, 0).F});
    ADD_FAILURE() << "a non-finite vertex was written";
  } catch (const InvalidInput& e) {
    expect_contains(e.what(), "vertex 2");
  }
  EXPECT_EQ(read_bytes(mesh), "old mesh\n");
  EXPECT_EQ(folder_entries(), before);
  // A write that the disk refuses (a file size limit, as a full disk would): in a child,
  // so that the limit does not outlive the case.
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    signal(SIGXFSZ, SIG_IGN);  // write(2) fails with EFBIG instead
    const rlimit none{0, 0};
    setrlimit(RLIMIT_FSIZE, &none);
    try {
      OutputTransaction written;
      write_text_file_atomically(written.will_write(text), "new\n");
    } catch (const IoError& e) {
      _exit(std::string(e.what()) == "cannot write " + text.string() + ": " + std::strerror(EFBIG) ? 0 : 2);
    }
    _exit(3);  // written
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "child status " << status;
  EXPECT_EQ(read_bytes(text), "old\n");
  EXPECT_EQ(folder_entries(), before);
}

TEST_F(IoTest, AFileWrittenTwiceInARunIsKeptOnce) {
  // Each will_write kept another hidden copy: a script that saves one screenshot over and
  // over held every version on the disk until its end. The first one is what a rollback
  // puts back, and the only one kept.
  const fs::path shot = write_file("shot.png", "before the run\n");
  {
    OutputTransaction written;
    for (int k = 0; k < 3; ++k) {
      write_text_file_atomically(written.will_write(shot), "version " + std::to_string(k) + "\n");
      write_text_file_atomically(written.will_write(dir_ / "." / "fresh.txt"), "new\n");  // (a new file, by another spelling)
    }
    EXPECT_EQ(folder_entries().size(), 3u);  // the two files and one hidden copy
  }
  EXPECT_EQ(read_bytes(shot), "before the run\n");
  EXPECT_EQ(folder_entries(), std::vector<std::string>{"shot.png"});
}

TEST_F(IoTest, ARollBackSaysWhetherItTookAnythingBack) {
  // The editor said "the files the script wrote are taken back" for a script whose one
  // write had failed (nothing written) or had gone to a device: roll_back() tells.
  const fs::path kept = write_file("kept.obj", "old\n"), fresh = dir_ / "fresh.json";
  {
    OutputTransaction written;
    written.will_write(fresh);  // named, never written
    written.will_write(kept);   // named, its write failed: still the file that was there
    written.will_write(fs::path("/dev/null"));
    write_text_file_atomically("/dev/null", "in place\n");
    EXPECT_FALSE(written.roll_back());
  }
  EXPECT_EQ(read_bytes(kept), "old\n");
  EXPECT_EQ(folder_entries(), std::vector<std::string>{"kept.obj"});
  for (const fs::path& target : {fresh, kept}) {
    SCOPED_TRACE(target);
    OutputTransaction written;
    write_text_file_atomically(written.will_write(target), "new\n");
    EXPECT_TRUE(written.roll_back());
    EXPECT_FALSE(written.roll_back());  // done once: the destructor has nothing left either
  }
  EXPECT_EQ(read_bytes(kept), "old\n");
  EXPECT_EQ(folder_entries(), std::vector<std::string>{"kept.obj"});
}

TEST_F(IoTest, TheLongestFileNameIsWritten) {
  // The temporary name added 22 characters: a 250-character name failed with "File name
  // too long" after the work.
  const long name_max = pathconf(dir_.c_str(), _PC_NAME_MAX);
  if (name_max <= 0) GTEST_SKIP() << "the folder has no limit on names";
  const std::string stem(static_cast<std::size_t>(name_max) - 4, 'n');
  const fs::path mesh = dir_ / (stem + ".obj"), text = dir_ / (stem + ".txt");
  write_mesh(mesh, make_icosphere(1, 0));
  write_text_file_atomically(text, "first\n");
  {
    OutputTransaction written;  // and its hidden copies of the files there
    write_mesh(written.will_write(mesh), make_icosphere(1, 1));
    write_text_file_atomically(written.will_write(text), "second\n");
  }
  EXPECT_EQ(read_mesh(mesh).mesh.V.rows(), make_icosphere(1, 0).V.rows());
  EXPECT_EQ(read_bytes(text), "first\n");
  if (have_scene_formats()) write_mesh(dir_ / (stem.substr(1) + ".gltf"), make_icosphere(1, 0));  // and its .bin
  std::vector<std::string> expected = {stem + ".obj", stem + ".txt"};
  if (have_scene_formats()) expected.insert(expected.begin(), {stem.substr(1) + ".bin", stem.substr(1) + ".gltf"});
  EXPECT_EQ(folder_entries(), expected);
}

TEST_F(IoTest, AWriteThatCannotBeMadeSaysWhy) {
  // The writers said "No such file or directory", "Not a directory", "File name too long"
  // (the errno of the temporary file or of the rename): now the folder or the name, as
  // the CLI's checks before the work say it.
  const fs::path notes = write_file("notes.txt", "a file\n");
  const long name_max = pathconf(dir_.c_str(), _PC_NAME_MAX);
  std::vector<std::pair<fs::path, std::string>> cases = {
      {dir_ / "missing" / "a.obj", "the folder " + (dir_ / "missing").string() + " does not exist"},
      {notes / "a.obj", notes.string() + " is not a folder"}};
  if (name_max > 0)
    cases.push_back({dir_ / (std::string(static_cast<std::size_t>(name_max) - 3, 'n') + ".obj"),
                     "the name is " + std::to_string(name_max + 1) + " bytes long, and the folder " + dir_.string() +
                         " takes at most " + std::to_string(name_max)});
  for (const auto& refused : cases) {
    const fs::path& path = refused.first;  // not a structured binding: the lambdas capture it (clang 14)
    const std::string& reason = refused.second;
    SCOPED_TRACE(path.string());
    const auto expect_refused = [&](const std::function<void()>& write) {
      try {
        write();
        ADD_FAILURE() << "written";
      } catch (const IoError& e) {
        expect_contains(e.what(), "cannot write " + path.string() + ": " + reason);
      }
    };
    expect_refused([&] { write_text_file_atomically(path, "text\n"); });
    expect_refused([&] { write_mesh(path, make_icosphere(1, 0)); });
    expect_refused([&] { write_line_set(path, Eigen::MatrixX3d::Zero(2, 3), {{0, 1}}); });
  }
  // A scene (written through a folder of its own beside the file) says the same.
  if (have_scene_formats()) {
    const fs::path gltf = dir_ / "missing" / "a.gltf";
    try {
      write_mesh(gltf, make_icosphere(1, 0));
      ADD_FAILURE() << "written";
    } catch (const IoError& e) {
      expect_contains(e.what(), "cannot write " + gltf.string() + ": the folder " + (dir_ / "missing").string() + " does not exist");
    }
  }
  EXPECT_EQ(folder_entries(), std::vector<std::string>{"notes.txt"});
}

TEST_F(IoTest, ADeviceOrAPipeIsWrittenInPlaceNotReplaced) {
  // A rename onto /dev/null (`--report /dev/null`, as root) replaced the device with a
  // file, and onto a link to /dev/full replaced the link, so that a full disk went
  // unnoticed. Links to devices here, so that nothing outside the test's folder is at stake.
  const fs::path null = dir_ / "null.json", full = dir_ / "full.obj", pipe = dir_ / "pipe.obj";
  fs::create_symlink("/dev/null", null);
  fs::create_symlink("/dev/full", full);
  write_text_file_atomically(null, "discarded\n");
  EXPECT_TRUE(fs::is_symlink(null));
  try {
    write_mesh(full, make_icosphere(1, 0));
    ADD_FAILURE() << "a write to /dev/full succeeded";
  } catch (const IoError& e) {
    expect_contains(e.what(), "cannot write " + full.string() + ": " + std::strerror(ENOSPC));
  }
  EXPECT_TRUE(fs::is_symlink(full));
  // A pipe: what is written reaches its reader (opened first, so that neither side waits).
  ASSERT_EQ(mkfifo(pipe.c_str(), 0600), 0);
  const int reader = open(pipe.c_str(), O_RDONLY | O_NONBLOCK);
  ASSERT_GE(reader, 0);
  {
    OutputTransaction written;  // not taken back: a pipe's reader has read it
    write_line_set(written.will_write(pipe), Eigen::MatrixX3d::Zero(2, 3), {{0, 1}});
  }
  char received[256] = {};
  const ssize_t n = read(reader, received, sizeof received - 1);
  close(reader);
  EXPECT_GT(n, 0);
  EXPECT_NE(std::string(received).find("l 1 2\n"), std::string::npos) << received;
  EXPECT_TRUE(fs::is_fifo(pipe));
  EXPECT_EQ(folder_entries(), (std::vector<std::string>{"full.obj", "null.json", "pipe.obj"}));  // no temporary file
  // A scene's files are renamed into place: refused before anything is written.
  if (have_scene_formats()) {
    const fs::path glb = dir_ / "null.glb";
    fs::create_symlink("/dev/null", glb);
    EXPECT_THROW(write_mesh(glb, make_icosphere(1, 0)), IoError);
    EXPECT_TRUE(fs::is_symlink(glb));
  }
}

TEST_F(IoTest, TheRunChecksNameBothFilesAndTheirRoles) {
  // The checks a front end makes before its work (the CLI's, now the library's: the editor
  // and the Python module make them too).
  write_mesh(dir_ / "in.off", make_icosphere(1, 0));
  write_file("scene.gltf", R"({"asset":{"version":"2.0"},"buffers":[{"uri":"data.bin","byteLength":4}]})");
  const std::vector<RunFile> inputs = mesh_input_files(dir_ / "in.off") + std::vector<RunFile>{{dir_ / "c.json", "constraints file"}};
  const auto error_of = [](const std::vector<RunFile>& in, const std::vector<RunFile>& out) -> std::string {
    try {
      check_run_files(in, out);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  const fs::path same = dir_ / "." / "in.off";
  EXPECT_EQ(error_of(inputs, mesh_output_files(same, "output mesh")),
            "output mesh " + same.string() + " is the input mesh " + (dir_ / "in.off").string() +
                ": an output may not replace an input; give another file name");
  EXPECT_EQ(error_of(inputs, {{dir_ / "c.json", "report"}}),
            "report " + (dir_ / "c.json").string() + " is the constraints file " + (dir_ / "c.json").string() +
                ": an output may not replace an input; give another file name");
  EXPECT_EQ(error_of(inputs, {{dir_ / "o.obj", "output mesh"}, {dir_ / "o.obj", "report"}}),
            "report " + (dir_ / "o.obj").string() + " is also the output mesh " + (dir_ / "o.obj").string() +
                ": one would replace the other; give two file names");
  if (have_scene_formats()) {
    const fs::path data = dir_ / "data.bin", out = dir_ / "data.gltf";
    EXPECT_EQ(error_of(mesh_input_files(dir_ / "scene.gltf"), mesh_output_files(out, "output mesh")),
              data.string() + " (written with the output mesh " + out.string() + ") is a file that the input mesh " +
                  (dir_ / "scene.gltf").string() + " reads: an output may not replace an input; give another file name");
  }
  EXPECT_EQ(error_of(inputs, {{dir_ / "missing" / "r.json", "report"}}),
            "report " + (dir_ / "missing" / "r.json").string() + ": the folder " + (dir_ / "missing").string() + " does not exist");
  fs::create_directory(dir_ / "taken.json");
  EXPECT_EQ(error_of(inputs, {{dir_ / "taken.json", "report"}}), "report " + (dir_ / "taken.json").string() + " is a folder: give a file name");
  // Empty paths are outputs not given; other names pass.
  EXPECT_EQ(error_of(inputs, {{"", "report"}, {dir_ / "out.obj", "output mesh"}}), "");
  EXPECT_EQ(folder_entries(), (std::vector<std::string>{"in.off", "scene.gltf", "taken.json"}));
}

TEST(ValidUtf8, EscapesTheBytesThatAreNotUtf8AndKeepsTheRest) {
  // A Latin-1 file name in a warning made the report's JSON throw (type_error.316).
  EXPECT_EQ(valid_utf8("sk\xe9l2.json"), "sk\\xe9l2.json");
  const std::string unicode = "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80 \xf4\x8f\xbf\xbf";  // é € 😀 U+10FFFF
  EXPECT_EQ(valid_utf8(unicode), unicode);
  EXPECT_EQ(valid_utf8("\xc0\xaf"), "\\xc0\\xaf");                    // overlong '/'
  EXPECT_EQ(valid_utf8("\xed\xa0\x80"), "\\xed\\xa0\\x80");           // a surrogate
  EXPECT_EQ(valid_utf8("\xf4\x90\x80\x80"), "\\xf4\\x90\\x80\\x80");  // above U+10FFFF
  EXPECT_EQ(valid_utf8("ab\xe2\x82"), "ab\\xe2\\x82");                // cut short
  EXPECT_EQ(valid_utf8("\xe2\x82\xe2\x82\xac"), "\\xe2\\x82\xe2\x82\xac");  // a good sequence after a bad one
  EXPECT_EQ(valid_utf8(std::string("a\0b", 3)), std::string("a\0b", 3));
  EXPECT_EQ(valid_utf8(std::vector<std::string>{"ok", "\xff"}), (std::vector<std::string>{"ok", "\\xff"}));
}
