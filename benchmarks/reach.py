"""The reach benchmark: every method from the same family of starts on many real textures.

    python benchmarks/reach.py [--methods mi mi:printed ssd ssd:printed mi-adapt mi-hybrid]
        [--set tuning|held-out|all] [--max-iter 1500] [--workers 2] [--out reach-out]
        [--against benchmarks/results/reach.jsonl.gz]

Textures (grey, 2.4 m wide on the plane, planar renderer): the package's own, the images
bundled in scikit-image's wheel (``pip install scikit-image``) and three from
../shared/data (OpenCV and Landsat samples, read here, never shipped). They come in two
sets: the *tuning* set, on which the choices of the ``mi`` law were made, and the
*held-out* set, on which nothing was tuned; results are reported for each. The starts
are ``mivs.reach.REACH_STARTS``. A method ``NAME:printed`` runs NAME with
``as_printed=True`` (the paper's law); ``NAME:key=value:...`` sets TaskConfig fields
(``background=black``) or options of the MI law (``damping=0``, ``intensity_range=None``,
``sigmas=(1.0,)``, ``debias_coarse=True``), the ablation of docs/results.md. Writes OUT/results.jsonl (one case a line),
OUT/reach.md (per method and set: loose and strict %, per texture and failure mode),
OUT/reach.json and OUT/reach_map.png (the success map, texture x start, per method).
``--against FILE``: an earlier run's records, compared case by case with this run's (the way
to check that a change, or other library versions, moved no outcome of the benchmark).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import ast
import dataclasses
import json
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from pathlib import Path

import numpy as np
from mivs._machine import cpu_description
from mivs.reach import REACH_STARTS, STOP_FIELDS, run_case
from mivs.sweep import wilson
from mivs.table import records_text
from mivs.tasks import TaskConfig
from mivs.textures import load_image, load_texture

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"

#: name -> where the texture comes from: ("mivs", name), ("skimage", file), ("shared", path)
SOURCES = {
    "coffee": ("mivs", "coffee"), "camera": ("mivs", "camera"), "astronaut": ("mivs", "astronaut"),
    "satellite": ("mivs", "satellite_mediterranean"),
    "brick": ("skimage", "brick.png"), "chelsea": ("skimage", "chelsea.png"), "moon": ("skimage", "moon.png"),
    "text": ("skimage", "text.png"), "gravel": ("skimage", "gravel.png"), "grass": ("skimage", "grass.png"),
    "rocket": ("skimage", "rocket.jpg"), "motorcycle": ("skimage", "motorcycle_left.png"),
    "coins": ("skimage", "coins.png"), "hubble": ("skimage", "hubble_deep_field.jpg"),
    "page": ("skimage", "page.png"), "ihc": ("skimage", "ihc.png"), "cell": ("skimage", "cell.png"),
    "clock": ("skimage", "clock_motion.png"), "retina": ("skimage", "retina.jpg"),
    "aero1": ("shared", "textures/aero1.jpg"), "graf1": ("shared", "textures/graf1.png"),
    "landsat-nir": ("shared", "multimodal/landsat/L7_ETMs_B4_nir.png"),
    "landsat-red": ("shared", "multimodal/landsat/L7_ETMs_B3_red.png"),
}
#: The textures the mi law's choices were measured on, and those kept out of it.
TUNING = ("coffee", "camera", "astronaut", "brick", "aero1", "chelsea", "moon", "text", "gravel", "landsat-nir")
HELD_OUT = ("grass", "graf1", "rocket", "motorcycle", "coins", "hubble", "page", "ihc", "cell", "clock", "retina",
            "satellite", "landsat-red")
MODE_COLOURS = {"converged": "#2e7d32", "diverged": "#c62828", "left the workspace": "#ef6c00",
                "lost the view": "#6a1b9a", "local optimum": "#1565c0", "still moving": "#9e9e9e"}


def load(name: str) -> np.ndarray:
    kind, where = SOURCES[name]
    if kind == "mivs":
        return load_texture(where)
    if kind == "skimage":
        try:
            with resources.as_file(resources.files("skimage") / "data" / where) as p:
                return load_image(p)
        except ModuleNotFoundError:
            raise SystemExit("reach.py: the scikit-image textures need `pip install scikit-image`") from None
    p = SHARED / where
    if not p.is_file():
        raise SystemExit(f"reach.py: {p} is missing (clone the project beside ../shared, or leave out {name})")
    return load_image(p)


def parse_method(spec: str) -> tuple[str, dict]:
    """'mi', 'mi:printed' or 'mi:damping=0:background=black' -> (method, TaskConfig options)."""
    name, *variants = spec.split(":")
    config, law = {}, {}
    fields = {f.name for f in dataclasses.fields(TaskConfig)} | set(STOP_FIELDS)
    for v in variants:
        if v == "printed":
            config["as_printed"] = True
            continue
        key, eq, text = v.partition("=")
        if not eq:
            raise SystemExit(f"reach.py: expected 'printed' or key=value in {spec!r}, got {v!r}")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text  # a bare word: background=black
        (config if key in fields else law)[key] = value
    return name, {**config, **({"law_options": law} if law else {})}


def _case(job):
    spec, texture_name, start_name, max_iter = job
    method, options = parse_method(spec)
    rec = run_case(load(texture_name), REACH_STARTS[start_name], method, max_iter=max_iter, **options)
    return {"method": spec, "texture": texture_name, "start": start_name, **rec}


def summarize(records, methods, textures) -> list[dict]:
    rows = []
    for spec in methods:
        for set_name, names in (("tuning", TUNING), ("held-out", HELD_OUT), ("all", TUNING + HELD_OUT)):
            rs = [r for r in records if r["method"] == spec and r["texture"] in names and r["texture"] in textures]
            if not rs:
                continue
            k, ks = sum(r["converged"] for r in rs), sum(r["strict"] for r in rs)
            lo, hi = wilson(k, len(rs))
            ok = [r for r in rs if r["converged"]]
            rows.append({"method": spec, "set": set_name, "cases": len(rs), "loose_pct": 100 * k / len(rs),
                         "loose_ci_pct": [lo, hi], "strict_pct": 100 * ks / len(rs),
                         "iterations_converged": float(np.median([r["iterations"] for r in ok])) if ok else None,
                         "modes": dict(Counter(r["mode"] for r in rs if not r["converged"]))})
    return rows


def markdown(rows, records, methods, textures) -> str:
    out = ["| method | set | cases | loose % (95 % interval) | strict % | median iterations (converged) | "
           "failures |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        modes = ", ".join(f"{m} {n}" for m, n in sorted(r["modes"].items(), key=lambda kv: -kv[1])) or "-"
        it = f"{r['iterations_converged']:.0f}" if r["iterations_converged"] is not None else "-"
        low, high = r["loose_ci_pct"]
        out.append(f"| {r['method']} | {r['set']} | {r['cases']} | {r['loose_pct']:.1f} ({low:.1f}-{high:.1f}) "
                   f"| {r['strict_pct']:.1f} | {it} | {modes} |")
    out += ["", f"Converged starts per texture (of {len(REACH_STARTS)}):", "",
            "| texture | set | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for t in textures:
        cells = [str(sum(r["converged"] for r in records if r["method"] == m and r["texture"] == t)) for m in methods]
        out.append(f"| {t} | {'tuning' if t in TUNING else 'held-out'} | " + " | ".join(cells) + " |")
    out += ["", f"Converged textures per start (of {len(textures)}):", "",
            "| start | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for s in REACH_STARTS:
        cells = [str(sum(r["converged"] for r in records if r["method"] == m and r["start"] == s)) for m in methods]
        out.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def success_map(records, methods, textures, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    modes = list(MODE_COLOURS)
    cmap = ListedColormap([MODE_COLOURS[m] for m in modes] + ["#000000"])
    starts = list(REACH_STARTS)
    fig, axes = plt.subplots(1, len(methods), figsize=(3.2 * len(methods) + 1.5, 0.28 * len(textures) + 2.2),
                             squeeze=False, constrained_layout=True)
    for ax, spec in zip(axes[0], methods, strict=True):
        grid = np.full((len(textures), len(starts)), len(modes), dtype=float)
        for r in records:
            if r["method"] == spec and r["texture"] in textures:
                grid[textures.index(r["texture"]), starts.index(r["start"])] = (
                    modes.index(r["mode"]) if r["mode"] in modes else len(modes))
        ax.imshow(grid, cmap=cmap, vmin=-0.5, vmax=len(modes) + 0.5, aspect="auto", interpolation="nearest")
        n = sum(r["converged"] for r in records if r["method"] == spec)
        total = sum(r["method"] == spec for r in records)
        ax.set_title(f"{spec}: {n}/{total}", fontsize=9)
        ax.set_xticks(range(len(starts)), starts, rotation=90, fontsize=7)
        ax.set_yticks(range(len(textures)), textures if ax is axes[0][0] else [""] * len(textures), fontsize=7)
        ax.axhline(len([t for t in textures if t in TUNING]) - 0.5, color="white", lw=2)
    fig.legend(handles=[Patch(color=MODE_COLOURS[m], label=m) for m in modes], loc="outside lower center",
               ncol=len(modes), fontsize=8)
    fig.suptitle("Reach: converged (1 cm, 1 deg) or how the task ended; tuning textures above the white line, "
                 "held-out below", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def read_records(path) -> list[dict]:
    """The records of a run's results.jsonl (or .jsonl.gz)."""
    return [json.loads(line) for line in records_text(path).splitlines() if line.strip()]


