"""The records of a convergence sweep and what they make: Table I, the convergence hull.

A record is one task's JSON line of ``results.jsonl`` (``mivs.sweep.run_one``). A task
converged under a criterion (STRICT, ours; LOOSE, later work's) when its final pose
error is below it.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import numbers
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["LOOSE", "NEAR_RADIUS", "PAPER_TABLE_I", "STRICT", "convergence_hull", "format_table", "load_results",
           "meets", "rz_tag", "sweep_records", "table_i", "wilson", "write_tables"]

#: [DM11, Table I]: rz0 (deg) -> (convergence %, mean path length m, mean integral m^2).
PAPER_TABLE_I = {0: (26.7, 1.06, 0.11), 10: (27.6, 1.08, 0.12), 20: (25.2, 1.11, 0.12),
                 30: (21.0, 1.16, 0.13), 40: (12.4, 1.27, 0.14), 50: (1.8, 1.65, 0.25)}
#: Convergence criteria on the final pose error (m, deg): ours (strict), and the loose one of later work.
STRICT = (1e-3, 0.1)
LOOSE = (1e-2, 1.0)


def records_text(path) -> str:
    """The text of a records file, gunzipped when its name ends in .gz (as the records kept
    in benchmarks/results/)."""
    p = Path(path)
    return gzip.decompress(p.read_bytes()).decode() if p.suffix == ".gz" else p.read_text()


def load_results(path) -> tuple[dict, list[str]]:
    """Good records by id, and a description of each bad line (kept out); ``path`` may be
    gzip-compressed (records_text)."""
    good, bad = {}, []
    if not Path(path).exists():
        return good, bad
    for n, line in enumerate(records_text(path).splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            good[rec["id"]] = rec
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            bad.append(f"line {n}: {type(exc).__name__}")
    return good, bad


def meets(rec, crit) -> bool:
    """Whether a record converged under ``crit`` (m, deg): it ran, and its final error is below."""
    return rec.get("iterations", 0) > 0 and "final_error_t_m" in rec and \
        rec["final_error_t_m"] < crit[0] and rec["final_error_r_deg"] < crit[1]


def _mean(records, key) -> float:
    return float(np.mean([r[key] for r in records])) if records else float("nan")


def convergence_hull(points):
    """scipy.spatial.ConvexHull of the converged initial camera centres (the blue
    volume of Fig. 9a), or None with fewer than 4 points not in one plane (or
    without scipy, which comes with the ``sim`` extra)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) < 4 or np.linalg.matrix_rank(pts[1:] - pts[0], tol=1e-9) < 3:
        return None
    try:
        from scipy.spatial import ConvexHull
    except ImportError:
        return None
    return ConvexHull(pts)


