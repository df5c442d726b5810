#pragma once
// The two-way split of an elimination tree that the fused solve and the parallel
// numeric factorization both run on (fused_solve.cpp, sparse_cholesky.cpp).

namespace skelarap::detail {

/// Splits the postordered elimination tree `parent` (parent[j] > j, −1 for a root) of n
/// columns for two threads: [0, mid) and [mid, top) are the subtrees of the children
/// of one node, independent of each other; [top, n) is the chain of single children
/// above that node (the top separator, done after both; empty for a forest, which
/// branches at a virtual root, unless its last tree's own branch splits it better: a
/// large tree after a few small ones). work[j] is column j's cost: the child boundary that best
/// balances the two parts is chosen, and only if the smaller part has at least a fifth
/// of the total. False when there is no such split (not postordered, a path, unbalanced).
bool split_elimination_tree(int n, const int* parent, const double* work, int& mid, int& top);

}  // namespace skelarap::detail
