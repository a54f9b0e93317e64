"""Feature-based baselines of [DM11, Sec. VI-B]: SIFT point IBVS and the hybrid SIFT -> MI law."""

from __future__ import annotations

import cv2
import numpy as np

from ._validate import as_camera, as_flag, as_image, as_positive, same_shape
from .camera import CameraIntrinsics
from .mi import MIServo
from .servo import TaskStopped

__all__ = ["HybridServo", "SiftServo", "simulated_views"]

#: Lowe's ratio test threshold.
RATIO = 0.75
#: RANSAC reprojection threshold of the homography that rejects outliers (px).
RANSAC_PX = 3.0
#: Fewest inlier matches the law works with (6 DOF, 2 equations per point, margin).
MIN_MATCHES = 8
#: Fixed seed of OpenCV's RANSAC: identical runs give identical matches.
RANSAC_SEED = 12345


def _interaction(x: np.ndarray, y: np.ndarray, depth: float) -> np.ndarray:
    """Stacked point interaction matrices (2n, 6) at constant depth [DM11, Sec. IV-A]."""
    iz = 1.0 / depth
    zero, one = np.zeros_like(x), np.ones_like(x)
    lx = np.stack([-iz * one, zero, x * iz, x * y, -(1 + x * x), y], axis=1)
    ly = np.stack([zero, -iz * one, y * iz, 1 + y * y, -x * y, -x], axis=1)
    return np.stack([lx, ly], axis=1).reshape(-1, 6)


#: Tilts of the affine-simulated reference views (ASIFT [Morel & Yu 2009]) of ``mi-hybrid``:
#: views as seen 45, 60 and 69 degrees off the normal, besides the reference itself.
SIMULATED_TILTS = (2**0.5, 2.0, 2 * 2**0.5)
#: SIFT contrast threshold of ``mi-hybrid`` (OpenCV's default 0.04 is the paper's ``sift``):
#: oblique views are low in contrast.
SIMULATED_CONTRAST = 0.02


def simulated_views(image: np.ndarray, sift, tilts=()) -> list[tuple[np.ndarray, np.ndarray]]:
    """SIFT keypoints of ``image`` and of its affine-simulated views, in ``image``'s pixels.

    For each tilt t the image is turned by phi in [0, 180) deg (steps of 72 / t deg),
    blurred along y with sigma 0.8 sqrt(t^2 - 1) (anti-aliasing, as in ASIFT) and
    squeezed by 1 / t along y: what a camera sees from arccos(1 / t) off the normal.
    Returns one (points (n, 2), descriptors (n, 128)) pair per view that has keypoints.
    """
    img = image.astype(np.uint8)
    h, w = img.shape
    views = []
    kp, des = sift.detectAndCompute(img, None)
    if des is not None:
        views.append((np.array([k.pt for k in kp]).reshape(-1, 2), des))
    for t in tilts:
        for phi in np.arange(0.0, 180.0, 72.0 / t):
            c, s = np.cos(np.radians(phi)), np.sin(np.radians(phi))
            rot = np.array([[c, -s], [s, c]])
            corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], float) @ rot.T
            off = -corners.min(axis=0)
            size = tuple(int(v) for v in np.ceil(corners.max(axis=0) + off) + 1)
            to_rot = np.hstack([rot, off[:, None]])
            turned = cv2.warpAffine(img, to_rot, size, flags=cv2.INTER_LINEAR)
            valid = cv2.warpAffine(np.full_like(img, 255), to_rot, size, flags=cv2.INTER_NEAREST)
            turned = cv2.GaussianBlur(turned, (0, 0), sigmaX=0.01, sigmaY=0.8 * np.sqrt(t * t - 1.0))
            squeeze = np.array([[1.0, 0.0, 0.0], [0.0, 1.0 / t, 0.0]])
            small = (size[0], int(np.ceil(size[1] / t)))
            view = cv2.warpAffine(turned, squeeze, small, flags=cv2.INTER_LINEAR)
            valid = cv2.erode(cv2.warpAffine(valid, squeeze, small, flags=cv2.INTER_NEAREST), np.ones((5, 5), np.uint8))
            kp, des = sift.detectAndCompute(view, valid)
            if des is None:
                continue
            pts = np.array([k.pt for k in kp]).reshape(-1, 2) * [1.0, t]  # undo the squeeze
            views.append(((pts - off) @ rot, des))  # undo the turn: rot^-1 = rot^T
    return views


