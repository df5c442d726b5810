#include "live_deformer.h"

#include <skelarap/errors.h>
#include <skelarap/metrics.h>

#include <memory>

namespace skelarap::viewer {

namespace {
// Relative energy decrease below which a warm-started solve counts as settled,
// and a cap so a slowly creeping solve does not spin the CPU forever.
constexpr double kTolerance = 1e-7;
constexpr int kMaxIterationsPerRequest = 2000;
// Largest vertex motion in one step, relative to the bounding box diagonal, below
// which the solve counts as settled.
constexpr double kStill = 1e-10;
}  // namespace

LiveDeformer::LiveDeformer(const Mesh& rest, std::optional<SkeletonEdges> skeleton)
    : rest_(rest), meter_(rest), skeleton_(std::move(skeleton)), diagonal_(bounding_box_diagonal(rest.V)) {
  frame_.U = rest_.V;
  worker_ = std::thread([this] { run(); });
}

LiveDeformer::~LiveDeformer() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  worker_.join();  // waits for at most the iterations of one step
}

void LiveDeformer::post_locked() {
  ++request_generation_;
  wake_.notify_all();
}

std::uint64_t LiveDeformer::set_options(const DeformOptions& options) {
  std::lock_guard lock(mutex_);
  options_ = options;
  options_changed_ = true;
  post_locked();
  return ++options_ticket_;
}

void LiveDeformer::set_constraints(const std::vector<int>& vertices, const Eigen::MatrixX3d& targets) {
  std::lock_guard lock(mutex_);
  vertices_ = vertices;
  targets_ = targets;
  constraints_changed_ = true;
  post_locked();
}

void LiveDeformer::set_targets(const Eigen::MatrixX3d& targets) {
  std::lock_guard lock(mutex_);
  targets_ = targets;
  post_locked();
}

void LiveDeformer::set_iterations_per_step(int iterations) {
  std::lock_guard lock(mutex_);
  iterations_per_step_ = std::max(1, iterations);
}

bool LiveDeformer::latest(LiveFrame& out, std::uint64_t have) const {
  std::lock_guard lock(mutex_);
  if (frame_.sequence == have) return false;
  out = frame_;
  return true;
}

std::optional<std::string> LiveDeformer::options_verdict(std::uint64_t ticket) const {
  std::lock_guard lock(mutex_);
  if (options_ticket_tried_ < ticket) return std::nullopt;
  return options_error_;
}

std::uint64_t LiveDeformer::request_generation() const {
  std::lock_guard lock(mutex_);
  return request_generation_;
}

bool LiveDeformer::idle(std::uint64_t shown) const {
  std::lock_guard lock(mutex_);
  return frame_.generation == request_generation_ && settled_ && frame_.sequence == shown;
}

void LiveDeformer::run() {
  std::unique_ptr<Deformer> deformer;
  Eigen::MatrixX3d U = rest_.V;
  bool have_solution = false;        // U is a solution worth warm-starting from
  bool need_constraints = true;     // set_constraints has not succeeded for the current set
  std::uint64_t answered = 0;
  int iterations_since_request = 0;
  std::string error;

  for (;;) {
    DeformOptions options;
    std::vector<int> vertices;
    Eigen::MatrixX3d targets;
    bool options_changed = false, constraints_changed = false;
    int step = 1;
    std::uint64_t generation = 0, options_ticket = 0;
    {
      std::unique_lock lock(mutex_);
      // Sleep while the newest request is answered and settled.
      wake_.wait(lock, [&] { return stop_ || request_generation_ != answered || !settled_; });
      if (stop_) return;
      generation = request_generation_;
      if (generation != answered) iterations_since_request = 0, error.clear();
      options = options_;
      options_changed = options_changed_;
      options_ticket = options_ticket_;
      constraints_changed = constraints_changed_ || options_changed_;
      options_changed_ = constraints_changed_ = false;
      vertices = vertices_;
      targets = targets_;
      step = iterations_per_step_;
    }

    bool settled = false;
    SolveReport report;
    double factorization_ms = 0;
    // The Deformer's constructor is the core's check of the options: its verdict goes
    // to options_verdict() at once, before the factorization and the solve.
    const auto tell_options = [&](const std::string& verdict) {
      if (!options_changed) return;
      std::lock_guard lock(mutex_);
      options_ticket_tried_ = options_ticket;
      options_error_ = verdict;
    };
    try {
      if (options_changed || !deformer) {
        deformer.reset();
        need_constraints = true;
        try {
          const SkeletonEdges* skeleton = options.method == Method::SkeletonArap && skeleton_ ? &*skeleton_ : nullptr;
          if (options.method == Method::SkeletonArap && !skeleton)
            throw InvalidInput("skeleton-ARAP needs a skeleton: start the viewer with -s SKELETON.json");
          deformer = std::make_unique<Deformer>(rest_, options, skeleton);
        } catch (const std::exception& e) {
          tell_options(e.what());
          throw;
        }
        tell_options("");
      }
      if (constraints_changed) need_constraints = true;
      if (vertices.empty()) throw InvalidInput("nothing is constrained yet: select anchors and a handle group");
      if (need_constraints) {
        deformer->set_constraints(vertices);  // throws e.g. when a component has no constrained vertex
        need_constraints = false;
      }
      factorization_ms = 1e3 * deformer->factorization_seconds();
      SolveOptions solve;
      solve.iterations = step;
      solve.tolerance = kTolerance;
      solve.final_energy = false;
      // A fresh Deformer starts from its LSE solution; afterwards warm starts keep
      // the motion continuous (and converge in a few iterations per frame).
      solve.warm_start = have_solution && !options_changed;
      const Eigen::MatrixX3d before = U;
      report = deformer->solve(targets, U, solve);
      const bool still = have_solution && (U - before).rowwise().norm().maxCoeff() <= kStill * diagonal_;
      have_solution = true;
      iterations_since_request += report.iterations;
      // The energy test alone never fires near zero energy (e.g. only anchors), so
      // positions that no longer move count as settled too.
      settled = options.method == Method::Lse || report.converged || report.iterations == 0 || still ||
                iterations_since_request >= kMaxIterationsPerRequest;
    } catch (const std::exception& e) {
      error = e.what();
      if (options_changed || !deformer) deformer.reset();
      settled = true;  // nothing more to do until the next request
    }

    // Figures for the panel, outside the lock.
    LiveFrame frame;
    frame.U = U;
    if (deformer && options.method == Method::SkeletonArap) frame.skeleton_points = deformer->skeleton_positions();
    frame.generation = generation;
    frame.iterations = iterations_since_request;
    frame.ms_per_iteration = 1e3 * report.seconds_per_iteration;
    frame.factorization_ms = factorization_ms;
    frame.converged = settled && error.empty();
    frame.error = error;
    if (deformer && error.empty()) frame.warnings = deformer->warnings();
    if (error.empty()) {
      const DeformationErrors e = meter_.measure(U, vertices, targets);
      frame.volume_defined = e.volume_defined;
      frame.volume_change = e.volume_defined ? (e.volume - e.volume_rest) / e.volume_rest : 0;
      frame.edge_error = e.edge_error;
      frame.folded_edges = e.folded.count;
    }
    {
      std::lock_guard lock(mutex_);
      answered = generation;
      // A newer request arrived meanwhile: keep iterating toward it.
      settled_ = settled && request_generation_ == generation;
      frame.sequence = frame_.sequence + 1;
      frame_ = std::move(frame);
      if (request_generation_ != generation) settled_ = false;
    }
  }
}

}  // namespace skelarap::viewer
