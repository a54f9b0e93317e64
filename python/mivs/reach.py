"""The reach benchmark: one family of start poses, run on many textures.

Each case is a positioning task on the planar renderer (``tasks.run_task`` with the
task defaults: the texture 2.4 m wide, its mean grey beyond it, the desired pose 1 m
above it, lambda dt = 0.8, at most 1500 iterations) from one of ``REACH_STARTS``. A case
converged (loose) if it ends within 1 cm and 1 deg, strictly within 1 mm and 0.1 deg;
otherwise ``failure_mode`` names how it ended. ``benchmarks/reach.py`` runs the
textures and writes the tables and the success map of docs/results.md.
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from .servo import StopRule
from .tasks import PAPER_TASKS, TaskConfig, check_fields, run_task, task_stop

__all__ = ["REACH_STARTS", "failure_mode", "run_case"]

#: name -> start offset (tx, ty, tz in m; rx, ry, rz in deg, camera frame of the desired pose).
REACH_STARTS = {
    "x 0.1": (0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
    "x 0.2": (0.2, 0.0, 0.0, 0.0, 0.0, 0.0),
    "x 0.3": (0.3, 0.0, 0.0, 0.0, 0.0, 0.0),
    "y 0.1": (0.0, 0.1, 0.0, 0.0, 0.0, 0.0),
    "y 0.2": (0.0, 0.2, 0.0, 0.0, 0.0, 0.0),
    "y 0.3": (0.0, 0.3, 0.0, 0.0, 0.0, 0.0),
    "closer 0.3": (0.0, 0.0, 0.3, 0.0, 0.0, 0.0),
    "farther 0.3": (0.0, 0.0, -0.3, 0.0, 0.0, 0.0),
    "rz 10": (0.0, 0.0, 0.0, 0.0, 0.0, 10.0),
    "rz 30": (0.0, 0.0, 0.0, 0.0, 0.0, 30.0),
    "rz 50": (0.0, 0.0, 0.0, 0.0, 0.0, 50.0),
    # the Section V-A geometries (tasks.PAPER_TASKS)
    "nominal": PAPER_TASKS["nominal"],
    "lights": PAPER_TASKS["lights"],
    "spotlight": PAPER_TASKS["spotlight"],
    "occlusion": PAPER_TASKS["occlusion"],
    # ViSP's photometric servoing example: cdMc translation (-0.155, -0.286, -0.155) m,
    # theta-u (-15, 5, -20) deg (0.360 m, 25.5 deg)
    "visp": (-0.155, -0.286, -0.155, -15.0, 5.0, -20.0),
    # the paper's 0.18 m / 12.2 deg with the least overlap that error allows here: 53 % of
    # the desired view seen at the start ([DM11, Sec. V-A-1]: about 50 %)
    "overlap 50%": (0.06, -0.13, 0.11, 10.0, 6.4, -2.6),
}

#: Reasons of tasks.run_task -> the failure modes of the benchmark.
_MODES = (
    ("diverged", "diverged"),
    ("left the workspace", "left the workspace"),
    ("MI collapse", "lost the view"),
    ("local optimum", "local optimum"),
    ("iteration limit", "still moving"),
)


#: The settings of a task's stop rule that run_case takes beside TaskConfig's fields.
STOP_FIELDS = tuple(f.name for f in dataclasses.fields(StopRule))


def failure_mode(summary: dict) -> str:
    """"converged", or how a task that did not converge ended: diverged, left the
    workspace, lost the view (MI collapse: the images no longer share information),
    local optimum (at rest away from the goal), still moving (the iteration limit),
    or the loop's own reason."""
    if not (isinstance(summary, dict) and {"converged", "reason"} <= set(summary)):
        raise ValueError(f"summary: expected a task summary with 'converged' and 'reason', got {summary!r}")
    if summary["converged"]:
        return "converged"
    for key, mode in _MODES:
        if key in summary["reason"]:
            return mode
    return summary["reason"]


def run_case(texture, start, method: str = "mi", *, max_iter: int = 1500, **config) -> dict:
    """One case: a JSON-ready record (converged, strict, mode, iterations, errors, time).
    ``texture``: a grey image, a shipped texture's name or an image file (as TaskConfig's).
    ``config``: TaskConfig fields, and settings of its stop rule (``stall_window=300``)."""
    t0 = time.perf_counter()
    stop = {k: config.pop(k) for k in list(config) if k in STOP_FIELDS}
    check_fields(config, "config", taken={"renderer", "stop"}, by="run_case")
    texture = texture if isinstance(texture, (str, os.PathLike)) else np.asarray(texture)  # a name, file or image
    cfg = TaskConfig(method=method, renderer="planar", texture=texture, start=tuple(start),
                     stop=task_stop(max_iter=max_iter, **stop), **config)
    s = run_task(cfg).summary.to_dict()
    return {"converged": s["converged"], "strict": s["final_error_t_m"] < 1e-3 and s["final_error_r_deg"] < 0.1,
            "mode": failure_mode(s), "reason": s["reason"], "iterations": s["iterations"],
            "initial_error_t_m": s["initial_error_t_m"], "initial_error_r_deg": s["initial_error_r_deg"],
            "final_error_t_m": s["final_error_t_m"], "final_error_r_deg": s["final_error_r_deg"],
            "initial_visible_fraction": s["initial_visible_fraction"], "events": s["events"],
            "task_s": time.perf_counter() - t0}