def _case_key(record: dict) -> tuple:
    return record["method"], record["texture"], record["start"]


def _ending(record: dict) -> tuple:
    """How a case ended: strict and loose outcome, failure mode, stop reason."""
    return record["strict"], record["converged"], record["mode"], record["reason"]


def compare_runs(records: list[dict], earlier: list[dict]) -> list[str]:
    """Case by case, on the cases in both: how many end the same way (_ending) and after
    as many iterations; then each case that does not end the same way."""
    before = {_case_key(r): r for r in earlier}
    both = [(r, before[_case_key(r)]) for r in records if _case_key(r) in before]
    if not both:
        return ["against: no case in both"]
    same = sum(_ending(a) == _ending(b) for a, b in both)
    iterations = sum(a["iterations"] == b["iterations"] for a, b in both)
    lines = [f"against: {len(both)} cases in both; the same ending on {same}, "
             f"the same iteration count on {iterations}"]
    for a, b in both:
        if _ending(a) != _ending(b):
            lines.append(f"  {a['method']} {a['texture']} {a['start']}: {b['mode']} ({b['reason']}) before, "
                         f"{a['mode']} ({a['reason']}) now")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["mi", "mi:printed", "ssd", "ssd:printed"])
    ap.add_argument("--set", choices=("tuning", "held-out", "all"), default="all")
    ap.add_argument("--textures", nargs="+", default=None, help="a subset of the set's textures")
    ap.add_argument("--max-iter", type=int, default=1500)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default="reach-out")
    ap.add_argument("--against", default=None, metavar="FILE", help="an earlier run's results.jsonl[.gz]")
    args = ap.parse_args(argv)
    if args.against and not Path(args.against).is_file():
        raise SystemExit(f"reach.py: --against: no such file: {args.against}")
    earlier = read_records(args.against) if args.against else None  # fail early on a bad file
    for spec in args.methods:
        parse_method(spec)
    textures = list({"tuning": TUNING, "held-out": HELD_OUT, "all": TUNING + HELD_OUT}[args.set])
    if args.textures:
        unknown = set(args.textures) - set(textures)
        if unknown:
            raise SystemExit(f"reach.py: not in the {args.set} set: {', '.join(sorted(unknown))}")
        textures = [t for t in textures if t in args.textures]
    for t in textures:
        load(t)  # fail early on a missing source
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.jsonl"
    done = {_case_key(r): r for r in read_records(path)} if path.exists() else {}
    jobs = [(m, t, s, args.max_iter) for m in args.methods for t in textures for s in REACH_STARTS
            if (m, t, s) not in done]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool, path.open("a") as f:
        for k, rec in enumerate(pool.map(_case, jobs, chunksize=1), 1):
            done[_case_key(rec)] = rec
            f.write(json.dumps(rec) + "\n")
            f.flush()
            if k % 50 == 0 or k == len(jobs):
                print(f"  {k}/{len(jobs)} cases, {time.perf_counter() - t0:.0f} s", flush=True)
    records = [done[(m, t, s)] for m in args.methods for t in textures for s in REACH_STARTS]
    rows = summarize(records, args.methods, textures)
    md = markdown(rows, records, args.methods, textures)
    (out / "reach.md").write_text(md)
    (out / "reach.json").write_text(json.dumps({"machine": cpu_description(),
                                                "max_iter": args.max_iter, "summary": rows}, indent=2) + "\n")
    success_map(records, args.methods, textures, out / "reach_map.png")
    print(md, end="")
    print(f"outputs in {out}/ (results.jsonl, reach.md, reach.json, reach_map.png)")
    if earlier is not None:
        print("\n".join(compare_runs(records, earlier)))


if __name__ == "__main__":
    main()
