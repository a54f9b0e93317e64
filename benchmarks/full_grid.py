"""The whole grid of Table I with `mi` at 160x120 (the `paper` protocol), a few hours at a time.

    python benchmarks/full_grid.py [--hours 2] [--workers 2] [--out full-grid]

The 21^3 x 6 = 55,566 tasks took 25.2 worker-hours on the project's machines
(docs/performance.md), more than one sitting, so the run is kept in parts, in
benchmarks/results/sweep_mi_grid21_160x120/part-NN.jsonl.gz. This script carries it on:

1. OUT/results.jsonl is made from the parts recorded so far (unless OUT already has one);
2. ``mivs sweep --grid 21 --method mi --size 160x120 --workers W --out OUT`` runs for
   ``--hours``, then is stopped (a sweep resumes where it stopped, losing at most the tasks
   in flight);
3. the records that no part holds yet become the next part, with part-NN.json beside it
   (records, their worker-hours, CPU, kernel path, checkout): commit both;
4. Table I of the tasks done so far is printed (``table_i_records.py``): the sweep runs
   its tasks in a seeded order that interleaves rz0, so an unfinished run is a uniform
   random subsample of the grid at every rz0.

``--hours 0`` runs nothing: it records what a sweep into OUT left (one stopped by hand).

Every part must come from code that gives the same outcomes: a change to the results
needs ``benchmarks/sweep_recheck.py`` on a part before the run goes on.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from mivs import _core
from mivs._machine import cpu_description
from mivs.sweep import load_results
from table_i_records import load_parts, same_outcome
from table_i_records import main as table_i_main

ROOT = Path(__file__).resolve().parents[1]
PARTS = ROOT / "benchmarks" / "results" / "sweep_mi_grid21_160x120"
CLI = "import sys; from mivs.cli import main; sys.exit(main())"  # the `mivs` command of this interpreter
GRID = 21
SWEEP = ["--grid", str(GRID), "--method", "mi", "--size", "160x120"]
TASKS = GRID**3 * 6  # the six rz0 of Table I


def recorded_parts(folder: Path) -> list[Path]:
    return sorted(folder.glob("part-*.jsonl.gz"))


def commit() -> str:
    out = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def run_for(hours: float, workers: int, out: Path) -> None:
    """``mivs sweep`` into ``out`` until it ends or ``hours`` have passed."""
    cmd = [sys.executable, "-c", CLI, "sweep", *SWEEP, "--workers", str(workers), "--out", str(out)]
    proc = subprocess.Popen(cmd, start_new_session=True)  # its own group: the pool's workers stop with it
    try:
        proc.wait(timeout=hours * 3600.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("full-grid"))
    ap.add_argument("--parts", type=Path, default=PARTS, help="where the parts are kept (default: %(default)s)")
    args = ap.parse_args(argv)
    if not args.hours >= 0 or args.workers < 1:
        raise SystemExit("full_grid.py: --hours must be >= 0 and --workers >= 1")
    checkout = commit()  # the code that runs; the tree may change while it does
    parts = recorded_parts(args.parts)
    earlier = load_parts(parts)
    results = args.out / "results.jsonl"
    if not results.exists():
        args.out.mkdir(parents=True, exist_ok=True)
        results.write_text("".join(json.dumps(r) + "\n" for r in earlier.values()))
    if args.hours > 0:
        run_for(args.hours, args.workers, args.out)
    done, _ = load_results(results)  # a line cut by the stop is left out: its task runs next time
    changed = [tid for tid, r in done.items() if tid in earlier and not same_outcome(earlier[tid], r)]
    if changed:
        raise SystemExit(f"{results}: {len(changed)} tasks (e.g. {changed[0]}) have another outcome than in the parts")
    new = [r for tid, r in done.items() if tid not in earlier]
    if new:
        n = int(parts[-1].name.split("-")[1].split(".")[0]) + 1 if parts else 1
        args.parts.mkdir(parents=True, exist_ok=True)
        path = args.parts / f"part-{n:02d}.jsonl.gz"
        path.write_bytes(gzip.compress("".join(json.dumps(r) + "\n" for r in new).encode(), mtime=0))
        work = sum(r.get("timing", {}).get("task_s", 0.0) for r in new) / 3600.0
        info = {"records": len(new), "worker_hours": round(work, 2), "cpu": cpu_description(),
                "kernel_path": _core.PATH, "checkout": checkout, "command": "mivs sweep " + " ".join(SWEEP)}
        path.with_name(f"part-{n:02d}.json").write_text(json.dumps(info, indent=2) + "\n")
        parts.append(path)
        print(f"full_grid.py: {len(new)} new records in {path}")
    total = len(earlier) + len(new)
    print(f"full_grid.py: {total} of {TASKS} tasks recorded")
    if parts:
        table_i_main([str(p) for p in parts] + ["--sample", "0"])


if __name__ == "__main__":
    main()