class SiftServo:
    """Classical IBVS on SIFT matches: v = -gain L^+ (s - s*).

    SIFT keypoints (OpenCV) of the current and desired images are matched with
    Lowe's ratio test and a RANSAC homography (the scenes are planar or nearly
    so); s, s* are the matched points in normalised coordinates and L stacks
    their interaction matrices at the constant depth ``depth``, evaluated at the
    current points.

    ``tilts`` adds affine-simulated views of the reference (``simulated_views``,
    ASIFT-style) so that oblique current views still match: each current keypoint
    is matched in every view (ratio test within the view) and keeps its nearest
    match over all views. ``contrast`` is SIFT's contrast threshold.

    Raises (from ``velocity``)
    ------
    TaskStopped
        When fewer than MIN_MATCHES inliers remain (the loop records the reason).
    """

    name = "sift"

    def __init__(self, reference, camera: CameraIntrinsics, *, depth: float = 1.0, gain: float = 1.0,
                 tilts=(), contrast: float = 0.04) -> None:
        ref = as_image(reference, "reference")
        self.camera = as_camera(camera)
        self.depth = as_positive(depth, "depth")
        self.gain = as_positive(gain, "gain")
        self.tilts = tuple(float(t) for t in tilts)
        if any(not np.isfinite(t) or t <= 1.0 for t in self.tilts):
            raise ValueError(f"tilts: expected values > 1, got {tilts}")
        self.reference = ref
        self._sift = cv2.SIFT_create(contrastThreshold=as_positive(contrast, "contrast"))
        self._matcher = cv2.BFMatcher(cv2.NORM_L2)
        self._views = simulated_views(ref, self._sift, self.tilts)
        n_ref = len(self._views[0][0]) if self._views else 0
        if n_ref < MIN_MATCHES:
            raise ValueError(f"reference: too little texture, {n_ref} SIFT keypoints "
                             f"(at least {MIN_MATCHES} needed)")
        self.last_matches = 0
        self.last_error_px = float("nan")

    def matches(self, image) -> tuple[np.ndarray, np.ndarray]:
        """Inlier matches: (current (n, 2), desired (n, 2)) pixel coordinates."""
        img = as_image(image, "image")
        same_shape(img, self.reference.shape)
        kp, des = self._sift.detectAndCompute(img.astype(np.uint8), None)
        if des is None or len(kp) < 2:
            return np.zeros((0, 2)), np.zeros((0, 2))
        best = {}  # current keypoint -> (distance, desired point), nearest over the views
        for points, ref_des in self._views:
            if len(points) < 2:
                continue
            for pair in self._matcher.knnMatch(des, ref_des, k=2):
                if len(pair) == 2 and pair[0].distance < RATIO * pair[1].distance:
                    m = pair[0]
                    if m.queryIdx not in best or m.distance < best[m.queryIdx][0]:
                        best[m.queryIdx] = (m.distance, points[m.trainIdx])
        if len(best) < 4:
            return np.zeros((0, 2)), np.zeros((0, 2))
        query = sorted(best)
        cur = np.array([kp[i].pt for i in query])
        des_pts = np.array([best[i][1] for i in query])
        cv2.setRNGSeed(RANSAC_SEED)
        _, inliers = cv2.findHomography(cur, des_pts, cv2.RANSAC, RANSAC_PX)
        if inliers is None:
            return np.zeros((0, 2)), np.zeros((0, 2))
        keep = inliers.ravel().astype(bool)
        return cur[keep], des_pts[keep]

    def velocity(self, image) -> np.ndarray:
        cur, des = self.matches(image)
        self.last_matches = len(cur)
        if len(cur) < MIN_MATCHES:
            raise TaskStopped(f"too few SIFT matches ({len(cur)} < {MIN_MATCHES})")
        self.last_error_px = float(np.linalg.norm(cur - des, axis=1).mean())
        c = self.camera
        x, y = (cur[:, 0] - c.u0) / c.px, (cur[:, 1] - c.v0) / c.py
        xd, yd = (des[:, 0] - c.u0) / c.px, (des[:, 1] - c.v0) / c.py
        e = np.stack([x - xd, y - yd], axis=1).ravel()
        L = _interaction(x, y, self.depth)
        return -self.gain * np.linalg.lstsq(L, e, rcond=None)[0]

    def cost(self, image) -> float:
        """Mean distance between matched points (px) at the last velocity."""
        return self.last_error_px

    def events(self) -> dict:
        return {}


