#include <skelarap/errors.h>
#include <skelarap/shapes.h>

#include "detail/implicit_mesher.h"

#include <string>

namespace skelarap {
namespace {

// Dimensions of the cactus, shared by the surface and the skeleton so that every
// bone lies on the axis of a capsule (hence inside the surface).
constexpr double kTrunkRadius = 1.0;
constexpr double kTrunkHeight = 8.0;   // trunk axis from z = 0 to z = 8
constexpr double kArmRadius = 0.6;
constexpr double kArmReach = 2.5;      // horizontal run of an arm, from the trunk axis to the elbow
constexpr double kArmRise = 2.5;       // vertical run of an arm, from the elbow to the tip
constexpr double kLeftArmHeight = 3.0;   // the arm on the -x side
constexpr double kRightArmHeight = 5.0;  // the arm on the +x side
constexpr double kBlend = 0.3;         // smooth-union radius (fillets where arms meet)

Eigen::Vector3d elbow(double side, double height) { return {side * kArmReach, 0, height}; }
Eigen::Vector3d tip(double side, double height) { return {side * kArmReach, 0, height + kArmRise}; }

}  // namespace

Skeleton cactus_skeleton() {
  Skeleton s;
  s.joints.resize(8, 3);
  s.joints.row(0) << 0, 0, 0;
  s.joints.row(1) << 0, 0, kLeftArmHeight;
  s.joints.row(2) << 0, 0, kRightArmHeight;
  s.joints.row(3) << 0, 0, kTrunkHeight;
  s.joints.row(4) = elbow(-1, kLeftArmHeight).transpose();
  s.joints.row(5) = tip(-1, kLeftArmHeight).transpose();
  s.joints.row(6) = elbow(+1, kRightArmHeight).transpose();
  s.joints.row(7) = tip(+1, kRightArmHeight).transpose();
  s.bones = {{0, 1}, {1, 2}, {2, 3},   // trunk
             {1, 4}, {4, 5},           // left arm: out to the elbow, up to the tip
             {2, 6}, {6, 7}};          // right arm
  return s;
}

detail::CapsuleUnion detail::cactus_field() {
  const Eigen::Vector3d left_root(0, 0, kLeftArmHeight), right_root(0, 0, kRightArmHeight);
  // The trunk is a single capsule: a smooth union of its three collinear bones would
  // bulge (by blend / 4) around the joints where they meet.
  return CapsuleUnion({{Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, kTrunkHeight), kTrunkRadius},
                       {left_root, elbow(-1, kLeftArmHeight), kArmRadius},
                       {elbow(-1, kLeftArmHeight), tip(-1, kLeftArmHeight), kArmRadius},
                       {right_root, elbow(+1, kRightArmHeight), kArmRadius},
                       {elbow(+1, kRightArmHeight), tip(+1, kRightArmHeight), kArmRadius}},
                      kBlend);
}

Mesh make_cactus(int resolution) {
  if (resolution < 4 || resolution > kMaxCactusResolution)
    throw InvalidInput("make_cactus: resolution must be in [4, " + std::to_string(kMaxCactusResolution) +
                       "] cells across the trunk, got " + std::to_string(resolution));
  const detail::CapsuleUnion field = detail::cactus_field();
  detail::ImplicitMeshOptions options;
  options.cell = 2 * kTrunkRadius / resolution;
  return detail::mesh_implicit(
      [&field](const Eigen::Vector3d& p, Eigen::Vector3d* g) { return field(p, g); },
      field.bounds_min(), field.bounds_max(), options);
}

}  // namespace skelarap
