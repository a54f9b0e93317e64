"""``mi-global``: a pure-MI law with a large domain.

MI and nothing else decides every motion. A global search scores thousands of
candidate camera poses by the MI between the reference and the current image warped
by the homography each pose induces on the reference's plane (one C++ call,
``_core.warped_mutual_information``, at 40 x 30 pixels); a pattern search refines the
best ones at finer levels; the camera then moves toward the estimated desired pose
(position-based, the estimate re-registered by MI at every iteration) and hands over
to eq. (21), coarse to fine, once the estimated error is small.

Candidate poses are written in the desired camera's frame, with the plane at the
constant depth Z of the laws (z = Z, normal along the optical axis): the point
(X, Y) where the candidate's optical axis meets the plane, its distance D along
that axis, its tilt (a rotation vector (a, b, 0) taking the desired optical axis to
the candidate's) and its roll psi about its own optical axis.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from . import _core
from ._validate import as_bins, as_camera, as_image, as_positive
from .camera import CameraIntrinsics
from .geometry import expm_twist, rotation_angle_deg
from .mi import CoarseToFineServo, coarse_to_fine_sigmas
from .servo import TaskStopped

__all__ = ["GlobalMIServo", "GlobalSearch", "candidate_poses", "plane_homography"]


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
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective: expected one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        as_bins(self.bins)
        for name in ("max_tilt", "tilt_step", "roll_step", "shift_step", "shift_extent", "view_extent"):
            as_positive(getattr(self, name), name)
        if not self.distances or any(not (np.isfinite(d) and d > 0) for d in self.distances):
            raise ValueError(f"distances: expected positive factors of the depth, got {self.distances}")
        k = tuple(self.keeps) if isinstance(self.keeps, (tuple, list)) else ()
        if (len(k) != 4 or any(not isinstance(n, (int, np.integer)) or n < 1 for n in k)
                or any(a < b for a, b in zip(k, k[1:]))):
            raise ValueError(f"keeps: expected 4 non-increasing positive integers, got {self.keeps}")

    def grid(self, depth: float, half_width: float, half_height: float) -> np.ndarray:
        """The candidates (n, 6): the wide grid (every tilt, a few view points) and the
        shift grid (no tilt, view points every ``shift_step`` coarse pixels over
        ``shift_extent`` x the half-footprint), both over every distance and roll."""
        log_d = np.log(np.asarray(self.distances) * depth)
        rolls = np.radians(np.arange(-180.0, 180.0, self.roll_step))
        n = max(int(self.view_points), 1)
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


class GlobalMIServo:
    """``mi-global``: global MI registration, a position-based approach, then eq. (21).

    1. At the first call, ``register`` estimates the current pose in the desired frame,
       cd_T_c, from MI alone: every candidate of ``search.grid`` is scored at the coarse
       level (reference 40 x 30, image 80 x 60, ``search.bins`` bins, MI x overlap);
       the best are refined by a pattern search, fewer and finer at each stage
       (successive halving, ``search.keeps``: 40 x 30, 80 x 60, 160 x 120).
    2. While the estimated error is above ``switch_t`` / ``switch_r``, the camera moves
       toward the estimated desired pose (its centre on a straight line, v = -k R^T t,
       w = -k theta u, k = ``approach_gain``, scaled down to ``max_linear`` /
       ``max_angular``); at every call the estimate is moved with the commanded twist
       and re-registered by a few pattern-search rounds at 80 x 60.
       The last stage also refines the pose "already at the goal", so that a camera that
       starts there stays.
    3. Then ``fine`` (by default ``CoarseToFineServo``, the ``mi`` law) drives the camera
       from the image alone, as ``mi`` does.

    No step uses features or the true pose. ``evaluations`` counts the warped MIs
    computed; ``switch_iteration`` / ``switch_reason`` record the hand-over.

    Parameters
    ----------
    reference, camera : the desired image (H, W) and its intrinsics.
    depth : the constant depth Z of the plane at the desired pose (m).
    gain : lambda of the default fine law (1/s).
    approach_gain : k of stage 2 (1/s); default 0.8 / dt (0.8 of the estimated error a step).
    bins : histogram bins of the default fine law.
    fine : the law of stage 3 (``velocity``, ``mutual_information``,
        ``reference_mutual_information``).
    search : GlobalSearch, the candidates and the objective.
    switch_t, switch_r : the estimated error (m, deg) below which stage 3 takes over.
    track_width : reference width (px) of the re-registration in stage 2.
    dt, max_linear, max_angular : the loop's period (s) and speed limits (m/s, rad/s), so that
        the estimate moves as the camera does.
    """

    def __init__(self, reference, camera: CameraIntrinsics, *, depth: float = 1.0, gain: float = 20.0,
                 approach_gain: float | None = None, bins: int = 8, fine=None, search: GlobalSearch | None = None,
                 switch_t: float = 0.03, switch_r: float = 2.0, track_width: int = 80, dt: float = 0.04,
                 max_linear: float = 0.5, max_angular: float = 1.0) -> None:
        self.reference = as_image(reference, "reference")
        self.camera = as_camera(camera)
        self.depth = as_positive(depth, "depth")
        self.gain = as_positive(gain, "gain")
        self.bins = as_bins(bins)
        self.search = search or GlobalSearch()
        self.switch_t = as_positive(switch_t, "switch_t")
        self.switch_r = as_positive(switch_r, "switch_r")
        self.dt = as_positive(dt, "dt")
        self.approach_gain = 0.8 / self.dt if approach_gain is None else as_positive(approach_gain, "approach_gain")
        self.max_linear = as_positive(max_linear, "max_linear")
        self.max_angular = as_positive(max_angular, "max_angular")
        h, w = self.reference.shape
        self.fine = fine if fine is not None else CoarseToFineServo(
            self.reference, self.camera, depth=self.depth, gain=self.gain, bins=self.bins,
            sigmas=coarse_to_fine_sigmas(w))
        self._levels = {}
        for width in (self.search.coarse_width, int(track_width), 160):
            width = min(width, w)
            self._levels[width] = (_area(self.reference, width), _scaled(self.camera, w / width))
        self.track_width = min(int(track_width), w)
        self.estimate = None  # cd_T_c, the estimated current pose in the desired frame
        self.iteration = 0
        self.switch_iteration = None
        self.switch_reason = None
        self.evaluations = 0
        self.registration_evaluations = 0
        self.registration_s = float("nan")
        self.last_score = float("nan")

    # -- registration -------------------------------------------------------------------------------

    def _scores(self, image: _ImageLevels, params: np.ndarray, width: int) -> np.ndarray:
        """The search's objective (``GlobalSearch.objective``) of each candidate at the level of
        reference width ``width``; -inf below ``min_overlap``."""
        ref, k_ref = self._levels[width]
        img, k_img = image.at(2 * width)
        hs = plane_homography(candidate_poses(params, self.depth), self.depth, k_ref, k_img)
        mi, overlap, h_img, h_ref = _core.warped_mutual_information(img, ref, hs, bins=self.search.bins)
        self.evaluations += len(params)
        with np.errstate(divide="ignore", invalid="ignore"):
            value = OBJECTIVES[self.search.objective](mi, overlap, h_img, h_ref)
        return np.where((overlap >= self.search.min_overlap) & np.isfinite(value), value, -np.inf)

    def _refine(self, image: _ImageLevels, starts: np.ndarray, width: int, steps, rounds: int):
        """Pattern search from each row of ``starts`` (m, 6), all in one kernel call per round:
        +-step on each parameter, the best move taken where it improves, the steps of a
        start halved where none does. Returns (parameters (m, 6), scores (m,))."""
        p = np.array(starts, dtype=float).reshape(-1, 6)
        step = np.tile(np.asarray(steps, dtype=float), (len(p), 1))
        best = self._scores(image, p, width)
        moves = np.concatenate([np.eye(6), -np.eye(6)])
        for _ in range(int(rounds)):
            trial = p[:, None, :] + moves[None] * step[:, None, :]
            s = self._scores(image, trial.reshape(-1, 6), width).reshape(len(p), 12)
            i = np.argmax(s, axis=1)
            top = s[np.arange(len(p)), i]
            better = top > best
            p[better] = trial[better, i[better]]
            best[better] = top[better]
            step[~better] *= 0.5
        return p, best

    def _keep(self, p: np.ndarray, s: np.ndarray, n: int):
        order = np.argsort(-s, kind="stable")[:n]
        order = order[np.isfinite(s[order])]
        return p[order], s[order]

    def register(self, image: np.ndarray) -> np.ndarray | None:
        """The global search: the candidate grid at the coarse level, then successive
        halving: the best candidates refined a few rounds, the best of those further, at
        finer levels. Returns the estimated cd_T_c, or None if no candidate overlaps."""
        image = _ImageLevels(image, self.camera)
        h, w = self.reference.shape
        half_w, half_h = self.depth * (w / 2) / self.camera.px, self.depth * (h / 2) / self.camera.py
        coarse, track = self.search.coarse_width, self.track_width
        p = self.search.grid(self.depth, half_w, half_h)
        s = self._scores(image, p, coarse)
        wide = np.array([0.1 * self.depth, 0.1 * self.depth, 0.15, math.radians(8), math.radians(8),
                         math.radians(8)])
        fine = np.array([0.01 * self.depth, 0.01 * self.depth, 0.01, 0.005, 0.005, 0.005])
        stay = np.array([[0.0, 0.0, math.log(self.depth), 0.0, 0.0, 0.0]])  # the camera already at the goal
        stages = ((coarse, wide, 4), (coarse, wide / 4, 8), (track, wide / 8, 10), (160, fine, 12))
        for keep, (width, steps, rounds) in zip(self.search.keeps, stages):
            p, s = self._keep(p, s, keep)
            if len(p) == 0:
                return None
            if width == 160:  # the last stage weighs the best candidates against not moving at all
                p = np.concatenate([p, stay])
            p, s = self._refine(image, p, min(width, w), steps, rounds)
        p, s = self._keep(p, s, 1)
        self.last_score = float(s[0])
        return candidate_pose(p[0], self.depth)

    # -- the law ------------------------------------------------------------------------------------

    def velocity(self, image) -> np.ndarray:
        img = as_image(image, "image")
        self.iteration += 1
        if self.switch_iteration is not None:
            return self.fine.velocity(img)
        if self.estimate is None:
            t0 = time.perf_counter()
            self.estimate = self.register(img)
            self.registration_s = time.perf_counter() - t0
            self.registration_evaluations = self.evaluations
            if self.estimate is None:
                self.switch_iteration, self.switch_reason = self.iteration, "global search found no overlap"
                return self.fine.velocity(img)
        else:
            try:
                start = parameters_of(self.estimate, self.depth)
            except ValueError:  # the estimated optical axis no longer meets the plane
                raise TaskStopped("mi-global: the estimated view no longer meets the plane") from None
            p, s = self._refine(_ImageLevels(img, self.camera), start, self.track_width,
                               [0.01 * self.depth, 0.01 * self.depth, 0.01, 0.005, 0.005, 0.005], 6)
            self.last_score = float(s[0])
            self.estimate = candidate_pose(p[0], self.depth)
        et = float(np.linalg.norm(self.estimate[:3, 3]))
        er = rotation_angle_deg(self.estimate[:3, :3])
        if et < self.switch_t and er < self.switch_r:
            self.switch_iteration = self.iteration
            self.switch_reason = f"estimated error {et * 1000:.0f} mm, {er:.1f} deg"
            return self.fine.velocity(img)
        v = self._approach(self.estimate)
        self.estimate = self.estimate @ expm_twist(v * self.dt)  # where the camera will be
        return v

    def _approach(self, cd_T_c: np.ndarray) -> np.ndarray:
        """Position-based step toward the desired pose: the camera centre on a straight line
        (v = -gain R^T t, w = -gain theta u for cd_T_c = [R, t]), scaled down to the speed limits."""
        r, t = cd_T_c[:3, :3], cd_T_c[:3, 3]
        v = np.concatenate([-self.approach_gain * r.T @ t, -self.approach_gain * cv2.Rodrigues(r)[0].ravel()])
        scale = max(np.linalg.norm(v[:3]) / self.max_linear, np.linalg.norm(v[3:]) / self.max_angular, 1.0)
        return v / scale

    def mutual_information(self, image) -> float:
        return self.fine.mutual_information(image)

    def cost(self, image) -> float:
        return self.fine.mutual_information(image)

    @property
    def reference_mutual_information(self) -> float:
        return self.fine.reference_mutual_information

    @property
    def at_finest_level(self) -> bool:
        return self.switch_iteration is not None and getattr(self.fine, "at_finest_level", True)
