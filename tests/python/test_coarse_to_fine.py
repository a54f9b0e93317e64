"""CoarseToFineServo, the law of the ``mi`` method: eq. (21) through a ladder of prefilter
widths, damped H* and 16 bins on the coarse levels, L_MI - L_MI(I*) regulated on the last
one, and its three rules for going finer."""

import mivs
import mivs.sim
import mivs.textures
import numpy as np
import pytest
from mivs.coarse_to_fine import COARSE_BINS, COARSE_DAMPING, coarse_to_fine_sigmas
from mivs.sim.common import SPLIT_SHADOW
from mivs.sweep import DESIRED_DISTANCE
from mivs.tasks import PAPER_TASKS, TaskConfig, run_task, task_stop

ZOOM_OUT = (0.0, 0.0, -0.5, 0.0, 0.0, 0.0)  # 0.5 m higher than the desired pose
REACH_STARTS_X01 = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)


def _run(start, **kw):
    return run_task(TaskConfig(method="mi", renderer="planar", start=start,
                               stop=task_stop(max_iter=kw.pop("max_iter", 300)),
                               **kw)).summary.to_dict()


def test_mi_converges_on_the_nominal_task_through_every_level():
    s = _run(PAPER_TASKS["nominal"])
    assert s["converged"] and s["final_error_t_m"] < 1e-4 and s["final_error_r_deg"] < 0.01, s["reason"]
    assert len(s["events"]["switch_iterations"]) == len(coarse_to_fine_sigmas(320)) - 1


def test_errors_png_marks_the_switches_where_the_cost_changes_level(reference, tmp_path):
    """plot_history's dotted lines: at the time of the first cost of each new level (the cost
    of velocity call k, counted from 1, is at (k - 1) dt), the SIFT-to-MI hand-over included."""
    from mivs.plots import _switch_times, plot_history
    from mivs.servo import StopRule, servo_loop

    scene, cam, w_T_cd = reference
    law = mivs.CoarseToFineServo(scene.render(w_T_cd), cam, gain=0.8)
    levels = []

    def cost(image):
        levels.append(law.level)
        return law.cost(image)

    start = mivs.pose_from_offset(w_T_cd, PAPER_TASKS["nominal"])
    res = servo_loop(scene.render, law, start, w_T_cd, dt=0.04, stop=StopRule(max_iter=40), cost=cost)
    changed = [0.04 * i for i in range(1, len(levels)) if levels[i] != levels[i - 1]]
    assert changed and _switch_times(law.events(), 0.04) == pytest.approx(changed)
    assert _switch_times({"switch_iteration": 7}, 0.5) == [3.0] and _switch_times({}, 0.5) == []
    h = {"dt": 0.04, "error_components": res.error_components(w_T_cd).tolist(), "error_t_m": res.errors_t,
         "error_r_deg": res.errors_r, "velocity": res.velocities, "cost": res.costs, "converged": res.converged,
         "reason": res.reason}
    assert plot_history(h, "mi", tmp_path / "errors.png", law.events()).stat().st_size > 0


def test_mi_converges_where_eq21_as_printed_does_not():
    paper = _run(ZOOM_OUT, distance=DESIRED_DISTANCE, as_printed=True)
    ours = _run(ZOOM_OUT, distance=DESIRED_DISTANCE)
    assert not paper["converged"]
    assert ours["converged"], ours["reason"]
    assert ours["final_error_t_m"] < 1e-3 and ours["final_error_r_deg"] < 0.1


@pytest.fixture(scope="module")
def reference():
    cam = mivs.CameraIntrinsics.from_fovy(60, 320, 240)
    scene = mivs.sim.PlanarScene(mivs.textures.load_texture("coffee"), 2.4, cam)
    return scene, cam, mivs.sim.fronto_parallel_pose(1.0)


def test_the_levels_and_their_options(reference):
    scene, cam, w_T_cd = reference
    law = mivs.CoarseToFineServo(scene.render(w_T_cd), cam)
    assert law.sigmas == (16.0, 8.0, 4.0, 2.0, 1.0) and law.skipped_sigmas == []
    assert all(lv.damping == COARSE_DAMPING and not lv.debias and lv.bins == COARSE_BINS for lv in law.levels[:-1])
    assert law.levels[-1].damping == 0.0 and law.levels[-1].debias and law.levels[-1].bins == 8
    # the paper's level: the 5x5 prefilter, on the same intensity map as every level
    assert law.levels[-1].border == 3 and len({lv._map for lv in law.levels}) == 1


def test_at_the_desired_image_it_goes_to_the_last_level_and_stays_still(reference):
    scene, cam, w_T_cd = reference
    ref = scene.render(w_T_cd)
    law = mivs.CoarseToFineServo(ref, cam)
    v = law.velocity(ref)
    assert law.level == len(law.levels) - 1 and law.switch_iterations == [1] * (len(law.levels) - 1)
    assert np.abs(v).max() < 1e-12  # L_MI(I*) - L_MI(I*)


