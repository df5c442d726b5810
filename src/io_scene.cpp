// Scene formats (glTF, FBX, COLLADA, 3DS, …) through assimp. A scene holds several
// meshes placed by a node hierarchy, with attributes (normals, UVs, skins, materials)
// that the solver does not need but a user expects to find again in the output. So the
// imported scene is kept whole: the solver gets one welded triangle mesh in world
// coordinates (seams split by UVs or normals welded back, node transforms applied), and
// writing copies the scene, replaces each vertex position (back in its mesh's own
// frame) and turns its normal and tangent frame by the deformation's rotation there.
// Without assimp (SKELARAP_HAVE_ASSIMP unset) these formats are refused by name.

#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/skeleton.h>
#include <skelarap/skeleton_extraction.h>

#include "detail/io_common.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <string>
#include <string_view>

#if SKELARAP_HAVE_ASSIMP
#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <assimp/cimport.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <sstream>
#endif

namespace skelarap {

namespace fs = std::filesystem;

namespace {

/// Extensions written through assimp, with the exporter each one uses: those whose
/// output assimp reads back with the same geometry (tests/io_scene_test.cpp). Not
/// binary FBX: Debian's assimp 5.2 writes files that its own reader refuses (assimp
/// issue #4686), so .fbx is ASCII FBX 7.5. Not .3ds (it moves the vertices) or .3mf
/// (its exporter drops the meshes).
/// ASCII FBX and X3D print each coordinate with "%f" (6 decimal places: assimp 5.2's
/// FBXExportProperty and X3DExporter), the others hold floats. The glTF exporters always
/// run assimp's JoinIdenticalVertices, which joins the vertices of a mesh closer than
/// 1e-5 (absolute, as floats) whose other attributes agree.
struct SceneWriter {
  std::string_view extension, exporter;
  detail::StoredCoordinates stored = detail::StoredCoordinates::float32;
  bool joins_close_vertices = false;
};
constexpr std::array<SceneWriter, 5> scene_writers{{{".gltf", "gltf2", detail::StoredCoordinates::float32, true},
                                                    {".glb", "glb2", detail::StoredCoordinates::float32, true},
                                                    {".fbx", "fbxa", detail::StoredCoordinates::float32_six_decimals},
                                                    {".dae", "collada"},
                                                    {".x3d", "x3d", detail::StoredCoordinates::float32_six_decimals}}};

const SceneWriter* scene_writer(const std::string& extension) {
  for (const SceneWriter& w : scene_writers)
    if (w.extension == extension) return &w;
  return nullptr;
}

}  // namespace

namespace detail {

std::string scene_writer_extensions() {
  std::string list;
  for (const SceneWriter& w : scene_writers) {
    if (!list.empty()) list += ", ";
    list += w.extension;
  }
  return list;
}

void check_scene_output_name(const fs::path& path) {
  if (scene_writer(lowercase_extension(path)) == nullptr)
    throw InvalidInput("cannot write " + path.string() + ": assimp reads " + path.extension().string() +
                       " but skelarap writes scenes only as " + scene_writer_extensions());
}

}  // namespace detail

#if SKELARAP_HAVE_ASSIMP

namespace detail {

/// Where the solver's mesh sits in the scene: per assimp mesh, the global transform of
/// the node that shows it and, per vertex of that mesh, its vertex in MeshFile::mesh.
struct ImportedScene {
  struct Placement {
    bool deformed = false;           ///< false: the mesh has no faces or no node shows it
    Eigen::Matrix4d to_world;        ///< the node's global transform
    std::vector<int> file_vertex;    ///< per assimp vertex
  };
  std::unique_ptr<aiScene> scene;
  std::vector<Placement> placements;  ///< per scene->mMeshes[m]
};

bool is_scene_extension(const std::string& extension) {
  if (extension.size() < 2) return false;
  static const Assimp::Importer probe;  // only asks which formats it reads
  return probe.IsExtensionSupported(extension);
}

}  // namespace detail

bool have_scene_formats() { return true; }

namespace {

Eigen::Matrix4d to_eigen(const aiMatrix4x4& m) {
  Eigen::Matrix4d e;
  e << m.a1, m.a2, m.a3, m.a4, m.b1, m.b2, m.b3, m.b4, m.c1, m.c2, m.c3, m.c4, m.d1, m.d2, m.d3, m.d4;
  return e;
}

std::string mesh_name(const aiScene& scene, unsigned m) {
  const aiString& name = scene.mMeshes[m]->mName;
  std::string text = "mesh " + std::to_string(m);
  if (name.length > 0) {
    text += ' ';
    text += detail::quoted(std::string_view(name.C_Str(), name.length));
  }
  return text;
}

std::string node_name(const aiNode& node) {
  return node.mName.length > 0 ? detail::quoted(std::string_view(node.mName.C_Str(), node.mName.length))
                               : std::string("(unnamed)");
}

/// Records the node showing each mesh and its global transform. A mesh shown by two
/// nodes (an instance) would need one vertex to go two places: refused.
void place_meshes(const aiScene& scene, const aiNode& node, const Eigen::Matrix4d& parent,
                  std::vector<const aiNode*>& shown_by, detail::ImportedScene& imported, const fs::path& path) {
  const Eigen::Matrix4d global = parent * to_eigen(node.mTransformation);
  for (unsigned k = 0; k < node.mNumMeshes; ++k) {
    const unsigned m = node.mMeshes[k];
    if (m >= scene.mNumMeshes) continue;  // ValidateDataStructure refuses this already
    if (shown_by[m] != nullptr)
      throw InvalidInput(path.string() + ": " + mesh_name(scene, m) + " is shown by two nodes, " +
                         node_name(*shown_by[m]) + " and " + node_name(node) +
                         " (an instance); skelarap deforms each vertex once: make the copies separate meshes");
    shown_by[m] = &node;
    imported.placements[m].to_world = global;
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c)
    place_meshes(scene, *node.mChildren[c], global, shown_by, imported, path);
}

/// Names a face of a scene mesh in add_polygon's messages.
class SceneFacePosition : public detail::InputPosition {
 public:
  SceneFacePosition(const fs::path& path, std::string mesh) : path_(path.string()), mesh_(std::move(mesh)) {}
  void set_face(unsigned face) { face_ = face; }
  std::string where() const override { return path_ + ": " + mesh_ + ", face " + std::to_string(face_); }

