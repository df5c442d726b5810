#pragma once
/// \file constraints.h
/// Constraint files: groups of vertices that are held (anchors) or moved (handles).
///
/// ```
/// { "groups": [
///   { "name": "base", "select": { "box": { "min": [-2,-2,-2], "max": [2,2,0] } } },
///   { "name": "top",  "select": { "box": { "min": [-2,-2,8], "max": [2,2,10] } }, "translate": [5,0,-3] },
///   { "name": "arm",  "select": { "vertices": [12, 13, 40] },
///     "rotate": { "axis": [0,0,1], "degrees": 90, "center": [0,0,0] } },
///   { "name": "tip",  "select": { "sphere": { "center": [0,0,9], "radius": 0.5 } }, "translate": [0,1,0] },
///   { "name": "head", "select": { "bone": "neck" }, "rotate": { "axis": [1,0,0], "degrees": 30, "center": "neck" } }
/// ] }
/// ```
/// A selection may combine several selectors (box, sphere, vertices, bone); their union
/// is taken. Boxes and spheres are inclusive. A bone selector (rigged scenes) takes the
/// vertices bound to a bone by at least `min_weight` (default 0.5): `"bone": "neck"`,
/// `"bone": {"name": "neck", "min_weight": 0.3}`, or a list of these. A motion applies
/// rotate (about its center, default the origin, or a bone's name: its bind-pose origin)
/// and then translate: x' = R (x − c) + c + t. A group with no motion is an anchor.

#include <skelarap/io.h>
#include <skelarap/mesh.h>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace skelarap {

struct BoxSelector {
  Eigen::Vector3d min, max;
};
struct SphereSelector {
  Eigen::Vector3d center;
  double radius = 0;
};

/// The vertices bound to a bone of the rig by at least min_weight (in (0, 1]).
struct BoneSelector {
  std::string bone;
  double min_weight = 0.5;
};

/// Which vertices a group takes: the union of all selectors given.
struct Selection {
  std::vector<BoxSelector> boxes;
  std::vector<SphereSelector> spheres;
  std::vector<int> vertices;
  std::vector<BoneSelector> bones;
};

struct Rotation {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double degrees = 0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  /// When set, the center is this bone's bind-pose origin (resolve_constraints puts it in `center`).
  std::string center_bone;
};

/// Rotate (optional) then translate.
struct Motion {
  std::optional<Rotation> rotate;
  Eigen::Vector3d translate = Eigen::Vector3d::Zero();
  /// Applies the motion to a point.
  Eigen::Vector3d apply(const Eigen::Vector3d& x) const;
  /// Applies a fraction t of it: the rotation by t × its angle about the same centre,
  /// then t × the translation (t = 1: apply; t = 0: x). A 360° turn goes round once.
  Eigen::Vector3d apply_part(const Eigen::Vector3d& x, double t) const;
};

struct ConstraintGroup {
  std::string name;
  Selection select;
  std::optional<Motion> motion;  ///< none: an anchor
};

struct ConstraintSet {
  std::vector<ConstraintGroup> groups;
  /// Where the set was read from (the file's path, or parse_constraints's `what`), so that
  /// resolve_constraints's messages name it; empty for a set made in code.
  std::string source;
};

/// Parses the JSON text. Throws InvalidInput naming `what` and the group at fault. A
/// "comment" string in any object is ignored (so not kept in the set).
ConstraintSet parse_constraints(const std::string& json_text, const std::string& what = "constraints");
/// Reads a constraints file (IoError if unreadable or not text, as read_text_input;
/// InvalidInput if malformed).
ConstraintSet read_constraints(const std::filesystem::path& path);
/// Serializes back to the same JSON format (parse_constraints(to_json(c)) == c). Throws
/// InvalidInput naming the group for a value that is not finite (JSON has no NaN).
std::string constraints_to_json(const ConstraintSet& constraints);

/// Constrained vertices and their targets, sorted by vertex index.
struct ResolvedConstraints {
  std::vector<int> vertices;    ///< sorted, unique
  Eigen::MatrixX3d targets;     ///< #vertices x 3
  std::vector<int> group;       ///< group index per constrained vertex
  std::vector<int> group_sizes; ///< vertices selected per group
  /// Per group, its motion with a bone centre resolved (none: an anchor), for
  /// targets_part_way. Empty for constraints made in code from vertices and targets.
  std::vector<std::optional<Motion>> motions;
};

/// The targets a fraction t ∈ [0, 1] of the way: each constrained vertex moved by t of its
/// group's motion (Motion::apply_part), or, without recorded motions, on the straight line
/// from its rest position in `V` to its target. t = 1 gives `targets` exactly. Throws
/// InvalidInput when t is outside [0, 1]; when the constraints do not hang together (not
/// one target row per vertex, or, with recorded motions, not one group per vertex, each a
/// group with a motion entry; deform() checks the same before its set-up); or for t < 1
/// when a constrained vertex is not a row of V or its row there is not finite or beyond
/// ±kMaxCoordinate.
Eigen::MatrixX3d targets_part_way(const ResolvedConstraints& constraints, const Eigen::MatrixX3d& V, double t);

/// Selects the vertices of every group on the rest positions `V` and computes their
/// targets. `skin` (skin_weights of the mesh file; may be null) serves the bone
/// selectors and bone centers. Throws InvalidInput naming `what` (empty: the set's
/// source, or "constraints" for a set made in code) and the group or vertex
/// when a group selects no vertex, a vertex index is out of range, a vertex is in two
/// groups with different targets, or a bone is asked for that the rig does not have (or
/// there is no rig); and for a group made in code that a file could not hold (a rotation
/// axis of zero or not finite, a negative sphere radius, a min_weight outside (0, 1]).
ResolvedConstraints resolve_constraints(const ConstraintSet& constraints, const Eigen::MatrixX3d& V,
                                        const std::string& what = "", const SkinWeights* skin = nullptr);
/// The same for a mesh file, with its skin weights.
ResolvedConstraints resolve_constraints(const ConstraintSet& constraints, const MeshFile& file,
                                        const std::string& what = "");

}  // namespace skelarap
