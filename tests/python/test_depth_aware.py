"""Depth-aware MI (an addition to the paper): per-pixel depth at the desired pose."""

import mivs
import numpy as np
import pytest
from conftest import planar_scene, shared_texture
from mivs.sim import fronto_parallel_pose

#: A plane seen at 30 degrees: depth 0.87 to 1.73 m across the desired image.
TILT = [0, 0, 0, 30, 0, 0]


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def test_planar_depth_map_is_the_depth_along_the_optical_axis(camera):
    scene = planar_scene(shared_texture("camera.png"), camera)
    depth = scene.depth(fronto_parallel_pose(1.3))
    np.testing.assert_allclose(depth, 1.3)


@pytest.mark.parametrize("offset", [[0.02, -0.01, 0.02, 1, -1, 2], [-0.03, 0.02, -0.01, -2, 1, -3]])
def test_a_depth_map_makes_the_gradient_exact_on_a_tilted_plane(camera, offset):
    """With the constant depth the gradient misses finite differences by ~5 %;
    with the desired pose's depth map by ~1-2 % (rendering and the pose offset)."""
    scene = planar_scene(shared_texture("camera.png"), camera, width_m=4.0, blur_texels=4.0)
    w_T_cd = mivs.pose_from_offset(fronto_parallel_pose(1.0), TILT)
    ref, depth = scene.render(w_T_cd), scene.depth(w_T_cd)
    pose = w_T_cd @ mivs.pose_from_offset(np.eye(4), offset)

    def at(d):
        return scene.render(pose @ mivs.expm_twist(d))

    errors = []
    for z in (float(np.median(depth)), depth):
        servo = mivs.MIServo(ref, camera, depth=z)
        h = 1e-3
        fd = np.array([(servo.mutual_information(at(h * e)) - servo.mutual_information(at(-h * e))) / (2 * h)
                       for e in np.eye(6)])
        errors.append(_rel(servo.gradient(at(np.zeros(6))), fd))
    constant, aware = errors
    assert aware < 0.03
    assert aware < 0.5 * constant


def test_bad_depth_maps_are_refused(camera):
    ref = np.tile(np.linspace(0, 255, 320), (240, 1))  # refused before its texture matters
    with pytest.raises(ValueError, match="depth: a depth map must have"):
        mivs.MIServo(ref, camera, depth=np.ones((10, 10)))
    bad = np.ones((240, 320))
    bad[3, 3] = np.nan
    with pytest.raises(ValueError, match="depth: a depth map must be finite"):
        mivs.MIServo(ref, camera, depth=bad)
