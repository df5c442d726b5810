// Scene formats through assimp (src/io_scene.cpp): round trips of every format written,
// scenes of several meshes placed by node transforms, seams welded for the solver and
// split again on output, normals turned with the surface, and the errors. The scenes
// are made here with assimp's own data structures and exporters, so that the reader
// meets files written by another program.

#include <gtest/gtest.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/mesh.h>
#include <skelarap/deform.h>
#include <skelarap/shapes.h>
#include <skelarap/skeleton_extraction.h>

#include "scene_fixtures.h"
#include "test_util.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <random>

#if SKELARAP_HAVE_ASSIMP
#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <assimp/scene.h>
#include <Eigen/Geometry>
#endif

namespace fs = std::filesystem;
using namespace skelarap;
#if SKELARAP_HAVE_ASSIMP
using namespace skelarap::test;
#endif

namespace {

class SceneIoTest : public ::testing::Test {
 protected:
  std::vector<std::string> folder_entries() const { return test::folder_entries(dir_.path); }

  test::TempDir dir_;
};

/// The rows of V rounded to `digits` decimals and sorted: exporters that write a vertex
/// per face corner give the welded vertices in another order.
std::vector<std::array<double, 3>> sorted_rows(const Eigen::MatrixX3d& V, double digits = 5) {
  const double scale = std::pow(10.0, digits);
  std::vector<std::array<double, 3>> rows;
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    rows.push_back({std::round(V(v, 0) * scale), std::round(V(v, 1) * scale), std::round(V(v, 2) * scale)});
  std::sort(rows.begin(), rows.end());
  return rows;
}

/// The format's name as the writers' messages give it: ".gltf" -> "GLTF".
std::string format_name(const char* extension) {
  std::string format(extension + 1);
  for (char& c : format) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return format;
}

template <class F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no exception)";
}

}  // namespace

#if SKELARAP_HAVE_ASSIMP

namespace {

void export_scene(const aiScene& scene, const char* exporter, const fs::path& path) {
  Assimp::Exporter e;
  ASSERT_EQ(e.Export(&scene, exporter, path.string()), aiReturn_SUCCESS) << e.GetErrorString();
}

/// The scene as assimp reads it (to look at what skelarap wrote).
struct ReadScene {
  Assimp::Importer importer;
  const aiScene* scene = nullptr;
  explicit ReadScene(const fs::path& path) { scene = importer.ReadFile(path.string(), 0); }
};

/// Global transform of the node showing mesh m.
bool find_mesh_transform(const aiNode& node, const aiMatrix4x4& parent, unsigned m, aiMatrix4x4& out) {
  const aiMatrix4x4 global = parent * node.mTransformation;
  for (unsigned k = 0; k < node.mNumMeshes; ++k)
    if (node.mMeshes[k] == m) {
      out = global;
      return true;
    }
  for (unsigned c = 0; c < node.mNumChildren; ++c)
    if (find_mesh_transform(*node.mChildren[c], global, m, out)) return true;
  return false;
}

Eigen::Vector3d world(const aiMatrix4x4& T, const aiVector3D& p) {
  const aiVector3D w = T * p;
  return {w.x, w.y, w.z};
}

}  // namespace

TEST_F(SceneIoTest, EveryWrittenSceneFormatReadsBackTheSameSurface) {
  const Mesh capsule = make_capsule(1.0, 8.0, 16, 24);
  const double volume = signed_volume(capsule.V, capsule.F);
  for (const char* extension : {".gltf", ".glb", ".fbx", ".dae", ".x3d"}) {
    SCOPED_TRACE(extension);
    const fs::path path = dir_ / (std::string("capsule") + extension);
    EXPECT_EQ(mesh_format_from_path(path), MeshFormat::Scene);
    write_mesh(path, capsule);
    const MeshFile file = read_mesh(path);
    ASSERT_EQ(file.mesh.V.rows(), capsule.V.rows());  // copies per face corner welded back
    EXPECT_EQ(file.mesh.F.rows(), capsule.F.rows());
    EXPECT_EQ(sorted_rows(file.mesh.V), sorted_rows(capsule.V));
    EXPECT_NEAR(signed_volume(file.mesh.V, file.mesh.F), volume, 1e-5 * volume);
    EXPECT_TRUE(diagnose_mesh(file.mesh).closed);
    EXPECT_NE(file.scene, nullptr);
  }
  // The text glTF's buffer is a second file; no staging folder is left.
  EXPECT_TRUE(fs::exists(dir_ / "capsule.bin"));
  for (const std::string& name : folder_entries()) EXPECT_EQ(name.find(".export-"), std::string::npos) << name;
}