class HybridServo:
    """SIFT IBVS until the mean feature error is below ``switch_px``, then MI (eq. 21).

    The switch is decided from the images only; ``switch_iteration`` records it and
    ``switch_reason`` why. With ``fallback=True`` (method ``mi-hybrid``, ours) SIFT is only
    an initialiser: when it finds too few matches (at the start, or once the view has moved
    away) the law goes on with MI from where the camera is instead of stopping the task;
    ``tilts`` and ``contrast`` go to SiftServo (``mi-hybrid`` uses SIMULATED_TILTS and
    SIMULATED_CONTRAST). The MI stage is ``mi``, a ControlLaw whose cost is MI for this
    reference (``velocity``, ``cost``, and ``failure`` if it has one), or by
    default ``MIServo(reference, camera, depth=depth, gain=gain, **mi_options)``.
    """

    def __init__(self, reference, camera: CameraIntrinsics, *, depth: float = 1.0, gain: float = 1.0,
                 switch_px: float = 2.0, fallback: bool = False, tilts=(), contrast: float = 0.04,
                 mi=None, **mi_options) -> None:
        self.sift = SiftServo(reference, camera, depth=depth, gain=gain, tilts=tilts, contrast=contrast)
        if mi is not None and mi_options:
            raise ValueError(f"mi: options {sorted(mi_options)} are for the default MI stage, not for a given law")
        self.mi = mi if mi is not None else MIServo(reference, camera, depth=depth, gain=gain, **mi_options)
        self.switch_px = as_positive(switch_px, "switch_px")
        self.fallback = as_flag(fallback, "fallback")
        self.name = "mi-hybrid" if self.fallback else "hybrid"
        self.iteration = 0
        self.switch_iteration = None
        self.switch_reason = None

    def velocity(self, image) -> np.ndarray:
        self.iteration += 1
        if self.switch_iteration is None:
            try:
                v = self.sift.velocity(image)
            except TaskStopped as lost:
                if not self.fallback:
                    raise
                self.switch_iteration, self.switch_reason = self.iteration, str(lost)
                return self.mi.velocity(image)
            if self.sift.last_error_px >= self.switch_px:
                return v
            self.switch_iteration = self.iteration
            self.switch_reason = f"mean SIFT error {self.sift.last_error_px:.2f} px < {self.switch_px:g} px"
        return self.mi.velocity(image)

    def cost(self, image) -> float:
        return self.mi.cost(image)

    def failure(self, image, v, mi) -> str | None:
        """With ``fallback`` (SIFT only initialises), the MI stage's failure rule once it drives
        the camera; without, none (the paper's hybrid)."""
        if not self.fallback or self.switch_iteration is None:
            return None
        rule = getattr(self.mi, "failure", None)
        return rule(image, v, mi) if rule is not None else None

    def events(self) -> dict:
        """When the law switched to MI, and why."""
        if self.switch_iteration is None:
            return {}
        return {"switch_iteration": self.switch_iteration, "switch_reason": self.switch_reason}
