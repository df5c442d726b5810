#include <skelarap/errors.h>
#include <skelarap/skeleton.h>

#include "detail/argument_checks.h"
#include "detail/edge_lengths.h"
#include "detail/json_util.h"
#include "detail/nested_parts.h"
#include "detail/parallel.h"
#include "detail/ray_caster.h"
#include "detail/skeleton_fan.h"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>

namespace skelarap {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& what, const std::string& message) {
  throw InvalidInput(what + ": " + message);
}

std::string bone_name(size_t b, const Edge& bone) {
  return "bone " + std::to_string(b) + " [" + std::to_string(bone[0]) + ", " +
         std::to_string(bone[1]) + "]";
}

std::string out_of_range(size_t b, const std::string& index, Eigen::Index joint_count) {
  return "bone " + std::to_string(b) + ": joint index " + index + " out of range (" +
         std::to_string(joint_count) + " joints)";
}

// excerpt's text of v, appended to `out` until it holds more than kExcerptLength
// characters, arrays and objects below kExcerptDepth levels written as [...] and {...}.
constexpr size_t kExcerptLength = 60;
constexpr int kExcerptDepth = 8;
void append_excerpt(const json& v, std::string& out, int depth) {
  if (!v.is_structured()) {
    out += v.dump();
    return;
  }
  const char open = v.is_array() ? '[' : '{', close = v.is_array() ? ']' : '}';
  if (depth >= kExcerptDepth) {
    out += std::string{open} + "..." + close;
    return;
  }
  out += open;
  for (auto it = v.begin(); it != v.end() && out.size() <= kExcerptLength; ++it) {
    if (it != v.begin()) out += ',';
    if (v.is_object()) out += json(it.key()).dump() + ':';
    append_excerpt(*it, out, depth + 1);
  }
  out += close;
}

// A JSON value as quoted in a message, cut short. (Not dump(): it recursed through a
// joint nested 100,000 arrays deep and overflowed the stack.)
std::string excerpt(const json& value) {
  std::string s;
  append_excerpt(value, s, 0);
  return s.size() <= kExcerptLength ? s : s.substr(0, kExcerptLength - 3) + "...";
}

// The joints that bones use (indices in range), ascending. A joint no bone uses counts
// nowhere: over every joint, one far off made the bones "zero length".
std::vector<int> used_joints(const Skeleton& skeleton) {
  std::vector<char> on_bone(static_cast<size_t>(skeleton.joints.rows()), 0);
  for (const Edge& bone : skeleton.bones)
    for (int j : bone)
      if (j >= 0 && j < skeleton.joints.rows()) on_bone[static_cast<size_t>(j)] = 1;
  std::vector<int> used;
  for (int j = 0; j < static_cast<int>(on_bone.size()); ++j)
    if (on_bone[static_cast<size_t>(j)]) used.push_back(j);
  return used;
}

// The box of the joints that bones use: its diagonal (0 when none) is the scale of "zero
// length" and of "at the same place"; its longest axis the direction the searches for
// near pairs sweep along (along x, a chain of 50,000 joints on the z axis had every pair
// compared).
struct JointBox {
  Eigen::Vector3d low = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), high = -low;
  explicit JointBox(const Skeleton& skeleton) {
    for (int j : used_joints(skeleton))
      low = low.cwiseMin(skeleton.joints.row(j).transpose()), high = high.cwiseMax(skeleton.joints.row(j).transpose());
  }
  double diagonal() const { return (high - low).allFinite() ? (high - low).norm() : 0.0; }
  int longest_axis() const {
    int axis = 0;
    if ((high - low).allFinite()) (high - low).maxCoeff(&axis);
    return axis;
  }
};

// Calls near(a, b, d) for every pair of joints a < b that bones use and that lie at most
// `distance` apart (d their distance): a sweep along the joints' longest extent.
template <class Near>
void for_each_near_joint_pair(const Skeleton& skeleton, double distance, Near&& near) {
  const Eigen::MatrixX3d& J = skeleton.joints;
  std::vector<int> order = used_joints(skeleton);
  const int axis = JointBox(skeleton).longest_axis();
  std::sort(order.begin(), order.end(), [&](int a, int b) { return J(a, axis) < J(b, axis) || (J(a, axis) == J(b, axis) && a < b); });
  for (size_t i = 0; i < order.size(); ++i)
    for (size_t k = i + 1; k < order.size() && J(order[k], axis) - J(order[i], axis) <= distance; ++k)
      if (const double d = (J.row(order[i]) - J.row(order[k])).norm(); d <= distance)
        near(std::min(order[i], order[k]), std::max(order[i], order[k]), d);
}

const json& array_member(const json& doc, const char* key, const std::string& what) {
  const auto it = doc.find(key);
  if (it == doc.end()) fail(what, std::string("missing \"") + key + "\"");
  if (!it->is_array())
    fail(what, std::string("\"") + key + "\" must be an array, got " + it->type_name());
  return *it;
}

// A bone's joint index, or nothing when the JSON integer does not fit in an int.
std::optional<int> as_index(const json& v) {
  if (v.is_number_unsigned()) {
    const auto u = v.get<std::uint64_t>();
    if (u > static_cast<std::uint64_t>(INT_MAX)) return std::nullopt;
    return static_cast<int>(u);
  }
  const auto s = v.get<std::int64_t>();
  if (s < INT_MIN || s > INT_MAX) return std::nullopt;
  return static_cast<int>(s);
}

// The bones at each joint, with their unit directions leaving the joint.
struct Leaving {
  size_t bone;
  Eigen::Vector3d direction;
};
std::map<int, std::vector<Leaving>> bones_at_joints(const Skeleton& skeleton) {
  std::map<int, std::vector<Leaving>> at;
  for (size_t b = 0; b < skeleton.bones.size(); ++b) {
    const Edge& e = skeleton.bones[b];
    const Eigen::Vector3d d = (skeleton.joints.row(e[1]) - skeleton.joints.row(e[0])).normalized();
    at[e[0]].push_back({b, d});
    at[e[1]].push_back({b, -d});
  }
  return at;
}

}  // namespace

Skeleton parse_skeleton(const std::string& json_text, const std::string& what) {
  const json doc = detail::parse_json(json_text, what);
  if (!doc.is_object())
    fail(what, std::string("expected an object {\"joints\": [[x,y,z],...], \"bones\": [[i,j],...]}, got ") +
                   doc.type_name());
  const json& joints = array_member(doc, "joints", what);
  const json& bones = array_member(doc, "bones", what);
  detail::JsonReader(doc, what).check_keys({"joints", "bones"});  // a typo ("bone_radius", "Joints") is an error

  Skeleton skeleton;
  skeleton.source = what;
  skeleton.joints.resize(static_cast<Eigen::Index>(joints.size()), 3);
  for (size_t i = 0; i < joints.size(); ++i) {
    const json& j = joints[i];
    const bool ok = j.is_array() && j.size() == 3 &&
                    std::all_of(j.begin(), j.end(), [](const json& x) { return x.is_number(); });
    if (!ok) fail(what, "joint " + std::to_string(i) + " must be [x, y, z] (3 numbers), got " + excerpt(j));
    for (int k = 0; k < 3; ++k) skeleton.joints(static_cast<Eigen::Index>(i), k) = j[k].get<double>();
  }
  for (size_t b = 0; b < bones.size(); ++b) {
    const json& e = bones[b];
    const bool ok = e.is_array() && e.size() == 2 && e[0].is_number_integer() && e[1].is_number_integer();
    if (!ok) {
      std::string hint;  // for the first float of a pair of numbers
      if (e.is_array())
        for (const json& x : e)
          if (hint.empty()) hint = detail::whole_float_hint(x);
      fail(what, "bone " + std::to_string(b) + " must be [i, j] (2 integer joint indices), got " + excerpt(e) + hint);
    }
    Edge bone{};
    for (int k = 0; k < 2; ++k) {
      const auto index = as_index(e[k]);
      if (!index) fail(what, out_of_range(b, e[k].dump(), skeleton.joints.rows()));
      bone[k] = *index;
    }
    skeleton.bones.push_back(bone);
  }
  validate_skeleton(skeleton, what);
  return skeleton;
}

Skeleton read_skeleton(const std::filesystem::path& path) {
  return parse_skeleton(detail::read_text_file(path), path.string());
}

