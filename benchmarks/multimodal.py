"""Multimodal positioning: the reference is the map, the scene the satellite image.

    python benchmarks/multimodal.py [--starts 50] [--seed 0] [--methods mi-global mi mi-hybrid sift]
                                    [--workers 2] [--out benchmarks/results/multimodal]

Starts are drawn with numpy's default_rng(seed): a translation uniform in the ball of
radius 0.5 m, a rotation about a uniform axis by an angle uniform in [0, 30] deg, kept
when the start sees at least half of the desired view ([DM11, Sec. V-A-1]: the least
overlap of its runs) and when neither ``sift`` nor ``mi-hybrid`` (SIFT with simulated
oblique views) finds MIN_MATCHES inlier matches at the start. Every method runs from
those starts (planar renderer, the task defaults: the desired pose 1 m above the 2.4 m
wide plane, at most 1500 iterations). Converged: within 1 cm and 1 deg (loose: the map
and the satellite image need not peak at the same pose to the millimetre). Writes
records.jsonl, table.md and multimodal.png (reference map, start, final view, and the map
and the final view in alternate tiles) to --out. Any CPU; the table says which.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from mivs._machine import cpu_description
from mivs.baselines import MIN_MATCHES, SIMULATED_CONTRAST, SIMULATED_TILTS, SiftServo
from mivs.camera import CameraIntrinsics
from mivs.geometry import pose_from_offset
from mivs.reach import failure_mode
from mivs.sim.planar import PlanarScene, fronto_parallel_pose, visible_fraction
from mivs.sweep import wilson
from mivs.tasks import TaskConfig, run_task, task_stop
from mivs.textures import MULTIMODAL, load_texture

REFERENCE, SCENE = MULTIMODAL  # the map, the satellite image
MIN_VISIBLE = 0.5


def draw_starts(n: int, seed: int, max_t: float = 0.5, max_r: float = 30.0) -> list[dict]:
    """The seeded SIFT-less starts (see the module's docstring), with how many were drawn."""
    cfg = TaskConfig(renderer="planar")
    camera = CameraIntrinsics.from_fovy(cfg.fovy, *cfg.size)
    w_T_cd = fronto_parallel_pose(cfg.distance)
    ref = PlanarScene(load_texture(REFERENCE), cfg.width_m, camera, cfg.size).render(w_T_cd)
    scene = PlanarScene(load_texture(SCENE), cfg.width_m, camera, cfg.size)
    plain = SiftServo(ref, camera)
    simulated = SiftServo(ref, camera, tilts=SIMULATED_TILTS, contrast=SIMULATED_CONTRAST)
    rng = np.random.default_rng(seed)
    starts, drawn = [], 0
    while len(starts) < n:
        drawn += 1
        d = rng.normal(size=3)
        t = d / np.linalg.norm(d) * max_t * rng.uniform() ** (1 / 3)
        a = rng.normal(size=3)
        r = a / np.linalg.norm(a) * rng.uniform(0.0, max_r)
        start = tuple(float(v) for v in np.concatenate([t, r]))
        w_T_c0 = pose_from_offset(w_T_cd, start)
        if visible_fraction(camera, cfg.size, w_T_c0, w_T_cd) < MIN_VISIBLE:
            continue
        img = scene.render(w_T_c0)
        matches = (len(plain.matches(img)[0]), len(simulated.matches(img)[0]))
        if max(matches) >= MIN_MATCHES:
            continue
        starts.append({"start": start, "draw": drawn, "sift_matches": matches[0], "mi_hybrid_matches": matches[1]})
    return starts


def _run(job):
    method, k, start, max_iter = job
    t0 = time.perf_counter()
    out = run_task(TaskConfig(method=method, renderer="planar", texture=SCENE, reference_texture=REFERENCE,
                              start=tuple(start), stop=task_stop(max_iter=max_iter)))
    s = out.summary.to_dict()
    rec = {"method": method, "case": k, "start": list(start), "converged": s["converged"], "mode": failure_mode(s),
           "reason": s["reason"], "iterations": s["iterations"], "initial_error_t_m": s["initial_error_t_m"],
           "initial_error_r_deg": s["initial_error_r_deg"], "final_error_t_m": s["final_error_t_m"],
           "final_error_r_deg": s["final_error_r_deg"], "events": s["events"], "task_s": time.perf_counter() - t0}
    return rec, (out.desired, out.initial, out.final) if method == "mi-global" else None


def checkerboard(a: np.ndarray, b: np.ndarray, tiles: tuple = (4, 3)) -> np.ndarray:
    """a and b in alternate tiles (tiles across, down): where b is registered to a, edges
    run on across the tile borders."""
    h, w = a.shape
    cols = (np.arange(w) * tiles[0] // w)[None, :]
    rows = (np.arange(h) * tiles[1] // h)[:, None]
    return np.where((rows + cols) % 2 == 0, a, b)


def figure(images, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    desired, initial, final = images
    fig, ax = plt.subplots(1, 4, figsize=(13, 2.9))
    for a, img, title in zip(ax, (desired, initial, final, checkerboard(desired, final)),
                             ("reference (map)", "start (satellite)", "final (satellite)",
                              "map and final view, alternate tiles"), strict=True):
        a.imshow(img, cmap="gray", vmin=0, vmax=255)
        a.set_title(title, fontsize=10)
        a.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", nargs="+", default=["mi-global", "mi", "mi-hybrid", "sift"])
    ap.add_argument("--max-iter", type=int, default=1500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/multimodal")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    starts = draw_starts(args.starts, args.seed)
    print(f"{len(starts)} SIFT-less starts kept of {starts[-1]['draw']} drawn (seed {args.seed})", flush=True)
    jobs = [(m, k, s["start"], args.max_iter) for m in args.methods for k, s in enumerate(starts)]
    records, shown = [], None
    with ProcessPoolExecutor(args.workers) as pool, open(out / "records.jsonl", "w") as f:
        for rec, images in pool.map(_run, jobs):
            rec.update({k: v for k, v in starts[rec["case"]].items() if k != "start"})
            records.append(rec)
            f.write(json.dumps(rec) + "\n")
            f.flush()
            if images is not None and rec["converged"] and shown is None:
                shown = images
            print(f"{rec['method']:10s} case {rec['case']:2d}: {rec['mode']} ({rec['iterations']} it, "
                  f"{rec['task_s']:.1f} s)", flush=True)
    lines = [f"{len(starts)} SIFT-less starts of {starts[-1]['draw']} drawn (seed {args.seed}); "
             f"{cpu_description()}, {args.workers} workers", "",
             "| method | converged (1 cm, 1°) | 95 % interval | median iterations (converged) | median s per task | "
             "how the others ended |", "|---|---|---|---|---|---|"]
    for m in args.methods:
        rs = [r for r in records if r["method"] == m]
        ok = [r for r in rs if r["converged"]]
        lo, hi = wilson(len(ok), len(rs))
        modes = {}
        for r in rs:
            if not r["converged"]:
                modes[r["mode"]] = modes.get(r["mode"], 0) + 1
        it = f"{np.median([r['iterations'] for r in ok]):.0f}" if ok else "-"
        share = f"{len(ok)} of {len(rs)} ({100 * len(ok) / len(rs):.0f} %)"
        lines.append(f"| `{m}` | {share} | {lo:.0f}–{hi:.0f} % | {it} | {np.median([r['task_s'] for r in rs]):.1f} | "
                     f"{', '.join(f'{k} {v}' for k, v in sorted(modes.items(), key=lambda kv: -kv[1])) or '-'} |")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if shown is not None:
        figure(shown, out / "multimodal.png")


if __name__ == "__main__":
    main()
