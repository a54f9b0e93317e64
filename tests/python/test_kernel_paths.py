"""Every instruction-set path this CPU runs gives the portable path's results.

The paths sum in the same order (kLanes partial sums, added in a fixed order), so what
differs is only where a path uses fused multiply-adds (its FMA intrinsics, and the a * b + c
that the compiler contracts where the instruction set has FMA: GCC's -ffp-contract=fast):
results agree to 1e-12 (relative), far below the 1e-10 the kernel is held to against the
NumPy oracle. The paths the CPU runs are those its flags in /proc/cpuinfo give.
"""

import importlib.util
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import smooth_random_image
from mivs import _core

#: Relative agreement of a SIMD path with the portable one.
PATH_RTOL = 1e-12

FAST = [p for p in _core.SUPPORTED if p != "portable"]


def _close(a, b, rtol=PATH_RTOL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(np.abs(b).max(), 1e-300)
    assert np.abs(a - b).max() <= rtol * scale, (a, b)


def _images(rng, shape=(120, 160)):
    ref = smooth_random_image(rng, shape, sigma=2.0)
    img = np.clip(np.roll(ref, (2, -3), axis=(0, 1)) * 0.9 + 12.0 + rng.normal(0, 2, shape), 0, 255)
    return ref, img


def test_the_path_in_use_is_the_forced_one_or_the_best_one_the_cpu_runs():
    assert _core.PATH == (os.environ.get("MIVS_KERNEL_PATH") or _core.SUPPORTED[0])
    assert _core.load().kernel_path == _core.PATH
    assert set(_core.SUPPORTED) <= set(_core.BUILT)


# the x86-64 psABI's levels as Linux names their features in /proc/cpuinfo (pni: SSE3, abm: LZCNT);
# Linux lists AVX and AVX-512 only where the kernel saves their registers
X86_64_V3_FLAGS = {"pni", "ssse3", "cx16", "sse4_1", "sse4_2", "popcnt", "lahf_lm", "fma", "movbe", "avx", "f16c",
                   "bmi1", "avx2", "bmi2", "abm"}
X86_64_V4_FLAGS = X86_64_V3_FLAGS | {"avx512f", "avx512dq", "avx512cd", "avx512bw", "avx512vl"}


@pytest.mark.skipif(platform.system() != "Linux" or platform.machine() != "x86_64",
                    reason="the oracle is Linux's /proc/cpuinfo on x86-64")
def test_the_paths_the_cpu_runs_are_those_its_flags_give():
    lines = [line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags")]
    flags = set.intersection(*(set(line.partition(":")[2].split()) for line in lines))
    expected = [path for path, need in (("avx512", X86_64_V4_FLAGS), ("avx2", X86_64_V3_FLAGS)) if need <= flags]
    assert _core.load("portable").cpu_paths() == [*expected, "portable"], sorted(X86_64_V4_FLAGS - flags)


def test_a_path_the_cpu_cannot_run_or_an_unknown_one_is_refused():
    with pytest.raises(ValueError, match="MIVS_KERNEL_PATH: expected one of"):
        _core.load("sse9")
    missing = [p for p in _core.PATHS if p not in _core.SUPPORTED]
    for path in missing:
        with pytest.raises(ValueError, match="MIVS_KERNEL_PATH"):
            _core.load(path)


@pytest.mark.parametrize("path", FAST)
@pytest.mark.parametrize("bins", [4, 8, 16, 32, 33])  # 32, 33: either side of the per-pair passes' limit
@pytest.mark.parametrize("with_mask", [False, True])
def test_mi_kernel_equals_the_portable_path(rng, path, bins, with_mask):
    ref, img = _images(rng)
    mask = None
    if with_mask:
        mask = (rng.random(ref.shape) > 0.2).astype(np.uint8)
    depth_map = 1.0 + 0.3 * smooth_random_image(rng, ref.shape, sigma=8.0) / 255.0
    cam = {"px": 150.0, "py": 150.0, "u0": 79.5, "v0": 59.5, "depth": 1.0, "bins": bins, "border": 2}
    for extra in ({}, {"depth_map": depth_map}):
        fast = _core.load(path).MIKernel(ref, mask, **cam, **extra)
        slow = _core.load("portable").MIKernel(ref, mask, **cam, **extra)
        _close(fast.value(img), slow.value(img))
        for kind in ("none", "full", "approx"):
            f, s = fast.derivatives(img, kind=kind), slow.derivatives(img, kind=kind)
            _close(f.value, s.value)
            _close(f.gradient, s.gradient)
            _close(f.hessian, s.hessian)
        for a, b in zip(fast.histogram(img), slow.histogram(img), strict=True):
            _close(a, b)


@pytest.mark.parametrize("path", FAST)
def test_generic_terms_and_photometric_kernel_equal_the_portable_path(rng, path):
    ref, img = _images(rng, (60, 80))
    fast, slow = _core.load(path), _core.load("portable")
    n = ref.size
    J = rng.normal(size=(n, 6))
    d2 = rng.normal(size=(n, 6, 6))
    d2 = (d2 + d2.transpose(0, 2, 1)).reshape(n, 36)
    f = fast.mi_derivatives(img.ravel(), ref.ravel(), J, d2, bins=8, kind="full")
    s = slow.mi_derivatives(img.ravel(), ref.ravel(), J, d2, bins=8, kind="full")
    _close(f.gradient, s.gradient)
    _close(f.hessian, s.hessian)
    assert fast.mutual_information_256(img, ref) == pytest.approx(slow.mutual_information_256(img, ref), rel=PATH_RTOL)
    cam = {"px": 100.0, "py": 100.0, "u0": 39.5, "v0": 29.5, "depth": 1.0, "border": 3}
    pf, ps = fast.PhotometricKernel(ref, None, **cam), slow.PhotometricKernel(ref, None, **cam)
    _close(pf.cost(img), ps.cost(img))
    for a, b in zip(pf.terms(img, with_normal=True), ps.terms(img, with_normal=True), strict=True):
        _close(a, b)


@pytest.mark.parametrize(("path", "banned"), [("portable", ("ymm", "zmm")), ("avx2", ("zmm",))])
def test_a_module_holds_no_instructions_of_a_wider_path(path, banned):
    """The portable module runs on any x86-64 CPU: no AVX register anywhere in it (inline
    code shared with another path included); the AVX2 one has no AVX-512 register."""
    if path not in _core.BUILT:
        pytest.skip(f"the {path} path is not built on this platform")
    objdump = shutil.which("objdump")
    assert objdump, "objdump (binutils, installed with g++) is needed"
    so = importlib.util.find_spec(f"mivs._core_{path}").origin
    text = subprocess.run([objdump, "-d", "--no-show-raw-insn", so], capture_output=True, text=True,
                          check=True).stdout
    for reg in banned:
        assert f"%{reg}" not in text, f"{path} module uses {reg} registers"


@pytest.mark.parametrize("path", _core.SUPPORTED)
def test_mivs_kernel_path_forces_a_path(path):
    env = {**os.environ, "MIVS_KERNEL_PATH": path}
    out = subprocess.run([sys.executable, "-c", "from mivs import _core; print(_core.PATH)"], env=env,
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == path


def test_mivs_kernel_path_naming_no_path_is_a_clear_error():
    env = {**os.environ, "MIVS_KERNEL_PATH": "neon9"}
    proc = subprocess.run([sys.executable, "-c", "import mivs"], env=env, capture_output=True, text=True)
    assert proc.returncode != 0
    assert "MIVS_KERNEL_PATH: expected one of avx512, avx2, portable, got 'neon9'" in proc.stderr
