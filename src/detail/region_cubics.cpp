#include "detail/region_cubics.h"

#include "detail/parallel.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace skelarap::detail {

namespace {
// Work items small enough that the two threads share them evenly (the face items come
// first, the dot items after them, in one pass).
constexpr int kFaceBlock = 1024;    // faces per work item of the face pass
constexpr int kRowBlock = 512;      // rows per work item of the dot pass
constexpr int kParallelRows = 1024;  // fewer rows run serially
constexpr int kSerialFaces = 8192;   // fewer faces (and fans) run serially

Eigen::Map<const Eigen::Vector3d> vec(const Row4& r) { return Eigen::Map<const Eigen::Vector3d>(r.v); }
}  // namespace

void RegionCubics::set_up(const VolumeRegions& regions, const Eigen::MatrixX3i& F, int vertices, int apex_row,
                          const VolumeFrame& frame, int max_cubic_regions) {
  const int B = regions_ = regions.count;
  frame_ = frame;
  n_ = vertices;
  apex_row_ = std::max(apex_row, vertices);
  rows_ = apex_row_ + regions.loop_count();
  loop_begin_ = regions.loop_begin.empty() ? std::vector<int>{0} : regions.loop_begin;
  loop_vertex_ = regions.loop_vertex;

  // The faces, then the closing fans (v, u, apex), grouped by region.
  face_begin_.assign(B + 1, 0);
  for (Eigen::Index f = 0; f < F.rows(); ++f) ++face_begin_[regions.face_region[f] + 1];
  for (const auto& e : regions.fan_edges) ++face_begin_[e.region + 1];
  for (int r = 0; r < B; ++r) face_begin_[r + 1] += face_begin_[r];
  const int faces = face_begin_[B];
  f0_.resize(faces), f1_.resize(faces), f2_.resize(faces);
  std::vector<int> next(face_begin_.begin(), face_begin_.end() - 1);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int at = next[regions.face_region[f]]++;
    f0_[at] = F(f, 0), f1_[at] = F(f, 1), f2_[at] = F(f, 2);
  }
  for (const auto& e : regions.fan_edges) {
    const int at = next[e.region]++;
    f0_[at] = e.v, f1_[at] = e.u, f2_[at] = apex_row_ + e.loop;
  }

  // Each region's support (its rows in increasing order: the apexes last) and corners.
  support_.clear(), corner_rows_.clear();
  support_begin_.assign(1, 0), corner_begin_.assign(1, 0);
  std::vector<int> position(static_cast<size_t>(rows_), -1);  // row → its index in support_ (current region)
  for (int r = 0; r < B; ++r) {
    const size_t first = support_.size();
    for (int f = face_begin_[r]; f < face_begin_[r + 1]; ++f)
      for (int v : {f0_[f], f1_[f], f2_[f]})
        if (position[v] < 0) position[v] = 0, support_.push_back(v);
    std::sort(support_.begin() + static_cast<long>(first), support_.end());
    std::vector<int> corners_of(support_.size() - first, 0);
    for (size_t s = first; s < support_.size(); ++s) position[support_[s]] = static_cast<int>(s);
    for (int f = face_begin_[r]; f < face_begin_[r + 1]; ++f)
      for (int v : {f0_[f], f1_[f], f2_[f]}) ++corners_of[position[v] - first];
    for (int c : corners_of) corner_begin_.push_back(corner_begin_.back() + c);
    corner_rows_.resize(2 * static_cast<size_t>(corner_begin_.back()));
    std::vector<int> fill(corner_begin_.begin() + static_cast<long>(first), corner_begin_.end() - 1);
    for (int f = face_begin_[r]; f < face_begin_[r + 1]; ++f) {
      const int a = f0_[f], b = f1_[f], c = f2_[f];  // ∇_a = b × c, ∇_b = c × a, ∇_c = a × b
      for (auto [at, u, v] : {std::array<int, 3>{a, b, c}, std::array<int, 3>{b, c, a}, std::array<int, 3>{c, a, b}}) {
        const int corner = fill[position[at] - first]++;
        corner_rows_[2 * corner] = u, corner_rows_[2 * corner + 1] = v;
      }
    }
    for (size_t s = first; s < support_.size(); ++s) position[support_[s]] = -1;
    support_begin_.push_back(static_cast<int>(support_.size()));
  }

  direct_ = B > max_cubic_regions;
  pair_k_.clear(), pair_l_.clear(), triple_k_.clear(), triple_l_.clear(), triple_m_.clear();
  for (int k = 0; k < (direct_ ? 0 : B); ++k)
    for (int l = k; l < B; ++l) {
      pair_k_.push_back(k), pair_l_.push_back(l);
      for (int m = l; m < B; ++m) triple_k_.push_back(k), triple_l_.push_back(l), triple_m_.push_back(m);
    }
  pairs_ = static_cast<int>(pair_k_.size());
  triples_ = static_cast<int>(triple_k_.size());

  // The cubics' passes: faces (c, g) and support rows (H); the direct mode's: support rows.
  face_items_.clear(), dot_items_.clear(), direct_items_.clear();
  for (int r = 0; r < B; ++r) {
    for (int lo = support_begin_[r]; direct_ && lo < support_begin_[r + 1]; lo += kRowBlock)
      direct_items_.push_back({r, 0, B, lo, std::min(lo + kRowBlock, support_begin_[r + 1])});
    for (int first = 0; !direct_ && first < B; first += kMaxFaceDirections)
      for (int lo = face_begin_[r]; lo < face_begin_[r + 1]; lo += kFaceBlock)
        face_items_.push_back({r, first, std::min(kMaxFaceDirections, B - first), lo, std::min(lo + kFaceBlock, face_begin_[r + 1])});
    for (int first = 0; first < pairs_; first += kMaxGatheredDots)  // (no pairs in the direct mode)
      for (int lo = support_begin_[r]; lo < support_begin_[r + 1]; lo += kRowBlock)
        dot_items_.push_back({r, first, std::min(kMaxGatheredDots, pairs_ - first), lo, std::min(lo + kRowBlock, support_begin_[r + 1])});
  }
  direct_sums_.assign(direct_items_.size() * (1 + static_cast<size_t>(B)), 0);
  face_sums_.assign(face_items_.size() * (1 + kMaxFaceDirections), 0);
  dot_sums_.assign(dot_items_.size() * kMaxGatheredDots, 0);
  fields_.assign(support_.size() * static_cast<size_t>(pairs_), Row4{});
  positions_.assign(static_cast<size_t>(rows_), Row4{});
  trial_.assign(direct_ ? static_cast<size_t>(rows_) : 0, Row4{});
  gradient_rows_.assign(static_cast<size_t>(rows_), Row4{});
  // One block per kind for all directions, on huge pages: with many bones they are the
  // largest buffers (44 directions on the 43k-vertex armadillo: 61 MB in double
  // precision, 30 MB as the direct mode's floats; 15,000 page faults of ~10 µs as
  // separate blocks, see detail/large_pages.h).
  const size_t block = static_cast<size_t>(rows_);
  direction_block_.assign(direct_ ? 0 : B * block, Row4{});
  rotated_block_.assign(direct_ ? 0 : B * block, Row4{});
  interleaved_.assign(direct_ ? B * block : 0, Row4f{});
  rotated_pointers_.resize(B), direction_pointers_.resize(B);
  for (int k = 0; k < B; ++k) {
    direction_pointers_[k] = direct_ ? nullptr : direction_block_.data() + k * block;
    rotated_pointers_[k] = direct_ ? nullptr : rotated_block_.data() + k * block;
  }
  trial_mu_.setConstant(direct_ ? B : 0, std::numeric_limits<double>::quiet_NaN());
  direction_scale_.setOnes(direct_ ? B : 0);
  scaled_mu_.setZero(direct_ ? B : 0);
  support_gradient_.assign(support_.size(), Row4{});
  constant_.setZero(B);
  slope_.setZero(B, B);
  quadratic_.assign(static_cast<size_t>(B) * pairs_, 0);
  cubic_.assign(static_cast<size_t>(B) * triples_, 0);
  cubic_terms_.assign(static_cast<size_t>(B) * B * pairs_, 0);
}

