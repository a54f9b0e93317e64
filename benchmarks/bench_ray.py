"""The sweep's scaling with its workers: local processes and Ray, measured, then simulated.

    python benchmarks/bench_ray.py [--tasks 24] [--seed 0] [--protocol fast] [--minutes 10]
                                   [--records benchmarks/results/sweep_mi_grid21_sample400_seed0.jsonl.gz]
    python benchmarks/bench_ray.py --records benchmarks/results/sweep_mi_grid21_160x120/*.jsonl.gz

Runs the same seeded sample of the full 21 x 21 x 21 x 6 grid's tasks (the run order of
``mivs sweep``, so a uniform sample at every rz0) with ``run_sweep`` on 1 and 2 local
processes and on a local Ray instance limited to 1 and 2 CPUs, and prints each wall time,
its rate and its efficiency against one local process. Then, from the tasks' own durations
(``timing.task_s`` of the records) and the Ray overhead per task measured above, it
simulates the wall time of a cluster of W workers on the full grid: the sample's durations
repeated to the grid's size, handed out in the run order to the first free worker, as Ray's
queue does, and prints the smallest W that finishes within ``--minutes``. A simulation on
a sample, labelled as such; the tasks are independent, so nothing but the queue and the
longest task bounds the scaling. ``--records`` takes the durations from the records of an
earlier sweep instead (its ``timing.task_s``, in its run order): the faithful ``paper``
protocol's tasks take seconds to minutes, too long to run here just for their durations.
Several files are the parts of one sweep; the parts of the whole grid
(``benchmarks/full_grid.py``) give every task its own duration, with nothing repeated.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import heapq
import platform
import tempfile
import time

import numpy as np
from mivs._machine import cpu_description
from mivs.sweep import SweepConfig, grid_tasks, run_order, run_sweep
from table_i_records import load_parts

FULL_GRID_TASKS = 21**3 * 6


def _sample(cfg: SweepConfig, n: int) -> SweepConfig:
    """The config whose tasks are the first n of the full grid's run order (n / 6 per rz0)."""
    return SweepConfig(**{**cfg.__dict__, "sample": max(1, n // len(cfg.rz))})


def _run(cfg: SweepConfig, backend: str, workers: int) -> tuple[float, list]:
    if backend == "ray":
        import ray

        ray.shutdown()
        ray.init(num_cpus=workers, log_to_driver=False, include_dashboard=False, configure_logging=False)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        res = run_sweep(cfg, out, workers=workers, backend=backend)
        wall = time.perf_counter() - t0
    if backend == "ray":
        import ray

        ray.shutdown()
    return wall, res["results"]


def simulate(durations: np.ndarray, workers: int, overhead_s: float) -> float:
    """Wall time (s) of the tasks, in order, each to the first free of `workers` workers."""
    free = [0.0] * workers
    heapq.heapify(free)
    end = 0.0
    for d in durations:
        start = heapq.heappop(free)
        finish = start + d + overhead_s
        end = max(end, finish)
        heapq.heappush(free, finish)
    return end


def smallest_cluster(durations: np.ndarray, budget_s: float, overhead_s: float, most: int = 1 << 16) -> int | None:
    """The fewest workers (at most ``most``) whose simulated wall time is within ``budget_s``,
    by bisection on the count, which takes the wall time to fall as workers are added (list
    scheduling of independent tasks; not a theorem, so main() prints what one fewer takes).
    None when ``most`` workers do not fit either (a task longer than the budget)."""
    if simulate(durations, most, overhead_s) > budget_s:
        return None
    lo, hi = 1, most
    while lo < hi:
        mid = (lo + hi) // 2
        if simulate(durations, mid, overhead_s) <= budget_s:
            hi = mid
        else:
            lo = mid + 1
    return lo


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=24, help="tasks of the sample (a multiple of 6)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--protocol", default="fast", choices=("fast", "paper"))
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--records", nargs="+", default=None, metavar="FILE",
                    help="a sweep's results.jsonl[.gz] (or the parts of one): simulate from its durations")
    args = ap.parse_args(argv)
    cfg = _sample(SweepConfig(grid=21, protocol=args.protocol, seed=args.seed), args.tasks)
    n = len(grid_tasks(cfg))
    print(f"machine: {cpu_description()}, {os.cpu_count()} cpus, Python {platform.python_version()}; "
          f"{n} tasks of the 21-point grid (seed {args.seed}, {args.protocol} protocol, planar, mi)\n")
    runs, records = {}, None
    for backend, workers in (("local", 1), ("local", 2), ("ray", 1), ("ray", 2)):
        wall, results = _run(cfg, backend, workers)
        runs[(backend, workers)] = wall
        records = records or results
    print("| backend | workers | wall s | tasks/s | efficiency vs 1 local process |")
    print("|---|---|---|---|---|")
    base = runs[("local", 1)]
    for (backend, workers), wall in runs.items():
        print(f"| {backend} | {workers} | {wall:.1f} | {n / wall:.3f} | {base / (wall * workers):.2f} |")
    overhead = max(0.0, (runs[("ray", 1)] - runs[("local", 1)]) / n)
    print(f"\nRay's overhead over a local process: {overhead * 1e3:.0f} ms per task")
    source = f"this run's {n} tasks"
    if args.records:
        records = list(load_parts(args.records).values())
        files = args.records[0] if len(args.records) == 1 else f"{len(args.records)} files, {args.records[0]} ..."
        source = f"{len(records)} records of {files}"
    # the order a sweep hands its tasks out, with each task's own duration
    by_id = {r["id"]: r["timing"]["task_s"] for r in records if "timing" in r}
    sample = SweepConfig(grid=21, seed=args.seed)
    durations = np.array([by_id[t["id"]] for t in run_order(grid_tasks(sample), sample.seed) if t["id"] in by_id])
    print(f"durations from {source}: {durations.mean():.2f} s of work per task (one worker), "
          f"longest {durations.max():.1f} s")
    full = np.resize(durations, FULL_GRID_TASKS)  # the sample repeated, in order, to the grid's size
    of = "its own durations" if len(durations) == FULL_GRID_TASKS else "the sample"
    print(f"full grid ({FULL_GRID_TASKS} tasks), simulated from {of}: {full.sum() / 3600:.1f} worker-hours")
    for w in (2, 16, 64, 256, 1024):
        print(f"  {w:5d} workers: {simulate(full, w, overhead) / 3600:.2f} h")
    w = smallest_cluster(full, 60 * args.minutes, overhead)
    if w is None:
        print(f"no cluster runs the full grid within {args.minutes:g} min: its longest task takes longer")
        return
    print(f"smallest cluster that runs the full grid within {args.minutes:g} min (simulated): {w} workers")
    if w > 1:
        print(f"  ({w - 1} workers: {simulate(full, w - 1, overhead) / 60:.1f} min)")


if __name__ == "__main__":
    main()