TEST_F(SceneIoTest, NodeTransformsAreAppliedAndSeamsWelded) {
  const fs::path path = dir_ / "cubes.glb";
  export_scene(*two_cubes_scene(), "glb2", path);
  const MeshFile file = read_mesh(path);
  ASSERT_EQ(file.mesh.V.rows(), 16);  // 2 × 24 scene vertices, 8 corners per cube
  EXPECT_EQ(file.mesh.F.rows(), 24);  // glTF has triangles only: the exporter split the squares
  EXPECT_TRUE(diagnose_mesh(file.mesh).closed);
  // left: scaled by 2 about its centre, then moved to x = -5; right: moved to x = +5.
  EXPECT_NEAR(signed_volume(file.mesh.V, file.mesh.F), 64.0 + 8.0, 1e-9);
  const Eigen::Vector3d min = file.mesh.V.colwise().minCoeff(), max = file.mesh.V.colwise().maxCoeff();
  EXPECT_NEAR(min.x(), -7.0, 1e-6);
  EXPECT_NEAR(max.x(), 6.0, 1e-6);
  EXPECT_NEAR(min.z(), -2.0, 1e-6);
  EXPECT_NEAR(max.z(), 2.0, 1e-6);
  bool mentions_weld = false;
  for (const std::string& w : file.warnings) mentions_weld = mentions_weld || w.find("welded 48") != std::string::npos;
  EXPECT_TRUE(mentions_weld);
}

TEST_F(SceneIoTest, DeformedSceneKeepsNodesAttributesAndTurnsNormals) {
  const fs::path in = dir_ / "cubes.glb", out = dir_ / "moved.glb";
  export_scene(*two_cubes_scene(), "glb2", in);
  const MeshFile file = read_mesh(in);
  // A rigid motion of the whole surface: every vertex fits the same rotation.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::RowVector3d t(0.5, -1.0, 2.0);
  const Eigen::MatrixX3d V = (file.mesh.V * R.transpose()).rowwise() + t;
  write_mesh(out, file, V);

  const ReadScene rest(in), moved(out);
  ASSERT_NE(rest.scene, nullptr);
  ASSERT_NE(moved.scene, nullptr);
  ASSERT_EQ(moved.scene->mNumMeshes, 2u);
  for (unsigned m = 0; m < 2; ++m) {
    SCOPED_TRACE(m);
    const aiMesh& a = *rest.scene->mMeshes[m];
    const aiMesh& b = *moved.scene->mMeshes[m];
    ASSERT_EQ(b.mNumVertices, a.mNumVertices);  // the seams are split again as they were
    ASSERT_EQ(b.mNumFaces, a.mNumFaces);
    ASSERT_NE(b.mNormals, nullptr);
    ASSERT_NE(b.mTextureCoords[0], nullptr);
    aiMatrix4x4 Ta, Tb;
    ASSERT_TRUE(find_mesh_transform(*rest.scene->mRootNode, aiMatrix4x4(), m, Ta));
    ASSERT_TRUE(find_mesh_transform(*moved.scene->mRootNode, aiMatrix4x4(), m, Tb));
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) EXPECT_FLOAT_EQ(Tb[i][j], Ta[i][j]);  // nodes untouched
    aiMatrix3x3 normal_matrix(Ta);
    normal_matrix.Inverse().Transpose();
    for (unsigned v = 0; v < a.mNumVertices; ++v) {
      const Eigen::Vector3d expected = R * world(Ta, a.mVertices[v]) + t.transpose();
      EXPECT_LT((world(Tb, b.mVertices[v]) - expected).norm(), 1e-5);
      const aiVector3D na = (normal_matrix * a.mNormals[v]).Normalize(), nb = (normal_matrix * b.mNormals[v]).Normalize();
      EXPECT_LT((Eigen::Vector3d(nb.x, nb.y, nb.z) - R * Eigen::Vector3d(na.x, na.y, na.z)).norm(), 1e-5);
      EXPECT_EQ(b.mTextureCoords[0][v], a.mTextureCoords[0][v]);
    }
  }
  // Read back, the deformed scene gives the deformed surface.
  const MeshFile again = read_mesh(out);
  ASSERT_EQ(again.mesh.V.rows(), V.rows());
  EXPECT_LT((again.mesh.V - V).cwiseAbs().maxCoeff(), 1e-5);
}

