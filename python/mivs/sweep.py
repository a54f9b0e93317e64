"""The convergence study of [DM11, Sec. VI-A] (Table I, Fig. 9): one positioning task
per initial pose of a grid, in parallel, resumable, on one machine or a Ray cluster.

Grid: the camera centre on an n x n x n grid around the desired pose, x and y in
[-2, 2] m, z in [-1, 1] m, each camera looking at the target centre, then turned
by rz0 about its optical axis. The desired pose is fronto-parallel at
DESIRED_DISTANCE, chosen so that x = +-2 m gives the paper's +-60 degrees.
Results are appended to ``results.jsonl`` as each task finishes (one JSON object
a line); a re-run skips the tasks already there, and a truncated or corrupt line
is reported and its task run again.
"""

from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import laws
from ._numbers import is_whole
from ._validate import as_choice, as_count, as_image_size, as_positive, as_ray_address, as_seed
from .protocol import desired_pose, start_offset, view_centre
from .table import (  # noqa: F401 - the sweep's records and tables, published here first
    LOOSE,
    PAPER_TABLE_I,
    STRICT,
    format_table,
    load_results,
    meets,
    rz_tag,
    table_i,
    wilson,
    write_tables,
)
from .tasks import TaskConfig, check_fields, check_reference, check_task, run_task, task_stop

__all__ = ["PAPER_TABLE_I", "SweepConfig", "completed_prefix", "grid_tasks", "load_results", "run_order", "run_sweep",
           "table_i"]

#: Desired camera height (m): atan(2 / 1.155) = 60 degrees at the grid's x = +-2 m.
DESIRED_DISTANCE = 1.155
#: The sweep protocols: image size, iteration budget and stall window (0: none).
#: "paper" is the faithful one (the paper's image size; a task ends at rest, diverged,
#: out of the workspace, on MI collapse or after 5000 iterations); "fast" is a quick
#: screen whose stall rule (< 1 % progress in 100 iterations) cuts runs that would
#: converge after a long plateau.
PROTOCOLS = {
    "paper": {"size": (320, 240), "max_iter": 5000, "stall_window": 0},
    "fast": {"size": (160, 120), "max_iter": 2000, "stall_window": 100},
}


@dataclass
class SweepConfig:
    grid: int = 5  # points per axis (the paper: 21)
    rz: tuple = (0, 10, 20, 30, 40, 50)
    method: str = "mi"
    renderer: str = "planar"
    texture: str = "coffee"
    protocol: str = "paper"
    max_iter: int | None = None  # None: the protocol's
    stall_window: int | None = None  # None: the protocol's; > 0 stops a task whose error falls by < 1 % in it
    size: tuple | None = None  # (width, height); None: the protocol's
    sample: int | None = None  # this many starts per rz0, drawn at random from the grid (seeded)
    seed: int = 0
    extent_xy: float = 2.0
    extent_z: float = 1.0
    debias: bool | None = None
    as_printed: bool = False
    tilt: float = 0.0  # desired view turned about its x axis (deg); the starts look at what it sees
    scene: str = "plane"  # or "drape" (MuJoCo renderer)
    extra: dict = field(default_factory=dict)  # further TaskConfig fields

    def validate(self) -> SweepConfig:
        """Raises ValueError naming the first bad setting (run_sweep calls it)."""
        laws.get(self.method)
        self.resolved("size")  # checks the protocol
        try:
            angles = [float(a) for a in self.rz if not isinstance(a, (bool, str))]
        except (TypeError, ValueError):
            angles = []
        if not angles or len(angles) != len(self.rz) or not all(math.isfinite(a) and abs(a) <= 180.0 for a in angles):
            raise ValueError(f"rz: expected one or more angles in [-180, 180] deg, got {self.rz!r}")
        if len({rz_tag(a) for a in angles}) != len(angles):
            raise ValueError(f"rz: expected distinct angles, got {self.rz}")
        for name in ("extent_xy", "extent_z"):
            as_positive(getattr(self, name), name)
        if (low := desired_pose(DESIRED_DISTANCE, self.tilt, self.scene)[2, 3] - float(self.extent_z)) <= 0.0:
            raise ValueError(f"extent_z: the grid's lowest cameras would be at {low:.3f} m, not above the plane")
        as_seed(self.seed)
        if not is_whole(self.grid) or not 1 <= self.grid <= 101:
            raise ValueError(f"grid: expected 1 to 101 points per axis, got {self.grid}")
        for name in ("max_iter", "sample"):
            if getattr(self, name) is not None:
                as_count(getattr(self, name), name)
        if self.stall_window is not None:
            as_count(self.stall_window, "stall_window", low=0)  # 0: no stall rule
        if self.size is not None and min(as_image_size(self.size)) < 8:
            raise ValueError(f"size: expected WxH with W, H >= 8, e.g. 320x240, got {self.size!r}")
        check_fields(self.extra, "extra", taken={*_sweep_fields(self), "start"})
        check_task(self.task())  # every task's checks at the nominal start: flags, texture, law options
        return self

    def task(self, start=None) -> TaskConfig:
        """The TaskConfig of the sweep's task from ``start`` (None: the paper's nominal start)."""
        return _task_config(self, start)

    def resolved(self, name: str):
        """A protocol setting (size, max_iter, stall_window): the explicit value, else the protocol's."""
        protocol = PROTOCOLS[as_choice(self.protocol, "protocol", tuple(PROTOCOLS))]
        value = getattr(self, name)
        return protocol[name] if value is None else value