void RegionCubics::pack_positions(const Eigen::MatrixX3d& X, Row4* rows) const {
  parallel_for_blocks(n_, [&](int lo, int hi) { pack_rows(X, lo, hi, frame_, rows); }, kParallelRows, 1024);
  set_apexes(rows);
}

void RegionCubics::pack_direction(const Eigen::MatrixX3d& D, bool rotated, Row4* rows) const {
  parallel_for_blocks(n_, [&](int lo, int hi) { pack_rows(D, lo, hi, rotated, rows); }, kParallelRows, 1024);
  set_apexes(rows);
}

void RegionCubics::set_apexes(Row4* rows) const {
  for (size_t l = 0; l + 1 < loop_begin_.size(); ++l) {
    Row4 apex{{0, 0, 0, 0}};
    for (int k = loop_begin_[l]; k < loop_begin_[l + 1]; ++k)
      for (int c = 0; c < 4; ++c) apex.v[c] += rows[loop_vertex_[k]].v[c];
    for (double& c : apex.v) c /= loop_begin_[l + 1] - loop_begin_[l];
    rows[apex_row_ + l] = apex;
  }
}

void RegionCubics::gradients(const Eigen::MatrixX3d& Y) {
  pack_positions(Y, gradient_rows_.data());
  const Row4* y = gradient_rows_.data();
  const int zero = 0;
  parallel_for_blocks(static_cast<int>(support_.size()), [&](int lo, int hi) {
    pair_cross_sums(corner_begin_.data(), corner_rows_.data(), lo, hi, &y, &zero, &zero, 1, support_gradient_.data(), 1);
  }, kParallelRows, 1024);
}

