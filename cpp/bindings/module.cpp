// The _core_<path> extensions: one per instruction-set path (CMakeLists.txt), the same
// bindings around the kernel compiled for that path; each bind_<topic>.cpp adds its part.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <initializer_list>
#include <string>
#include <vector>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <cpuid.h>
#define MIVS_X86_64 1
#endif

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

#if defined(MIVS_X86_64)
/// The highest x86-64 microarchitecture level whose every feature the CPU and its OS give, of
/// 3 (the avx2 path's -march=x86-64-v3) and 4 (the avx512 path's x86-64-v4); 0 below 3. The
/// features as the x86-64 psABI lists them, from CPUID and XCR0. GCC's
/// __builtin_cpu_supports("x86-64-v3") reads the same bits; clang 14 knows no level names (nor
/// lzcnt, movbe or f16c), so both compilers read them here.
int x86_64_level() {
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  if (__get_cpuid(1, &eax, &ebx, &ecx, &edx) == 0) return 0;
  const unsigned ecx1 = ecx;
  if (__get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx) == 0) return 0;
  const unsigned ebx7 = ebx;
  if (__get_cpuid(0x80000001u, &eax, &ebx, &ecx, &edx) == 0) return 0;
  const unsigned ecx81 = ecx;
  const auto all = [](unsigned reg, std::initializer_list<int> bits) {
    for (const int b : bits) {
      if (((reg >> b) & 1u) == 0) return false;
    }
    return true;
  };
  // v2: SSE3 0, SSSE3 9, CMPXCHG16B 13, SSE4.1 19, SSE4.2 20, POPCNT 23 (leaf 1 ECX), LAHF 0;
  // v3: FMA 12, MOVBE 22, OSXSAVE 27, AVX 28, F16C 29 (leaf 1 ECX), BMI1 3, AVX2 5, BMI2 8 (leaf 7
  // EBX), LZCNT 5 (leaf 0x80000001 ECX)
  if (!all(ecx1, {0, 9, 13, 19, 20, 23, 12, 22, 27, 28, 29}) || !all(ebx7, {3, 5, 8}) || !all(ecx81, {0, 5})) {
    return 0;
  }
  unsigned lo = 0, hi = 0;  // XCR0, which OSXSAVE above says the OS lets us read
  __asm__ volatile("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0u));
  (void)hi;
  if ((lo & 0x6u) != 0x6u) return 0;  // the OS saves the XMM and YMM registers
  // v4: AVX512F 16, AVX512DQ 17, AVX512CD 28, AVX512BW 30, AVX512VL 31 (leaf 7 EBX); the OS saves
  // the opmask and ZMM registers too
  return (all(ebx7, {16, 17, 28, 30, 31}) && (lo & 0xe6u) == 0xe6u) ? 4 : 3;
}
#endif

/// The instruction-set paths this CPU (and its OS) can run, best first. Compiled at the
/// baseline instruction set in every module, so any module can answer on any x86-64 CPU.
std::vector<std::string> cpu_paths() {
  std::vector<std::string> paths;
#if defined(MIVS_X86_64)
  const int level = x86_64_level();
  if (level >= 4) paths.emplace_back("avx512");
  if (level >= 3) paths.emplace_back("avx2");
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