def rz_tag(rz: float) -> str:
    """rz0 as task ids spell it: "10" for 10 deg, "12.5" for 12.5 (one tag per angle)."""
    rz = float(rz) + 0.0  # -0.0 is 0
    return str(int(rz)) if rz.is_integer() else repr(rz)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a binomial proportion k / n, in %."""
    if not (isinstance(k, numbers.Integral) and isinstance(n, numbers.Integral) and 0 <= k <= n):
        raise ValueError(f"wilson: expected integers 0 <= k <= n, got k = {k}, n = {n}")
    if n == 0:
        return math.nan, math.nan
    p, d = k / n, 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return 100 * (centre - half), 100 * (centre + half)


#: The ball around the desired pose over which table_i also reports the convergence ratio (m).
NEAR_RADIUS = 1.0


def sweep_records(results) -> list:
    """``results`` as a list, or a ValueError naming the first item that is no sweep record."""
    results = list(results)
    for i, r in enumerate(results):
        if not isinstance(r, Mapping) or not isinstance(r.get("rz0"), numbers.Real):
            raise ValueError(f"results: record {i} is not a sweep record (a dict with a numeric 'rz0'): {r!r:.80}")
    return results


def table_i(results) -> list[dict]:
    """Per rz0: convergence ratios (strict with its 95 % interval, loose, 10 % of the
    initial error, strict within NEAR_RADIUS of the goal), mean path length and geodesic
    integral and mean final error over the (strictly) converged runs, convex hull.
    ``results``: sweep records (dicts with ``rz0``; one without a final error did not converge)."""
    results = sweep_records(results)
    rows = []
    for rz in sorted({r["rz0"] for r in results}):
        rs = [r for r in results if r["rz0"] == rz]
        conv = [r for r in rs if meets(r, STRICT)]
        near = [r for r in rs if "grid" in r and float(np.linalg.norm(r["grid"])) <= NEAR_RADIUS + 1e-9]
        lo, hi = wilson(len(conv), len(rs))
        tenth = [r for r in rs if r.get("iterations", 0) > 0 and "final_error_t_m" in r
                 and r["final_error_t_m"] < 0.1 * r["initial_error_t_m"]]
        paper = PAPER_TABLE_I.get(int(rz), (math.nan, math.nan, math.nan))
        hull = convergence_hull([r["grid"] for r in conv if "grid" in r])
        volume = hull.volume if hull is not None else math.nan
        rows.append({
            "rz0_deg": rz, "tasks": len(rs),
            "convergence_pct": 100.0 * len(conv) / len(rs),
            "convergence_ci_low_pct": lo, "convergence_ci_high_pct": hi,
            "convergence_loose_pct": 100.0 * sum(meets(r, LOOSE) for r in rs) / len(rs),
            "near_tasks": len(near),
            "convergence_near_pct": 100.0 * sum(meets(r, STRICT) for r in near) / len(near) if near else math.nan,
            "convergence_tenth_pct": 100.0 * len(tenth) / len(rs),
            "path_length_m": _mean(conv, "path_length_m"),
            "geodesic_integral_m2": _mean(conv, "geodesic_integral_m2"),
            "final_error_t_mm": 1e3 * _mean(conv, "final_error_t_m"),
            "final_error_r_deg": _mean(conv, "final_error_r_deg"),
            "iterations": _mean(conv, "iterations"),
            # the paper: "a sphere ... with a radius of about 1 m"
            "hull_volume_m3": volume, "hull_radius_m": (3.0 * volume / (4.0 * math.pi)) ** (1.0 / 3.0),
            "paper_convergence_pct": paper[0], "paper_path_length_m": paper[1], "paper_geodesic_integral_m2": paper[2],
        })
    return rows


def _undefined(value) -> bool:
    """NaN marks what a row cannot say: no converged run, no paper figure, too few points for a hull."""
    return isinstance(value, float) and not math.isfinite(value)


def _cell(value, spec: str = "") -> str:
    return "–" if _undefined(value) else format(value, spec)


def format_table(rows) -> str:
    """Table I in Markdown; an undefined value (NaN in the rows) as a dash."""
    head = ("| rz0 (deg) | tasks | convergence % (paper) | 95 % interval | loose 1 cm/1 deg % | 10 % of initial % | "
            f"within {NEAR_RADIUS:g} m % | path length m (paper) | integral m^2 (paper) | final error mm, deg | "
            "iterations | hull m^3 (radius m) |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = _cell(r["convergence_ci_low_pct"], ".1f"), _cell(r["convergence_ci_high_pct"], ".1f")
        lines.append(f"| {r['rz0_deg']:.0f} | {r['tasks']} | "
                     f"{_cell(r['convergence_pct'], '.1f')} ({_cell(r['paper_convergence_pct'])}) | {lo}-{hi} | "
                     f"{_cell(r['convergence_loose_pct'], '.1f')} | {_cell(r['convergence_tenth_pct'], '.1f')} | "
                     f"{_cell(r['convergence_near_pct'], '.1f')} ({r['near_tasks']}) | "
                     f"{_cell(r['path_length_m'], '.2f')} ({_cell(r['paper_path_length_m'])}) | "
                     f"{_cell(r['geodesic_integral_m2'], '.3f')} ({_cell(r['paper_geodesic_integral_m2'])}) | "
                     f"{_cell(r['final_error_t_mm'], '.3f')}, {_cell(r['final_error_r_deg'], '.3f')} | "
                     f"{_cell(r['iterations'], '.0f')} | "
                     f"{_cell(r['hull_volume_m3'], '.2f')} ({_cell(r['hull_radius_m'], '.2f')}) |")
    return "\n".join(lines) + "\n"


def write_tables(rows, out_dir) -> None:
    """table_i.json, .md and .csv; an undefined value is null in the JSON (NaN is not JSON) and empty in the CSV."""
    out = Path(out_dir)
    files = [{k: None if _undefined(v) else v for k, v in r.items()} for r in rows]
    (out / "table_i.json").write_text(json.dumps(files, indent=2, allow_nan=False) + "\n")
    (out / "table_i.md").write_text(format_table(rows))
    with (out / "table_i.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["rz0_deg"])
        w.writeheader()
        w.writerows(files)
