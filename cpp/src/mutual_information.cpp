#include "mivs/mutual_information.hpp"

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#include <cmath>
#include <cstdint>
#include <optional>
#include <stdexcept>

#include "mivs/bspline.hpp"
#include "mivs/image_gradient.hpp"
#include "mivs/interaction.hpp"
#include "mivs/validate.hpp"

namespace mivs {

namespace {

void check_bins(int n_bins) {
  if (n_bins < kMinBins || n_bins > kMaxBins) {
    throw std::invalid_argument("bins: expected an integer in [" + std::to_string(kMinBins) + ", " +
                                std::to_string(kMaxBins) + "], got " + std::to_string(n_bins));
  }
}

/// Adds c * u^T u to the upper triangle of h.
template <class Vec>
inline void add_outer_upper(Matrix6& h, Scalar c, const Vec& u) {
  for (int a = 0; a < 6; ++a) {
    const Scalar ca = c * u[a];
    for (int b = a; b < 6; ++b) h(a, b) += ca * u[b];
  }
}

inline void symmetrise_from_upper(Matrix6& h) {
  h.triangularView<Eigen::StrictlyLower>() = h.transpose();
}

using ConstArray4 = Eigen::Map<const Weights4, Eigen::Unaligned>;

/// Histograms up to this many bins are built from per-pair moments (below);
/// larger ones bin every pixel directly.
constexpr int kMaxPairBins = 32;

constexpr int kChunk = 64;  ///< pixels per chunk of the SIMD passes (a multiple of kLanes)

/// The first 64-byte aligned address from p on (buffers allocated 8 values longer).
inline Scalar* align64(Scalar* p) {
  const auto a = reinterpret_cast<std::uintptr_t>(p);
  return p + ((64 - a % 64) % 64) / sizeof(Scalar);
}

/// out[4 c .. 4 c + 3] = bernstein3(t[c]) for c < m (m <= kChunk; out holds 4 kChunk):
/// the reference's Bernstein weights, formed as the passes go from 8 bytes per
/// pixel rather than read as 32 (which would not stay in cache).
inline void bernstein3_interleaved(const Scalar* t, int m, Scalar* out) {
  int c = 0;
#if defined(__AVX2__)
  const __m256d one = _mm256_set1_pd(1.0);
  for (; c + 4 <= m; c += 4) {
    const __m256d tv = _mm256_loadu_pd(t + c), sv = _mm256_sub_pd(one, tv);
    const __m256d s2 = _mm256_mul_pd(sv, sv), t2 = _mm256_mul_pd(tv, tv);
    const __m256d v0 = _mm256_mul_pd(s2, sv), v1 = _mm256_mul_pd(s2, tv);
    const __m256d v2 = _mm256_mul_pd(sv, t2), v3 = _mm256_mul_pd(t2, tv);
    // 4x4 transpose: pixel c + i gets (v0, v1, v2, v3)[i]
    const __m256d a = _mm256_unpacklo_pd(v0, v1), b = _mm256_unpackhi_pd(v0, v1);
    const __m256d d = _mm256_unpacklo_pd(v2, v3), e = _mm256_unpackhi_pd(v2, v3);
    _mm256_store_pd(out + 4 * c, _mm256_permute2f128_pd(a, d, 0x20));
    _mm256_store_pd(out + 4 * c + 4, _mm256_permute2f128_pd(b, e, 0x20));
    _mm256_store_pd(out + 4 * c + 8, _mm256_permute2f128_pd(a, d, 0x31));
    _mm256_store_pd(out + 4 * c + 12, _mm256_permute2f128_pd(b, e, 0x31));
  }
#endif
  for (; c < m; ++c) Eigen::Map<Weights4>(out + 4 * c) = bernstein3(t[c]);
}

/// Pass 1, the joint histogram of eq. (13).
///
/// Pixel k touches the 4x4 bins from (fa, fb) = (first bin of Ibar_k, of
/// Ibar*_k) with weights phi(Ibar_k) phi(Ibar*_k)^T = A u_k u*_k^T A^T
/// (bspline.hpp: A = parzen_from_bernstein3(), u = bernstein3(t)). For up to
/// kMaxPairBins bins the pass adds u_k u*_k^T to the 16 moments of the pair
/// (fa, fb) — 16 contiguous, aligned values per pair, no partially overlapping
/// stores from one pixel to the next — and forms A M A^T once per pair at the
/// end. Every term is non-negative, so nothing cancels. Pixel c goes to partial
/// sum c mod kCopies, which breaks the dependency between neighbouring pixels;
/// the partial sums are added in a fixed order, so the result depends on the
/// input only.
///
/// Those read-modify-writes of two cache lines per pixel bound the pass. AVX-512
/// builds with up to kMaxGroupBins bins can take the pixels in the reference's
/// grouped order instead (scatter(), then add_group() per group), where most of
/// them are summed in registers.
class HistogramPass {
 public:
  static constexpr int kCopies = 4;
  /// Pixels per chunk of this pass (the Hessians' pass keeps kChunk = 64): fewer chunks
  /// per row, each with its loop set-ups and remainders; 128 took 4-7 % less time for
  /// the MI value than 64 in paired runs (1-3 % for MI + gradient), 256 no less.
  static constexpr int kChunk = 128;

  explicit HistogramPass(int n_bins)
      : hist_(n_bins),
        pairs_(n_bins <= kMaxPairBins),
        size_(pairs_ ? static_cast<std::size_t>(16 * n_bins * n_bins) : hist_.joint.size()),
        copy_stride_(size_ + kPad),
        storage_(copy_stride_ * kCopies + 8, 0.0),
        partial_(align64(storage_.data())),
        scale_(n_bins / kMaxIntensity) {}
  HistogramPass(const HistogramPass&) = delete;  // partial_ points into storage_
  HistogramPass& operator=(const HistogramPass&) = delete;

  /// Adds the pixels values[0 .. count) against the reference bins from `k0` on;
  /// with `grouped`, also stores each pixel's clamped Ibar = first + t at its
  /// place in the grouped order (ReferenceBins::rank) for GroupedScores.
  void add(const Scalar* values, int count, const ReferenceBins& bins, Eigen::Index k0,
           Scalar* grouped = nullptr) {
    if (!pairs_) {
      out_of_range_ |= mivs::out_of_range(values, count);  // in cache for the pass below
      for (int c = 0; c < count; ++c) add_direct(values[c], bins.first[k0 + c], bins.t[k0 + c]);
      return;
    }
    const int nb = hist_.n_bins, copy_stride = static_cast<int>(copy_stride_);
    const Scalar scale = scale_;
    for (int c0 = 0; c0 < count; c0 += kChunk) {
      const int m = std::min(kChunk, count - c0);
      // bin positions and bernstein3 of a chunk of current pixels, SIMD across pixels
      int c = 0;
#if defined(__AVX512F__) && defined(__AVX512DQ__)
      c = prologue_avx512(values + c0, m, &bins.first[k0 + c0], grouped,
                          grouped != nullptr ? &bins.rank[k0 + c0] : nullptr);
#endif
      out_of_range_ |= mivs::out_of_range(values + c0 + c, m - c);  // the pixels it left
      const int c_left = c;
      for (; c < m; ++c) {
        const BinPosition a = bin_position(values[c0 + c] * scale, nb);
        const Scalar t = a.t, s = 1.0 - t;
        pair_[c] = 16 * (a.first * nb + bins.first[k0 + c0 + c]) + (c % kCopies) * copy_stride;
        u0_[c] = s * s * s;
        u1_[c] = s * s * t;
        u2_[c] = s * t * t;
        u3_[c] = t * t * t;
        ibar_[c] = a.first + t;  // exact: t = ibar - first has no rounding error
      }
      if (grouped != nullptr) {
        const int* place = &bins.rank[k0 + c0];
        for (int q = c_left; q < m; ++q) grouped[place[q]] = ibar_[q];
      }
      // the moments u u*^T of pair (fa, fb); pixel c into partial sum c mod kCopies
      add_moments(m, &bins.t[k0 + c0]);
    }
  }

#if defined(__AVX512F__) && defined(__AVX512DQ__)
  /// The pixels in the grouped order, for up to kMaxGroupBins bins: grouped[place[c]] =
  /// the clamped Ibar (bin_position) of values[c], c < count, with the checks of add().
  void scatter(const Scalar* values, int count, const int* place, Scalar* grouped) {
    const ScaledLoad load(scale_, hist_.n_bins);
    __mmask8 bad = 0;
    int c = 0;
    for (; c + 8 <= count; c += 8) {
      _mm512_i32scatter_pd(grouped, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(place + c)),
                           load(values + c, bad), 8);
    }
    if (c < count) {  // the last vector masked
      const auto k = static_cast<__mmask8>((1u << (count - c)) - 1);
      _mm512_mask_i32scatter_pd(grouped, k, _mm256_maskz_loadu_epi32(k, place + c), load(values + c, bad, k), 8);
    }
    out_of_range_ |= bad;
  }

