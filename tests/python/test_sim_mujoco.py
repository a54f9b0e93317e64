"""The MuJoCo gantry scene: camera model, motion, perturbations, closed loops."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

import mivs  # noqa: E402
from mivs.geometry import rotation_angle_deg  # noqa: E402
from mivs.sim import PlanarScene, fronto_parallel_pose  # noqa: E402
from mivs.sim.mujoco_scene import GantryScene, JointLimitError  # noqa: E402
from mivs.tasks import PAPER_TASKS, TaskConfig, run_task, task_stop  # noqa: E402
from mivs.textures import load_texture  # noqa: E402

pytestmark = pytest.mark.sim

#: MuJoCo against the planar renderer at the same pose: normalised cross-correlation
#: and mean absolute difference (grey levels) over the pixels that see the plane. They
#: differ by texture filtering (MuJoCo mipmaps, OpenCV bilinear) and the plane's edge.
AGREE_NCC = 0.995
AGREE_MAD = 2.0


@pytest.fixture(scope="module")
def texture():
    return load_texture("coffee")


@pytest.fixture(scope="module")
def gantry(texture):
    with GantryScene(texture, 2.4) as scene:
        yield scene


def test_a_bad_seed_is_named_before_the_scene_is_built(texture):
    with pytest.raises(ValueError, match="seed: expected an integer >= 0, got -1"):
        GantryScene(texture, 2.4, seed=-1)


@pytest.mark.parametrize("size", [(0, 240), (320.5, 240), (320,), "320x240"])
def test_a_bad_image_size_is_named_before_the_scene_is_built(texture, size):
    with pytest.raises(ValueError, match=r"size: expected \(width, height\) in pixels, integers >= 1"):
        GantryScene(texture, 2.4, size=size)


def test_the_gantry_names_a_bad_pose_or_twist(gantry):
    before = gantry.joints().copy()
    with pytest.raises(ValueError, match=r"w_T_c: expected a 4x4 pose, got shape \(3, 3\)"):
        gantry.set_pose(np.eye(3))
    with pytest.raises(ValueError, match="w_T_c: expected a finite 4x4 pose"):
        gantry.render(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match=r"v: expected 6 finite numbers \(vx"):
        gantry.apply_twist([np.nan, 0, 0, 0, 0, 0], 0.04)
    with pytest.raises(ValueError, match="dt: expected a finite value > 0"):
        gantry.apply_twist(np.zeros(6), -1.0)
    with pytest.raises(ValueError, match="w_T_c: expected a rigid 4x4 pose"):
        gantry.set_pose(np.diag([2.0, 2.0, 2.0, 1.0]))
    for substeps in (0, 2.5):
        with pytest.raises(ValueError, match=f"substeps: expected a positive integer, got {substeps}"):
            gantry.apply_twist(np.ones(6), 0.04, substeps=substeps)
    with pytest.raises(ValueError, match="damping: expected a finite value >= 0, got nan"):
        gantry.apply_twist(np.ones(6), 0.04, damping=np.nan)
    with pytest.raises(ValueError, match=r"dt: expected a finite time >= 0 \(s\), got -0.1"):
        gantry.advance(-0.1)
    assert np.array_equal(gantry.joints(), before)  # nothing moved


def test_intrinsics_come_from_fovy(gantry):
    cam = gantry.camera
    assert cam.px == pytest.approx(120.0 / np.tan(np.radians(30.0)))
    assert (cam.u0, cam.v0) == (159.5, 119.5)


def test_rendered_point_lands_where_the_intrinsics_say():
    """A white texture with one dark texel block: its image centroid matches K."""
    tex = np.full((400, 400), 255.0)
    tex[220:226, 160:166] = 0.0  # centre at texel (162.5 col, 222.5 row)
    with GantryScene(tex, 4.0) as scene:
        w_T_c = fronto_parallel_pose(1.0)
        w_T_c[:3, :3] = w_T_c[:3, :3] @ mivs.expm_twist([0, 0, 0, 0.05, -0.08, 0.3])[:3, :3]
        img = scene.render(w_T_c)
        # the block's centre on the plane (texture top edge at +y)
        x = (162.5 + 0.5) / 400 * 4.0 - 2.0
        y = 2.0 - (222.5 + 0.5) / 400 * 4.0
        p_c = np.linalg.inv(w_T_c) @ np.array([x, y, 0.0, 1.0])
        u, v = (scene.camera.K @ p_c[:3])[:2] / p_c[2]
        dark = img < 128
        rows, cols = np.nonzero(dark)
        assert abs(cols.mean() - u) < 0.3 and abs(rows.mean() - v) < 0.3


@pytest.mark.parametrize("offset", [[0, 0, 0, 0, 0, 0], [0.1, -0.05, 0.1, 5, -8, 20], [-0.2, 0.15, -0.2, 8, 10, -30]])
def test_mujoco_and_planar_images_agree(gantry, texture, offset):
    planar = PlanarScene(texture, 2.4, gantry.camera)
    pose = mivs.pose_from_offset(fronto_parallel_pose(1.0), offset)
    a = gantry.render(pose)
    b, seen = planar.render(pose, with_mask=True)
    np.testing.assert_allclose(gantry.pose(), pose, atol=1e-12)
    ncc = np.corrcoef(a[seen], b[seen])[0, 1]
    assert ncc > AGREE_NCC
    assert np.abs(a - b)[seen].mean() < AGREE_MAD


def test_twist_moves_the_camera_by_expm(gantry):
    """v held for dt through the gantry Jacobian = w_T_c expm(v dt), to O(dt^2 / substeps)."""
    gantry.set_pose(fronto_parallel_pose(1.0))
    v = np.array([0.02, -0.01, 0.03, 0.1, -0.2, 0.3])
    for dt in (0.04, 0.2):
        start = gantry.pose()
        gantry.apply_twist(v, dt, substeps=8)
        expected = start @ mivs.expm_twist(v * dt)
        got = gantry.pose()
        assert np.linalg.norm(got[:3, 3] - expected[:3, 3]) < 2e-5 * (dt / 0.04) ** 2
        assert rotation_angle_deg(expected[:3, :3].T @ got[:3, :3]) < 2e-3 * (dt / 0.04) ** 2


def test_joint_limits_stop_the_gantry(texture):
    with GantryScene(texture, 2.4) as scene:
        scene.set_pose(fronto_parallel_pose(3.4))

        def climb():
            for _ in range(20):
                scene.apply_twist([0, 0, -1.0, 0, 0, 0], 0.1)  # camera z is down: upwards in the world

        with pytest.raises(JointLimitError, match="z"):
            climb()
        assert scene.joints()[2] == pytest.approx(3.5)
        with pytest.raises(JointLimitError, match="range"):
            scene.set_pose(fronto_parallel_pose(5.0))


@pytest.mark.parametrize("perturb", ["lights", "split", "occlusion", "noise"])
def test_perturbations_change_the_image_only_after_the_task_starts(texture, perturb):
    with GantryScene(texture, 2.4, perturb=perturb, seed=1) as scene:
        pose = fronto_parallel_pose(1.0)
        ref = scene.render(pose)
        assert np.array_equal(ref, scene.render(pose))
        scene.start_task()
        scene.advance(3.0)
        assert np.abs(scene.render(pose) - ref).mean() > 0.5  # grey levels


def test_the_camera_light_makes_a_highlight_that_moves_with_the_camera():
    grey = np.full((64, 64), 128.0)
    with GantryScene(grey, 2.4) as plain, GantryScene(grey, 2.4, perturb="spotlight") as lit:
        peaks = []
        for offset in ([0, 0, 0, 0, 0, 0], [0.1, 0, 0, 0, 12, 0]):
            pose = mivs.pose_from_offset(fronto_parallel_pose(1.0), offset)
            base = plain.render(pose)
            seen = base > 0
            gain = np.where(seen, lit.render(pose), 0.0) / np.where(seen, base, 1.0)
            assert gain.max() > 1.5 * gain[seen].min()  # a bright spot on a darker surround
            rows, cols = np.nonzero(gain > 0.98 * gain.max())
            peaks.append(cols.mean())
        assert abs(peaks[1] - peaks[0]) > 20  # pixels


def test_drape_has_the_relief_of_the_paper(texture):
    with GantryScene(texture, 2.4, scene="drape") as scene:
        depth = scene.depth(fronto_parallel_pose(1.175))
        assert depth.max() - depth.min() > 0.30
        assert 0.8 < np.median(depth) < 1.2


def test_nominal_task_converges_in_mujoco():
    out = run_task(TaskConfig(method="mi", start=PAPER_TASKS["nominal"], stop=task_stop(max_iter=300)))
    s = out.summary.to_dict()
    assert s["initial_error_t_m"] > 0.15 and s["initial_error_r_deg"] > 10
    assert s["converged"], s["reason"]
    assert s["final_error_t_m"] < 1e-3 and s["final_error_r_deg"] < 0.1
    assert s["path_length_m"] >= s["initial_error_t_m"]


def test_mi_converges_under_moving_lights_in_mujoco():
    out = run_task(TaskConfig(method="mi", start=PAPER_TASKS["lights"], perturb="lights", stop=task_stop(max_iter=400)))
    assert out.summary.to_dict()["converged"], out.summary.to_dict()["reason"]


def test_a_start_that_sees_nothing_of_the_reference_is_refused():
    with pytest.raises(ValueError, match="start: the desired view is not visible"):
        run_task(TaskConfig(start=(2.5, 0, 0, 0, 0, 0), stop=task_stop(max_iter=5)))
