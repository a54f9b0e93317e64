"""The candidate poses of ``mi-global``'s search, the homographies they induce, and the grid.

Candidate poses are written in the desired camera's frame, with the plane at the
constant depth Z of the laws (z = Z, normal along the optical axis): the point
(X, Y) where the candidate's optical axis meets the plane, its distance D along
that axis, its tilt (a rotation vector (a, b, 0) taking the desired optical axis to
the candidate's) and its roll psi about its own optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise

import cv2
import numpy as np

from ._validate import as_bins, as_choice, as_count, as_positive, as_real
from .camera import CameraIntrinsics
from .geometry import expm_twist

__all__ = ["OBJECTIVES", "GlobalSearch", "candidate_pose", "candidate_poses", "parameters_of", "plane_homography"]


def _rodrigues(w) -> np.ndarray:
    return expm_twist(np.concatenate([np.zeros(3), np.asarray(w, dtype=float)]))[:3, :3]


def candidate_pose(params, depth: float) -> np.ndarray:
    """cd_T_c of the parameters (X, Y, log D, a, b, psi) (m, -, rad), plane at z = depth."""
    x, y, log_d, a, b, psi = (float(p) for p in params)
    r = _rodrigues([a, b, 0.0]) @ _rodrigues([0.0, 0.0, psi])
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = np.array([x, y, depth]) - math.exp(log_d) * r[:, 2]
    return t


def candidate_poses(params: np.ndarray, depth: float) -> np.ndarray:
    """(n, 4, 4) cd_T_c of (n, 6) parameters (vectorised candidate_pose)."""
    p = np.asarray(params, dtype=float).reshape(-1, 6)
    a, b, psi = p[:, 3], p[:, 4], p[:, 5]
    th = np.hypot(a, b)
    safe = np.where(th > 1e-12, th, 1.0)
    kx, ky = np.where(th > 1e-12, a / safe, 1.0), np.where(th > 1e-12, b / safe, 0.0)
    c, s = np.cos(th), np.sin(th)
    # Rodrigues of the axis (kx, ky, 0)
    r0 = np.empty((len(p), 3, 3))
    r0[:, 0, 0] = c + kx * kx * (1 - c)
    r0[:, 0, 1] = kx * ky * (1 - c)
    r0[:, 0, 2] = ky * s
    r0[:, 1, 0] = kx * ky * (1 - c)
    r0[:, 1, 1] = c + ky * ky * (1 - c)
    r0[:, 1, 2] = -kx * s
    r0[:, 2, 0] = -ky * s
    r0[:, 2, 1] = kx * s
    r0[:, 2, 2] = c
    cp, sp = np.cos(psi), np.sin(psi)
    rz = np.zeros((len(p), 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = cp, -sp, sp, cp, 1.0
    r = r0 @ rz
    out = np.zeros((len(p), 4, 4))
    out[:, :3, :3] = r
    centre = np.stack([p[:, 0], p[:, 1], np.full(len(p), depth)], axis=1)
    out[:, :3, 3] = centre - np.exp(p[:, 2])[:, None] * r[:, :, 2]
    out[:, 3, 3] = 1.0
    return out


def parameters_of(cd_T_c: np.ndarray, depth: float) -> np.ndarray:
    """The parameters (X, Y, log D, a, b, psi) of a pose whose optical axis meets the plane."""
    r, c = cd_T_c[:3, :3], cd_T_c[:3, 3]
    d = r[:, 2]
    if d[2] <= 1e-9 or c[2] >= depth:
        raise ValueError("pose: its optical axis does not meet the plane in front of it")
    dist = (depth - c[2]) / d[2]
    hit = c + dist * d
    axis = np.cross([0.0, 0.0, 1.0], d)
    s = float(np.linalg.norm(axis))
    th = math.atan2(s, d[2])
    w = axis / s * th if s > 1e-12 else np.zeros(3)
    r0 = _rodrigues(w)
    rz = r0.T @ r
    psi = math.atan2(rz[1, 0], rz[0, 0])
    return np.array([hit[0], hit[1], math.log(dist), w[0], w[1], psi])


def _scaled(camera: CameraIntrinsics, factor: float) -> np.ndarray:
    """K of the camera's image downsampled by ``factor`` (pixel centres kept)."""
    return np.array([[camera.px / factor, 0.0, (camera.u0 + 0.5) / factor - 0.5],
                     [0.0, camera.py / factor, (camera.v0 + 0.5) / factor - 0.5], [0.0, 0.0, 1.0]])


