#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>

#include "mivs/image_gradient.hpp"
#include "mivs/photometric.hpp"

namespace py = pybind11;
using mivs::ImageRef;

void bind_photometric(py::module_& m) {
  py::class_<mivs::PhotometricKernel>(
      m, "PhotometricKernel", py::module_local(),
      "SSD cost and the Gauss-Newton terms L_I^T e, L_I^T L_I of photometric servoing [CM11].")
      .def(py::init([](const ImageRef& reference, std::optional<mivs::RowMatrixXu8> mask,
                       double px, double py, double u0, double v0, double depth, int border) {
             return mivs::PhotometricKernel(reference, mask, mivs::Intrinsics{px, py, u0, v0},
                                            depth, border);
           }),
           py::arg("reference"), py::arg("mask") = py::none(), py::kw_only(), py::arg("px"),
           py::arg("py"), py::arg("u0"), py::arg("v0"), py::arg("depth"), py::arg("border") = mivs::kBorder,
           "border: pixels this close to the image edge are left out (at least kBorder = 1).")
      .def(
          "cost",
          [](const mivs::PhotometricKernel& k, const ImageRef& image) {
            py::gil_scoped_release release;
            return k.cost(image);
          },
          py::arg("image"), "sum_k (I_k - I*_k)^2 [DM11, eq. (4)].")
      .def(
          "terms",
          [](const mivs::PhotometricKernel& k, const ImageRef& image, const py::object& interaction_image,
             bool with_normal) {
            mivs::PhotometricTerms t;
            if (interaction_image.is_none()) {
              py::gil_scoped_release release;
              t = k.terms(image, with_normal);
            } else {
              const auto other = interaction_image.cast<ImageRef>();
              py::gil_scoped_release release;
              t = k.terms(image, other, with_normal);
            }
            return py::make_tuple(t.cost, t.rhs, t.normal);
          },
          py::arg("image"), py::arg("interaction_image") = py::none(), py::kw_only(),
          py::arg("with_normal") = false,
          "(cost, L_I^T e, L_I^T L_I) with L_I from the gradients of interaction_image "
          "(None: the reference's).");
}