def sample_indices(n: int, sample: int | None, seed: int) -> list[int]:
    """The grid indices a sweep runs at each rz0: all n, or ``sample`` of them drawn
    without replacement by numpy's default_rng(seed), sorted (the same for every method)."""
    if sample is None:
        return list(range(n))
    if not is_whole(sample) or sample < 1:
        raise ValueError(f"sample: expected a positive number of starts, got {sample!r}")
    pick = np.random.default_rng(int(seed)).choice(n, size=min(int(sample), n), replace=False)
    return sorted(int(i) for i in pick)


def run_order(tasks: list[dict], seed: int) -> list[dict]:
    """The order a sweep runs its tasks in: each rz0's tasks in a seeded random order,
    the rz0 values taken in turn. Outcomes do not depend on it; it makes the tasks done
    when a sweep is stopped early a uniform random subsample of the grid at every rz0."""
    rz_values = sorted({t["rz0"] for t in tasks})
    rank = {}
    for rz in rz_values:
        ids = [t["id"] for t in tasks if t["rz0"] == rz]
        perm = np.random.default_rng(int(seed)).permutation(len(ids))
        rank.update({tid: int(r) for tid, r in zip(ids, perm, strict=True)})
    rz_index = {rz: i for i, rz in enumerate(rz_values)}
    return sorted(tasks, key=lambda t: (rank[t["id"]], rz_index[t["rz0"]]))


def completed_prefix(results_by_id: dict, tasks: list[dict], seed: int) -> list[dict]:
    """The records of the longest run-order prefix (``run_order``) done at each rz0: an
    unbiased subsample of an unfinished sweep, whatever ran out of order."""
    out = []
    for rz in sorted({t["rz0"] for t in tasks}):
        for t in run_order([t for t in tasks if t["rz0"] == rz], seed):
            if t["id"] not in results_by_id:
                break
            out.append(results_by_id[t["id"]])
    return out


def grid_tasks(cfg: SweepConfig) -> list[dict]:
    """Every task of the sweep: id, grid offsets (m), rz0 (deg), start offset; with
    ``cfg.sample``, the seeded sample of the grid's starts at each rz0."""
    n = int(cfg.validate().grid)  # a ValueError naming a bad setting (start_offset checks no camera)
    xs = np.linspace(-cfg.extent_xy, cfg.extent_xy, n) if n > 1 else np.zeros(1)
    zs = np.linspace(-cfg.extent_z, cfg.extent_z, n) if n > 1 else np.zeros(1)
    w_T_cd = desired_pose(DESIRED_DISTANCE, cfg.tilt, cfg.scene)
    cd_T_w, aim = np.linalg.inv(w_T_cd), np.array(view_centre(w_T_cd))
    keep = set(sample_indices(n ** 3, cfg.sample, cfg.seed))
    tasks = []
    for rz in cfg.rz:
        for i, x in enumerate(xs):
            for j, y in enumerate(xs):
                for k, z in enumerate(zs):
                    if (i * n + j) * n + k not in keep:
                        continue
                    tid = f"rz{rz_tag(rz)}_{i}_{j}_{k}"
                    height = w_T_cd[2, 3] + z
                    if abs(x) < 1e-12 and abs(y) < 1e-12 and cfg.tilt == 0.0:
                        start = (0.0, 0.0, -z, 0.0, 0.0, float(rz))  # on the axis: no look-at needed
                    else:
                        start = start_offset(cd_T_w, np.array([x, y, height]), float(rz), aim)
                    tasks.append({"id": tid, "rz0": float(rz), "grid": [float(x), float(y), float(z)],
                                  "start": list(start)})
    return tasks