 private:
  std::string path_, mesh_;
  unsigned face_ = 0;
};

/// Welds vertices whose world positions are bitwise equal: the copies an exporter makes
/// of a vertex on a UV or normal seam have the same position, and the solver needs them
/// to be one vertex, or the surface would open along every seam.
class PositionWelder {
 public:
  int vertex(const Eigen::Vector3d& p, std::vector<double>& xyz) {
    std::array<double, 3> key{p.x() + 0.0, p.y() + 0.0, p.z() + 0.0};  // + 0.0: -0 and +0 alike
    const auto [it, inserted] = index_.try_emplace(key, static_cast<int>(xyz.size() / 3));
    if (inserted) xyz.insert(xyz.end(), key.begin(), key.end());
    return it->second;
  }

 private:
  std::map<std::array<double, 3>, int> index_;
};

}  // namespace

namespace detail {

MeshFile read_scene(const fs::path& path) {
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IoError("cannot open " + path.string() + ": " + std::strerror(errno));
  }
  Assimp::Importer importer;
  // No triangulation or vertex joining: the scene is written back as it was read, with
  // its own polygons; the solver's triangles are made here.
  const aiScene* read = importer.ReadFile(path.string(), aiProcess_ValidateDataStructure);
  if (read == nullptr)
    throw InvalidInput(path.string() + ": cannot read the scene (assimp: " + importer.GetErrorString() + ")");
  auto imported = std::make_shared<ImportedScene>();
  imported->scene.reset(importer.GetOrphanedScene());
  const aiScene& scene = *imported->scene;
  if (scene.mRootNode == nullptr || scene.mNumMeshes == 0)
    throw InvalidInput(path.string() + ": the scene has no meshes");

  imported->placements.resize(scene.mNumMeshes);
  std::vector<const aiNode*> shown_by(scene.mNumMeshes, nullptr);
  place_meshes(scene, *scene.mRootNode, Eigen::Matrix4d::Identity(), shown_by, *imported, path);