TEST_F(SceneIoTest, AnInstancedMeshIsRefusedNamingItsNodes) {
  auto scene = two_cubes_scene();
  scene->mRootNode->mChildren[1]->mMeshes[0] = 0;  // "right cube" now shows "left" too
  const fs::path path = dir_ / "instanced.gltf";
  export_scene(*scene, "gltf2", path);
  const std::string message = message_of([&] { read_mesh(path); });
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  EXPECT_NE(message.find("'left'"), std::string::npos) << message;
  EXPECT_NE(message.find("'right cube'"), std::string::npos) << message;
  EXPECT_NE(message.find("two nodes"), std::string::npos) << message;
}

TEST_F(SceneIoTest, OtherInputIsWrittenAsASceneOfOneMeshWithItsPolygons) {
  // COLLADA keeps polygons (glTF has only triangles).
  const fs::path obj = dir_ / "box.obj", glb = dir_ / "box.dae";
  std::ofstream(obj) << "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
                        "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
  const MeshFile file = read_mesh(obj);
  write_mesh(glb, file, file.mesh.V * 3.0);
  const ReadScene written(glb);
  ASSERT_NE(written.scene, nullptr);
  ASSERT_EQ(written.scene->mNumMeshes, 1u);
  EXPECT_EQ(written.scene->mMeshes[0]->mNumFaces, 6u);
  EXPECT_EQ(written.scene->mMeshes[0]->mFaces[0].mNumIndices, 4u);
  const MeshFile back = read_mesh(glb);
  EXPECT_NEAR(signed_volume(back.mesh.V, back.mesh.F), 216.0, 1e-9);
}

TEST_F(SceneIoTest, ASceneOfOnlyPointsOrLinesHasNoFaces) {
  auto scene = two_cubes_scene();
  for (unsigned m = 0; m < 2; ++m) {  // every face becomes a line
    aiMesh& mesh = *scene->mMeshes[m];
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) mesh.mFaces[f].mNumIndices = 2;
    mesh.mPrimitiveTypes = aiPrimitiveType_LINE;
  }
  const fs::path path = dir_ / "lines.dae";
  export_scene(*scene, "collada", path);
  const std::string message = message_of([&] { read_mesh(path); });
  EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  EXPECT_NE(message.find("no faces"), std::string::npos) << message;
}

TEST_F(SceneIoTest, ScenesAreWrittenAtomically) {
  const Mesh box = make_box(Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1), 2);
  // Into a missing folder: an error, and nothing is created.
  EXPECT_THROW(write_mesh(dir_ / "missing" / "box.gltf", box), IoError);
  EXPECT_TRUE(folder_entries().empty());
  // A non-finite position: refused before anything is written; the old file stays.
  write_mesh(dir_ / "box.glb", box);
  const auto before = fs::file_size(dir_ / "box.glb");
  Mesh bad = box;
  bad.V(3, 1) = std::nan("");
  EXPECT_THROW(write_mesh(dir_ / "box.glb", bad), InvalidInput);
  EXPECT_EQ(fs::file_size(dir_ / "box.glb"), before);
  EXPECT_EQ(folder_entries(), std::vector<std::string>{"box.glb"});
  // A format assimp reads but skelarap does not write.
  const std::string message = message_of([&] { write_mesh(dir_ / "box.blend", box); });
  EXPECT_NE(message.find(".gltf, .glb"), std::string::npos) << message;
  EXPECT_EQ(folder_entries(), std::vector<std::string>{"box.glb"});
}

