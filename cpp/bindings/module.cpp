// The _core_<path> extensions: one per instruction-set path (CMakeLists.txt), the same
// bindings around the kernel compiled for that path; each bind_<topic>.cpp adds its part.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>
#include <vector>

#include "mivs/histogram.hpp"
#include "mivs/types.hpp"
#include "mivs/validate.hpp"

namespace py = pybind11;

void bind_bspline(py::module_& m);
void bind_mi(py::module_& m);
void bind_photometric(py::module_& m);
void bind_interaction(py::module_& m);
void bind_warped(py::module_& m);

namespace {

/// The instruction-set paths this CPU (and its OS) can run, best first. Compiled at the
/// baseline instruction set in every module, so any module can answer on any x86-64 CPU.
std::vector<std::string> cpu_paths() {
  std::vector<std::string> paths;
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  __builtin_cpu_init();
  if (__builtin_cpu_supports("x86-64-v4")) paths.emplace_back("avx512");
  if (__builtin_cpu_supports("x86-64-v3")) paths.emplace_back("avx2");
#endif
  paths.emplace_back("portable");
  return paths;
}

}  // namespace


PYBIND11_MODULE(MIVS_MODULE, m) {
  m.doc() = "C++ core of mivs: mutual information, its twist derivatives, photometric terms (the " MIVS_KERNEL_PATH
            " instruction-set path).";
  m.attr("kernel_path") = MIVS_KERNEL_PATH;
  m.def("cpu_paths", &cpu_paths, "The instruction-set paths this CPU supports, best first.");
  // the limits the kernel enforces, for the Python checks to state the same ranges
  m.attr("MIN_BINS") = mivs::kMinBins;
  m.attr("MAX_BINS") = mivs::kMaxBins;
  m.attr("MIN_DEPTH") = mivs::kMinDepth;
  m.attr("MAX_DEPTH") = mivs::kMaxDepth;
  bind_bspline(m);
  bind_mi(m);
  bind_photometric(m);
  bind_interaction(m);
  bind_warped(m);
  m.def(
      "check_intensities",
      [](const mivs::ImageRef& image, const std::string& name) { mivs::check_intensities(image, name.c_str()); },
      py::arg("image"), py::arg("name"),
      "Raises ValueError naming `name` unless every value is finite and in [0, 255] (one pass, no copy "
      "for C-contiguous float64 input).");
}
