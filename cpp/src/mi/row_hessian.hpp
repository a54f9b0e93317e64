// The Hessians' pass for a camera at constant depth: row by row.
// Internal to the kernel: included by cpp/src/mutual_information.cpp only.
#pragma once

#if defined(__AVX2__)
#include <immintrin.h>
#endif
#include "common.hpp"
#include "mivs/mutual_information.hpp"
#include "mivs/interaction.hpp"

namespace mivs {
namespace {

/// parzen_weights_d2(t) = parzen_d2_from_bernstein1() * (1 - t, t).
inline const Eigen::Matrix<Scalar, 4, 2>& parzen_d2_from_bernstein1() {
  static const Eigen::Matrix<Scalar, 4, 2> d = (Eigen::Matrix<Scalar, 4, 2>() <<
      1.0, 0.0,
      -2.0, 1.0,
      1.0, -2.0,
      0.0, 1.0).finished();
  return d;
}

/// The full and approximate Hessians for a camera at constant depth with up to
/// kMaxPairBins bins, row run by row run, every per-pixel product in the
/// Bernstein form of HistogramPass:
///  - the scores s_k = dphi^T G phi* and w_k = d2phi^T G phi* from per-pair tables
///    Q1 = D1^T G A (3x4) and Q2 = D2^T G A (2x4);
///  - dp_ij = sum_k dphi_i phi*_j dIbar_k/dv from per-pair moments
///    sum_k bernstein2(t_k) bernstein3(t*_k)^T (dIbar_k/dv)^T (3 x 4 six-vectors),
///    each cell formed once per call as D1 M A^T;
///  - the second-order sum sum_k (w_k J^T J + s_k d2Ibar_k/dv2) from 22 moments
///    of x per run (the run's y is constant): with C_k = w_k s^2 nabla I nabla I^T +
///    s_k s nabla^2 I, J^T J and L^T nabla^2 I L are L^T C L, whose entries are
///    polynomials of degree 4 in x, and the warp terms (add_warp_hessian) are of
///    degree 3 in x, linear in s_k s (Ix, Iy).
/// The same sums as the per-pixel loop of mi_chain, in another order; the gradient
/// uses the same row sums as the gradient-only path, so it is identical to it.
class CameraRowHessian {
 public:
  CameraRowHessian(const std::vector<Scalar>& g, const JointHistogram& h, bool full)
      : nb_(h.n_bins), full_(full), q_(kTable * nb_ * nb_), moments_(kMoment * nb_ * nb_ + 8, 0.0) {
    const Eigen::Matrix<Scalar, 4, 4>& a = parzen_from_bernstein3();
    const Eigen::Matrix<Scalar, 4, 3>& d1 = parzen_d1_from_bernstein2();
    const Eigen::Matrix<Scalar, 4, 2>& d2 = parzen_d2_from_bernstein1();
    for (int fa = 0; fa < nb_; ++fa) {
      for (int fb = 0; fb < nb_; ++fb) {
        const JointHistogram::ConstBlock gb(&g[h.bin_index(fa, fb)], Eigen::OuterStride<>(h.stride));
        Eigen::Map<Eigen::Matrix<Scalar, 6, 4, Eigen::RowMajor>> q(&q_[kTable * (fa * nb_ + fb)]);
        q.topRows<3>() = d1.transpose() * gb * a;
        q.middleRows<2>(3) = d2.transpose() * gb * a;
        q.row(5).setZero();
      }
    }
    m_ = align64(moments_.data());
  }

