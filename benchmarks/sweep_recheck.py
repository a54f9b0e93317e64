"""Re-runs part of a recorded sweep with today's code and compares the outcomes.

    python benchmarks/sweep_recheck.py RECORDS.jsonl[.gz] [...] [--first 20] [--grid 21 --sample 400 --seed 0]
        [--method mi] [--size 320x240] [--workers 2]

Takes the first ``--first`` tasks of each rz0 in the sweep's run order (``mivs.sweep.run_order``
of the sweep ``--grid``/``--sample``/``--seed``; ``--sample 0``: the whole grid, as the parts
of benchmarks/full_grid.py), which the records must hold, runs them again with the given
method and image size (the `paper` protocol otherwise) and prints on how many the strict
outcome (1 mm, 0.1 deg) and the stop reason are the same, then each task that differs. The
way to check that a change meant to move results at rounding level only moved no outcome of
a recorded study. Several files are the parts of one sweep (``table_i_records.load_parts``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial

from mivs.sweep import STRICT, SweepConfig, completed_prefix, grid_tasks, meets, run_one
from table_i_records import load_parts


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("records", nargs="+")
    ap.add_argument("--first", type=int, default=20)
    ap.add_argument("--grid", type=int, default=21)
    ap.add_argument("--sample", type=int, default=400, help="starts per rz0 of the sweep; 0: the whole grid")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--method", default="mi")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    records = load_parts(args.records)
    prefix = completed_prefix(records, grid_tasks(SweepConfig(grid=args.grid, sample=args.sample or None,
                                                              seed=args.seed)), args.seed)
    pick = []
    for rz in sorted({r["rz0"] for r in records.values()}):
        first = [{k: r[k] for k in ("id", "rz0", "grid", "start")} for r in prefix if r["rz0"] == rz][:args.first]
        if len(first) < args.first:
            raise SystemExit(f"rz0 {rz:g}: the records hold the first {len(first)} tasks of the run order, not "
                             f"{args.first}: are they of another sweep (--grid, --sample, --seed)?")
        pick += first
    size = tuple(int(v) for v in args.size.split("x"))
    cfg = SweepConfig(grid=args.grid, method=args.method, size=size)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        out = list(pool.map(partial(run_one, cfg), pick))
    same = [meets(o, STRICT) == meets(records[o["id"]], STRICT) for o in out]
    reason = [o["reason"] == records[o["id"]]["reason"] for o in out]
    print(f"{len(out)} tasks ({args.method}, {args.size}, {args.workers} workers) in {time.perf_counter() - t0:.0f} s: "
          f"strict outcome equal on {sum(same)}, stop reason equal on {sum(reason)}")
    for o, s, r in zip(out, same, reason, strict=True):
        if not (s and r):
            print(f"  {o['id']}: {records[o['id']]['reason']} -> {o['reason']}")


if __name__ == "__main__":
    main()
