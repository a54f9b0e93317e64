#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>

#include "mivs/image_gradient.hpp"
#include "mivs/mutual_information.hpp"

namespace py = pybind11;
using mivs::ImageRef;

namespace {

constexpr const char* kKernelDoc = R"doc(
MI between images and a reference fixed at construction, with derivatives with
respect to the camera twist for a scene at constant depth [DM11, Secs. III-IV].

Images are (H, W) float64 arrays in [0, 255], used as given (no prefilter here).
C-contiguous float64 arrays are not copied; others are copied.
)doc";

constexpr const char* kDerivativesDoc = R"doc(
MI, gradient dMI/dv (6,) and Hessian d2MI/dv2 (6, 6).

kind: "none" (Hessian left zero), "full" (exact, eqs. 17-20) or "approx" (eq. 22).
)doc";

py::tuple histogram_tuple(const mivs::JointHistogram& h) {
  Eigen::Map<const mivs::RowMatrixXd> joint(h.joint.data(), h.stride, h.stride);
  Eigen::Map<const Eigen::VectorXd> cur(h.current.data(), h.stride);
  Eigen::Map<const Eigen::VectorXd> ref(h.reference.data(), h.stride);
  return py::make_tuple(mivs::RowMatrixXd(joint), Eigen::VectorXd(cur), Eigen::VectorXd(ref));
}

}  // namespace

// module_local: each instruction-set module (module.cpp) registers its own copy of the types.
void bind_mi(py::module_& m) {
  py::class_<mivs::MIDerivatives>(m, "MIDerivatives", py::module_local(), "MI value with its gradient and Hessian.")
      .def_readonly("value", &mivs::MIDerivatives::value)
      .def_readonly("gradient", &mivs::MIDerivatives::gradient)
      .def_readonly("hessian", &mivs::MIDerivatives::hessian);

  py::class_<mivs::MIKernel>(m, "MIKernel", py::module_local(), kKernelDoc)
      .def(py::init([](const ImageRef& reference, std::optional<mivs::RowMatrixXu8> mask,
                       double px, double py, double u0, double v0, double depth, int bins,
                       int border, std::optional<mivs::RowMatrixXd> depth_map) {
             return mivs::MIKernel(reference, mask, mivs::Intrinsics{px, py, u0, v0}, depth, bins,
                                   border, depth_map);
           }),
           py::arg("reference"), py::arg("mask") = py::none(), py::kw_only(), py::arg("px"),
           py::arg("py"), py::arg("u0"), py::arg("v0"), py::arg("depth"), py::arg("bins") = 8,
           py::arg("border") = mivs::kBorder, py::arg("depth_map") = py::none())
      .def(
          "value",
          [](const mivs::MIKernel& k, const ImageRef& image) {
            py::gil_scoped_release release;
            return k.value(image);
          },
          py::arg("image"), "MI(I, I*) [DM11, eq. (10)].")
      .def(
          "derivatives",
          [](const mivs::MIKernel& k, const ImageRef& image, const std::string& kind) {
            const mivs::HessianKind hk = mivs::parse_hessian_kind(kind);
            py::gil_scoped_release release;
            return k.derivatives(image, hk);
          },
          py::arg("image"), py::kw_only(), py::arg("kind") = "none", kDerivativesDoc)
      .def(
          "histogram",
          [](const mivs::MIKernel& k, const ImageRef& image) {
            return histogram_tuple(k.histogram(image));
          },
          py::arg("image"),
          "(p_ij, p_i, p_j): joint and marginal probabilities, bins -1 ... Nc + 1 [eq. (13)].")
      .def(
          "entropies",
          [](const mivs::MIKernel& k, const ImageRef& image) {
            const mivs::Entropies e = mivs::entropies(k.histogram(image));
            return py::make_tuple(e.current, e.reference, e.joint);
          },
          py::arg("image"), "(H(I), H(I*), H(I, I*)) [DM11, eqs. (6), (7)], natural log.")
      .def_property_readonly("pixel_count", &mivs::MIKernel::pixel_count)
      .def_property_readonly("bins", &mivs::MIKernel::n_bins)
      .def_property_readonly("depth", &mivs::MIKernel::depth);

  m.def(
      "mi_derivatives",
      [](const Eigen::Ref<const Eigen::VectorXd>& image,
         const Eigen::Ref<const Eigen::VectorXd>& reference,
         const Eigen::Ref<const mivs::RowMatrixX6d>& J_I_v,
         std::optional<mivs::RowMatrixXd> d2I_dv2, int bins, const std::string& kind) {
        const mivs::HessianKind hk = mivs::parse_hessian_kind(kind);
        py::gil_scoped_release release;
        return mivs::mi_derivatives(image, reference, J_I_v, d2I_dv2 ? &*d2I_dv2 : nullptr, bins,
                                    hk);
      },
      py::arg("image"), py::arg("reference"), py::arg("J_I_v"), py::arg("d2I_dv2") = py::none(),
      py::kw_only(), py::arg("bins") = 8, py::arg("kind") = "full",
      R"doc(
MI derivatives for per-pixel image derivatives given as arrays: image, reference (N,)
in [0, 255], J_I_v (N, 6) = dI/dv, d2I_dv2 (N, 36) symmetric d2I/dv2 per pixel or None
(zero: exact for an image linear in v).
)doc");

  m.def(
      "mutual_information_256",
      [](const ImageRef& image, const ImageRef& reference) {
        py::gil_scoped_release release;
        return mivs::mutual_information_256(image, reference);
      },
      py::arg("image"), py::arg("reference"),
      "Hard-binned MI on 256 grey levels (Kronecker phi), intensities rounded [DM11, Sec. III-A].");
}