  /// Bins of add_group: a lane counts bin a in its byte a.
  static constexpr int kMaxGroupBins = 8;
  /// Places per chunk of add_group.
  static constexpr int kGroupChunk = 512;
  static_assert(kGroupChunk / 8 < 256, "a lane's byte counts at most kGroupChunk / 8 pixels");

  /// The group of reference bin fb: `count` places of the grouped order, from their Ibar
  /// (x, as scatter() left it) and t* (ts).
  ///
  /// In a group only the current bin varies, and mostly little. Chunk by chunk, the pixels
  /// in the two neighbouring bins that held the most of the previous chunk's (here 76 % of
  /// the pixels) have their moments summed in registers, 8 pixels per vector with no
  /// memory traffic (add_window), and the others are compressed into a queue; the two
  /// neighbouring bins with the most of the queue are summed the same way (15 % more), and
  /// only the pixels left (9 %) go to add_moments. Each window's sums are formed into the
  /// 5 x 4 bins they touch once per group.
  void add_group(const Scalar* x, const Scalar* ts, int count, int fb) {
    const int nb = hist_.n_bins;
    touched_windows_ = 0;
    int win = std::min(fb, nb - 2);  // bins win and win + 1: at first the reference's own and the next
    for (int b0 = 0; b0 < count; b0 += kGroupChunk) {
      const int m = std::min(kGroupChunk, count - b0);
      int counts[kMaxGroupBins] = {};  // the chunk's pixels by bin
      const int queued = add_window<true>(x + b0, ts + b0, m, win, queue_x_, queue_t_, counts);
      const int next = best_window(counts, nb);  // the next chunk's: the two neighbouring bins with the most
      if (queued > 0) {
        counts[win] = counts[win + 1] = 0;  // the queue's
        const int left = add_window<false>(queue_x_, queue_t_, queued, best_window(counts, nb), left_x_, left_t_, nullptr);
        for (int c0 = 0; c0 < left; c0 += kChunk) add_queue(left_x_ + c0, left_t_ + c0, std::min(kChunk, left - c0), fb);
      }
      win = next;
    }
    const Eigen::Matrix<Scalar, 5, 5>& wx = window_weights();
    const Eigen::Matrix<Scalar, 4, 4> wr = parzen_from_bernstein3() * bernstein3_from_power();  // phi(t*) from powers
    for (int b = 0; b + 1 < nb; ++b) {  // the window sums into bins b - 1 .. b + 3 (rows b .. b + 4)
      if ((touched_windows_ >> b & 1u) == 0) continue;
      const Scalar* cell = window_cells_ + b * kWindowSums * kLanes;
      Eigen::Matrix<Scalar, 5, 4> sums;  // sum x'^i t*^j (i < 4), then sum (x' - 1)+^3 t*^j
      for (int j = 0; j < kWindowSums; ++j) sums(j / 4, j % 4) = j == 0 ? window_hits_[b] : sum_lanes(cell + j * kLanes);
      // A bin is a sum of non-negative terms: below zero it is rounding alone (the signed
      // terms of the power forms cancel, e.g. for a bin that only pixels just below an edge
      // touch), and left there it could make a marginal negative under a positive bin, the
      // MI's log of a negative ratio (NaN, seen for intensities within 1e-9 of a bin edge).
      // Clamped, every bin and marginal stays >= 0. A bin that no pixel touches can come out
      // as a rounding-level positive value instead of zero (up to 1.3e-15 of the total seen,
      // for constant, binary and ramp images): the cubic of bin b continued and the jump
      // term cancel for the pixels of bin b + 1.
      const Eigen::Matrix<Scalar, 5, 4> bins = (wx * sums * wr.transpose()).cwiseMax(0.0);
      for (int i = 0; i < 5; ++i) {
        for (int j = 0; j < 4; ++j) hist_.joint[hist_.bin_index(b + i, fb + j)] += bins(i, j);
      }
    }
  }

#endif

  /// Whether a value added was not in [0, 255] (NaN and inf included); the
  /// histogram is then meaningless, but the pass stayed in bounds (bin_position).
  bool out_of_range() const { return out_of_range_ != 0; }

  /// The normalised histogram of the `count` pixels added.
  JointHistogram finish(Eigen::Index count) {
    for (int q = 1; q < kCopies; ++q) {
      for (std::size_t b = 0; b < size_; ++b) partial_[b] += partial_[q * copy_stride_ + b];
    }
    if (pairs_) {
      const Eigen::Matrix<Scalar, 4, 4>& a = parzen_from_bernstein3();
      const int nb = hist_.n_bins;
      for (int fa = 0; fa < nb; ++fa) {
        for (int fb = 0; fb < nb; ++fb) {
          const Eigen::Map<const Eigen::Matrix<Scalar, 4, 4, Eigen::RowMajor>> m(&partial_[16 * (fa * nb + fb)]);
          if ((m.array() == 0.0).all()) continue;  // no pixel in the pair (the moments are >= 0)
          hist_.block(fa, fb) += a * m * a.transpose();
        }
      }
    } else {
      for (std::size_t b = 0; b < size_; ++b) hist_.joint[b] = partial_[b];
    }
    hist_.normalise(static_cast<Scalar>(count));
    return std::move(hist_);
  }

