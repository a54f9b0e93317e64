"""The kernel's instruction-set paths side by side: medians and ratios (never a CI gate).

    python benchmarks/bench_paths.py [--repeat 200] [--extra DIR]

Times MI + gradient, the full Hessian and the SSD terms at 320x240 with every path this
CPU runs (mivs._core_<path>), interleaved round by round so that the machine's noise falls
on every path alike. ``--extra DIR`` adds the modules of another build (for instance one
configured with -DCMAKE_CXX_FLAGS=-march=native) under the name ``DIR:<path>``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import importlib.util
import statistics
import time
from pathlib import Path

import cv2
import mivs
import numpy as np
from kernel_images import kernel_images
from mivs import _core
from mivs._machine import cpu_description


def _extra_modules(folder):
    out = {}
    for so in sorted(Path(folder).glob("_core_*.so")):
        name = so.name.split(".")[0]
        if name.removeprefix("_core_") not in _core.SUPPORTED:
            continue
        spec = importlib.util.spec_from_file_location(name, so)  # top level: its own PyInit_<name>
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        out[f"{folder}:{name.removeprefix('_core_')}"] = module
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--extra", default=None, help="a folder with the _core_<path> modules of another build")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    camera, _, _, ref, img = kernel_images()
    ref, img = mivs.prefilter(ref), mivs.prefilter(img)
    cam = {"px": camera.px, "py": camera.py, "u0": camera.u0, "v0": camera.v0, "depth": 1.0}

    modules = {p: _core.load(p) for p in _core.SUPPORTED}
    if args.extra:
        modules.update(_extra_modules(args.extra))
    work = {}
    for name, m in modules.items():
        k = m.MIKernel(ref, None, **cam, bins=8, border=2)
        s = m.PhotometricKernel(ref, None, **cam, border=10)
        work[name] = {
            "MI + gradient": lambda k=k: k.derivatives(img, kind="none"),
            "MI + gradient + full Hessian": lambda k=k: k.derivatives(img, kind="full"),
            "MIKernel construction (H* not included)": lambda m=m: m.MIKernel(ref, None, **cam, bins=8, border=2),
            "SSD terms (L_I^T e, normal matrix)": lambda s=s: s.terms(img, with_normal=True),
        }
    tasks = list(next(iter(work.values())))
    times = {(name, t): [] for name in work for t in tasks}
    rounds = max(args.repeat // 10, 5)
    for _ in range(rounds):
        for t in tasks:
            batch = 10 if "Hessian" not in t else 3
            for name in work:
                f = work[name][t]
                for _ in range(batch):
                    t0 = time.perf_counter()
                    f()
                    times[(name, t)].append(time.perf_counter() - t0)

    print(f"CPU: {cpu_description()}; {os.cpu_count()} cpus; mivs {mivs.__version__}; numpy {np.__version__}")
    print(f"paths this CPU runs: {', '.join(_core.SUPPORTED)} (built: {', '.join(_core.BUILT)}); "
          f"320x240, single-threaded, medians of interleaved rounds\n")
    names = list(work)
    base = names[0]
    print("| work | " + " | ".join(f"{n} (ms)" for n in names) + " | " +
          " | ".join(f"{n} / {base}" for n in names[1:]) + " |")
    print("|---" * (2 * len(names)) + "|")
    for t in tasks:
        med = {n: 1e3 * statistics.median(times[(n, t)]) for n in names}
        print(f"| {t} | " + " | ".join(f"{med[n]:.3f}" for n in names) + " | " +
              " | ".join(f"{med[n] / med[base]:.2f}x" for n in names[1:]) + " |")


if __name__ == "__main__":
    main()