  MeshFile file;
  std::vector<double> xyz;
  PositionWelder welder;
  detail::DroppedFaces dropped;
  std::size_t skipped_primitives = 0;
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[m];
    ImportedScene::Placement& placement = imported->placements[m];
    const bool has_polygons = (mesh.mPrimitiveTypes & (aiPrimitiveType_TRIANGLE | aiPrimitiveType_POLYGON)) != 0;
    if (shown_by[m] == nullptr) {
      if (has_polygons) file.warnings.push_back(path.string() + ": " + mesh_name(scene, m) +
                                                " is shown by no node; written back unchanged");
      continue;
    }
    if (!has_polygons) continue;
    if (std::abs(placement.to_world.topLeftCorner<3, 3>().determinant()) < 1e-300)
      throw InvalidInput(path.string() + ": " + mesh_name(scene, m) + " is placed by a singular transform (node " +
                         node_name(*shown_by[m]) + ")");
    placement.deformed = true;
    if (mesh.mNumAnimMeshes > 0)
      file.warnings.push_back(path.string() + ": " + mesh_name(scene, m) + " has " + std::to_string(mesh.mNumAnimMeshes) +
                              " morph targets; they are written back as they were, not deformed");
    placement.file_vertex.resize(mesh.mNumVertices);
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D& p = mesh.mVertices[v];
      const Eigen::Vector4d world = placement.to_world * Eigen::Vector4d(p.x, p.y, p.z, 1.0);
      if (!world.head<3>().allFinite())
        throw InvalidInput(path.string() + ": " + mesh_name(scene, m) + ", vertex " + std::to_string(v) +
                           " has a non-finite coordinate");
      placement.file_vertex[v] = welder.vertex(world.head<3>(), xyz);
    }
    SceneFacePosition where(path, mesh_name(scene, m));
    std::vector<int> corners;
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices < 3) {  // points and lines of a mixed mesh
        ++skipped_primitives;
        continue;
      }
      corners.clear();
      for (unsigned c = 0; c < face.mNumIndices; ++c) corners.push_back(placement.file_vertex[face.mIndices[c]]);
      where.set_face(f);
      add_polygon(file, corners, nullptr, nullptr, where, dropped);
    }
  }
  if (file.polygons.empty() && dropped.count == 0)  // (all dropped: finish_mesh says so)
    throw InvalidInput(path.string() + ": the scene has no faces to deform (" + std::to_string(scene.mNumMeshes) +
                       (scene.mNumMeshes == 1 ? " mesh" : " meshes") + " of points or lines only, or shown by no node)");
  if (skipped_primitives > 0)
    file.warnings.push_back(path.string() + ": skipped " + std::to_string(skipped_primitives) +
                            " point and line primitives (kept in the scene, not deformed)");
  const std::size_t scene_vertices = [&] {
    std::size_t n = 0;
    for (const auto& placement : imported->placements) n += placement.file_vertex.size();
    return n;
  }();
  if (scene_vertices > xyz.size() / 3)
    file.warnings.push_back(path.string() + ": welded " + std::to_string(scene_vertices) + " scene vertices into " +
                            std::to_string(xyz.size() / 3) + " (copies on seams share a position)");
  file = finish_mesh(std::move(file), xyz, path, dropped);
  file.scene = std::move(imported);
  return file;
}