TEST_F(SceneIoTest, TheFilesThatComeWithASceneAreListedAndNoOthersWritten) {
  // A .gltf's buffer is <stem>.bin beside it. assimp names it after the path it is given
  // less its last ".gltf": under a folder named *.gltf, A.GLTF's buffer went outside the
  // folder, where nothing had checked the name.
  const fs::path folder = dir_ / "scenes.gltf";
  fs::create_directory(folder);
  const Mesh box = make_box(Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1), 2);
  EXPECT_EQ(files_written_by_write_mesh(folder / "A.GLTF"), (std::vector<fs::path>{folder / "A.GLTF", folder / "A.bin"}));
  write_mesh(folder / "A.GLTF", box);
  EXPECT_EQ(test::folder_entries(folder), (std::vector<std::string>{"A.GLTF", "A.bin"}));
  EXPECT_EQ(folder_entries(), std::vector<std::string>{"scenes.gltf"});
  EXPECT_EQ(read_mesh(folder / "A.GLTF").mesh.V.rows(), box.V.rows());
  EXPECT_EQ(files_read_by_read_mesh(folder / "A.GLTF"), (std::vector<fs::path>{folder / "A.GLTF", folder / "A.bin"}));

  // COLLADA writes each embedded texture beside the .dae; glTF binary keeps it inside.
  const std::unique_ptr<aiScene> textured = two_cubes_scene();
  const aiString texture_name("*0");
  textured->mMaterials[0]->AddProperty(&texture_name, AI_MATKEY_TEXTURE_DIFFUSE(0));
  const std::string png = "\x89PNG\r\n\x1a\n not really an image";
  auto* texture = new aiTexture();
  texture->mWidth = static_cast<unsigned>(png.size());  // mHeight 0: compressed data of mWidth bytes
  texture->pcData = new aiTexel[png.size() / sizeof(aiTexel) + 1];
  std::memcpy(texture->pcData, png.data(), png.size());
  std::strcpy(texture->achFormatHint, "png");
  textured->mNumTextures = 1;
  textured->mTextures = new aiTexture*[1]{texture};
  export_scene(*textured, "glb2", dir_ / "textured.glb");
  const MeshFile file = read_mesh(dir_ / "textured.glb");
  EXPECT_EQ(files_read_by_read_mesh(dir_ / "textured.glb"), std::vector<fs::path>{dir_ / "textured.glb"});
  const std::vector<fs::path> dae = files_written_by_write_mesh(dir_ / "out.dae", file);
  EXPECT_EQ(dae, (std::vector<fs::path>{dir_ / "out.dae", dir_ / "out_texture_0001.png"}));
  write_mesh(dir_ / "out.dae", file, file.mesh.V);
  EXPECT_EQ(folder_entries(), (std::vector<std::string>{"out.dae", "out_texture_0001.png", "scenes.gltf", "textured.glb"}));
  for (const char* one_file : {"out.glb", "out.fbx", "out.x3d", "out.obj"})
    EXPECT_EQ(files_written_by_write_mesh(dir_ / one_file, file), std::vector<fs::path>{dir_ / one_file});
}

TEST_F(SceneIoTest, PositionsThatSinglePrecisionCannotHoldAreRefused) {
  // These formats hold floats: a coordinate of 1e39 was written as infinity ("vertex 1
  // has a non-finite coordinate" on reading it back), unit-size triangles 1e12 from the
  // origin (moved along x: flattened into a plane) or a mesh of size 1e-46 collapsed
  // (read back: dropped triangles, or no faces), all with exit 0. Now refused before
  // anything is written, as STL does.
  const Mesh capsule = make_capsule(1.0, 8.0, 16, 24);
  Mesh huge = capsule;
  huge.V(1, 0) = 1e39;
  const Mesh far = test::translated(capsule, Eigen::RowVector3d(1e12, 0, 0));
  const Mesh tiny{capsule.V * 1e-46, capsule.F};
  for (const char* extension : {".gltf", ".glb", ".fbx", ".dae", ".x3d"}) {
    SCOPED_TRACE(extension);
    const fs::path path = dir_ / (std::string("capsule") + extension);
    const std::string format = format_name(extension);
    std::string message = message_of([&] { write_mesh(path, huge); });
    EXPECT_NE(message.find("cannot write " + path.string() + ": " + format + ": vertex 1 is outside the float range"),
              std::string::npos) << message;
    for (const Mesh* m : {&far, &tiny}) {
      message = message_of([&] { write_mesh(path, *m); });
      EXPECT_NE(message.find("cannot write " + path.string() + ": " + format + ": rounded to single precision, "),
                std::string::npos) << message;
      EXPECT_NE(message.find("triangles lose their shape"), std::string::npos) << message;
      EXPECT_NE(message.find("OBJ, OFF and PLY keep double precision"), std::string::npos) << message;
    }
    EXPECT_TRUE(folder_entries().empty());
  }
}

TEST_F(SceneIoTest, NonFiniteNormalsOrTextureCoordinatesAreNotWritten) {
  // A scene's attributes are written back as the file had them: a NaN normal or texture
  // coordinate went into the output. Refused, naming the mesh and the vertex.
  for (const bool normal : {true, false}) {
    auto scene = two_cubes_scene();
    aiMesh& right = *scene->mMeshes[1];
    (normal ? right.mNormals : right.mTextureCoords[0])[5].y = std::numeric_limits<float>::quiet_NaN();
    const fs::path in = dir_ / "in.gltf", out = dir_ / "out.glb";
    export_scene(*scene, "gltf2", in);
    const MeshFile file = read_mesh(in);
    const std::vector<std::string> before = folder_entries();
    const std::string message = message_of([&] { write_mesh(out, file, file.mesh.V); });
    EXPECT_NE(message.find("cannot write " + out.string() + ": GLB: mesh 1 'right', the "), std::string::npos) << message;
    EXPECT_NE(message.find(std::string(normal ? "the normal" : "the texture coordinates 0") +
                           " of vertex 5 has a non-finite coordinate"), std::string::npos) << message;
    EXPECT_EQ(folder_entries(), before);
  }
}

