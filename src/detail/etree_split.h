#pragma once
// The two-way split of an elimination tree that the fused solve and the parallel
// numeric factorization both run on (fused_solve.cpp, sparse_cholesky.cpp).

namespace skelarap::detail {

/// Splits the postordered elimination tree `parent` (parent[j] > j, −1 for a root) of n
/// columns for two threads: [0, mid) and [mid, top) are sets of whole subtrees,
/// independent of each other; [top, n) is what is left after them, done after both: the
/// chain of single children above the branch node that the split is at (the top
/// separator), and where that branch is a few levels down, the small subtrees that hang
/// off the chain above it after its heavy child. (A forest branches at a virtual root,
/// [top, n) empty, unless its last tree's own branch splits it better: a large tree
/// after a few small ones.) work[j] is column j's cost: of the child boundaries at the
/// first few branches down the heaviest children, the one that best balances the two
/// parts is chosen, and only if the smaller part has at least a fifth of the total.
/// False when there is no such split (not postordered, a path, unbalanced).
bool split_elimination_tree(int n, const int* parent, const double* work, int& mid, int& top);

}  // namespace skelarap::detail
