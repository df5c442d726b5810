#pragma once
// Scenes built with assimp's own structures, for the scene-format and viewer tests: a
// seam-split cube, two of them under nested transforms, and a capsule skinned to a
// chain of bones. Only with SKELARAP_HAVE_ASSIMP (the tests that include this link
// assimp when the build has it).

#if SKELARAP_HAVE_ASSIMP
#include <skelarap/mesh.h>
#include <skelarap/shapes.h>

#include <assimp/scene.h>

#include <cmath>
#include <initializer_list>
#include <memory>
#include <vector>

namespace skelarap::test {

/// A cube as exporters write one: 24 vertices (4 per face, each with the face's normal
/// and its own texture coordinates), so every corner of the cube is 3 vertices.
inline aiMesh* split_cube(const char* name, unsigned material) {
  auto* mesh = new aiMesh();
  mesh->mName = name;
  mesh->mMaterialIndex = material;
  mesh->mPrimitiveTypes = aiPrimitiveType_POLYGON;
  mesh->mNumVertices = 24;
  mesh->mVertices = new aiVector3D[24];
  mesh->mNormals = new aiVector3D[24];
  mesh->mTextureCoords[0] = new aiVector3D[24];
  mesh->mNumUVComponents[0] = 2;
  mesh->mNumFaces = 6;
  mesh->mFaces = new aiFace[6];
  unsigned v = 0;
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u_axis = (axis + 1) % 3, w_axis = (axis + 2) % 3;
      const float s = side == 0 ? -1.0f : 1.0f;
      aiFace& face = mesh->mFaces[2 * axis + side];
      face.mNumIndices = 4;
      face.mIndices = new unsigned[4];
      const float corners[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
      for (int c = 0; c < 4; ++c, ++v) {
        const int k = side == 0 ? 3 - c : c;  // outward orientation on both sides
        aiVector3D p, n;
        p[axis] = s;
        p[u_axis] = corners[k][0];
        p[w_axis] = corners[k][1];
        n[axis] = s;
        mesh->mVertices[v] = p;
        mesh->mNormals[v] = n;
        mesh->mTextureCoords[0][v] = aiVector3D(0.25f * static_cast<float>(2 * axis + side), corners[k][1], 0);
        face.mIndices[c] = v;
      }
    }
  return mesh;
}

inline aiNode* node_with_mesh(const char* name, unsigned mesh, const aiMatrix4x4& transform) {
  auto* node = new aiNode(name);
  node->mTransformation = transform;
  node->mNumMeshes = 1;
  node->mMeshes = new unsigned[1]{mesh};
  return node;
}

inline void add_children(aiNode* parent, std::initializer_list<aiNode*> children) {
  parent->mNumChildren = static_cast<unsigned>(children.size());
  parent->mChildren = new aiNode*[children.size()];
  unsigned c = 0;
  for (aiNode* child : children) {
    child->mParent = parent;
    parent->mChildren[c++] = child;
  }
}

/// Two split cubes: "left" under a node that scales by 2 and turns 90° about z inside a
/// parent that moves it to x = -5; "right" moved to x = +5.
inline std::unique_ptr<aiScene> two_cubes_scene() {
  auto scene = std::make_unique<aiScene>();
  scene->mNumMaterials = 1;
  scene->mMaterials = new aiMaterial*[1]{new aiMaterial()};
  scene->mNumMeshes = 2;
  scene->mMeshes = new aiMesh*[2]{split_cube("left", 0), split_cube("right", 0)};
  aiMatrix4x4 turn, scale, move_left, move_right;
  aiMatrix4x4::RotationZ(static_cast<float>(M_PI / 2), turn);
  aiMatrix4x4::Scaling(aiVector3D(2, 2, 2), scale);
  aiMatrix4x4::Translation(aiVector3D(-5, 0, 0), move_left);
  aiMatrix4x4::Translation(aiVector3D(5, 0, 0), move_right);
  scene->mRootNode = new aiNode("root");
  auto* holder = new aiNode("left holder");
  holder->mTransformation = move_left;
  add_children(holder, {node_with_mesh("left cube", 0, turn * scale)});
  add_children(scene->mRootNode, {holder, node_with_mesh("right cube", 1, move_right)});
  return scene;
}

/// A capsule along z (0..8) skinned to a chain of bones under an "Armature" node: hip
/// at z = 0, spine at 4, a twist bone at the spine's place, head at 8. Each vertex is
/// bound to one bone (weight 1).
inline std::unique_ptr<aiScene> rigged_capsule() {
  const Mesh capsule = make_capsule(1.0, 8.0, 16, 32);
  auto scene = std::make_unique<aiScene>();
  scene->mNumMaterials = 1;
  scene->mMaterials = new aiMaterial*[1]{new aiMaterial()};
  scene->mNumMeshes = 1;
  scene->mMeshes = new aiMesh*[1]{new aiMesh()};
  aiMesh& mesh = *scene->mMeshes[0];
  mesh.mName = "body";
  mesh.mPrimitiveTypes = aiPrimitiveType_TRIANGLE;
  mesh.mNumVertices = static_cast<unsigned>(capsule.V.rows());
  mesh.mVertices = new aiVector3D[mesh.mNumVertices];
  for (unsigned v = 0; v < mesh.mNumVertices; ++v)
    mesh.mVertices[v] = aiVector3D(static_cast<float>(capsule.V(v, 0)), static_cast<float>(capsule.V(v, 1)),
                                   static_cast<float>(capsule.V(v, 2)));
  mesh.mNumFaces = static_cast<unsigned>(capsule.F.rows());
  mesh.mFaces = new aiFace[mesh.mNumFaces];
  for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
    mesh.mFaces[f].mNumIndices = 3;
    mesh.mFaces[f].mIndices = new unsigned[3]{static_cast<unsigned>(capsule.F(f, 0)), static_cast<unsigned>(capsule.F(f, 1)),
                                              static_cast<unsigned>(capsule.F(f, 2))};
  }
  const char* names[4] = {"hip", "spine", "spine_twist", "head"};
  const float heights[4] = {0, 4, 4, 8};
  std::vector<std::vector<aiVertexWeight>> weights(4);
  for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
    const double z = capsule.V(v, 2);
    const unsigned bone = z < 2 ? 0 : (std::abs(z - 4) < 0.2 ? 2 : (z < 6 ? 1 : 3));
    weights[bone].push_back(aiVertexWeight(v, 1.0f));
  }
  mesh.mNumBones = 4;
  mesh.mBones = new aiBone*[4];
  for (unsigned b = 0; b < 4; ++b) {
    auto* bone = new aiBone();
    bone->mName = names[b];
    aiMatrix4x4::Translation(aiVector3D(0, 0, -heights[b]), bone->mOffsetMatrix);  // mesh -> bone at bind
    bone->mNumWeights = static_cast<unsigned>(weights[b].size());
    bone->mWeights = new aiVertexWeight[bone->mNumWeights];
    std::copy(weights[b].begin(), weights[b].end(), bone->mWeights);
    mesh.mBones[b] = bone;
  }
  scene->mRootNode = new aiNode("root");
  auto* armature = new aiNode("Armature");
  aiNode* chain[4];
  for (unsigned b = 0; b < 4; ++b) {
    chain[b] = new aiNode(names[b]);
    aiMatrix4x4::Translation(aiVector3D(0, 0, b == 0 ? 0.0f : heights[b] - heights[b - 1]), chain[b]->mTransformation);
  }
  for (unsigned b = 0; b + 1 < 4; ++b) add_children(chain[b], {chain[b + 1]});
  add_children(armature, {chain[0]});
  add_children(scene->mRootNode, {armature, node_with_mesh("body", 0, aiMatrix4x4())});
  return scene;
}

}  // namespace skelarap::test

#endif  // SKELARAP_HAVE_ASSIMP