TEST_F(SceneIoTest, FbxAndX3dRefuseAMeshTooSmallForTheirSixDecimals) {
  // assimp's ASCII FBX and X3D writers print each coordinate with "%f": steps of 1e-6
  // at any size. A capsule of radius 1e-6 (a part modelled in metres) was written as a
  // few points (read back: "face has fewer than 3 distinct vertices"), with exit 0; the
  // single-precision check passed it, floats hold it. Now refused like the float cases;
  // COLLADA, which holds floats, writes it.
  const Mesh capsule = make_capsule(1.0, 8.0, 16, 24);
  const Mesh tiny{capsule.V * 1e-6, capsule.F};
  for (const char* extension : {".fbx", ".x3d"}) {
    SCOPED_TRACE(extension);
    const fs::path path = dir_ / (std::string("tiny") + extension);
    const std::string format = format_name(extension);
    const std::string message = message_of([&] { write_mesh(path, tiny); });
    EXPECT_NE(message.find("cannot write " + path.string() + ": " + format + ": rounded to 6 decimal places, "),
              std::string::npos) << message;
    EXPECT_NE(message.find("triangles lose their shape"), std::string::npos) << message;
    // The formats it points to: COLLADA writes the mesh (below); GLB and glTF hold floats
    // but join its vertices, as the message says (GltfRefusesVerticesItsExporterWouldJoin).
    EXPECT_NE(message.find("COLLADA keeps single precision at any size, GLB and glTF too but their writer joins "
                           "vertices closer than 1e-5"),
              std::string::npos) << message;
    EXPECT_TRUE(folder_entries().empty());
    // At 1e-2 the same capsule keeps its shape, to the 6 decimals written.
    const Mesh small{capsule.V * 1e-2, capsule.F};
    const fs::path written = dir_ / (std::string("small") + extension);
    ASSERT_NO_THROW(write_mesh(written, small));
    const MeshFile again = read_mesh(written);
    ASSERT_EQ(again.mesh.V.rows(), small.V.rows());
    EXPECT_EQ(sorted_rows(again.mesh.V, 5), sorted_rows(small.V, 5));
    EXPECT_TRUE(diagnose_mesh(again.mesh).problems.empty());
    fs::remove(written);
  }
  EXPECT_NE(message_of([&] { write_mesh(dir_ / "tiny.glb", tiny); }).find("closer than 1e-05"), std::string::npos);
  const fs::path dae = dir_ / "tiny.dae";
  ASSERT_NO_THROW(write_mesh(dae, tiny));
  const MeshFile again = read_mesh(dae);
  ASSERT_EQ(again.mesh.V.rows(), tiny.V.rows());
  EXPECT_EQ(sorted_rows(again.mesh.V * 1e6, 4), sorted_rows(capsule.V, 4));
}

TEST_F(SceneIoTest, GltfRefusesVerticesItsExporterWouldJoin) {
  // assimp's glTF exporters always run JoinIdenticalVertices, which may join vertices
  // closer than 1e-5 whatever the mesh's size: horse_quad scaled by 1e-3 was written with
  // 2,377 of its 2,400 vertices, this capsule at 1e-6 with faces of fewer than 3 distinct
  // vertices, both with exit 0 (and unreadable). Now refused before anything is written,
  // naming two such vertices; COLLADA writes the mesh, and at 1e-3 glTF does too.
  const Mesh capsule = make_capsule(1.0, 8.0, 16, 24);
  const Mesh tiny{capsule.V * 1e-5, capsule.F};
  for (const char* extension : {".gltf", ".glb"}) {
    SCOPED_TRACE(extension);
    const fs::path path = dir_ / (std::string("tiny") + extension);
    const std::string format = format_name(extension);
    const std::string message = message_of([&] { write_mesh(path, tiny); });
    EXPECT_NE(message.find("cannot write " + path.string() + ": " + format + ": "), std::string::npos) << message;
    EXPECT_NE(message.find(" vertices lie closer than 1e-05 to another (the first: vertices "), std::string::npos) << message;
    EXPECT_NE(message.find("may join such vertices into one"), std::string::npos) << message;
    EXPECT_TRUE(folder_entries().empty());
    const Mesh small{capsule.V * 1e-3, capsule.F};
    const fs::path written = dir_ / (std::string("small") + extension);
    ASSERT_NO_THROW(write_mesh(written, small));
    const MeshFile again = read_mesh(written);
    ASSERT_EQ(again.mesh.V.rows(), small.V.rows());
    EXPECT_TRUE(diagnose_mesh(again.mesh).problems.empty());
    for (const fs::path& p : files_written_by_write_mesh(written, MeshFile{})) fs::remove(p);
  }
  const fs::path dae = dir_ / "tiny.dae";
  ASSERT_NO_THROW(write_mesh(dae, tiny));
  EXPECT_EQ(read_mesh(dae).mesh.V.rows(), tiny.V.rows());
}

