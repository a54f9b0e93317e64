"""MIServo construction at 320x240 with its memory fresh and reused: time and page faults.

    python benchmarks/bench_construction.py [--rounds 15] [--batch 20]

A construction prefilters the reference, bins it and computes the full Hessian H* at it;
the servo keeps about 2.4 MB. Whether that memory comes fresh from the system (a page
fault per 4 KiB) or is reused from servos freed before depends on glibc's heap: it hands
memory back when a free leaves enough at the top of the heap, which depends on what else
the process holds. The script sets both states explicitly: "fresh" calls malloc_trim(0)
(untimed) before each construction; "reused" raises glibc's trim and mmap thresholds
(mallopt) so that freed memory stays. Each round times a batch of constructions (each servo
freed before the next) and a batch of MI + gradient calls; the script prints the median
construction, its median ratio to MI + gradient over the rounds and the minor page faults
per construction (getrusage). Linux with glibc only.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import ctypes
import resource
import statistics
import time
from functools import partial

import cv2
import mivs
from kernel_images import kernel_images
from mivs import _core
from mivs._machine import cpu_description

_LIBC = ctypes.CDLL(None)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h


def _batch(fn, n: int, before=None) -> tuple[float, float]:
    """(median ms of n calls of fn, minor page faults per call); before() runs untimed ahead of each."""
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    times = []
    for _ in range(n):
        if before is not None:
            before()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    return 1e3 * statistics.median(times), faults / n


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--batch", type=int, default=20)
    args = ap.parse_args(argv)
    if not hasattr(_LIBC, "malloc_trim"):
        raise SystemExit("bench_construction.py: needs glibc (malloc_trim, mallopt)")
    cv2.setNumThreads(1)
    camera, _, _, ref, img = kernel_images()
    pimg = mivs.prefilter(img)
    kernel = mivs.MIServo(ref, camera)._kernel
    rows = {"fresh": [], "reused": []}
    for name in rows:
        if name == "reused":
            _LIBC.mallopt(M_TRIM_THRESHOLD, 1 << 29)
            _LIBC.mallopt(M_MMAP_THRESHOLD, 1 << 25)
        for _ in range(args.rounds):
            ms, faults = _batch(
                lambda: mivs.MIServo(ref, camera),
                args.batch,
                before=partial(_LIBC.malloc_trim, 0) if name == "fresh" else None,
            )
            grad, _ = _batch(partial(kernel.derivatives, pimg, kind="none"), 5 * args.batch)
            rows[name].append((ms, faults, ms / grad, grad))
    print(f"machine: {cpu_description()}, {os.cpu_count()} cpus, mivs {mivs.__version__}, kernel path {_core.PATH}")
    print(f"320x240, single-threaded; medians of {args.rounds} rounds of {args.batch} constructions\n")
    print("| MIServo construction, memory | ms | / MI + gradient | MI + gradient (ms) | page faults per construction |")
    print("|---|---|---|---|---|")
    for name, runs in rows.items():
        ms, faults, ratio, grad = (statistics.median(x) for x in zip(*runs, strict=True))
        print(f"| {name} | {ms:.2f} | {ratio:.1f}x | {grad:.3f} | {faults:.0f} |")


if __name__ == "__main__":
    main()
