#include <skelarap/constraints.h>
#include <skelarap/errors.h>

#include "detail/argument_checks.h"
#include "detail/json_util.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <initializer_list>
#include <map>
#include <sstream>

namespace skelarap {

using nlohmann::json;
using detail::JsonReader;

Eigen::Vector3d Motion::apply(const Eigen::Vector3d& x) const {
  Eigen::Vector3d y = x;
  if (rotate) {
    // fmod: whole turns do nothing, and a huge angle cannot overflow to inf; the stable
    // normalization keeps a huge axis (1e200: its squared norm overflows) a unit axis.
    const double radians = std::fmod(rotate->degrees, 360.0) * M_PI / 180.0;
    const Eigen::AngleAxisd R(radians, rotate->axis.stableNormalized());
    y = R * (x - rotate->center) + rotate->center;
  }
  return y + translate;
}

Eigen::Vector3d Motion::apply_part(const Eigen::Vector3d& x, double t) const {
  if (t == 1) return apply(x);  // exactly the targets at the end
  Motion part;
  part.translate = t * translate;
  if (rotate) {
    part.rotate = rotate;
    part.rotate->degrees = t * rotate->degrees;  // (apply takes whole turns off)
  }
  return part.apply(x);
}

namespace {

Selection parse_selection(const JsonReader& r) {
  Selection s;
  bool any = false;
  for (const auto& [key, value] : r.value().items()) {
    if (detail::is_comment(r, key)) continue;
    const JsonReader sub = r.at(key);
    if (key == "box") {
      sub.check_keys({"min", "max"});
      s.boxes.push_back({sub.vec3("min"), sub.vec3("max")});
      for (int k = 0; k < 3; ++k)
        if (s.boxes.back().min[k] > s.boxes.back().max[k])
          sub.fail("box min exceeds max on axis " + std::string(1, "xyz"[k]));
    } else if (key == "sphere") {
      sub.check_keys({"center", "radius"});
      SphereSelector sp{sub.vec3("center"), sub.number("radius")};
      if (!(sp.radius >= 0)) sub.fail("sphere radius must be >= 0");
      s.spheres.push_back(sp);
    } else if (key == "vertices") {
      if (!value.is_array()) sub.fail("must be an array of vertex indices");
      for (size_t k = 0; k < value.size(); ++k) {
        const auto& v = value[k];
        // true/false: a mask of all vertices where the indices were meant (numpy's V[:, 2] > 8).
        if (v.is_boolean())
          sub.fail("element " + std::to_string(k) + " is " + v.dump() +
                   ", not an integer vertex index: a mask of the vertices? give the indices of its true entries "
                   "(in Python, np.flatnonzero(mask))");
        if (!v.is_number_integer())
          sub.fail("element " + std::to_string(k) + " is not an integer vertex index" + detail::whole_float_hint(v));
        // Compared as JSON holds it: an unsigned value above INT64_MAX reads as a negative long long.
        constexpr long long max_index = std::numeric_limits<int>::max();
        const bool in_range = v.is_number_unsigned() ? v.get<std::uint64_t>() <= static_cast<std::uint64_t>(max_index)
                                                     : v.get<long long>() >= 0 && v.get<long long>() <= max_index;
        if (!in_range) sub.fail("vertex index " + v.dump() + " out of range");
        const auto index = v.get<long long>();
        s.vertices.push_back(static_cast<int>(index));
      }
    } else if (key == "bone") {
      // "name", {"name": ..., "min_weight": ...}, or a list of these.
      const auto parse_bone = [&](const JsonReader& b) {
        BoneSelector bone;
        if (b.value().is_string()) {
          bone.bone = b.value().get<std::string>();
        } else if (b.value().is_object()) {
          b.check_keys({"name", "min_weight"});
          bone.bone = b.string("name");
          if (b.value().contains("min_weight")) bone.min_weight = b.number("min_weight");
        } else {
          b.fail("must be a bone name or {\"name\": ..., \"min_weight\": ...}");
        }
        if (bone.bone.empty()) b.fail("the bone name is empty");
        if (!(bone.min_weight > 0 && bone.min_weight <= 1)) b.fail("min_weight must be in (0, 1]");
        s.bones.push_back(bone);
      };
      if (value.is_array()) {
        if (value.empty()) sub.fail("lists no bone");
        for (size_t k = 0; k < value.size(); ++k) parse_bone(sub.at(k));
      } else {
        parse_bone(sub);
      }
    } else {
      sub.fail("unknown selector (expected box, sphere, vertices or bone)");
    }
    any = true;
  }
  if (!any) r.fail("selects nothing (give box, sphere, vertices or bone)");
  return s;
}

}  // namespace

ConstraintSet parse_constraints(const std::string& json_text, const std::string& what) {
  const json root = detail::parse_json(json_text, what);
  const JsonReader r(root, what);
  if (!root.is_object() || !root.contains("groups")) r.fail("expected an object with a \"groups\" array");
  r.check_keys({"groups"});
  const JsonReader groups = r.at("groups");
  if (!groups.value().is_array()) groups.fail("must be an array");
  ConstraintSet set;
  set.source = what;
  std::map<std::string, size_t> group_of_name;  // messages name groups: two of one name would read as one
  for (size_t g = 0; g < groups.value().size(); ++g) {
    const JsonReader gr = groups.at(g);
    if (!gr.value().is_object()) gr.fail("must be an object");
    ConstraintGroup group;
    const bool named_in_file = gr.value().contains("name");
    group.name = named_in_file ? gr.string("name") : "group " + std::to_string(g);
    if (const auto [first, inserted] = group_of_name.try_emplace(group.name, g); !inserted)
      gr.fail(std::string(named_in_file ? "" : "it has no name, and ") + "its name \"" + group.name +
              "\" is also the name of groups[" + std::to_string(first->second) +
              "]: give each group a name of its own (the messages name groups by it)");
    const JsonReader named = gr.renamed("group \"" + group.name + "\"");
    named.check_keys({"name", "select", "translate", "rotate"});
    if (!gr.value().contains("select")) named.fail("has no \"select\"");
    group.select = parse_selection(named.at("select"));
    if (gr.value().contains("translate") || gr.value().contains("rotate")) {
      Motion m;
      if (gr.value().contains("translate")) m.translate = named.vec3("translate");
      if (gr.value().contains("rotate")) {
        const JsonReader rot = named.at("rotate");
        rot.check_keys({"axis", "degrees", "center"});
        Rotation rotation;
        rotation.axis = rot.vec3("axis");
        rotation.degrees = rot.number("degrees");
        if (rot.value().contains("center")) {
          if (rot.value()["center"].is_string()) {
            rotation.center_bone = rot.string("center");
            if (rotation.center_bone.empty()) rot.at("center").fail("the bone name is empty");
          } else {
            rotation.center = rot.vec3("center");
          }
        }
        const double largest = rotation.axis.cwiseAbs().maxCoeff();
        if (largest == 0) rot.fail("axis must not be zero");
        rotation.axis /= largest;  // only its direction counts; [1e-200, 0, 0] has a norm that underflows to 0
        m.rotate = rotation;
      }
      group.motion = m;
    }
    set.groups.push_back(std::move(group));
  }
  if (set.groups.empty()) r.fail("has no groups");
  return set;
}

ConstraintSet read_constraints(const std::filesystem::path& path) {
  return parse_constraints(detail::read_text_file(path), path.string());
}

namespace {

/// JSON has no NaN or infinity (nlohmann writes null, which no reader takes back): throws
/// InvalidInput naming the group and the value, so that nothing is written.
void require_finite_for_json(const ConstraintGroup& g) {
  const auto fail = [&](const std::string& what, const std::string& value) {
    throw InvalidInput("cannot write the constraints: group \"" + g.name + "\" has " + what + " " + value +
                       ", which is not a finite number");
  };
  const auto vec = [&](const std::string& what, const Eigen::Vector3d& v) {
    if (v.allFinite()) return;
    std::ostringstream s;  // (std::to_string has no nan)
    s << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
    fail(what, s.str());
  };
  const auto number = [&](const std::string& what, double x) {
    if (std::isfinite(x)) return;
    std::ostringstream s;
    s << x;
    fail(what, s.str());
  };
  for (const BoxSelector& b : g.select.boxes) vec("a box min", b.min), vec("a box max", b.max);
  for (const SphereSelector& sp : g.select.spheres) vec("a sphere center", sp.center), number("a sphere radius", sp.radius);
  for (const BoneSelector& b : g.select.bones) number("the min_weight of bone \"" + b.bone + "\"", b.min_weight);
  if (!g.motion) return;
  vec("translate", g.motion->translate);
  if (const std::optional<Rotation>& r = g.motion->rotate) {
    vec("the rotation axis", r->axis);
    number("the rotation degrees", r->degrees);
    if (r->center_bone.empty()) vec("the rotation center", r->center);
  }
}

}  // namespace

std::string constraints_to_json(const ConstraintSet& constraints) {
  auto vec = [](const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); };
  json groups = json::array();
  for (const auto& g : constraints.groups) {
    require_finite_for_json(g);
    json select = json::object();
    // A single selector of each kind round-trips directly; several boxes or spheres
    // are written as vertex lists by the caller (the editor resolves them first).
    if (!g.select.boxes.empty()) select["box"] = {{"min", vec(g.select.boxes[0].min)}, {"max", vec(g.select.boxes[0].max)}};
    if (!g.select.spheres.empty())
      select["sphere"] = {{"center", vec(g.select.spheres[0].center)}, {"radius", g.select.spheres[0].radius}};
    if (!g.select.bones.empty()) {
      select["bone"] = json::array();
      for (const BoneSelector& b : g.select.bones)
        select["bone"].push_back({{"name", valid_utf8(b.bone)}, {"min_weight", b.min_weight}});
    }
    // An empty selection is written as an empty vertex list (not as `{}`, which
    // parse_constraints refuses), so that every set reads back.
    if (!g.select.vertices.empty() || select.empty()) select["vertices"] = g.select.vertices;
    // Names set through the API (a rig's bone names, from assimp) need not be UTF-8.
    json group = {{"name", valid_utf8(g.name)}, {"select", select}};
    if (g.motion) {
      if (g.motion->rotate)
        group["rotate"] = {{"axis", vec(g.motion->rotate->axis)},
                           {"degrees", g.motion->rotate->degrees},
                           {"center", g.motion->rotate->center_bone.empty() ? vec(g.motion->rotate->center)
                                                                            : json(valid_utf8(g.motion->rotate->center_bone))}};
      group["translate"] = vec(g.motion->translate);
    }
    groups.push_back(group);
  }
  return json{{"groups", groups}}.dump(2) + "\n";
}

