#pragma once
/// \file shapes.h
/// Procedural closed meshes (outward orientation) used by the demo, the tests and
/// the benchmark when no file is given. Every generator throws InvalidInput, naming the
/// parameter, for a parameter outside the range given with it, and for counts whose
/// faces would not fit an int index (2^31 - 1).

#include <skelarap/mesh.h>
#include <skelarap/skeleton.h>

namespace skelarap {

/// Capsule along +z: a cylinder of `radius` from z = 0 to z = `length`, capped by
/// hemispheres (z from -radius to length + radius). `segments` around, `rings`
/// along the cylinder; the caps get segments/4 rings each (at least 2).
/// Ranges: radius and length finite and > 0, segments >= 3, rings >= 1.
Mesh make_capsule(double radius = 1.0, double length = 8.0, int segments = 32, int rings = 64);

/// Its skeleton: the axis segment from (0,0,0) to (0,0,length); length finite and > 0.
Skeleton capsule_skeleton(double length = 8.0);

/// UV sphere of `radius` centered at the origin: `segments` around the z axis, `rings`
/// bands from pole to pole. Ranges: radius finite and > 0, segments >= 3, rings >= 2.
Mesh make_sphere(double radius = 1.0, int segments = 32, int rings = 16);

/// Icosahedron subdivided `levels` times and projected on the sphere (20 x 4^levels
/// faces). Ranges: radius finite and > 0, levels in [0, kMaxIcosphereLevels].
constexpr int kMaxIcosphereLevels = 13;  // 1.3e9 faces; 14 would overflow an int index
Mesh make_icosphere(double radius = 1.0, int levels = 2);

/// Axis-aligned box [min, max] with each face split into n x n quads (two triangles each).
/// Ranges: min and max finite with min < max on every axis, n >= 1.
Mesh make_box(const Eigen::Vector3d& min, const Eigen::Vector3d& max, int n = 4);

/// A flat open grid in the xy-plane, [0,1]^2, n x n quads (two triangles each); n >= 1.
Mesh make_grid(int n = 10);

/// A cactus-like branched shape: the smooth union of a trunk and two arm capsules,
/// meshed as one closed manifold surface. `resolution` is the number of grid cells
/// across the trunk's diameter, in [4, kMaxCactusResolution]. Its branched skeleton is
/// cactus_skeleton().
Mesh make_cactus(int resolution = 12);
/// The mesher's grid holds about 15.5 resolution³ values: 1 GB at 200 (1.9M vertices).
constexpr int kMaxCactusResolution = 200;
Skeleton cactus_skeleton();

}  // namespace skelarap