namespace {

aiVector3D to_ai(const Eigen::Vector3d& v) {
  return aiVector3D(static_cast<ai_real>(v.x()), static_cast<ai_real>(v.y()), static_cast<ai_real>(v.z()));
}

Eigen::Vector3d to_eigen(const aiVector3D& v) { return Eigen::Vector3d(v.x, v.y, v.z); }

/// The positions of the scene's deformed meshes as they are written, each in its own
/// frame, mesh after mesh (first_row per mesh), with their faces (over these rows) and
/// each row's vertex of MeshFile::mesh: what a single-precision file has to hold.
struct LocalPositions {
  Eigen::MatrixX3d V;
  std::vector<Eigen::Index> first_row;
  detail::Polygons polygons;
  std::vector<int> file_vertex;
};

LocalPositions local_positions(const MeshFile& file, const Eigen::MatrixX3d& V) {
  const aiScene& scene = *file.scene->scene;
  LocalPositions local;
  local.first_row.assign(scene.mNumMeshes, 0);
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const ImportedScene::Placement& placement = file.scene->placements[m];
    local.first_row[m] = static_cast<Eigen::Index>(local.file_vertex.size());
    if (!placement.deformed) continue;
    local.file_vertex.insert(local.file_vertex.end(), placement.file_vertex.begin(), placement.file_vertex.end());
    const aiMesh& mesh = *scene.mMeshes[m];
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices < 3) continue;  // points and lines
      std::vector<int>& polygon = local.polygons.emplace_back();
      for (unsigned c = 0; c < face.mNumIndices; ++c) polygon.push_back(static_cast<int>(local.first_row[m] + face.mIndices[c]));
    }
  }
  local.V.resize(static_cast<Eigen::Index>(local.file_vertex.size()), 3);
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const ImportedScene::Placement& placement = file.scene->placements[m];
    if (!placement.deformed) continue;
    const Eigen::Matrix4d to_local = placement.to_world.inverse();
    for (std::size_t v = 0; v < placement.file_vertex.size(); ++v)
      local.V.row(local.first_row[m] + static_cast<Eigen::Index>(v)) =
          (to_local * V.row(placement.file_vertex[v]).transpose().homogeneous()).head<3>().transpose();
  }
  return local;
}

/// JoinIdenticalVertices' distance (its squared distance 1e-10, in floats): assimp 5.2's
/// glTF exporters may join any two vertices of a mesh closer than this (which of them
/// they do join depends on their order: 23 of the 2,400 vertices of horse_quad scaled by
/// 1e-3, every one of which is that close to a neighbour), never two farther apart.
constexpr double kJoinDistance = 1e-5;

/// Throws InvalidInput "<format>: ..." when two vertices of one mesh (rows
/// [first_row[m], first_row[m + 1]) of V, in the mesh's own frame) have different float
/// positions closer than kJoinDistance: the exporter may join them (a mesh of size 2e-4
/// lost 23 of its 2,400 vertices, and read back had faces of fewer than 3 vertices).
/// Rows at the same float position are one vertex to the reader anyway.
void require_vertices_apart(const std::string& format, const Eigen::MatrixX3d& V, std::vector<Eigen::Index> first_row,
                            const std::vector<int>* vertex_names) {
  const auto name = [&](Eigen::Index row) { return vertex_names ? (*vertex_names)[static_cast<std::size_t>(row)] : row; };
  first_row.push_back(V.rows());
  const Eigen::MatrixX3f stored = V.cast<float>();
  using Cell = std::array<long long, 3>;
  const auto cell_of = [&](Eigen::Index r) {
    Cell c;
    for (int k = 0; k < 3; ++k) c[k] = static_cast<long long>(std::floor(static_cast<double>(stored(r, k)) / kJoinDistance));
    return c;
  };
  // Beyond 1e12 a float's step exceeds the distance: only equal positions are close.
  const auto in_grid = [&](Eigen::Index r) { return stored.row(r).cwiseAbs().maxCoeff() <= 1e12f; };
  std::size_t joined = 0;
  Eigen::Index first_a = -1, first_b = -1;
  for (std::size_t m = 0; m + 1 < first_row.size(); ++m) {
    std::map<Cell, std::vector<Eigen::Index>> cells;
    for (Eigen::Index r = first_row[m]; r < first_row[m + 1]; ++r)
      if (in_grid(r)) cells[cell_of(r)].push_back(r);
    for (Eigen::Index r = first_row[m]; r < first_row[m + 1]; ++r) {
      if (!in_grid(r)) continue;
      const Cell c = cell_of(r);
      bool close = false;
      for (long long dx = -1; dx <= 1 && !close; ++dx)
        for (long long dy = -1; dy <= 1 && !close; ++dy)
          for (long long dz = -1; dz <= 1 && !close; ++dz) {
            const auto it = cells.find({c[0] + dx, c[1] + dy, c[2] + dz});
            if (it == cells.end()) continue;
            for (const Eigen::Index q : it->second) {
              if (q == r || stored.row(q) == stored.row(r)) continue;
              const double d2 = (stored.row(q) - stored.row(r)).cast<double>().squaredNorm();
              if (d2 >= kJoinDistance * kJoinDistance) continue;
              close = true;
              if (first_a < 0) first_a = std::min(r, q), first_b = std::max(r, q);
              break;
            }
          }
      joined += close;
    }
  }
  if (joined == 0) return;
  std::ostringstream s;
  s << format << ": " << joined << " vertices lie closer than " << kJoinDistance
    << " to another (the first: vertices " << name(first_a) << " and " << name(first_b) << ", at (" << V(first_a, 0)
    << ", " << V(first_a, 1) << ", " << V(first_a, 2) << ")), and assimp's " << format
    << " writer may join such vertices into one (its JoinIdenticalVertices step, at any size of the mesh): the file "
       "would lose vertices (COLLADA keeps single precision without joining, OBJ, OFF and PLY double precision; or "
       "scale the mesh up)";
  throw InvalidInput(s.str());
}

