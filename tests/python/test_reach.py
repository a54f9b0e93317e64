"""Reach: the choices of the mi law (intensity map, damped H*), the scene beyond the
texture, the divergence rule, the faithful Table I protocol and its seeded sample,
a case of the reach benchmark that the printed law fails, and SSD on ViSP's scenario."""

import math

import cv2
import mivs
import mivs.sim
import mivs.textures
import numpy as np
import pytest
from mivs.laws import SSD_CHOICES
from mivs.reach import REACH_STARTS, failure_mode, run_case
from mivs.servo import Safety, StopRule, servo_loop
from mivs.sweep import PROTOCOLS, SweepConfig, grid_tasks, sample_indices, table_i
from mivs.tasks import TaskConfig, divergence_bound, run_task, task_stop


@pytest.fixture(scope="module")
def coffee():
    return mivs.textures.load_texture("coffee")


# -- the law's options ------------------------------------------------------------------

def test_the_auto_intensity_range_maps_the_reference_to_the_full_range(camera):
    rng = np.random.default_rng(5)
    dull = 100.0 + 20.0 * rng.random((60, 80))  # intensities 100 to 120: two of the eight bins
    law = mivs.MIServo(dull, camera, intensity_range="auto", prefilter=False)
    lo, hi = np.percentile(dull, (1, 99))
    assert np.allclose(law.reference, np.clip((dull - lo) * 255 / (hi - lo), 0, 255))
    assert law.reference.min() == 0.0 and law.reference.max() == 255.0
    plain = mivs.MIServo(dull, camera, prefilter=False)
    assert law.reference_mutual_information > 2 * plain.reference_mutual_information
    # the current image goes through the same map (not its own percentiles)
    same = mivs.MIServo(dull, camera, intensity_range=(lo, hi), prefilter=False)
    img = np.clip(dull + 7.0, 0, 255)
    assert law.mutual_information(img) == same.mutual_information(img)


@pytest.mark.parametrize("bad", [(10, 10), (20, 10), (0, math.inf), "percentiles", (1, 2, 3)])
def test_bad_intensity_ranges_are_refused(camera, bad):
    img = np.random.default_rng(1).uniform(0, 255, (40, 50))
    with pytest.raises(ValueError, match="intensity_range"):
        mivs.MIServo(img, camera, intensity_range=bad)


def test_a_constant_reference_is_refused_with_the_auto_range(camera):
    with pytest.raises(ValueError, match="reference: too little texture"):
        mivs.MIServo(np.full((40, 50), 90.0), camera, intensity_range="auto")


def test_damping_is_the_levenberg_marquardt_form_of_eq21(camera, coffee):
    scene = mivs.sim.PlanarScene(coffee, 2.4, camera)
    w_T_cd = mivs.sim.fronto_parallel_pose(1.0)
    law = mivs.MIServo(scene.render(w_T_cd), camera, gain=0.8, damping=0.3)
    img = scene.render(mivs.pose_from_offset(w_T_cd, (0.05, 0.0, 0.0, 0.0, 0.0, 0.0)))
    h = law.hessian_at_desired
    expected = -0.8 * np.linalg.solve(h + 0.3 * np.diag(np.diag(h)), law.gradient(img))
    assert np.allclose(law.velocity(img), expected, rtol=1e-12, atol=0)
    with pytest.raises(ValueError, match="damping"):
        mivs.MIServo(scene.render(w_T_cd), camera, damping=-1.0)


# -- the scene beyond the texture ------------------------------------------------------------

