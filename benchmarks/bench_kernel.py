"""Kernel timings at 320x240, single-threaded: medians and ratios (never a CI gate).

    python benchmarks/bench_kernel.py [--repeat 200] [--path avx512|avx2|portable]

Compares the C++ kernel with the vectorised NumPy transcription of the same
equations (tests/python/reference_mi.py) on the same images.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # 6x6 solves need no BLAS threads

import argparse
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

PATHS = ("avx512", "avx2", "portable")
# the kernel's instruction-set path is chosen when mivs is imported: --path first
_pre = argparse.ArgumentParser(add_help=False)
_pre.add_argument("--path", choices=PATHS)
_path = _pre.parse_known_args()[0].path
if _path:
    os.environ["MIVS_KERNEL_PATH"] = _path

import cv2  # noqa: E402
import mivs  # noqa: E402
import numpy as np  # noqa: E402
from kernel_images import kernel_images  # noqa: E402
from mivs import _core  # noqa: E402
from mivs._machine import cpu_description  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))
import reference_mi  # noqa: E402


class NumpyMIGradient:
    """MI + dMI/dv the way a careful NumPy user writes it: B-spline weights as
    (N, 4) arrays, np.bincount for the joint histogram, fancy indexing for
    G_ij, image gradients and L_x by slicing; the reference's bins are cached."""

    def __init__(self, reference, camera, depth, border, bins=8):
        self.bins, self.border, self.camera, self.depth = bins, border, camera, depth
        self.stride = bins + 3
        h, w = reference.shape
        v, u = np.mgrid[border : h - border, border : w - border]
        self.x = ((u - camera.u0) / camera.px).ravel()
        self.y = ((v - camera.v0) / camera.py).ravel()
        self.fb, self.wb = self._weights(reference[border : h - border, border : w - border].ravel())[:2]
        m = np.arange(4)
        self.offsets = m[:, None] * self.stride + m[None, :]  # (4, 4)

    def _weights(self, values):
        ibar = np.clip(values * self.bins / 255.0, 0, self.bins)
        f = np.minimum(np.floor(ibar), self.bins - 1).astype(np.int64)
        t = ibar - f
        s = 1 - t
        w = np.stack([s**3 / 6, 2 / 3 - t**2 + t**3 / 2, 2 / 3 - s**2 + s**3 / 2, t**3 / 6], 1)
        dw = np.stack([-s**2 / 2, -2 * t + 1.5 * t**2, 2 * s - 1.5 * s**2, t**2 / 2], 1)
        return f, w, dw

    def __call__(self, image):
        b, cam = self.border, self.camera
        inner = image[b:-b, b:-b]
        fa, wa, dwa = self._weights(inner.ravel())
        idx = (fa * self.stride + self.fb)[:, None, None] + self.offsets  # (N, 4, 4)
        wgt = wa[:, :, None] * self.wb[:, None, :]
        n = fa.size
        p = np.bincount(idx.ravel(), wgt.ravel(), minlength=self.stride**2) / n
        p2 = p.reshape(self.stride, self.stride)
        pi = p2.sum(1)
        with np.errstate(divide="ignore", invalid="ignore"):
            g = np.where(p2 > 0, np.log(p2 / pi[:, None]), 0.0).ravel()
            pj = p2.sum(0)
            mi = np.nansum(p2 * np.log(p2 / np.outer(pi, pj)))
        s = np.einsum("km,kn,kmn->k", dwa, self.wb, g[idx])
        ix = 0.5 * (image[b:-b, b + 1 : image.shape[1] - b + 1] - image[b:-b, b - 1 : -b - 1]).ravel() * cam.px
        iy = 0.5 * (image[b + 1 : image.shape[0] - b + 1, b:-b] - image[b - 1 : -b - 1, b:-b]).ravel() * cam.py
        x, y, iz = self.x, self.y, 1.0 / self.depth
        J = np.stack([ix * iz, iy * iz, -(ix * x + iy * y) * iz, -(ix * x * y + iy * (1 + y * y)),
                      ix * (1 + x * x) + iy * x * y, iy * x - ix * y], 1)
        return mi, (s @ J) * self.bins / 255.0 / n