TEST_F(SceneIoTest, AnOffsetInTheNodeTransformsIsNoLossOfPrecision) {
  // What is checked is what the file holds: each mesh's positions in its own frame. A
  // scene placed 1e12 from the origin by its root node keeps its unit-size detail.
  auto scene = two_cubes_scene();
  aiMatrix4x4::Translation(aiVector3D(1e12f, 0, 0), scene->mRootNode->mTransformation);
  const fs::path in = dir_ / "far.glb", out = dir_ / "moved.glb";
  export_scene(*scene, "glb2", in);
  const MeshFile file = read_mesh(in);
  ASSERT_GT(file.mesh.V.col(0).minCoeff(), 9e11);
  const Eigen::MatrixX3d V = file.mesh.V.rowwise() + Eigen::RowVector3d(0.25, 0, 0);
  ASSERT_NO_THROW(write_mesh(out, file, V));
  const MeshFile again = read_mesh(out);
  ASSERT_EQ(again.mesh.V.rows(), V.rows());
  EXPECT_LT((again.mesh.V - V).cwiseAbs().maxCoeff(), 1e-3);  // a double's step at 1e12 is 1.2e-4
  EXPECT_TRUE(diagnose_mesh(again.mesh).problems.empty());
}

TEST_F(SceneIoTest, WhatAFormatRenumbersOrDropsIsSaidBeforeWriting) {
  // COLLADA and FBX come back a vertex per face corner, welded in the order the faces
  // first use them: the capsule's constraints by vertex number then selected other
  // vertices, with no word. write_mesh_notes says so, and how many, before writing.
  const Mesh capsule = make_capsule(1.0, 8.0, 16, 24);
  MeshFile source;
  source.mesh = capsule;
  for (const char* extension : {".dae", ".fbx", ".glb", ".gltf", ".x3d"}) {
    SCOPED_TRACE(extension);
    const fs::path path = dir_ / (std::string("capsule") + extension);
    const std::vector<std::string> notes = write_mesh_notes(path, source);
    write_mesh(path, capsule);
    const MeshFile back = read_mesh(path);
    ASSERT_EQ(back.mesh.V.rows(), capsule.V.rows());
    int moved = 0;
    for (Eigen::Index v = 0; v < capsule.V.rows(); ++v) moved += (back.mesh.V.row(v) - capsule.V.row(v)).norm() > 1e-5;
    if (std::string(extension) == ".dae" || std::string(extension) == ".fbx") {
      ASSERT_GT(moved, 0);
      ASSERT_EQ(notes.size(), 1u);
      EXPECT_THAT(notes[0], ::testing::HasSubstr(": " + std::to_string(moved) + " of the " + std::to_string(capsule.V.rows()) +
                                      " vertices come back under other numbers"));
    } else {
      EXPECT_EQ(moved, 0);
      EXPECT_TRUE(notes.empty()) << notes[0];
    }
  }
  // A mesh numbered in the order its faces use it comes back as it is: no note.
  const MeshFile read_back = read_mesh(dir_ / "capsule.dae");
  EXPECT_TRUE(write_mesh_notes(dir_ / "again.dae", read_back).empty());
  // X3D keeps no skin.
  export_scene(*rigged_capsule(), "glb2", dir_ / "rigged.glb");
  const MeshFile rigged = read_mesh(dir_ / "rigged.glb");
  const std::vector<std::string> x3d = write_mesh_notes(dir_ / "rigged.x3d", rigged);
  ASSERT_FALSE(x3d.empty());
  EXPECT_THAT(x3d.back(), ::testing::HasSubstr("X3D keeps no skin"));
  EXPECT_TRUE(write_mesh_notes(dir_ / "rigged.glb2.glb", rigged).empty());
}

