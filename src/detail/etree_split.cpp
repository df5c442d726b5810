#include "detail/etree_split.h"

#include <algorithm>
#include <numeric>
#include <vector>

namespace skelarap::detail {

bool split_elimination_tree(int n, const int* parent, const double* work, int& mid, int& top) {
  mid = top = 0;
  if (n < 2) return false;
  // lo[j] = smallest column of j's subtree; postordered iff every subtree is the range
  // [lo[j], j] (size j − lo[j] + 1).
  std::vector<int> lo(n), size(n, 1);
  std::iota(lo.begin(), lo.end(), 0);
  for (int j = 0; j < n; ++j) {
    const int p = parent[j];
    if (p < 0) continue;
    if (p <= j || p >= n) return false;
    lo[p] = std::min(lo[p], lo[j]);
    size[p] += size[j];
  }
  for (int j = 0; j < n; ++j)
    if (j - lo[j] + 1 != size[j]) return false;  // not postordered: no contiguous subtrees
  std::vector<double> prefix(static_cast<size_t>(n) + 1, 0);
  for (int j = 0; j < n; ++j) prefix[j + 1] = prefix[j] + work[j];
  // The candidate boundaries below a branch whose children are the subtrees covering
  // [0, branch_end), the last child first: child c has the subtree [lo[c], c], the next
  // one ends at lo[c] − 1. (Trees of the forest before the last tree's range are
  // independent of everything, so they count as children too.)
  double best = -1;
  int best_mid = 0, best_top = 0;
  auto try_branch = [&](int branch_end) {
    for (int c = branch_end - 1; c >= 0; c = lo[c] - 1) {
      const int m = lo[c];
      if (m == 0) continue;
      const double smaller = std::min(prefix[m], prefix[branch_end] - prefix[m]);
      if (smaller > best) best = smaller, best_mid = m, best_top = branch_end;
    }
  };
  // A forest branches at a virtual root above its trees (no separator)...
  if (lo[n - 1] != 0) try_branch(n);
  // ... and the last tree (or the only one) at the end of the chain of single children
  // down from its root (b has a single child iff that child, b − 1, spans all of b's
  // descendants). A forest of one large tree and a few tiny ones (e.g. skeleton points
  // whose fans are all constrained) splits there.
  // Then down into the branch's heaviest child, to its own branch, and so on: where a
  // branch is lopsided (skeleton-ARAP on the 5k cactus: 611 nodes of an arm hung off
  // the top separator beside the other 4,284, which METIS had split 2,249 : 1,997 one
  // branch lower), a lower one splits better. The heavy child's siblings then go with
  // the first part (those before it) or with the separator (those after it, solved
  // serially after both parts); the time is about the total minus the smaller part,
  // which `best` maximizes whatever the level.
  constexpr int kMaxBranchLevels = 8;
  int b = n - 1;
  for (int level = 0; level < kMaxBranchLevels; ++level) {
    while (b > lo[b] && lo[b - 1] == lo[b]) --b;
    if (lo[b] == b) break;  // down to a leaf: a path, nothing independent
    try_branch(b);
    int heavy = b - 1;
    for (int c = b - 1; c >= lo[b]; c = lo[c] - 1)
      if (prefix[c + 1] - prefix[lo[c]] > prefix[heavy + 1] - prefix[lo[heavy]]) heavy = c;
    b = heavy;
  }
  if (best_mid == 0 || 5 * best < prefix[n]) return false;
  mid = best_mid;
  top = best_top;
  return true;
}

}  // namespace skelarap::detail