/// Copies the imported scene with V (the solver's vertices, world coordinates; `placed`
/// the same in each mesh's frame) in place of the rest positions.
std::unique_ptr<aiScene> deformed_copy(const MeshFile& file, const Eigen::MatrixX3d& V, const LocalPositions& placed) {
  aiScene* copy = nullptr;
  aiCopyScene(file.scene->scene.get(), &copy);
  std::unique_ptr<aiScene> scene(copy);
  const std::vector<Eigen::Matrix3d> rotation = fitted_vertex_rotations(file.mesh, V);
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const ImportedScene::Placement& placement = file.scene->placements[m];
    if (!placement.deformed) continue;
    aiMesh& mesh = *scene->mMeshes[m];
    const Eigen::Matrix4d to_local = placement.to_world.inverse();
    const Eigen::Matrix3d linear = placement.to_world.topLeftCorner<3, 3>();
    const Eigen::Matrix3d linear_inverse = to_local.topLeftCorner<3, 3>();
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const int w = placement.file_vertex[v];
      mesh.mVertices[v] = to_ai(placed.V.row(placed.first_row[m] + v).transpose());
      const Eigen::Matrix3d& R = rotation[static_cast<std::size_t>(w)];
      // Normals transform by the inverse transpose of the node's linear part, tangents by
      // the linear part itself; in world space both turn by R.
      // Directions, kept of unit length at each step so that no product overflows.
      if (mesh.mNormals != nullptr) {
        const Eigen::Vector3d n = R * unit_direction(linear_inverse.transpose() * to_eigen(mesh.mNormals[v]));
        const Eigen::Vector3d local = unit_direction(linear.transpose() * n);
        if (!local.isZero()) mesh.mNormals[v] = to_ai(local);
      }
      for (aiVector3D* frame : {mesh.mTangents, mesh.mBitangents}) {
        if (frame == nullptr) continue;
        const Eigen::Vector3d t = unit_direction(linear_inverse * (R * unit_direction(linear * to_eigen(frame[v]))));
        if (!t.isZero()) frame[v] = to_ai(t);
      }
    }
  }
  return scene;
}

/// Throws InvalidInput "<format>: <mesh>, the normal of vertex 5 has a non-finite
/// coordinate ..." for a normal, tangent or texture coordinate of `scene` that is NaN or
/// infinite (the input's own, written back as it was): nothing would read it back.
void require_finite_attributes(const std::string& format, const aiScene& scene) {
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[m];
    const auto check = [&](const aiVector3D* values, const std::string& what) {
      if (values == nullptr) return;
      for (unsigned v = 0; v < mesh.mNumVertices; ++v)
        require_finite(format + ": " + mesh_name(scene, m) + ", the " + what + " of vertex", v, to_eigen(values[v]));
    };
    check(mesh.mNormals, "normal");
    check(mesh.mTangents, "tangent");
    check(mesh.mBitangents, "bitangent");
    for (unsigned k = 0; k < AI_MAX_NUMBER_OF_TEXTURECOORDS; ++k) check(mesh.mTextureCoords[k], "texture coordinates " + std::to_string(k));
  }
}

