#pragma once
// The mean curvature flow curve skeleton (CGAL), behind a plain interface so that
// only curve_skeleton.cpp includes CGAL (its headers take half a minute to compile).

#include <skelarap/skeleton_extraction.h>

namespace skelarap::detail {

/// Whether skelarap was built with CGAL.
bool have_curve_skeleton();

/// CGAL::extract_mean_curvature_flow_skeleton with its default parameters, on a
/// closed manifold triangle mesh (the caller checks), `progress` (may be empty) called
/// after each contraction step. Radius of a point: the mean distance to the surface
/// vertices it stands for (the flow's correspondence), or the mean of its neighbours'
/// where it stands for none. \throw Error without CGAL, or when CGAL rejects the mesh
/// or fails; what `progress` throws, as it is.
CurveSkeleton mean_curvature_flow_skeleton(const Mesh& mesh, const FlowProgress& progress);

}  // namespace skelarap::detail