void RegionCubics::gradient(int r, Eigen::MatrixX3d& g) const {
  g.setZero();
  add_gradient(r, 1, g);
}

void RegionCubics::weighted_gradient(const Eigen::VectorXd& w, Eigen::MatrixX3d& g) const {
  g.setZero();
  for (int r = 0; r < regions_; ++r)
    if (w[r] != 0) add_gradient(r, w[r], g);
}

void RegionCubics::add_gradient(int r, double weight, Eigen::MatrixX3d& g) const {
  // Q(Y, Y) = ∇vol_r(Y) on the vertex rows; the apexes' (each region's last support
  // rows) spread over their loops.
  for (int s = support_begin_[r]; s < support_begin_[r + 1]; ++s) {
    const Eigen::RowVector3d q = weight * vec(support_gradient_[s]).transpose();
    const int row = support_[s];
    if (row < n_) {
      g.row(row) += q;
      continue;
    }
    const int l = row - apex_row_, size = loop_begin_[l + 1] - loop_begin_[l];
    for (int k = loop_begin_[l]; k < loop_begin_[l + 1]; ++k) g.row(loop_vertex_[k]) += q / size;
  }
}

void RegionCubics::set_directions(const std::vector<Eigen::MatrixX3d>& D) {
  const int B = regions_;
  if (direct_) {
    // Interleaved, in single precision, each direction over its power-of-two scale; an
    // apex row is the mean of its loop's rows (only the slopes read it: evaluate() takes
    // the apexes of y from y's own loop rows).
    for (int k = 0; k < B; ++k) {
      const double largest = D[k].topRows(n_).cwiseAbs().maxCoeff();
      direction_scale_[k] = largest > 0 && std::isfinite(largest) ? std::ldexp(1.0, std::ilogb(largest) + 1) : 1.0;
    }
    parallel_for_blocks(n_, [&](int lo, int hi) {
      for (int i = lo; i < hi; ++i)
        for (int k = 0; k < B; ++k) {
          Row4f& to = interleaved_[static_cast<size_t>(i) * B + k];
          for (int c = 0; c < 3; ++c) to.v[c] = static_cast<float>(D[k](i, c) / direction_scale_[k]);
          to.v[3] = 0;
        }
    }, kParallelRows, 256);
    for (size_t l = 0; l + 1 < loop_begin_.size(); ++l)
      for (int k = 0; k < B; ++k) {
        double apex[3] = {0, 0, 0};
        for (int j = loop_begin_[l]; j < loop_begin_[l + 1]; ++j)
          for (int c = 0; c < 3; ++c) apex[c] += D[k](loop_vertex_[j], c);
        Row4f& to = interleaved_[static_cast<size_t>(apex_row_ + l) * B + k];
        const double size = loop_begin_[l + 1] - loop_begin_[l];
        for (int c = 0; c < 3; ++c) to.v[c] = static_cast<float>(apex[c] / size / direction_scale_[k]);
        to.v[3] = 0;
      }
    trial_mu_.setConstant(std::numeric_limits<double>::quiet_NaN());  // trial_ is of the old directions
    return;  // no fields: evaluate() works from the positions and directions
  }
  for (int k = 0; k < B; ++k) {
    pack_direction(D[k], false, direction_block_.data() + k * static_cast<size_t>(rows_));
    pack_direction(D[k], true, rotated_block_.data() + k * static_cast<size_t>(rows_));
  }
  // The fields Q_r(D_k, D_l) at every support row.
  parallel_for_blocks(static_cast<int>(support_.size()), [&](int lo, int hi) {
    for (int first = 0; first < pairs_; first += kMaxGatheredDots)
      pair_cross_sums(corner_begin_.data(), corner_rows_.data(), lo, hi, direction_pointers_.data(), &pair_k_[first],
                      &pair_l_[first], std::min(kMaxGatheredDots, pairs_ - first), fields_.data() + first, pairs_);
  }, kParallelRows, 256);
  // D_m·Q_r(D_k, D_l) for every region, direction and pair (each region on one thread;
  // serially on small meshes, where starting the threads costs more).
  const int serial_below = static_cast<int>(support_.size()) < kSerialFaces ? std::numeric_limits<int>::max() : 2;
  parallel_for_blocks(B, [&](int r0, int r1) {
    for (int r = r0; r < r1; ++r)
      for (int m = 0; m < B; ++m)
        for (int first = 0; first < pairs_; first += kMaxGatheredDots)
          gathered_row_dots(direction_pointers_[m], support_.data(), fields_.data() + first, pairs_,
                            std::min(kMaxGatheredDots, pairs_ - first), support_begin_[r], support_begin_[r + 1],
                            &cubic_terms_[(static_cast<size_t>(r) * B + m) * pairs_ + first]);
  }, serial_below, 1);
  // T_klm = ⅓ D_m·Q(D_k, D_l), symmetric in k, l, m: the mean of its three forms, times
  // the number of orderings of (k, l, m).
  for (int r = 0; r < B; ++r)
    for (int t = 0; t < triples_; ++t) {
      const int k = triple_k_[t], l = triple_l_[t], m = triple_m_[t];
      auto term = [&](int dotted, int a, int b) { return cubic_terms_[(static_cast<size_t>(r) * B + dotted) * pairs_ + pair_index(a, b)]; };
      const double value = (term(m, k, l) + term(l, k, m) + term(k, l, m)) / 9;
      const int orderings = k == m ? 1 : (k == l || l == m) ? 3 : 6;
      cubic_[static_cast<size_t>(t) * B + r] = orderings * value;
    }
}

