"""Convergence on a seeded random sample of the full 21-point grid (Table I), per rz0.

    python benchmarks/sweep_sample.py --method mi-hybrid [--rz 0,10,20,30,40,50] [--n 400]
        [--seed 0] [--size 320x240] [--stall 300] [--workers 2] [--out sample-DIR]

For each rz0, draws n of the grid's 9261 starts with numpy's default_rng(seed) (the same
starts for every method), runs them with the sweep's stop rules and prints the strict
convergence ratio with its 95 % Wilson interval beside 1.5 x the paper's Table I. This is
how the `mi-hybrid` sample was run (n = 400, seed 0, 320x240, stall 300); one
JSON record per task goes to OUT/rz<rz0>.jsonl.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from mivs import laws
from mivs.sweep import STRICT, SweepConfig, _pool_run, grid_tasks, rz_tag

PAPER = {0: 26.7, 10: 27.6, 20: 25.2, 30: 21.0, 40: 12.4, 50: 1.8}  # Table I, convergence %


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a binomial proportion k / n, in %."""
    p, d = k / n, 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return 100 * (centre - half), 100 * (centre + half)


def converged(rec: dict) -> bool:
    return rec.get("final_error_t_m", math.inf) < STRICT[0] and rec.get("final_error_r_deg", math.inf) < STRICT[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=laws.names(), default="mi")
    ap.add_argument("--rz", default="0,10,20,30,40,50")
    ap.add_argument("--n", type=int, default=400, help="starts per rz0 (of 9261)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--stall", type=int, default=300)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    out = Path(args.out or f"sample-{args.method}")
    out.mkdir(parents=True, exist_ok=True)
    print("| rz0 | n | strict % (95 % interval) | 1.5 x the paper | path m | integral m^2 | s |")
    print("|---|---|---|---|---|---|---|")
    for rz in (float(v) for v in args.rz.split(",")):
        cfg = SweepConfig(grid=21, rz=(rz,), method=args.method, stall_window=args.stall,
                          extra={"size": size} if size != (320, 240) else {})
        tasks = grid_tasks(cfg)
        pick = np.random.default_rng(args.seed).choice(len(tasks), size=min(args.n, len(tasks)), replace=False)
        done: list[dict] = []
        t0 = time.perf_counter()
        with open(out / f"rz{rz_tag(rz)}.jsonl", "w") as f:
            def record(rec, f=f, done=done):
                done.append(rec)
                f.write(json.dumps(rec) + "\n")
            _pool_run(cfg, [tasks[i] for i in sorted(pick)], args.workers, record)
        wall = time.perf_counter() - t0
        ok = [r for r in done if converged(r)]
        lo, hi = wilson(len(ok), len(done))
        path = np.mean([r["path_length_m"] for r in ok]) if ok else float("nan")
        integral = np.mean([r["geodesic_integral_m2"] for r in ok]) if ok else float("nan")
        goal = f"{1.5 * PAPER[int(rz)]:.1f}" if int(rz) in PAPER else "-"
        print(f"| {rz:g} | {len(done)} | {100 * len(ok) / len(done):.1f} ({lo:.1f}-{hi:.1f}) | {goal} | "
              f"{path:.2f} | {integral:.3f} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
