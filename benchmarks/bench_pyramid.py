"""What the ``pyramid`` option saves per iteration of the ``mi`` law, level by level and by
image size: plain and halved levels timed in the same run, alternating.

    python benchmarks/bench_pyramid.py [--sizes 160x120 320x240 640x480] [--calls 30] [--rounds 3]

An iteration on coarse level k costs that level's velocity and the next finer level's MI
(the switch test); the script times both on a planar render of ``coffee`` 0.1 m and 5 deg
from the desired pose (1 m above the plane), and the construction of the whole law.
Medians in ms, and plain / pyramid.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
from itertools import pairwise

import cv2
import mivs
import mivs.sim
from bench_kernel import median_ms
from mivs import _core
from mivs._machine import cpu_description
from mivs.textures import load_texture


def _size(text: str) -> tuple[int, int]:
    w, h = (int(x) for x in text.lower().split("x"))
    return w, h


def _rows(w: int, h: int, calls: int, rounds: int) -> list[str]:
    """The table's rows for one image size."""
    cam = mivs.CameraIntrinsics.from_fovy(60, w, h)
    scene = mivs.sim.PlanarScene(load_texture("coffee"), 2.4, cam, size=(w, h))
    w_T_cd = mivs.sim.fronto_parallel_pose(1.0)
    ref = scene.render(w_T_cd)
    img = scene.render(mivs.pose_from_offset(w_T_cd, [0.1, 0.0, 0.0, 0.0, 0.0, 5.0]))
    laws = {p: mivs.CoarseToFineServo(ref, cam, pyramid=p) for p in (False, True)}
    build = {p: [] for p in laws}
    level = {p: [[] for _ in laws[p].levels[:-1]] for p in laws}
    for _ in range(rounds):
        for p, law in laws.items():  # alternating, so both see the same machine
            build[p].append(median_ms(lambda p=p: mivs.CoarseToFineServo(ref, cam, pyramid=p), 3))
            for k, (lv, finer) in enumerate(pairwise(law.levels)):
                level[p][k].append(median_ms(lambda lv=lv, finer=finer: (
                    lv.velocity(img), finer.mutual_information(img)), calls))
    rows = []
    for k, (plain, halved) in enumerate(zip(laws[False].levels[:-1], laws[True].levels[:-1], strict=True)):
        a, b = min(level[False][k]), min(level[True][k])
        rows.append(f"| {w}x{h} | {k} ({plain.prefilter_sigma:g}) | {halved.pyramid} | {a:.3f} | {b:.3f} | "
                    f"{a / b:.2f} |")
    a, b = min(build[False]), min(build[True])
    return [*rows, f"| {w}x{h} | construction | | {a:.2f} | {b:.2f} | {a / b:.2f} |"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=_size, default=[(160, 120), (320, 240), (640, 480)])
    ap.add_argument("--calls", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        print(f"bench_pyramid: {cpu_description()}, kernel path {_core.PATH}, one OpenCV thread, "
              f"medians of {args.calls} calls, best of {args.rounds} rounds")
        print("| size | level (sigma px) | halvings | plain ms | pyramid ms | plain / pyramid |")
        print("|---|---|---|---|---|---|")
        for w, h in args.sizes:
            print("\n".join(_rows(w, h, args.calls, args.rounds)))
    finally:
        cv2.setNumThreads(threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
