// The cubic B-spline Parzen window and the per-bin weights built on it.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "mivs/bspline.hpp"

namespace {

constexpr double kStep = 6e-6;  // cbrt(eps): central differences
constexpr double kFdTol = 1e-7;

TEST(Bspline, PartitionOfUnity) {
  std::mt19937_64 gen(7);
  std::uniform_real_distribution<double> u(0.0, 8.0);
  for (int trial = 0; trial < 200; ++trial) {
    const double x = u(gen);
    double s0 = 0, s1 = 0, s2 = 0;
    for (int i = -3; i <= 12; ++i) {
      s0 += mivs::bspline3(i - x);
      s1 += mivs::bspline3_d1(i - x);
      s2 += mivs::bspline3_d2(i - x);
    }
    EXPECT_NEAR(s0, 1.0, 1e-14);
    EXPECT_NEAR(s1, 0.0, 1e-14);
    EXPECT_NEAR(s2, 0.0, 1e-14);
  }
}

TEST(Bspline, DerivativesMatchFiniteDifferences) {
  for (double t = -2.3; t <= 2.3; t += 0.0137) {
    if (std::abs(t - std::round(t)) < 1e-3) continue;  // the second derivative has kinks at knots
    const double d1 = (mivs::bspline3(t + kStep) - mivs::bspline3(t - kStep)) / (2 * kStep);
    const double d2 = (mivs::bspline3_d1(t + kStep) - mivs::bspline3_d1(t - kStep)) / (2 * kStep);
    EXPECT_NEAR(mivs::bspline3_d1(t), d1, kFdTol) << "t = " << t;
    EXPECT_NEAR(mivs::bspline3_d2(t), d2, kFdTol) << "t = " << t;
  }
}

TEST(Bspline, BinWeightsAreTheKernelAtTheTouchedBins) {
  const int n_bins = 8;
  for (double ibar = 0.0; ibar <= n_bins; ibar += 0.0731) {
    const mivs::BinPosition p = mivs::bin_position(ibar, n_bins);
    const mivs::Weights4 w = mivs::parzen_weights(p.t);
    const mivs::Weights4 dw = mivs::parzen_weights_d1(p.t);
    const mivs::Weights4 d2w = mivs::parzen_weights_d2(p.t);
    for (int m = 0; m < 4; ++m) {
      const double bin = p.first - 1 + m;  // array index first + m holds bin value first - 1 + m
      EXPECT_NEAR(w[m], mivs::bspline3(bin - ibar), 1e-15);
      EXPECT_NEAR(dw[m], -mivs::bspline3_d1(bin - ibar), 1e-15);
      EXPECT_NEAR(d2w[m], mivs::bspline3_d2(bin - ibar), 1e-15);
    }
  }
}

TEST(Bspline, BernsteinFormsGiveTheSameWeights) {
  for (double t = 0.0; t <= 1.0; t += 0.0173) {
    const Eigen::Matrix<double, 4, 1> w = mivs::parzen_from_bernstein3() * mivs::bernstein3(t).matrix();
    const Eigen::Matrix<double, 4, 1> dw = mivs::parzen_d1_from_bernstein2() * mivs::bernstein2(t).matrix();
    for (int m = 0; m < 4; ++m) {
      EXPECT_NEAR(w[m], mivs::parzen_weights(t)[m], 1e-15) << "t = " << t;
      EXPECT_NEAR(dw[m], mivs::parzen_weights_d1(t)[m], 1e-15) << "t = " << t;
    }
    EXPECT_TRUE((mivs::bernstein3(t) >= 0.0).all());
  }
  EXPECT_TRUE((mivs::parzen_from_bernstein3().array() >= 0.0).all());  // no cancellation in the histogram
}

TEST(Bspline, TopIntensityStaysInsideTheBins) {
  const mivs::BinPosition p = mivs::bin_position(8.0, 8);
  EXPECT_EQ(p.first, 7);
  EXPECT_DOUBLE_EQ(p.t, 1.0);
  EXPECT_EQ(mivs::bin_position(-3.0, 8).first, 0);  // clamped
}

}  // namespace
