#pragma once
// Checks of the arrays that the public functions taking positions and faces separately
// (the volumes, the error figures) read by index: a face or vertex index past the
// positions, or positions of another size than the mesh's, is refused with InvalidInput
// naming the function and the element, rather than read out of bounds.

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