/// A scene of one mesh for output read from a format without one (OBJ to glTF).
std::unique_ptr<aiScene> scene_of(const Polygons& polygons, const Eigen::MatrixX3d& V) {
  auto scene = std::make_unique<aiScene>();
  scene->mRootNode = new aiNode("skelarap");
  scene->mRootNode->mNumMeshes = 1;
  scene->mRootNode->mMeshes = new unsigned[1]{0};
  scene->mNumMaterials = 1;
  scene->mMaterials = new aiMaterial*[1]{new aiMaterial()};
  scene->mNumMeshes = 1;
  scene->mMeshes = new aiMesh*[1]{new aiMesh()};
  aiMesh& mesh = *scene->mMeshes[0];
  mesh.mName = "mesh";
  mesh.mMaterialIndex = 0;
  mesh.mNumVertices = static_cast<unsigned>(V.rows());
  mesh.mVertices = new aiVector3D[mesh.mNumVertices];
  for (unsigned v = 0; v < mesh.mNumVertices; ++v) mesh.mVertices[v] = to_ai(V.row(v).transpose());
  mesh.mNumFaces = static_cast<unsigned>(polygons.size());
  mesh.mFaces = new aiFace[mesh.mNumFaces];
  bool has_polygons = false;
  for (std::size_t f = 0; f < polygons.size(); ++f) {
    aiFace& face = mesh.mFaces[f];
    face.mNumIndices = static_cast<unsigned>(polygons[f].size());
    face.mIndices = new unsigned[face.mNumIndices];
    for (unsigned c = 0; c < face.mNumIndices; ++c) face.mIndices[c] = static_cast<unsigned>(polygons[f][c]);
    has_polygons = has_polygons || face.mNumIndices > 3;
  }
  mesh.mPrimitiveTypes = has_polygons ? aiPrimitiveType_TRIANGLE | aiPrimitiveType_POLYGON : aiPrimitiveType_TRIANGLE;
  return scene;
}

/// A new folder beside `path`, named after it, for the exporter's files.
fs::path create_export_folder(const fs::path& path) {
  return create_beside(path, ".export-", [&](const fs::path& candidate) {
    std::error_code error;
    if (fs::create_directory(candidate, error)) return true;
    if (error) throw IoError("cannot write " + path.string() + ": " + error.message());
    return false;  // it exists
  });
}

}  // namespace

std::vector<fs::path> scene_companions(const fs::path& path, const MeshFile& file) {
  // What assimp 5.2's exporters write beside the file (from their sources; write_scene
  // refuses anything else): glTF2 its buffer, COLLADA each embedded texture. The others
  // write the one file.
  const std::string extension = lowercase_extension(path), stem = path.stem().string();
  if (extension == ".gltf") return {path.parent_path() / (stem + ".bin")};  // write_scene hands it <stem>.gltf
  std::vector<fs::path> companions;
  if (extension != ".dae" || file.scene == nullptr) return companions;
  const aiScene& scene = *file.scene->scene;
  for (unsigned t = 0; t < scene.mNumTextures; ++t) {
    if (scene.mTextures[t] == nullptr) continue;
    // ColladaExporter::WriteTextures' name, with its zero padding (that counts from t, not t + 1).
    std::string number = std::to_string(t + 1);
    number.insert(0, static_cast<std::size_t>((t < 1000) + (t < 100) + (t < 10)), '0');
    const char* hint = scene.mTextures[t]->achFormatHint;
    companions.push_back(path.parent_path() / (stem + "_texture_" + number + "." +
                                               std::string(hint, strnlen(hint, HINTMAXTEXTURELEN))));
  }
  return companions;
}

namespace {

/// Removes a folder and what is in it when it goes out of scope.
struct RemovedAtExit {
  fs::path folder;
  ~RemovedAtExit() {
    std::error_code ignored;
    fs::remove_all(folder, ignored);
  }
};

}  // namespace

