"""A slow NumPy transcription of the MI equations, the oracle for the C++ kernel.

Written from the paper's definitions [DM11, eqs. (10)-(13), (16)-(20)], not from
the C++ code: dense per-pixel B-spline matrices, einsum for the sums, and the
second-order image motion obtained by finite differences of the exact plane warp.
"""

from __future__ import annotations

import numpy as np

MAX_INTENSITY = 255.0


def bspline3(t):
    a = np.abs(np.asarray(t, dtype=float))
    return np.where(a < 1, 2 / 3 - a**2 + a**3 / 2, np.where(a < 2, (2 - a) ** 3 / 6, 0.0))


def bspline3_d1(t):
    t = np.asarray(t, dtype=float)
    a = np.abs(t)
    return np.sign(t) * np.where(a < 1, -2 * a + 1.5 * a**2, np.where(a < 2, -0.5 * (2 - a) ** 2, 0.0))


def bspline3_d2(t):
    a = np.abs(np.asarray(t, dtype=float))
    return np.where(a < 1, -2 + 3 * a, np.where(a < 2, 2 - a, 0.0))


def parzen(values, bins):
    """phi(i - Ibar), and its first and second derivatives with respect to Ibar,
    for bin values i = -1 ... bins + 1: three (N, bins + 3) matrices."""
    ibar = np.asarray(values, dtype=float).ravel() * bins / MAX_INTENSITY
    t = np.arange(-1, bins + 2)[None, :] - ibar[:, None]
    return bspline3(t), -bspline3_d1(t), bspline3_d2(t)


def joint_histogram(a, b, bins):
    pa, _, _ = parzen(a, bins)
    pb, _, _ = parzen(b, bins)
    return pa.T @ pb / pa.shape[0]


def mutual_information(a, b, bins=8):
    p = joint_histogram(a, b, bins)
    pi, pj = p.sum(1), p.sum(0)
    nz = p > 0
    return float(np.sum(p[nz] * np.log(p[nz] / np.outer(pi, pj)[nz])))


def mi_derivatives(a, b, J, K=None, bins=8, kind="full"):
    """MI, dMI/dv and d2MI/dv2 for intensities a(v) with dA/dv = J (N, 6) and
    d2A/dv2 = K (N, 6, 6); b is the fixed reference."""
    n = a.size
    scale = bins / MAX_INTENSITY
    phi_a, dphi_a, d2phi_a = parzen(a, bins)
    phi_b, _, _ = parzen(b, bins)
    p = phi_a.T @ phi_b / n
    pi = p.sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(p > 0, np.log(p / pi[:, None]), 0.0)
    value = mutual_information(a, b, bins)
    Js = np.asarray(J, dtype=float) * scale
    # dp_ij/dv = (1/N) sum_k dphi_i(a_k) phi_j(b_k) J_k                eq. (18)
    dp = np.einsum("ki,kj,kd->ijd", dphi_a, phi_b, Js) / n
    grad = np.einsum("ijd,ij->d", dp, g)                               # eq. (16)
    if kind == "none":
        return value, grad, np.zeros((6, 6))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_p = np.where(p > 0, 1.0 / p, 0.0)
    first = np.einsum("ijd,ije,ij->de", dp, dp, inv_p)
    dpi = dp.sum(1)
    if kind == "approx":                                               # eq. (22), read with p_I
        return value, grad, first - np.einsum("ijd,ije,i->de", dp, dp, 1.0 / np.where(pi > 0, pi, np.inf))
    first -= np.einsum("id,ie,i->de", dpi, dpi, 1.0 / np.where(pi > 0, pi, np.inf))
    # second-order: sum_ij G_ij d2p_ij/dv2
    w = np.einsum("ki,kj,ij->k", d2phi_a, phi_b, g)
    s = np.einsum("ki,kj,ij->k", dphi_a, phi_b, g)
    second = np.einsum("k,kd,ke->de", w, Js, Js) / n
    if K is not None:
        second += np.einsum("k,kde->de", s, np.asarray(K, dtype=float) * scale) / n
    return value, grad, first + second


# -- the image model of a camera over a fronto-parallel plane ----------------------


