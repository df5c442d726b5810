// orient_faces: one winding per patch, then every closed part facing out (mesh.h).

#include <skelarap/mesh.h>

#include "detail/nested_parts.h"

#include <algorithm>
#include <sstream>
#include <vector>

namespace skelarap {

namespace {
// The faces across each edge of exactly two faces, and whether the two traverse it the
// same way (one must turn for them to agree).
struct FaceLink {
  int face;
  bool same_way;
};

std::vector<std::vector<FaceLink>> face_links(const Eigen::MatrixX3i& F) {
  struct Half {
    int lo, hi, face;
    bool forward;  // traverses lo → hi
  };
  std::vector<Half> halves;
  halves.reserve(static_cast<size_t>(F.rows()) * 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      if (a != b) halves.push_back({std::min(a, b), std::max(a, b), static_cast<int>(f), a < b});
    }
  std::sort(halves.begin(), halves.end(), [](const Half& x, const Half& y) { return x.lo != y.lo ? x.lo < y.lo : x.hi < y.hi; });
  std::vector<std::vector<FaceLink>> links(static_cast<size_t>(F.rows()));
  for (size_t i = 0, j = 0; i < halves.size(); i = j) {
    while (j < halves.size() && halves[j].lo == halves[i].lo && halves[j].hi == halves[i].hi) ++j;
    if (j - i != 2 || halves[i].face == halves[i + 1].face) continue;  // (a boundary, a non-manifold edge)
    const bool same_way = halves[i].forward == halves[i + 1].forward;
    links[halves[i].face].push_back({halves[i + 1].face, same_way});
    links[halves[i + 1].face].push_back({halves[i].face, same_way});
  }
  return links;
}
}  // namespace

OrientedFaces orient_faces(const Mesh& mesh) {
  const Eigen::MatrixX3i& F = mesh.F;
  const int face_count = static_cast<int>(F.rows());
  OrientedFaces out;
  out.reversed.assign(static_cast<size_t>(face_count), 0);

  // One winding per patch: a walk over the links gives each face its winding relative to
  // the first; the patch then takes the one most of its faces have.
  const std::vector<std::vector<FaceLink>> links = face_links(F);
  std::vector<signed char> relative(static_cast<size_t>(face_count), -1);  // 0: as the first, 1: turned
  std::vector<int> patch, stack, patch_of(static_cast<size_t>(face_count), -1);
  int patches = 0;
  for (int seed = 0; seed < face_count; ++seed) {
    if (relative[seed] >= 0) continue;
    ++patches;
    patch.clear();
    relative[seed] = 0;
    stack.push_back(seed);
    int conflict = -1;  // a face reached with both windings
    while (!stack.empty()) {
      const int f = stack.back();
      stack.pop_back();
      patch.push_back(f);
      patch_of[f] = patches - 1;
      for (const FaceLink& l : links[f]) {
        const signed char want = static_cast<signed char>(relative[f] ^ static_cast<signed char>(l.same_way));
        if (relative[l.face] < 0) {
          relative[l.face] = want;
          stack.push_back(l.face);
        } else if (relative[l.face] != want && conflict < 0) {
          conflict = l.face;
        }
      }
    }
    if (conflict >= 0) {
      std::ostringstream s;
      s << "the " << patch.size() << " faces joined to face " << seed << " cannot all wind one way (at face " << conflict
        << ": a one-sided surface, as a Moebius strip, or one that passes through itself): left as they were";
      out.notes.push_back(s.str());
      continue;
    }
    const size_t turned = static_cast<size_t>(std::count_if(patch.begin(), patch.end(), [&](int f) { return relative[f] == 1; }));
    const bool turn_the_turned = 2 * turned < patch.size() || (2 * turned == patch.size() && relative[patch.front()] == 0);
    for (int f : patch) out.reversed[f] = (relative[f] == 1) == turn_the_turned;
  }
  const auto reversed_faces = [&] {
    Eigen::MatrixX3i G = F;
    for (int f = 0; f < face_count; ++f)
      if (out.reversed[f]) std::swap(G(f, 1), G(f, 2));
    return G;
  };
  out.F = reversed_faces();

  // Every closed part facing out as its solid does. The parts are the patches, each on
  // its own copies of its vertices: solids that touch at a vertex, or at an edge of a
  // third face (a fin), are parts of their own (as one part, the sum of their volumes
  // decided for both: two tetrahedra sharing a vertex, the small one inside-out, stayed so).
  Mesh wound{Eigen::MatrixX3d(0, 3), Eigen::MatrixX3i(face_count, 3)};
  std::vector<int> original;  // per vertex of `wound`, the mesh's
  {
    std::vector<std::pair<int, int>> corners;  // (patch, vertex) of each corner
    corners.reserve(static_cast<size_t>(face_count) * 3);
    for (int f = 0; f < face_count; ++f)
      for (int k = 0; k < 3; ++k) corners.push_back({patch_of[f], out.F(f, k)});
    std::vector<std::pair<int, int>> copies = corners;
    std::sort(copies.begin(), copies.end());
    copies.erase(std::unique(copies.begin(), copies.end()), copies.end());
    wound.V.resize(static_cast<Eigen::Index>(copies.size()), 3);
    for (size_t v = 0; v < copies.size(); ++v) {
      original.push_back(copies[v].second);
      wound.V.row(static_cast<Eigen::Index>(v)) = mesh.V.row(copies[v].second);
    }
    for (int f = 0; f < face_count; ++f)
      for (int k = 0; k < 3; ++k)
        wound.F(f, k) = static_cast<int>(std::lower_bound(copies.begin(), copies.end(), corners[3 * static_cast<size_t>(f) + k]) - copies.begin());
  }
  detail::NestedParts parts = detail::nested_parts(wound, /*find_inner=*/false);
  for (int& v : parts.lowest_vertex) v = original[static_cast<size_t>(v)];  // (named in the mesh's numbering)
  std::vector<char> turn(parts.faces.size(), 0);
  const bool one_closed = parts.faces.size() == 1 && check_closed(wound).closed();
  if (parts.several()) {
    for (size_t c = 0; c < parts.faces.size(); ++c) turn[c] = parts.closed[c] && parts.orientation[c] < 0;
  } else if (one_closed) {
    turn[0] = signed_volume(wound.V, wound.F) < 0;
  }
  for (int f = 0; f < face_count; ++f) {
    const size_t c = parts.several() ? static_cast<size_t>(parts.face_part[f]) : 0;
    if (turn[c]) out.reversed[f] = !out.reversed[f];
  }
  out.turned_parts = static_cast<int>(std::count(turn.begin(), turn.end(), 1));
  out.F = reversed_faces();
  out.reversed_count = static_cast<int>(std::count(out.reversed.begin(), out.reversed.end(), 1));
  if (parts.several()) {
    std::vector<char> open(parts.faces.size(), 0);
    for (size_t c = 0; c < parts.faces.size(); ++c) open[c] = !parts.closed[c];
    if (const long count = std::count(open.begin(), open.end(), 1); count > 0)
      out.notes.push_back(std::to_string(count) + (count == 1 ? " part is" : " parts are") + " not closed (" + detail::part_names(parts, open) +
                          "; a part ends at a boundary, or at an edge of more than two faces: a fin, a face repeated), with no "
                          "inside to face away from: wound as most of " + (count == 1 ? "its" : "their") + " faces were");
  } else if (parts.faces.size() == 1 && !one_closed) {
    out.notes.push_back("the mesh is not closed, with no inside to face away from: wound as most of its faces were");
  }
  return out;
}

}  // namespace skelarap
