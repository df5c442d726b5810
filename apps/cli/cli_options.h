#pragma once
/// \file cli_options.h
/// Command-line pieces shared by the subcommands of main.cpp and the viewer's `view` and
/// `render` (view_commands.cpp): number validators that name the option at fault, and
/// the skeleton correlation's options (--spacing, --spacing-factor, --rays), so that
/// every command that samples skeleton points takes them the same way.

#include <skelarap/deformer.h>
#include <skelarap/skeleton.h>
#include <skelarap/threads.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace skelarap::cli {

/// A number option's range, checked when it is parsed so that the error names the option
/// ("--volume-refresh: must be an integer >= 1, got 0"). The library checks the same
/// ranges again (for callers of the API), but its messages cannot know the flag's name.
/// Integers are written in decimal digits and fit an int: CLI11 itself took 0x10 for 16
/// and refused 1e3 and 99999999999 with its own message ("Could not convert"), which the
/// validator's range check had let pass as numbers.
inline bool decimal_digits(const std::string& text) {
  const size_t first = !text.empty() && (text[0] == '+' || text[0] == '-') ? 1 : 0;
  return first < text.size() && std::all_of(text.begin() + static_cast<std::ptrdiff_t>(first), text.end(),
                                            [](char c) { return c >= '0' && c <= '9'; });
}
inline CLI::Validator number_in(double lo, double hi, bool above_lo, bool integer, const std::string& wanted) {
  if (integer) hi = std::min(hi, static_cast<double>(std::numeric_limits<int>::max()));
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        double v = 0;
        const bool parsed = (!integer || decimal_digits(text)) && CLI::detail::lexical_cast(text, v);
        const bool ok = parsed && std::isfinite(v) && (above_lo ? v > lo : v >= lo) && v <= hi &&
                        (!integer || v == std::floor(v));
        if (ok) return {};
        if (parsed && integer && v > hi && hi == std::numeric_limits<int>::max())
          return "must be " + wanted + " of at most " + std::to_string(std::numeric_limits<int>::max()) + ", got " + text;
        return "must be " + wanted + ", got " + text;
      },
      wanted);
}
inline constexpr double kNoLimit = std::numeric_limits<double>::max();
inline CLI::Validator positive_number() { return number_in(0, kNoLimit, true, false, "a finite number > 0"); }
inline CLI::Validator non_negative_number() { return number_in(0, kNoLimit, false, false, "a finite number >= 0"); }
inline CLI::Validator non_negative_integer() { return number_in(0, kNoLimit, false, true, "an integer >= 0"); }
inline CLI::Validator at_least_one() { return number_in(1, kNoLimit, false, true, "an integer >= 1"); }
/// The library's range of weights and factors (kMinWeightFactor..kMaxWeightFactor), or 0
/// where `zero_means` says what 0 does.
inline CLI::Validator weight_factor(const std::string& zero_means = "") {
  const std::string range = "a number from 1e-6 to 1e6";
  const std::string wanted = zero_means.empty() ? range : "0 (" + zero_means + ") or " + range;
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        double v = 0;
        const bool parsed = CLI::detail::lexical_cast(text, v);
        const bool ok = parsed && ((!zero_means.empty() && v == 0) || (v >= kMinWeightFactor && v <= kMaxWeightFactor));
        return ok ? std::string() : "must be " + wanted + ", got " + text;
      },
      wanted);
}

/// For every option that names a file or a folder (`what`): an empty value (`-o ""`, an
/// unset shell variable) is refused naming the option. deform took it for "not given"
/// and wrote nothing, or opened a file named "" ("error: : cannot open file").
inline CLI::Validator non_empty_path(const std::string& what = "file") {
  return CLI::Validator(
      [=](std::string& text) -> std::string { return text.empty() ? "must not be empty: give a " + what + " name" : std::string(); },
      "");
}

/// Those of `names` given on `app`'s command line (names that `app` has no option for are
/// skipped: deform and render share lists).
inline std::vector<std::string> given_flags(const CLI::App* app, std::initializer_list<const char*> names) {
  std::vector<std::string> given;
  for (const char* name : names)
    if (const CLI::Option* option = app->get_option_no_throw(name); option && option->count() > 0) given.push_back(name);
  return given;
}

/// "warning: --rays is not used: <why>" for each of `flags` (e.g. given_flags()).
inline void warn_unused(const std::vector<std::string>& flags, const std::string& why) {
  for (const std::string& flag : flags) std::cerr << "warning: " << flag << " is not used: " << why << "\n";
}

/// --threads N: a cap on the library's worker threads for the command's run (0, the
/// default: every core), on every command that deforms or correlates.
struct ThreadsFlag {
  int threads = 0;

  void add_to(CLI::App* app) {
    app->add_option("--threads", threads, "worker threads (0: every core; the results do not depend on it)")
        ->capture_default_str()
        ->check(number_in(0, 4096, false, true, "an integer from 0 to 4096"));
  }
  /// The cap, in force while the returned object lives (none for 0).
  std::unique_ptr<ThreadLimit> limit() const { return thread_limit_unless_zero(threads); }
};

/// --spacing, --spacing-factor and --rays: how skeleton points are sampled and joined to
/// the surface (SkeletonOptions), on every command that correlates a skeleton.
struct SkeletonCorrelationFlags {
  double spacing = SkeletonOptions{}.spacing;
  double spacing_factor = SkeletonOptions{}.spacing_factor;
  int rays = SkeletonOptions{}.rays;
  std::string joint_points = SkeletonOptions{}.joint_points ? "on" : "off";

