"""Table I from a sweep's records, on the unbiased part of an unfinished sweep.

    python benchmarks/table_i_records.py RECORDS.jsonl[.gz] [--grid 21 --sample 400 --seed 0]

A sweep runs its tasks in a seeded order that interleaves rz0 (``mivs.sweep.run_order``);
this prints ``mivs.sweep.table_i`` on the longest prefix of that order done at each rz0
(``completed_prefix``), so a sweep stopped early still gives a uniform random subsample
per row, with its Wilson interval.
"""

from __future__ import annotations

import argparse

from mivs.sweep import SweepConfig, completed_prefix, grid_tasks, load_results, table_i


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records")
    ap.add_argument("--grid", type=int, default=21)
    ap.add_argument("--sample", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    done, bad = load_results(args.records)
    if bad or not done:
        raise SystemExit(f"{args.records}: {'; '.join(bad) or 'no records'}")
    tasks = grid_tasks(SweepConfig(grid=args.grid, sample=args.sample, seed=args.seed))
    rows = table_i(completed_prefix(done, tasks, args.seed))
    print("| rz0 | starts | converged % (paper) | 95 % interval | within 1 m: converged | path length m (paper) | "
          "geodesic integral m^2 (paper) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        near = round(r["convergence_near_pct"] * r["near_tasks"] / 100) if r["near_tasks"] else 0
        print(f"| {r['rz0_deg']:g} | {r['tasks']} | {r['convergence_pct']:.1f} ({r['paper_convergence_pct']}) | "
              f"{r['convergence_ci_low_pct']:.1f}-{r['convergence_ci_high_pct']:.1f} | {near} of {r['near_tasks']} | "
              f"{r['path_length_m']:.2f} ({r['paper_path_length_m']}) | {r['geodesic_integral_m2']:.3f} "
              f"({r['paper_geodesic_integral_m2']}) |")


if __name__ == "__main__":
    main()
