#include <skelarap/errors.h>
#include <skelarap/skeleton_extraction.h>

#include "detail/curve_skeleton.h"
#include "detail/nested_parts.h"
#include "detail/ray_caster.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

namespace skelarap {

namespace {

// The curve skeleton as an undirected graph with removable nodes.
struct Graph {
  std::vector<std::set<int>> next;
  std::vector<char> alive;
  int degree(int v) const { return static_cast<int>(next[v].size()); }
  bool is_joint(int v) const { return degree(v) != 2; }
};

// The nodes from `from` along `first` up to the next joint node (or back to `from`
// around a loop), both ends included.
std::vector<int> walk_chain(const Graph& g, int from, int first) {
  std::vector<int> chain{from, first};
  int previous = from, at = first;
  while (!g.is_joint(at) && at != from) {
    const int step = *g.next[at].begin() == previous ? *g.next[at].rbegin() : *g.next[at].begin();
    previous = at, at = step;
    chain.push_back(at);
  }
  return chain;
}

double chain_length(const Eigen::MatrixX3d& P, const std::vector<int>& chain) {
  double length = 0;
  for (size_t k = 1; k < chain.size(); ++k) length += (P.row(chain[k]) - P.row(chain[k - 1])).norm();
  return length;
}

// Removes terminal chains (end node .. branch node) shorter than prune × the branch
// node's radius, repeatedly, shortest first, while a branch node remains (a single
// chain is never pruned away).
void prune_spurs(Graph& g, const CurveSkeleton& c, double prune) {
  if (prune <= 0) return;
  for (;;) {
    double best = -1;
    std::vector<int> best_chain;
    for (int v = 0; v < static_cast<int>(g.next.size()); ++v) {
      if (!g.alive[v] || g.degree(v) != 1) continue;
      const std::vector<int> chain = walk_chain(g, v, *g.next[v].begin());
      const int branch = chain.back();
      if (g.degree(branch) < 3) continue;
      const double length = chain_length(c.points, chain);
      if (length < prune * c.radius[branch] && (best < 0 || length < best)) best = length, best_chain = chain;
    }
    if (best < 0) return;
    for (size_t k = 0; k + 1 < best_chain.size(); ++k) {
      const int v = best_chain[k];
      for (int w : g.next[v]) g.next[w].erase(v);
      g.next[v].clear();
      g.alive[v] = 0;
    }
  }
}

// Douglas–Peucker on chain[lo..hi]: marks the points kept in `keep`.
void douglas_peucker(const Eigen::MatrixX3d& P, const std::vector<int>& chain, size_t lo, size_t hi, double tolerance,
                     std::vector<char>& keep) {
  if (hi <= lo + 1) return;
  const Eigen::Vector3d a = P.row(chain[lo]), b = P.row(chain[hi]);
  const Eigen::Vector3d d = b - a;
  const double dd = d.squaredNorm();
  double worst = -1;
  size_t at = lo;
  for (size_t k = lo + 1; k < hi; ++k) {
    const Eigen::Vector3d p = P.row(chain[k]);
    const double t = dd > 0 ? std::clamp((p - a).dot(d) / dd, 0.0, 1.0) : 0.0;
    const double distance = (p - (a + t * d)).norm();
    if (distance > worst) worst = distance, at = k;
  }
  if (worst <= tolerance) return;
  keep[at] = 1;
  douglas_peucker(P, chain, lo, at, tolerance, keep);
  douglas_peucker(P, chain, at, hi, tolerance, keep);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// Points of the curve outside the surface, moved inside: to the centroid of the
// surface vertices the point stands for when that is inside, else to the middle of
// the inward chord through the nearest surface vertex (along its normal), the centre
// of the local cross section. A point for which neither is inside stays.
void move_points_inside(CurveSkeleton& c, const Mesh& mesh, const detail::RayCaster& surface) {
  Eigen::MatrixX3d outward;  // vertex normals, when first needed
  const double extent = bounding_box_diagonal(mesh.V);
  for (Eigen::Index i = 0; i < c.points.rows(); ++i) {
    if (surface.contains(c.points.row(i).transpose())) continue;
    if (surface.contains(c.centroid.row(i).transpose())) {
      c.points.row(i) = c.centroid.row(i);
      continue;
    }
    if (outward.rows() == 0) {
      outward = signed_volume_gradient(mesh.V, mesh.F);
      if (signed_volume(mesh.V, mesh.F) < 0) outward = -outward;
    }
    Eigen::Index nearest = 0;
    (mesh.V.rowwise() - c.points.row(i)).rowwise().squaredNorm().minCoeff(&nearest);
    const Eigen::Vector3d n = outward.row(nearest).normalized().transpose();
    if (!n.allFinite()) continue;
    const Eigen::Vector3d origin = mesh.V.row(nearest).transpose() - 1e-6 * extent * n;
    const detail::RayHit hit = surface.first_hit(origin, -n);
    const Eigen::Vector3d middle = origin - 0.5 * hit.distance * n;
    if (hit.hit && surface.contains(middle)) c.points.row(i) = middle.transpose();
  }
}

// A few rounds of umbrella smoothing of the chain nodes (degree 2), each move kept
// only if the point stays inside: the points moved inside above make the curve
// jagged, and a jagged chain gives many short bones. Ends and branch nodes stay.
void smooth_chains(CurveSkeleton& c, const detail::RayCaster& surface, int rounds = 3) {
  const int n = static_cast<int>(c.points.rows());
  std::vector<std::vector<int>> next(n);
  for (const Edge& e : c.edges)
    if (e[0] != e[1]) next[e[0]].push_back(e[1]), next[e[1]].push_back(e[0]);
  for (int round = 0; round < rounds; ++round) {
    const Eigen::MatrixX3d before = c.points;
    for (int i = 0; i < n; ++i) {
      if (next[i].size() != 2) continue;
      const Eigen::Vector3d p = (before.row(i) + 0.5 * (before.row(next[i][0]) + before.row(next[i][1]))).transpose() / 2;
      if (surface.contains(p)) c.points.row(i) = p.transpose();
    }
  }
}

}  // namespace

Skeleton simplify_curve_skeleton(const CurveSkeleton& c, const SkeletonExtractionOptions& options) {
  const int n = static_cast<int>(c.points.rows());
  if (n < 2 || c.edges.empty()) throw InvalidInput("curve skeleton: needs at least 2 points and 1 edge");
  if (static_cast<int>(c.radius.size()) != n) throw InvalidInput("curve skeleton: one radius per point expected");
  if (!c.points.allFinite()) throw InvalidInput("curve skeleton: a point is not finite");
  if (!(options.simplify >= 0)) throw InvalidInput("skeleton extraction: simplify must be >= 0, got " + std::to_string(options.simplify));
  if (!(options.prune >= 0)) throw InvalidInput("skeleton extraction: prune must be >= 0, got " + std::to_string(options.prune));
  Graph g{std::vector<std::set<int>>(n), std::vector<char>(n, 0)};
  for (const Edge& e : c.edges) {
    if (e[0] < 0 || e[0] >= n || e[1] < 0 || e[1] >= n)
      throw InvalidInput("curve skeleton: edge [" + std::to_string(e[0]) + ", " + std::to_string(e[1]) + "] out of range");
    if (e[0] == e[1]) continue;
    g.next[e[0]].insert(e[1]), g.next[e[1]].insert(e[0]);
    g.alive[e[0]] = g.alive[e[1]] = 1;
  }
  prune_spurs(g, c, options.prune);
  const double extent = bounding_box_diagonal(c.points);

  // Chains between joint nodes; loops without any joint node are cut at their first
  // node (and their farthest point, below, so that a loop is at least 2 bones).
  Skeleton s;
  std::map<int, int> joint_of;  // curve node -> joint index
  std::vector<Eigen::Vector3d> joints;
  auto joint = [&](int v) {
    const auto [it, fresh] = joint_of.emplace(v, static_cast<int>(joints.size()));
    if (fresh) joints.push_back(c.points.row(v).transpose());
    return it->second;
  };
  std::set<std::pair<int, int>> walked;  // directed first steps of the chains done
  auto add_chain = [&](const std::vector<int>& chain) {
    std::vector<double> radii;
    for (int v : chain) radii.push_back(c.radius[v]);
    std::vector<char> keep(chain.size(), 0);
    keep.front() = keep.back() = 1;
    size_t split = chain.size() - 1;
    if (chain.front() == chain.back()) {  // a loop: also keep its farthest point
      double far = -1;
      for (size_t k = 1; k + 1 < chain.size(); ++k) {
        const double d = (c.points.row(chain[k]) - c.points.row(chain[0])).norm();
        if (d > far) far = d, split = k;
      }
      keep[split] = 1;
    }
    const double tolerance = options.simplify * median(radii);
    douglas_peucker(c.points, chain, 0, split, tolerance, keep);
    douglas_peucker(c.points, chain, split, chain.size() - 1, tolerance, keep);
    int previous = -1;
    std::vector<int> emitted;
    for (size_t k = 0; k < chain.size(); ++k) {
      if (!keep[k]) continue;
      // A kept interior point on top of one already in the chain adds no joint: the
      // flow can merge points, and points moved inside along the same chord coincide
      // (keeping them would fold the chain back on itself).
      const auto coincides = [&](int j) { return (c.points.row(chain[k]).transpose() - joints[j]).norm() <= 1e-9 * extent; };
      if (k > 0 && k + 1 < chain.size() && std::any_of(emitted.begin(), emitted.end(), coincides)) continue;
      const int j = joint(chain[k]);
      emitted.push_back(j);
      if (previous >= 0 && previous != j) s.bones.push_back({previous, j});
      previous = j;
    }
  };
  for (int pass = 0; pass < 2; ++pass)
    for (int v = 0; v < n; ++v) {
      if (!g.alive[v] || g.next[v].empty() || (pass == 0 && !g.is_joint(v))) continue;
      for (int w : g.next[v]) {
        if (walked.count({v, w})) continue;
        const std::vector<int> chain = walk_chain(g, v, w);
        walked.insert({v, w});
        walked.insert({chain.back(), chain[chain.size() - 2]});
        for (size_t k = 1; k + 1 < chain.size(); ++k)  // the interior steps, both ways
          walked.insert({chain[k], chain[k + 1]}), walked.insert({chain[k], chain[k - 1]});
        add_chain(chain);
      }
    }
  // Joints at one place are one: two copies of one shell (a doubled export) flow to two
  // curves on top of each other, whose skeleton every reader then refused ("bone 1
  // duplicates bone 0", after joining the coincident joints) though extract-skeleton
  // wrote it without a word.
  std::vector<int> merged_into(joints.size());
  std::vector<Eigen::Vector3d> kept;
  for (size_t j = 0; j < joints.size(); ++j) {
    merged_into[j] = static_cast<int>(kept.size());
    for (size_t k = 0; k < kept.size(); ++k)
      if ((kept[k] - joints[j]).norm() <= 1e-9 * extent) {
        merged_into[j] = static_cast<int>(k);
        break;
      }
    if (merged_into[j] == static_cast<int>(kept.size())) kept.push_back(joints[j]);
  }
  // Drop repeated bones (two chains between the same pair of joints kept straight).
  std::set<std::pair<int, int>> seen;
  std::vector<Edge> bones;
  for (const Edge& bone : s.bones) {
    const Edge b{merged_into[static_cast<size_t>(bone[0])], merged_into[static_cast<size_t>(bone[1])]};
    if (b[0] != b[1] && seen.insert({std::min(b[0], b[1]), std::max(b[0], b[1])}).second) bones.push_back(b);
  }
  s.bones = bones;
  s.joints.resize(static_cast<Eigen::Index>(kept.size()), 3);
  for (size_t j = 0; j < kept.size(); ++j) s.joints.row(static_cast<Eigen::Index>(j)) = kept[j].transpose();
  validate_skeleton(s, "extracted skeleton");
  return s;
}

bool skeleton_extraction_available() { return detail::have_curve_skeleton(); }

CurveSkeleton curve_skeleton(const Mesh& mesh, const FlowProgress& progress) {
  validate_deformable_mesh(mesh, "mesh");
  const MeshDiagnostics d = diagnose_mesh(mesh);
  if (!d.closed || !d.manifold) {
    std::ostringstream why;
    why << "skeleton extraction needs a closed, manifold triangle mesh; this one has " << d.boundary_loops
        << " boundary loops, " << d.non_manifold_edges << " non-manifold edges and " << d.non_manifold_vertices
        << " non-manifold vertices";
    if (d.duplicate_faces > 0) why << " (" << d.duplicate_faces << " duplicate faces: remove them)";
    // The first of them by name, as `skelarap info` gives it (the count alone named none).
    for (const std::string& problem : d.problems)
      if (problem.find("non-manifold") != std::string::npos || problem.find("boundary") != std::string::npos) {
        why << "; " << problem;
        break;
      }
    why << " (give a skeleton with -s SKELETON.json instead)";
    throw MeshError(why.str());
  }
  // A part whose faces are turned the other way: CGAL refused its first face as "cannot be
  // added to a manifold surface"; name the edge where the orientation flips instead.
  if (d.inconsistently_oriented_edges > 0) require_closed(mesh, "skeleton extraction");
  // Several solids: each flows on its own, in its own frame. Together, the box of all of
  // them set the flow's scale: a speck of 1e-3 a thousand units from the capsule
  // coarsened the capsule to 11 vertices and gave a bone 0.025 long. Parts enclosing less
  // than 1e-3 of the largest's volume (specks, an exporter's stray shell) get no bones, nor
  // do parts inside the others' solid (an eye in a head: detail/nested_parts.h), which the
  // correlation leaves out of its rays (each eye had a stub bone, its point fanned to the
  // head's surface around it), nor cavities, which are the solid's own wall (a hollow
  // capsule's inner wall flowed as a solid and gave a second bone along the first).
  {
    const detail::NestedParts nesting = detail::nested_parts(mesh);
    const std::vector<Eigen::MatrixX3i>& solids = nesting.faces;
    if (nesting.several()) {
      std::vector<double> volumes;
      for (const Eigen::MatrixX3i& F : solids) volumes.push_back(std::abs(signed_volume(mesh.V, F)));
      const double largest = *std::max_element(volumes.begin(), volumes.end());
      // A solid with its own vertices only (not a copy of all of them per solid).
      std::vector<int> renumbered(static_cast<size_t>(mesh.vertex_count()), -1);
      const auto solid = [&](const Eigen::MatrixX3i& F) {
        std::vector<int> used;
        Mesh part{Eigen::MatrixX3d(0, 3), F};
        for (Eigen::Index f = 0; f < F.rows(); ++f)
          for (int c = 0; c < 3; ++c) {
            int& r = renumbered[static_cast<size_t>(F(f, c))];
            if (r < 0) r = static_cast<int>(used.size()), used.push_back(F(f, c));
            part.F(f, c) = r;
          }
        part.V.resize(static_cast<Eigen::Index>(used.size()), 3);
        for (size_t k = 0; k < used.size(); ++k) part.V.row(static_cast<Eigen::Index>(k)) = mesh.V.row(used[k]);
        for (int v : used) renumbered[static_cast<size_t>(v)] = -1;
        return part;
      };
      CurveSkeleton all;
      all.points.resize(0, 3), all.centroid.resize(0, 3);
      for (size_t k = 0; k < solids.size(); ++k) {
        if (!(volumes[k] >= 1e-3 * largest) || nesting.inner[k] || nesting.inward[k]) continue;
        const CurveSkeleton part = curve_skeleton(solid(solids[k]), progress);  // (one solid: the path below)
        const Eigen::Index at = all.points.rows();
        all.points.conservativeResize(at + part.points.rows(), 3);
        all.points.bottomRows(part.points.rows()) = part.points;
        all.centroid.conservativeResize(at + part.centroid.rows(), 3);
        all.centroid.bottomRows(part.centroid.rows()) = part.centroid;
        all.radius.insert(all.radius.end(), part.radius.begin(), part.radius.end());
        for (const Edge& e : part.edges) all.edges.push_back({e[0] + static_cast<int>(at), e[1] + static_cast<int>(at)});
        all.flow_vertices += part.flow_vertices;
        all.surface_vertices += part.surface_vertices;
      }
      return all;
    }
  }
  // The flow runs on the surface alone, in a frame near the origin and of unit size:
  // vertices no face uses are left out (an exporter's stray vertex at 1000 made the
  // bounding box, and so the flow's edge length, hundreds of times too large: a
  // skeleton of one bone 2e-4 long on the cactus, without a word); a mesh whose centre
  // is farther from the origin than its diagonal is moved to it (CGAL's flow lost its
  // precision there: the cactus 1e4 from the origin gave 12 joints instead of 9, 1e9
  // from it the flow did not end); one smaller than 2^-8 or larger than 2^16 (its
  // diagonal) is scaled by a power of two into [1, 2), which loses no bit (the flow's
  // absolute tolerances: the cactus scaled by 1e-5 gave 8 joints, one of its arms
  // lost). Meshes within these bounds run as they are, bit for bit; the curve comes
  // back in the mesh's coordinates.
  std::vector<int> local_index(static_cast<size_t>(mesh.vertex_count()), -1);
  Mesh local;
  {
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
      for (int k = 0; k < 3; ++k) local_index[mesh.F(f, k)] = 0;
    int used = 0;  // in the mesh's order: a mesh without stray vertices is itself
    for (int& i : local_index)
      if (i == 0) i = used++;
    local.V.resize(used, 3);
    for (int v = 0; v < mesh.vertex_count(); ++v)
      if (local_index[v] >= 0) local.V.row(local_index[v]) = mesh.V.row(v);
    local.F.resize(mesh.F.rows(), 3);
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
      for (int k = 0; k < 3; ++k) local.F(f, k) = local_index[mesh.F(f, k)];
  }
  Eigen::RowVector3d offset = Eigen::RowVector3d::Zero();
  double scale = 1;
  if (local.V.rows() > 0) {
    const Eigen::RowVector3d centre = 0.5 * local.V.colwise().minCoeff() + 0.5 * local.V.colwise().maxCoeff();
    const double size = bounding_box_diagonal(local.V);
    if (centre.norm() > size) offset = centre;
    if (size > 0 && std::isfinite(size) && (size < std::ldexp(1.0, -8) || size > std::ldexp(1.0, 16))) {
      int exponent = 0;
      std::frexp(size, &exponent);  // size = m 2^exponent, m in [0.5, 1)
      scale = std::ldexp(1.0, 1 - exponent);
    }
    if (offset != Eigen::RowVector3d::Zero()) local.V.rowwise() -= offset;
    if (scale != 1) local.V *= scale;
  }
  // A surface without inside (a double-sided triangle, a flattened shape) has no medial
  // axis, and CGAL's inside test loops forever looking for a ray that sees an inside.
  const double diagonal = bounding_box_diagonal(local.V);
  if (!(std::abs(signed_volume(local.V, local.F)) > 1e-12 * diagonal * diagonal * diagonal)) {
    std::ostringstream why;
    why << "skeleton extraction needs a surface that encloses a volume; this one encloses " << d.volume
        << ", next to nothing for its bounding box's diagonal of " << diagonal / scale;
    if (d.degenerate_faces > 0) why << " (flat or collapsed: " << d.degenerate_faces << " zero-area faces)";
    else why << " (flat, or a vertex far from the rest?)";
    why << "; give a skeleton with -s SKELETON.json instead";
    throw MeshError(why.str());
  }
  // Inside out (every face turned inward): the flow ran the wrong way and gave a bone a
  // third of the capsule's length, kept without a word. A skeleton has no orientation, so
  // the flow runs on the surface turned outward.
  if (signed_volume(local.V, local.F) < 0) local.F.col(1).swap(local.F.col(2));
  CurveSkeleton curve = detail::mean_curvature_flow_skeleton(local, progress);
  const detail::RayCaster surface(local);  // one scene for both inside tests
  move_points_inside(curve, local, surface);
  smooth_chains(curve, surface);
  curve.surface_vertices = static_cast<int>(local.V.rows());
  if (scale != 1) {
    curve.points /= scale;
    curve.centroid /= scale;
    for (double& r : curve.radius) r /= scale;
  }
  if (offset != Eigen::RowVector3d::Zero()) curve.points.rowwise() += offset, curve.centroid.rowwise() += offset;
  return curve;
}

Skeleton extract_skeleton(const Mesh& mesh, const SkeletonExtractionOptions& options) {
  Skeleton skeleton = simplify_curve_skeleton(curve_skeleton(mesh, options.progress), options);
  skeleton.source = "extracted skeleton";
  return skeleton;
}

Skeleton load_or_extract_skeleton(const std::string& spec, const Mesh& mesh, const SkeletonExtractionOptions& options) {
  if (spec == "rig")
    throw InvalidInput("-s rig takes the skeleton of the mesh file's rig, which is not at hand here (a file named rig: "
                       "./rig; in Python: rig_skeleton(read_mesh(path)))");
  return spec == "auto" ? extract_skeleton(mesh, options) : read_skeleton(spec);
}

Skeleton load_or_extract_skeleton(const std::string& spec, const MeshFile& file, const SkeletonExtractionOptions& options) {
  if (spec == "rig") return rig_skeleton(file);
  try {
    return load_or_extract_skeleton(spec, file.mesh, options);
  } catch (const MeshError& e) {  // the mesh cannot be extracted from (open, flat, ...): say which
    if (file.source.empty()) throw;
    throw MeshError(file.source.string() + ": " + e.what());
  }
}

std::string skeleton_spec_file(const std::string& spec) { return spec == "auto" || spec == "rig" ? "" : spec; }

std::string skeleton_json(const Skeleton& skeleton) {
  // What parse_skeleton would refuse is not written: a NaN joint came out as null, a bone
  // past the joints as it was, in a file that did not read back.
  validate_skeleton(skeleton, "cannot write " + skeleton.source);
  nlohmann::json j;
  j["joints"] = nlohmann::json::array();
  for (Eigen::Index i = 0; i < skeleton.joints.rows(); ++i)
    j["joints"].push_back({skeleton.joints(i, 0), skeleton.joints(i, 1), skeleton.joints(i, 2)});
  j["bones"] = nlohmann::json::array();
  for (const Edge& b : skeleton.bones) j["bones"].push_back({b[0], b[1]});
  return j.dump() + "\n";
}

}  // namespace skelarap