 private:
#if defined(__AVX512F__) && defined(__AVX512DQ__)
  /// The loop of add() for the chunk's whole vectors of 8 pixels, with the check of
  /// out_of_range (validate.hpp) on the same loads; returns the first pixel left.
  /// The compiler's own vectorisation of that loop took ~5 % more time for the MI.
  int prologue_avx512(const Scalar* values, int m, const int* fb, Scalar* grouped, const int* place) {
    const ScaledLoad load(scale_, hist_.n_bins);
    __mmask8 bad = 0;
    int c = 0;
    for (; c + 8 <= m; c += 8) {
      const __m512d v = load(values + c, bad);
      if (grouped != nullptr) {  // v = fa + t exactly
        _mm512_i32scatter_pd(grouped, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(place + c)), v, 8);
      }
      store_weights(c, v, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(fb + c)));
    }
    out_of_range_ |= bad;
    return c;
  }

  /// Loads 8 intensities as Ibar, clamped to [0, nb] as bin_position clamps them (max(v, 0)
  /// is 0 for a NaN), and marks in `bad` the lanes out of [0, 255] (out_of_range,
  /// validate.hpp, on the same load: as unsigned integers, the values above 255 and below
  /// -0.0, NaN and inf included).
  struct ScaledLoad {
    ScaledLoad(Scalar scale, int nb)
        : sc(_mm512_set1_pd(scale)),
          top(_mm512_set1_pd(nb)),
          top_bits(_mm512_castpd_si512(_mm512_set1_pd(kMaxIntensity))),
          minus_zero(_mm512_castpd_si512(_mm512_set1_pd(-0.0))) {}
    /// The lanes of k only (the others load zero, in range).
    MIVS_ALWAYS_INLINE __m512d operator()(const Scalar* p, __mmask8& bad, __mmask8 k = 0xff) const {
      const __m512d raw = _mm512_maskz_loadu_pd(k, p);
      const __m512i bits = _mm512_castpd_si512(raw);
      bad |= _mm512_mask_cmpneq_epu64_mask(_mm512_cmpgt_epu64_mask(bits, top_bits), bits, minus_zero);
      return _mm512_min_pd(_mm512_max_pd(_mm512_mul_pd(raw, sc), _mm512_setzero_pd()), top);
    }
    __m512d sc, top;
    __m512i top_bits, minus_zero;
  };

  /// u0_ ... u3_[c .. c + 8) = bernstein3(t) and pair_[c .. c + 8) = the moments' offsets of
  /// (fa, fb), pixel c + l in copy l mod kCopies, for 8 clamped Ibar v and their fb.
  MIVS_ALWAYS_INLINE void store_weights(int c, __m512d v, __m256i fb) {
    static_assert(kCopies == 4 && kChunk % 8 == 0, "the copy pattern repeats every 8 pixels");
    const int nb = hist_.n_bins;
    const __m256i fa = _mm256_min_epi32(_mm512_cvttpd_epi32(v), _mm256_set1_epi32(nb - 1));
    const __m512d t = _mm512_sub_pd(v, _mm512_cvtepi32_pd(fa)), s = _mm512_sub_pd(_mm512_set1_pd(1.0), t);
    const __m512d ss = _mm512_mul_pd(s, s);
    _mm512_store_pd(u0_ + c, _mm512_mul_pd(ss, s));
    _mm512_store_pd(u1_ + c, _mm512_mul_pd(ss, t));
    _mm512_store_pd(u2_ + c, _mm512_mul_pd(_mm512_mul_pd(s, t), t));
    _mm512_store_pd(u3_ + c, _mm512_mul_pd(_mm512_mul_pd(t, t), t));
    const __m256i copy = _mm256_mullo_epi32(_mm256_setr_epi32(0, 1, 2, 3, 0, 1, 2, 3),
                                            _mm256_set1_epi32(static_cast<int>(copy_stride_)));
    const __m256i fafb = _mm256_add_epi32(_mm256_mullo_epi32(fa, _mm256_set1_epi32(nb)), fb);  // fa nb + fb
    _mm256_store_si256(reinterpret_cast<__m256i*>(pair_ + c), _mm256_add_epi32(_mm256_slli_epi32(fafb, 4), copy));
  }

  /// The weights of the bins b - 1 .. b + 3 of a pixel at x' = Ibar - b in [0, 2] from
  /// (1, x', x'^2, x'^3, (x' - 1)+^3): on [0, 1) the cubics of parzen_weights(x'), and on
  /// [1, 2] the same cubics continued plus J (x' - 1)^3, J = (1, -4, 6, -4, 1) / 6 the jumps
  /// of the B-spline's third derivative / 6 (the spline is C2, so they are all that changes).
  static const Eigen::Matrix<Scalar, 5, 5>& window_weights() {
    static const Eigen::Matrix<Scalar, 5, 5> w = [] {
      Eigen::Matrix<Scalar, 5, 5> m = Eigen::Matrix<Scalar, 5, 5>::Zero();
      m.topLeftCorner<4, 4>() = parzen_from_bernstein3() * bernstein3_from_power();
      m.col(4) << 1.0 / 6.0, -4.0 / 6.0, 1.0, -4.0 / 6.0, 1.0 / 6.0;
      return m;
    }();
    return w;
  }

  /// The b maximising counts[b] + counts[b + 1], the first of equals.
  static int best_window(const int* counts, int nb) {
    int best = 0;
    for (int b = 1; b + 1 < nb; ++b) {
      if (counts[b] + counts[b + 1] > counts[best] + counts[best + 1]) best = b;
    }
    return best;
  }

  /// A pass of add_group over x, ts [0, m): the pixels in bins b or b + 1 (x' = x - b in
  /// [0, 2), or [0, 2] when b + 1 is the top bin; x' is exact, as Ibar - first is) have
  /// their 16 power moments sum x'^i t*^j and 4 of (x' - 1)+^3 t*^j summed in the lanes of
  /// window_cells_[b] (window_weights() turns them into the 5 x 4 bins they touch): 9
  /// multiply-adds, 7 masked adds and 6 products per vector. The others' x and t* are
  /// compressed into qx, qt (whole vectors: they hold m + 8 values); returns their number,
  /// with (kCount) counts[a] += how many of the m pixels are in bin a.
  template <bool kCount>
  int add_window(const Scalar* x, const Scalar* ts, int m, int b, Scalar* qx, Scalar* qt, int* counts) {
    const int nb = hist_.n_bins;
    const __m512d base = _mm512_set1_pd(b), zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0);
    const __m512d top = _mm512_set1_pd(b + 2 == nb ? std::nextafter(2.0, 3.0) : 2.0);
    const __m512i last = _mm512_set1_epi64(nb - 1), one64 = _mm512_set1_epi64(1);
    __m512d acc[kWindowSums];
    for (__m512d& a : acc) a = _mm512_setzero_pd();
    __m512i bytes = _mm512_setzero_si512();  // byte a of a lane: its pixels in bin a
    int queued = 0;
    auto add = [&](const __m512d v, const __m512d r, const __mmask8 valid) MIVS_ALWAYS_INLINE {
      const __m512d t = _mm512_sub_pd(v, base);  // exact, as Ibar - first is
      const __mmask8 in =
          _mm512_mask_cmp_pd_mask(_mm512_mask_cmp_pd_mask(valid, t, zero, _CMP_GE_OQ), t, top, _CMP_LT_OQ);
      const __mmask8 miss = valid & static_cast<__mmask8>(~in);
      _mm512_storeu_pd(qx + queued, _mm512_maskz_compress_pd(miss, v));
      _mm512_storeu_pd(qt + queued, _mm512_maskz_compress_pd(miss, r));
      queued += _mm_popcnt_u32(miss);
      if (kCount) {
        const __m512i fa = _mm512_min_epi64(_mm512_cvttpd_epi64(v), last);
        bytes = _mm512_mask_add_epi64(bytes, valid, bytes, _mm512_sllv_epi64(one64, _mm512_slli_epi64(fa, 3)));
      }
      const __m512d tp[4] = {one, t, _mm512_mul_pd(t, t), _mm512_mul_pd(_mm512_mul_pd(t, t), t)};
      const __m512d rp[4] = {one, r, _mm512_mul_pd(r, r), _mm512_mul_pd(_mm512_mul_pd(r, r), r)};
      const __m512d u = _mm512_max_pd(_mm512_sub_pd(t, one), zero), u3 = _mm512_mul_pd(_mm512_mul_pd(u, u), u);
      for (int j = 1; j < 4; ++j) acc[j] = _mm512_mask_add_pd(acc[j], in, acc[j], rp[j]);
      for (int i = 1; i < 4; ++i) {
        acc[4 * i] = _mm512_mask_add_pd(acc[4 * i], in, acc[4 * i], tp[i]);
        for (int j = 1; j < 4; ++j) acc[4 * i + j] = _mm512_mask3_fmadd_pd(tp[i], rp[j], acc[4 * i + j], in);
      }
      acc[16] = _mm512_mask_add_pd(acc[16], in, acc[16], u3);
      for (int j = 1; j < 4; ++j) acc[16 + j] = _mm512_mask3_fmadd_pd(u3, rp[j], acc[16 + j], in);
    };
    int q = 0;
    for (; q + 8 <= m; q += 8) add(_mm512_loadu_pd(x + q), _mm512_loadu_pd(ts + q), 0xff);
    if (q < m) {
      const auto valid = static_cast<__mmask8>((1u << (m - q)) - 1);
      add(_mm512_maskz_loadu_pd(valid, x + q), _mm512_maskz_loadu_pd(valid, ts + q), valid);
    }
    Scalar* cell = window_cells_ + b * kWindowSums * kLanes;
    if ((touched_windows_ >> b & 1u) == 0) {
      for (int j = 1; j < kWindowSums; ++j) _mm512_store_pd(cell + j * kLanes, acc[j]);
      window_hits_[b] = m - queued;
      touched_windows_ |= 1u << b;
    } else {
      for (int j = 1; j < kWindowSums; ++j) {
        _mm512_store_pd(cell + j * kLanes, _mm512_add_pd(acc[j], _mm512_load_pd(cell + j * kLanes)));
      }
      window_hits_[b] += m - queued;
    }
    if (kCount) {  // byte a of the lanes summed as 16-bit integers: as bytes they could carry
      const __m512i wide = _mm512_add_epi16(_mm512_cvtepu8_epi16(_mm512_castsi512_si256(bytes)),
                                            _mm512_cvtepu8_epi16(_mm512_extracti64x4_epi64(bytes, 1)));
      const __m256i half = _mm256_add_epi16(_mm512_castsi512_si256(wide), _mm512_extracti64x4_epi64(wide, 1));
      const __m128i sum = _mm_add_epi16(_mm256_castsi256_si128(half), _mm256_extracti128_si256(half, 1));
      auto* out = reinterpret_cast<__m256i*>(counts);
      _mm256_storeu_si256(out, _mm256_add_epi32(_mm256_loadu_si256(out), _mm256_cvtepu16_epi32(sum)));
    }
    return queued;
  }

  /// add_moments for `count` (at most kChunk) pixels of the group fb from their x and t*
  /// (qx, qt, whole vectors).
  void add_queue(const Scalar* qx, const Scalar* qt, int count, int fb) {
    const __m256i f = _mm256_set1_epi32(fb);
    for (int c = 0; c < count; c += 8) {  // the last vector's lanes past count: zeros, never summed
      const auto valid = static_cast<__mmask8>(count - c >= 8 ? 0xff : (1u << (count - c)) - 1);
      store_weights(c, _mm512_maskz_loadu_pd(valid, qx + c), f);
    }
    add_moments(count, qt);
  }

