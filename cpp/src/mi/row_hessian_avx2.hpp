// The AVX2 members of CameraRowHessian: its per-pixel loops on 4 lanes, the same operations.
// Internal to the kernel: included by mi/row_hessian.hpp only.
#pragma once

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
#include <immintrin.h>

#include <algorithm>
#include <cmath>

namespace mivs {
namespace {

inline int CameraRowHessian::prologue_avx2(const Scalar* pc, Eigen::Index stride, int c0, int m, const int* fb,
                                           Scalar scale, Scalar px, Scalar py, Scalar x0, Scalar dx) {
  const __m256d sc = _mm256_set1_pd(scale), top = _mm256_set1_pd(nb_), zero = _mm256_setzero_pd();
  const __m256d one = _mm256_set1_pd(1.0), half = _mm256_set1_pd(0.5), vpx = _mm256_set1_pd(px);
  const __m256d vpy = _mm256_set1_pd(py), vdx = _mm256_set1_pd(dx), vx0 = _mm256_set1_pd(x0);
  const __m128i last = _mm_set1_epi32(nb_ - 1), nbv = _mm_set1_epi32(nb_);
  int c = 0;
  for (; c + 4 <= m; c += 4) {
    // bin_position: max(0, NaN) is 0, as std::max(0, NaN) there
    const __m256d v = _mm256_min_pd(_mm256_max_pd(_mm256_mul_pd(_mm256_loadu_pd(pc + c), sc), zero), top);
    const __m128i fa = _mm_min_epi32(_mm256_cvttpd_epi32(v), last);
    const __m256d t = _mm256_sub_pd(v, _mm256_cvtepi32_pd(fa)), s = _mm256_sub_pd(one, t);
    const __m128i fbv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(fb + c));
    _mm_store_si128(reinterpret_cast<__m128i*>(pair_ + c), _mm_add_epi32(_mm_mullo_epi32(fa, nbv), fbv));
    _mm256_store_pd(b20_ + c, _mm256_mul_pd(s, s));
    _mm256_store_pd(b21_ + c, _mm256_mul_pd(s, t));
    _mm256_store_pd(b22_ + c, _mm256_mul_pd(t, t));
    _mm256_store_pd(b10_ + c, s);
    _mm256_store_pd(b11_ + c, t);
    const __m256d ix =
        _mm256_mul_pd(_mm256_mul_pd(half, _mm256_sub_pd(_mm256_loadu_pd(pc + c + 1), _mm256_loadu_pd(pc + c - 1))), vpx);
    const __m256d iy = _mm256_mul_pd(
        _mm256_mul_pd(half, _mm256_sub_pd(_mm256_loadu_pd(pc + c + stride), _mm256_loadu_pd(pc + c - stride))), vpy);
    const __m256d k = _mm256_cvtepi32_pd(_mm_add_epi32(_mm_set1_epi32(c0 + c), _mm_setr_epi32(0, 1, 2, 3)));
    const __m256d x = _mm256_fmadd_pd(k, vdx, vx0);  // x0 + (c0 + c) dx, contracted as there
    const __m256d ixx = _mm256_mul_pd(ix, x);
    _mm256_store_pd(e_[0] + c, ix);
    _mm256_store_pd(e_[1] + c, iy);
    _mm256_store_pd(e_[2] + c, ixx);
    _mm256_store_pd(e_[3] + c, _mm256_mul_pd(iy, x));
    _mm256_store_pd(e_[4] + c, _mm256_mul_pd(ixx, x));
  }
  return c;
}

inline void CameraRowHessian::pixel_scores_avx2(int m, Scalar* scores) {
  // pixel c: its pair's 4 + 4 terms as vectors over the reference bins, times u*
  auto terms = [&](int c, __m256d& t1, __m256d& t2) MIVS_ALWAYS_INLINE {
    const Scalar* q = &q_[kTable * pair_[c]];
    const __m256d u = _mm256_load_pd(&ub_[4 * c]);
    const __m256d r1 = _mm256_fmadd_pd(
        _mm256_set1_pd(b22_[c]), _mm256_loadu_pd(q + 8),
        _mm256_fmadd_pd(_mm256_set1_pd(b21_[c]), _mm256_loadu_pd(q + 4),
                        _mm256_mul_pd(_mm256_set1_pd(b20_[c]), _mm256_loadu_pd(q))));
    const __m256d r2 = _mm256_fmadd_pd(_mm256_set1_pd(b11_[c]), _mm256_loadu_pd(q + 16),
                                       _mm256_mul_pd(_mm256_set1_pd(b10_[c]), _mm256_loadu_pd(q + 12)));
    t1 = _mm256_mul_pd(r1, u);
    t2 = _mm256_mul_pd(r2, u);
  };
  // (t0 + t1) + (t2 + t3) of four pixels' terms a .. d, one pixel a lane
  auto sums = [](__m256d a, __m256d b, __m256d c, __m256d d) MIVS_ALWAYS_INLINE {
    const __m256d ab = _mm256_hadd_pd(a, b), cd = _mm256_hadd_pd(c, d);
    return _mm256_add_pd(_mm256_permute2f128_pd(ab, cd, 0x20), _mm256_permute2f128_pd(ab, cd, 0x31));
  };
  int c = 0;
  for (; c + 4 <= m; c += 4) {
    __m256d s[4], w[4];
    for (int j = 0; j < 4; ++j) terms(c + j, s[j], w[j]);
    _mm256_storeu_pd(scores + c, sums(s[0], s[1], s[2], s[3]));
    _mm256_store_pd(w_ + c, sums(w[0], w[1], w[2], w[3]));
  }
  for (; c < m; ++c) {
    alignas(32) Scalar t1[4], t2[4];
    __m256d s, w;
    terms(c, s, w);
    _mm256_store_pd(t1, s);
    _mm256_store_pd(t2, w);
    scores[c] = (t1[0] + t1[1]) + (t1[2] + t1[3]);
    w_[c] = (t2[0] + t2[1]) + (t2[2] + t2[3]);
  }
}

inline void CameraRowHessian::add_dp_moments_avx2(int m, const Scalar (&v)[5][8]) {
  // The AVX-512 loop's sums with each cell's 8 values in two halves: lanes 0-3 of cell q in
  // lo[q], lanes 4-5 of cells 2 h and 2 h + 1 (of a row i) side by side in hi[h] (lanes 6-7,
  // always zero, dropped). The pair's sums are added to memory as the registers hold them.
  const __m256d v0 = _mm256_load_pd(v[0]), v1 = _mm256_load_pd(v[1]), v2 = _mm256_load_pd(v[2]);
  const __m256d w0 = _mm256_load_pd(v[0] + 4), w3 = _mm256_load_pd(v[3] + 4), w4 = _mm256_load_pd(v[4] + 4);
  __m256d lo[12], hi[6];
  for (__m256d& a : lo) a = _mm256_setzero_pd();
  for (__m256d& a : hi) a = _mm256_setzero_pd();
  int pair = pair_[0];
  auto flush = [&](int p) MIVS_ALWAYS_INLINE {
    Scalar* mom = m_ + kMoment * p;
    for (int i = 0; i < 12; ++i) {
      _mm256_store_pd(mom + 4 * i, _mm256_add_pd(lo[i], _mm256_load_pd(mom + 4 * i)));
      lo[i] = _mm256_setzero_pd();
    }
    for (int h = 0; h < 6; ++h) {
      _mm256_store_pd(mom + 48 + 4 * h, _mm256_add_pd(hi[h], _mm256_load_pd(mom + 48 + 4 * h)));
      hi[h] = _mm256_setzero_pd();
    }
  };
  for (int c = 0; c < m; ++c) {
    if (pair_[c] != pair) {
      flush(pair);
      pair = pair_[c];
    }
    const __m256d e0 = _mm256_set1_pd(e_[0][c]), e1 = _mm256_set1_pd(e_[1][c]), e2 = _mm256_set1_pd(e_[2][c]);
    const __m256d e3 = _mm256_set1_pd(e_[3][c]), e4 = _mm256_set1_pd(e_[4][c]);
    // dIbar/dv's lanes 0-3 from e0 .. e2 and lanes 4-7 from e0, e3, e4: the other rows of
    // add_run's V are zero there (their terms would add zeros)
    __m256d j = _mm256_mul_pd(e0, v0), k = _mm256_mul_pd(e0, w0);
    j = _mm256_fmadd_pd(e1, v1, j);
    j = _mm256_fmadd_pd(e2, v2, j), k = _mm256_fmadd_pd(e3, w3, k);
    k = _mm256_fmadd_pd(e4, w4, k);
    const __m256d kk = _mm256_permute4x64_pd(k, 0b01000100);  // (k4, k5, k4, k5)
    const __m256d u = _mm256_load_pd(&ub_[4 * c]);
    const __m256d u01 = _mm256_permute4x64_pd(u, 0b01010000), u23 = _mm256_permute4x64_pd(u, 0b11111010);
    const Scalar b2[3] = {b20_[c], b21_[c], b22_[c]};
    for (int i = 0; i < 3; ++i) {
      const __m256d b = _mm256_set1_pd(b2[i]);
      const __m256d ja = _mm256_mul_pd(b, j), jk = _mm256_mul_pd(b, kk);
      for (int q = 0; q < 4; ++q) lo[4 * i + q] = _mm256_fmadd_pd(_mm256_set1_pd(ub_[4 * c + q]), ja, lo[4 * i + q]);
      hi[2 * i] = _mm256_fmadd_pd(u01, jk, hi[2 * i]);
      hi[2 * i + 1] = _mm256_fmadd_pd(u23, jk, hi[2 * i + 1]);
    }
  }
  flush(pair);
}

void CameraRowHessian::to_cells() {  // not inline: see its declaration
  for (int p = 0; p < nb_ * nb_; ++p) {
    Scalar* mom = m_ + kMoment * p;
    Scalar cells[kMoment] = {};
    for (int q = 0; q < 12; ++q) {
      for (int d = 0; d < 4; ++d) cells[8 * q + d] = mom[4 * q + d];
      for (int d = 0; d < 2; ++d) cells[8 * q + 4 + d] = mom[48 + 4 * (q / 2) + 2 * (q % 2) + d];
    }
    std::copy(cells, cells + kMoment, mom);
  }
}

}  // namespace
}  // namespace mivs

#endif
