#pragma once
// The edge-length summary that diagnose_mesh reports and the skeleton correlation's
// default spacing comes from (mean, median, longest), taken in one pass over the edges.

#include <skelarap/mesh.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace skelarap::detail {

struct EdgeLengths {
  double mean = 0, median = 0, longest = 0;  ///< 0 when no edge was added
  Edge longest_edge{0, 0};
  std::size_t count = 0;  ///< the edges counted
};

/// add() each edge once with its length (a non-finite one is left out), then summary().
/// The mean sums in the order of the calls.
class EdgeLengthSummary {
 public:
  void reserve(std::size_t edges) { lengths_.reserve(edges); }
  void add(const Edge& edge, double length) {
    if (!std::isfinite(length)) return;
    lengths_.push_back(length);
    sum_ += length;
    if (length > s_.longest) s_.longest = length, s_.longest_edge = edge;
  }
  EdgeLengths summary() {
    s_.count = lengths_.size();
    if (lengths_.empty()) return s_;
    s_.mean = sum_ / static_cast<double>(lengths_.size());
    const auto middle = lengths_.begin() + static_cast<std::ptrdiff_t>(lengths_.size() / 2);
    std::nth_element(lengths_.begin(), middle, lengths_.end());
    s_.median = *middle;
    return s_;
  }

 private:
  std::vector<double> lengths_;
  double sum_ = 0;
  EdgeLengths s_;
};

}  // namespace skelarap::detail
