// Pass 1: the joint histogram of eq. (13).
// Internal to the kernel: included by cpp/src/mutual_information.cpp only.
#pragma once

#if defined(__AVX2__)
#include <immintrin.h>
#endif
#include "common.hpp"
#include "mivs/mutual_information.hpp"
#include "mivs/histogram.hpp"
#include "mivs/validate.hpp"

namespace mivs {
namespace {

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
  /// per row, each with its loop set-ups and remainders (chosen by paired runs of
  /// benchmarks/ab_kernel.py: 128 beat 64, 256 did not beat 128).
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
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
      // the chunk's offsets and t where keep() asked for them (pixel k0 + c0 on), else here
      pair_ = kept_pair_ != nullptr ? kept_pair_ + k0 + c0 : pair_buf_;
      t_ = kept_t_ != nullptr ? kept_t_ + k0 + c0 : t_buf_;
#endif
      // bin positions and bernstein3 of a chunk of current pixels, SIMD across pixels
      int c = 0;
      int c_left = 0;  // the first pixel whose Ibar the loops below leave for the grouped order
#if defined(__AVX512F__) && defined(__AVX512DQ__)
      c = c_left = prologue_avx512(values + c0, m, &bins.first[k0 + c0], grouped,
                                   grouped != nullptr ? &bins.rank[k0 + c0] : nullptr);
#elif defined(__AVX2__)
      c = prologue_avx2(values + c0, m, &bins.first[k0 + c0]);
#endif
      out_of_range_ |= mivs::out_of_range(values + c0 + c, m - c);  // the pixels it left
      for (; c < m; ++c) {
        const BinPosition a = bin_position(values[c0 + c] * scale, nb);
        const Scalar t = a.t, s = 1.0 - t;
        pair_[c] = 16 * (a.first * nb + bins.first[k0 + c0 + c]) + (c % kCopies) * copy_stride;
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
        t_[c] = t;
        (void)s;  // declared above for all builds: in the branch below it compiled the others differently
#else
        u0_[c] = s * s * s;
        u1_[c] = s * s * t;
        u2_[c] = s * t * t;
        u3_[c] = t * t * t;
        ibar_[c] = a.first + t;  // exact: t = ibar - first has no rounding error
#endif
      }
      if (grouped != nullptr) {
        const int* place = &bins.rank[k0 + c0];
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
        for (int q = c_left; q < m; ++q) {  // Ibar = first + t, exact
          const BinPosition a = bin_position(values[c0 + q] * scale, nb);
          grouped[place[q]] = a.first + a.t;
        }
#else
        for (int q = c_left; q < m; ++q) grouped[place[q]] = ibar_[q];
#endif
      }
      // the moments u u*^T of pair (fa, fb); pixel c into partial sum c mod kCopies
      add_moments(m, &bins.t[k0 + c0]);
    }
  }

#if defined(__AVX512F__) && defined(__AVX512DQ__)
  /// The pixels in the grouped order, for up to kMaxGroupBins bins: grouped[place[c]] =
  /// the clamped Ibar (bin_position) of values[c], c < count, with the checks of add().
  void scatter(const Scalar* values, int count, const int* place, Scalar* grouped);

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
  void add_group(const Scalar* x, const Scalar* ts, int count, int fb);

#endif

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  /// From now on add() also leaves pixel k's offset of its moments, 16 (fa nb + fb) plus
  /// (its place in its run mod kCopies) copy_stride(), in pair[k], and its t in t[k]
  /// (unaligned arrays of the source's size), for GroupedScores::run_pixels.
  void keep(int* pair, Scalar* t) {
    kept_pair_ = pair;
    kept_t_ = t;
  }
