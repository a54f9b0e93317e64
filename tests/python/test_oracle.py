"""The C++ kernel against the NumPy oracle (tests/python/reference_mi.py)."""

import mivs
import numpy as np
import pytest
from conftest import ORACLE_RTOL, smooth_random_image
from mivs import _core
from reference_mi import camera_image_model, interaction, mi_derivatives, warp_hessian_fd


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - b) / max(np.linalg.norm(b), 1e-300)


def _random_model(rng, n):
    a = rng.uniform(0, 255, n)
    b = np.clip(0.6 * a + rng.normal(0, 40, n), 0, 255)
    J = rng.normal(0, 50, (n, 6))
    K = rng.normal(0, 30, (n, 6, 6))
    return a, b, J, K + K.transpose(0, 2, 1)


@pytest.mark.parametrize("bins", [4, 8, 16])
@pytest.mark.parametrize("kind", ["none", "full", "approx"])
def test_generic_chain_rule_matches_the_oracle(rng, bins, kind):
    a, b, J, K = _random_model(rng, 150)
    d = _core.mi_derivatives(a, b, J, K.reshape(-1, 36), bins=bins, kind=kind)
    value, grad, hess = mi_derivatives(a, b, J, K, bins=bins, kind=kind)
    assert d.value == pytest.approx(value, rel=ORACLE_RTOL)
    assert _rel(d.gradient, grad) < ORACLE_RTOL
    if kind != "none":
        assert _rel(d.hessian, hess) < ORACLE_RTOL
    else:
        assert not d.hessian.any()


def test_point_interaction_matches_the_oracle(rng):
    x, y, z = rng.normal(0, 0.5, 3)
    lx, ly = interaction(np.array([x]), np.array([y]), abs(z) + 0.5)
    np.testing.assert_allclose(_core.point_interaction(x, y, abs(z) + 0.5), np.vstack([lx, ly]), rtol=1e-15)


def test_warp_hessian_matches_finite_differences_of_the_exact_warp(rng):
    """The symbolic second-order image motion (interaction.hpp) against central
    differences of the exact fronto-parallel homography; FD error is ~1e-7."""
    for _ in range(10):
        x, y = rng.uniform(-0.8, 0.8, 2)
        z = rng.uniform(0.3, 3.0)
        gx, gy = _core.warp_hessian(x, y, z)
        fx, fy = warp_hessian_fd(np.array([x]), np.array([y]), z)
        np.testing.assert_allclose(gx, fx[0], atol=1e-6 * max(1, np.abs(fx).max()))
        np.testing.assert_allclose(gy, fy[0], atol=1e-6 * max(1, np.abs(fy).max()))


def _exact_warp_hessian(x, y, z):
    pairs = [_core.warp_hessian(xi, yi, z) for xi, yi in zip(x, y, strict=True)]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


@pytest.mark.parametrize("kind", ["none", "full", "approx"])
@pytest.mark.parametrize("bins", [8, 48])  # the per-pair (<= 32 bins) and the direct histogram
def test_camera_kernel_matches_the_oracle(rng, kind, bins):
    """MIKernel's own image model (gradients, L_x, second-order motion) equals the
    oracle's transcription of it, to the oracle tolerance."""
    camera = mivs.CameraIntrinsics(40.0, 42.0, 9.3, 7.8)
    ref = smooth_random_image(rng, (16, 20))
    img = np.clip(ref + rng.normal(0, 15, ref.shape), 0, 255)
    mask = rng.random(ref.shape) > 0.2
    kernel = _core.MIKernel(ref, mask.astype(np.uint8), px=camera.px, py=camera.py, u0=camera.u0,
                            v0=camera.v0, depth=0.8, bins=bins)
    d = kernel.derivatives(img, kind=kind)
    a, J, K, (r, c) = camera_image_model(img, camera, 0.8, mask=mask, warp_hessian=_exact_warp_hessian)
    value, grad, hess = mi_derivatives(a, ref[r, c], J, K, bins=bins, kind=kind)
    assert kernel.pixel_count == a.size
    assert d.value == pytest.approx(value, rel=ORACLE_RTOL)
    assert _rel(d.gradient, grad) < ORACLE_RTOL
    if kind != "none":
        assert _rel(d.hessian, hess) < ORACLE_RTOL


@pytest.mark.parametrize("bins", [8, 48])
def test_depth_map_gradient_matches_the_oracle(rng, bins):
    """With a per-pixel depth map, the row-wise gradient sums (kind "none") and the
    per-pixel path (the gradient of kind "approx") both equal the oracle."""
    camera = mivs.CameraIntrinsics(40.0, 42.0, 9.3, 7.8)
    ref = smooth_random_image(rng, (16, 20))
    img = np.clip(ref + rng.normal(0, 15, ref.shape), 0, 255)
    mask = rng.random(ref.shape) > 0.2
    depth = rng.uniform(0.5, 2.0, ref.shape)
    kernel = _core.MIKernel(ref, mask.astype(np.uint8), px=camera.px, py=camera.py, u0=camera.u0,
                            v0=camera.v0, depth=1.0, bins=bins, depth_map=depth)
    _, _, _, (r, c) = camera_image_model(img, camera, 1.0, mask=mask, second_order=False)
    a, J, _, _ = camera_image_model(img, camera, depth[r, c], mask=mask, second_order=False)
    value, grad, _ = mi_derivatives(a, ref[r, c], J, None, bins=bins, kind="none")
    for kind in ("none", "approx"):
        d = kernel.derivatives(img, kind=kind)
        assert d.value == pytest.approx(value, rel=ORACLE_RTOL)
        assert _rel(d.gradient, grad) < ORACLE_RTOL, kind
