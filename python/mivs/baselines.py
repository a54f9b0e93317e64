"""Feature-based baselines of [DM11, Sec. VI-B]: SIFT point IBVS and the hybrid SIFT -> MI law."""

from __future__ import annotations

import cv2
import numpy as np

from ._validate import as_camera, as_image, as_positive, same_shape
from .camera import CameraIntrinsics
from .mi import MIServo
from .servo import TaskStopped

__all__ = ["HybridServo", "SiftServo"]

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


class SiftServo:
    """Classical IBVS on SIFT matches: v = -gain L^+ (s - s*).

    SIFT keypoints (OpenCV) of the current and desired images are matched with
    Lowe's ratio test and a RANSAC homography (the scenes are planar or nearly
    so); s, s* are the matched points in normalised coordinates and L stacks
    their interaction matrices at the constant depth ``depth``, evaluated at the
    current points.

    Raises (from ``velocity``)
    ------
    TaskStopped
        When fewer than MIN_MATCHES inliers remain (the loop records the reason).
    """

    def __init__(self, reference, camera: CameraIntrinsics, depth: float = 1.0, gain: float = 1.0) -> None:
        ref = as_image(reference, "reference")
        self.camera = as_camera(camera)
        self.depth = as_positive(depth, "depth")
        self.gain = as_positive(gain, "gain")
        self.reference = ref
        self._sift = cv2.SIFT_create()
        self._matcher = cv2.BFMatcher(cv2.NORM_L2)
        self._kp_ref, self._des_ref = self._sift.detectAndCompute(ref.astype(np.uint8), None)
        if self._des_ref is None or len(self._kp_ref) < MIN_MATCHES:
            raise ValueError(f"reference: too little texture, {len(self._kp_ref)} SIFT keypoints "
                             f"(at least {MIN_MATCHES} needed)")
        self.last_matches = 0
        self.last_error_px = float("nan")

    def matches(self, image) -> tuple[np.ndarray, np.ndarray]:
        """Inlier matches: (current (n, 2), desired (n, 2)) pixel coordinates."""
        img = as_image(image, "image")
        same_shape(img, self.reference)
        kp, des = self._sift.detectAndCompute(img.astype(np.uint8), None)
        if des is None or len(kp) < 2:
            return np.zeros((0, 2)), np.zeros((0, 2))
        pairs = self._matcher.knnMatch(des, self._des_ref, k=2)
        good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < RATIO * p[1].distance]
        if len(good) < 4:
            return np.zeros((0, 2)), np.zeros((0, 2))
        cur = np.array([kp[m.queryIdx].pt for m in good])
        des_pts = np.array([self._kp_ref[m.trainIdx].pt for m in good])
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


class HybridServo:
    """SIFT IBVS until the mean feature error is below ``switch_px``, then MI (eq. 21).

    The switch is decided from the images only; ``switch_iteration`` records it.
    """

    def __init__(self, reference, camera: CameraIntrinsics, depth: float = 1.0, gain: float = 1.0,
                 switch_px: float = 2.0, **mi_options) -> None:
        self.sift = SiftServo(reference, camera, depth=depth, gain=gain)
        self.mi = MIServo(reference, camera, depth=depth, gain=gain, **mi_options)
        self.switch_px = as_positive(switch_px, "switch_px")
        self.iteration = 0
        self.switch_iteration = None

    def velocity(self, image) -> np.ndarray:
        self.iteration += 1
        if self.switch_iteration is None:
            v = self.sift.velocity(image)
            if self.sift.last_error_px >= self.switch_px:
                return v
            self.switch_iteration = self.iteration
        return self.mi.velocity(image)

    def cost(self, image) -> float:
        return self.mi.mutual_information(image)