  /// Adds one run's terms: dp moments, the second-order sum into `second` (upper
  /// triangle, unnormalised) and its scores into scores[0 .. count).
  template <class Source>
  MIVS_FLATTEN void add_run(const Source& src, const PixelRun& run, const int* fb, const Scalar* tb,
                            Scalar* scores, Matrix6& second) {
    const Scalar* p = src.values(run);
    const Eigen::Index stride = src.stride;
    const Scalar px = src.cam.px, py = src.cam.py, sc = src.scale, iz = src.inv_z;
    const Scalar y = src.y_of(run.row), x0 = src.x_of(run.col), dx = src.inv_px;
    const Scalar scale = sc;
    // dIbar/dv = sum_e e_k V_e: e = (Ix, Iy, Ix x, Iy x, Ix x^2), V = -s (lx0, ly0, lx1, ly1, lx2)
    // with L_x = lx0 + x lx1 + x^2 lx2 and L_y = ly0 + x ly1 (point_interaction)
    alignas(64) const Scalar v[5][8] = {
        {sc * iz, 0.0, 0.0, 0.0, sc, -sc * y, 0.0, 0.0},
        {0.0, sc * iz, -sc * y * iz, -sc * (1.0 + y * y), 0.0, 0.0, 0.0, 0.0},
        {0.0, 0.0, -sc * iz, -sc * y, 0.0, 0.0, 0.0, 0.0},
        {0.0, 0.0, 0.0, 0.0, sc * y, sc, 0.0, 0.0},
        {0.0, 0.0, 0.0, 0.0, sc, 0.0, 0.0, 0.0}};
    Scalar acc[kRowMoments][kLanes] = {};
    for (int c0 = 0; c0 < run.count; c0 += kChunk) {
      const int m = std::min(kChunk, run.count - c0);
      const Scalar* pc = p + c0;
      int c1 = 0;  // the first pixel the SIMD loop leaves
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
      c1 = prologue_avx2(pc, stride, c0, m, fb + c0, scale, px, py, x0, dx);
#endif
      for (int c = c1; c < m; ++c) {  // SIMD across pixels
        const BinPosition a = bin_position(pc[c] * scale, nb_);
        const Scalar t = a.t, s = 1.0 - t;
        pair_[c] = a.first * nb_ + fb[c0 + c];
        b20_[c] = s * s;
        b21_[c] = s * t;
        b22_[c] = t * t;
        b10_[c] = s;
        b11_[c] = t;
        const Scalar ix = 0.5 * (pc[c + 1] - pc[c - 1]) * px, iy = 0.5 * (pc[c + stride] - pc[c - stride]) * py;
        const Scalar x = x0 + (c0 + c) * dx;
        e_[0][c] = ix;
        e_[1][c] = iy;
        e_[2][c] = ix * x;
        e_[3][c] = iy * x;
        e_[4][c] = ix * x * x;
      }
      bernstein3_interleaved(tb + c0, m, ub_);
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
      pixel_scores_avx2(m, scores + c0);
#else
      for (int c = 0; c < m; ++c) {  // the scores' 4 + 4 terms
        const Scalar* q = &q_[kTable * pair_[c]];
        const Weights4 u = Eigen::Map<const Weights4>(&ub_[4 * c]);
        const Weights4 r1 = b20_[c] * ConstArray4(q) + b21_[c] * ConstArray4(q + 4) + b22_[c] * ConstArray4(q + 8);
        const Weights4 r2 = b10_[c] * ConstArray4(q + 12) + b11_[c] * ConstArray4(q + 16);
        Eigen::Map<Weights4> t1(&t1_[4 * c]), t2(&t2_[4 * c]);
        t1 = r1 * u;
        t2 = r2 * u;
      }
      for (int c = 0; c < m; ++c) {
        const Scalar* t = &t1_[4 * c];
        scores[c0 + c] = (t[0] + t[1]) + (t[2] + t[3]);
        const Scalar* w = &t2_[4 * c];
        w_[c] = (w[0] + w[1]) + (w[2] + w[3]);
      }
#endif
      add_dp_moments(m, v);
      if (!full_) continue;
      const Scalar cx2 = px * px, cxy = px * py, cy2 = py * py, s2 = sc * sc;
      int c = 0;
      auto moments = [&](int k, int l) MIVS_ALWAYS_INLINE {
        const Scalar ix = e_[0][k], iy = e_[1][k];
        const Scalar* q = pc + k;
        const Scalar uu = q[1] - 2.0 * q[0] + q[-1], vv = q[stride] - 2.0 * q[0] + q[-stride];
        const Scalar uv = 0.25 * (q[stride + 1] - q[stride - 1] - q[-stride + 1] + q[-stride - 1]);
        const Scalar ws = w_[k] * s2, cs = scores[c0 + k] * sc;
        const Scalar a_xx = ws * ix * ix + cs * uu * cx2, a_xy = ws * ix * iy + cs * uv * cxy;
        const Scalar a_yy = ws * iy * iy + cs * vv * cy2, a_x = cs * ix, a_y = cs * iy;
        const Scalar x = x0 + (c0 + k) * dx, xx = x * x, x3 = xx * x, x4 = xx * xx;
        acc[0][l] += a_xx, acc[1][l] += a_xx * x, acc[2][l] += a_xx * xx, acc[3][l] += a_xx * x3, acc[4][l] += a_xx * x4;
        acc[5][l] += a_xy, acc[6][l] += a_xy * x, acc[7][l] += a_xy * xx, acc[8][l] += a_xy * x3, acc[9][l] += a_xy * x4;
        acc[10][l] += a_yy, acc[11][l] += a_yy * x, acc[12][l] += a_yy * xx, acc[13][l] += a_yy * x3,
            acc[14][l] += a_yy * x4;
        acc[15][l] += a_x, acc[16][l] += a_x * x, acc[17][l] += a_x * xx, acc[18][l] += a_x * x3;
        acc[19][l] += a_y, acc[20][l] += a_y * x, acc[21][l] += a_y * xx;
      };
      for (; c + kLanes <= m; c += kLanes) {
        for (int l = 0; l < kLanes; ++l) moments(c + l, l);
      }
      for (int l = 0; c < m; ++c, ++l) moments(c, l);
    }
    if (full_) add_second_order(acc, y, iz, second);
  }