void write_scene(const fs::path& path, const MeshFile& file, const Polygons& polygons, const Eigen::MatrixX3d& V) {
  check_scene_output_name(path);
  const SceneWriter& writer = *scene_writer(lowercase_extension(path));
  // These formats hold positions in single precision (as assimp does), e.g. "GLB".
  std::string format(writer.extension.substr(1));
  for (char& c : format) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  // write_mesh has checked that V has file.mesh's vertex count.
  std::unique_ptr<aiScene> scene;
  if (file.scene != nullptr) {
    const LocalPositions placed = local_positions(file, V);
    require_single_precision(format, placed.polygons, placed.V, &placed.file_vertex, writer.stored);
    if (writer.joins_close_vertices) require_vertices_apart(format, placed.V, placed.first_row, &placed.file_vertex);
    scene = deformed_copy(file, V, placed);
  } else {
    require_single_precision(format, polygons, V, nullptr, writer.stored);
    if (writer.joins_close_vertices) require_vertices_apart(format, V, {0}, nullptr);
    scene = scene_of(polygons, V);
  }
  require_finite_attributes(format, *scene);
  // The exporter may write several files (a .gltf and its .bin): all go to a fresh
  // folder first under their final names, then they are renamed into place, so that a
  // failed export leaves nothing behind and overwrites nothing. A device there would be
  // replaced by the rename: refused.
  const std::vector<fs::path> expected = files_written_by_write_mesh(path, file);
  for (const fs::path& target : expected)
    if (written_in_place(target))
      throw IoError("cannot write " + target.string() + ": it is a character device or a pipe, and a scene's files are "
                    "renamed into place");
  const RemovedAtExit staging{create_export_folder(path)};
  // glTF2's exporter names the buffer after the path it is given less its last ".gltf",
  // wherever that is: for "x.gltf/A.GLTF" it wrote "x.bin", outside the folder. Given
  // "<stem>.gltf", it writes "<stem>.bin" beside it.
  const fs::path exported =
      staging.folder / (writer.extension == ".gltf" ? path.stem().string() + ".gltf" : path.filename().string());
  Assimp::Exporter exporter;
  if (exporter.Export(scene.get(), std::string(writer.exporter), exported.string()) != aiReturn_SUCCESS)
    throw IoError("cannot write " + path.string() + ": assimp's " + std::string(writer.exporter) +
                  " exporter failed (" + exporter.GetErrorString() + ")");
  // Each file it made and its place; the file itself last, so that whoever sees it finds
  // its companions already there. A file that files_written_by_write_mesh does not name
  // could replace one that the caller did not check: refused.
  std::vector<std::pair<fs::path, fs::path>> moves;
  std::error_code error;
  for (const auto& entry : fs::directory_iterator(staging.folder, error)) {
    if (entry.path() == exported) continue;
    const auto place = std::find_if(expected.begin() + 1, expected.end(),
                                    [&](const fs::path& p) { return p.filename() == entry.path().filename(); });
    if (place == expected.end())
      throw IoError("cannot write " + path.string() + ": assimp's " + std::string(writer.exporter) + " exporter also made " +
                    entry.path().filename().string() + ", a file skelarap does not expect beside it (nothing written)");
    moves.emplace_back(entry.path(), *place);
  }
  if (error) throw IoError("cannot write " + path.string() + ": " + error.message());
  moves.emplace_back(exported, path);
  OutputTransaction placed;  // a rename that fails puts back the companions renamed before it
  for (const auto& [staged, target] : moves) {
    placed.will_write(target);
    fs::rename(staged, target, error);
    if (error) throw IoError("cannot write " + target.string() + ": " + error.message());
  }
  placed.commit();
}

}  // namespace detail


SkinWeights skin_weights(const MeshFile& file) {
  SkinWeights skin;
  if (file.scene == nullptr) return skin;
  const aiScene& scene = *file.scene->scene;
  std::map<std::string, std::size_t> index;  // bone name -> skin.bones; a bone of several meshes is one
  std::vector<std::map<int, double>> weights;
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    const detail::ImportedScene::Placement& placement = file.scene->placements[m];
    const aiMesh& mesh = *scene.mMeshes[m];
    if (!placement.deformed) continue;
    for (unsigned b = 0; b < mesh.mNumBones; ++b) {
      const aiBone& bone = *mesh.mBones[b];
      // The offset matrix takes the mesh's frame to the bone's at the bind pose, so
      // the bone's origin is its inverse's translation (the first mesh's wins).
      const Eigen::Matrix4d bind = placement.to_world * to_eigen(bone.mOffsetMatrix).inverse();
      if (!bind.allFinite()) continue;
      const auto [it, inserted] = index.try_emplace(std::string(bone.mName.C_Str()), skin.bones.size());
      if (inserted) {
        skin.bones.push_back({it->first, bind.col(3).head<3>(), {}});
        weights.emplace_back();
      }
      for (unsigned w = 0; w < bone.mNumWeights; ++w) {
        const aiVertexWeight& vw = bone.mWeights[w];
        if (vw.mVertexId >= placement.file_vertex.size() || !(vw.mWeight > 0)) continue;
        double& kept = weights[it->second][placement.file_vertex[vw.mVertexId]];
        kept = std::max(kept, static_cast<double>(vw.mWeight));  // seam copies: the largest
      }
    }
  }
  for (std::size_t b = 0; b < skin.bones.size(); ++b)
    skin.bones[b].weights.assign(weights[b].begin(), weights[b].end());
  return skin;
}

