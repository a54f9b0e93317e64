"""Per-iteration cost of the MuJoCo servo loop at 320x240: render / kernel / rest.

    python benchmarks/bench_loop.py [--iterations 300]

Runs the nominal MI task on the gantry without stopping at convergence and
prints medians (ms) of each part of an iteration.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import time

import mivs
from mivs._machine import cpu_description
from mivs.servo import StopRule, servo_loop
from mivs.sim import fronto_parallel_pose
from mivs.sim.mujoco_scene import GantryScene
from mivs.tasks import PAPER_TASKS
from mivs.textures import load_texture


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--method", choices=["mi", "ssd"], default="mi")
    args = ap.parse_args(argv)
    scene = GantryScene(load_texture("coffee"), 2.4)
    w_T_cd = fronto_parallel_pose(1.0)
    ref = scene.render(w_T_cd)
    law = (mivs.MIServo if args.method == "mi" else mivs.PhotometricServo)(ref, scene.camera, gain=20.0)
    scene.set_pose(mivs.pose_from_offset(w_T_cd, PAPER_TASKS["nominal"]))
    moves = []

    def move(pose, v, dt):
        t0 = time.perf_counter()
        scene.apply_twist(v, dt)
        out = scene.pose()
        moves.append(1e3 * (time.perf_counter() - t0))
        return out

    t0 = time.perf_counter()
    res = servo_loop(lambda pose: scene.render(), law, scene.pose(), w_T_cd, dt=0.04, move=move,
                     stop=StopRule(max_iter=args.iterations, tol_t=0.0, tol_r=0.0, stop_on_success=False))
    total = 1e3 * (time.perf_counter() - t0) / res.iterations
    render, kernel, gantry = (statistics.median(x) for x in (res.ms_render, res.ms_kernel, moves))
    print(f"machine: {cpu_description()}, {os.cpu_count()} cpus, mivs {mivs.__version__}; "
          f"{args.method}, {res.iterations} iterations at 320x240")
    print("| part | median ms |\n|---|---|")
    print(f"| render (MuJoCo, EGL, software) | {render:.2f} |")
    print(f"| kernel (prefilter + velocity) | {kernel:.2f} |")
    print(f"| gantry (Jacobian, 4 substeps, kinematics) | {gantry:.2f} |")
    print(f"| whole iteration (mean, bookkeeping included) | {total:.2f} |")
    scene.close()


if __name__ == "__main__":
    main()