  /// dp_ij (unnormalised, the layout of h.joint) from the moments (once, after the runs).
  std::vector<RowVector6> dp(const JointHistogram& h) {
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
    to_cells();
#endif
    const Eigen::Matrix<Scalar, 4, 4>& a = parzen_from_bernstein3();
    const Eigen::Matrix<Scalar, 4, 3>& d1 = parzen_d1_from_bernstein2();
    std::vector<RowVector6> out(h.joint.size(), RowVector6::Zero());
    for (int fa = 0; fa < nb_; ++fa) {
      for (int fb = 0; fb < nb_; ++fb) {
        const Scalar* mom = m_ + kMoment * (fa * nb_ + fb);  // [i][j][8], i < 3, j < 4
        for (int i = 0; i < 4; ++i) {
          for (int j = 0; j < 4; ++j) {
            RowVector6& cell = out[h.bin_index(fa + i, fb + j)];
            for (int bi = 0; bi < 3; ++bi) {
              for (int bj = 0; bj < 4; ++bj) {
                const Scalar cw = d1(i, bi) * a(j, bj);
                if (cw == 0.0) continue;
                cell += cw * Eigen::Map<const RowVector6>(mom + 8 * (4 * bi + bj));
              }
            }
          }
        }
      }
    }
    return out;
  }

 private:
  static constexpr int kTable = 24;    ///< per pair: Q1 (3 x 4), Q2 (2 x 4), padding
  static constexpr int kMoment = 96;   ///< per pair: 3 x 4 moments of 8 (6 used)
  static constexpr int kRowMoments = 22;

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  /// AVX2 builds' moments, a pair's lo[12] then hi[6] of add_dp_moments, to the cells of 8
  /// (dp's layout), in place. Not inlined: inlined, it would change how the compiler
  /// contracts dp()'s products into multiply-adds, and so their rounding.
  __attribute__((noinline)) void to_cells();

  /// add_dp_moments in AVX2 builds.
  void add_dp_moments_avx2(int m, const Scalar (&v)[5][8]);