void validate_skeleton(const Skeleton& skeleton, const std::string& what) {
  const Eigen::MatrixX3d& J = skeleton.joints;
  for (Eigen::Index i = 0; i < J.rows(); ++i)
    if (!detail::deformable_position(J.row(i))) {
      // (beyond ±1e100 the lengths overflow: joints at ±1e300 read as a bone of zero length)
      std::ostringstream s;
      s << "joint " << i << " has a non-finite coordinate or one beyond ±1e100 (" << J(i, 0) << ", " << J(i, 1) << ", "
        << J(i, 2) << ")";
      fail(what, s.str());
    }
  if (skeleton.bones.empty()) fail(what, "no bones (a skeleton needs at least one bone)");
  // Zero length is relative to the skeleton's extent, so the check is scale-free.
  const double extent = JointBox(skeleton).diagonal();
  // Indices from 1 to #J, none 0: a file numbered from 1, the index #J is the first out of range.
  int lowest = INT_MAX, highest = INT_MIN;
  for (const Edge& bone : skeleton.bones)
    lowest = std::min({lowest, bone[0], bone[1]}), highest = std::max({highest, bone[0], bone[1]});
  const std::string one_based = lowest == 1 && highest == J.rows()
                                    ? "; joint indices count from 0, and these run from 1 to " +
                                          std::to_string(highest) + ": are they numbered from 1?"
                                    : "";
  std::map<Edge, size_t> seen;
  for (size_t b = 0; b < skeleton.bones.size(); ++b) {
    const Edge& bone = skeleton.bones[b];
    for (int k = 0; k < 2; ++k)
      if (bone[k] < 0 || bone[k] >= J.rows())
        fail(what, out_of_range(b, std::to_string(bone[k]), J.rows()) + one_based);
    if (bone[0] == bone[1])
      fail(what, bone_name(b, bone) + " joins joint " + std::to_string(bone[0]) + " to itself");
    if ((J.row(bone[0]) - J.row(bone[1])).norm() <= 1e-12 * extent)
      fail(what, bone_name(b, bone) + " has zero length (joints " + std::to_string(bone[0]) + " and " +
                     std::to_string(bone[1]) + " coincide)");
    const auto [it, inserted] = seen.emplace(Edge{std::min(bone[0], bone[1]), std::max(bone[0], bone[1])}, b);
    if (!inserted) fail(what, bone_name(b, bone) + " duplicates bone " + std::to_string(it->second));
  }
  // Two bones leaving a joint in the same direction overlap: their cross sections coincide.
  for (const auto& [joint, at] : bones_at_joints(skeleton))
    for (size_t i = 0; i < at.size(); ++i)
      for (size_t k = 0; k < i; ++k)
        if (at[i].direction.cross(at[k].direction).norm() < 1e-9 && at[i].direction.dot(at[k].direction) > 0)
          fail(what, bone_name(at[i].bone, skeleton.bones[at[i].bone]) + " overlaps bone " +
                         std::to_string(at[k].bone) + " (both leave joint " + std::to_string(joint) +
                         " in the same direction)");
}

// --- correlation ------------------------------------------------------------------

