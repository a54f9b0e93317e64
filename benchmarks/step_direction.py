"""Why eq. (21) fails far from the goal: where its step points, and which pixels drive it.

    python benchmarks/step_direction.py [--textures coffee camera astronaut] [--samples 12]

For displacements of 5, 10, 20 and 30 cm (with rotations of 0.6 rad per metre) along
seeded random directions from the desired pose (planar renderer, 320x240, 1 m above a
2.4 m wide texture), prints for each law the median cosine between its step and the
twist that brings the camera back (rotations weighted by the 1 m depth) and the share of
steps pointing within 90 degrees of it: eq. (21) as printed; with H* damped
(H* + mu diag H*); with wider prefilters; and the first, widest level of the mi law.
Then, at the same displacements, the share of |L_MI| that comes from the pixels within
20 px of the image border (the exact split of the gradient sum, its histogram over all
pixels), against their share of the pixels; and the weakest eigenvector of H*.
"""

from __future__ import annotations

import argparse

import cv2
import mivs
import mivs.sim
import numpy as np
from mivs import _core
from mivs.textures import load_texture

MAGNITUDES = (0.05, 0.1, 0.2, 0.3)
BAND = 20  # px


def error_twist(w_T_c, w_T_cd) -> np.ndarray:
    """The twist (rotation as a rotation vector, rad) of c_T_cd: where the camera must go."""
    c_T_cd = np.linalg.inv(w_T_c) @ w_T_cd
    rvec = cv2.Rodrigues(c_T_cd[:3, :3])[0].ravel()
    return np.concatenate([c_T_cd[:3, 3], rvec])


def directions(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        t, r = rng.normal(size=3), rng.normal(size=3)
        out.append((t / np.linalg.norm(t), r / np.linalg.norm(r)))
    return out


def image_jacobian(image, camera, depth) -> np.ndarray:
    """(N, 6) dI/dv at every pixel (central differences), brightness constancy: -grad I L_x."""
    h, w = image.shape
    gy, gx = np.gradient(image)
    v, u = np.mgrid[0:h, 0:w]
    x, y = (u - camera.u0) / camera.px, (v - camera.v0) / camera.py
    ix, iy, iz = gx * camera.px, gy * camera.py, 1.0 / depth
    lx = np.stack([-iz + 0 * x, 0 * x, x * iz, x * y, -(1 + x * x), y], -1)
    ly = np.stack([0 * x, -iz + 0 * x, y * iz, 1 + y * y, -x * y, -x], -1)
    return -(ix[..., None] * lx + iy[..., None] * ly).reshape(-1, 6)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--textures", nargs="+", default=["coffee", "camera", "astronaut"])
    ap.add_argument("--samples", type=int, default=12)
    args = ap.parse_args(argv)
    cam = mivs.CameraIntrinsics.from_fovy(60.0, 320, 240)
    w_T_cd = mivs.sim.fronto_parallel_pose(1.0)
    dirs = directions(args.samples)
    laws = {"eq. (21) as printed": {}, "H* + 0.1 diag H*": {"damping": 0.1}, "H* + 3 diag H*": {"damping": 3.0},
            "prefilter sigma 4 px": {"prefilter_sigma": 4.0}, "mi, first level (16 px, mu 0.1, 16 bins)": None}
    cosines = {name: {m: [] for m in MAGNITUDES} for name in laws}
    band_share = {m: [] for m in MAGNITUDES}
    print("weakest eigenvector of H* (tx, ty, tz, rx, ry, rz; eigenvalue):")
    for tex in args.textures:
        scene = mivs.sim.PlanarScene(load_texture(tex), 2.4, cam)
        ref = scene.render(w_T_cd)
        servos = {}
        for name, kw in laws.items():
            servos[name] = mivs.CoarseToFineServo(ref, cam).levels[0] if kw is None else \
                mivs.MIServo(ref, cam, gain=1.0, **kw)
        eig, vec = np.linalg.eigh(servos["eq. (21) as printed"].hessian_at_desired)
        print(f"  {tex}: {np.array2string(vec[:, -1], precision=2)}; {eig[-1]:.3g} (strongest {eig[0]:.3g})")
        plain = servos["eq. (21) as printed"]
        b = plain.border
        inner = (slice(b, ref.shape[0] - b), slice(b, ref.shape[1] - b))  # the servo's pixels
        band = np.ones(ref[inner].shape, bool)
        band[BAND:-BAND, BAND:-BAND] = False
        for m in MAGNITUDES:
            for t, r in dirs:
                pose = mivs.pose_from_offset(w_T_cd, (*(m * t), *np.degrees(0.6 * m * r)))
                img = scene.render(pose)
                e = error_twist(pose, w_T_cd)
                for name, law in servos.items():
                    v = law.velocity(img)
                    cosines[name][m].append(float(v @ e / (np.linalg.norm(v) * np.linalg.norm(e))))
                # the gradient's sum over the servo's pixels, split between the border band and the rest
                cur = plain._filter(img)
                jac = image_jacobian(cur, cam, 1.0).reshape(*cur.shape, 6)[inner].reshape(-1, 6)
                cur_in, ref_in = cur[inner].ravel(), plain.reference[inner].ravel()
                g_band = _core.mi_derivatives(cur_in, ref_in, np.where(band.reshape(-1, 1), jac, 0.0),
                                              kind="none").gradient
                g_all = _core.mi_derivatives(cur_in, ref_in, jac, kind="none").gradient
                band_share[m].append(float(np.linalg.norm(g_band) / max(np.linalg.norm(g_all), 1e-300)))
    print(f"\nstep against the way back ({len(args.textures)} textures x {args.samples} directions): "
          "median cosine / share within 90 deg")
    print("| law | " + " | ".join(f"{100 * m:.0f} cm" for m in MAGNITUDES) + " |")
    print("|---|" + "---|" * len(MAGNITUDES))
    for name in laws:
        cells = [f"{np.median(c):.2f} / {100 * np.mean(np.array(c) > 0):.0f} %" for c in cosines[name].values()]
        print(f"| {name} | " + " | ".join(cells) + " |")
    share_px = band.mean()
    print(f"\n|L_MI| from the {BAND} px border band ({100 * share_px:.0f} % of the pixels), median over the samples: "
          + ", ".join(f"{100 * m:.0f} cm {100 * np.median(band_share[m]):.0f} %" for m in MAGNITUDES))


if __name__ == "__main__":
    main()
