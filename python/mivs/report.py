"""What runs write: a task's outputs, a comparison's tables, figures from earlier outputs.

``run_to(cfg, out_dir)`` runs one task and writes what ``mivs servo`` writes:
result.json (summary and per-iteration history), desired / initial / final images,
error images, errors.png (Fig. 5) and, with ``video``, video.mp4. ``figures_from``
makes the summary figures of earlier output folders (``mivs figures --from``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .plots import plot_comparison_summary, plot_convergence_domain, plot_history
from .table import load_results, rz_tag
from .tasks import TaskConfig, TaskOutcome, run_task

__all__ = ["comparison_table", "error_image", "figures_from", "history", "run_to", "write_comparison", "write_run",
           "write_summary"]


def history(outcome: TaskOutcome) -> dict:
    """The per-iteration record of a task as JSON-ready lists (stored in result.json); the
    non-finite cost that stopped a task ("non-finite cost") as null, NaN being no JSON."""
    res = outcome.result
    comp = res.error_components(outcome.w_T_cd)
    return {"dt": outcome.config.dt, "error_t_m": list(map(float, res.errors_t)),
            "error_r_deg": list(map(float, res.errors_r)), "error_components": comp.tolist(),
            "velocity": [list(map(float, v)) for v in res.velocities],
            "cost": [float(c) if math.isfinite(c) else None for c in res.costs],
            "converged": bool(res.converged), "reason": res.reason}


def write_summary(out: TaskOutcome, directory, h: dict | None = None) -> Path:
    """result.json: the summary, and the per-iteration history that `mivs figures --from` plots
    (``h``: ``history(out)`` when the caller has it already)."""
    path = Path(directory) / "result.json"
    path.write_text(json.dumps({**out.summary.to_dict(), "history": history(out) if h is None else h}, indent=2)
                    + "\n")
    return path


def error_image(image, reference) -> np.ndarray:
    """128 + (I - I*) / 2 as uint8: grey where the images agree."""
    return np.clip(128.0 + 0.5 * (np.asarray(image, float) - reference), 0, 255).astype(np.uint8)


def write_run(out: TaskOutcome, directory) -> Path:
    """Everything ``mivs servo`` writes of a finished task but the video; returns result.json's path."""
    import cv2

    d = Path(directory)
    h = history(out)
    path = write_summary(out, d, h)
    for name, image in (("desired", out.desired), ("initial", out.initial), ("final", out.final)):
        cv2.imwrite(str(d / f"{name}.png"), image.astype("uint8"))
    cv2.imwrite(str(d / "error_initial.png"), error_image(out.initial, out.desired))
    cv2.imwrite(str(d / "error_final.png"), error_image(out.final, out.desired))
    plot_history(h, out.config.method, d / "errors.png", out.summary.events)
    return path


def run_to(cfg: TaskConfig, directory, *, video: bool = False, progress=None, on_start=None) -> TaskOutcome:
    """Runs one task (``run_task``, with its ``progress`` and ``on_start``) and writes its outputs into
    ``directory`` (``write_run``); with ``video``, video.mp4 of the camera view beside its error image, 25 frames/s."""
    import cv2

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    writer = None
    if video:
        w, h = cfg.size
        writer = cv2.VideoWriter(str(d / "video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25, (2 * w, h), False)

    def on_frame(img, ref):
        writer.write(cv2.hconcat([img.astype("uint8"), error_image(img, ref)]))

    try:
        outcome = run_task(cfg, progress=progress, on_frame=on_frame if writer is not None else None, on_start=on_start)
    finally:
        if writer is not None:
            writer.release()
    write_run(outcome, d)
    return outcome


#: The summary keys of a comparison's table.
SUMMARY_KEYS = ("converged", "reason", "iterations", "final_error_t_m", "final_error_r_deg", "path_length_m",
                "geodesic_integral_m2")


def comparison_table(outcomes) -> str:
    """summary.md: one row per method."""
    lines = ["| method | converged | reason | iterations | final error (mm) | final error (deg) | "
             "path length (m) | geodesic integral (m^2) |", "|---|---|---|---|---|---|---|---|"]
    for o in outcomes:
        s = o.summary
        switch = s.events.get("switch_iteration")
        name = s.method + (f" (switch at {switch})" if switch else "")
        lines.append(f"| {name} | {'yes' if s.converged else 'no'} | {s.reason} | {s.iterations} | "
                     f"{s.final_error_t_m * 1e3:.3f} | {s.final_error_r_deg:.3f} | {s.path_length_m:.3f} | "
                     f"{s.geodesic_integral_m2:.4f} |")
    return "\n".join(lines) + "\n"


def write_comparison(outcomes, directory) -> None:
    """summary.json (each method's summary, and the shared config) and summary.md."""
    d = Path(directory)
    summary = {o.summary.method: {k: getattr(o.summary, k) for k in (*SUMMARY_KEYS, "events")} for o in outcomes}
    summary["config"] = {k: v for k, v in outcomes[0].summary.config.items() if k != "method"}
    (d / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (d / "summary.md").write_text(comparison_table(outcomes))


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"from: {path} is not valid JSON ({exc})") from None


def _figure_of(path: Path, plot, *args) -> Path:
    """``plot(*args)``; a file that is not what mivs writes there is a ValueError naming it."""
    try:
        return plot(*args)
    except (KeyError, TypeError, IndexError, AttributeError) as exc:
        raise ValueError(f"from: {path} is not an output of mivs ({type(exc).__name__}: {exc})") from None


def figures_from(sources, out_dir) -> list:
    """Figures from earlier outputs: result.json (Fig. 5/6), summary.json (Fig. 11), results.jsonl (Fig. 9)."""
    made = []
    for src in sources:
        d = Path(src)
        if not d.is_dir():
            raise ValueError(f"from: no such folder: {d}")
        tag = d.name or "run"
        found = False
        if (d / "result.json").is_file():
            data = _read_json(d / "result.json")
            if isinstance(data, dict) and "history" in data:
                made.append(_figure_of(d / "result.json", plot_history, data["history"], data.get("method", "mi"),
                                       Path(out_dir) / f"fig5_{tag}.png", data.get("events")))
                found = True
        if (d / "summary.json").is_file():
            made.append(_figure_of(d / "summary.json", plot_comparison_summary, _read_json(d / "summary.json"),
                                   Path(out_dir) / f"fig11_{tag}.png"))
            found = True
        if (d / "results.jsonl").is_file():
            good, _ = load_results(d / "results.jsonl")
            results = list(good.values())

            def fig9(results=results, tag=tag):
                return [plot_convergence_domain(results, Path(out_dir) / f"fig9_{tag}_rz{rz_tag(rz)}.png", rz0=rz)
                        for rz in sorted({r["rz0"] for r in results})]

            made.extend(_figure_of(d / "results.jsonl", fig9))
            found = True
        if not found:
            raise ValueError(f"from: {d} holds no result.json, summary.json or results.jsonl")
    return made