namespace {

/// The bone of the rig that a group asks for, or an error naming the group and the bones there are.
const SkinWeights::Bone& bone_for(const SkinWeights* skin, const std::string& bone, const std::string& what,
                                  const std::string& group) {
  const std::string where = what + ": group \"" + group + "\" asks for bone \"" + bone + "\", but ";
  if (skin == nullptr || skin->bones.empty())
    throw InvalidInput(where + "the mesh has no rig (bones come with skinned glTF, FBX or COLLADA scenes; a bone "
                               "selector names a rig's bone, not a bone of the -s skeleton)");
  if (const SkinWeights::Bone* b = skin->find(bone)) return *b;
  std::string names;
  for (size_t k = 0; k < skin->bones.size() && k < 20; ++k) names += (k ? ", " : "") + skin->bones[k].name;
  if (skin->bones.size() > 20) names += ", ...";
  throw InvalidInput(where + "the rig has no bone of that name (its bones: " + names + ")");
}

/// A group made in code is held to what parse_constraints holds a file's to: a zero
/// rotation axis became a scaling (AngleAxis of a zero vector is cos θ · I) and a negative
/// sphere radius selected nothing, both without a word.
void require_resolvable(const ConstraintGroup& group, const std::string& what) {
  const std::string where = what + ": group \"" + group.name + "\"";
  for (const SphereSelector& sphere : group.select.spheres)
    if (!(sphere.radius >= 0)) throw InvalidInput(where + ": sphere radius must be >= 0, got " + detail::number_text(sphere.radius));
  for (const BoneSelector& bone : group.select.bones)
    if (!(bone.min_weight > 0 && bone.min_weight <= 1))
      throw InvalidInput(where + ": the min_weight of bone \"" + bone.bone + "\" must be in (0, 1], got " +
                         detail::number_text(bone.min_weight));
  if (!group.motion || !group.motion->rotate) return;
  const Rotation& rotation = *group.motion->rotate;
  if (!rotation.axis.allFinite() || rotation.axis.cwiseAbs().maxCoeff() == 0) {
    std::ostringstream s;
    s << where << ": the rotation axis (" << rotation.axis.x() << ", " << rotation.axis.y() << ", " << rotation.axis.z()
      << ") must be finite and not zero";
    throw InvalidInput(s.str());
  }
}

}  // namespace

