#pragma once
/// \file implicit_mesher.h
/// Private: closed triangle meshes of implicit surfaces {f = 0} (f < 0 inside).
/// Marching tetrahedra on a regular grid gives a watertight, manifold, outward
/// surface; a clean-up pass then removes its slivers (short-edge collapses,
/// max-min-angle edge flips, tangential relaxation projected back onto {f = 0}).

#include <skelarap/mesh.h>

#include <functional>
#include <vector>

namespace skelarap::detail {

/// An implicit function: returns f(p) and, when `gradient` is non-null, stores ∇f(p) there.
using ImplicitFunction = std::function<double(const Eigen::Vector3d& p, Eigen::Vector3d* gradient)>;

/// A segment from `a` to `b` swept by a ball of `radius`.
struct Capsule {
  Eigen::Vector3d a, b;
  double radius = 1;
};

/// Smooth union of capsule distance fields (distance to the segment minus the radius),
/// combined by the polynomial smooth minimum of radius `blend` (0 = plain union).
/// The smooth minimum only ever lowers the field, by at most blend / 4, so the
/// surface lies within the capsules' bounds grown by blend / 4.
class CapsuleUnion {
 public:
  CapsuleUnion(std::vector<Capsule> capsules, double blend);

  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient = nullptr) const;

  /// A box containing the surface.
  Eigen::Vector3d bounds_min() const;
  Eigen::Vector3d bounds_max() const;

  const std::vector<Capsule>& capsules() const { return capsules_; }
  double blend() const { return blend_; }

 private:
  std::vector<Capsule> capsules_;
  double blend_;
};

/// Options of mesh_implicit().
struct ImplicitMeshOptions {
  double cell = 0.1;              ///< grid spacing, about the final edge length
  double collapse_ratio = 0.4;    ///< edges shorter than collapse_ratio * cell are collapsed
  int relax_rounds = 4;           ///< rounds of (edge flips + tangential relaxation)
};

/// Meshes {f = 0} inside the box [lo, hi], which must contain the whole surface
/// (f > 0 on the box's boundary). The result is closed, manifold and oriented outward.
Mesh mesh_implicit(const ImplicitFunction& f, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                   const ImplicitMeshOptions& options = {});

/// The implicit function whose zero set make_cactus() meshes (defined in
/// shapes_cactus.cpp; exposed for the tests).
CapsuleUnion cactus_field();

}  // namespace skelarap::detail
