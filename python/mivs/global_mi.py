"""``mi-global``: a pure-MI law with a large domain.

MI and nothing else decides every motion. A global search scores thousands of
candidate camera poses by the MI between the reference and the current image warped
by the homography each pose induces on the reference's plane (one C++ call,
``_core.warped_mutual_information``, at 40 x 30 pixels); a pattern search refines the
best ones at finer levels; the camera then moves toward the estimated desired pose
(position-based, the estimate re-registered by MI at every iteration) and hands over
to eq. (21), coarse to fine, once the estimated error is small. The candidates and
their geometry are in ``mivs.global_search``.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from . import _core
from ._validate import as_bins, as_camera, as_count, as_image, as_positive, missing_methods
from .camera import CameraIntrinsics
from .coarse_to_fine import CoarseToFineServo, coarse_to_fine_sigmas
from .geometry import expm_twist, rotation_angle_deg
from .global_search import (  # noqa: F401 - published here first
    OBJECTIVES,
    GlobalSearch,
    _area,
    _ImageLevels,
    _scaled,
    candidate_pose,
    candidate_poses,
    parameters_of,
    plane_homography,
)
from .servo import TaskStopped

__all__ = ["GlobalMIServo", "GlobalSearch", "candidate_poses", "plane_homography"]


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
    fine : the law of stage 3, a ControlLaw whose cost is MI (``velocity``, ``cost``; its
        ``failure`` rule, if it has one, applies once it drives the camera).
    search : GlobalSearch, the candidates and the objective.
    switch_t, switch_r : the estimated error (m, deg) below which stage 3 takes over.
    track_width : reference width (px) of the re-registration in stage 2.
    dt, max_linear, max_angular : the loop's period (s) and speed limits (m/s, rad/s), so that
        the estimate moves as the camera does.
    """

    name = "mi-global"

    def __init__(self, reference, camera: CameraIntrinsics, *, depth: float = 1.0, gain: float = 20.0,
                 approach_gain: float | None = None, bins: int = 8, fine=None, search: GlobalSearch | None = None,
                 switch_t: float = 0.03, switch_r: float = 2.0, track_width: int = 80, dt: float = 0.04,
                 max_linear: float = 0.5, max_angular: float = 1.0) -> None:
        self.reference = as_image(reference, "reference")
        self.camera = as_camera(camera)
        self.depth = as_positive(depth, "depth")
        self.gain = as_positive(gain, "gain")
        self.bins = as_bins(bins)
        self.search = GlobalSearch() if search is None else search
        if not isinstance(self.search, GlobalSearch):
            raise ValueError(f"search: expected a GlobalSearch, got {search!r}")
        track_width = as_count(track_width, "track_width")
        self.switch_t = as_positive(switch_t, "switch_t")
        self.switch_r = as_positive(switch_r, "switch_r")
        self.dt = as_positive(dt, "dt")
        self.approach_gain = 0.8 / self.dt if approach_gain is None else as_positive(approach_gain, "approach_gain")
        self.max_linear = as_positive(max_linear, "max_linear")
        self.max_angular = as_positive(max_angular, "max_angular")
        h, w = self.reference.shape
        if fine is not None and missing_methods(fine):
            raise ValueError(f"fine: expected a law with velocity(image) and cost(image), got {fine!r}")
        self.fine = fine if fine is not None else CoarseToFineServo(
            self.reference, self.camera, depth=self.depth, gain=self.gain, bins=self.bins,
            sigmas=coarse_to_fine_sigmas(w))
        self._levels = {}
        for width in (self.search.coarse_width, track_width, 160):
            width = min(width, w)
            self._levels[width] = (_area(self.reference, width), _scaled(self.camera, w / width))
        self.track_width = min(track_width, w)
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
        for keep, (width, steps, rounds) in zip(self.search.keeps, stages, strict=True):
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
        if np.isfinite(v).all():  # else the servo loop ends the task on the non-finite velocity
            self.estimate = self.estimate @ expm_twist(v * self.dt)  # where the camera will be
        return v

    def _approach(self, cd_T_c: np.ndarray) -> np.ndarray:
        """Position-based step toward the desired pose: the camera centre on a straight line
        (v = -gain R^T t, w = -gain theta u for cd_T_c = [R, t]), scaled down to the speed limits."""
        r, t = cd_T_c[:3, :3], cd_T_c[:3, 3]
        v = np.concatenate([-self.approach_gain * r.T @ t, -self.approach_gain * cv2.Rodrigues(r)[0].ravel()])
        scale = max(np.linalg.norm(v[:3]) / self.max_linear, np.linalg.norm(v[3:]) / self.max_angular, 1.0)
        return v / scale

    def cost(self, image) -> float:
        """The fine law's cost (MI) at this image."""
        return self.fine.cost(image)

    def failure(self, image, v, mi) -> str | None:
        """The fine law's failure rule (MI collapse), once it drives the camera."""
        rule = getattr(self.fine, "failure", None)
        return None if self.switch_iteration is None or rule is None else rule(image, v, mi)

    def events(self) -> dict:
        """The hand-over (iteration and why), the search's time and MI evaluations."""
        out = {}
        if self.switch_iteration is not None:
            out = {"switch_iteration": self.switch_iteration, "switch_reason": self.switch_reason}
        return {**out, "global_search_s": self.registration_s,
                "global_search_evaluations": self.registration_evaluations, "mi_evaluations": self.evaluations}
