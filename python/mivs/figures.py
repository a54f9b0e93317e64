"""The cost-function studies of [DM11]: Fig. 2 (MI_256, MI_64, MI_8, MI_final and SSD
along a translation, in four conditions), Fig. 4 (MI, its gradient and Hessian along
t_x, with the concave and the gradient-ascent domains) and the Appendix (the eq. (22)
Hessian is positive where the full one is negative). Planar renderer, seeded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import _core
from ._validate import as_seed
from .camera import CameraIntrinsics
from .geometry import pose_from_offset
from .information import mutual_information
from .mi import MIServo
from .sim.common import NOISE_SIGMA, SPLIT_SHADOW
from .sim.planar import PlanarScene, fronto_parallel_pose
from .textures import load_texture

__all__ = ["CONDITIONS", "cost_profiles", "derivative_profiles", "write_figures"]

CONDITIONS = ("nominal", "noise", "occlusion", "illumination")


def _scene(texture, camera):
    return PlanarScene(texture, 2.4, camera)


def _perturbed_texture(texture, condition, occluder):
    """The scene after the reference was taken (changes fixed on the plane)."""
    tex = np.asarray(texture, dtype=float).copy()
    h, w = tex.shape
    if condition == "occlusion":  # another object over a part of the view
        ph, pw = h // 5, w // 6
        tex[h // 2 - ph // 2 : h // 2 + ph // 2, w // 2 : w // 2 + pw] = occluder[: ph // 2 * 2, :pw]
    elif condition == "illumination":  # left half lit as before, right half in shadow
        tex[:, w // 2 :] *= SPLIT_SHADOW
    return tex


def cost_profiles(texture=None, t=None, seed=0) -> dict:
    """Fig. 2: {condition: {"t": t, "MI_256", "MI_64", "MI_8", "MI_final", "SSD"}} along t_x (m)."""
    seed = as_seed(seed)
    camera = CameraIntrinsics.from_fovy(60.0, 320, 240)
    texture = load_texture("coffee") if texture is None else texture
    scene = _scene(texture, camera)
    occluder = load_texture("astronaut").astype(float)
    t = np.linspace(-0.1, 0.1, 41) if t is None else np.asarray(t)
    w_T_cd = fronto_parallel_pose(1.0)
    ref = scene.render(w_T_cd)
    out = {}
    for condition in CONDITIONS:
        rng = np.random.default_rng(seed)
        seen = _scene(_perturbed_texture(texture, condition, occluder), camera)
        curves = {k: [] for k in ("MI_256", "MI_64", "MI_8", "MI_final", "SSD")}
        for tx in t:
            img = seen.render(pose_from_offset(w_T_cd, [tx, 0, 0, 0, 0, 0]))
            if condition == "noise":
                img = np.clip(img + rng.normal(0.0, 3 * NOISE_SIGMA, img.shape), 0, 255)
            curves["MI_256"].append(mutual_information_256_float(img, ref))
            curves["MI_64"].append(mutual_information(img, ref, bins=64, prefilter=False))
            curves["MI_8"].append(mutual_information(img, ref, bins=8, prefilter=False))
            curves["MI_final"].append(mutual_information(img, ref, bins=8, prefilter=True))
            curves["SSD"].append(float(np.mean((img - ref) ** 2)))
        out[condition] = {"t": t, **{k: np.array(v) for k, v in curves.items()}}
    return out


def mutual_information_256_float(img, ref) -> float:
    return _core.mutual_information_256(np.ascontiguousarray(img, float), np.ascontiguousarray(ref, float))


def derivative_profiles(texture=None, t=None) -> dict:
    """Fig. 4 and the Appendix along t_x: MI, dMI/dvx, d2MI/dvx2 (full and eq. 22)."""
    camera = CameraIntrinsics.from_fovy(60.0, 320, 240)
    texture = load_texture("coffee") if texture is None else texture
    scene = _scene(texture, camera)
    t = np.linspace(-0.15, 0.15, 61) if t is None else np.asarray(t)
    w_T_cd = fronto_parallel_pose(1.0)
    servo = MIServo(scene.render(w_T_cd), camera)
    mi, grad, full, approx = [], [], [], []
    for tx in t:
        img = scene.render(pose_from_offset(w_T_cd, [tx, 0, 0, 0, 0, 0]))
        mi.append(servo.mutual_information(img))
        grad.append(servo.gradient(img)[0])
        full.append(servo.hessian(img, "full")[0, 0])
        approx.append(servo.hessian(img, "approx")[0, 0])
    mi, grad, full, approx = map(np.array, (mi, grad, full, approx))
    # gradient ascent (v = +g) heads back to t = 0 where g and t have opposite signs
    return {"t": t, "MI": mi, "gradient": grad, "hessian": full, "hessian_eq22": approx,
            "concave": full < 0, "ascent": grad * t < 0}


def _domain(mask, t):
    """[t_min, t_max] of the connected run of mask around t = 0."""
    i0 = int(np.argmin(np.abs(t)))
    lo = hi = i0
    while lo > 0 and mask[lo - 1]:
        lo -= 1
    while hi < len(t) - 1 and mask[hi + 1]:
        hi += 1
    return float(t[lo]), float(t[hi])


def write_figures(out_dir, texture=None) -> dict:
    """Writes fig2_costs.png, fig4_derivatives.png, appendix_hessian.png; returns the
    concave and gradient-ascent domains (m)."""
    from .plots import _pyplot

    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prof = cost_profiles(texture)
    fig, ax = plt.subplots(2, 4, figsize=(15, 6), constrained_layout=True)
    for k, condition in enumerate(CONDITIONS):
        p = prof[condition]
        for name in ("MI_256", "MI_64", "MI_8", "MI_final"):
            ax[1, k].plot(p["t"], p[name], label=name)
        ax[0, k].plot(p["t"], p["SSD"], "k")
        ax[0, k].set(title=f"{condition}: SSD")
        ax[1, k].set(title=f"{condition}: MI", xlabel="t_x (m)")
        ax[1, k].legend(fontsize=7)
    fig.savefig(out / "fig2_costs.png", dpi=90)
    plt.close(fig)

    d = derivative_profiles(texture)
    concave, ascent = _domain(d["concave"], d["t"]), _domain(d["ascent"], d["t"])
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True, constrained_layout=True)
    for a, key, title in zip(ax, ("MI", "gradient", "hessian"), ("MI", "dMI/dvx", "d2MI/dvx2"), strict=True):
        a.axvspan(*ascent, color="skyblue", alpha=0.4, label="gradient ascent converges")
        a.axvspan(*concave, color="purple", alpha=0.3, label="concave (Newton)")
        a.plot(d["t"], d[key], "k")
        a.set(title=title)
    ax[0].legend(fontsize=8)
    ax[2].set(xlabel="t_x (m)")
    fig.savefig(out / "fig4_derivatives.png", dpi=90)
    plt.close(fig)

    fig, a = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    a.plot(d["t"], d["hessian"], label="full Hessian, eqs. (17)-(20)")
    a.plot(d["t"], d["hessian_eq22"], label="eq. (22) approximation")
    a.axhline(0, color="k", lw=0.5)
    a.set(xlabel="t_x (m)", title="d2MI/dvx2 along t_x (Appendix)")
    a.legend()
    fig.savefig(out / "appendix_hessian.png", dpi=90)
    plt.close(fig)
    return {"concave_domain_m": concave, "gradient_ascent_domain_m": ascent}