  void add_to(CLI::App* app) {
    CLI::Option* absolute =
        app->add_option("--spacing", spacing, "skeleton point spacing (0: --spacing-factor x the mean surface edge length, which `skelarap info` prints; on a mesh of several parts, of those the skeleton reaches)")
            ->capture_default_str()
            ->check(non_negative_number());
    app->add_option("--spacing-factor", spacing_factor,
                    "skeleton point spacing as F x the mean surface edge length (1 keeps the most volume; 4: less "
                    "time per iteration and less volume kept, see the sweep of docs/results.md)")
        ->capture_default_str()
        ->check(positive_number())
        ->excludes(absolute);
    app->add_option("--rays", rays, "rays per skeleton point")
        ->capture_default_str()
        ->check(number_in(3, 4096, false, true, "an integer from 3 to 4096"));
    app->add_option("--joint-points", joint_points,
                    "a skeleton point on each joint shared by bones, joined to the junction's surface the joint rule "
                    "leaves uncovered (on, off)")
        ->capture_default_str()
        ->check(CLI::IsMember({"on", "off"}));
  }
  /// The flags given on `app`'s command line, for the warning when the method has no skeleton.
  static std::vector<std::string> given(const CLI::App* app) { return given_flags(app, {"--spacing", "--spacing-factor", "--rays", "--joint-points"}); }
  SkeletonOptions options() const {
    SkeletonOptions s;
    s.spacing = spacing;
    s.spacing_factor = spacing_factor;
    s.rays = rays;
    s.joint_points = joint_points == "on";
    return s;
  }
};

/// What a run deforms, for warn_unused_options.
struct DeformationsRun {
  std::vector<DeformOptions> deformations;  ///< one per solve (a render strip's methods); none: nothing is deformed
  int steps = 1;                            ///< --steps
  std::string skeleton;                     ///< -s as given
  bool skeleton_drawn = false;              ///< render's --skeleton-edges of the rest shape (it uses -s)
  int iterations = SolveOptions{}.iterations;  ///< -n
};

/// The warnings of `deform` and `render` for the options given on `command` that the run
/// does not use, rather than ignoring them silently: the skeleton's without a skeleton-arap
/// deformation, the two-way coupling's with one-way, the volume's without a volume
/// constraint, the iterations' with LSE alone (and --steps, which LSE's linear solve does
/// not need), and, when nothing is deformed (render without -c), every deformation option.
inline void warn_unused_options(const CLI::App* command, const DeformationsRun& run) {
  const auto any = [&](auto&& test) { return std::any_of(run.deformations.begin(), run.deformations.end(), test); };
  const bool deforms = !run.deformations.empty();
  const bool skeleton_arap = any([](const DeformOptions& o) { return o.method == Method::SkeletonArap; });
  const bool two_way = any([](const DeformOptions& o) { return o.method == Method::SkeletonArap && o.coupling == Coupling::TwoWay; });
  const bool volume = any([](const DeformOptions& o) { return o.volume != VolumeConstraint::Off; });
  const bool iterates = any([](const DeformOptions& o) { return o.method != Method::Lse; });
  // (render's --panels name the methods: "only -m skeleton-arap" would point at an option it ignores)
  const bool panels = !given_flags(command, {"--panels"}).empty();
  if (!run.skeleton.empty() && !skeleton_arap && !run.skeleton_drawn)
    std::cerr << "warning: -s " << run.skeleton << " is not used: "
              << (!deforms ? "nothing is deformed without -c, and no --skeleton-edges are drawn"
                  : panels ? "only the skeleton-arap and skeleton-edges panels use a skeleton"
                           : "only -m skeleton-arap uses a skeleton")
              << "\n";
  if (!deforms) {
    warn_unused(given_flags(command, {"--method", "--iterations", "--steps", "--coupling", "--skeleton-weight", "--volume"}),
                "there are no constraints (-c): nothing is deformed");
    if (!run.skeleton_drawn)
      warn_unused(SkeletonCorrelationFlags::given(command),
                  run.skeleton.empty() ? "there is no skeleton (-s)" : "no --skeleton-edges are drawn");
    return;
  }
  if (!skeleton_arap) {
    warn_unused(SkeletonCorrelationFlags::given(command), "only -m skeleton-arap has a skeleton");
    warn_unused(given_flags(command, {"--coupling", "--skeleton-weight", "--fan-normalization", "--axis-weight", "--poisson-ratio",
                                      "--fan-refresh", "--knot-spacing"}),
                "only -m skeleton-arap has a skeleton");
  } else if (!two_way) {
    warn_unused(given_flags(command, {"--axis-weight", "--poisson-ratio", "--fan-refresh", "--knot-spacing"}),
                "one-way coupling has no axis edges and no Poisson ratio (--coupling two-way)");
  }
  if (!volume)
    warn_unused(given_flags(command, {"--volume-scale", "--volume-refresh", "--volume-lag"}), "there is no volume constraint (--volume)");
  else if (!any([](const DeformOptions& o) { return o.volume != VolumeConstraint::Off && o.global_step == GlobalStep::Classical; }))
    warn_unused(given_flags(command, {"--volume-lag"}), "it applies to the classical global step (--global-step classical)");
  if (!iterates) {
    warn_unused(given_flags(command, {"--iterations", "--tolerance", "--anderson", "--initial-guess"}),
                "-m lse is one linear solve, not iterations");
    if (run.steps > 1)
      std::cerr << "warning: --steps " << run.steps << " with -m lse: the method is linear, so every step gives what one would "
                   "(the result is the same; deform's --frames still show the motion's steps)\n";
  } else if (run.steps > 1 && run.iterations == 0) {
    std::cerr << "warning: --steps " << run.steps << " with -n 0: no iteration carries a step's shape to the next, so each "
                 "step is the initial guess of its targets and the result that of one step (deform's --frames still show "
                 "the motion's steps)\n";
  }
}

}  // namespace skelarap::cli