  /// add_run's per-pixel loop (bins, weights, e) on 4 lanes for the chunk's whole vectors of
  /// 4 pixels, the same operations; returns the first pixel left.
  int prologue_avx2(const Scalar* pc, Eigen::Index stride, int c0, int m, const int* fb, Scalar scale, Scalar px,
                    Scalar py, Scalar x0, Scalar dx);

  /// add_run's scores[c] and w_[c] of the chunk's m pixels, four pixels at a time: the
  /// same products and sums as the loops of the other builds.
  void pixel_scores_avx2(int m, Scalar* scores);
#endif

  /// moments[pair][i][j] += bernstein2_i bernstein3*_j dIbar/dv for the chunk's pixels.
  void add_dp_moments(int m, const Scalar (&v)[5][8]) {
#if defined(__AVX512F__)
    const __m512d v0 = _mm512_load_pd(v[0]), v1 = _mm512_load_pd(v[1]), v2 = _mm512_load_pd(v[2]);
    const __m512d v3 = _mm512_load_pd(v[3]), v4 = _mm512_load_pd(v[4]);
    // Neighbouring pixels mostly share their pair: sum in registers while they do.
    __m512d acc[12];
    for (__m512d& a : acc) a = _mm512_setzero_pd();
    int pair = pair_[0];
    auto flush = [&](int p) MIVS_ALWAYS_INLINE {
      Scalar* mom = m_ + kMoment * p;
      for (int i = 0; i < 12; ++i) {
        _mm512_store_pd(mom + 8 * i, _mm512_add_pd(acc[i], _mm512_load_pd(mom + 8 * i)));
        acc[i] = _mm512_setzero_pd();
      }
    };
    for (int c = 0; c < m; ++c) {
      if (pair_[c] != pair) {
        flush(pair);
        pair = pair_[c];
      }
      __m512d j = _mm512_mul_pd(_mm512_set1_pd(e_[0][c]), v0);
      j = _mm512_fmadd_pd(_mm512_set1_pd(e_[1][c]), v1, j);
      j = _mm512_fmadd_pd(_mm512_set1_pd(e_[2][c]), v2, j);
      j = _mm512_fmadd_pd(_mm512_set1_pd(e_[3][c]), v3, j);
      j = _mm512_fmadd_pd(_mm512_set1_pd(e_[4][c]), v4, j);
      const __m512d ja[3] = {_mm512_mul_pd(_mm512_set1_pd(b20_[c]), j), _mm512_mul_pd(_mm512_set1_pd(b21_[c]), j),
                             _mm512_mul_pd(_mm512_set1_pd(b22_[c]), j)};
      const Scalar* u = &ub_[4 * c];
      for (int i = 0; i < 3; ++i) {
        for (int k = 0; k < 4; ++k) acc[4 * i + k] = _mm512_fmadd_pd(_mm512_set1_pd(u[k]), ja[i], acc[4 * i + k]);
      }
    }
    flush(pair);
#elif defined(__AVX2__)
    add_dp_moments_avx2(m, v);
#else
    for (int c = 0; c < m; ++c) {
      Scalar j[8];
      for (int d = 0; d < 8; ++d) {
        j[d] = e_[0][c] * v[0][d] + e_[1][c] * v[1][d] + e_[2][c] * v[2][d] + e_[3][c] * v[3][d] +
               e_[4][c] * v[4][d];
      }
      const Scalar b2[3] = {b20_[c], b21_[c], b22_[c]};
      Scalar* mom = m_ + kMoment * pair_[c];
      const Scalar* u = &ub_[4 * c];
      for (int i = 0; i < 3; ++i) {
        for (int k = 0; k < 4; ++k) {
          const Scalar cw = b2[i] * u[k];
          Scalar* cell = mom + 8 * (4 * i + k);
          for (int d = 0; d < 6; ++d) cell[d] += cw * j[d];
        }
      }
    }
#endif
  }

