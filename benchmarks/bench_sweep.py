"""Throughput of the convergence sweep (Table I) on the planar renderer: tasks per second,
the per-task cost split, and how it grows with the image size and the worker count.

    python benchmarks/bench_sweep.py [--grid 3] [--rz 0,30]
    python benchmarks/bench_sweep.py --sample 400 [--size 160x120 --stall 100]

The first form runs the same small grid at 320x240 and 160x120 on one worker, then
320x240 on two, each into a temporary directory, and prints the measured rates. The
cost of a sweep is linear in the number of tasks (grid^3 x rz0 values), but the per-task
cost depends on where a task starts, so a small grid says little about the full one. The
second form runs a seeded random sample of the full grid's tasks (21 x 21 x 21 x 6 =
55,566) on two workers: its rate extrapolates to the full grid without that bias
(labelled as an extrapolation).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import platform
import tempfile
import time

import mivs
import numpy as np
from mivs._machine import cpu_description
from mivs.sweep import SweepConfig, _pool_run, grid_tasks, run_sweep, timing_summary

FULL_GRID_TASKS = 21**3 * 6


def _run(cfg: SweepConfig, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        res = run_sweep(cfg, out, workers=workers)
        wall = time.perf_counter() - t0
    n = len(res["results"])
    return {"wall_s": wall, "tasks": n, "tasks_per_s": n / wall, **timing_summary(res["results"])}


def sample_rate(n: int, size: tuple, stall: int, workers: int = 2, seed: int = 0) -> None:
    """Runs n tasks drawn at random (seeded) from the full 21-point grid; prints the rate."""
    cfg = SweepConfig(grid=21, stall_window=stall, extra={"size": size} if size != (320, 240) else {})
    tasks = grid_tasks(cfg)
    pick = np.random.default_rng(seed).choice(len(tasks), size=n, replace=False)
    done = []
    t0 = time.perf_counter()
    _pool_run(cfg, [tasks[i] for i in sorted(pick)], workers, done.append)
    wall = time.perf_counter() - t0
    t = timing_summary(done)
    print(f"{n} random tasks of the 21-point grid ({size[0]}x{size[1]}, stall {stall}, {workers} workers, "
          f"seed {seed}): {wall:.1f} s, {n / wall:.2f} tasks/s; {t['iterations']:.0f} iterations per task, "
          f"{t['ms_per_iteration']:.2f} ms per iteration (render {t['render_ms']:.2f}, law {t['law_ms']:.2f}, "
          f"loop {t['other_ms']:.2f})")
    print(f"full grid ({FULL_GRID_TASKS} tasks), extrapolated: {FULL_GRID_TASKS / (n / wall) / 3600:.2f} h")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=3)
    ap.add_argument("--rz", default="0,30")
    ap.add_argument("--sample", type=int, default=0, help="random tasks of the full grid (0: the small-grid runs)")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--stall", type=int, default=300)
    args = ap.parse_args(argv)
    rz = tuple(float(v) for v in args.rz.split(","))
    print(f"machine: {cpu_description()}, {os.cpu_count()} cpus, Python {platform.python_version()}, "
          f"mivs {mivs.__version__}")
    if args.sample:
        sample_rate(args.sample, tuple(int(v) for v in args.size.split("x")), args.stall)
        return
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
