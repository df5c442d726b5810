#pragma once
/// \file nested_parts.h
/// The connected parts of a mesh as solids: which are closed, which face inward (the
/// cavities of a hollow solid), and which lie inside the solid of the others (an eye in a
/// head, teeth), judged by rays through one caster of the whole mesh whose hits are
/// counted per part. The skeleton's correlation leaves inner parts out of its rays, and the
/// extraction gives them no bones.
///
/// Orientation is per solid: a top-level closed part (one no other closed part is around)
/// faces as its own volume's sign says, and winding against the convention (outward, or
/// inward where every top-level part does: the whole mesh turned) it was exported
/// inside-out (a ball beside a larger sphere whose faces wind inward): it is read as the
/// solid it is meant to be, not as a cavity that turned the ball, the whole mesh's
/// orientation, inside out. A part inside others faces as the outermost of them does,
/// keeping its winding relative to it: the other way, it is a cavity (of a part exported
/// inside-out too, whose mirror took the parts inside it along), unless it lies in a
/// cavity, where it can only be a solid (a ball in a hollow shell), inside-out if so wound.

#include "detail/ray_caster.h"

#include <skelarap/mesh.h>

#include <memory>
#include <string>
#include <vector>

namespace skelarap::detail {

struct NestedParts {
  std::vector<Eigen::MatrixX3i> faces;  ///< per part, its faces (faces_by_component's order)
  std::unique_ptr<RayCaster> caster;    ///< of the whole mesh, where a part is tested (several parts)
  std::vector<int> face_part;           ///< per face of the mesh, its part
  std::vector<char> closed;             ///< every edge of the part in two of its faces
  std::vector<signed char> orientation; ///< the sign of its faces' normals where they point out of the solid (its outermost part's volume's)
  std::vector<char> inward;             ///< closed, inside others, winding the other way from the outermost of them (a cavity)
  std::vector<char> inside_out;         ///< closed, no cavity (inside no closed part, or in a cavity), winding against the solid's
  std::vector<char> inner;              ///< inside the solid of the other parts
  std::vector<int> lowest_vertex, vertex_count;
  int inner_count() const;
  int inside_out_count() const;
  bool several() const { return faces.size() > 1; }
};

/// The parts of `mesh`. A part is inner when at
/// least 95% of its vertices (at most 256 of them, spread over its numbering) are inside
/// the solid of the other parts (inside_solid without the part itself): so a part that
/// pokes out, touches another along a face or overlaps it is not; a part in a cavity
/// is not inside the solid. Only parts whose bounding box lies in a closed outward
/// part's are tested (without `find_inner`, none: `inner` stays 0, for the callers that
/// need only the orientations). A closed part is around another when it is around all but
/// 5% of up to 16 of its vertices (ray parity, whatever the orientations); only where the
/// closed parts wind both ways, and only the parts that could be a cavity or inside-out.
NestedParts nested_parts(const Mesh& mesh, bool find_inner = true);

/// "the part of vertex 482, 482 vertices; ...": the parts flagged in `which` (one per
/// part), the first five of them by their lowest vertex.
std::string part_names(const NestedParts& parts, const std::vector<char>& which);

/// The inside-out parts said in a sentence (empty without them): their faces wind against
/// the solid's, a volume counts them negative, `skelarap convert --orient` turns them.
std::string inside_out_text(const NestedParts& parts);

/// Whether the mesh's closed parts enclose volumes of both signs: the one case where a
/// part can be inside-out, tested in O(faces) before nested_parts' rays.
bool closed_parts_of_both_signs(const Mesh& mesh);

/// inside_out_text of the mesh's parts, found only where closed_parts_of_both_signs
/// (empty otherwise: no rays on a mesh of one winding).
std::string inside_out_parts_text(const Mesh& mesh);

/// Whether p is inside the solid: inside more closed parts that are not cavities than
/// cavities (a part is around p when its crossings are odd in two of the three probe
/// directions; a ball in a hollow shell's cavity is inside); `skip`'s faces are not
/// counted (-1: none). On one closed part it is RayCaster::contains. Needs the parts'
/// caster (parts.caster: set on a mesh of several parts, some of them closed).
bool inside_solid(const NestedParts& parts, const Eigen::Vector3d& p, int skip = -1);

}  // namespace skelarap::detail