  /// second += the run's L^T C L and warp terms from its moments (lane sums in a fixed order).
  static void add_second_order(const Scalar (&acc)[kRowMoments][kLanes], Scalar y, Scalar iz, Matrix6& h) {
    Scalar mo[kRowMoments];
    for (int j = 0; j < kRowMoments; ++j) mo[j] = sum_lanes(acc[j]);
    const Scalar* mxx = mo;
    const Scalar* mxy = mo + 5;
    const Scalar* myy = mo + 10;
    const Scalar* X = mo + 15;
    const Scalar* Y = mo + 19;
    // L_x, L_y as polynomials in x (coefficients of 1, x, x^2), point_interaction
    const Scalar lx[6][3] = {{-iz, 0, 0}, {0, 0, 0}, {0, iz, 0}, {0, y, 0}, {-1, 0, -1}, {y, 0, 0}};
    const Scalar ly[6][3] = {{0, 0, 0}, {-iz, 0, 0}, {y * iz, 0, 0}, {1 + y * y, 0, 0}, {0, -y, 0}, {0, -1, 0}};
    auto dot = [](const Scalar* f, const Scalar* g, const Scalar* mom) {  // sum_d (f g)_d mom_d
      Scalar r = 0.0;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) r += f[i] * g[j] * mom[i + j];
      }
      return r;
    };
    for (int a = 0; a < 6; ++a) {
      for (int b = a; b < 6; ++b) {
        h(a, b) += dot(lx[a], lx[b], mxx) + dot(lx[a], ly[b], mxy) + dot(ly[a], lx[b], mxy) + dot(ly[a], ly[b], myy);
      }
    }
    // add_warp_hessian summed over the run: X_d = sum cx x^d, Y_d = sum cy x^d
    const Scalar yy = y * y;
    h(0, 4) += 0.5 * iz * (X[1] + y * Y[0]);
    h(0, 5) += 0.5 * iz * Y[0];
    h(1, 3) += -0.5 * iz * (X[1] + y * Y[0]);
    h(1, 5) += -0.5 * iz * X[0];
    h(2, 3) += iz * (y * X[1] + 0.5 * (2.0 * yy + 1.0) * Y[0]);
    h(2, 4) += iz * (-0.5 * (2.0 * X[2] + X[0]) - y * Y[1]);
    h(2, 5) += iz * (y * X[0] - Y[1]);
    h(3, 3) += (2.0 * yy + 1.0) * X[1] + 2.0 * y * (yy + 1.0) * Y[0];
    h(3, 4) += -0.5 * (y * (4.0 * X[2] + X[0]) + (4.0 * yy + 1.0) * Y[1]);
    h(3, 5) += -0.5 * (X[2] - (2.0 * yy + 1.0) * X[0]) - 1.5 * y * Y[1];
    h(4, 4) += 2.0 * (X[3] + X[1]) + y * (2.0 * Y[2] + Y[0]);
    h(4, 5) += -1.5 * y * X[1] + 0.5 * (2.0 * Y[2] + (1.0 - yy) * Y[0]);
    h(5, 5) += -X[1] - y * Y[0];
  }

  int nb_;
  bool full_;
  std::vector<Scalar> q_;
  std::vector<Scalar> moments_;
  Scalar* m_ = nullptr;  // moments_, 64-byte aligned
  alignas(64) int pair_[kChunk];
  alignas(64) Scalar b20_[kChunk], b21_[kChunk], b22_[kChunk], b10_[kChunk], b11_[kChunk], w_[kChunk];
  alignas(64) Scalar e_[5][kChunk];
  alignas(64) Scalar ub_[4 * kChunk];
#if !(defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__)))
  alignas(64) Scalar t1_[4 * kChunk], t2_[4 * kChunk];  ///< the scores' terms (AVX2 builds keep them in registers)
#endif
};

}  // namespace
}  // namespace mivs

#include "row_hessian_avx2.hpp"  // the AVX2 members, defined after the class
