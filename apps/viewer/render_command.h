#pragma once
/// \file render_command.h
/// `skelarap render`: an offscreen picture of a mesh at rest or deformed through the
/// core (skelarap::deform), optionally with its skeleton edges.

#include <skelarap/deformer.h>
#include <skelarap/skeleton.h>

#include <string>
#include <vector>

namespace skelarap::viewer {

struct RenderRequest {
  std::string mesh, constraints, skeleton, output;
  std::string method = "arap";
  int iterations = 10;
  int steps = 1;  ///< the motions in this many warm-started steps (deform's DeformSteps)
  std::string coupling = "two-way";
  double skeleton_weight = DeformOptions{}.skeleton_weight;
  std::string volume = "off";
  std::string size = "800x600";
  std::string view = "front";
  std::string up = "z";
  std::string frame = "deformed";   ///< box to frame: rest, deformed, or their union
  bool skeleton_edges = false;    ///< draw skeleton edges (the mesh becomes translucent)
  bool flat = false, wireframe = false;
  /// Figure strip: comma-separated panels side by side, one camera for all (rest, lse,
  /// arap, skeleton-arap, skeleton-edges). Empty: one panel from method/skeleton_edges.
  std::string panels;
  SkeletonOptions skeleton_options;  ///< how the skeleton is sampled and joined to the surface
};

struct RenderSummary {
  int width = 0, height = 0;
  double covered = 0;             ///< share of non-background pixels
  std::string context;            ///< how the GL context was made
  /// The deformations' warnings (the report's: folded edges, skeleton points dropped, ...),
  /// each once, named by its panel's method when the image has several panels.
  std::vector<std::string> warnings;
  int deformations = 0;  ///< solves run: one per method, however many panels show it
};

/// What run_render will deform, worked out from the request alone (before any file is
/// read), for the CLI's warnings on options it leaves unused, as deform's.
struct RenderPlan {
  /// One per deformation run: each method that a panel shows, once (a strip's
  /// skeleton-arap and skeleton-edges panels are one), with the options it runs with.
  /// Empty without constraints. In a strip, --volume goes to the panels whose method takes
  /// it (takes_volume_constraint) and the others are drawn without it.
  std::vector<DeformOptions> deformations;
  std::vector<std::string> notes;  ///< "lse panel: drawn without --volume global (...)"
  bool skeleton_drawn = false;     ///< skeleton edges drawn (over the rest shape too)
};

/// Throws InvalidInput for a request that cannot be drawn: an unknown panel, a method or
/// a coupling or volume option that is not one, a deformed panel without constraints, and
/// a strip's --volume that no panel's method takes (naming the panels).
RenderPlan plan_render(const RenderRequest& request);

/// Loads, deforms (when constraints are given), renders and writes the PNG
/// atomically (a strip of size.width x panels wide with `panels`). Throws skelarap::Error (GlUnavailable when no GL context exists).
RenderSummary run_render(const RenderRequest& request);

}  // namespace skelarap::viewer