ResolvedConstraints resolve_constraints(const ConstraintSet& constraints, const MeshFile& file, const std::string& what) {
  const SkinWeights skin = skin_weights(file);
  return resolve_constraints(constraints, file.mesh.V, what, &skin);
}

ResolvedConstraints resolve_constraints(const ConstraintSet& constraints, const Eigen::MatrixX3d& V,
                                        const std::string& what_given, const SkinWeights* skin) {
  const std::string what = !what_given.empty() ? what_given : !constraints.source.empty() ? constraints.source : "constraints";
  const int n = static_cast<int>(V.rows());
  // Per vertex: the group that claimed it first and its target.
  std::map<int, std::pair<int, Eigen::Vector3d>> claimed;
  ResolvedConstraints out;
  // "Same target" when two groups select a vertex: equal up to round-off, relative to the
  // mesh size and to the targets' magnitude (never absolute: a mesh of size 1e-12 had
  // every conflict pass).
  const double diagonal = bounding_box_diagonal(V);
  const auto same_target = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return (a - b).norm() <= 1e-12 * (diagonal + std::max(a.norm(), b.norm()));
  };
  for (size_t g = 0; g < constraints.groups.size(); ++g) {
    const ConstraintGroup& group = constraints.groups[g];
    require_resolvable(group, what);
    std::vector<int> selected;
    for (int v : group.select.vertices) {
      if (v < 0) throw InvalidInput(what + ": group \"" + group.name + "\" selects vertex " + std::to_string(v) +
                                    ": vertex indices count from 0");
      if (v >= n) {
        std::ostringstream s;
        s << what << ": group \"" << group.name << "\" selects vertex " << v << ", but the mesh has " << n
          << " vertices (indices count from 0: the last is " << n - 1 << ")";
        throw InvalidInput(s.str());
      }
      selected.push_back(v);
    }
    for (const BoneSelector& b : group.select.bones)
      for (int v : bone_for(skin, b.bone, what, group.name).vertices_bound(b.min_weight))
        if (v < n) selected.push_back(v);
    std::optional<Motion> motion = group.motion;
    if (motion && motion->rotate && !motion->rotate->center_bone.empty())
      motion->rotate->center = bone_for(skin, motion->rotate->center_bone, what, group.name).origin;
    out.motions.push_back(motion);
    for (int v = 0; v < n; ++v) {
      const Eigen::Vector3d p = V.row(v);
      bool in = false;
      for (const auto& b : group.select.boxes)
        in = in || ((p.array() >= b.min.array()).all() && (p.array() <= b.max.array()).all());
      for (const auto& sp : group.select.spheres) in = in || (p - sp.center).norm() <= sp.radius;
      if (in) selected.push_back(v);
    }
    std::sort(selected.begin(), selected.end());
    selected.erase(std::unique(selected.begin(), selected.end()), selected.end());
    if (selected.empty())
      throw InvalidInput(what + ": group \"" + group.name + "\" selects no vertex");
    out.group_sizes.push_back(static_cast<int>(selected.size()));
    for (int v : selected) {
      const Eigen::Vector3d rest = V.row(v);
      const Eigen::Vector3d target = motion ? motion->apply(rest) : rest;
      if (!detail::deformable_position(rest)) {  // the mesh's fault, not the motion's
        std::ostringstream s;
        s << what << ": group \"" << group.name << "\" selects vertex " << v << ", at (" << rest.x() << ", " << rest.y()
          << ", " << rest.z() << "), beyond ±1e100: too large to deform in double precision";
        throw InvalidInput(s.str());
      }
      if (!detail::deformable_position(target)) {
        std::ostringstream s;
        s << what << ": group \"" << group.name << "\" moves vertex " << v << " to a non-finite position or beyond ±1e100 ("
          << target.x() << ", " << target.y() << ", " << target.z() << "): the motion is too large";
        throw InvalidInput(s.str());
      }
      auto [it, inserted] = claimed.try_emplace(v, static_cast<int>(g), target);
      if (!inserted && !same_target(it->second.second, target)) {
        std::ostringstream s;
        s << what << ": vertex " << v << " is in group \"" << constraints.groups[it->second.first].name
          << "\" and in group \"" << group.name << "\" with different targets";
        throw InvalidInput(s.str());
      }
    }
  }
  out.targets.resize(static_cast<Eigen::Index>(claimed.size()), 3);
  Eigen::Index k = 0;
  for (const auto& [v, gt] : claimed) {
    out.vertices.push_back(v);
    out.group.push_back(gt.first);
    out.targets.row(k++) = gt.second.transpose();
  }
  return out;
}