#endif

  /// The distance between the partial sums' copies (the offsets keep() leaves count in it).
  static std::size_t copy_stride(int n_bins) { return 16 * static_cast<std::size_t>(n_bins) * n_bins + kPad; }

  /// Whether a value added was not in [0, 255] (NaN and inf included); the
  /// histogram is then meaningless, but the pass stayed in bounds (bin_position).
  bool out_of_range() const { return out_of_range_ != 0; }

  /// The normalised histogram of the `count` pixels added.
  JointHistogram finish(Eigen::Index count) {
    for (int q = 1; q < kCopies; ++q) {
      for (std::size_t b = 0; b < size_; ++b) partial_[b] += partial_[q * copy_stride_ + b];
    }
    if (pairs_) {
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
      to_row_major();
#endif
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
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  /// add_moments' layout of a pair's 16 sums (row r, lane k: the sum at (k ^ (r & 2), k ^ (r & 1))) back to
  /// row-major, in place, for finish(). Not inlined: inlined, it changed how the compiler
  /// contracted finish()'s products A M A^T into multiply-adds, and so their rounding.
  __attribute__((noinline)) void to_row_major();
#endif

#if defined(__AVX512F__) && defined(__AVX512DQ__)
  /// The loop of add() for the chunk's whole vectors of 8 pixels, with the check of
  /// out_of_range (validate.hpp) on the same loads; returns the first pixel left.
  /// The compiler's own vectorisation of that loop was slower for the MI (paired runs).
  int prologue_avx512(const Scalar* values, int m, const int* fb, Scalar* grouped, const int* place);

  /// Loads 8 intensities as Ibar, clamped to [0, nb] as bin_position clamps them (max(v, 0)
  /// is 0 for a NaN), and marks in `bad` the lanes out of [0, 255] (out_of_range,
  /// validate.hpp, on the same load: as unsigned integers, the values above 255 and below
  /// -0.0, NaN and inf included).
  struct ScaledLoad;

  /// u0_ ... u3_[c .. c + 8) = bernstein3(t) and pair_[c .. c + 8) = the moments' offsets of
  /// (fa, fb), pixel c + l in copy l mod kCopies, for 8 clamped Ibar v and their fb.
  MIVS_ALWAYS_INLINE void store_weights(int c, __m512d v, __m256i fb);

  /// The weights of the bins b - 1 .. b + 3 of a pixel at x' = Ibar - b in [0, 2] from
  /// (1, x', x'^2, x'^3, (x' - 1)+^3): on [0, 1) the cubics of parzen_weights(x'), and on
  /// [1, 2] the same cubics continued plus J (x' - 1)^3, J = (1, -4, 6, -4, 1) / 6 the jumps
  /// of the B-spline's third derivative / 6 (the spline is C2, so they are all that changes).
  static const Eigen::Matrix<Scalar, 5, 5>& window_weights();

  /// The b maximising counts[b] + counts[b + 1], the first of equals.
  static int best_window(const int* counts, int nb);

  /// A pass of add_group over x, ts [0, m): the pixels in bins b or b + 1 (x' = x - b in
  /// [0, 2), or [0, 2] when b + 1 is the top bin; x' is exact, as Ibar - first is) have
  /// their 16 power moments sum x'^i t*^j and 4 of (x' - 1)+^3 t*^j summed in the lanes of
  /// window_cells_[b] (window_weights() turns them into the 5 x 4 bins they touch): 9
  /// multiply-adds, 7 masked adds and 6 products per vector. The others' x and t* are
  /// compressed into qx, qt (whole vectors: they hold m + 8 values); returns their number,
  /// with (kCount) counts[a] += how many of the m pixels are in bin a.
  template <bool kCount>
  int add_window(const Scalar* x, const Scalar* ts, int m, int b, Scalar* qx, Scalar* qt, int* counts);

  /// add_moments for `count` (at most kChunk) pixels of the group fb from their x and t*
  /// (qx, qt, whole vectors).
  void add_queue(const Scalar* qx, const Scalar* qt, int count, int fb);

#endif

#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  /// The loop of add() below for the chunk's whole vectors of 4 pixels, the same operations
  /// on 4 lanes (bin_position, t, the pair offsets), with the check of out_of_range on the
  /// same loads; returns the first pixel left.
  int prologue_avx2(const Scalar* values, int m, const int* fb);

  /// add_moments() in AVX2 builds: both pixels' weights formed in registers from t and t*,
  /// four pixels at a time, the 16 products as four rows that pair u or its halves swapped
  /// with u* or its neighbours swapped (add_products; to_row_major() puts them in place).
  void add_moments_avx2(int m, const Scalar* tb);
#endif

  /// sums[pair_[c] ...] += bernstein3(current) bernstein3(reference)^T (16 values, row-major) for
  /// the chunk's m pixels; tb: the reference pixels' offsets t*.
  void add_moments(int m, const Scalar* tb) {
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
    add_moments_avx2(m, tb);
#else
    Scalar* base = partial_;
#if defined(__AVX2__)
    // AVX-512 builds: four 4-wide multiply-adds per pixel (two 8-wide ones with their lane
    // broadcasts, half the stores, measured the same), the reference's weights formed in the
    // register from t*: (s, s, t, t)^2 (s, t, s, t) = bernstein3(t*), rounded as bernstein3 rounds it, in
    // place of a transposition of four pixels' weights through memory (faster in paired runs).
    const __m256d one = _mm256_set1_pd(1.0);
#pragma GCC unroll 4  // faster for the MI value in paired runs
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
#if defined(__AVX2__) && !(defined(__AVX512F__) && defined(__AVX512DQ__))
  /// The chunk's pair offsets and t (add_moments forms the weights from t): in pair_buf_,
  /// t_buf_, or in the caller's arrays given to keep().
  int* pair_ = nullptr;
  Scalar* t_ = nullptr;
  int* kept_pair_ = nullptr;
  Scalar* kept_t_ = nullptr;
  alignas(64) int pair_buf_[kChunk];
  alignas(64) Scalar t_buf_[kChunk];
#else
  alignas(64) int pair_[kChunk];
  alignas(64) Scalar u0_[kChunk], u1_[kChunk], u2_[kChunk], u3_[kChunk], ibar_[kChunk];
#if !defined(__AVX2__)
  alignas(64) Scalar w_[4 * kChunk];  ///< the reference's weights of the chunk (AVX-512 forms them in registers)
#endif
#endif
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

}  // namespace
}  // namespace mivs

#include "histogram_avx2.hpp"     // the AVX2 members, defined after the class
#include "histogram_grouped.hpp"  // the AVX-512 members, defined after the class
