"""Builds the C++ unit tests (tests/cpp, GoogleTest) with AddressSanitizer and
UndefinedBehaviorSanitizer and runs them: the kernel must be sanitizer-clean.

Needs cmake, a C++ compiler, GoogleTest and Eigen (Debian: libgtest-dev libeigen3-dev).
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("native", ["ON", "OFF"])  # the SIMD kernels (AVX-512 here) and their portable forms
def test_cpp_unit_tests_pass_under_asan_and_ubsan(tmp_path, native):
    cmake = shutil.which("cmake")
    assert cmake, "cmake is needed to build the C++ tests"
    build = tmp_path / "build"
    configure = [cmake, "-S", str(ROOT), "-B", str(build), "-DMIVS_PYTHON=OFF", "-DMIVS_BUILD_TESTS=ON",
                 "-DMIVS_SANITIZE=ON", "-DMIVS_WERROR=ON", "-DCMAKE_BUILD_TYPE=Debug", f"-DMIVS_NATIVE={native}"]
    if shutil.which("ninja"):
        configure += ["-G", "Ninja"]
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1", "UBSAN_OPTIONS": "print_stacktrace=1"}
    for cmd in (configure, [cmake, "--build", str(build), "-j2"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
        assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    proc = subprocess.run([str(build / "mivs_tests")], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    assert "[  PASSED  ]" in proc.stdout
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr

