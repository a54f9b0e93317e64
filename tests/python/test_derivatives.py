"""Derivatives of MI with respect to the twist: finite differences, layer by layer.

1. Linear (and quadratic) image models, where the kernel's MI is an exact
   function of v: the analytic derivatives must match finite differences to
   truncation error.
2. Rendered images of a textured plane: the derivatives assume a constant depth
   and use central-difference image gradients, and the renderer interpolates
   bilinearly, so the agreement is limited to a few percent (tolerances below).
"""

import mivs
import numpy as np
import pytest
from conftest import FD_RTOL_GRADIENT, FD_RTOL_HESSIAN, planar_scene, texture
from mivs import _core

#: Rendered images: relative error of the 6-vector and of the 6x6 matrix (Frobenius).
RENDER_RTOL_GRADIENT = 0.06
RENDER_RTOL_HESSIAN = 0.10
#: Texture blur (texels) of the rendered-image tests. With less, the image content
#: near the pixel scale makes finite differences of the bilinear renderer noisy:
#: their own asymmetry (a Hessian is symmetric) exceeds 10 % far from the optimum.
RENDER_BLUR = 4.0
#: Finite-difference step on rendered images (m and rad): large enough that the
#: bilinear interpolation's kinks average out, small enough for 2nd-order accuracy.
RENDER_STEP = 1e-3


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b)


def _linear_model(rng, n=400, quadratic=False):
    a0 = rng.uniform(40, 215, n)
    b = np.clip(0.8 * a0 + rng.normal(0, 25, n), 0, 255)
    J = rng.normal(0, 30, (n, 6))
    K = rng.normal(0, 20, (n, 6, 6)) if quadratic else np.zeros((n, 6, 6))
    K = K + K.transpose(0, 2, 1)

    def image(v):
        return a0 + J @ v + 0.5 * np.einsum("kde,d,e->k", K, v, v)

    return image, b, J, K


@pytest.mark.parametrize("quadratic", [False, True])
def test_twist_derivatives_of_an_exact_image_model(rng, quadratic):
    image, b, J, K = _linear_model(rng, quadratic=quadratic)
    v0 = rng.normal(0, 0.05, 6)

    def derivs(v):
        a = image(v)
        Jv = J + np.einsum("kde,e->kd", K, v)  # dI/dv at v
        return _core.mi_derivatives(a, b, Jv, K.reshape(-1, 36), kind="full")

    d = derivs(v0)
    h = 1e-5
    fd_g = np.array([(derivs(v0 + h * e).value - derivs(v0 - h * e).value) / (2 * h) for e in np.eye(6)])
    fd_h = np.array([(derivs(v0 + h * e).gradient - derivs(v0 - h * e).gradient) / (2 * h) for e in np.eye(6)])
    assert _rel(d.gradient, fd_g) < FD_RTOL_GRADIENT
    assert _rel(d.hessian, fd_h) < FD_RTOL_HESSIAN
    np.testing.assert_allclose(d.hessian, d.hessian.T, rtol=0, atol=1e-12 * np.abs(d.hessian).max())


def test_taylor_remainder_shrinks_quadratically(rng):
    image, b, J, _ = _linear_model(rng)
    zeros = np.zeros((J.shape[0], 36))
    d = _core.mi_derivatives(image(np.zeros(6)), b, J, zeros, kind="none")
    direction = rng.normal(size=6)
    direction /= np.linalg.norm(direction)
    rem = []
    for h in (4e-3, 2e-3, 1e-3):
        mi = _core.mi_derivatives(image(h * direction), b, J, zeros, kind="none").value
        rem.append(abs(mi - d.value - h * d.gradient @ direction))
    assert 3.0 < rem[0] / rem[1] < 5.0
    assert 3.0 < rem[1] / rem[2] < 5.0


