"""Shared fixtures: seeded generators, textures, a planar scene, tolerances."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import mivs
import numpy as np
import pytest
from mivs.sim import PlanarScene, fronto_parallel_pose

SEED = 20111011
#: ../shared/data beside the repository (present in CI); tests that need it fail without it.
SHARED_DATA = Path(os.environ.get("MIVS_SHARED_DATA", Path(__file__).resolve().parents[2] / ".." / "shared" / "data"))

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


def shared_texture(name: str) -> np.ndarray:
    path = SHARED_DATA / "textures" / name
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(f"test data missing: {path} (clone the project beside ../shared)")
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
