"""A golden run: fixed tasks whose whole trajectories a change meant to move no result must keep.

    python benchmarks/golden.py --write golden.json [--workers 2]   # before the change
    python benchmarks/golden.py --check golden.json [--workers 2]   # after it: exit 1 on a difference

The tasks: the first ``--per-rz`` starts of each rz0 in the whole grid's seeded run order
(``mivs.sweep.run_order``, the order of benchmarks/full_grid.py) with ``mi`` at 160x120 and
the `paper` protocol, the second start of each rz0 with ``ssd`` and ``mi-hybrid``, the first
with ``mi-global``, and Sec. V-A's nominal task in MuJoCo (``mi``, 60 iterations). For each, a SHA-256 of every
pose, velocity, cost and error of the loop, bit for bit, and its stop reason: equal digests
mean the same run, not a close one. sweep_recheck.py is the check for a change that moves
results at rounding level (it compares outcomes); this one is for a change that must not.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import hashlib
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from mivs.sweep import SweepConfig, _task_config, grid_tasks, run_order
from mivs.tasks import TaskConfig, run_task, task_stop

SIZE = (160, 120)


def cases(per_rz: int) -> list[dict]:
    """The golden tasks, each as {"name", "method", "start"} (start None: the nominal task in MuJoCo)."""
    order = run_order(grid_tasks(SweepConfig(grid=21)), 0)
    out = []
    # (method, the starts of each rz0 it runs): the second start converges with mi, so the hybrid switches
    for method, pick in (("mi", slice(per_rz)), ("ssd", slice(1, 2)), ("mi-hybrid", slice(1, 2)),
                         ("mi-global", slice(1))):
        for rz in sorted({t["rz0"] for t in order}):
            for t in [t for t in order if t["rz0"] == rz][pick]:
                out.append({"name": f"{method} {t['id']}", "method": method, "start": t["start"]})
    out.append({"name": "mi nominal (mujoco)", "method": "mi", "start": None})
    return out


def digest(case: dict) -> dict:
    """Runs one golden task: its stop reason, iterations and the SHA-256 of its trajectory."""
    if case["start"] is None:
        cfg = TaskConfig(method=case["method"], renderer="mujoco", stop=task_stop(max_iter=60))
    else:
        cfg = _task_config(SweepConfig(grid=21, method=case["method"], size=SIZE), case["start"])
    t0 = time.perf_counter()
    res = run_task(cfg).result
    h = hashlib.sha256()
    for name in ("poses", "velocities", "costs", "errors_t", "errors_r"):
        h.update(name.encode())
        h.update(np.ascontiguousarray(np.asarray(getattr(res, name), dtype=np.float64)).tobytes())
    return {"name": case["name"], "reason": res.reason, "iterations": res.iterations, "sha256": h.hexdigest(),
            "task_s": round(time.perf_counter() - t0, 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", metavar="FILE", help="run the golden tasks and record their digests")
    mode.add_argument("--check", metavar="FILE", help="run them again and compare with FILE")
    ap.add_argument("--per-rz", type=int, default=3, help="mi tasks per rz0")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    earlier = None
    if args.check:
        if not Path(args.check).is_file():
            raise SystemExit(f"golden.py: --check: no such file: {args.check}")
        earlier = json.loads(Path(args.check).read_text())
        todo = earlier["cases"]
    else:
        todo = cases(args.per_rz)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(pool.map(digest, todo, chunksize=1))
    wall = time.perf_counter() - t0
    if args.write:
        Path(args.write).write_text(json.dumps({"cases": todo, "runs": runs}, indent=1) + "\n")
        print(f"golden.py: {len(runs)} tasks in {wall:.0f} s, digests in {args.write}")
        return 0
    keys = ("reason", "iterations", "sha256")
    differ = [(a, b) for a, b in zip(runs, earlier["runs"], strict=True) if any(a[k] != b[k] for k in keys)]
    print(f"golden.py: {len(runs)} tasks in {wall:.0f} s ({sum(r['task_s'] for r in runs):.1f} s of work, "
          f"{sum(r['task_s'] for r in earlier['runs']):.1f} s in the golden run): "
          f"{len(runs) - len(differ)} identical, {len(differ)} differ")
    for a, b in differ:
        print(f"  {a['name']}: {b['reason']} after {b['iterations']} before, {a['reason']} after {a['iterations']} now")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
