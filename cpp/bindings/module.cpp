// The _core extension: each bind_<topic>.cpp adds its part; no math here.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <string>

#include "mivs/validate.hpp"

namespace py = pybind11;

void bind_bspline(py::module_& m);
void bind_mi(py::module_& m);
void bind_photometric(py::module_& m);
void bind_interaction(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "C++ core of mivs: mutual information, its twist derivatives, photometric terms.";
  bind_bspline(m);
  bind_mi(m);
  bind_photometric(m);
  bind_interaction(m);
  m.def(
      "check_intensities",
      [](const mivs::ImageRef& image, const std::string& name) { mivs::check_intensities(image, name.c_str()); },
      py::arg("image"), py::arg("name"),
      "Raises ValueError naming `name` unless every value is finite and in [0, 255] (one pass, no copy "
      "for C-contiguous float64 input).");
}
