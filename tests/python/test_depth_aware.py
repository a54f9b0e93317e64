"""Depth-aware MI (an addition to the paper): per-pixel depth at the desired pose."""

import mivs
import numpy as np
import pytest
from conftest import planar_scene, texture
from mivs.sim import fronto_parallel_pose

#: A plane seen at 30 degrees: depth 0.87 to 1.73 m across the desired image.
TILT = [0, 0, 0, 30, 0, 0]


def _rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def test_planar_depth_map_is_the_depth_along_the_optical_axis(camera):
    scene = planar_scene(texture("camera.png"), camera)
    depth = scene.depth(fronto_parallel_pose(1.3))
    np.testing.assert_allclose(depth, 1.3)


@pytest.mark.parametrize("offset", [[0.02, -0.01, 0.02, 1, -1, 2], [-0.03, 0.02, -0.01, -2, 1, -3]])
def test_a_depth_map_makes_the_gradient_exact_on_a_tilted_plane(camera, offset):
    """With the constant depth the gradient misses finite differences by ~5 %;
    with the desired pose's depth map by ~1-2 % (rendering and the pose offset)."""
    scene = planar_scene(texture("camera.png"), camera, width_m=4.0, blur_texels=4.0)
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


def _task(method, start, **kw):
    from mivs.tasks import TaskConfig, run_task, task_stop

    cfg = TaskConfig(method=method, renderer="planar", start=start, stop=task_stop(max_iter=300), **kw)
    return run_task(cfg).summary.to_dict()


def test_depth_aware_mi_converges_where_eq21_does():
    from mivs.tasks import PAPER_TASKS

    s = _task("mi-depth", PAPER_TASKS["nominal"])
    assert s["converged"] and s["final_error_t_m"] < 1e-3 and s["final_error_r_deg"] < 0.1, s["reason"]


def test_depth_aware_mi_converges_on_a_tilted_plane_where_eq21_diverges():
    """30 degrees of tilt, 8 cm / 7 deg off: with one Z (the depth at the image centre)
    eq. (21) runs away at full speed; with the desired view's depth map it converges. Both
    regulate L_MI - L_MI(I*), so that the depth map is the only difference (without it, the
    fixed-window offset of the printed task is 4.5 mm here, with the texture's mean grey
    beyond the texture)."""
    start = (0.06, -0.04, 0.03, 4, -3, 5)
    paper = _task("mi", start, tilt=30.0, as_printed=True, debias=True)
    ours = _task("mi-depth", start, tilt=30.0, as_printed=True, debias=True)
    assert not paper["converged"] and paper["final_error_t_m"] > 0.1, paper["reason"]
    assert ours["converged"], ours["reason"]
    assert ours["final_error_t_m"] < 2e-3 and ours["final_error_r_deg"] < 0.1


def test_tilted_tasks_look_at_what_the_desired_view_sees():
    from mivs.protocol import desired_pose, view_centre
    from mivs.sweep import SweepConfig, grid_tasks
    from mivs.tasks import TaskConfig

    w_T_cd = desired_pose(1.0, 30.0)
    assert view_centre(w_T_cd) == pytest.approx((0.0, np.tan(np.radians(30.0))))
    centre = [t for t in grid_tasks(SweepConfig(grid=3, rz=(0,), tilt=30.0)) if t["grid"] == [0.0, 0.0, 0.0]]
    np.testing.assert_allclose(centre[0]["start"], 0.0, atol=1e-9)  # the grid centre is the desired pose
    with pytest.raises(ValueError, match="tilt"):
        TaskConfig(tilt=75.0).validate()
