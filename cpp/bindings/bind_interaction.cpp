#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "mivs/interaction.hpp"

namespace py = pybind11;

void bind_interaction(py::module_& m) {
  m.def(
      "point_interaction",
      [](double x, double y, double depth) {
        const mivs::PointInteraction L = mivs::point_interaction(x, y, 1.0 / depth);
        mivs::RowMatrixXd out(2, 6);
        out << L.lx, L.ly;
        return out;
      },
      py::arg("x"), py::arg("y"), py::arg("depth"),
      "Interaction matrix L_x (2, 6) of the normalised point (x, y) at depth Z [DM11, Sec. IV-A].");
  m.def(
      "warp_hessian",
      [](double x, double y, double depth) {
        const mivs::WarpHessian w = mivs::warp_hessian(x, y, 1.0 / depth);
        return py::make_tuple(w.gx, w.gy);
      },
      py::arg("x"), py::arg("y"), py::arg("depth"),
      "(d2g_x/dv2, d2g_y/dv2): Hessians of the inverse image motion for a fronto-parallel plane.");
}
