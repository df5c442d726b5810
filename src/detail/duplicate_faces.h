#pragma once
// Faces with the same three corners as an earlier face (in any order or orientation):
// one finder for the diagnostics (`info`) and for require_closed's message.

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <utility>
#include <vector>

namespace skelarap::detail {

/// Of the faces listed (indices into F's rows), each one whose corners are those of a
/// listed face before it, paired with the earliest such face: {duplicate, original},
/// ordered by their corners.
inline std::vector<std::pair<int, int>> duplicate_faces(const Eigen::MatrixX3i& F, const std::vector<int>& faces) {
  std::vector<std::pair<std::array<int, 3>, int>> sorted_corners;
  sorted_corners.reserve(faces.size());
  for (int f : faces) {
    std::array<int, 3> corners = {F(f, 0), F(f, 1), F(f, 2)};
    std::sort(corners.begin(), corners.end());
    sorted_corners.emplace_back(corners, f);
  }
  std::sort(sorted_corners.begin(), sorted_corners.end());
  std::vector<std::pair<int, int>> duplicates;
  for (std::size_t i = 1, first = 0; i < sorted_corners.size(); ++i) {
    if (sorted_corners[i].first != sorted_corners[first].first) {
      first = i;  // the earliest face of a new corner set
      continue;
    }
    duplicates.emplace_back(sorted_corners[i].second, sorted_corners[first].second);
  }
  return duplicates;
}

}  // namespace skelarap::detail