#endif

  /// sums[pair_[c] ...] += bernstein3(current) bernstein3(reference)^T (16 values, row-major) for
  /// the chunk's m pixels; tb: the reference pixels' offsets t*.
  void add_moments(int m, const Scalar* tb) {
    Scalar* base = partial_;
#if defined(__AVX2__)
    // Four 4-wide multiply-adds per pixel (two 8-wide ones with their lane broadcasts, half
    // the stores, measured the same), the reference's weights formed in the register from t*:
    // (s, s, t, t)^2 (s, t, s, t) = bernstein3(t*), rounded as bernstein3 rounds it, in
    // place of a transposition of four pixels' weights through memory (~5 % less time).
    const __m256d one = _mm256_set1_pd(1.0);
#pragma GCC unroll 4  // ~3 % less time for the MI value (paired runs)
    for (int c = 0; c < m; ++c) {
      Scalar* sums = base + pair_[c];
      const __m256d t = _mm256_broadcast_sd(tb + c), s = _mm256_sub_pd(one, t);
      const __m256d a = _mm256_blend_pd(s, t, 0b1100), b = _mm256_blend_pd(s, t, 0b1010);
      const __m256d w = _mm256_mul_pd(_mm256_mul_pd(a, a), b);
      _mm256_store_pd(sums, _mm256_fmadd_pd(_mm256_set1_pd(u0_[c]), w, _mm256_load_pd(sums)));
      _mm256_store_pd(sums + 4, _mm256_fmadd_pd(_mm256_set1_pd(u1_[c]), w, _mm256_load_pd(sums + 4)));
      _mm256_store_pd(sums + 8, _mm256_fmadd_pd(_mm256_set1_pd(u2_[c]), w, _mm256_load_pd(sums + 8)));
      _mm256_store_pd(sums + 12, _mm256_fmadd_pd(_mm256_set1_pd(u3_[c]), w, _mm256_load_pd(sums + 12)));
    }
#else
    bernstein3_interleaved(tb, m, w_);
    for (int c = 0; c < m; ++c) {
      Scalar* sums = base + pair_[c];
      const Weights4 w = Eigen::Map<const Weights4>(&w_[4 * c]);
      Eigen::Map<Weights4>(sums) += u0_[c] * w;
      Eigen::Map<Weights4>(sums + 4) += u1_[c] * w;
      Eigen::Map<Weights4>(sums + 8) += u2_[c] * w;
      Eigen::Map<Weights4>(sums + 12) += u3_[c] * w;
    }
#endif
  }

  /// The direct binning, for more than kMaxPairBins bins.
  void add_direct(Scalar value, int fb, Scalar tb) {
    const BinPosition a = bin_position(value * scale_, hist_.n_bins);
    const int stride = hist_.stride;  // a local: the stores below could alias the member
    const Weights4 wa = parzen_weights(a.t), w = parzen_weights(tb);
    Scalar* row = partial_ + a.first * stride + fb;
    for (int m = 0; m < 4; ++m, row += stride) Eigen::Map<Weights4, Eigen::Unaligned>(row) += wa[m] * w;
  }

  JointHistogram hist_;
  bool pairs_;
  std::size_t size_;
  /// Copies lie size_ + kPad apart: a multiple of 4 KiB would make the loads of one
  /// copy wait for the stores of the previous pixel's copy (4K aliasing).
  static constexpr std::size_t kPad = 16;
  std::size_t copy_stride_;
  /// 64-byte aligned partial sums (align64): a pair's 16 moments are two whole cache lines
  /// (a line-split read-modify-write costs twice the time and defeats store forwarding).
  std::vector<Scalar> storage_;
  Scalar* partial_;
  Scalar scale_;
  std::uint64_t out_of_range_ = 0;
  alignas(64) int pair_[kChunk];
  alignas(64) Scalar u0_[kChunk], u1_[kChunk], u2_[kChunk], u3_[kChunk], w_[4 * kChunk], ibar_[kChunk];
#if defined(__AVX512F__) && defined(__AVX512DQ__)
  /// add_group's queues: the pixels not in the chunk's first window, then not in the queue's
  alignas(64) Scalar queue_x_[kGroupChunk + 8], queue_t_[kGroupChunk + 8], left_x_[kGroupChunk + 8],
      left_t_[kGroupChunk + 8];
  static constexpr int kWindowSums = 20;  ///< add_window's sums: 16 power moments, 4 of the jump term
  alignas(64) Scalar window_cells_[(kMaxGroupBins - 1) * kWindowSums * kLanes];  ///< add_window's, by window
  unsigned touched_windows_ = 0;  ///< the windows of the group with sums in window_cells_
  int window_hits_[kMaxGroupBins] = {};  ///< their pixel counts, the moments x'^0 t*^0
#endif
};

