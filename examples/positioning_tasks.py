"""The positioning tasks of Section V-A (Figs. 5-7) in MuJoCo, with MI and with SSD.

    python examples/positioning_tasks.py [--methods mi ssd] [--max-iter 1500] [--out DIR]

Prints a Markdown table (initial and final errors, iterations, time per
iteration) and, with --out, writes each task's outputs as ``mivs servo`` does.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mivs.report import write_summary
from mivs.tasks import PAPER_TASKS, TaskConfig, run_task, task_stop

#: task -> (scene, perturbation, the paper's initial and final errors)
TASKS = {
    "nominal": ("plane", "none", "0.18 m, 12.2 deg -> 0.3 mm, 0.06 deg"),
    "lights": ("plane", "lights", "0.17 m, 16.3 deg -> 0.9 mm, 0.08 deg"),
    "spotlight": ("plane", "spotlight", "0.37 m, 24.5 deg -> 0.9 mm, 0.08 deg"),
    "occlusion": ("plane", "occlusion", "0.35 m, 25.2 deg -> 1 mm, 0.1 deg"),
    "drape": ("drape", "none", "0.27 m, 25.1 deg -> nominal accuracy"),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["mi", "ssd"])
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--texture", default="coffee")
    ap.add_argument("--max-iter", type=int, default=1500)
    ap.add_argument("--debias", action=argparse.BooleanOptionalAction, default=None,
                    help="regulate L_MI - L_MI(I*) (default: the law's: on for mi, off with --as-printed)")
    ap.add_argument("--as-printed", action="store_true", help="the laws as printed (see docs/math.md)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    print("| task | paper | method | converged | start (m, deg, visible) | final (mm, deg) | iterations "
          "| ms/iter render + kernel |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for name in args.tasks:
        scene, perturb, paper = TASKS[name]
        for method in args.methods:
            cfg = TaskConfig(method=method, texture=args.texture, start=PAPER_TASKS[name], scene=scene,
                             perturb=perturb, stop=task_stop(max_iter=args.max_iter), debias=args.debias,
                             as_printed=args.as_printed)
            out = run_task(cfg)
            s = out.summary.to_dict()
            rows.append({"task": name, **s})
            if args.out:
                d = Path(args.out) / f"{name}_{method}"
                d.mkdir(parents=True, exist_ok=True)
                write_summary(out, d)
            print(f"| {name} | {paper} | {method} | {'yes' if s['converged'] else 'no: ' + s['reason']} | "
                  f"{s['initial_error_t_m']:.3f}, {s['initial_error_r_deg']:.1f}, "
                  f"{s['initial_visible_fraction']:.0%} | "
                  f"{s['final_error_t_m'] * 1e3:.3f}, {s['final_error_r_deg']:.3f} | {s['iterations']} | "
                  f"{s['ms_per_iteration_render']:.1f} + {s['ms_per_iteration_kernel']:.1f} |", flush=True)
    if args.out:
        (Path(args.out) / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