def test_it_stays_coarse_while_the_finer_mi_is_low(reference):
    scene, cam, w_T_cd = reference
    law = mivs.CoarseToFineServo(scene.render(w_T_cd), cam)
    far = scene.render(mivs.pose_from_offset(w_T_cd, (0.3, 0.0, 0.0, 0.0, 0.0, 0.0)))
    law.velocity(far)
    finer = law.levels[law.level + 1]
    assert law.level < len(law.levels) - 1
    assert finer.mutual_information(far) < law.switch_ratio * finer.reference_mutual_information


def test_levels_that_cannot_be_built_are_left_out():
    cam = mivs.CameraIntrinsics.from_fovy(60, 160, 120)
    img = np.random.default_rng(3).uniform(0, 255, (120, 160))
    law = mivs.CoarseToFineServo(img, cam, sigmas=(60.0, 4.0, 1.0))  # 60 px: its border leaves no pixel
    assert law.skipped_sigmas == [60.0] and law.sigmas == (4.0, 1.0)
    with pytest.raises(ValueError, match="bins"):  # other errors are the caller's
        mivs.CoarseToFineServo(img, cam, bins=2)


@pytest.fixture(scope="module")
def shaded(reference):
    """The scene with the right half of the texture in a shadow (the "split" perturbation)."""
    scene, cam, w_T_cd = reference
    tex = scene.texture.astype(float)
    tex[:, tex.shape[1] // 2:] *= SPLIT_SHADOW
    return mivs.sim.PlanarScene(tex, 2.4, cam, background=scene.background)


def test_under_a_shadow_it_goes_finer_where_the_finer_mi_peaks(reference, shaded):
    scene, cam, w_T_cd = reference
    law = mivs.CoarseToFineServo(scene.render(w_T_cd), cam)
    ratios = []
    for x in (0.06, 0.04, 0.02, 0.0, -0.02, -0.04, -0.06):  # a pass over the goal
        img = shaded.render(mivs.pose_from_offset(w_T_cd, (x, 0.0, 0.0, 0.0, 0.0, 0.0)))
        ratios.append(law._ratio(1, img))
        law.velocity(img)
    assert max(ratios) < law.switch_ratio  # the shadow: the ratio rule cannot fire
    assert np.argmax(ratios) == 3 and law.switch_rules[:1] == ["peak"] and law.switch_iterations[0] == 7


def test_under_a_shadow_it_goes_finer_once_the_level_has_settled(reference, shaded):
    scene, cam, w_T_cd = reference
    law = mivs.CoarseToFineServo(scene.render(w_T_cd), cam, settle_fraction=0.5)
    law.velocity(scene.render(mivs.pose_from_offset(w_T_cd, PAPER_TASKS["nominal"])))  # a long step
    at_goal = shaded.render(w_T_cd)  # where the coarsest level's steps are under half of it
    for _ in range(law.settle_patience):
        law.velocity(at_goal)
    assert law.switch_rules == ["settled"] and law.level == 1
    off = mivs.CoarseToFineServo(scene.render(w_T_cd), cam, settle_fraction=None, peak_window=None)
    for _ in range(1 + law.settle_patience):
        off.velocity(at_goal)
    assert off.level == 0  # the paper-style ratio rule alone never leaves the coarsest level


def test_under_a_shadow_a_start_near_the_goal_converges():
    """A shadow over the right half of the scene: with the ratio rule alone (the law before
    the peak and settle rules, 8 bins everywhere) the coarsest level carried the camera
    0.4 m away from this start, 0.1 m from the goal."""
    s = _run(REACH_STARTS_X01, perturb="split", max_iter=400)
    assert s["converged"], s["reason"]


@pytest.mark.parametrize(("kw", "match"), [({"sigmas": ()}, "sigmas"), ({"sigmas": (4.0, -1.0)}, "sigmas"),
                                           ({"switch_ratio": 1.5}, "switch_ratio"),
                                           ({"switch_ratio": 0.0}, "switch_ratio"),
                                           ({"damping": -0.1}, "damping"),
                                           ({"coarse_bins": 1}, "bins"), ({"peak_window": 0}, "peak_window"),
                                           ({"peak_floor": 0.0}, "peak_floor"),
                                           ({"settle_fraction": 2.0}, "settle_fraction"),
                                           ({"settle_patience": 1.5}, "settle_patience"),
                                           ({"settle_ratio": -1.0}, "settle_ratio"),
                                           ({"intensity_range": "full"}, "intensity_range")])
def test_bad_options_are_refused(reference, kw, match):
    scene, cam, w_T_cd = reference
    with pytest.raises(ValueError, match=match):
        mivs.CoarseToFineServo(scene.render(w_T_cd), cam, **kw)


def test_the_ladder_scales_with_the_image_width():
    assert coarse_to_fine_sigmas(320) == (16.0, 8.0, 4.0, 2.0, 1.0)
    assert coarse_to_fine_sigmas(160) == (8.0, 4.0, 2.0, 1.0)
    assert coarse_to_fine_sigmas(640) == (32.0, 16.0, 8.0, 4.0, 1.0)
    assert coarse_to_fine_sigmas(40) == (2.0, 1.0)
    assert coarse_to_fine_sigmas(20) == (1.0,)  # only the paper's level is left
