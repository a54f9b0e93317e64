"""Throughput of the convergence sweep (Table I) on the planar renderer: tasks per second,
the per-task cost split, and how it grows with the image size and the worker count.

    python benchmarks/bench_sweep.py [--grid 3] [--rz 0,30]

Runs the same small grid at 320x240 and 160x120 on one worker, then 320x240 on two,
each into a temporary directory, and prints the measured rates and the full-grid
(21 x 21 x 21 x 6 = 55,566 tasks) time they extrapolate to (labelled as such). The cost
of a sweep is linear in the number of tasks (grid^3 x rz0 values); the per-task cost
depends on where the tasks start, so extrapolate from a grid spanning the same box.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import platform
import tempfile
import time

import mivs
from mivs.sweep import SweepConfig, grid_tasks, run_sweep, timing_summary

FULL_GRID_TASKS = 21**3 * 6


def _run(cfg: SweepConfig, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        res = run_sweep(cfg, out, workers=workers)
        wall = time.perf_counter() - t0
    n = len(res["results"])
    return {"wall_s": wall, "tasks": n, "tasks_per_s": n / wall, **timing_summary(res["results"])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=3)
    ap.add_argument("--rz", default="0,30")
    args = ap.parse_args(argv)
    rz = tuple(float(v) for v in args.rz.split(","))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, Python {platform.python_version()}, "
          f"mivs {mivs.__version__}")
    base = SweepConfig(grid=args.grid, rz=rz)
    print(f"grid {args.grid}^3 x {len(rz)} rz0 = {len(grid_tasks(base))} tasks, planar renderer, mi, "
          f"max {base.max_iter} iterations, stall window {base.stall_window}\n")
    runs = [
        ("320x240, 1 worker", base, 1),
        ("160x120, 1 worker", SweepConfig(grid=args.grid, rz=rz, extra={"size": (160, 120)}), 1),
        ("320x240, 2 workers", base, 2),
    ]
    print("| run | tasks/s | s/task (one worker) | iterations/task | ms/iteration | render | law | loop "
          "| full grid, extrapolated (h) |")
    print("|---|---|---|---|---|---|---|---|---|")
    rates = {}
    for name, cfg, workers in runs:
        r = _run(cfg, workers)
        rates[name] = r["tasks_per_s"]
        print(f"| {name} | {r['tasks_per_s']:.2f} | {r['s_per_task']:.3f} | {r['iterations']:.0f} | "
              f"{r['ms_per_iteration']:.2f} | {r['render_ms']:.2f} | {r['law_ms']:.2f} | {r['other_ms']:.2f} | "
              f"{FULL_GRID_TASKS / r['tasks_per_s'] / 3600:.1f} |")
    print(f"\nratio 2 workers / 1 worker (320x240): {rates['320x240, 2 workers'] / rates['320x240, 1 worker']:.2f}x")
    print(f"ratio 160x120 / 320x240 (1 worker): {rates['160x120, 1 worker'] / rates['320x240, 1 worker']:.2f}x")


if __name__ == "__main__":
    main()