def plane_homography(cd_T_c: np.ndarray, depth: float, k_ref: np.ndarray, k_img: np.ndarray) -> np.ndarray:
    """(n, 3, 3) homographies reference pixel -> current pixel of poses cd_T_c (n, 4, 4)
    of a camera over the plane z = depth of the desired frame."""
    t = np.asarray(cd_T_c, dtype=float).reshape(-1, 4, 4)
    rt = np.transpose(t[:, :3, :3], (0, 2, 1))
    c = t[:, :3, 3]
    # X_c = R^T (X_d - C) with X_d = depth (x, y, 1): M = depth R^T - R^T C e3^T
    m = depth * rt
    m[:, :, 2] -= np.einsum("nij,nj->ni", rt, c)
    return k_img @ m @ np.linalg.inv(k_ref)


#: The search's objectives, of (MI, overlap, H(Iw), H(I*)) per candidate (docs/math.md: the
#: default by measurement).
OBJECTIVES = {
    "mi*sqrt(overlap)": lambda mi, ov, hi, hr: mi * np.sqrt(ov),
    "mi": lambda mi, ov, hi, hr: mi,
    "mi*overlap": lambda mi, ov, hi, hr: mi * ov,
    "nmi": lambda mi, ov, hi, hr: (hi + hr) / (hi + hr - mi),
    "ecc": lambda mi, ov, hi, hr: 2 * mi / (hi + hr),
    "ecc*sqrt(overlap)": lambda mi, ov, hi, hr: 2 * mi / (hi + hr) * np.sqrt(ov),
}