TEST_F(SceneIoTest, TheRenumberingNoteCountsTheVerticesOfEveryMeshOfAScene) {
  // A scene of two meshes (the cubes, each under its own node) written to COLLADA and
  // FBX: the note's count is the count of vertices that come back under other numbers,
  // over both meshes.
  // Each cube's faces listed last to first, so that the faces do not use the vertices in
  // the order they are numbered.
  auto scene = two_cubes_scene();
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) std::reverse(scene->mMeshes[m]->mFaces, scene->mMeshes[m]->mFaces + scene->mMeshes[m]->mNumFaces);
  export_scene(*scene, "glb2", dir_ / "cubes.glb");
  const MeshFile cubes = read_mesh(dir_ / "cubes.glb");
  ASSERT_EQ(cubes.mesh.V.rows(), 16);
  for (const char* extension : {".dae", ".fbx"}) {
    SCOPED_TRACE(extension);
    const fs::path path = dir_ / (std::string("cubes") + extension);
    const std::vector<std::string> notes = write_mesh_notes(path, cubes);
    write_mesh(path, cubes, cubes.mesh.V);
    const MeshFile back = read_mesh(path);
    ASSERT_EQ(back.mesh.V.rows(), cubes.mesh.V.rows());
    int moved = 0;
    for (Eigen::Index v = 0; v < cubes.mesh.V.rows(); ++v) moved += (back.mesh.V.row(v) - cubes.mesh.V.row(v)).norm() > 1e-5;
    ASSERT_GT(moved, 8);  // more than one cube's 8 corners: both meshes renumbered
    ASSERT_EQ(notes.size(), 1u);
    EXPECT_THAT(notes[0], ::testing::HasSubstr(": " + std::to_string(moved) + " of the 16 vertices come back under other numbers"));
  }
}

TEST_F(SceneIoTest, TheRigOfASkinnedSceneIsItsSkeleton) {
  for (const char* exporter : {"glb2", "collada"}) {
    SCOPED_TRACE(exporter);
    const fs::path path = dir_ / (std::string("rigged.") + (std::string(exporter) == "glb2" ? "glb" : "dae"));
    export_scene(*rigged_capsule(), exporter, path);
    const MeshFile file = read_mesh(path);
    const Skeleton rig = rig_skeleton(file);
    // The twist bone sits at the spine's place: merged. Three joints, two bones.
    ASSERT_EQ(rig.joints.rows(), 3);
    ASSERT_EQ(rig.bones.size(), 2u);
    std::vector<double> z;
    for (Eigen::Index j = 0; j < 3; ++j) {
      EXPECT_NEAR(rig.joints.row(j).head<2>().norm(), 0.0, 1e-5);
      z.push_back(rig.joints(j, 2));
    }
    std::sort(z.begin(), z.end());
    EXPECT_NEAR(z[0], 0.0, 1e-5);
    EXPECT_NEAR(z[1], 4.0, 1e-5);
    EXPECT_NEAR(z[2], 8.0, 1e-5);
    // It drives skeleton-ARAP like a hand-written skeleton of the same joints: the same
    // points (the hip joint at the bottom cap's edge loses its fan rays' points there).
    DeformOptions o;
    o.method = Method::SkeletonArap;
    const DeformResult with_rig = deform(file.mesh, test::capsule_bend(file.mesh), o, {}, &rig);
    const Skeleton by_hand = test::z_axis_chain({0, 4, 8});
    const DeformResult with_hand = deform(file.mesh, test::capsule_bend(file.mesh), o, {}, &by_hand);
    EXPECT_EQ(with_rig.skeleton.points.rows(), with_hand.skeleton.points.rows());
    EXPECT_NEAR(with_rig.errors.volume_error, with_hand.errors.volume_error, 1e-4);
    // The deformed scene keeps its skin.
    const fs::path out = dir_ / (std::string("posed") + path.extension().string());
    write_mesh(out, file, with_rig.U);
    const ReadScene posed(out);
    ASSERT_NE(posed.scene, nullptr);
    ASSERT_GE(posed.scene->mNumMeshes, 1u);
    EXPECT_EQ(posed.scene->mMeshes[0]->mNumBones, 4u);
  }
}