def _sweep_fields(cfg: SweepConfig) -> dict:
    """The TaskConfig fields a sweep sets from its own settings (``extra`` may not set them)."""
    # success: STRICT; at rest: < 10 um per iteration; diverged: 3x the initial error (rotation included) + 0.5 m
    stop = task_stop(max_iter=cfg.resolved("max_iter"), tol_t=STRICT[0], tol_r=STRICT[1], rest_t=1e-5, rest_r=1e-3,
                     stall_window=cfg.resolved("stall_window"))
    return {"method": cfg.method, "renderer": cfg.renderer, "texture": cfg.texture, "stop": stop,
            "distance": DESIRED_DISTANCE, "debias": cfg.debias, "as_printed": cfg.as_printed, "tilt": cfg.tilt,
            "scene": cfg.scene}


def _task_config(cfg: SweepConfig, start) -> TaskConfig:
    options = {"diverge_margin": 0.5, "size": tuple(cfg.resolved("size")), **cfg.extra}
    if start is not None:
        options["start"] = tuple(start)
    return TaskConfig(**_sweep_fields(cfg), **options)


def run_one(cfg: SweepConfig, task: dict) -> dict:
    """One task of the sweep as a JSON-ready record (never raises for a bad pose)."""
    record = {"id": task["id"], "rz0": task["rz0"], "grid": task["grid"], "start": task["start"]}
    t0 = time.perf_counter()
    task_cfg = _task_config(cfg, task["start"])
    try:
        out = run_task(task_cfg)
    except ValueError as exc:
        try:
            check_task(task_cfg)  # the checks run_task makes before it starts, alone
            reason = f"error during the task: {exc}"  # a bug, not an outcome: kept, the sweep goes on
        except ValueError:
            reason = f"invalid start: {exc}"  # e.g. the start sees nothing of the reference
        return {**record, "converged": False, "reason": reason, "iterations": 0,
                "timing": {"task_s": time.perf_counter() - t0}}
    s = out.summary.to_dict()
    keys = ("converged", "reason", "iterations", "initial_error_t_m", "initial_error_r_deg", "final_error_t_m",
            "final_error_r_deg", "path_length_m", "geodesic_integral_m2", "initial_visible_fraction")
    # timings vary from run to run; everything else is identical whatever the workers and backend
    timing = {"task_s": time.perf_counter() - t0, "render_ms": s["ms_per_iteration_render"],
              "law_ms": s["ms_per_iteration_kernel"]}
    events = {"events": s["events"]} if s["events"] else {}  # e.g. when a hybrid law switched, and why
    return {**record, **{k: s[k] for k in keys}, **events, "timing": timing}


def timing_summary(results) -> dict:
    """Per-task cost of the timed records: seconds per task (one worker), iterations per
    task, and the milliseconds per iteration spent rendering, in the law and in the loop."""
    timed = [r for r in results if "timing" in r and r.get("iterations", 0) > 0]
    if not timed:
        return {"tasks": 0}
    iters = sum(r["iterations"] for r in timed)
    task_s = sum(r["timing"]["task_s"] for r in timed)
    render = sum(r["timing"]["render_ms"] * r["iterations"] for r in timed) / iters
    law = sum(r["timing"]["law_ms"] * r["iterations"] for r in timed) / iters
    per_iter = 1e3 * task_s / iters
    return {"tasks": len(timed), "s_per_task": task_s / len(timed), "iterations": iters / len(timed),
            "ms_per_iteration": per_iter, "render_ms": render, "law_ms": law, "other_ms": per_iter - render - law}


