"""Builds the C++ unit tests (tests/cpp, GoogleTest) of every instruction-set path with
AddressSanitizer and UndefinedBehaviorSanitizer, and runs those this CPU can run: the
kernel must be sanitizer-clean on every path. A path the CPU cannot run is still compiled.

Needs cmake, a C++ compiler, GoogleTest and Eigen (Debian: libgtest-dev libeigen3-dev).
Left out of the default run (a few minutes of compiling); ``.ci/run`` runs it as a step
of its own: ``python -m pytest -m sanitizer``.
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from mivs import _core

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1", "UBSAN_OPTIONS": "print_stacktrace=1"}

pytestmark = [pytest.mark.sanitizer, pytest.mark.xdist_group("sanitizer")]  # one build, one process


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    cmake = shutil.which("cmake")
    assert cmake, "cmake is needed to build the C++ tests"
    build = tmp_path_factory.mktemp("sanitized")
    configure = [cmake, "-S", str(ROOT), "-B", str(build), "-DMIVS_PYTHON=OFF", "-DMIVS_BUILD_TESTS=ON",
                 "-DMIVS_SANITIZE=ON", "-DMIVS_WERROR=ON", "-DCMAKE_BUILD_TYPE=Debug"]
    if shutil.which("ninja"):
        configure += ["-G", "Ninja"]
    for cmd in (configure, [cmake, "--build", str(build), "-j2"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=1800)
        assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return build


@pytest.mark.parametrize("path", _core.BUILT)
def test_cpp_unit_tests_pass_under_asan_and_ubsan(build, path):
    binary = build / f"mivs_tests_{path}"
    assert binary.exists(), f"the {path} path did not build"
    if path not in _core.SUPPORTED:
        return  # compiled (with -Werror) above; its instructions do not run on this CPU
    proc = subprocess.run([str(binary)], capture_output=True, text=True, env=ENV, timeout=600)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    assert "[  PASSED  ]" in proc.stdout
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr
