#include "mivs/histogram.hpp"

#include <cmath>

namespace mivs {

namespace {

/// -sum p log p over a probability vector, with 0 log 0 = 0.
Scalar shannon_entropy(const std::vector<Scalar>& p) {
  Scalar h = 0.0;
  for (const Scalar q : p) {
    if (q > 0.0) h -= q * std::log(q);
  }
  return h;
}

}  // namespace

void JointHistogram::normalise(Scalar count) {
  const Scalar inv = 1.0 / count;
  std::fill(current.begin(), current.end(), 0.0);
  std::fill(reference.begin(), reference.end(), 0.0);
  for (int i = 0; i < stride; ++i) {
    for (int j = 0; j < stride; ++j) {
      Scalar& p = joint[bin_index(i, j)];
      p *= inv;
      current[i] += p;
      reference[j] += p;
    }
  }
}

Entropies entropies(const JointHistogram& h) {
  return {shannon_entropy(h.current), shannon_entropy(h.reference), shannon_entropy(h.joint)};
}

Scalar mutual_information(const JointHistogram& h) {
  Scalar mi = 0.0;
  for (int i = 0; i < h.stride; ++i) {
    for (int j = 0; j < h.stride; ++j) {
      const Scalar p = h.joint[h.bin_index(i, j)];
      if (p > 0.0) mi += p * std::log(p / (h.current[i] * h.reference[j]));
    }
  }
  return mi;
}

std::vector<Scalar> log_ratio_table(const JointHistogram& h) {
  std::vector<Scalar> g(h.joint.size(), 0.0);
  for (int i = 0; i < h.stride; ++i) {
    for (int j = 0; j < h.stride; ++j) {
      const int k = h.bin_index(i, j);
      if (h.joint[k] > 0.0) g[k] = std::log(h.joint[k] / h.current[i]);
    }
  }
  return g;
}

}  // namespace mivs
