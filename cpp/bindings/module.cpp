// The _core extension: each bind_<topic>.cpp adds its part; no math here.
#include <pybind11/pybind11.h>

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
}