def interaction(x, y, z):
    """Rows of the point interaction matrix [DM11, Sec. IV-A], shapes (N, 6)."""
    o, i = np.zeros_like(x), np.ones_like(x)
    lx = np.stack([-i / z, o, x / z, x * y, -(1 + x * x), y], axis=-1)
    ly = np.stack([o, -i / z, y / z, 1 + y * y, -x * y, -x], axis=-1)
    return lx, ly


def _exp_twist(d):
    w = d[3:]
    th = np.linalg.norm(w)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        return np.eye(3) + k, (np.eye(3) + 0.5 * k) @ d[:3]
    r = np.eye(3) + np.sin(th) / th * k + (1 - np.cos(th)) / th**2 * k @ k
    v = np.eye(3) + (1 - np.cos(th)) / th**2 * k + (th - np.sin(th)) / th**3 * k @ k
    return r, v @ d[:3]


def inverse_warp(d, x, y, z):
    """Pixel of the current image that shows what pixel (x, y) shows after the
    camera moved by expm(d), for a fronto-parallel plane at depth z."""
    r, t = _exp_twist(d)
    q = r @ np.stack([x, y, np.ones_like(x)])
    lam = (z - t[2]) / q[2]
    return (t[0] + lam * q[0]) / z, (t[1] + lam * q[1]) / z


def warp_hessian_fd(x, y, z, h=1e-4):
    """d2g/dv2 of inverse_warp by central differences: two (N, 6, 6) arrays."""
    e = np.eye(6) * h
    out = [np.zeros((x.size, 6, 6)), np.zeros((x.size, 6, 6))]
    for a in range(6):
        for b in range(6):
            pp = inverse_warp(e[a] + e[b], x, y, z)
            pm = inverse_warp(e[a] - e[b], x, y, z)
            mp = inverse_warp(-e[a] + e[b], x, y, z)
            mm = inverse_warp(-e[a] - e[b], x, y, z)
            for c in range(2):
                out[c][:, a, b] = (pp[c] - pm[c] - mp[c] + mm[c]) / (4 * h * h)
    return out


def camera_image_model(image, camera, depth, border=1, mask=None, warp_hessian=None, second_order=True):
    """Per-pixel intensities, J = dI/dv and K = d2I/dv2 of a camera over a plane at
    constant depth, from central differences of `image` (already prefiltered)."""
    img = np.asarray(image, dtype=float)
    h, w = img.shape
    rows, cols = np.mgrid[border : h - border, border : w - border]
    inner = (slice(border, h - border), slice(border, w - border))
    keep = np.ones(rows.shape, bool) if mask is None else np.asarray(mask, bool)[inner]
    r, c = rows[keep], cols[keep]
    du = 0.5 * (img[r, c + 1] - img[r, c - 1])
    dv = 0.5 * (img[r + 1, c] - img[r - 1, c])
    duu = img[r, c + 1] - 2 * img[r, c] + img[r, c - 1]
    dvv = img[r + 1, c] - 2 * img[r, c] + img[r - 1, c]
    duv = 0.25 * (img[r + 1, c + 1] - img[r + 1, c - 1] - img[r - 1, c + 1] + img[r - 1, c - 1])
    ix, iy = du * camera.px, dv * camera.py
    ixx, ixy, iyy = duu * camera.px**2, duv * camera.px * camera.py, dvv * camera.py**2
    x = (c - camera.u0) / camera.px
    y = (r - camera.v0) / camera.py
    lx, ly = interaction(x, y, depth)
    J = -(ix[:, None] * lx + iy[:, None] * ly)
    if not second_order:
        return img[r, c], J, None, (r, c)
    gx, gy = warp_hessian(x, y, depth) if warp_hessian is not None else warp_hessian_fd(x, y, depth)
    L = np.stack([lx, ly], axis=1)  # (N, 2, 6)
    hess = np.stack([np.stack([ixx, ixy], -1), np.stack([ixy, iyy], -1)], axis=1)  # (N, 2, 2)
    K = ix[:, None, None] * gx + iy[:, None, None] * gy + np.einsum("kad,kab,kbe->kde", L, hess, L)
    return img[r, c], J, K, (r, c)