/// Whether joint_histogram takes the pixels in the grouped order (given a buffer for it).
bool histogram_by_groups(const ReferenceBins& bins, int n_bins) {
#if defined(__AVX512F__) && defined(__AVX512DQ__)
  return n_bins <= HistogramPass::kMaxGroupBins && !bins.rank.empty();
#else
  (void)bins, (void)n_bins;
  return false;
#endif
}

/// The joint histogram of a source's pixels against the reference's bins; with
/// `grouped`, also every pixel's Ibar in the grouped order, which the pass then
/// works in where histogram_by_groups() says so (HistogramPass::add_group), else
/// HistogramPass::add leaves it.
/// The pass checks the values it reads: when one is out of range,
/// src.reject_values() throws the error that names it.
template <class Source>
JointHistogram joint_histogram(const Source& src, const ReferenceBins& bins, int n_bins,
                               Scalar* grouped = nullptr) {
  HistogramPass pass(n_bins);
#if defined(__AVX512F__) && defined(__AVX512DQ__)
  if (grouped != nullptr && histogram_by_groups(bins, n_bins)) {
    Eigen::Index k0 = 0;
    for (const PixelRun& run : src.runs()) {
      pass.scatter(src.values(run), run.count, &bins.rank[k0], grouped);
      k0 += run.count;
    }
    if (pass.out_of_range()) src.reject_values();
    for (int fb = 0; fb < n_bins; ++fb) {
      const int p = bins.group[fb];
      pass.add_group(grouped + p, &bins.t_sorted[p], bins.group[fb + 1] - p, fb);
    }
    return pass.finish(src.size());
  }
#endif
  Eigen::Index k0 = 0;
  for (const PixelRun& run : src.runs()) {
    pass.add(src.values(run), run.count, bins, k0, grouped);
    k0 += run.count;
  }
  if (pass.out_of_range()) src.reject_values();
  return pass.finish(src.size());
}

/// s_k = dphi(Ibar_k)^T G_block phi(Ibar*_k) over the 4x4 bins the pixel touches:
/// dMI/dIbar_k (times N), the weight of pixel k in eq. (16) with eqs. (18), (19).
inline Scalar pixel_score(const Scalar* g, int stride, int index, const Weights4& dwa, const Weights4& wb) {
  const Scalar* r = g + index;
  const Weights4 u = dwa[0] * ConstArray4(r) + dwa[1] * ConstArray4(r + stride) +
                     dwa[2] * ConstArray4(r + 2 * stride) + dwa[3] * ConstArray4(r + 3 * stride);
  return (u * wb).sum();
}

/// The scores s_k of pass 2, the pixels taken in the grouped order of
/// ReferenceBins (by the first reference bin fb).
///
/// On the 4x4 bins from (fa, fb), s_k = dphi(t_k)^T G_block phi(t*_k) is a
/// polynomial of degree 2 in t_k and 3 in t*_k: s_k = sum_{a<3, m<4} C_am
/// t_k^a t*_k^m with C = P2^T D1^T G_block A P3 (bspline.hpp's Bernstein
/// matrices D1, A; P2, P3 from the power to the Bernstein basis), formed once
/// per pair and call and evaluated by Horner's rule (11 multiply-adds). Inside a
/// group only fa varies, so each of the 12 coefficients is a table over fa that
/// fits in one or two registers: AVX-512 builds look the 8 pixels of a vector up
/// with one permute per coefficient (at most 16 bins), the others (and more
/// bins) one pixel at a time. Signed terms: s_k is a difference of log ratios
/// in any basis; the power form adds no more than rounding (the oracle tests,
/// 1e-10).
class GroupedScores {
 public:
  GroupedScores(const std::vector<Scalar>& g, const JointHistogram& h)
      : nb_(h.n_bins), lanes_((nb_ + 7) / 8 * 8), c_(static_cast<std::size_t>(kCoefficients * nb_ * lanes_) + 8, 0.0) {
    const Eigen::Matrix<Scalar, 4, 4>& a = parzen_from_bernstein3();
    const Eigen::Matrix<Scalar, 4, 3>& d = parzen_d1_from_bernstein2();
    // bernstein2(t) = P2 (1, t, t^2), bernstein3(t) = P3 (1, t, t^2, t^3)
    const Eigen::Matrix<Scalar, 3, 3> p2 = (Eigen::Matrix<Scalar, 3, 3>() << 1, -2, 1, 0, 1, -1, 0, 0, 1).finished();
    const Eigen::Matrix<Scalar, 3, 4> left = p2.transpose() * d.transpose();
    const Eigen::Matrix<Scalar, 4, 4> right = a * bernstein3_from_power();
    table_ = align64(c_.data());
    for (int fb = 0; fb < nb_; ++fb) {
      for (int fa = 0; fa < nb_; ++fa) {
        // A pixel of the pair puts at least 1/36 of its weight on bin (fa + 1, fb + 1) (the
        // middle B-spline weights are >= 1/6): no mass there, no pixel to score.
        if (h.joint[h.bin_index(fa + 1, fb + 1)] <= 0.0) continue;
        const JointHistogram::ConstBlock gb(&g[h.bin_index(fa, fb)], Eigen::OuterStride<>(h.stride));
        const Eigen::Matrix<Scalar, 3, 4> c = left * gb * right;
        for (int i = 0; i < 3; ++i) {
          for (int m = 0; m < 4; ++m) coefficients(fb, 3 * m + i)[fa] = c(i, m);
        }
      }
    }
  }
  GroupedScores(const GroupedScores&) = delete;  // table_ points into c_
  GroupedScores& operator=(const GroupedScores&) = delete;

  /// scores[p] for every place p of the grouped order, from the pixels' Ibar there
  /// (scores may be ibar: each place is read before it is written).
  void run(const Scalar* ibar, const ReferenceBins& bins, Scalar* scores) const {
    for (int fb = 0; fb < nb_; ++fb) {
      int p = bins.group[fb];
      const int end = bins.group[fb + 1];
#if defined(__AVX512F__) && defined(__AVX512DQ__)
      if (nb_ <= 8) p = run_avx512<false>(fb, p, end, ibar, bins, scores);
      if (nb_ > 8 && nb_ <= 16) p = run_avx512<true>(fb, p, end, ibar, bins, scores);
#endif
      const Scalar* q = coefficients(fb, 0);
      const int l = lanes_;
      for (; p < end; ++p) {
        const BinPosition a = bin_position(ibar[p], nb_);
        const Scalar t = a.t, ts = bins.t_sorted[p];
        const Scalar* qa = q + a.first;
        Scalar cm[4];
        for (int m = 0; m < 4; ++m) cm[m] = (qa[(3 * m + 2) * l] * t + qa[(3 * m + 1) * l]) * t + qa[3 * m * l];
        scores[p] = ((cm[3] * ts + cm[2]) * ts + cm[1]) * ts + cm[0];
      }
    }
  }

 private:
  static constexpr int kCoefficients = 12;  ///< C_am, stored as coefficient 3 m + a

