"""A camera over a textured plane, rendered by homography with OpenCV.

World frame: the plane is z = 0, the texture centred on the origin with its
columns along +x and its top edge towards +y (seen unmirrored from above).
"""

from __future__ import annotations

import cv2
import numpy as np

from .._numbers import is_whole
from .._validate import as_camera, as_image, as_image_size, as_pose, as_positive, as_real
from ..camera import CameraIntrinsics

__all__ = ["PlanarScene", "background_level", "fronto_parallel_pose"]

#: Camera-to-world rotation of a camera looking straight down at the plane
#: (x_c = +x_w, y_c = -y_w, z_c = -z_w): the texture appears unmirrored.
R_DOWN = np.diag([1.0, -1.0, -1.0])
#: Rays closer than this to parallel to the plane (rad) see the background (PlanarScene._toward_plane).
PARALLEL = 1e-6
#: The image size of a PlanarScene given none: (width, height) px.
DEFAULT_SIZE = (320, 240)
#: The interpolations of cv2.remap a PlanarScene takes.
INTERPOLATIONS = {cv2.INTER_NEAREST: "INTER_NEAREST", cv2.INTER_LINEAR: "INTER_LINEAR", cv2.INTER_CUBIC: "INTER_CUBIC",
                  cv2.INTER_LANCZOS4: "INTER_LANCZOS4"}


def fronto_parallel_pose(height: float, x: float = 0.0, y: float = 0.0) -> np.ndarray:
    """w_T_c of a camera looking straight down at the plane from ``height`` m."""
    t = np.eye(4)
    t[:3, :3] = R_DOWN
    t[:3, 3] = (x, y, as_positive(height, "height"))
    return t


def _image_size(size, camera: CameraIntrinsics) -> tuple[int, int]:
    """``size`` checked, or DEFAULT_SIZE for a camera centred on it; a ValueError for another
    camera without a size (a from_fovy camera of 640 x 480 would see a corner of a 320 x 240 image)."""
    if size is not None:
        return as_image_size(size)
    w, h = DEFAULT_SIZE
    if abs(camera.u0 - (w - 1) / 2) > 0.5 or abs(camera.v0 - (h - 1) / 2) > 0.5:
        raise ValueError(f"size: the camera's principal point ({camera.u0:g}, {camera.v0:g}) is not the centre of "
                         f"the default {w} x {h} image; give the image size, size=(width, height)")
    return DEFAULT_SIZE