void RegionCubics::set_positions(const Eigen::MatrixX3d& X, bool packed) {
  if (packed) {
    set_apexes(positions_.data());
  } else {
    pack_positions(X, positions_.data());
  }
  if (direct_) {
    trial_mu_.setConstant(std::numeric_limits<double>::quiet_NaN());  // trial_ is of the old positions
    return;  // evaluate() works from the positions
  }
  // The face items (c, g), then the dot items (H), in one parallel pass; serially below
  // two blocks of faces, as the global constraint's face pass (the threads' start-up
  // cost more than the pass at 434 vertices).
  constexpr int stride = 1 + kMaxFaceDirections;
  const int face_items = static_cast<int>(face_items_.size());
  const int dot_items = static_cast<int>(dot_items_.size());
  const int serial_below = face_begin_.back() < kSerialFaces ? std::numeric_limits<int>::max() : 2;
  parallel_for_blocks(face_items + dot_items, [&](int i0, int i1) {
    for (int i = i0; i < i1; ++i) {
      if (i < face_items) {
        const Item& it = face_items_[i];
        face_volume_terms_multi(f0_.data(), f1_.data(), f2_.data(), it.lo, it.hi, positions_.data(),
                                rotated_pointers_.data() + it.first, it.count, &face_sums_[static_cast<size_t>(i) * stride]);
      } else {
        const Item& it = dot_items_[i - face_items];
        gathered_row_dots(positions_.data(), support_.data(), fields_.data() + it.first, pairs_, it.count, it.lo, it.hi,
                          &dot_sums_[static_cast<size_t>(i - face_items) * kMaxGatheredDots]);
      }
    }
  }, serial_below, 1);
  constant_.setZero();
  slope_.setZero();
  for (size_t i = 0; i < face_items_.size(); ++i) {
    const Item& it = face_items_[i];
    const double* sums = &face_sums_[i * stride];
    if (it.first == 0) constant_[it.region] += sums[0] / 6;  // (every group of directions sums the volume)
    for (int q = 0; q < it.count; ++q) slope_(it.region, it.first + q) += sums[1 + q] / 6;
  }
  std::fill(quadratic_.begin(), quadratic_.end(), 0.0);
  for (size_t i = 0; i < dot_items_.size(); ++i) {
    const Item& it = dot_items_[i];
    for (int q = 0; q < it.count; ++q) {
      const int p = it.first + q;
      quadratic_[static_cast<size_t>(p) * regions_ + it.region] += (pair_k_[p] == pair_l_[p] ? 1 : 2) * dot_sums_[i * kMaxGatheredDots + q];
    }
  }
}