  /// The table over fa of coefficient i for the group fb (lanes_ values, 64-byte aligned).
  Scalar* coefficients(int fb, int i) { return table_ + (fb * kCoefficients + i) * lanes_; }
  const Scalar* coefficients(int fb, int i) const { return table_ + (fb * kCoefficients + i) * lanes_; }

#if defined(__AVX512F__) && defined(__AVX512DQ__)  // DQ: the 64-bit integer conversions
  /// The group's whole vectors of 8 pixels from place p on; returns the first place left.
  /// kTwo: the tables span two registers (9 to 16 bins).
  template <bool kTwo>
  int run_avx512(int fb, int p, int end, const Scalar* ibar, const ReferenceBins& bins, Scalar* scores) const {
    __m512d lo[kCoefficients], hi[kCoefficients];
    for (int i = 0; i < kCoefficients; ++i) {
      lo[i] = _mm512_load_pd(coefficients(fb, i));
      hi[i] = kTwo ? _mm512_load_pd(coefficients(fb, i) + 8) : lo[i];
    }
    auto lookup = [&](int i, __m512i fa) MIVS_ALWAYS_INLINE {
      return kTwo ? _mm512_permutex2var_pd(lo[i], fa, hi[i]) : _mm512_permutexvar_pd(fa, lo[i]);
    };
    const __m512i last = _mm512_set1_epi64(nb_ - 1);
    for (; p + 8 <= end; p += 8) {
      // bin_position, 8 pixels at once: the histogram pass stored ibar clamped to [0, nb]
      const __m512d v = _mm512_loadu_pd(ibar + p);
      const __m512i fa = _mm512_min_epi64(_mm512_cvttpd_epi64(v), last);
      const __m512d t = _mm512_sub_pd(v, _mm512_cvtepi64_pd(fa));
      const __m512d ts = _mm512_loadu_pd(&bins.t_sorted[p]);
      __m512d cm[4];
      for (int m = 0; m < 4; ++m) {
        const int i = 3 * m;
        cm[m] = _mm512_fmadd_pd(_mm512_fmadd_pd(lookup(i + 2, fa), t, lookup(i + 1, fa)), t, lookup(i, fa));
      }
      const __m512d s = _mm512_fmadd_pd(_mm512_fmadd_pd(_mm512_fmadd_pd(cm[3], ts, cm[2]), ts, cm[1]), ts, cm[0]);
      _mm512_storeu_pd(scores + p, s);
    }
    return p;
  }
#endif

