"""Table I from a sweep's records, on the unbiased part of an unfinished sweep.

    python benchmarks/table_i_records.py RECORDS.jsonl[.gz] [...] [--grid 21 --sample 400 --seed 0]
    python benchmarks/table_i_records.py benchmarks/results/sweep_mi_grid21_160x120/*.jsonl.gz --sample 0

A sweep runs its tasks in a seeded order that interleaves rz0 (``mivs.sweep.run_order``);
this prints ``mivs.sweep.table_i`` on the longest prefix of that order done at each rz0
(``completed_prefix``), so a sweep stopped early still gives a uniform random subsample
per row, with its Wilson interval. Several files are the parts of one sweep (run on
different days or machines): a task in two of them must have the same outcome in both.
--sample 0: a sweep of the whole grid. A second table gives how the runs of the prefix ended
(``mivs.reach.failure_mode``), a third where the work went by ending. ``--against FILE...``:
the records of another sweep of the same grid (another image size, law or code), compared
task by task on the starts both ran.
"""

from __future__ import annotations

import argparse
from collections import Counter

from mivs.reach import failure_mode
from mivs.sweep import LOOSE, STRICT, SweepConfig, completed_prefix, grid_tasks, load_results, meets, table_i


def same_outcome(a: dict, b: dict) -> bool:
    """Whether two records of one task agree on what Table I counts."""
    return meets(a, STRICT) == meets(b, STRICT) and meets(a, LOOSE) == meets(b, LOOSE) and a["reason"] == b["reason"]


#: How a run ended, the columns of the second table: converged (strict), then failure_mode's.
ENDINGS = ("converged", "still moving", "local optimum", "left the workspace", "diverged", "lost the view")


def ending(record: dict) -> str:
    """The column of ENDINGS a record falls in ("converged": within STRICT), or "other"."""
    if meets(record, STRICT):
        return "converged"
    mode = failure_mode({**record, "converged": False})
    return mode if mode in ENDINGS else "other"


def endings_table(prefix: list[dict]) -> str:
    """Per rz0: how many runs ended each way, in % of its starts."""
    lines = ["| rz0 | starts | " + " | ".join(f"{e} %" for e in (*ENDINGS, "other")) + " |",
             "|---" * (len(ENDINGS) + 3) + "|"]
    for rz in sorted({r["rz0"] for r in prefix}):
        rs = [r for r in prefix if r["rz0"] == rz]
        count = Counter(ending(r) for r in rs)
        lines.append(f"| {rz:g} | {len(rs)} | " + " | ".join(f"{100 * count[e] / len(rs):.1f}"
                                                         for e in (*ENDINGS, "other")) + " |")
    return "\n".join(lines)


def work_table(prefix: list[dict]) -> str:
    """Where the prefix's work went, by ending: runs, worker-hours (the records' task_s) and
    iterations, each with its share of the whole."""
    timed = [r for r in prefix if "timing" in r]
    if not timed:
        return "work by ending: no record holds its timing"
    hours = sum(r["timing"]["task_s"] for r in timed) / 3600
    iterations = sum(r["iterations"] for r in timed)
    lines = [f"work by ending ({len(timed)} timed runs, {hours:.2f} worker-hours, {iterations} iterations):",
             "| ending | runs % | worker-hours | time % | iterations % | iterations per run |", "|---" * 6 + "|"]
    for e in (*ENDINGS, "other"):
        rs = [r for r in timed if ending(r) == e]
        if rs:
            h, n = sum(r["timing"]["task_s"] for r in rs) / 3600, sum(r["iterations"] for r in rs)
            lines.append(f"| {e} | {100 * len(rs) / len(timed):.1f} | {h:.2f} | {100 * h / hours:.1f} | "
                         f"{100 * n / iterations:.1f} | {n / len(rs):.0f} |")
    return "\n".join(lines)


def compare(prefix: list[dict], other: dict) -> str:
    """Task by task, the prefix against another sweep's records (by id) on the tasks in both."""
    both = [(r, other[r["id"]]) for r in prefix if r["id"] in other]
    if not both:
        return "against: no task in both"
    here = [(meets(a, STRICT), meets(b, STRICT)) for a, b in both]
    same = sum(x == y for x, y in here)
    same_end = sum(ending(a) == ending(b) for a, b in both)
    n = len(both)
    return (f"against: {n} tasks in both; converged (strict) in both {here.count((True, True))}, "
            f"here only {here.count((True, False))}, there only {here.count((False, True))}: the same outcome on "
            f"{same} ({100 * same / n:.1f} %), the same ending on {same_end} ({100 * same_end / n:.1f} %)")


def load_parts(paths) -> dict:
    """The records of several files of one sweep, by id; stops on a bad line, an empty file, or
    a task whose outcome differs between two files."""
    done = {}
    for path in paths:
        part, bad = load_results(path)
        if bad or not part:
            raise SystemExit(f"{path}: {'; '.join(bad) or 'no records'}")
        for tid, rec in part.items():
            if tid in done and not same_outcome(done[tid], rec):
                raise SystemExit(f"{path}: task {tid} has another outcome than in an earlier file")
            done[tid] = rec
    return done


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", nargs="+")
    ap.add_argument("--grid", type=int, default=21)
    ap.add_argument("--sample", type=int, default=400, help="starts per rz0 of the sweep; 0: the whole grid")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", nargs="+", default=None, metavar="FILE",
                    help="another sweep's records of the same grid, compared task by task")
    args = ap.parse_args(argv)
    done = load_parts(args.records)
    tasks = grid_tasks(SweepConfig(grid=args.grid, sample=args.sample or None, seed=args.seed))
    prefix = completed_prefix(done, tasks, args.seed)
    if not prefix:
        raise SystemExit("no task of the sweep's run order is done: are the records of another sweep "
                         "(--grid, --sample, --seed)?")
    rows = table_i(prefix)
    print("| rz0 | starts | converged % (paper) | 95 % interval | within 1 m: converged | path length m (paper) | "
          "geodesic integral m^2 (paper) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        near = round(r["convergence_near_pct"] * r["near_tasks"] / 100) if r["near_tasks"] else 0
        print(f"| {r['rz0_deg']:g} | {r['tasks']} | {r['convergence_pct']:.1f} ({r['paper_convergence_pct']}) | "
              f"{r['convergence_ci_low_pct']:.1f}-{r['convergence_ci_high_pct']:.1f} | {near} of {r['near_tasks']} | "
              f"{r['path_length_m']:.2f} ({r['paper_path_length_m']}) | {r['geodesic_integral_m2']:.3f} "
              f"({r['paper_geodesic_integral_m2']}) |")
    print()
    print(endings_table(prefix))
    print()
    print(work_table(prefix))
    if args.against:
        print()
        print(compare(prefix, load_parts(args.against)))


if __name__ == "__main__":
    main()
