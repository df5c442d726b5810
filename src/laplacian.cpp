#include <skelarap/laplacian.h>

#include "detail/argument_checks.h"
#include "detail/large_pages.h"
#include "detail/parallel.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

namespace skelarap {

namespace {

// 2^−ilogb(x) for x > 0, as std::ldexp(1.0, −std::ilogb(x)) gives it: read off the
// exponent bits where x and the result are normal doubles, else from the library.
// (The two library calls were a third of the weights' set-up time at 70k vertices.)
inline double inverse_power_of_two(double x) {
  std::uint64_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  const int biased = static_cast<int>((bits >> 52) & 0x7ff);
  if (biased < 1 || biased > 2045) return std::ldexp(1.0, -std::ilogb(x));  // subnormal, huge, inf, NaN
  const std::uint64_t result_bits = static_cast<std::uint64_t>(2046 - biased) << 52;  // 2^(1023 − (biased − 1023) − 1023)
  double result;
  std::memcpy(&result, &result_bits, sizeof result);
  return result;
}

// The cotangent of the angle at `apex` (see cotangent() below for the why of each step).
// The floor 1e-12 |u| |v| needs its two square roots only when the sine is near it: a
// squared sine clearly above the squared floor (0.5% margin, far beyond round-off)
// returns the same dot / sine as max(sine, floor) would.
inline double cotangent_at(const Eigen::Vector3d& apex, const Eigen::Vector3d& p, const Eigen::Vector3d& q) {
  const double largest = std::max((p - apex).cwiseAbs().maxCoeff(), (q - apex).cwiseAbs().maxCoeff());
  if (!(largest > 0)) return 0;  // both sides of zero length
  const double scale = inverse_power_of_two(largest);
  const Eigen::Vector3d u = (p - apex) * scale, v = (q - apex) * scale;
  const Eigen::Vector3d normal = u.cross(v);
  const double uu = u.squaredNorm(), vv = v.squaredNorm(), cross2 = normal.squaredNorm();
  if (uu > 1e-200 && vv > 1e-200 && cross2 > 1.01e-24 * uu * vv) return u.dot(v) / std::sqrt(cross2);
  const double floor = 1e-12 * std::sqrt(uu) * std::sqrt(vv);
  const double sine = std::max(std::sqrt(cross2), floor);
  if (sine == 0) return 0;  // a corner with a zero-length side: no angle to speak of
  return u.dot(v) / sine;
}

}  // namespace

double cotangent(const Eigen::Vector3d& apex, const Eigen::Vector3d& p, const Eigen::Vector3d& q) {
  // The sides scaled by a power of two to about 1 (exactly, so nothing else changes): the
  // cotangent is scale-free, but |u × v| squared, of the order of the lengths to the
  // fourth, overflowed beyond lengths of 1e77 (the weight came out 0, and plain ARAP on a
  // sphere scaled by 1e80 ended 1% off its shape at unit size) and underflowed below 1e-77.
  // The sine is floored at 1e-12 |u| |v|, so that a degenerate corner gives a large
  // finite weight (clamped later), not an infinite one.
  return cotangent_at(apex, p, q);
}

std::vector<WeightedEdge> edge_weights(const Mesh& mesh, Weighting weighting, int* clamped) {
  // One half weight per face corner (the cotangent of the angle opposite edge k of
  // face f), computed in parallel; then the corners are bucketed by the smaller end of
  // their edge (a counting sort, no comparison sort of all corners) and each small
  // bucket is sorted by the other end and merged into unique edges, sorted by (a, b).
  detail::require_faces_in_range(mesh.F, mesh.V.rows(), "edge_weights");  // (a corner past V: a heap overrun)
  const int faces = static_cast<int>(mesh.F.rows());
  const int n = static_cast<int>(mesh.V.rows());
  const size_t corners = static_cast<size_t>(faces) * 3;
  // The large buffers go on huge pages before their first write (detail/large_pages.h).
  std::vector<double> half;
  if (weighting != Weighting::Uniform) detail::reserve_on_huge_pages(half, corners), half.resize(corners);
  if (weighting != Weighting::Uniform)
    detail::parallel_for_blocks(faces, [&](int lo, int hi) {
      for (int f = lo; f < hi; ++f)
        for (int k = 0; k < 3; ++k) {
          const int i = mesh.F(f, k), j = mesh.F(f, (k + 1) % 3), o = mesh.F(f, (k + 2) % 3);
          half[static_cast<size_t>(f) * 3 + k] = 0.5 * cotangent_at(mesh.V.row(o), mesh.V.row(i), mesh.V.row(j));
        }
    }, 4096, 2048);
  std::vector<int> start(static_cast<size_t>(n) + 1, 0);
  for (int f = 0; f < faces; ++f)
    for (int k = 0; k < 3; ++k) ++start[std::min(mesh.F(f, k), mesh.F(f, (k + 1) % 3)) + 1];
  for (int v = 0; v < n; ++v) start[v + 1] += start[v];
  struct Corner {
    int b;
    double w;
  };
  std::vector<Corner> bucket;
  detail::reserve_on_huge_pages(bucket, corners);
  bucket.resize(corners);
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (int f = 0; f < faces; ++f)
      for (int k = 0; k < 3; ++k) {
        const int i = mesh.F(f, k), j = mesh.F(f, (k + 1) % 3);
        bucket[fill[std::min(i, j)]++] = {std::max(i, j), half.empty() ? 0.0 : half[static_cast<size_t>(f) * 3 + k]};
      }
  }
  std::vector<WeightedEdge> edges;
  detail::reserve_on_huge_pages(edges, corners / 2 + 16);
  int clamp_count = 0;
  for (int a = 0; a < n; ++a) {
    Corner* first = bucket.data() + start[a];
    Corner* last = bucket.data() + start[a + 1];
    // Stable, so that repeated corners of one edge add up in face order.
    if (last - first > 32)
      std::stable_sort(first, last, [](const Corner& x, const Corner& y) { return x.b < y.b; });
    else
      for (Corner* c = first + 1; c < last; ++c)
        for (Corner* d = c; d > first && d[-1].b > d->b; --d) std::swap(d[-1], *d);
    for (Corner* c = first; c < last;) {
      const int b = c->b;
      double sum = 0;
      for (; c < last && c->b == b; ++c) sum += c->w;
      WeightedEdge e{a, b, 1.0};
      if (weighting != Weighting::Uniform) {
        e.weight = std::clamp(sum, kMinCotangentWeight, kMaxCotangentWeight);
        if (e.weight != sum) ++clamp_count;
      }
      edges.push_back(e);
    }
  }
  if (clamped) *clamped = clamp_count;
  return edges;
}

Eigen::SparseMatrix<double> graph_laplacian(int node_count, const std::vector<WeightedEdge>& edges) {
  for (const auto& e : edges) {  // (Eigen asserts on them only in debug builds)
    detail::require_index(e.a, node_count, "graph_laplacian", "an edge has the node", "nodes");
    detail::require_index(e.b, node_count, "graph_laplacian", "an edge has the node", "nodes");
  }
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(edges.size() * 4);
  for (const auto& e : edges) {
    t.emplace_back(e.a, e.a, e.weight);
    t.emplace_back(e.b, e.b, e.weight);
    t.emplace_back(e.a, e.b, -e.weight);
    t.emplace_back(e.b, e.a, -e.weight);
  }
  Eigen::SparseMatrix<double> L(node_count, node_count);
  L.setFromTriplets(t.begin(), t.end());
  return L;
}

}  // namespace skelarap
