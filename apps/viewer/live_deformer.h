#pragma once
/// \file live_deformer.h
/// Runs the core Deformer in a worker thread so the viewer never blocks: the UI
/// posts the latest wish (options, constrained vertices, targets) and picks up the
/// latest finished frame. The worker warm-starts a few iterations at a time until
/// the energy settles, then sleeps until the next request.

#include <skelarap/deformer.h>
#include <skelarap/mesh.h>
#include <skelarap/metrics.h>
#include <skelarap/skeleton.h>

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace skelarap::viewer {

/// One finished result of the worker.
struct LiveFrame {
  Eigen::MatrixX3d U;                 ///< surface positions
  Eigen::MatrixX3d skeleton_points;   ///< deformed skeleton points (skeleton-ARAP), else empty
  std::uint64_t generation = 0;       ///< the request it answers
  std::uint64_t sequence = 0;         ///< counts the frames published (several per request)
  int iterations = 0;                 ///< iterations since the last request
  double ms_per_iteration = 0;
  double factorization_ms = 0;
  double volume_change = 0;           ///< (V' − V) / V; 0 when the rest mesh encloses no volume
  bool volume_defined = true;         ///< DeformationErrors::volume_defined (false: an open mesh)
  double edge_error = 0;              ///< RMS relative edge length change
  int folded_edges = 0;               ///< surface edges folded over (metrics.h folded_edges())
  bool converged = false;
  std::string error;                  ///< what the core threw for this request (empty: fine)
  std::vector<std::string> warnings;  ///< the deformer's notes (parts without constraints that follow)
};

class LiveDeformer {
 public:
  /// `skeleton` (may be empty) is used by the skeleton-ARAP method.
  LiveDeformer(const Mesh& rest, std::optional<SkeletonEdges> skeleton);
  ~LiveDeformer();
  LiveDeformer(const LiveDeformer&) = delete;
  LiveDeformer& operator=(const LiveDeformer&) = delete;

  // Requests: never block on a solve, each one supersedes the previous of its kind.
  /// Returns a ticket for options_verdict().
  std::uint64_t set_options(const DeformOptions& options);
  /// A new constrained set (refactorization in the worker) and its targets (#vertices x 3).
  void set_constraints(const std::vector<int>& vertices, const Eigen::MatrixX3d& targets);
  /// New targets for the same vertices (back-substitutions only).
  void set_targets(const Eigen::MatrixX3d& targets);
  void set_iterations_per_step(int iterations);

  /// Copies the newest frame when it is newer than the one of sequence `have`; true if so.
  bool latest(LiveFrame& out, std::uint64_t have) const;
  /// What the core said of the options of `ticket` (or of newer ones) when the worker
  /// built its Deformer with them: "" when it took them, else its error (a Poisson ratio
  /// above 0.5, a volume constraint with LSE, an open mesh ...). Empty while the worker
  /// has not tried them yet.
  std::optional<std::string> options_verdict(std::uint64_t ticket) const;
  /// Generation of the newest request.
  std::uint64_t request_generation() const;
  /// True when the newest request has been answered, no more iterations will run,
  /// and the frame of sequence `shown` is the last one published.
  bool idle(std::uint64_t shown) const;

 private:
  void run();
  void post_locked();  // bumps the generation and wakes the worker

  const Mesh rest_;
  const DeformationMeter meter_;  // the panel's figures of every frame
  const std::optional<SkeletonEdges> skeleton_;
  const double diagonal_;  // of the rest bounding box: the scale of "no longer moving"

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
  // Pending request (guarded by mutex_).
  DeformOptions options_;
  std::vector<int> vertices_;
  Eigen::MatrixX3d targets_;
  int iterations_per_step_ = 2;
  bool options_changed_ = true, constraints_changed_ = true;
  std::uint64_t request_generation_ = 0;
  std::uint64_t options_ticket_ = 0;           // counts set_options calls
  std::uint64_t options_ticket_tried_ = 0;     // the newest options the worker built a Deformer with
  std::string options_error_;                  // and what that threw ("" when it worked)
  // Worker state shared with the UI (guarded by mutex_).
  LiveFrame frame_;
  bool settled_ = true;  // the answered request needs no more iterations

  std::thread worker_;
};

}  // namespace skelarap::viewer