def test_the_camera_sees_the_texture_mean_beyond_the_texture(camera, coffee):
    far = mivs.sim.fronto_parallel_pose(3.0)  # the 2.4 m texture fills the middle of the view
    img, inside = mivs.sim.PlanarScene(coffee, 2.4, camera).render(far, with_mask=True)
    beyond = ~cv2.dilate(inside.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # off the blended edge
    assert beyond.sum() > 1000
    assert np.allclose(img[beyond], coffee.mean(), rtol=0, atol=1e-3)  # the texture is rendered in float32
    black = mivs.sim.PlanarScene(coffee, 2.4, camera, background="black").render(far)
    assert np.array_equal(black[beyond], np.zeros(beyond.sum()))
    assert np.array_equal(black[inside & (img != img.min())][:10], img[inside & (img != img.min())][:10])
    with pytest.raises(ValueError, match="background"):
        mivs.sim.PlanarScene(coffee, 2.4, camera, background=300)


def test_above_the_horizon_the_camera_sees_the_background(camera, coffee):
    # 1 m above the plane, looking 80 degrees away from straight down: the top of the view is sky
    w_T_c = mivs.pose_from_offset(mivs.sim.fronto_parallel_pose(1.0), (0, 0, 0, 80.0, 0, 0))
    scene = mivs.sim.PlanarScene(coffee, 10.0, camera, background=17.0)  # wide enough to reach the horizon
    img, inside = scene.render(w_T_c, with_mask=True)
    assert (img[:40] == 17.0).all() and not inside[:40].any()
    assert inside[-20:].any()  # the plane, near the bottom


def test_a_scene_given_another_camera_or_size_renders_what_a_new_scene_renders(camera, coffee):
    """The scene keeps K^-1 and its pixel grid from render to render; a changed camera or size remakes them."""
    w_T_c = mivs.pose_from_offset(mivs.sim.fronto_parallel_pose(1.0), (0, 0, 0, 80.0, 0, 0))  # horizon in view
    scene = mivs.sim.PlanarScene(coffee, 10.0, camera, background=17.0)
    first = scene.render(w_T_c)
    assert np.array_equal(scene.render(w_T_c), first)
    other = mivs.CameraIntrinsics.from_fovy(60.0, 80, 60)
    scene.camera, scene.size = other, (80, 60)
    fresh = mivs.sim.PlanarScene(coffee, 10.0, other, size=(80, 60), background=17.0)
    assert np.array_equal(scene.render(w_T_c), fresh.render(w_T_c))
    assert np.array_equal(scene.homography(w_T_c), fresh.homography(w_T_c))


def test_the_rendered_image_does_not_depend_on_opencvs_thread_count(camera):
    """OpenCV runs on one thread per core by default; with cv2.warpPerspective, which shares the
    image out among them, some pixels came out one float32 rounding step apart with 1 to 4 threads."""
    rng = np.random.default_rng(0)
    scene = mivs.sim.PlanarScene(rng.uniform(0, 255, (256, 256)).round(), 2.4, camera)
    poses = [mivs.pose_from_offset(mivs.sim.fronto_parallel_pose(1.0), o)
             for o in rng.uniform(-1, 1, (8, 6)) * [0.3, 0.3, 0.3, 20, 20, 30]]
    threads = cv2.getNumThreads()
    try:
        images = []
        for n in (1, 2, 3, 4):
            cv2.setNumThreads(n)
            images.append([scene.render(p, with_mask=True) for p in poses])
    finally:
        cv2.setNumThreads(threads)
    for run in images[1:]:
        assert all(np.array_equal(a, a0) and np.array_equal(m, m0)
                   for (a, m), (a0, m0) in zip(run, images[0], strict=True))


def test_a_ray_almost_parallel_to_the_plane_sees_the_background(camera, coffee):
    """A pose a sweep task reached (10 cm above the plane, looking 5 degrees below the
    horizon): the homography's denominator vanishes on some pixels, and the warp gave NaN."""
    w_T_c = np.array([[0.16672428977561027, 0.8102634254092242, -0.5618506853630524, 0.7312510565091523],
                      [-0.013777537070846977, -0.5678561641226213, -0.8230124885687968, 0.9229045742223878],
                      [-0.9859072931422513, 0.14495709127896053, -0.08351198127731882, 0.10355009937931638],
                      [0.0, 0.0, 0.0, 1.0]])
    scene = mivs.sim.PlanarScene(coffee, 2.4, camera)
    img = scene.render(w_T_c)
    assert np.isfinite(img).all() and (img == scene.background).any()
    mivs.MIServo(scene.render(mivs.sim.fronto_parallel_pose(1.0)), camera).velocity(img)  # a valid image


# -- the divergence rule, the protocol and the sample -------------------------------------

def test_a_pure_turn_has_room_to_detour():
    cfg = TaskConfig()  # 1 m above the plane, 3x the initial error + 0.1 m
    assert divergence_bound(cfg, 0.0, 10.0) == pytest.approx(3 * math.radians(10.0) + 0.1)
    assert divergence_bound(cfg, 0.0, 10.0) > 0.6
    assert divergence_bound(cfg, 0.2, 0.0) == pytest.approx(0.7)


def test_a_pure_turn_that_detours_converges():
    """From a 10 degree turn on the camera texture, eq. (21) as printed swings 16 cm to the
    side before it converges: the old bound, 3 x 0 m + 0.1 m, called that diverged."""
    out = run_task(TaskConfig(method="mi", renderer="planar", texture="camera", start=REACH_STARTS["rz 10"],
                              stop=task_stop(max_iter=400), as_printed=True))
    assert max(out.result.errors_t) > 0.1
    assert out.summary.to_dict()["converged"], out.summary.to_dict()["reason"]


def test_the_faithful_protocol_is_the_default():
    cfg = SweepConfig()
    assert cfg.protocol == "paper" and (cfg.resolved("size"), cfg.resolved("max_iter"),
                                        cfg.resolved("stall_window")) == ((320, 240), 5000, 0)
    fast = SweepConfig(protocol="fast", max_iter=300)
    assert (fast.resolved("size"), fast.resolved("max_iter"), fast.resolved("stall_window")) == ((160, 120), 300, 100)
    assert set(PROTOCOLS) == {"paper", "fast"}
    with pytest.raises(ValueError, match="protocol"):
        SweepConfig(protocol="quick").resolved("size")


def test_the_sample_is_the_same_for_every_method():
    mi = grid_tasks(SweepConfig(grid=21, method="mi", sample=400, seed=0))
    ssd = grid_tasks(SweepConfig(grid=21, method="ssd", sample=400, seed=0, protocol="fast"))
    assert [t["id"] for t in mi] == [t["id"] for t in ssd]
    assert len(mi) == 6 * 400
    per_rz = {rz: {t["id"].split("_", 1)[1] for t in mi if t["rz0"] == rz} for rz in (0.0, 50.0)}
    assert per_rz[0.0] == per_rz[50.0]  # the same grid points at every rz0
    other = grid_tasks(SweepConfig(grid=21, sample=400, seed=1, rz=(0,)))
    assert {t["id"] for t in other} != {t["id"] for t in mi if t["rz0"] == 0.0}
    assert sample_indices(10, None, 0) == list(range(10)) and sample_indices(10, 50, 0) == list(range(10))
    with pytest.raises(ValueError, match="sample"):
        sample_indices(10, 0, 0)


def test_a_filled_ball_of_1_m_holds_a_tenth_of_the_grid():
    """The paper's 'sphere of radius about 1 m' and its 26.7 % do not agree: the grid
    points within 1 m of the goal are 10.9 % of the 9261."""
    tasks = grid_tasks(SweepConfig(grid=21, rz=(0,)))
    near = [t for t in tasks if np.linalg.norm(t["grid"]) <= 1.0 + 1e-9]
    assert len(tasks) == 9261 and len(near) == 1013 and round(100 * len(near) / len(tasks), 1) == 10.9
    done = {"iterations": 1, "initial_error_t_m": 1.0, "path_length_m": 1.0, "geodesic_integral_m2": 0.1}
    records = [{**t, **done, "final_error_t_m": 0.0, "final_error_r_deg": 0.0} for t in near]
    records += [{**t, **done, "final_error_t_m": 1.0, "final_error_r_deg": 9.0} for t in tasks
                if np.linalg.norm(t["grid"]) > 1.0 + 1e-9]
    row, = table_i(records)
    assert row["convergence_near_pct"] == 100.0 and round(row["convergence_pct"], 1) == 10.9
    assert row["convergence_ci_low_pct"] < 10.9 < row["convergence_ci_high_pct"]


# -- a case of the reach benchmark, and SSD on ViSP's scenario --------------------------------

def test_a_reach_case_the_printed_law_fails_converges(coffee):
    start = REACH_STARTS["y 0.3"]  # 0.3 m across: 65 % of the desired view seen at the start
    printed = run_case(coffee, start, "mi", max_iter=400, as_printed=True)
    ours = run_case(coffee, start, "mi", max_iter=400)
    assert not printed["converged"] and printed["final_error_t_m"] > 0.1, printed["mode"]
    assert ours["converged"] and ours["strict"], ours["mode"]


def test_a_reach_case_takes_a_texture_by_name_as_the_image(coffee):
    start = (0.05, -0.03, 0.02, 2.0, -1.0, 3.0)
    by_name, by_image = run_case("coffee", start, max_iter=3), run_case(coffee, start, max_iter=3)
    assert by_name["iterations"] == 3 and by_name["final_error_t_m"] == by_image["final_error_t_m"]


def test_failure_modes_are_named():
    base = {"converged": False}
    assert failure_mode({**base, "reason": "diverged"}) == "diverged"
    assert failure_mode({**base, "reason": "MI collapse (MI = 0.0010 < 0.0080)"}) == "lost the view"
    assert failure_mode({**base, "reason": "at rest outside tolerance (local optimum)"}) == "local optimum"
    assert failure_mode({**base, "reason": "iteration limit"}) == "still moving"
    assert failure_mode({"converged": True, "reason": "iteration limit"}) == "converged"


def test_ssd_reaches_visps_accuracy_on_visps_scenario(coffee):
    """ViSP's photometric example: a 0.6 m wide plane 1 m away, px = py = 870, the start
    0.36 m / 25.5 deg away, lambda = 30 at dt = 0.04 s, saturation 1 m/s and 90 deg/s:
    ViSP converges in 252 iterations to 0.1 mm."""
    cam = mivs.CameraIntrinsics(870.0, 870.0, 160.0, 120.0)
    scene = mivs.sim.PlanarScene(coffee, 0.6, cam)
    w_T_cd = mivs.sim.fronto_parallel_pose(1.0)
    law = mivs.PhotometricServo(scene.render(w_T_cd), cam, gain=30.0, **SSD_CHOICES)
    res = servo_loop(scene.render, law, mivs.pose_from_offset(w_T_cd, REACH_STARTS["visp"]), w_T_cd, dt=0.04,
                     stop=StopRule(max_iter=300, tol_t=3e-4, tol_r=0.03),
                     safety=Safety(max_linear=1.0, max_angular=math.radians(90.0)))
    assert res.initial_error[0] > 0.35 and res.initial_error[1] > 25.0
    assert res.converged and res.iterations <= 300, (res.reason, res.final_error)
