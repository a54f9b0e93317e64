"""Where does eq. (21) stop? The displacement of MI's maximum from the desired pose.

For each shipped texture and bin count, prints the offset predicted from the
desired image alone (the Newton step -H*^-1 L_MI(I*)), and the final errors of
the paper's law and of the debiased law (``MIServo(debias=True)``) from a start
about 5 cm and 5 degrees away, on the planar renderer.

    python examples/mi_bias.py [--iterations 200]
"""

from __future__ import annotations

import argparse

import mivs
import numpy as np
from mivs.servo import StopRule, servo_loop
from mivs.sim import PlanarScene, fronto_parallel_pose
from mivs.textures import TEXTURES, load_texture

START = [0.04, -0.03, 0.02, 3.0, -2.0, 4.0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--bins", type=int, nargs="+", default=[8, 16, 32])
    args = ap.parse_args(argv)
    camera = mivs.CameraIntrinsics.from_fovy(60.0, 320, 240)
    w_T_cd = fronto_parallel_pose(1.0)
    start = mivs.pose_from_offset(w_T_cd, START)
    stop = StopRule(max_iter=args.iterations, tol_t=1e-5, tol_r=1e-3)
    print("| texture | bins | predicted offset (mm, deg) | eq. (21) final (mm, deg) | debiased final (mm, deg) |")
    print("|---|---|---|---|---|")
    for name in TEXTURES:
        scene = PlanarScene(load_texture(name), 2.4, camera)
        ref = scene.render(w_T_cd)
        for bins in args.bins:
            plain = mivs.MIServo(ref, camera, bins=bins)
            p = plain.velocity(ref)
            cells = [f"{1e3 * np.linalg.norm(p[:3]):.3f}, {np.degrees(np.linalg.norm(p[3:])):.4f}"]
            for law in (plain, mivs.MIServo(ref, camera, bins=bins, debias=True)):
                res = servo_loop(scene.render, law, start, w_T_cd, stop=stop)
                et, er = res.final_error
                cells.append(f"{1e3 * et:.3f}, {er:.4f}" + ("" if et < 0.01 else " (not converged)"))
            print(f"| {name} | {bins} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
