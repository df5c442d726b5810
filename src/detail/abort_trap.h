#pragma once
/// \file abort_trap.h
/// A call into a C library that may abort the process, made to return instead.
///
/// METIS 5.1's METIS_ComputeVertexSeparator (the top separator of our ordering, see
/// sparse_cholesky.cpp) does not set up GKlib's signal trap as its METIS_NodeND does: a
/// failed allocation inside it ends in gk_errexit's raise(SIGABRT), which killed the CLI
/// (exit 134, "Aborted") and the Python interpreter under a memory limit (ulimit -v) that
/// a 250k-vertex mesh's set-up exceeded. Trapped, it is a failed ordering like any other
/// METIS error, and the set-up reports that it is out of memory.

namespace skelarap::detail {

/// Runs call(context) with SIGABRT raised on this thread turned into a return of
/// `aborted` (a jump out of the call: its own allocations are not freed). The previous
/// SIGABRT disposition is restored before returning. Calls on several threads take turns.
int run_trapping_abort(int (*call)(void*), void* context, int aborted);

}  // namespace skelarap::detail
