"""The cost of `mi-global` beside `mi-hybrid` on the same Table I starts, tasks interleaved.

    python benchmarks/bench_global.py [--starts 12] [--seed 0]

The first ``--starts`` starts of the sweep's seeded run order (``mivs sweep --grid 21
--sample 400 --seed 0``, the faithful protocol, 320x240, planar), each run with both
methods one after the other in this process. Prints per task: iterations, seconds, and
for mi-global the global search's seconds and MI evaluations; then medians and the
ratio of total times (the issue's budget: mi-global within 3x mi-hybrid). Any CPU;
the machine is printed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from mivs._machine import cpu_description
from mivs.sweep import SweepConfig, grid_tasks, run_one, run_order


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    base = SweepConfig(grid=21, sample=400, seed=args.seed)
    tasks = run_order(grid_tasks(base), args.seed)[: args.starts]
    rows = {"mi-global": [], "mi-hybrid": []}
    print(f"{cpu_description()}; {len(tasks)} starts")
    for t in tasks:
        for method in rows:
            cfg = SweepConfig(grid=21, sample=400, seed=args.seed, method=method)
            t0 = time.perf_counter()
            rec = run_one(cfg, t)
            rec["wall_s"] = time.perf_counter() - t0
            rows[method].append(rec)
            ev = rec.get("events", {})
            extra = (f", search {ev['global_search_s']:.2f} s / {ev['global_search_evaluations']} MIs, "
                     f"{ev['mi_evaluations']} MIs in all") if method == "mi-global" else ""
            print(f"{t['id']:14s} {method:9s} {'converged' if rec['converged'] else rec['reason']:28s} "
                  f"{rec['iterations']:5d} it {rec['wall_s']:6.2f} s{extra}", flush=True)
    for method, recs in rows.items():
        ms = [1e3 * r["wall_s"] / max(r["iterations"], 1) for r in recs]
        print(f"{method:9s}: converged {sum(r['converged'] for r in recs)}/{len(recs)}, median task "
              f"{np.median([r['wall_s'] for r in recs]):.2f} s, median {np.median(ms):.1f} ms per iteration, "
              f"total {sum(r['wall_s'] for r in recs):.1f} s")
    g = [r for r in rows["mi-global"]]
    print(f"median global search: {np.median([r['events']['global_search_s'] for r in g]):.2f} s, "
          f"{np.median([r['events']['global_search_evaluations'] for r in g]):.0f} MI evaluations")
    total = {m: sum(r["wall_s"] for r in recs) for m, recs in rows.items()}
    print(f"total time mi-global / mi-hybrid: {total['mi-global'] / total['mi-hybrid']:.2f}")


if __name__ == "__main__":
    main()