class PlanarScene:
    """Renders what a pinhole camera sees of a textured plane.

    Parameters
    ----------
    texture : array_like, shape (Ht, Wt)
        Grey-level texture in [0, 255].
    width_m : float
        Metric width of the texture on the plane (its height follows, square texels).
    camera : CameraIntrinsics
    size : (width, height)
        Image size in pixels; by default 320 x 240, for a camera whose principal point is
        within half a pixel of that image's centre (any other camera names its image size).
    interpolation : int
        OpenCV interpolation flag (bilinear by default).
    background : "mean", "black" or float
        The grey level the camera sees beyond the texture and above the horizon:
        the texture's mean by default (a poster on a wall of its average tone, so
        that oblique and distant views see a scene, not a black frame), 0, or a
        given value in [0, 255].
    """

    def __init__(
        self,
        texture,
        width_m: float,
        camera: CameraIntrinsics,
        size: tuple[int, int] | None = None,
        interpolation: int = cv2.INTER_LINEAR,
        background="mean",
    ) -> None:
        self.texture = as_image(texture, "texture")
        self.background = background_level(background, self.texture)
        self.width_m = as_positive(width_m, "width_m")
        self.camera = as_camera(camera)
        self.size = _image_size(size, self.camera)
        if not (is_whole(interpolation) and int(interpolation) in INTERPOLATIONS):
            raise ValueError(f"interpolation: expected one of cv2.{', cv2.'.join(INTERPOLATIONS.values())}, "
                             f"got {interpolation!r}")
        self.interpolation = int(interpolation)
        ht, wt = self.texture.shape
        self.height_m = self.width_m * ht / wt
        # plane (x, y, 1) -> texture pixel (column, row)
        self._a = np.array(
            [
                [wt / self.width_m, 0.0, wt / 2.0 - 0.5],
                [0.0, -ht / self.height_m, ht / 2.0 - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )
        self._ones = np.ones_like(self.texture)
        # OpenCV remaps float32 about 3x faster than float64; textures are 8-bit
        # images, exact in float32 (a float texture is rounded to ~1e-5 grey level).
        self._texture32 = self.texture.astype(np.float32)
        self._cache_key = None  # (camera, size) of _k_inv, _pixels and _points, made at the first render

    def homography(self, w_T_c: np.ndarray) -> np.ndarray:
        """3x3 map from image pixels to texture pixels for the camera pose w_T_c."""
        return self._homography(as_pose(w_T_c, "w_T_c"))

    def _homography(self, w_T_c: np.ndarray) -> np.ndarray:
        r, c = w_T_c[:3, :3], w_T_c[:3, 3]
        m = r @ self._cached()[0]  # pixel -> world ray direction
        # ray c + lam d meets z = 0 at (c_xy d_z - c_z d_xy) / d_z
        b = np.array([[-c[2], 0.0, c[0]], [0.0, -c[2], c[1]], [0.0, 0.0, 1.0]])
        return self._a @ b @ m

    def depth(self, w_T_c: np.ndarray) -> np.ndarray:
        """Depth (m, along the optical axis) of the plane at each pixel; inf where the ray misses it."""
        w_T_c = as_pose(w_T_c, "w_T_c")
        k_inv, (u, v), _ = self._cached()
        rays = k_inv @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])  # z = 1
        dz = (w_T_c[:3, :3] @ rays)[2]
        with np.errstate(divide="ignore"):
            lam = -w_T_c[2, 3] / dz
        return np.where(lam > 0, lam, np.inf).reshape(u.shape)

    def render(self, w_T_c: np.ndarray, with_mask: bool = False):
        """Grey image (H, W) float64 in [0, 255]; with ``with_mask`` also the bool
        mask of pixels that see the texture (others are 0)."""
        # The texture pixel that each image pixel sees, then the texture there. Not
        # cv2.warpPerspective: it shares the image out among OpenCV's threads (one per core
        # by default) and rounds some pixels one float32 step differently with the sharing,
        # so the images, and every servo result after them, depended on the machine.
        # perspectiveTransform maps each pixel on its own and remap reads each pixel's
        # position alone: the same image whatever the thread count.
        w_T_c = as_pose(w_T_c, "w_T_c")
        where = cv2.perspectiveTransform(self._cached()[2], self._homography(w_T_c))  # float32, as the points
        img = cv2.remap(self._texture32, where, None, self.interpolation,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=self.background)
        img = np.clip(img, 0.0, 255.0, out=img).astype(np.float64)  # float32 rounding can pass 255
        toward = self._toward_plane(w_T_c)
        if toward is not None:  # the horizon is in view: the homography folds the sky onto the plane
            img[~toward] = self.background
        if not with_mask:
            return img
        inside = cv2.remap(self._ones, where, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                           borderValue=0.0) > 0.5
        return img, inside if toward is None else inside & toward

    def _toward_plane(self, w_T_c: np.ndarray) -> np.ndarray | None:
        """Bool (H, W): the pixels whose ray meets the plane; None when all of them do.

        A ray within PARALLEL (rad) of the plane counts as missing it: it would meet the plane
        over 10^6 heights away, far beyond the texture, and perspectiveTransform maps a pixel
        whose homography denominator is below float32's epsilon to (0, 0), a texture pixel."""
        # the ray's height change is linear in (u, v): its sign over the image is that of the corners
        k_inv, (u, v), _ = self._cached()
        a = (w_T_c[:3, :3] @ k_inv)[2] * -np.sign(w_T_c[2, 3])
        w, hgt = self.size
        corners = a @ np.array([[0, w - 1, 0, w - 1], [0, 0, hgt - 1, hgt - 1], [1, 1, 1, 1]], dtype=float)
        if (corners > PARALLEL).all():
            return None
        return a[0] * u + a[1] * v + a[2] > PARALLEL

    def _cached(self):
        """K^-1, the (u, v) coordinates of every pixel and the same as (H, W, 2) float32 points,
        made again only when the camera or the size changes: a servo loop renders thousands of
        times, and making the pixel grid was most of the horizon test's time."""
        key = (self.camera, self.size)
        if self._cache_key != key:
            w, hgt = self.size
            self._k_inv = np.linalg.inv(self.camera.K)
            self._pixels = tuple(np.meshgrid(np.arange(w, dtype=float), np.arange(hgt, dtype=float)))
            self._points = np.dstack(self._pixels).astype(np.float32)
            self._cache_key = key
        return self._k_inv, self._pixels, self._points


def background_level(background, texture: np.ndarray) -> float:
    """The grey level of ``background`` ("mean", "black" or a value in [0, 255]) for ``texture``."""
    if isinstance(background, str):
        if background not in ("mean", "black"):
            raise ValueError(f"background: expected 'mean', 'black' or a grey level, got {background!r}")
        return float(np.mean(texture)) if background == "mean" else 0.0
    value = as_real(background, "background", "'mean', 'black' or a grey level in [0, 255]")
    if not 0.0 <= value <= 255.0:
        raise ValueError(f"background: expected a grey level in [0, 255], got {background}")
    return value


def visible_fraction(camera: CameraIntrinsics, size, w_T_c: np.ndarray, w_T_cd: np.ndarray,
                     samples: int = 32) -> float:
    """Fraction of what the desired view shows of the plane z = 0 that the current
    camera sees (a grid of samples x samples rays; geometry only, no occlusion)."""
    w, h = int(size[0]), int(size[1])
    u, v = np.meshgrid(np.linspace(0, w - 1, samples), np.linspace(0, h - 1, samples))
    rays = np.linalg.inv(camera.K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    d = w_T_cd[:3, :3] @ rays
    c = w_T_cd[:3, 3]
    hit = d[2] * -np.sign(c[2]) > 0
    lam = np.where(hit, -c[2] / np.where(hit, d[2], 1.0), 0.0)
    pts = c[:, None] + lam * d  # points of the plane seen at the desired pose
    c_T_w = np.linalg.inv(w_T_c)
    pc = c_T_w[:3, :3] @ pts + c_T_w[:3, 3:4]
    front = pc[2] > 1e-9
    proj = camera.K @ pc
    with np.errstate(divide="ignore", invalid="ignore"):
        uu, vv = proj[0] / proj[2], proj[1] / proj[2]
    inside = hit & front & (uu >= -0.5) & (uu <= w - 0.5) & (vv >= -0.5) & (vv <= h - 0.5)
    return float(inside.sum() / max(hit.sum(), 1))
