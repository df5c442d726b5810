#include "detail/nested_parts.h"

#include <algorithm>
#include <array>

namespace skelarap::detail {

namespace {
constexpr size_t kMaxSamples = 256;    // vertices tested per part
constexpr double kInsideShare = 0.95;  // of them inside, for an inner part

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
}  // namespace

int NestedParts::inner_count() const { return static_cast<int>(std::count(inner.begin(), inner.end(), 1)); }

bool inside_solid(const NestedParts& parts, const Eigen::Vector3d& p, int skip) {
  // The parts crossed an odd number of times, per probe direction.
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
  // A part is around p when two of the three directions say so. p is in the solid when
  // more outward parts than cavities are around it (a ball in a hollow shell's cavity:
  // shell, cavity and ball, 1 − 1 + 1).
  std::vector<int> around;
  for (int k = 0; k < 3; ++k)
    for (int part : odd[k]) {
      int votes = 0;
      for (int l = 0; l < 3; ++l) votes += std::binary_search(odd[l].begin(), odd[l].end(), part);
      if (votes >= 2) around.push_back(part);
    }
  std::sort(around.begin(), around.end());
  around.erase(std::unique(around.begin(), around.end()), around.end());
  int depth = 0;
  for (int part : around) depth += parts.inward[part] ? -1 : 1;
  return depth > 0;
}

NestedParts nested_parts(const Mesh& mesh) {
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
  out.closed.assign(count, 0), out.inward.assign(count, 0), out.inner.assign(count, 0);
  if (count < 2) return out;  // (no part to nest: the correlation's start-up skips the rest)

  std::vector<std::vector<int>> vertices(count);
  std::vector<Eigen::AlignedBox3d> box(count);
  for (size_t c = 0; c < count; ++c) {
    std::vector<int>& used = vertices[c];
    used.assign(out.faces[c].data(), out.faces[c].data() + out.faces[c].size());
    std::sort(used.begin(), used.end());
    used.erase(std::unique(used.begin(), used.end()), used.end());
    for (int v : used) box[c].extend(mesh.V.row(v).transpose());
    out.lowest_vertex.push_back(used.front());
    out.vertex_count.push_back(static_cast<int>(used.size()));
    out.closed[c] = is_closed(out.faces[c]);
  }
  // Inward is against the closed parts' total (an open part's "volume" means nothing: a
  // ground quad under the capsule turned every closed part into a cavity).
  std::vector<double> volume(count, 0);
  double whole = 0;
  for (size_t c = 0; c < count; ++c)
    if (out.closed[c]) volume[c] = signed_volume(mesh.V, out.faces[c]), whole += volume[c];
  for (size_t c = 0; c < count; ++c) out.inward[c] = out.closed[c] && volume[c] * whole < 0;
  std::vector<size_t> containers;  // closed outward parts
  for (size_t c = 0; c < count; ++c)
    if (out.closed[c] && !out.inward[c]) containers.push_back(c);
  if (containers.empty()) return out;  // (an unwelded soup: a part per triangle, none closed)
  out.caster = std::make_unique<RayCaster>(mesh);
  for (size_t c = 0; c < count; ++c) {
    if (out.inward[c]) continue;  // a cavity is the solid's own surface
    const bool boxed = std::any_of(containers.begin(), containers.end(),
                                   [&](size_t d) { return d != c && box[d].contains(box[c]); });
    if (!boxed) continue;
    const std::vector<int>& used = vertices[c];
    const size_t samples = std::min(used.size(), kMaxSamples);
    const size_t allowed_outside = static_cast<size_t>((1 - kInsideShare) * static_cast<double>(samples));
    size_t outside = 0;
    for (size_t k = 0; k < samples && outside <= allowed_outside; ++k) {
      const int v = used[samples == used.size() ? k : k * (used.size() - 1) / (samples - 1)];
      outside += !inside_solid(out, mesh.V.row(v).transpose(), static_cast<int>(c));
    }
    out.inner[c] = outside <= allowed_outside;
  }
  return out;
}

}  // namespace skelarap::detail