def test_a_small_step_along_the_gradient_increases_mi(rng, camera, desired_pose):
    scene = planar_scene(texture("camera.png"), camera, blur_texels=2.0)
    servo = mivs.MIServo(scene.render(desired_pose), camera)
    pose = mivs.pose_from_offset(desired_pose, [0.03, -0.02, 0.02, 2, -1, 3])
    g = servo.gradient(scene.render(pose))
    mi0 = servo.mutual_information(scene.render(pose))
    step = 1e-3 * g / np.linalg.norm(g)
    assert servo.mutual_information(scene.render(pose @ mivs.expm_twist(step))) > mi0


OFFSETS = [
    [0.02, -0.01, 0.02, 0.0, 0.0, 3.0],
    [0.02, -0.01, 0.02, 2.0, -1.0, 3.0],
    [-0.04, 0.03, -0.03, -3.0, 2.0, -5.0],
]


@pytest.mark.parametrize("offset", OFFSETS)
def test_gradient_and_hessian_on_rendered_images(camera, desired_pose, offset):
    """Analytic L_MI and full H_MI against central differences of MI on images
    rendered at poses a few cm and degrees from the desired one. The texture is
    blurred (RENDER_BLUR) so that the bilinear renderer's sub-pixel phase does not
    dominate the finite differences; the scene is a plane that is not
    fronto-parallel at these poses, while the kernel assumes constant depth."""
    scene = planar_scene(texture("camera.png"), camera, blur_texels=RENDER_BLUR)
    servo = mivs.MIServo(scene.render(desired_pose), camera, depth=1.0)
    pose = mivs.pose_from_offset(desired_pose, offset)

    def at(d):
        return scene.render(pose @ mivs.expm_twist(d))

    h = RENDER_STEP
    fd_g = np.array([(servo.mutual_information(at(h * e)) - servo.mutual_information(at(-h * e))) / (2 * h)
                     for e in np.eye(6)])
    fd_h = np.array([(servo.gradient(at(h * e)) - servo.gradient(at(-h * e))) / (2 * h) for e in np.eye(6)]).T
    img = at(np.zeros(6))
    assert _rel(servo.gradient(img), fd_g) < RENDER_RTOL_GRADIENT
    assert _rel(servo.hessian(img), fd_h) < RENDER_RTOL_HESSIAN


def test_full_hessian_at_the_desired_pose_matches_finite_differences(camera, desired_pose):
    scene = planar_scene(texture("coffee.png"), camera, blur_texels=RENDER_BLUR)
    servo = mivs.MIServo(scene.render(desired_pose), camera)

    def grad(d):
        return servo.gradient(scene.render(desired_pose @ mivs.expm_twist(d)))

    h = RENDER_STEP
    fd_h = np.array([(grad(h * e) - grad(-h * e)) / (2 * h) for e in np.eye(6)]).T
    assert _rel(servo.hessian_at_desired, fd_h) < RENDER_RTOL_HESSIAN


@pytest.mark.parametrize("name", ["camera.png", "coffee.png", "gravel.png", "brick.png"])
def test_h_star_is_negative_definite_and_eq22_is_positive(camera, desired_pose, name):
    """Sec. IV-B: H* is negative definite at the optimum; Appendix: the eq. (22)
    approximation is positive semi-definite there, so its Newton step descends."""
    scene = planar_scene(texture(name), camera)
    ref = scene.render(desired_pose)
    servo = mivs.MIServo(ref, camera)
    assert np.linalg.eigvalsh(servo.hessian_at_desired).max() < 0
    approx = servo.hessian(ref, kind="approx")
    eig = np.linalg.eigvalsh(0.5 * (approx + approx.T))
    assert eig.min() > -1e-12 * eig.max()
    assert eig.max() > 0


def test_eq22_is_positive_semi_definite_on_random_data(rng):
    for _ in range(10):
        n = 300
        a, b = rng.uniform(0, 255, n), rng.uniform(0, 255, n)
        d = _core.mi_derivatives(a, b, rng.normal(size=(n, 6)), None, kind="approx")
        assert np.linalg.eigvalsh(d.hessian).min() > -1e-12 * np.abs(d.hessian).max()
