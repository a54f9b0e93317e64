"""Re-runs part of a recorded sweep with today's code and compares the outcomes.

    python benchmarks/sweep_recheck.py RECORDS.jsonl[.gz] [--first 20] [--method mi]
        [--size 320x240] [--workers 2]

Takes the first ``--first`` tasks of each rz0 in the sweep's run order (seed 0, as
``mivs sweep`` runs them) from the records, runs them again with the given method and image
size (the `paper` protocol otherwise) and prints on how many the strict outcome (1 mm, 0.1
deg) and the stop reason are the same, then each task that differs. The way to check that
a change meant to move results at rounding level only moved no outcome of a recorded study.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial

from mivs.sweep import STRICT, SweepConfig, load_results, meets, run_one, run_order


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("records")
    ap.add_argument("--first", type=int, default=20)
    ap.add_argument("--method", default="mi")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    records, bad = load_results(args.records)
    if bad or not records:
        raise SystemExit(f"{args.records}: {'; '.join(bad) or 'no records'}")
    tasks = [{k: r[k] for k in ("id", "rz0", "grid", "start")} for r in records.values()]
    pick = []
    for rz in sorted({t["rz0"] for t in tasks}):
        pick += run_order([t for t in tasks if t["rz0"] == rz], 0)[:args.first]
    size = tuple(int(v) for v in args.size.split("x"))
    cfg = SweepConfig(grid=21, method=args.method, size=size)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        out = list(pool.map(partial(run_one, cfg), pick))
    same = [meets(o, STRICT) == meets(records[o["id"]], STRICT) for o in out]
    reason = [o["reason"] == records[o["id"]]["reason"] for o in out]
    print(f"{len(out)} tasks ({args.method}, {args.size}, {args.workers} workers) in {time.perf_counter() - t0:.0f} s: "
          f"strict outcome equal on {sum(same)}, stop reason equal on {sum(reason)}")
    for o, s, r in zip(out, same, reason):
        if not (s and r):
            print(f"  {o['id']}: {records[o['id']]['reason']} -> {o['reason']}")


if __name__ == "__main__":
    main()