TEST_F(SceneIoTest, BonesSelectHandlesAndCentersRotations) {
  const fs::path path = dir_ / "rigged.glb";
  export_scene(*rigged_capsule(), "glb2", path);
  const MeshFile file = read_mesh(path);
  const ConstraintSet bend = parse_constraints(R"({"groups":[
      {"name": "base", "select": {"bone": "hip"}},
      {"name": "top", "select": {"bone": "head"}, "rotate": {"axis": [1,0,0], "degrees": 90, "center": "spine"}}]})");
  const ResolvedConstraints c = resolve_constraints(bend, file);
  int base = 0, top = 0;
  for (Eigen::Index v = 0; v < file.mesh.V.rows(); ++v) {
    base += file.mesh.V(v, 2) < 2;
    top += file.mesh.V(v, 2) >= 6;
  }
  ASSERT_EQ(c.group_sizes, (std::vector<int>{base, top}));  // the rig's binding, vertex for vertex
  const Eigen::AngleAxisd turn(M_PI / 2, Eigen::Vector3d::UnitX());
  for (size_t k = 0; k < c.vertices.size(); ++k) {
    const Eigen::Vector3d p = file.mesh.V.row(c.vertices[k]);
    const Eigen::Vector3d expected = c.group[k] == 0 ? p : Eigen::Vector3d(turn * (p - Eigen::Vector3d(0, 0, 4))) + Eigen::Vector3d(0, 0, 4);
    EXPECT_LT((c.targets.row(static_cast<Eigen::Index>(k)).transpose() - expected).norm(), 1e-5);
  }
  // And the pose deforms.
  DeformOptions o;
  o.method = Method::SkeletonArap;
  const Skeleton rig = rig_skeleton(file);
  const DeformResult r = deform(file.mesh, c, o, {}, &rig);
  EXPECT_TRUE(r.U.allFinite());
  EXPECT_LT(r.errors.handle_error, 1e-9);
}

TEST_F(SceneIoTest, TheCommandLinePosesARiggedScene) {
  if (std::string(SKELARAP_CLI_PATH).empty()) GTEST_SKIP() << "no CLI in this build";
  const fs::path path = dir_ / "rigged.glb", constraints = dir_ / "pose.json", posed = dir_ / "posed.glb";
  export_scene(*rigged_capsule(), "glb2", path);
  std::ofstream(constraints) << R"({"groups":[{"name":"base","select":{"bone":"hip"}},
      {"name":"top","select":{"bone":"head"},"rotate":{"axis":[1,0,0],"degrees":60,"center":"spine"}}]})";
  test::CliRun r = test::cli("info " + test::quote(path));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("rig:         4 bones"));
  EXPECT_THAT(r.output, ::testing::HasSubstr("bone:        \"spine\" at (0, 0, 4)"));
  r = test::cli("deform " + test::quote(path) + " -c " + test::quote(constraints) + " -m skeleton-arap -s rig -n 5 -o " +
                test::quote(posed));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("\"skeleton_points\""));
  EXPECT_EQ(read_mesh(posed).mesh.V.rows(), read_mesh(path).mesh.V.rows());
  r = test::cli("extract-skeleton " + test::quote(path) + " --from-rig -o " + test::quote(dir_ / "rig.json"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(read_skeleton(dir_ / "rig.json").bones.size(), 2u);
}

TEST_F(SceneIoTest, NoRigNoSkeleton) {
  const fs::path cubes = dir_ / "cubes.glb", obj = dir_ / "box.obj";
  export_scene(*two_cubes_scene(), "glb2", cubes);
  EXPECT_NE(message_of([&] { rig_skeleton(read_mesh(cubes)); }).find("no mesh of the scene has bones"), std::string::npos);
  write_mesh(obj, make_box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 2));
  const std::string message = message_of([&] { load_or_extract_skeleton("rig", read_mesh(obj)); });
  EXPECT_NE(message.find(obj.string() + ": no rig"), std::string::npos) << message;
}

#endif  // SKELARAP_HAVE_ASSIMP

// With or without assimp: what the user is told.
TEST_F(SceneIoTest, BadOrMissingScenesNameTheFile) {
  const fs::path missing = dir_ / "missing.glb";
  const fs::path corrupt = dir_ / "corrupt.glb";
  std::ofstream(corrupt, std::ios::binary) << "glTF\x02\x00\x00\x00 not a real binary glTF";
#if SKELARAP_HAVE_ASSIMP
  EXPECT_THROW(read_mesh(missing), IoError);
  EXPECT_THROW(read_mesh(corrupt), InvalidInput);
#endif
  for (const fs::path& path : {missing, corrupt}) {
    const std::string message = message_of([&] { read_mesh(path); });
    EXPECT_NE(message.find(path.string()), std::string::npos) << message;
  }
  const std::string unknown = message_of([&] { read_mesh(dir_ / "mesh.unknownformat"); });
  EXPECT_NE(unknown.find(".gltf"), std::string::npos) << unknown;
}