namespace {

// The edge lengths (their mean is the default spacing) and whether the surface is closed (every
// edge shared by exactly two triangles, so that inside and outside make sense), from
// one sort of the half-edges.
struct EdgeStats {
  detail::EdgeLengths lengths;
  bool closed = false;
};
EdgeStats edge_stats(const Mesh& mesh) {
  const Eigen::MatrixX3i& F = mesh.F;
  std::vector<Edge> halves;
  halves.reserve(static_cast<size_t>(F.rows()) * 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      halves.push_back({std::min(F(f, k), F(f, (k + 1) % 3)), std::max(F(f, k), F(f, (k + 1) % 3))});
  std::sort(halves.begin(), halves.end());
  EdgeStats stats;
  stats.closed = true;
  detail::EdgeLengthSummary lengths;
  lengths.reserve(halves.size() / 2);
  for (size_t i = 0, j = 0; i < halves.size(); i = j) {
    while (j < halves.size() && halves[j] == halves[i]) ++j;
    stats.closed = stats.closed && j - i == 2;
    lengths.add(halves[i], (mesh.V.row(halves[i][0]) - mesh.V.row(halves[i][1])).norm());
  }
  stats.lengths = lengths.summary();
  if (stats.lengths.count == 0) throw InvalidInput("skeleton correlation: the mesh has no edges");
  return stats;
}

// The mesh of the parts flagged in `keep` (one per part), on all of mesh's vertices,
// their faces in the parts' order.
Mesh parts_mesh(const Mesh& mesh, const detail::NestedParts& parts, const std::vector<char>& keep) {
  Mesh out;
  out.V = mesh.V;
  Eigen::Index rows = 0;
  for (size_t c = 0; c < parts.faces.size(); ++c)
    if (keep[c]) rows += parts.faces[c].rows();
  out.F.resize(rows, 3);
  rows = 0;
  for (size_t c = 0; c < parts.faces.size(); ++c)
    if (keep[c]) out.F.middleRows(rows, parts.faces[c].rows()) = parts.faces[c], rows += parts.faces[c].rows();
  return out;
}

// The surface as the rays see it.
class Surface {
 public:
  // `parts` (with the whole mesh's caster): a mesh of several parts, whose inside is the
  // solid they bound together (detail::inside_solid); `mesh` is then the faces the rays
  // see, without the inner parts, and `face_orientation` their parts' orientations
  // (NestedParts::orientation), one per face of `mesh`.
  Surface(const Mesh& mesh, bool closed, const detail::NestedParts* parts = nullptr, std::vector<signed char> face_orientation = {})
      : mesh_(mesh), caster_(mesh), closed_(closed), parts_(parts && parts->caster ? parts : nullptr),
        face_orientation_(std::move(face_orientation)) {
    // Inside/outside tests need the outward side; accept inward-oriented meshes too.
    orientation_ = closed_ && signed_volume(mesh.V, mesh.F) < 0 ? -1.0 : 1.0;
  }

  const detail::RayCaster& caster() const { return caster_; }
  bool closed() const { return closed_; }

  /// A ray from inside a closed surface first leaves it; entering means it started outside.
  bool enters(int face, const Eigen::Vector3d& direction) const {
    if (!closed_) return false;
    const Eigen::Vector3d a = mesh_.V.row(mesh_.F(face, 0)), b = mesh_.V.row(mesh_.F(face, 1)),
                          c = mesh_.V.row(mesh_.F(face, 2));
    const double outward = face_orientation_.empty() ? orientation_ : face_orientation_[static_cast<size_t>(face)];
    return outward * direction.dot((b - a).cross(c - a)) < 0;
  }

  int nearest_corner(int face, const Eigen::Vector3d& point) const {
    int best = mesh_.F(face, 0);
    for (int k = 1; k < 3; ++k) {
      const int v = mesh_.F(face, k);
      if ((mesh_.V.row(v).transpose() - point).squaredNorm() <
          (mesh_.V.row(best).transpose() - point).squaredNorm())
        best = v;
    }
    return best;
  }

  bool contains(const Eigen::Vector3d& p) const { return parts_ ? detail::inside_solid(*parts_, p) : caster_.contains(p); }
  bool touches(const Eigen::Vector3d& p) const { return caster_.touches(p); }

  const Mesh& mesh() const { return mesh_; }

 private:
  const Mesh& mesh_;
  detail::RayCaster caster_;
  bool closed_ = false;
  const detail::NestedParts* parts_ = nullptr;
  std::vector<signed char> face_orientation_;  // per face, where the parts differ (else orientation_)
  double orientation_ = 1.0;
};

// Where bone i meets bone o at a shared joint J, leaving it along unit e_i and e_o at
// angle γ. Coordinates of a point relative to J: s along e_i, b towards o (in the
// plane of the two bones, perpendicular to e_i).
struct JointBoundary {
  Eigen::Vector3d joint, along, toward;
  double cos_gamma = 0, sin_gamma = 0;
  size_t other = 0;
  // The corner (s, b) through which the separating plane passes (see set_corner).
  double corner_s = 0, corner_b = 1;
};

struct Bone {
  Eigen::Vector3d a, b;     // end joints
  Eigen::Vector3d d, u, w;  // unit direction and the cross-section frame (w = d x u)
  double length = 0;
  double radius = 0;        // typical cross-section radius, measured by the rays
  std::vector<JointBoundary> boundaries;
};

std::vector<Bone> bone_geometry(const Skeleton& skeleton) {
  std::vector<Bone> bones;
  for (const Edge& e : skeleton.bones) {
    Bone bone;
    bone.a = skeleton.joints.row(e[0]);
    bone.b = skeleton.joints.row(e[1]);
    bone.length = (bone.b - bone.a).norm();
    bone.d = (bone.b - bone.a) / bone.length;
    // The coordinate axis least aligned with the bone gives a well-conditioned,
    // reproducible u (no dependence on the mesh or on the other bones).
    Eigen::Index axis = 0;
    bone.d.cwiseAbs().minCoeff(&axis);
    const Eigen::Vector3d e_axis = Eigen::Vector3d::Unit(axis);
    bone.u = (e_axis - e_axis.dot(bone.d) * bone.d).normalized();
    bone.w = bone.d.cross(bone.u);
    bones.push_back(bone);
  }
  for (const auto& [joint, at] : bones_at_joints(skeleton))
    for (const Leaving& i : at)
      for (const Leaving& o : at) {
        const double cos_gamma = i.direction.dot(o.direction);
        const Eigen::Vector3d across = o.direction - cos_gamma * i.direction;
        // A straight continuation needs no boundary: its cross sections are parallel.
        if (i.bone == o.bone || across.norm() < 1e-9) continue;
        bones[i.bone].boundaries.push_back(
            {skeleton.joints.row(joint).transpose(), i.direction, across.normalized(), cos_gamma, across.norm(), o.bone});
      }
  return bones;
}

// Model both bones as tubes, of radii r_i and r_o, from J. Their walls facing each
// other meet in a crease at s_C = (r_o + r_i cos γ) / sin γ along e_i (b = r_i), or at
// t_C = (r_i + r_o cos γ) / sin γ along e_o. The plane through J and that crease keeps
// each bone's cross sections clear of the other's. When the crease would lie behind J
// on bone o (t_C < 0), the plane passes through the rim of o's first cross section,
// (s, b) = (r_o sin γ, -r_o cos γ); behind J on bone i (s_C < 0), it is i's own
// cross section at J, which no point of i reaches. For r_i = r_o it is the bisector
// plane: points within r cot(γ/2) of J are dropped.
void set_corner(JointBoundary& jb, double r_i, double r_o) {
  const double s_crease = (r_o + r_i * jb.cos_gamma) / jb.sin_gamma;
  const double t_crease = (r_i + r_o * jb.cos_gamma) / jb.sin_gamma;
  if (s_crease < 0) {
    jb.corner_s = 0, jb.corner_b = r_i;
  } else if (t_crease < 0) {
    jb.corner_s = r_o * jb.sin_gamma, jb.corner_b = -r_o * jb.cos_gamma;
  } else {
    jb.corner_s = s_crease, jb.corner_b = r_i;
  }
}

// True when a ray hit of bone i lies beyond one of its separating planes.
bool reaches_into_other_bone(const Bone& bone, const Eigen::Vector3d& hit) {
  return std::any_of(bone.boundaries.begin(), bone.boundaries.end(), [&](const JointBoundary& jb) {
    const Eigen::Vector3d r = hit - jb.joint;
    const double s = r.dot(jb.along), b = r.dot(jb.toward);
    return b > 0 && s * jb.corner_b < b * jb.corner_s;  // (s, b) turned past the corner
  });
}

void check_options(const SkeletonOptions& o) {
  const std::string what = "skeleton options";
  if (!std::isfinite(o.spacing) || o.spacing < 0)
    fail(what, "spacing must be a finite number >= 0 (0: the mean surface edge length), got " + detail::number_text(o.spacing));
  if (!(o.spacing_factor > 0) || !std::isfinite(o.spacing_factor))
    fail(what, "spacing_factor must be a finite number > 0 (a multiple of the mean surface edge length), got " +
                   detail::number_text(o.spacing_factor));
  if (o.rays < 3 || o.rays > 4096) fail(what, "rays must be in [3, 4096], got " + std::to_string(o.rays));
  if (!std::isfinite(o.min_weight) || !std::isfinite(o.max_weight) || o.min_weight > o.max_weight)
    fail(what, "need finite min_weight <= max_weight");
  if (o.max_weight > 1e6)  // the deformer's bound on weights (kMaxWeightFactor, deformer.h)
    fail(what, "max_weight must be at most 1e6, got " + detail::number_text(o.max_weight));
  if (!(o.max_clamped_fraction >= 0 && o.max_clamped_fraction <= 1))
    fail(what, "max_clamped_fraction must be in [0, 1]");
}

enum class Verdict { kept, outside, near_joint, few_vertices, not_star_shaped, over_clamped };

struct Candidate {
  int bone = 0;
  Eigen::Vector3d position;
};

struct Fan {
  Verdict verdict = Verdict::kept;
  std::vector<int> vertices;       // in angular order
  std::vector<double> raw_weights;
};

// The rays' budget keeps the correlation's memory (~100 bytes a ray) near 400 MB
// whatever --rays is: the 1e7 points once allowed needed 12 GB, and a tiny spacing ended
// in bad_alloc.
std::vector<Candidate> sample_points(const std::vector<Bone>& bones, double spacing, int rays, const std::string& source) {
  constexpr long long kMaxRays = 1 << 22;
  const double max_points = static_cast<double>(kMaxRays / rays);
  double total = 0;
  for (const Bone& b : bones) total += std::max(1.0, std::round(b.length / spacing));
  if (total > max_points) {
    std::ostringstream s;  // (std::to_string would print a spacing of 1e-6 as 0.000001 and 1e300 points in full)
    s << "spacing " << spacing << " gives " << total << " skeleton points, more than the limit of " << max_points
      << " (" << kMaxRays << " rays in all, at " << rays << " rays a point); give a larger spacing";
    // (A joint at 1e99 gave this message alone, without the bone that made the count.)
    size_t longest = 0;
    for (size_t i = 1; i < bones.size(); ++i)
      if (bones[i].length > bones[longest].length) longest = i;
    s << " (the longest bone, bone " << longest << ", is " << bones[longest].length << " long: are its joints where they should be?)";
    fail((source == Skeleton{}.source ? "" : source + ": ") + "skeleton options", s.str());  // the file whose bone it names
  }
  std::vector<Candidate> points;
  for (size_t i = 0; i < bones.size(); ++i) {
    const int n = static_cast<int>(std::max(1.0, std::round(bones[i].length / spacing)));
    for (int k = 0; k < n; ++k) {
      const double t = (k + 0.5) / n;  // mid-intervals: never on a joint
      points.push_back({static_cast<int>(i), (1 - t) * bones[i].a + t * bones[i].b});
    }
  }
  return points;
}

bool clamped(double w, const SkeletonOptions& o) { return w < o.min_weight || w > o.max_weight; }

// The first hits of the rays of one point, or `outside`.
struct Rays {
  bool outside = false;
  std::vector<detail::RayHit> hits;  // in ray (angular) order
};

Rays cast_rays(const Surface& surface, const Bone& bone, const Eigen::Vector3d& p, int count) {
  Rays rays;
  rays.hits.resize(static_cast<size_t>(count));
  for (int k = 0; k < count; ++k) {
    const double theta = 2 * std::numbers::pi * k / count;
    const Eigen::Vector3d dir = std::cos(theta) * bone.u + std::sin(theta) * bone.w;
    rays.hits[k] = surface.caster().first_hit(p, dir);
    if (!rays.hits[k].hit || surface.enters(rays.hits[k].face, dir)) return {true, {}};
  }
  return rays;
}

double median(std::vector<double> x) {
  std::nth_element(x.begin(), x.begin() + static_cast<std::ptrdiff_t>(x.size() / 2), x.end());
  return x[x.size() / 2];
}

// Each bone's radius: the median over its inside points of their median ray length
// (medians, so that the long rays near branches do not count). A bone without an
// inside point borrows the mean radius of the others (it keeps no point anyway).
void measure_radii(std::vector<Bone>& bones, const std::vector<Candidate>& candidates, const std::vector<Rays>& rays) {
  std::vector<std::vector<double>> per_bone(bones.size());
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (rays[i].outside) continue;
    std::vector<double> lengths;
    for (const detail::RayHit& h : rays[i].hits) lengths.push_back(h.distance);
    per_bone[candidates[i].bone].push_back(median(lengths));
  }
  double sum = 0;
  int measured = 0;
  for (size_t b = 0; b < bones.size(); ++b)
    if (!per_bone[b].empty()) bones[b].radius = median(per_bone[b]), sum += bones[b].radius, ++measured;
  for (size_t b = 0; b < bones.size(); ++b)
    if (per_bone[b].empty()) bones[b].radius = measured ? sum / measured : 1.0;
  for (Bone& bone : bones)
    for (JointBoundary& jb : bone.boundaries) set_corner(jb, bone.radius, bones[jb.other].radius);
}

Fan make_fan(const Surface& surface, const Bone& bone, const Eigen::Vector3d& p, const Rays& rays,
             const SkeletonOptions& options) {
  if (rays.outside) return {Verdict::outside, {}, {}};
  std::vector<int> ray_vertices;
  for (const detail::RayHit& h : rays.hits) {
    if (reaches_into_other_bone(bone, h.point)) return {Verdict::near_joint, {}, {}};
    ray_vertices.push_back(surface.nearest_corner(h.face, h.point));
  }
  Fan fan;
  const std::vector<int> distinct = detail::distinct_fan(ray_vertices);
  std::vector<Eigen::Vector3d> positions;
  for (int v : distinct) positions.push_back(surface.mesh().V.row(v).transpose());
  const std::vector<int> kept = detail::unstacked_fan(p, bone.d, positions);
  if (kept.size() < 3) return {Verdict::few_vertices, {}, {}};
  for (size_t k = 0; k < kept.size(); ++k) {
    fan.vertices.push_back(distinct[kept[k]]);
    positions[k] = positions[kept[k]];
  }
  positions.resize(kept.size());
  if (!detail::fan_is_star_shaped(p, bone.d, positions)) return {Verdict::not_star_shaped, {}, {}};

  fan.raw_weights = detail::fan_cotangent_weights(p, positions);
  const auto n_clamped = std::count_if(fan.raw_weights.begin(), fan.raw_weights.end(),
                                       [&](double w) { return clamped(w, options); });
  if (static_cast<double>(n_clamped) > options.max_clamped_fraction * static_cast<double>(positions.size()))
    return {Verdict::over_clamped, {}, {}};
  return fan;
}

const char* reason(Verdict v) {
  switch (v) {
    case Verdict::outside: return "outside the surface (a ray missed, or entered the surface from outside)";
    case Verdict::near_joint: return "near a shared joint (the cross section reaches into another bone's)";
    case Verdict::few_vertices: return "fewer than 3 distinct fan vertices";
    case Verdict::not_star_shaped: return "irregular fan (not star-shaped around the bone)";
    case Verdict::over_clamped: return "irregular fan (too many cotangent weights out of the clamp range)";
    case Verdict::kept: break;
  }
  return "kept";
}

int& drop_counter(SkeletonDrops& d, Verdict v) {
  switch (v) {
    case Verdict::outside: return d.outside;
    case Verdict::near_joint: return d.near_joint;
    case Verdict::few_vertices: return d.few_vertices;
    case Verdict::not_star_shaped: return d.not_star_shaped;
    case Verdict::over_clamped:
    case Verdict::kept:  // never counted
      break;
  }
  return d.over_clamped;
}

// Items joined by `separator`, the first 10 only.
std::string list(const std::vector<std::string>& items, const std::string& separator = ", ") {
  std::string s;
  for (size_t i = 0; i < items.size() && i < 10; ++i) s += (i ? separator : "") + items[i];
  if (items.size() > 10) s += ", ... (" + std::to_string(items.size()) + " in all)";
  return s;
}

void append_point(SkeletonEdges& out, const Candidate& c, const Fan& fan, const SkeletonOptions& options) {
  const auto s = static_cast<Eigen::Index>(out.point_bone.size());  // out.points is sized already
  out.points.row(s) = c.position.transpose();
  out.point_bone.push_back(c.bone);
  out.point_joint.push_back(-1);
  for (size_t k = 0; k < fan.vertices.size(); ++k) {
    const double raw = fan.raw_weights[k];
    out.clamped_weights += clamped(raw, options);
    out.edges.push_back({static_cast<int>(s), fan.vertices[k], std::clamp(raw, options.min_weight, options.max_weight), raw});
  }
  out.edge_begin.push_back(static_cast<int>(out.edges.size()));
}

// Axis edges (see SkeletonEdges::axis_edges) from the kept points, which come bone by
// bone in order along each bone (from joint bones[b][0] to bones[b][1]), then the joint
// points (point_joint >= 0). Where a cluster of joints (joined by bones without kept
// points) has joint points, each bone end there is joined to the joint point of its own
// joint, or else to the nearest one of the cluster, and the cluster's joint points to
// each other; elsewhere every two bone ends of a cluster are joined.
std::vector<Edge> axis_edges(const Skeleton& skeleton, const Eigen::MatrixX3d& points, const std::vector<int>& point_bone,
                             const std::vector<int>& point_joint) {
  const size_t B = skeleton.bones.size();
  std::vector<int> first(B, -1), last(B, -1);
  std::vector<Edge> out;
  std::map<int, int> joint_point;  // joint -> its joint point
  for (int s = 0; s < static_cast<int>(point_bone.size()); ++s) {
    if (point_joint[s] >= 0) {
      joint_point[point_joint[s]] = s;
      continue;
    }
    const int b = point_bone[s];
    if (first[b] < 0) first[b] = s;
    else out.push_back({last[b], s});
    last[b] = s;
  }
  // Joints joined by bones without kept points are one joint here.
  std::vector<Edge> empty_bones;
  for (size_t b = 0; b < B; ++b)
    if (first[b] < 0) empty_bones.push_back(skeleton.bones[b]);
  const std::vector<int> cluster =
      connected_components(static_cast<int>(skeleton.joints.rows()), empty_bones).of_vertex;
  struct End {
    int point, joint;
  };
  std::map<int, std::vector<End>> ends;  // joint cluster -> the bone end points at it
  std::map<int, std::vector<int>> joint_points;  // joint cluster -> its joint points
  for (size_t b = 0; b < B; ++b) {
    if (first[b] < 0) continue;
    ends[cluster[skeleton.bones[b][0]]].push_back({first[b], skeleton.bones[b][0]});
    ends[cluster[skeleton.bones[b][1]]].push_back({last[b], skeleton.bones[b][1]});
  }
  for (const auto& [joint, s] : joint_point) joint_points[cluster[joint]].push_back(s);
  const auto add = [&](int a, int c) {
    if (a != c) out.push_back({std::min(a, c), std::max(a, c)});
  };
  for (const auto& [c, at] : ends) {
    const auto it = joint_points.find(c);
    if (it == joint_points.end()) {
      for (size_t a = 0; a < at.size(); ++a)
        for (size_t k = a + 1; k < at.size(); ++k) add(at[a].point, at[k].point);
      continue;
    }
    for (const End& e : at) {
      const auto own = joint_point.find(e.joint);
      int to = own != joint_point.end() ? own->second : -1;
      if (to < 0)
        for (int s : it->second)
          if (to < 0 || (points.row(s) - points.row(e.point)).squaredNorm() <
                            (points.row(to) - points.row(e.point)).squaredNorm())
            to = s;
      add(e.point, to);
    }
  }
  for (const auto& [c, at] : joint_points)
    for (size_t a = 0; a < at.size(); ++a)
      for (size_t k = a + 1; k < at.size(); ++k) add(at[a], at[k]);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

// Directions over the sphere, evenly spread: a Fibonacci spiral in the coordinate frame.
std::vector<Eigen::Vector3d> sphere_directions(int count) {
  const double golden = std::numbers::pi * (3 - std::sqrt(5.0));
  std::vector<Eigen::Vector3d> d;
  for (int k = 0; k < count; ++k) {
    const double z = 1 - 2 * (k + 0.5) / count, rho = std::sqrt(std::max(0.0, 1 - z * z));
    d.emplace_back(rho * std::cos(golden * k), rho * std::sin(golden * k), z);
  }
  return d;
}

// A kept point's territory: the slab of its bone's point spacing about its cross section, out
// to 1.25x its longest ray.
struct Territory {
  Eigen::Vector3d point, axis;
  double half_thickness = 0, reach = 0;
  bool holds(const Eigen::Vector3d& x) const {
    const Eigen::Vector3d r = x - point;
    const double s = r.dot(axis);
    return std::abs(s) <= half_thickness && (r - s * axis).squaredNorm() <= reach * reach;
  }
};

struct JointPoint {
  int joint = 0, bone = 0;
  std::vector<int> vertices;
  double weight = 0;
};

// The joint points (correlate_skeleton, "Joint points").
std::vector<JointPoint> joint_points(const Surface& surface, const Skeleton& skeleton, const std::vector<Bone>& bones,
                                     const std::vector<Candidate>& candidates, const std::vector<Rays>& rays,
                                     const std::vector<Fan>& fans, double spacing, const SkeletonOptions& options) {
  std::vector<Territory> territory;
  std::vector<double> longest(candidates.size(), 0);
  std::vector<double> bone_weight(bones.size(), 0);
  std::vector<int> bone_edges(bones.size(), 0);
  double all_weight = 0;
  int all_edges = 0;
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (fans[i].verdict != Verdict::kept) continue;
    for (const detail::RayHit& h : rays[i].hits) longest[i] = std::max(longest[i], h.distance);
    const Bone& bone = bones[candidates[i].bone];
    const double step = bone.length / std::max(1.0, std::round(bone.length / spacing));  // as sample_points
    territory.push_back({candidates[i].position, bone.d, 0.5 * step, 1.25 * longest[i]});
    for (double w : fans[i].raw_weights) {
      const double c = std::clamp(w, options.min_weight, options.max_weight);
      bone_weight[candidates[i].bone] += c, ++bone_edges[candidates[i].bone];
      all_weight += c, ++all_edges;
    }
  }
  std::vector<std::pair<int, std::vector<Leaving>>> shared;
  for (const auto& [joint, at] : bones_at_joints(skeleton))
    if (at.size() >= 2 && (!surface.closed() || surface.contains(skeleton.joints.row(joint).transpose())))
      shared.emplace_back(joint, at);
  std::vector<JointPoint> out;
  for (const auto& [this_joint, at] : shared) {
    const int joint = this_joint;  // a lambda below captures it: clang before 16 cannot capture a binding
    const Eigen::Vector3d J = skeleton.joints.row(joint).transpose();
    double radius = 0, reach = 0, weight = 0;
    int edges = 0;
    for (const Leaving& l : at) {
      const Bone& bone = bones[l.bone];
      radius += bone.radius / static_cast<double>(at.size());
      double along = bone.length, rim = 1.5 * bone.radius;  // no kept point: the whole bone
      for (size_t i = 0; i < candidates.size(); ++i) {
        if (fans[i].verdict != Verdict::kept || static_cast<size_t>(candidates[i].bone) != l.bone) continue;
        const double d = (candidates[i].position - J).norm();
        if (d < along) along = d, rim = longest[i];
      }
      reach = std::max(reach, 1.1 * std::hypot(along, rim));
      weight += bone_weight[l.bone], edges += bone_edges[l.bone];
    }
    if (edges == 0) weight = all_weight, edges = all_edges;
    if (edges == 0) continue;
    const int count = static_cast<int>(std::clamp(std::ceil(2 * options.rays * radius / spacing),
                                                  static_cast<double>(options.rays), 4096.0));
    std::vector<int> hit_vertices;
    for (const Eigen::Vector3d& dir : sphere_directions(count)) {
      const detail::RayHit h = surface.caster().first_hit(J, dir);
      if (!h.hit || surface.enters(h.face, dir) || h.distance > reach) continue;
      if (std::any_of(territory.begin(), territory.end(), [&](const Territory& t) { return t.holds(h.point); })) continue;
      const double own = (h.point - J).squaredNorm();
      if (std::any_of(shared.begin(), shared.end(), [&](const auto& other) {
            return other.first != joint && (h.point - skeleton.joints.row(other.first).transpose()).squaredNorm() < own;
          }))
        continue;
      hit_vertices.push_back(surface.nearest_corner(h.face, h.point));
    }
    JointPoint p;
    p.joint = joint;
    p.vertices = detail::distinct_fan(hit_vertices);
    if (p.vertices.size() < 3) continue;
    p.weight = weight / edges;
    p.bone = static_cast<int>(at.front().bone);
    for (const Leaving& l : at)
      if (bones[l.bone].radius > bones[static_cast<size_t>(p.bone)].radius) p.bone = static_cast<int>(l.bone);
    out.push_back(std::move(p));
  }
  return out;
}

// Joints at the same place (within the zero-length tolerance of validate_skeleton) are
// one joint: a hand-written skeleton that repeats a branch joint's coordinates for each of
// its chains means them as one, and apart they would leave the chains unjoined (no
// separating plane between their cross sections, no axis edge across). Each bone end is
// moved to the lowest-numbered joint at its place; the bones keep their order and
// numbers. `joined` says which, for the warning ("joint 4 = joint 1").
Skeleton join_coincident_joints(const Skeleton& skeleton, std::vector<std::string>& joined) {
  const Eigen::MatrixX3d& J = skeleton.joints;
  const double tolerance = 1e-12 * JointBox(skeleton).diagonal();
  const std::vector<int> order = used_joints(skeleton);
  std::vector<int> to(static_cast<size_t>(J.rows()));  // union-find, each set rooted at its lowest joint
  for (int j = 0; j < static_cast<int>(J.rows()); ++j) to[j] = j;
  const auto root = [&](int j) {
    while (to[j] != j) j = to[j] = to[to[j]];
    return j;
  };
  for_each_near_joint_pair(skeleton, tolerance, [&](int a, int b, double) {
    const int ra = root(a), rb = root(b);
    to[std::max(ra, rb)] = std::min(ra, rb);
  });
  for (int j : order) to[j] = root(j);
  Skeleton out = skeleton;
  for (Edge& e : out.bones) e = {to[e[0]], to[e[1]]};
  for (int j : order)  // (ascending)
    if (to[j] != j) joined.push_back("joint " + std::to_string(j) + " = joint " + std::to_string(to[j]));
  return out;
}

// The closest points of segments [a0, a1] and [b0, b1], as parameters (s, t) in [0, 1].
std::pair<double, double> closest_parameters(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1,
                                             const Eigen::Vector3d& b0, const Eigen::Vector3d& b1) {
  const Eigen::Vector3d u = a1 - a0, v = b1 - b0, w = a0 - b0;
  const double uu = u.dot(u), uv = u.dot(v), vv = v.dot(v), uw = u.dot(w), vw = v.dot(w);
  const double det = uu * vv - uv * uv;  // >= 0; 0 for parallel segments
  double s = det > 1e-12 * uu * vv ? std::clamp((uv * vw - vv * uw) / det, 0.0, 1.0) : 0.0;
  double t = (uv * s + vw) / vv;  // the nearest to s's point; if off b, b's end and the nearest to it
  if (t < 0) t = 0, s = std::clamp(-uw / uu, 0.0, 1.0);
  else if (t > 1) t = 1, s = std::clamp((uv - uw) / uu, 0.0, 1.0);
  return {s, t};
}

// Pairs of bones without a joint in common that cross or touch: their closest points
// lie inside at least one of them (not at both ends) and nearer than the thinner one's
// radius, so that their cross sections overlap and pull the same surface two ways. Bones
// end to end (a gap between two pieces) have their closest points at their ends and do
// not count.
std::vector<std::string> crossing_bones(const Skeleton& skeleton, const std::vector<Bone>& bones) {
  // A sweep along the skeleton's longest extent e (every pair was tried before: 12.5 s
  // for a chain of 50,000 bones). Closest points x, y inside both bones make x − y
  // perpendicular to both, so |(x − y)·e| ≤ |x − y| |e ∓ d| for either bone's direction d:
  // crossing bones have spans along e that overlap once each is widened by its radius
  // times |e ∓ d| (0 for a bone along e, the radius across it).
  const JointBox box(skeleton);  // (the bones' ends)
  const int axis = box.longest_axis();
  const double slack = 1e-9 * box.diagonal();  // round-off of the perpendicularity
  struct Span {
    double begin, end;
    size_t bone;
  };
  std::vector<Span> spans;
  spans.reserve(bones.size());
  for (size_t i = 0; i < bones.size(); ++i) {
    const Bone& b = bones[i];
    const double along = b.length > 0 ? std::abs(b.b[axis] - b.a[axis]) / b.length : 0;  // |d·e|
    const double widen = b.radius * std::sqrt(std::max(0.0, 2 - 2 * along)) + slack;
    spans.push_back({std::min(b.a[axis], b.b[axis]) - widen, std::max(b.a[axis], b.b[axis]) + widen, i});
  }
  std::sort(spans.begin(), spans.end(), [](const Span& x, const Span& y) { return x.begin < y.begin || (x.begin == y.begin && x.bone < y.bone); });
  // Bones joined through one short bone (a neck of 0.1, a junction split into two joints)
  // are a junction, whose cross sections the joint rule already drops: not a crossing.
  std::map<std::pair<int, int>, double> link;  // joints -> the shortest bone between them
  for (size_t i = 0; i < bones.size(); ++i) {
    const auto key = std::minmax(skeleton.bones[i][0], skeleton.bones[i][1]);
    const auto [at, added] = link.emplace(key, bones[i].length);
    if (!added) at->second = std::min(at->second, bones[i].length);
  }
  const auto joined_by_short_bone = [&](const Edge& p, const Edge& q, double reach) {
    for (int a : p)
      for (int b : q)
        if (const auto l = link.find(std::minmax(a, b)); l != link.end() && l->second < reach) return true;
    return false;
  };
  std::vector<std::pair<std::pair<size_t, size_t>, std::string>> found;  // by bone pair, for the order of the messages
  std::vector<Span> open;  // the spans begun so far that may reach the next one
  for (const Span& next : spans) {
    open.erase(std::remove_if(open.begin(), open.end(), [&](const Span& o) { return o.end < next.begin; }), open.end());
    for (const Span& earlier : open) {
      const size_t i = std::min(earlier.bone, next.bone), k = std::max(earlier.bone, next.bone);
      const Edge &p = skeleton.bones[i], &q = skeleton.bones[k];
      if (p[0] == q[0] || p[0] == q[1] || p[1] == q[0] || p[1] == q[1]) continue;
      const Bone &a = bones[i], &b = bones[k];
      if (joined_by_short_bone(p, q, 2 * std::min(a.radius, b.radius))) continue;
      const auto [s, t] = closest_parameters(a.a, a.b, b.a, b.b);
      // End to end (both closest points at ends) is a gap between two pieces. One end
      // inside the other bone is a branch started mid-bone without a joint (a T, or a
      // bone lying along another): it was let through, and the T folded 10 edges of
      // the capsule bend without a word.
      constexpr double kEnd = 1e-6;
      const auto at_end = [&](double u) { return u <= kEnd || u >= 1 - kEnd; };
      if (at_end(s) && at_end(t)) continue;
      const Eigen::Vector3d x = (1 - s) * a.a + s * a.b, y = (1 - t) * b.a + t * b.b;
      if ((x - y).norm() >= std::min(a.radius, b.radius)) continue;
      std::ostringstream name;
      name << "bones " << i << " and " << k << " (" << (x - y).norm() << " apart at (" << x.x() << ", " << x.y()
           << ", " << x.z() << "))";
      found.push_back({{i, k}, name.str()});
    }
    open.push_back(next);
  }
  std::sort(found.begin(), found.end());
  std::vector<std::string> pairs;
  for (auto& [bone_pair, name] : found) pairs.push_back(std::move(name));
  return pairs;
}

// The diagonal of the box of the 2nd to 98th percentiles of the positions on each axis:
// the mesh's size for the warning of a small skeleton, which a stray vertex far off (a
// spike 1,700 away from a capsule of 10) would otherwise set.
double typical_extent(const Eigen::MatrixX3d& V) {
  if (V.rows() == 0) return 0;
  Eigen::Vector3d box;
  std::vector<double> x(static_cast<size_t>(V.rows()));
  for (int axis = 0; axis < 3; ++axis) {
    for (Eigen::Index v = 0; v < V.rows(); ++v) x[static_cast<size_t>(v)] = V(v, axis);
    const auto at = [&](double fraction) {
      const auto k = static_cast<std::ptrdiff_t>(fraction * static_cast<double>(x.size() - 1));
      std::nth_element(x.begin(), x.begin() + k, x.end());
      return x[static_cast<size_t>(k)];
    };
    const double high = at(0.98), low = at(0.02);
    box[axis] = high - low;
  }
  return box.norm();
}

// Pairs of used joints nearer than `reach` that are neither one joint nor the two ends of
// a bone: a hand-written branch joint repeated 1e-4 apart for each chain leaves the
// chains unjoined, as apart as if they were far (joined only when at one place).
std::vector<std::string> near_joints(const Skeleton& skeleton, double reach) {
  if (!(reach > 0)) return {};
  std::set<Edge> bone_ends;
  for (const Edge& e : skeleton.bones) bone_ends.insert({std::min(e[0], e[1]), std::max(e[0], e[1])});
  std::vector<std::pair<Edge, double>> pairs;
  for_each_near_joint_pair(skeleton, reach, [&](int a, int b, double d) {
    if (d > 0 && d < reach && !bone_ends.count({a, b})) pairs.push_back({{a, b}, d});
  });
  std::sort(pairs.begin(), pairs.end());
  std::vector<std::string> names;
  for (const auto& [pair, d] : pairs) {
    std::ostringstream name;
    name << "joints " << pair[0] << " and " << pair[1] << " (" << d << " apart)";
    names.push_back(name.str());
  }
  return names;
}

// Joints of a closed surface's skeleton that lie outside it (ray parity), and those on it,
// within 1e-6 of the mesh's size, where the inside test is a toss-up (a joint on a vertex
// passed as inside), named for messages.
struct JointsNotInside {
  std::vector<std::string> outside, on_surface;
};
JointsNotInside joints_not_inside(const Surface& surface, const Skeleton& skeleton) {
  JointsNotInside names;
  if (!surface.closed()) return names;
  for (int j : used_joints(skeleton)) {
    const Eigen::Vector3d p = skeleton.joints.row(j).transpose();
    const bool on = surface.touches(p);
    if (!on && surface.contains(p)) continue;
    std::ostringstream name;
    name << "joint " << j << " (" << skeleton.joints(j, 0) << ", " << skeleton.joints(j, 1) << ", "
         << skeleton.joints(j, 2) << ")";
    (on ? names.on_surface : names.outside).push_back(name.str());
  }
  return names;
}

}  // namespace

