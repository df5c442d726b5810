#include "detail/nested_parts.h"

#include <algorithm>
#include <array>
#include <sstream>

namespace skelarap::detail {

namespace {
constexpr size_t kMaxSamples = 256;        // vertices tested per part, for the inner test
constexpr size_t kContainerSamples = 16;   // of them, for the parts around it
constexpr double kInsideShare = 0.95;      // of them inside, for an inner part

// Each edge of F in exactly two of its faces.
bool is_closed(const Eigen::MatrixX3i& F) {
  std::vector<std::array<int, 2>> halves;
  halves.reserve(static_cast<size_t>(F.rows()) * 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) halves.push_back({std::min(F(f, k), F(f, (k + 1) % 3)), std::max(F(f, k), F(f, (k + 1) % 3))});
  std::sort(halves.begin(), halves.end());
  for (size_t i = 0, j = 0; i < halves.size(); i = j) {
    while (j < halves.size() && halves[j] == halves[i]) ++j;
    if (j - i != 2) return false;
  }
  return !halves.empty();
}

// The closed parts other than `skip` around p, sorted: crossed an odd number of times in
// two of the three probe directions (parity: whatever their orientation).
std::vector<int> closed_parts_around(const NestedParts& parts, const Eigen::Vector3d& p, int skip) {
  std::array<std::vector<int>, 3> odd;
  std::vector<int> faces, crossed;
  for (int k = 0; k < 3; ++k) {
    parts.caster->crossed_faces(p, RayCaster::probe_directions()[k], faces);
    crossed.clear();
    for (int f : faces)
      if (const int part = parts.face_part[f]; part != skip && parts.closed[part]) crossed.push_back(part);
    std::sort(crossed.begin(), crossed.end());
    for (size_t i = 0, j = 0; i < crossed.size(); i = j) {
      while (j < crossed.size() && crossed[j] == crossed[i]) ++j;
      if ((j - i) % 2 == 1) odd[k].push_back(crossed[i]);
    }
  }
  std::vector<int> around;
  for (int k = 0; k < 3; ++k)
    for (int part : odd[k]) {
      int votes = 0;
      for (int l = 0; l < 3; ++l) votes += std::binary_search(odd[l].begin(), odd[l].end(), part);
      if (votes >= 2) around.push_back(part);
    }
  std::sort(around.begin(), around.end());
  around.erase(std::unique(around.begin(), around.end()), around.end());
  return around;
}

// p is in the solid when more parts that are not cavities than cavities are around it (a
// ball in a hollow shell's cavity: shell, cavity and ball, 1 − 1 + 1).
bool inside_solid(const NestedParts& parts, const std::vector<int>& around) {
  int depth = 0;
  for (int part : around) depth += parts.inward[part] ? -1 : 1;
  return depth > 0;
}
}  // namespace

int NestedParts::inner_count() const { return static_cast<int>(std::count(inner.begin(), inner.end(), 1)); }
int NestedParts::inside_out_count() const { return static_cast<int>(std::count(inside_out.begin(), inside_out.end(), 1)); }

std::string part_names(const NestedParts& parts, const std::vector<char>& which) {
  constexpr int kNamed = 5;
  std::ostringstream s;
  int named = 0;
  for (size_t c = 0; c < which.size(); ++c)
    if (which[c] && named++ < kNamed)
      s << (named > 1 ? "; " : "") << "the part of vertex " << parts.lowest_vertex[c] << ", " << parts.vertex_count[c] << " vertices";
  if (named > kNamed) s << "; ...";
  return s.str();
}

std::string inside_out_text(const NestedParts& parts) {
  const int count = parts.inside_out_count();
  if (count == 0) return {};
  const bool one = count == 1;
  return std::to_string(count) + (one ? " part of the mesh is" : " parts of the mesh are") + " inside-out (" +
         part_names(parts, parts.inside_out) + "): " + (one ? "its" : "their") +
         " faces wind against the solid's, and " + (one ? "it is" : "they are") +
         " no cavity (no part is around " + (one ? "it" : "them") + ", or " + (one ? "it lies" : "they lie") +
         " in a cavity): a volume summed over the faces counts " + (one ? "it" : "them") + " negative; turn " +
         (one ? "its" : "their") + " faces (skelarap convert --orient)";
}

bool closed_parts_of_both_signs(const Mesh& mesh) {
  // (One part, the common case, costs the components' pass only: the closedness test
  // sorts every edge: 32 ms at 70,802 vertices, which every set-up paid; now 3.6 ms.)
  if (connected_components(mesh.vertex_count(), mesh.F).count < 2) return false;
  bool positive = false, negative = false;
  for (const Eigen::MatrixX3i& F : faces_by_component(mesh)) {
    if (!is_closed(F)) continue;
    const double volume = signed_volume(mesh.V, F);
    positive = positive || volume > 0, negative = negative || volume < 0;
  }
  return positive && negative;
}

std::string inside_out_parts_text(const Mesh& mesh) {
  return closed_parts_of_both_signs(mesh) ? inside_out_text(nested_parts(mesh, /*find_inner=*/false)) : std::string();
}

bool inside_solid(const NestedParts& parts, const Eigen::Vector3d& p, int skip) {
  return inside_solid(parts, closed_parts_around(parts, p, skip));
}

NestedParts nested_parts(const Mesh& mesh, bool find_inner) {
  NestedParts out;
  // The parts with faces in component order, as faces_by_component gives them, with
  // each face's part from the same pass over the components.
  const Components components = connected_components(mesh.vertex_count(), mesh.F);
  std::vector<int> part_of_component(static_cast<size_t>(components.count), 0);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) part_of_component[components.of_vertex[mesh.F(f, 0)]] = 1;
  int parts = 0;
  for (int& part : part_of_component) part = part ? parts++ : -1;
  const size_t count = static_cast<size_t>(parts);
  std::vector<Eigen::Index> faces_of(count, 0);
  out.face_part.resize(static_cast<size_t>(mesh.F.rows()));
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    out.face_part[f] = part_of_component[components.of_vertex[mesh.F(f, 0)]];
    ++faces_of[out.face_part[f]];
  }
  out.faces.resize(count);
  for (size_t c = 0; c < count; ++c) out.faces[c].resize(faces_of[c], 3), faces_of[c] = 0;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    const int part = out.face_part[f];
    out.faces[part].row(faces_of[part]++) = mesh.F.row(f);
  }
  out.closed.assign(count, 0), out.inward.assign(count, 0), out.inside_out.assign(count, 0), out.inner.assign(count, 0);
  out.orientation.assign(count, 1);
  if (count < 2) return out;  // (no part to nest: the correlation's start-up skips the rest)

  std::vector<std::vector<int>> vertices(count);
  std::vector<Eigen::AlignedBox3d> box(count);
  std::vector<double> volume(count, 0);  // of the closed parts (an open part's "volume" means nothing)
  std::vector<size_t> closed_parts;
  for (size_t c = 0; c < count; ++c) {
    std::vector<int>& used = vertices[c];
    used.assign(out.faces[c].data(), out.faces[c].data() + out.faces[c].size());
    std::sort(used.begin(), used.end());
    used.erase(std::unique(used.begin(), used.end()), used.end());
    for (int v : used) box[c].extend(mesh.V.row(v).transpose());
    out.lowest_vertex.push_back(used.front());
    out.vertex_count.push_back(static_cast<int>(used.size()));
    out.closed[c] = is_closed(out.faces[c]);
    if (out.closed[c]) volume[c] = signed_volume(mesh.V, out.faces[c]), closed_parts.push_back(c);
  }
  if (closed_parts.empty()) return out;  // (an unwelded soup: a part per triangle, none closed)
  out.caster = std::make_unique<RayCaster>(mesh);

  // Up to `most` of part c's vertices, spread over its numbering: the k-th of them.
  const auto sample_count = [&](size_t c, size_t most) { return std::min(vertices[c].size(), most); };
  const auto sample = [&](size_t c, size_t k, size_t samples) -> Eigen::Vector3d {
    const std::vector<int>& used = vertices[c];
    return mesh.V.row(used[samples == used.size() ? k : k * (used.size() - 1) / (samples - 1)]).transpose();
  };
  const auto boxed_by = [&](size_t c, auto&& may_contain) {
    return std::any_of(closed_parts.begin(), closed_parts.end(),
                       [&](size_t d) { return d != c && may_contain(d) && box[d].contains(box[c]); });
  };

  // Orientation. A part inside another faces as the outermost closed part around it does,
  // keeping its winding relative to that part: winding the other way, it is a cavity. (A
  // part exported inside-out, by a mirror's negative scale, takes the parts inside it
  // along; an eye exported outward inside a head exported inside-out is then read as a
  // cavity: the windings cannot tell the two apart.) A top-level part, one no closed part
  // is around, faces as its own volume's sign says, and winding against the convention
  // (outward, or inward where every top-level part winds inward: the whole mesh turned)
  // it was exported inside-out: it is read as the solid meant, not as a cavity that turned
  // the others, the whole mesh's orientation, inside out.
  std::vector<int> sign(count, 0);  // (0: a part enclosing no volume, flat or doubled: no side to say)
  for (size_t c : closed_parts)
    if (!encloses_no_volume(volume[c], box[c].diagonal().norm())) sign[c] = volume[c] < 0 ? -1 : 1;
  // The closed parts around c: each around all but 5% of up to 16 of its vertices (around
  // half of them, a nub poking out of the body was a cavity).
  std::vector<std::vector<int>> containers(count);
  std::vector<char> known(count, 0);
  const auto parts_around = [&](size_t c) -> const std::vector<int>& {
    if (known[c]) return containers[c];
    known[c] = 1;
    if (!boxed_by(c, [](size_t) { return true; })) return containers[c];
    const size_t samples = sample_count(c, kContainerSamples);
    const size_t allowed_outside = static_cast<size_t>((1 - kInsideShare) * static_cast<double>(samples));
    std::vector<int> votes(count, 0);
    size_t alone = 0;  // samples around which no part is
    for (size_t k = 0; k < samples && alone <= allowed_outside; ++k) {
      const std::vector<int> around = closed_parts_around(out, sample(c, k, samples), static_cast<int>(c));
      alone += around.empty();
      for (int d : around) ++votes[d];
    }
    for (size_t d : closed_parts)
      if (static_cast<size_t>(votes[d]) + allowed_outside >= samples) containers[c].push_back(static_cast<int>(d));
    return containers[c];
  };
  const auto outermost_of = [&](const std::vector<int>& around) {
    int o = -1;
    for (int d : around)
      if (o < 0 || std::abs(volume[static_cast<size_t>(d)]) > std::abs(volume[static_cast<size_t>(o)])) o = d;
    return o;
  };
  const bool mixed = std::any_of(closed_parts.begin(), closed_parts.end(), [&](size_t c) { return sign[c] > 0; }) &&
                     std::any_of(closed_parts.begin(), closed_parts.end(), [&](size_t c) { return sign[c] < 0; });
  int convention = 1;
  if (mixed) {  // outward, unless no top-level part winds outward (by volume: the largest is, as a rule)
    std::vector<size_t> positive;
    for (size_t c : closed_parts)
      if (sign[c] > 0) positive.push_back(c);
    std::sort(positive.begin(), positive.end(), [&](size_t a, size_t b) { return volume[a] > volume[b]; });
    convention = std::any_of(positive.begin(), positive.end(), [&](size_t c) { return parts_around(c).empty(); }) ? 1 : -1;
  } else {
    for (size_t c : closed_parts) convention = sign[c] < 0 ? -1 : convention;
  }
  // The containers before what they contain: by decreasing volume.
  std::vector<size_t> by_volume = closed_parts;
  std::sort(by_volume.begin(), by_volume.end(), [&](size_t a, size_t b) { return std::abs(volume[a]) > std::abs(volume[b]); });
  for (size_t c : by_volume) {
    out.orientation[c] = static_cast<signed char>(sign[c] != 0 ? sign[c] : convention);
    if (!mixed || sign[c] == 0) continue;  // (one winding throughout: no cavity, nothing inside-out)
    // Only a part against the convention can be inside-out, only one inside a part of the
    // other sign a cavity.
    if (sign[c] == convention && !boxed_by(c, [&](size_t d) { return sign[d] == -sign[c]; })) continue;
    const std::vector<int>& around = parts_around(c);
    const int o = outermost_of(around);
    if (o < 0) {
      out.inside_out[c] = sign[c] != convention;
      continue;
    }
    const int reference = sign[static_cast<size_t>(o)] != 0 ? sign[static_cast<size_t>(o)] : convention;
    // In the material (more solids than cavities around it), winding against the outermost
    // part it is a cavity; in a cavity it is a solid, and winding against that part it is
    // inside-out (a ball in a hollow shell's cavity wound as the cavity was kept as one).
    int depth = 0;
    for (int d : around) depth += out.inward[static_cast<size_t>(d)] ? -1 : 1;
    if (depth > 0) {
      out.orientation[c] = static_cast<signed char>(reference);
      out.inward[c] = sign[c] != reference;
    } else {
      out.inside_out[c] = sign[c] != reference;
    }
  }
  if (!find_inner) return out;

  // Inner parts: inside the solid at 95% of their samples.
  for (size_t c = 0; c < count; ++c) {
    if (out.inward[c]) continue;  // a cavity is the solid's own surface
    if (!boxed_by(c, [&](size_t d) { return !out.inward[d]; })) continue;
    const size_t samples = sample_count(c, kMaxSamples);
    const size_t allowed_outside = static_cast<size_t>((1 - kInsideShare) * static_cast<double>(samples));
    size_t outside = 0;
    for (size_t k = 0; k < samples && outside <= allowed_outside; ++k)
      outside += !inside_solid(out, sample(c, k, samples), static_cast<int>(c));
    out.inner[c] = outside <= allowed_outside;
  }
  return out;
}

}  // namespace skelarap::detail