Eigen::MatrixX3d targets_part_way(const ResolvedConstraints& c, const Eigen::MatrixX3d& V, double t) {
  if (!(t >= 0 && t <= 1)) throw InvalidInput("targets_part_way: the fraction must be in [0, 1], got " + std::to_string(t));
  // (A set made in code with fewer target rows than vertices was written past its end.)
  detail::require_consistent(c, "targets_part_way");
  if (t == 1) return c.targets;
  // Motions recorded by resolve_constraints, one per group (a set made in code has none).
  const bool by_motion = !c.motions.empty();
  Eigen::MatrixX3d targets(c.targets.rows(), 3);
  for (size_t k = 0; k < c.vertices.size(); ++k) {
    const int v = c.vertices[k];
    if (v < 0 || v >= V.rows())
      throw InvalidInput("targets_part_way: constrained vertex " + std::to_string(v) + " is not a row of the " +
                         std::to_string(V.rows()) + " rest positions");
    const auto row = static_cast<Eigen::Index>(k);
    const Eigen::Vector3d rest = V.row(v);
    if (!detail::deformable_position(rest)) {  // it would pass through into the targets
      std::ostringstream s;
      s << "targets_part_way: constrained vertex " << v << " is at (" << rest.x() << ", " << rest.y() << ", " << rest.z()
        << ") in the rest positions, not finite or beyond ±1e100";
      throw InvalidInput(s.str());
    }
    if (!by_motion) {
      targets.row(row) = (rest + t * (c.targets.row(row).transpose() - rest)).transpose();
      continue;
    }
    const std::optional<Motion>& motion = c.motions[static_cast<size_t>(c.group[k])];
    targets.row(row) = (motion ? motion->apply_part(rest, t) : rest).transpose();
  }
  return targets;
}

}  // namespace skelarap