void RegionCubics::evaluate(const Eigen::VectorXd& mu, const Eigen::VectorXd& target, Eigen::VectorXd& residual,
                            Eigen::MatrixXd* jacobian) {
  ++evaluations_;
  const int B = regions_;
  if (direct_) {
    combine(mu);
    // Then each region's gradient at its support rows, dotted with y (3 vol, by Euler's
    // identity) and, for the Jacobian, with every direction, block by block of its rows.
    const int stride = 1 + B, slopes = jacobian ? B : 0;
    const int serial_below = static_cast<int>(support_.size()) < kSerialFaces ? std::numeric_limits<int>::max() : 2;
    parallel_for_blocks(static_cast<int>(direct_items_.size()), [&](int i0, int i1) {
      for (int i = i0; i < i1; ++i) {
        const Item& it = direct_items_[i];
        region_gradient_dots(corner_begin_.data(), corner_rows_.data(), support_.data(), it.lo, it.hi, trial_.data(),
                             interleaved_.data(), B, slopes, &direct_sums_[static_cast<size_t>(i) * stride]);
      }
    }, serial_below, 1);
    residual = -target;
    if (jacobian) jacobian->setZero();
    for (size_t i = 0; i < direct_items_.size(); ++i) {
      const double* sums = &direct_sums_[i * stride];
      const int r = direct_items_[i].region;
      residual[r] += sums[0] / 18;
      for (int k = 0; k < slopes; ++k) (*jacobian)(r, k) += sums[1 + k] / 6 * direction_scale_[k];
    }
    return;
  }
  // Each monomial w μ_k μ_l (μ_m) adds w μ_l (μ_m) to ∂/∂μ_k and likewise for the other
  // factors, which also holds for repeated indices. The coefficients are stored term by
  // term with the regions contiguous, so each monomial updates whole columns of the
  // Jacobian (loops over the regions that vectorize; by region and term, the updates
  // of one entry formed a chain of dependent additions: 16% of a per-bone solve's time
  // on the cactus's 9 bones).
  residual.noalias() = slope_ * mu;
  residual += constant_ - target;
  if (jacobian) *jacobian = slope_;
  double* value = residual.data();
  const auto add = [B](double* to, const double* w, double factor) {
    for (int r = 0; r < B; ++r) to[r] += factor * w[r];
  };
  for (int p = 0; p < pairs_; ++p) {
    const int k = pair_k_[p], l = pair_l_[p];
    const double* w = &quadratic_[static_cast<size_t>(p) * B];
    add(value, w, mu[k] * mu[l]);
    if (!jacobian) continue;
    add(jacobian->col(k).data(), w, mu[l]);
    add(jacobian->col(l).data(), w, mu[k]);
  }
  for (int t = 0; t < triples_; ++t) {
    const int k = triple_k_[t], l = triple_l_[t], m = triple_m_[t];
    const double* w = &cubic_[static_cast<size_t>(t) * B];
    add(value, w, mu[k] * mu[l] * mu[m]);
    if (!jacobian) continue;
    add(jacobian->col(k).data(), w, mu[l] * mu[m]);
    add(jacobian->col(l).data(), w, mu[k] * mu[m]);
    add(jacobian->col(m).data(), w, mu[k] * mu[l]);
  }
}

void RegionCubics::combine(const Eigen::VectorXd& mu) {
  if (mu == trial_mu_) return;  // (NaN, the mark of a stale trial_, equals nothing)
  // The vertex rows, then the apexes as their loops' means (as set_positions takes
  // them), so that the fans close on the rows the caller gets.
  scaled_mu_ = mu.cwiseProduct(direction_scale_);
  parallel_for_blocks(n_, [&](int lo, int hi) {
    combine_rows(positions_.data(), interleaved_.data(), scaled_mu_.data(), regions_, lo, hi, trial_.data());
  }, kParallelRows, 1024);
  set_apexes(trial_.data());
  trial_mu_ = mu;
}

void RegionCubics::combined_positions(const Eigen::VectorXd& mu, Eigen::MatrixX3d& X) {
  if (!direct_) return;
  combine(mu);
  const double length = 1 / frame_.scale;  // exact: a power of two
  // A coordinate the combination left where it was (a constrained vertex: its directions
  // are zero) keeps X's own value: taken out of the frame it could come back an ulp off
  // (x − c rounds where c is far from x), and a hard constraint is met exactly.
  parallel_for_blocks(n_, [&](int lo, int hi) {
    for (int i = lo; i < hi; ++i)
      for (int c = 0; c < 3; ++c)
        if (trial_[i].v[c] != positions_[i].v[c]) X(i, c) = trial_[i].v[c] * length + frame_.origin[c];
  }, kParallelRows, 4096);
}

}  // namespace skelarap::detail
