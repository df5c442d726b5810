#pragma once
/// \file nested_parts.h
/// The connected parts of a mesh as solids: which are closed, which face inward (the
/// cavities of a hollow solid), and which lie inside the solid of the others (an eye in a
/// head, teeth), judged by rays through one caster of the whole mesh whose hits are
/// counted per part. The skeleton's correlation leaves inner parts out of its rays, and the
/// extraction gives them no bones.

#include "detail/ray_caster.h"

#include <skelarap/mesh.h>

#include <memory>
#include <vector>

namespace skelarap::detail {

struct NestedParts {
  std::vector<Eigen::MatrixX3i> faces;  ///< per part, its faces (faces_by_component's order)
  std::unique_ptr<RayCaster> caster;    ///< of the whole mesh, where a part is tested (several parts)
  std::vector<int> face_part;           ///< per face of the mesh, its part
  std::vector<char> closed;             ///< every edge of the part in two of its faces
  std::vector<char> inward;             ///< closed, and facing the other way from the whole (a cavity)
  std::vector<char> inner;              ///< inside the solid of the other parts
  std::vector<int> lowest_vertex, vertex_count;
  int inner_count() const;
  bool several() const { return faces.size() > 1; }
};

/// The parts of `mesh`. A part is inner when at
/// least 95% of its vertices (at most 256 of them, spread over its numbering) are inside
/// the solid of the other parts (inside_solid without the part itself): so a part that
/// pokes out, touches another along a face or overlaps it is not; a part in a cavity
/// is not inside the solid. Only parts whose bounding box lies in a closed outward
/// part's are tested. Inward is against the closed parts' total volume.
NestedParts nested_parts(const Mesh& mesh);

/// Whether p is inside the solid: inside more closed parts that face outward than
/// cavities (a part is around p when its crossings are odd in two of the three probe
/// directions; a ball in a hollow shell's cavity is inside); `skip`'s faces are not
/// counted (-1: none). On one closed part it is RayCaster::contains. Needs the parts'
/// caster (parts.caster: set where a closed outward part could contain another).
bool inside_solid(const NestedParts& parts, const Eigen::Vector3d& p, int skip = -1);

}  // namespace skelarap::detail