  int nb_;
  int lanes_;  ///< table length per coefficient: nb_ rounded up to 8
  std::vector<Scalar> c_;
  Scalar* table_ = nullptr;
};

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
      for (int c = 0; c < m; ++c) {  // SIMD across pixels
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

  /// dp_ij (unnormalised, the layout of h.joint) from the moments.
  std::vector<RowVector6> dp(const JointHistogram& h) const {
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
  alignas(64) Scalar ub_[4 * kChunk], t1_[4 * kChunk], t2_[4 * kChunk];
};

/// At least n values of this thread's scratch space, kept from call to call: fresh
/// buffers of the gradient pass's size (a few hundred KB) would take a page fault
/// per 4 KiB on every call. Each thread has its own, so the kernels stay thread-safe.
Scalar* scratch(std::size_t n) {
  thread_local std::vector<Scalar> buffer;
  if (buffer.size() < n) buffer.resize(n);
  return buffer.data();
}

/// The chain rule shared by every image model. `Source` provides size(),
/// runs() (PixelRun, row-major pixel order), values(run) (the run's raw
/// intensities, contiguous), jacobian(run, c, k, out) (dI_k/dv of pixel k,
/// the c-th of its run, raw units, into a plain array: Eigen temporaries in
/// this loop cost store-forwarding stalls), add_second_order(run, c, k, w, J, c2, h)
/// (h += w J^T J + c2 d2I_k/dv2, upper triangle, J = dIbar_k/dv), and, when
/// kRowGradient is true, jacobian_sum() and add_scores(run, k0, scores, index, sum):
/// sum += the run's scores times dI/dv (JacobianSum), for the gradient of a camera.
template <class Source>
MIDerivatives mi_chain(const Source& src, const ReferenceBins& bins, int n_bins, HessianKind kind,
                       bool with_gradient) {
  const Scalar scale = n_bins / kMaxIntensity;  // eq. (12)
  const Eigen::Index n = src.size();
  MIDerivatives out;

  const bool with_hessian = kind != HessianKind::kNone;
  // The gradient alone of a camera (the work of eq. (21)): the histogram pass
  // also leaves every Ibar in the grouped order, GroupedScores replaces each with
  // its score, and add_scores sums them row by row, each pixel's gathered from
  // its place (rank). In place and gathered, not stored back in pixel order: a
  // second buffer of N values made the call's data outgrow the 2 MB L2 of the
  // machine measured (docs/performance.md).
  const bool grouped = Source::kRowGradient && with_gradient && !with_hessian && n_bins <= kMaxPairBins &&
                       !bins.rank.empty();
  // The Hessians keep the all-positive sums of the pixel-order pass: their first-order terms
  // divide by p_ij, which the grouped pass's power moments know only to ~1e-18 absolute (for
  // intensities within 1e-7 to 1e-3 of the bin edges, 1.6e-10 relative error in the full
  // Hessian with one-bin passes, against 3e-15; with the two-bin windows the value stays
  // within 3e-15 there and the gradient within 3.2e-13, tests/cpp:
  // CameraKernelMatchesTheGenericChainRuleNearBinEdges, to 1e-12 and 1e-11).
  const bool by_groups = !with_hessian && histogram_by_groups(bins, n_bins);
  Scalar* ibar = grouped || by_groups ? scratch(static_cast<std::size_t>(n)) : nullptr;  // then the scores
  const JointHistogram h = joint_histogram(src, bins, n_bins, ibar);
  out.value = mutual_information(h);
  if (!with_gradient) return out;

  const std::vector<Scalar> g = log_ratio_table(h);
  const bool full = kind == HessianKind::kFull;
  Scalar grad[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  if constexpr (Source::kRowGradient) {
    if (grouped) {
      GroupedScores(g, h).run(ibar, bins, ibar);
      JacobianSum sum = src.jacobian_sum();
      Eigen::Index k0 = 0;
      for (const PixelRun& run : src.runs()) {
        src.add_scores(run, k0, ibar, &bins.rank[k0], sum);
        k0 += run.count;
      }
      sum.finish(grad);
    }
  }
  std::vector<RowVector6> dp(with_hessian ? h.joint.size() : 0, RowVector6::Zero());
  Matrix6 second = Matrix6::Zero();  // sum_k (w_k J^T J + s_k K_k), upper triangle

  bool by_rows = false;  // the Hessians of a camera at constant depth, CameraRowHessian
  if constexpr (Source::kRowGradient) {
    if (with_hessian && n_bins <= kMaxPairBins && src.inv_depth == nullptr) {
      by_rows = true;
      CameraRowHessian rows(g, h, full);
      JacobianSum sum = src.jacobian_sum();
      std::vector<Scalar> scores;
      Eigen::Index k0 = 0;
      for (const PixelRun& run : src.runs()) {
        scores.resize(static_cast<std::size_t>(run.count));
        rows.add_run(src, run, &bins.first[k0], &bins.t[k0], scores.data(), second);
        src.add_scores(run, k0, scores.data(), nullptr, sum);
        k0 += run.count;
      }
      sum.finish(grad);
      dp = rows.dp(h);
    }
  }

  if (!by_rows && !grouped) {
    Eigen::Index k0 = 0;
    for (const PixelRun& run : src.runs()) {
      const Scalar* values = src.values(run);
      for (int c = 0; c < run.count; ++c) {
        const Eigen::Index k = k0 + c;
        const BinPosition a = bin_position(values[c] * scale, n_bins);
        const Weights4 dwa = parzen_weights_d1(a.t);
        const Weights4 wb = parzen_weights(bins.t[k]);
        const int fb = bins.first[k];
        const Scalar s = pixel_score(g.data(), h.stride, h.bin_index(a.first, fb), dwa, wb);
        Scalar J[6];
        src.jacobian(run, c, k, J);  // dI_k/dv; dIbar_k/dv = scale J
        for (int d = 0; d < 6; ++d) grad[d] += s * J[d];  // eq. (16) with eqs. (18), (19)
        if (!with_hessian) continue;
        for (int d = 0; d < 6; ++d) J[d] *= scale;
        for (int m = 0; m < 4; ++m) {
          RowVector6* cell = &dp[h.bin_index(a.first + m, fb)];
          for (int q = 0; q < 4; ++q) {
            const Scalar cw = dwa[m] * wb[q];
            for (int d = 0; d < 6; ++d) cell[q][d] += cw * J[d];
          }
        }
        if (full) {
          const Weights4 d2wa = parzen_weights_d2(a.t);
          const Scalar w = pixel_score(g.data(), h.stride, h.bin_index(a.first, fb), d2wa, wb);
          src.add_second_order(run, c, k, w, J, s * scale, second);
        }
      }
      k0 += run.count;
    }
  }

  const Scalar inv_n = 1.0 / static_cast<Scalar>(n);
  for (int d = 0; d < 6; ++d) out.gradient[d] = grad[d] * scale * inv_n;
  if (!with_hessian) return out;

  // First-order terms: sum_ij dp^T dp / p_ij - sum_i dp_i^T dp_i / p_i (exact),
  // or sum_ij dp^T dp (1/p_ij - 1/p_i) for eq. (22).
  Matrix6 first = Matrix6::Zero();
  for (int i = 0; i < h.stride; ++i) {
    if (h.current[i] <= 0.0) continue;
    RowVector6 dpi = RowVector6::Zero();
    for (int j = 0; j < h.stride; ++j) {
      const int b = h.bin_index(i, j);
      if (h.joint[b] <= 0.0) continue;  // then dp_ij = 0 too (see log_ratio_table)
      const RowVector6 d = dp[b] * inv_n;
      const Scalar c = full ? 1.0 / h.joint[b] : 1.0 / h.joint[b] - 1.0 / h.current[i];
      add_outer_upper(first, c, d);
      dpi += d;
    }
    if (full) add_outer_upper(first, -1.0 / h.current[i], dpi);
  }
  out.hessian = first + second * inv_n;
  symmetrise_from_upper(out.hessian);
  return out;
}

/// Per-pixel derivatives given as arrays (one run of all N values).
struct ArraySource {
  ArraySource(const Eigen::Ref<const Eigen::VectorXd>& a, const Eigen::Ref<const RowMatrixX6d>& J,
              const RowMatrixXd* K)
      : a(a), J(J), K(K), all{{0, 0, static_cast<int>(a.size())}} {}

  const Eigen::Ref<const Eigen::VectorXd>& a;
  const Eigen::Ref<const RowMatrixX6d>& J;
  const RowMatrixXd* K;
  std::vector<PixelRun> all;

  static constexpr bool kRowGradient = false;

  /// Throws for the first value out of [0, 255] (mi_derivatives checks them before).
  void reject_values() const { check_intensities(a.transpose(), "image"); }

  Eigen::Index size() const { return a.size(); }
  const std::vector<PixelRun>& runs() const { return all; }
  const Scalar* values(const PixelRun& /*run*/) const { return a.data(); }
  void jacobian(const PixelRun& /*run*/, int /*c*/, Eigen::Index k, Scalar* out) const {
    for (int d = 0; d < 6; ++d) out[d] = J(k, d);
  }
  void add_second_order(const PixelRun& /*run*/, int /*c*/, Eigen::Index k, Scalar w, const Scalar* Jbar,
                        Scalar c2, Matrix6& h) const {
    add_outer_upper(h, w, Jbar);
    if (K == nullptr) return;
    const Eigen::Map<const Matrix6> Kk(K->row(k).data());  // symmetric: order irrelevant
    h.triangularView<Eigen::Upper>() += c2 * Kk;
  }
};

/// A camera over a fronto-parallel scene at constant depth: derivatives of
/// the intensity at a fixed pixel from the image's own gradients.
struct CameraSource {
  CameraSource(const ImageRef& image, const PixelSet& pixels, const Intrinsics& cam, Scalar inv_z,
               const std::vector<Scalar>& inv_depth, int n_bins)
      : image(image),
        img(image.data()),
        stride(image.outerStride()),
        pixels(pixels),
        cam(cam),
        inv_px(1.0 / cam.px),
        inv_py(1.0 / cam.py),
        inv_z(inv_z),
        inv_depth(inv_depth.empty() ? nullptr : inv_depth.data()),
        scale(n_bins / kMaxIntensity) {}

  const ImageRef& image;
  const Scalar* img;
  Eigen::Index stride;
  const PixelSet& pixels;
  const Intrinsics& cam;
  Scalar inv_px, inv_py, inv_z;
  const Scalar* inv_depth;  // per-pixel 1/Z, or nullptr for the constant inv_z
  Scalar scale;  // Nc / 255

  Scalar inv_z_of(Eigen::Index k) const { return inv_depth != nullptr ? inv_depth[k] : inv_z; }

  /// Throws for the first pixel out of [0, 255]: the passes check the set's pixels
  /// as they read them, MIKernel::check_image the others.
  void reject_values() const { check_intensities(image, "image"); }

  Eigen::Index size() const { return pixels.size(); }
  const std::vector<PixelRun>& runs() const { return pixels.runs(); }
  const Scalar* values(const PixelRun& run) const { return img + run.row * stride + run.col; }
  Scalar x_of(Scalar col) const { return (col - cam.u0) * inv_px; }
  Scalar y_of(Scalar row) const { return (row - cam.v0) * inv_py; }

  static constexpr bool kRowGradient = true;

  /// The sum of scores times dI/dv that add_scores adds to.
  JacobianSum jacobian_sum() const { return JacobianSum(cam, inv_z); }

  /// sum += the run's scores[c] dI/dv (scores[index[c]] with an index), in raw units;
  /// pixel k0 is the run's first.
  void add_scores(const PixelRun& run, Eigen::Index k0, const Scalar* scores, const int* index,
                  JacobianSum& sum) const {
    sum.add_run(img, stride, run.row, run.col, run.count, scores, index,
                inv_depth != nullptr ? inv_depth + k0 : nullptr);
  }

  void jacobian(const PixelRun& run, int c, Eigen::Index k, Scalar* out) const {
    const PixelGradient d = gradient_at(img, stride, run.row, run.col + c);
    image_jacobian(d.du * cam.px, d.dv * cam.py, x_of(run.col + c), y_of(run.row), inv_z_of(k), out);
  }

  /// h += w J^T J + c (Ix Gx + Iy Gy + L^T nabla^2 I L), the exact eq. (20)
  /// terms (with a depth map, Gx, Gy are those of a fronto-parallel plane at the
  /// pixel's depth: the surface slope's second-order terms are dropped). With J = -s (Ix, Iy) L (s = Nc/255) the first is L^T (w s^2 nabla I
  /// nabla I^T) L, so both quadratic forms share one L^T C L.
  void add_second_order(const PixelRun& run, int col, Eigen::Index k, Scalar w, const Scalar* /*Jbar*/,
                        Scalar c, Matrix6& h) const {
    const Eigen::Index r = run.row, cc = run.col + col;
    const PixelGradient d = gradient_at(img, stride, r, cc);
    const PixelHessian dd = hessian_at(img, stride, r, cc);
    const Scalar x = x_of(cc), y = y_of(r);
    const Scalar ix = d.du * cam.px, iy = d.dv * cam.py;
    const Scalar ws = w * scale * scale;
    // C = w s^2 nabla I nabla I^T + c nabla^2 I, in metric units
    const Scalar cxx = ws * ix * ix + c * dd.uu * cam.px * cam.px;
    const Scalar cxy = ws * ix * iy + c * dd.uv * cam.px * cam.py;
    const Scalar cyy = ws * iy * iy + c * dd.vv * cam.py * cam.py;
    const Scalar iz = inv_z_of(k);
    const PointInteraction L = point_interaction(x, y, iz);
    const RowVector6 ax = cxx * L.lx + cxy * L.ly;  // rows of C L
    const RowVector6 ay = cxy * L.lx + cyy * L.ly;
    for (int a = 0; a < 6; ++a) {
      for (int b = a; b < 6; ++b) h(a, b) += L.lx[a] * ax[b] + L.ly[a] * ay[b];
    }
    add_warp_hessian(x, y, iz, c * ix, c * iy, h);
  }
};

}  // namespace

void ReferenceBins::group_by_first(int n_bins) {
  const auto n = static_cast<int>(first.size());
  group.assign(static_cast<std::size_t>(n_bins) + 1, 0);
  for (const int f : first) ++group[f + 1];
  for (int f = 0; f < n_bins; ++f) group[f + 1] += group[f];
  std::vector<int> next(group.begin(), group.end() - 1);
  rank.resize(first.size());
  t_sorted.resize(first.size());
  for (int k = 0; k < n; ++k) {
    const int p = next[first[k]]++;
    rank[k] = p;
    t_sorted[p] = t[k];
  }
}

HessianKind parse_hessian_kind(const std::string& name) {
  if (name == "none") return HessianKind::kNone;
  if (name == "full") return HessianKind::kFull;
  if (name == "approx") return HessianKind::kApprox;
  throw std::invalid_argument("kind: expected 'none', 'full' or 'approx', got '" + name + "'");
}

MIDerivatives mi_derivatives(const Eigen::Ref<const Eigen::VectorXd>& image,
                             const Eigen::Ref<const Eigen::VectorXd>& reference,
                             const Eigen::Ref<const RowMatrixX6d>& J_I_v,
                             const RowMatrixXd* d2I_dv2, int n_bins, HessianKind kind) {
  check_bins(n_bins);
  const Eigen::Index n = image.size();
  if (n == 0) throw std::invalid_argument("image: must not be empty");
  if (reference.size() != n) throw std::invalid_argument("reference: size must equal the image size");
  if (J_I_v.rows() != n) throw std::invalid_argument("J_I_v: expected one row per pixel");
  if (d2I_dv2 != nullptr && (d2I_dv2->rows() != n || d2I_dv2->cols() != 36)) {
    throw std::invalid_argument("d2I_dv2: expected shape (N, 36) or (N, 6, 6)");
  }
  check_intensities(image.transpose(), "image");
  check_intensities(reference.transpose(), "reference");
  if (!J_I_v.allFinite()) throw std::invalid_argument("J_I_v: contains NaN or inf");
  if (d2I_dv2 != nullptr && !d2I_dv2->allFinite()) throw std::invalid_argument("d2I_dv2: contains NaN or inf");
  const ReferenceBins bins(n, [&](Eigen::Index k) { return reference[k]; }, n_bins);
  return mi_chain(ArraySource(image, J_I_v, d2I_dv2), bins, n_bins, kind, true);
}

MIKernel::MIKernel(const ImageRef& reference, const std::optional<RowMatrixXu8>& mask,
                   const Intrinsics& camera, Scalar depth, int n_bins, int border,
                   const std::optional<RowMatrixXd>& depth_map)
    : reference_(reference),
      pixels_(reference.rows(), reference.cols(), mask ? &*mask : nullptr, border),
      camera_(camera),
      depth_(depth),
      n_bins_(n_bins),
      border_(border) {
  check_bins(n_bins);
  check_depth(depth);
  check_intrinsics(camera);
  check_intensities(reference, "reference");
  if (border < 0) throw std::invalid_argument("border: must be >= 0");
  std::vector<Scalar> ref_values;
  ref_values.reserve(static_cast<std::size_t>(pixels_.size()));
  for_each_pixel(pixels_, [&](int r, int c) { ref_values.push_back(reference_(r, c)); });
  bins_ = ReferenceBins(pixels_.size(), [&](Eigen::Index k) { return ref_values[k]; }, n_bins);
  if (n_bins <= kMaxPairBins) bins_.group_by_first(n_bins);  // the per-pair scores, the grouped histogram
  if (depth_map) {
    if (depth_map->rows() != reference.rows() || depth_map->cols() != reference.cols()) {
      throw std::invalid_argument("depth: a depth map must have the reference's shape");
    }
    inv_depth_.reserve(static_cast<std::size_t>(pixels_.size()));
    for_each_pixel(pixels_, [&](int r, int c) {
      const Scalar z = (*depth_map)(r, c);
      check_depth(z);
      inv_depth_.push_back(1.0 / z);
    });
  }
}

void MIKernel::check_image(const ImageRef& image) const {
  if (image.rows() != reference_.rows() || image.cols() != reference_.cols()) {
    throw std::invalid_argument("image: shape (" + std::to_string(image.rows()) + ", " +
                                std::to_string(image.cols()) + ") differs from the reference's (" +
                                std::to_string(reference_.rows()) + ", " +
                                std::to_string(reference_.cols()) + ")");
  }
  check_intensities_outside(image, pixels_, "image");  // the passes check the others (joint_histogram)
}

Scalar MIKernel::value(const ImageRef& image) const {
  check_image(image);
  const CameraSource src(image, pixels_, camera_, 1.0 / depth_, inv_depth_, n_bins_);
  return mi_chain(src, bins_, n_bins_, HessianKind::kNone, false).value;
}

MIDerivatives MIKernel::derivatives(const ImageRef& image, HessianKind kind) const {
  check_image(image);
  if (border_ < kBorder) {
    throw std::invalid_argument("border: derivatives need a border of at least " +
                                std::to_string(kBorder));
  }
  const CameraSource src(image, pixels_, camera_, 1.0 / depth_, inv_depth_, n_bins_);
  return mi_chain(src, bins_, n_bins_, kind, true);
}

JointHistogram MIKernel::histogram(const ImageRef& image) const {
  check_image(image);
  const CameraSource src(image, pixels_, camera_, 1.0 / depth_, inv_depth_, n_bins_);
  const bool by_groups = histogram_by_groups(bins_, n_bins_);  // the pass of value(), gradient-only derivatives()
  return joint_histogram(src, bins_, n_bins_, by_groups ? scratch(static_cast<std::size_t>(src.size())) : nullptr);
}

Scalar mutual_information_256(const ImageRef& image, const ImageRef& reference) {
  if (image.rows() != reference.rows() || image.cols() != reference.cols()) {
    throw std::invalid_argument("reference: shape must equal the image shape");
  }
  if (image.size() == 0) throw std::invalid_argument("image: must not be empty");
  check_intensities(image, "image");
  check_intensities(reference, "reference");
  constexpr int kLevels = 256;
  auto level = [](Scalar v) {
    return static_cast<int>(std::lround(std::clamp(v, Scalar{0}, kMaxIntensity)));
  };
  // Integer counts keep p_ij = p_i p_j exact when it holds (e.g. a constant image).
  std::vector<std::int64_t> joint(kLevels * kLevels, 0), ca(kLevels, 0), cb(kLevels, 0);
  for (Eigen::Index r = 0; r < image.rows(); ++r) {
    for (Eigen::Index c = 0; c < image.cols(); ++c) {
      const int i = level(image(r, c)), j = level(reference(r, c));
      ++joint[i * kLevels + j];
      ++ca[i];
      ++cb[j];
    }
  }
  const Scalar n = static_cast<Scalar>(image.size());
  Scalar mi = 0.0;
  for (int i = 0; i < kLevels; ++i) {
    for (int j = 0; j < kLevels; ++j) {
      const Scalar c = static_cast<Scalar>(joint[i * kLevels + j]);
      // p log(p / (p_i p_j)) with p = c / n, p_i = ca / n, p_j = cb / n
      if (c > 0) mi += c / n * std::log(c * n / (static_cast<Scalar>(ca[i]) * cb[j]));
    }
  }
  return mi;
}

}  // namespace mivs
