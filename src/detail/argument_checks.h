#pragma once
// Checks of the arrays that the public functions taking positions and faces separately
// (the volumes, the error figures) read by index: a face or vertex index past the
// positions, or positions of another size than the mesh's, is refused with InvalidInput
// naming the function and the element, rather than read out of bounds.

#include <skelarap/constraints.h>
#include <skelarap/errors.h>
#include <skelarap/mesh.h>

#include <Eigen/Core>
#include <sstream>
#include <string>

namespace skelarap::detail {

/// Throws InvalidInput "<what>: face f has vertex index i, outside the N positions given".
inline void require_faces_in_range(const Eigen::MatrixX3i& F, Eigen::Index vertex_count, const std::string& what) {
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (F(f, k) < 0 || F(f, k) >= vertex_count)
        throw InvalidInput(what + ": face " + std::to_string(f) + " has vertex index " + std::to_string(F(f, k)) +
                           ", outside the " + std::to_string(vertex_count) + " positions given");
}

/// Throws InvalidInput "<what>: <name>: R rows, expected E (<why>)" unless rows == expected.
inline void require_rows(Eigen::Index rows, Eigen::Index expected, const std::string& what, const std::string& name,
                         const std::string& why) {
  if (rows != expected)
    throw InvalidInput(what + ": " + name + ": " + std::to_string(rows) + " rows, expected " + std::to_string(expected) +
                       " (" + why + ")");
}

/// Throws InvalidInput "<what>: <noun> index i, outside the N <of>" unless 0 <= index < count.
inline void require_index(long index, Eigen::Index count, const std::string& what, const std::string& noun,
                          const std::string& of = "positions given") {
  if (index < 0 || index >= count)
    throw InvalidInput(what + ": " + noun + " index " + std::to_string(index) + ", outside the " + std::to_string(count) +
                       " " + of);
}

/// Throws InvalidInput "<what>: <name>: vertex v is at (x, y, z), not a finite position"
/// for the first row of V with a NaN or an infinity (the error figures: a NaN drops out
/// of a maximum and out of the fold test, and a handle error of 0 passed for met).
inline void require_finite_rows(const Eigen::MatrixX3d& V, const std::string& what, const std::string& name) {
  if (V.allFinite()) return;
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (!V.row(v).allFinite()) {
      std::ostringstream s;
      s << what << ": " << name << ": vertex " << v << " is at (" << V(v, 0) << ", " << V(v, 1) << ", " << V(v, 2)
        << "), not a finite position";
      throw InvalidInput(s.str());
    }
}

/// Throws InvalidInput naming `what` when a ResolvedConstraints made or changed in code
/// does not hang together: not one target row per vertex, or (with recorded motions) not
/// one group per vertex, each a group with a motion entry. (A group index past the
/// motions made targets_part_way drop the rotations for straight lines: a twist dragged
/// in steps unwound.)
inline void require_consistent(const ResolvedConstraints& c, const std::string& what) {
  require_rows(c.targets.rows(), static_cast<Eigen::Index>(c.vertices.size()), what, "the constraints' targets",
               "one per constrained vertex");
  if (c.motions.empty()) return;
  if (c.group.size() != c.vertices.size())
    throw InvalidInput(what + ": the constraints have " + std::to_string(c.group.size()) + " group entries for " +
                       std::to_string(c.vertices.size()) + " constrained vertices (one each, indexing the " +
                       std::to_string(c.motions.size()) + " motions)");
  for (size_t k = 0; k < c.group.size(); ++k)
    if (c.group[k] < 0 || static_cast<size_t>(c.group[k]) >= c.motions.size())
      throw InvalidInput(what + ": constrained vertex " + std::to_string(c.vertices[k]) + " is in group " +
                         std::to_string(c.group[k]) + ", but the constraints record the motions of " +
                         std::to_string(c.motions.size()) + " groups");
}

/// A number for a message, %g-like: std::to_string writes 1e300 with 301 digits and 1e-7
/// as 0.000000.
inline std::string number_text(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

/// Whether every coordinate of the position p is finite and within ±kMaxCoordinate (the
/// range the deformation and its figures accept: mesh.h).
template <class Derived>
bool deformable_position(const Eigen::MatrixBase<Derived>& p) {
  return p.allFinite() && p.cwiseAbs().maxCoeff() <= kMaxCoordinate;
}

}  // namespace skelarap::detail
