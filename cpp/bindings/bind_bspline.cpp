#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "mivs/bspline.hpp"

namespace py = pybind11;

void bind_bspline(py::module_& m) {
  m.def("bspline3", py::vectorize(&mivs::bspline3), py::arg("t"),
        "Cubic B-spline Parzen window phi(t) = B3(t) [DM11, Fig. 3].");
  m.def("bspline3_d1", py::vectorize(&mivs::bspline3_d1), py::arg("t"),
        "First derivative phi'(t) of the cubic B-spline.");
  m.def("bspline3_d2", py::vectorize(&mivs::bspline3_d2), py::arg("t"),
        "Second derivative phi''(t) of the cubic B-spline.");
}