@dataclass(frozen=True)
class GlobalSearch:
    """The candidate grid and the pattern search of GlobalMIServo.

    Distances D are ``distances`` x the plane depth; tilts a disc of radius
    ``max_tilt`` sampled every ``tilt_step``; rolls every ``roll_step`` over the full
    turn; view points (X, Y) on a ``view_points`` x ``view_points`` grid over
    ``view_extent`` x the desired view's half-footprint. Angles in degrees. Candidates
    are scored by ``objective`` (MI x overlap: the score of unrelated views does not
    grow as they see less of the reference, docs/math.md); ``keeps`` are the candidates
    each of the four refinement stages starts from.
    """

    distances: tuple = (0.6, 0.85, 1.2, 1.7, 2.4, 3.4)
    max_tilt: float = 80.0
    tilt_step: float = 20.0
    roll_step: float = 15.0
    view_points: int = 3
    view_extent: float = 0.5
    coarse_width: int = 40  # reference width of the grid stage (px); the image at twice that
    min_overlap: float = 0.3  # candidates seeing less of the reference are not scored
    shift_step: float = 1.5  # coarse pixels between the view points of the shift grid
    shift_extent: float = 0.75
    objective: str = "mi*overlap"  # a key of OBJECTIVES
    bins: int = 16  # histogram bins of the search (the law of the last stage has its own)
    keeps: tuple = (1024, 128, 16, 2)  # candidates kept by each of the four refinement stages

    def __post_init__(self) -> None:
        as_choice(self.objective, "objective", tuple(OBJECTIVES))
        as_bins(self.bins)
        for name in ("max_tilt", "tilt_step", "roll_step", "shift_step", "shift_extent", "view_extent"):
            as_positive(getattr(self, name), name)
        for name in ("view_points", "coarse_width"):
            as_count(getattr(self, name), name)
        if not 0.0 <= as_real(self.min_overlap, "min_overlap", "a fraction in [0, 1]") <= 1.0:  # also refuses NaN
            raise ValueError(f"min_overlap: expected a fraction in [0, 1], got {self.min_overlap}")
        try:
            distances = np.asarray(self.distances, dtype=float)
        except (TypeError, ValueError):
            distances = np.zeros(0)
        if distances.ndim != 1 or not distances.size or not (np.isfinite(distances) & (distances > 0)).all():
            raise ValueError(f"distances: expected positive factors of the depth, got {self.distances}")
        k = tuple(self.keeps) if isinstance(self.keeps, (tuple, list)) else ()
        if (len(k) != 4 or any(not isinstance(n, (int, np.integer)) or n < 1 for n in k)
                or any(a < b for a, b in pairwise(k))):
            raise ValueError(f"keeps: expected 4 non-increasing positive integers, got {self.keeps}")

    def grid(self, depth: float, half_width: float, half_height: float) -> np.ndarray:
        """The candidates (n, 6): the wide grid (every tilt, a few view points) and the
        shift grid (no tilt, view points every ``shift_step`` coarse pixels over
        ``shift_extent`` x the half-footprint), both over every distance and roll."""
        log_d = np.log(np.asarray(self.distances) * depth)
        rolls = np.radians(np.arange(-180.0, 180.0, self.roll_step))
        n = int(self.view_points)
        span = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
        step = math.radians(self.tilt_step)
        k = int(math.floor(self.max_tilt / self.tilt_step + 1e-9))
        tilts = np.array([(i * step, j * step) for i in range(-k, k + 1) for j in range(-k, k + 1)
                          if math.hypot(i, j) * self.tilt_step <= self.max_tilt + 1e-9])
        wide = _product(span * self.view_extent * half_width, span * self.view_extent * half_height, log_d,
                        tilts, rolls)
        pixel = half_width / (self.coarse_width / 2)  # metres per coarse pixel on the plane
        nx = int(self.shift_extent * half_width / (self.shift_step * pixel))
        ny = int(self.shift_extent * half_height / (self.shift_step * pixel))
        xs = np.arange(-nx, nx + 1) * self.shift_step * pixel
        ys = np.arange(-ny, ny + 1) * self.shift_step * pixel
        shift = _product(xs, ys, log_d, np.zeros((1, 2)), rolls)
        return np.concatenate([wide, shift])


def _product(xs, ys, log_d, tilts, rolls) -> np.ndarray:
    """Every combination of view point, distance, tilt (rows of (m, 2)) and roll, as (n, 6)."""
    g = np.meshgrid(xs, ys, log_d, np.arange(len(tilts)), rolls, indexing="ij")
    flat = [a.ravel() for a in g]
    tilt = np.asarray(tilts, dtype=float)[flat[3].astype(int)]
    return np.stack([flat[0], flat[1], flat[2], tilt[:, 0], tilt[:, 1], flat[4]], axis=1)


def _area(image: np.ndarray, width: int) -> np.ndarray:
    h, w = image.shape
    size = (int(width), max(int(round(width * h / w)), 1))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA).astype(np.float64)


class _ImageLevels:
    """One current image at the widths the search reads it (area-downsampled, or itself
    where it is not wider), each with its K, made once per image and width."""

    def __init__(self, image: np.ndarray, camera: CameraIntrinsics) -> None:
        self.image, self.camera, self._at = image, camera, {}

    def at(self, width: int) -> tuple[np.ndarray, np.ndarray]:
        if width not in self._at:
            full = self.image.shape[1]
            img = _area(self.image, width) if width < full else self.image.astype(np.float64)
            self._at[width] = (img, _scaled(self.camera, full / img.shape[1]))
        return self._at[width]