def median_ms(fn, repeat):
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def paired_ratio(slow, fast, rounds, batch=50):
    """Median over rounds of time(slow) / median time(fast), each round timing one call
    of `slow` and then `batch` calls of `fast`: both sides see the same load of the
    moment, which separate medians taken seconds apart on a shared machine do not."""
    slow(), fast()  # warm-up
    ratios = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        slow()
        t_slow = time.perf_counter() - t0
        fast_times = []
        for _ in range(batch):
            t0 = time.perf_counter()
            fast()
            fast_times.append(time.perf_counter() - t0)
        ratios.append(t_slow / statistics.median(fast_times))
    return statistics.median(ratios)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--path", choices=PATHS, help="the kernel's instruction-set path (default: the best this CPU runs)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)

    camera, scene, w_T_cd, ref, img = kernel_images()
    servo = mivs.MIServo(ref, camera)
    photo = mivs.PhotometricServo(ref, camera)
    kernel = servo._kernel  # the C++ object, on the prefiltered image
    pimg = mivs.prefilter(img)
    n = args.repeat

    rows = [
        ("MI value (kernel)", median_ms(lambda: kernel.value(pimg), n)),
        ("MI + gradient (kernel, eq. 21 work)", median_ms(lambda: kernel.derivatives(pimg, kind="none"), n)),
        ("MI + gradient + full Hessian (kernel)",
         median_ms(lambda: kernel.derivatives(pimg, kind="full"), max(n // 4, 5))),
        ("MI + gradient + eq. (22) Hessian (kernel)",
         median_ms(lambda: kernel.derivatives(pimg, kind="approx"), max(n // 4, 5))),
        ("prefilter (OpenCV 5x5 Gaussian)", median_ms(lambda: mivs.prefilter(img), n)),
        ("MIServo.velocity, eq. (21), from the raw image", median_ms(lambda: servo.velocity(img), n)),
    ]
    faults, builds = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, max(n // 10, 5)
    construction_ms = median_ms(lambda: mivs.MIServo(ref, camera), builds)
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults) / (builds + 1)  # + the warm-up
    rows += [
        ("MIServo construction (prefilter + H*)", construction_ms),
        ("PhotometricServo.velocity (LM, L_I at I*)", median_ms(lambda: photo.velocity(img), n)),
        ("planar render (OpenCV perspectiveTransform + remap)", median_ms(lambda: scene.render(w_T_cd), n)),
    ]
    # NumPy: the careful vectorised version, checked against the kernel, and the test oracle
    numpy_grad = NumpyMIGradient(servo.reference, camera, 1.0, servo.border)
    mi_np, g_np = numpy_grad(pimg)
    d = kernel.derivatives(pimg, kind="none")
    assert abs(mi_np - d.value) < 1e-10 and np.allclose(g_np, d.gradient, rtol=1e-9, atol=1e-12)
    numpy_ms = median_ms(lambda: numpy_grad(pimg), max(n // 10, 5))
    rows.append(("NumPy, vectorised (bincount): MI + gradient", numpy_ms))
    a, J, _, (r, c) = reference_mi.camera_image_model(pimg, camera, 1.0, border=servo.border,
                                                      second_order=False)
    b = servo.reference[r, c]
    oracle = median_ms(lambda: reference_mi.mi_derivatives(a, b, J, bins=8, kind="none"), max(n // 40, 3))
    rows.append(("NumPy test oracle (dense einsum): MI + gradient", oracle))

    print(f"machine: {cpu_description()}, {os.cpu_count()} cpus, "
          f"Python {platform.python_version()}, numpy {np.__version__}, mivs {mivs.__version__}")
    print(f"kernel path: {_core.PATH} (this CPU runs {', '.join(_core.SUPPORTED)})")
    print(f"images 320x240 ({servo.pixel_count} pixels used), single-threaded, median of {n} runs\n")
    print("| work | ms |\n|---|---|")
    for name, ms in rows:
        print(f"| {name} | {ms:.3f} |")
    grad = rows[1][1]
    rounds = max(n // 10, 5)
    paired = paired_ratio(lambda: numpy_grad(pimg), lambda: kernel.derivatives(pimg, kind="none"), rounds)
    print(f"\nratio NumPy (bincount) / kernel, MI + gradient: {numpy_ms / grad:.0f}x "
          f"(of the medians above); {paired:.0f}x (median of {rounds} paired rounds)")
    print(f"ratio NumPy test oracle / kernel, MI + gradient: {oracle / grad:.0f}x")
    print(f"ratio full Hessian / gradient: {rows[2][1] / grad:.1f}x")
    print(f"ratio construction / gradient: {construction_ms / grad:.1f}x ({faults:.0f} page faults per construction; "
          "benchmarks/bench_construction.py: with its memory fresh and reused)")


if __name__ == "__main__":
    main()
