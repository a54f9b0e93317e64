"""Shared fixtures: seeded generators, textures, a planar scene, tolerances."""

from __future__ import annotations

from pathlib import Path

import cv2
import mivs
import numpy as np
import pytest
from mivs.sim import PlanarScene, fronto_parallel_pose
from mivs.textures import TEXTURES, load_texture

SEED = 20111011
#: Test images beside the suite (tests/data, with their attribution); the package ships the rest.
TEST_DATA = Path(__file__).resolve().parents[1] / "data"

#: The C++ kernel against the NumPy oracle (same equations, other summation order).
ORACLE_RTOL = 1e-10
#: Finite differences of the kernel's own MI on a linear image model (truncation only).
FD_RTOL_GRADIENT = 1e-6
FD_RTOL_HESSIAN = 1e-5


@pytest.fixture
def rng(request):
    seed = SEED + sum(map(ord, request.node.name))
    request.node.user_properties.append(("seed", seed))
    print(f"seed = {seed}")
    return np.random.default_rng(seed)


def texture(name: str) -> np.ndarray:
    """A grey texture by file name: a shipped one (``mivs.textures.load_texture``) or one of tests/data."""
    stem = Path(name).stem
    if stem in TEXTURES:
        return load_texture(stem)
    img = cv2.imread(str(TEST_DATA / name), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(f"test image missing: {TEST_DATA / name}")
    return img


def smooth_random_image(rng, shape, sigma=1.5):
    """A random image in [0, 255] with some spatial correlation."""
    img = cv2.GaussianBlur(rng.random(shape) * 255.0, (0, 0), sigma)
    lo, hi = img.min(), img.max()
    return (img - lo) / (hi - lo) * 255.0


@pytest.fixture(scope="session")
def camera():
    return mivs.CameraIntrinsics.from_fovy(60.0, 320, 240)


@pytest.fixture(scope="session")
def desired_pose():
    return fronto_parallel_pose(1.0)


def planar_scene(texture, camera, width_m=2.4, blur_texels=0.0):
    tex = np.asarray(texture, dtype=float)
    if blur_texels:
        tex = cv2.GaussianBlur(tex, (0, 0), blur_texels)
    return PlanarScene(tex, width_m, camera)