Skeleton rig_skeleton(const MeshFile& file) {
  const std::string name = file.source.empty() ? std::string("the mesh") : file.source.string();
  if (file.scene == nullptr)
    throw InvalidInput(name + ": no rig: a rig skeleton comes from a rigged scene (glTF, FBX, COLLADA, ...), not from a plain mesh file");
  const aiScene& scene = *file.scene->scene;
  std::map<std::string, Eigen::Vector3d> origin;
  for (const SkinWeights::Bone& b : skin_weights(file).bones) origin.emplace(b.name, b.origin);
  if (origin.empty())
    throw InvalidInput(name + ": no rig: no mesh of the scene has bones (give a skeleton file, or -s auto)");
  // Joints at the origins; a bone from each joint to its nearest ancestor in the node
  // hierarchy that is a bone too. A joint at its parent's place (a twist or helper
  // bone) is merged into the parent, so that no bone has zero length.
  const double extent = bounding_box_diagonal(file.mesh.V);
  std::vector<Eigen::Vector3d> joints;
  Skeleton skeleton;
  skeleton.source = name + "'s rig";
  // Visit parents before children, so that a merged joint is known to its descendants.
  const std::function<void(const aiNode&, int)> visit = [&](const aiNode& node, int parent_joint) {
    int joint = parent_joint;
    const auto it = origin.find(std::string(node.mName.C_Str()));
    if (it != origin.end()) {
      if (parent_joint >= 0 && (joints[static_cast<size_t>(parent_joint)] - it->second).norm() <= 1e-6 * extent) {
        joint = parent_joint;  // merged
      } else {
        joint = static_cast<int>(joints.size());
        joints.push_back(it->second);
        if (parent_joint >= 0) skeleton.bones.push_back({parent_joint, joint});
      }
    }
    for (unsigned c = 0; c < node.mNumChildren; ++c) visit(*node.mChildren[c], joint);
  };
  visit(*scene.mRootNode, -1);
  if (skeleton.bones.empty())
    throw InvalidInput(name + ": the rig has " + std::to_string(origin.size()) +
                       " bones but no two of them are a parent and a child at different places: no bone to sample");
  // Only joints on a bone: a lone root elsewhere carries no skeleton point.
  std::vector<int> used(joints.size(), -1);
  for (const Edge& b : skeleton.bones)
    for (int j : b) used[static_cast<size_t>(j)] = 0;
  int kept = 0;
  for (int& u : used)
    if (u == 0) u = kept++;
  skeleton.joints.resize(kept, 3);
  for (size_t j = 0; j < joints.size(); ++j)
    if (used[j] >= 0) skeleton.joints.row(used[j]) = joints[j].transpose();
  for (Edge& b : skeleton.bones) b = {used[static_cast<size_t>(b[0])], used[static_cast<size_t>(b[1])]};
  validate_skeleton(skeleton, name + " (its rig)");
  return skeleton;
}

#else  // no assimp

namespace detail {

struct ImportedScene {};

bool is_scene_extension(const std::string&) { return false; }

MeshFile read_scene(const fs::path& path) {
  throw InvalidInput(path.string() + ": this build of skelarap reads no scene formats (built without assimp)");
}

std::vector<fs::path> scene_companions(const fs::path&, const MeshFile&) { return {}; }

void write_scene(const fs::path&, const MeshFile&, const Polygons&, const Eigen::MatrixX3d&) {
  throw InvalidInput("this build of skelarap writes no scene formats (built without assimp)");
}

}  // namespace detail

bool have_scene_formats() { return false; }

SkinWeights skin_weights(const MeshFile&) { return {}; }

Skeleton rig_skeleton(const MeshFile& file) {
  throw InvalidInput((file.source.empty() ? std::string("the mesh") : file.source.string()) +
                     ": no rig: this build of skelarap reads no scene formats (built without assimp)");
}

#endif

}  // namespace skelarap
