#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>
#include <vector>

#include "mivs/warped_mi.hpp"

namespace py = pybind11;

void bind_warped(py::module_& m) {
  m.def(
      "warped_mutual_information",
      [](const mivs::ImageRef& image, const mivs::ImageRef& reference,
         const py::array_t<double, py::array::c_style | py::array::forcecast>& homographies, int bins) {
        if (homographies.ndim() != 3 || homographies.shape(1) != 3 || homographies.shape(2) != 3) {
          std::string shape;
          for (py::ssize_t d = 0; d < homographies.ndim(); ++d) {
            shape += (d ? ", " : "") + std::to_string(homographies.shape(d));
          }
          throw std::invalid_argument("homographies: expected an (n, 3, 3) array, got shape (" + shape + ")");
        }
        const auto n = static_cast<std::size_t>(homographies.shape(0));
        std::vector<mivs::Matrix3> hs(n);
        const double* data = homographies.data();
        for (std::size_t i = 0; i < n; ++i) hs[i] = Eigen::Map<const mivs::Matrix3>(data + 9 * i);
        std::vector<mivs::WarpedScore> scores;
        {
          py::gil_scoped_release release;
          scores = mivs::warped_mutual_information(image, reference, hs, bins);
        }
        const auto count = static_cast<py::ssize_t>(n);
        py::array_t<double> value(count), overlap(count), h_current(count), h_reference(count);
        auto v = value.mutable_unchecked<1>();
        auto o = overlap.mutable_unchecked<1>();
        auto hc = h_current.mutable_unchecked<1>();
        auto hr = h_reference.mutable_unchecked<1>();
        for (py::ssize_t i = 0; i < count; ++i) {
          const mivs::WarpedScore& s = scores[static_cast<std::size_t>(i)];
          v(i) = s.value;
          o(i) = s.overlap;
          hc(i) = s.current_entropy;
          hr(i) = s.reference_entropy;
        }
        return py::make_tuple(value, overlap, h_current, h_reference);
      },
      py::arg("image"), py::arg("reference"), py::arg("homographies"), py::kw_only(), py::arg("bins") = 8,
      R"doc(
MI between `reference` and `image` warped by each of `homographies` (n, 3, 3), in one call.

Candidate i maps a reference pixel (u, v) to the image point H_i (u, v, 1)^T; the image is
sampled there (bilinear) wherever that point lies in front of the camera and inside the
image, and the MI (Parzen histogram of `bins` bins, eq. 13) is taken over those pixels.
Returns (mi, overlap, h_image, h_reference), each (n,): overlap is the fraction of
reference pixels kept, h_image and h_reference the entropies H(Iw) and H(I*) over them
(eq. 6; all 0 where no pixel is kept). Images are (H, W) float64 in [0, 255]; they may differ in size.
)doc");
}
