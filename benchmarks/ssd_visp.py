"""SSD servoing on the scenario of ViSP's photometric example, against ViSP's result.

    python benchmarks/ssd_visp.py [--textures coffee camera astronaut] [--max-iter 800]

ViSP 3.5's ``photometricVisualServoingWithoutVpServo.cpp``: a textured plane 0.6 m wide,
the desired pose 1 m above it, px = py = 870, (u0, v0) = (160, 120), 320x240; the start
cdMc = translation (-0.155, -0.286, -0.155) m, theta-u (-15, 5, -20) deg (0.360 m,
25.5 deg); v = -30 (H* + mu diag H*)^-1 L*^T e at dt = 0.04 s, saturated at 1 m/s and
90 deg/s by scaling. ViSP converges in 252 iterations to 0.10 mm. Prints, for the ``ssd``
law (laws.SSD_CHOICES) and for SSD as printed in [CM11] (mu = 0.01 throughout, raw images,
a 1-pixel border), the iterations to 0.3 mm and 0.03 deg and the error after --max-iter.
"""

from __future__ import annotations

import argparse
import math

import mivs
import mivs.sim
from mivs.laws import SSD_CHOICES
from mivs.reach import REACH_STARTS
from mivs.servo import Safety, StopRule, servo_loop
from mivs.textures import load_texture

CAMERA = mivs.CameraIntrinsics(870.0, 870.0, 160.0, 120.0)
SAFETY = Safety(max_linear=1.0, max_angular=math.radians(90.0))


def run(texture, options, max_iter):
    scene = mivs.sim.PlanarScene(texture, 0.6, CAMERA)
    w_T_cd = mivs.sim.fronto_parallel_pose(1.0)
    w_T_c0 = mivs.pose_from_offset(w_T_cd, REACH_STARTS["visp"])
    reach = None
    law = mivs.PhotometricServo(scene.render(w_T_cd), CAMERA, gain=30.0, **options)
    res = servo_loop(scene.render, law, w_T_c0, w_T_cd, dt=0.04, safety=SAFETY,
                     stop=StopRule(max_iter=max_iter, tol_t=3e-4, tol_r=0.03, stop_on_success=False))
    for k, (et, er) in enumerate(zip(res.errors_t, res.errors_r, strict=True)):
        if et < 3e-4 and er < 0.03:
            reach = k
            break
    return res.initial_error, reach, res.final_error


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--textures", nargs="+", default=["coffee", "camera", "astronaut"])
    ap.add_argument("--max-iter", type=int, default=800)
    args = ap.parse_args(argv)
    print("| texture | law | start (m, deg) | iterations to 0.3 mm, 0.03 deg "
          f"| error after {args.max_iter} (mm, deg) |")
    print("|---|---|---|---|---|")
    for name in args.textures:
        for label, options in (("ssd (ViSP's choices)", SSD_CHOICES), ("SSD as printed [CM11]", {})):
            (et0, er0), reach, (et, er) = run(load_texture(name), options, args.max_iter)
            print(f"| {name} | {label} | {et0:.3f}, {er0:.1f} | {reach if reach is not None else 'not reached'} | "
                  f"{1e3 * et:.3f}, {er:.3f} |", flush=True)


if __name__ == "__main__":
    main()