def _append(path: Path, record: dict) -> None:
    with path.open("a") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _ray_run(cfg, todo, address, on_result):
    import ray

    try:
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False,
                 include_dashboard=False, configure_logging=False)
    except ConnectionError as exc:  # no cluster at the address
        raise ValueError(f"address: {str(exc).splitlines()[0]}") from None
    remote = ray.remote(max_retries=2)(run_one)
    pending = {remote.remote(cfg, t): t for t in todo}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        ref = done[0]
        task = pending.pop(ref)
        try:
            on_result(ray.get(ref))
        except Exception as exc:  # noqa: BLE001 - a worker that died: record the task as failed
            on_result({"id": task["id"], "rz0": task["rz0"], "grid": task["grid"], "start": task["start"],
                       "converged": False, "reason": f"worker failed: {type(exc).__name__}", "iterations": 0})


def run_sweep(cfg: SweepConfig, out_dir, *, workers: int = 1, backend: str = "local", address=None,
              progress=None) -> dict:
    """Runs (or resumes) a sweep; returns {"results": [...], "table": [...], "bad_lines": [...]}.
    ``progress(done, total)``: once when the checks have passed and the tasks begin, then after each task."""
    if as_choice(backend, "backend", ("local", "ray")) == "ray":
        as_ray_address(address)  # before anything runs: ray.init waits minutes where nothing answers
    if int(workers) < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    tasks = grid_tasks(cfg)  # validates cfg first: nothing is written for a bad one
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ValueError(f"out_dir: cannot make the folder {out}: a file is in the way") from None
    (out / "sweep.json").write_text(json.dumps(asdict(cfg), indent=2) + "\n")
    path = out / "results.jsonl"
    done, bad = load_results(path)
    if bad:  # rewrite the file with its good records only
        path.write_text("".join(json.dumps(done[t["id"]]) + "\n" for t in tasks if t["id"] in done))
    todo = [t for t in run_order(tasks, cfg.seed) if t["id"] not in done]
    count = [len(tasks) - len(todo)]
    if todo:  # every task's reference: a law that refuses it is refused once, before the tasks
        reference_task = _task_config(cfg, None)
        if backend == "local" and workers > 1:  # in a child: no renderer in the parent the pool forks
            with ProcessPoolExecutor(max_workers=1) as pool:
                pool.submit(check_reference, reference_task).result()
        else:
            check_reference(reference_task)
    if progress:
        progress(count[0], len(tasks))

    def on_result(rec):
        _append(path, rec)
        done[rec["id"]] = rec
        count[0] += 1
        if progress:
            progress(count[0], len(tasks))

    if backend == "ray":
        _ray_run(cfg, todo, address, on_result)
    elif workers == 1:
        for t in todo:
            on_result(run_one(cfg, t))
    else:
        _pool_run(cfg, todo, workers, on_result)
    results = [done[t["id"]] for t in tasks]
    table = table_i(results)
    write_tables(table, out)
    return {"results": results, "table": table, "bad_lines": bad}


def _worker(cfg, task):
    """Runs in a pool process; looks ``run_one`` up at call time (the tests replace it)."""
    return run_one(cfg, task)


def _pool_run(cfg, todo, workers, on_result):
    """Process pool; a task whose worker dies is run once more, then recorded as failed."""
    from concurrent.futures.process import BrokenProcessPool

    attempts = {t["id"]: 0 for t in todo}
    queue = list(todo)
    while queue:
        retry = []
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(_worker, cfg, t): t for t in queue}
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    on_result(fut.result())
                except BrokenProcessPool:
                    attempts[task["id"]] += 1
                    if attempts[task["id"]] < 2:
                        retry.append(task)
                    else:
                        on_result({"id": task["id"], "rz0": task["rz0"], "grid": task["grid"],
                                   "start": task["start"], "converged": False,
                                   "reason": "worker died twice", "iterations": 0})
        queue = retry