SkeletonEdges correlate_skeleton(const Mesh& mesh, const Skeleton& skeleton, const SkeletonOptions& options) {
  validate_deformable_mesh(mesh, "mesh");
  validate_skeleton(skeleton, skeleton.source);
  check_options(options);
  std::vector<std::string> joined_joints;
  const Skeleton joined = join_coincident_joints(skeleton, joined_joints);
  if (!joined_joints.empty()) {
    try {  // joined, two bones may now be one, or leave their joint together
      validate_skeleton(joined, skeleton.source);
    } catch (const InvalidInput& e) {
      throw InvalidInput(std::string(e.what()) + " (with the joints at the same place taken as one: " +
                         list(joined_joints) + ")");
    }
  }

  SkeletonEdges out;
  out.mesh_fingerprint = mesh_fingerprint(mesh);
  out.mesh_vertex_count = mesh.vertex_count();
  const EdgeStats whole_stats = edge_stats(mesh);
  // A mesh of several parts: the rays see the surface without the parts inside the
  // others' solid (an eye in a head: detail/nested_parts.h), which also leave the
  // spacing's mean edge length; a point is inside when inside the solid the parts bound
  // together (two overlapping parts: parity alone called their overlap outside).
  const detail::NestedParts parts = detail::nested_parts(mesh);
  Mesh outer;
  if (parts.inner_count() > 0) {
    std::vector<char> not_inner(parts.faces.size());
    for (size_t c = 0; c < parts.faces.size(); ++c) not_inner[c] = !parts.inner[c];
    outer = parts_mesh(mesh, parts, not_inner);
    const int inner = parts.inner_count();
    std::ostringstream s;
    s << inner << (inner == 1 ? " part of the mesh lies" : " parts of the mesh lie") << " inside another part ("
      << detail::part_names(parts, parts.inner) << "), as an eye in a head: the skeleton's rays and inside tests see only the surface "
      << "around " << (inner == 1 ? "it" : "them") << ", and no skeleton point is joined to " << (inner == 1 ? "it" : "them")
      << " (without constraints of its own a part follows the nearest constrained part rigidly, and --free-components "
         "error refuses it)";
    out.warnings.push_back(s.str());
  }
  const Mesh& rays_mesh = parts.inner_count() > 0 ? outer : mesh;
  EdgeStats stats = parts.inner_count() > 0 ? edge_stats(outer) : whole_stats;
  out.rays = options.rays;
  // The part of each face of rays_mesh (`outer` holds the parts that are not inner, in order).
  std::vector<int> ray_face_part;
  if (parts.several()) {
    if (parts.inner_count() > 0) {
      for (size_t c = 0; c < parts.faces.size(); ++c)
        if (!parts.inner[c]) ray_face_part.insert(ray_face_part.end(), static_cast<size_t>(parts.faces[c].rows()), static_cast<int>(c));
    } else {
      ray_face_part = parts.face_part;
    }
  }
  // Each face faces out as its solid does (a part exported inside-out beside outward ones).
  std::vector<signed char> face_orientation;
  if (parts.inside_out_count() > 0) {
    for (int part : ray_face_part) face_orientation.push_back(parts.orientation[static_cast<size_t>(part)]);
    out.warnings.push_back(detail::inside_out_text(parts) + " (the skeleton's rays take " +
                           (parts.inside_out_count() == 1 ? "it" : "each") + " as the solid meant)");
  }
  const Surface surface(rays_mesh, whole_stats.closed, &parts, std::move(face_orientation));
  std::vector<Bone> bones = bone_geometry(joined);
  // A spacing beyond the longest bone gives every bone one point, as the longest bone's
  // length does; but the fan normalization scales the spokes by the spacing, and --spacing
  // 1e15 gave an energy that rose between iterations (1e17: a factorization that failed).
  double longest = 0;
  for (const Bone& b : bones) longest = std::max(longest, b.length);
  std::string spacing_note;
  const auto spacing_of = [&](const EdgeStats& edges) {
    double spacing = options.spacing > 0 ? options.spacing : options.spacing_factor * edges.lengths.mean;
    spacing_note.clear();
    if (spacing > longest) {
      std::ostringstream s;
      s << "spacing " << spacing << " is longer than the longest bone (" << longest << "): taken as " << longest
        << " (one skeleton point a bone)";
      // Many bones far shorter than the spacing (a curve skeleton's polyline given as it
      // is): one point each is far denser than the spacing, every point its own unknown
      // (the axis knots are per bone). A chain of 10,000 bones in the 1,794-vertex capsule:
      // 10.1% of the volume lost after 30 iterations instead of 3.6% with its one bone, 34 ms an
      // iteration on one thread, 722 MB.
      double total = 0;
      for (const Bone& b : bones) total += b.length;
      constexpr double kDenser = 4;
      if (static_cast<double>(bones.size()) > kDenser * std::max(1.0, total / spacing))
        s << "; its " << bones.size() << " bones, " << total << " long in all, take " << bones.size()
          << " points where the spacing asked for would place about " << std::max(1L, std::lround(total / spacing))
          << ": the more points, the more time per iteration, and each point short of its neighbours is its own "
             "unknown (the axis knots are per bone), which keeps less volume; join chains of short bones into longer ones";
      spacing_note = s.str();
      spacing = longest;
    }
    return spacing;
  };
  out.spacing = spacing_of(stats);
  std::vector<Candidate> candidates;
  std::vector<Rays> rays;
  // Rays cost ~0.1-0.2 µs each; below ~2^15 of them, waking threads costs more than it saves.
  // Points are independent and the caster is thread safe; results land in fixed
  // slots, so the output does not depend on the thread count.
  // TBB, whose parallel_for hands an exception (bad_alloc) to the caller; OpenMP
  // terminated the process on one.
  const int serial_below = (1 << 15) / options.rays;
  constexpr int kPointsPerTask = 16;
  const auto cast_all_rays = [&] {
    candidates = sample_points(bones, out.spacing, options.rays, skeleton.source);
    rays.assign(candidates.size(), Rays{});
    detail::parallel_for_blocks(static_cast<int>(candidates.size()), [&](int lo, int hi) {
      for (int i = lo; i < hi; ++i)
        rays[i] = cast_rays(surface, bones[candidates[i].bone], candidates[i].position, options.rays);
    }, serial_below, kPointsPerTask);
  };
  cast_all_rays();
  // The parts the skeleton's rays reach, on a mesh of several (empty: every part). The
  // default spacing is the mean edge of these, and the skeleton's size is judged against
  // theirs.
  std::vector<char> reached;
  if (parts.several()) {
    reached.assign(parts.faces.size(), 0);
    for (const Rays& r : rays)
      if (!r.outside)
        for (const detail::RayHit& hit : r.hits) reached[static_cast<size_t>(ray_face_part[static_cast<size_t>(hit.face)])] = 1;
    bool some_unreached = false;
    for (size_t c = 0; c < parts.faces.size(); ++c) some_unreached = some_unreached || (!parts.inner[c] && !reached[c]);
    if (!some_unreached || std::count(reached.begin(), reached.end(), 1) == 0) reached.clear();
  }
  // The default spacing is the mean edge of the parts the skeleton's rays reach: a prop
  // beside the body (a sword, buttons, finer than the body) made the body's points 1.5-1.8x
  // denser, and changed its deformation, before (SkeletonCorrelate.APropBesideTheBody...).
  if (!(options.spacing > 0) && !reached.empty()) {
    stats = edge_stats(parts_mesh(mesh, parts, reached));
    if (const double spacing = spacing_of(stats); spacing != out.spacing) out.spacing = spacing, cast_all_rays();
  }
  std::string inflated_note;
  // The mean is the default's unit, and a few far-out vertices (a spike) can make it
  // many times the typical edge: every regular mesh tried has a mean within 1.7x the
  // median. Said, not changed: the mean is the documented default.
  constexpr double kInflatedMean = 3;
  if (const detail::EdgeLengths& l = stats.lengths; !(options.spacing > 0) && l.mean > kInflatedMean * l.median) {
    std::ostringstream s;
    s << "the default spacing (" << options.spacing_factor << " x the mean surface edge length, " << l.mean
      << ") is inflated by a few long edges: the mean is " << l.mean / l.median << " x the median edge length ("
      << l.median << "), and the longest edge, between vertices " << l.longest_edge[0] << " and " << l.longest_edge[1]
      << ", is " << l.longest << " long; give the spacing (--spacing)";
    inflated_note = s.str();
  }
  // Two passes: the joint rule needs every bone's radius, measured by the rays.
  const int count = static_cast<int>(candidates.size());
  measure_radii(bones, candidates, rays);
  std::vector<Fan> fans(candidates.size());
  detail::parallel_for_blocks(count, [&](int lo, int hi) {
    for (int i = lo; i < hi; ++i)
      fans[i] = make_fan(surface, bones[candidates[i].bone], candidates[i].position, rays[i], options);
  }, serial_below, kPointsPerTask);

  // Assemble the kept points; count the others per reason, noting their bones.
  std::vector<int> kept_per_bone(bones.size(), 0);
  std::map<Verdict, std::vector<size_t>> dropped_on;  // reason -> bones, ascending
  out.points.resize(std::count_if(fans.begin(), fans.end(), [](const Fan& f) { return f.verdict == Verdict::kept; }), 3);
  out.edge_begin.push_back(0);
  for (size_t i = 0; i < fans.size(); ++i) {
    const auto b = static_cast<size_t>(candidates[i].bone);
    if (fans[i].verdict == Verdict::kept) {
      append_point(out, candidates[i], fans[i], options);
      ++kept_per_bone[b];
    } else {
      ++drop_counter(out.dropped_by_reason, fans[i].verdict);
      auto& on = dropped_on[fans[i].verdict];
      if (on.empty() || on.back() != b) on.push_back(b);
    }
  }
  out.dropped_points = out.dropped_by_reason.total();
  if (options.joint_points && out.points.rows() > 0) {
    const std::vector<JointPoint> at_joints =
        joint_points(surface, joined, bones, candidates, rays, fans, out.spacing, options);
    out.points.conservativeResize(out.points.rows() + static_cast<Eigen::Index>(at_joints.size()), 3);
    for (const JointPoint& j : at_joints) {
      const auto s = static_cast<Eigen::Index>(out.point_bone.size());
      out.points.row(s) = joined.joints.row(j.joint);
      out.point_bone.push_back(j.bone);
      out.point_joint.push_back(j.joint);
      for (int v : j.vertices) out.edges.push_back({static_cast<int>(s), v, j.weight, j.weight});
      out.edge_begin.push_back(static_cast<int>(out.edges.size()));
    }
    out.joint_point_count = static_cast<int>(at_joints.size());
  }
  out.axis_edges = axis_edges(joined, out.points, out.point_bone, out.point_joint);
  for (const Bone& bone : bones) out.bone_radius.push_back(bone.radius);

  std::vector<std::string> drops, empty_bones;
  for (const auto& [verdict, on] : dropped_on) {
    std::vector<std::string> names;
    for (size_t b : on) names.push_back(std::to_string(b));
    drops.push_back(std::to_string(drop_counter(out.dropped_by_reason, verdict)) + " " + reason(verdict) +
                    ", on bones " + list(names));
  }
  for (size_t b = 0; b < bones.size(); ++b)
    if (kept_per_bone[b] == 0) empty_bones.push_back(bone_name(b, skeleton.bones[b]));
  // A stub (a bone a tiny part of the others, 1e-9 long) makes its joint a branch of
  // three, whose joint rule drops the cross sections around it: 15 points on the
  // capsule, and the volume lost after 30 iterations went from 3.6% to 8.3%, unsaid.
  std::vector<std::string> stubs;
  if (bones.size() > 1) {
    std::vector<double> lengths;
    for (const Bone& b : bones) lengths.push_back(b.length);
    std::nth_element(lengths.begin(), lengths.begin() + static_cast<std::ptrdiff_t>(lengths.size() / 2), lengths.end());
    const double median = lengths[lengths.size() / 2];
    constexpr double kStub = 1e-3;  // of the median bone
    for (size_t b = 0; b < bones.size(); ++b)
      if (bones[b].length < kStub * median)
        stubs.push_back(bone_name(b, skeleton.bones[b]) + " is " + detail::number_text(bones[b].length) + " long");
  }
  const JointsNotInside not_inside = joints_not_inside(surface, joined);
  const std::vector<std::string>&outside = not_inside.outside, &on_surface = not_inside.on_surface;
  const std::vector<std::string> crossing = crossing_bones(joined, bones);

  if (out.points.rows() == 0) {
    // A hollow shell's skeleton (an extracted one, of its outer wall) lies in the cavity,
    // which is outside the solid: said, or the cavity goes unnamed.
    std::string cavities;
    if (std::count(parts.inward.begin(), parts.inward.end(), 1) > 0)
      cavities = "; the mesh is hollow: inside the cavity (" + detail::part_names(parts, parts.inward) +
                 ") is outside the solid, and a skeleton there (as one extracted from a hollow shell) fits no cross section";
    throw InvalidInput(skeleton.source + " (" + list(empty_bones) + ") lies outside the mesh or does not fit it: no " +
                       "skeleton point could be kept of " + std::to_string(candidates.size()) + " (" +
                       list(drops, "; ") + ")" + (outside.empty() ? "" : "; outside the surface: " + list(outside)) + cavities);
  }
  // Most joints outside: the skeleton of another model, or of this one at another scale
  // or place (an extracted skeleton does not follow a scaled copy of its mesh). Said
  // first, before the drops that follow from it.
  const std::size_t joint_count = used_joints(joined).size();
  if (2 * outside.size() > joint_count)
    out.warnings.push_back(skeleton.source + ": " + std::to_string(outside.size()) + " of its " +
                           std::to_string(joint_count) + " joints lie outside the surface: is it this mesh's skeleton, "
                           "in the mesh's coordinates (the same scale and place)?");
  // A skeleton a small part of the mesh's size: another model's (horse_tri's one bone in
  // horse_6k, not one joint outside it), or one in other units. Its few points then hold
  // little of the surface, without another word.
  constexpr double kSmallSkeleton = 0.1;
  // (Of the parts the rays reach: a prop far away is no part of the skeleton's shape.)
  Eigen::MatrixX3d reached_vertices;
  if (!reached.empty()) {
    std::vector<char> in(static_cast<size_t>(mesh.vertex_count()), 0);
    for (size_t c = 0; c < parts.faces.size(); ++c)
      if (reached[c])
        for (Eigen::Index k = 0; k < parts.faces[c].size(); ++k) in[static_cast<size_t>(parts.faces[c].data()[k])] = 1;
    reached_vertices.resize(std::count(in.begin(), in.end(), 1), 3);
    Eigen::Index row = 0;
    for (int v = 0; v < mesh.vertex_count(); ++v)
      if (in[static_cast<size_t>(v)]) reached_vertices.row(row++) = mesh.V.row(v);
  }
  if (const double extent = JointBox(joined).diagonal(), size = typical_extent(reached.empty() ? mesh.V : reached_vertices);
      extent < kSmallSkeleton * size) {
    std::vector<char> joined_vertex(static_cast<size_t>(mesh.vertex_count()), 0);
    for (const SkeletonEdge& e : out.edges) joined_vertex[static_cast<size_t>(e.vertex)] = 1;
    std::ostringstream s;
    s << skeleton.source << ": its joints span " << extent << ", " << std::lround(100 * extent / size) << "% of the "
      << (reached.empty() ? "mesh's size (" : "size of the parts its rays reach (") << size
      << ", the box of the middle 96% on each axis), and its skeleton edges reach "
      << std::count(joined_vertex.begin(), joined_vertex.end(), 1) << " of the " << mesh.vertex_count()
      << " vertices: "
      << (skeleton.source == "extracted skeleton"
              ? "the mean curvature flow collapsed the shape (a cone or a wedge flows to its apex, a finely "
                "tessellated one the most), or the mesh's box is set by parts far from the rest; where it holds too "
                "little, give a skeleton made by hand (-s SKELETON.json)"
              : "is it this mesh's skeleton, in the mesh's units?")
      << " A skeleton holds the parts of the surface that it reaches";
    out.warnings.push_back(s.str());
  }
  constexpr double kNearJoints = 0.1;  // of the point spacing
  if (const std::vector<std::string> near = near_joints(joined, kNearJoints * out.spacing); !near.empty())
    out.warnings.push_back(skeleton.source + ": " + std::to_string(near.size()) + " pair" + (near.size() == 1 ? "" : "s") +
                           " of joints lie closer than a tenth of the point spacing (" + detail::number_text(out.spacing) +
                           ") without a bone between them, and are not one joint, so the bones at them are not joined: "
                           "if each pair is meant as one joint, give it one index (or the same coordinates): " +
                           list(near, "; "));
  if (!joined_joints.empty())
    out.warnings.push_back(skeleton.source + ": " + std::to_string(joined_joints.size()) +
                           (joined_joints.size() == 1 ? " joint is" : " joints are") +
                           " at the same place as another and taken as one with it, so that the bones there are "
                           "joined (" + list(joined_joints) + ")");
  if (!crossing.empty())
    out.warnings.push_back(skeleton.source + ": " + std::to_string(crossing.size()) + " pair" +
                           (crossing.size() == 1 ? "" : "s") + " of bones cross or touch (one's end inside the other) within their radius, without " +
                           "a joint in common, so that their cross sections overlap and pull the surface there " +
                           "two ways (folds are likely): " + list(crossing, "; "));
  for (const std::string& d : drops)
    out.warnings.push_back(skeleton.source + ": of " + std::to_string(candidates.size()) + " skeleton points, dropped " + d);
  for (const std::string& j : outside) out.warnings.push_back(skeleton.source + ": " + j + " lies outside the surface");
  for (const std::string& j : on_surface)
    out.warnings.push_back(skeleton.source + ": " + j + " lies on the surface (within 1e-6 of the mesh's size): the cross "
                                                        "sections of its bones there reach no surface around them");
  if (!inflated_note.empty()) out.warnings.push_back(skeleton.source + ": " + inflated_note);
  if (!spacing_note.empty()) out.warnings.push_back(skeleton.source + ": " + spacing_note);
  for (const std::string& b : empty_bones) out.warnings.push_back(skeleton.source + ": " + b + ": no skeleton point kept");
  if (!stubs.empty())
    out.warnings.push_back(skeleton.source + ": " + list(stubs, "; ") +
                           ", under a thousandth of the median bone: a stub makes its joints branches, where the "
                           "cross sections near them are dropped; remove it unless it is meant");
  // What to do about it (the armadillo's extracted skeleton: 12 such bones, its fingers
  // and ears, and more volume lost than ARAP's on a small pose; docs/methods.md).
  if (!empty_bones.empty())
    out.warnings.push_back(skeleton.source + ": " + std::to_string(empty_bones.size()) + " bone" +
                           (empty_bones.size() == 1 ? " keeps" : "s keep") +
                           " no skeleton point (dropped by the rules above, most often the joint rule: a short bone's "
                           "cross sections reach into its neighbours'), so the surface there is held by the surface "
                           "alone; joint points (--joint-points on) cover the "
                           "junctions, and a skeleton without such short bones (fewer, longer ones: extract-skeleton "
                           "--prune, or one made by hand) fits the shape better");
  return out;
}

}  // namespace skelarap
