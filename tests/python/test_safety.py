"""The servo loop's guards: saturation, workspace, non-finite values; and a soak test."""

import json
from types import SimpleNamespace

import cv2
import mivs
import numpy as np
import pytest
from mivs.plots import plot_history
from mivs.report import history
from mivs.servo import Safety, StopRule, servo_loop
from mivs.sim import PlanarScene, fronto_parallel_pose
from mivs.textures import load_texture

DESIRED = fronto_parallel_pose(1.0)
START = mivs.pose_from_offset(DESIRED, [0.03, -0.02, 0.02, 2, -2, 3])


class ConstantLaw:
    def __init__(self, v):
        self.v = np.asarray(v, dtype=float)

    def velocity(self, image):
        return self.v


def _run(law, **kw):
    stop = StopRule(max_iter=kw.pop("max_iter", 50), tol_t=0, tol_r=0, stall_window=kw.pop("stop_window", 0))
    return servo_loop(lambda pose: np.zeros((4, 4)), law, START, DESIRED, stop=stop, **kw)


def test_saturation_scales_the_whole_twist():
    s = Safety(max_linear=0.1, max_angular=0.2)
    v = np.array([0.3, 0.0, 0.4, 0.0, 0.1, 0.0])
    out, hit = s.saturate(v)
    assert hit
    assert np.linalg.norm(out[:3]) == pytest.approx(0.1)
    np.testing.assert_allclose(out / np.linalg.norm(out), v / np.linalg.norm(v))
    small, hit = s.saturate(0.01 * v)
    assert not hit and np.array_equal(small, 0.01 * v)
    with pytest.raises(ValueError, match="max_linear"):
        Safety(max_linear=0.0)


def test_saturated_motion_stays_within_the_limits():
    res = _run(ConstantLaw([5.0, 0, 0, 0, 0, 3.0]), dt=0.1, safety=Safety(max_linear=0.2, max_angular=0.5))
    steps = np.linalg.norm(np.diff([p[:3, 3] for p in res.poses], axis=0), axis=1)
    assert steps.max() <= 0.2 * 0.1 + 1e-12
    assert res.events["saturated_iterations"] == res.iterations


def test_leaving_the_workspace_stops_the_task():
    res = _run(ConstantLaw([0, 0, -1.0, 0, 0, 0]), dt=0.1, safety=Safety(workspace=((-1, 1), (-1, 1), (0.1, 1.5))))
    assert not res.converged and res.reason == "left the workspace"
    assert res.poses[-1][2, 3] > 1.5


@pytest.mark.parametrize(("law", "cost", "reason"), [
    (ConstantLaw([np.nan, 0, 0, 0, 0, 0]), None, "non-finite velocity"),
    (ConstantLaw([0.0] * 6), lambda image: float("nan"), "non-finite cost"),
    (ConstantLaw([1e308, 1e308, 0, 0, 0, 0]), None, "non-finite pose"),
])
def test_non_finite_values_stop_the_task_with_a_reason(law, cost, reason, tmp_path):
    res = _run(law, cost=cost, dt=10.0)
    assert not res.converged and res.reason == reason
    assert all(np.isfinite(p).all() for p in res.poses)
    # result.json's history stays JSON (no NaN), and errors.png draws the null cost
    outcome = SimpleNamespace(result=res, w_T_cd=DESIRED, config=SimpleNamespace(dt=10.0))
    h = json.loads(json.dumps(history(outcome), allow_nan=False))
    assert h["cost"] == ([None] if cost is not None else [])
    if cost is not None:
        assert plot_history(h, "a law", tmp_path / "errors.png").stat().st_size > 0


@pytest.mark.parametrize("v", [np.zeros(5), np.zeros(7), np.zeros((2, 3)), 3.0])
def test_a_law_that_returns_no_twist_is_named(v):  # a user's law: a reshape or an IndexError from inside
    with pytest.raises(ValueError, match=r"law: velocity\(image\) must return \(vx, vy, vz, wx, wy, wz\), got shape"):
        _run(ConstantLaw(v))


def _rss_mib():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


@pytest.mark.soak
def test_soak_10000_planar_iterations_do_not_grow_memory():
    """Ten tasks of 1000 iterations (render, kernel, move): the resident set after the
    second task and after the last stay within a few MiB."""
    camera = mivs.CameraIntrinsics.from_fovy(60, 320, 240)
    scene = PlanarScene(load_texture("coffee"), 2.4, camera)
    servo = mivs.MIServo(scene.render(DESIRED), camera, gain=1.0)
    rss = []
    for _ in range(10):
        res = servo_loop(scene.render, servo, START, DESIRED, stop=StopRule(max_iter=1000, tol_t=0, tol_r=0),
                         cost=servo.mutual_information)
        assert res.iterations == 1000 and res.errors_t[-1] < 1e-3
        rss.append(_rss_mib())
    print(f"RSS after each task (MiB): {', '.join(f'{r:.1f}' for r in rss)}")
    assert rss[-1] - rss[1] < 4.0


def test_results_do_not_depend_on_opencv_threads():
    """The prefilter (OpenCV) with 1 and 2 threads, then the whole velocity: bit-identical."""
    import cv2

    camera = mivs.CameraIntrinsics.from_fovy(60, 320, 240)
    scene = PlanarScene(load_texture("coffee"), 2.4, camera)
    ref, img = scene.render(DESIRED), scene.render(START)
    before = cv2.getNumThreads()
    try:
        out = []
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            servo = mivs.MIServo(ref, camera)
            out.append((servo.velocity(img), servo.hessian_at_desired, mivs.prefilter(img)))
    finally:
        cv2.setNumThreads(before)
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("renderer", ["planar", pytest.param("mujoco", marks=pytest.mark.sim)])
def test_a_task_run_twice_gives_identical_numbers(renderer):
    from mivs.tasks import PAPER_TASKS, TaskConfig, run_task, task_stop

    keys = ("iterations", "final_error_t_m", "final_error_r_deg", "path_length_m", "geodesic_integral_m2", "reason")
    cfg = TaskConfig(renderer=renderer, start=PAPER_TASKS["nominal"], stop=task_stop(max_iter=40))
    runs = [run_task(cfg).summary.to_dict() for _ in range(2)]
    assert [r[k] for k in keys for r in runs[:1]] == [r[k] for k in keys for r in runs[1:]]


class TowardGoal:
    """Moves a tenth of the way to the desired pose each iteration (ideal law)."""

    def __init__(self, goal):
        self.goal = goal
        self.pose = START

    def velocity(self, image):
        c_T_goal = np.linalg.inv(self.pose) @ self.goal
        return 0.1 * np.concatenate([c_T_goal[:3, 3], cv2.Rodrigues(c_T_goal[:3, :3])[0].ravel()])


def test_a_stalled_task_stops_after_the_window():
    res = _run(ConstantLaw([0.0] * 6), stop_window=10)
    assert not res.converged and res.reason.startswith("stalled")
    assert res.iterations == 10  # no progress from the initial pose over 10 iterations
    res = _run(ConstantLaw([0.0] * 6), stop_window=0)
    assert res.reason == "iteration limit" and res.iterations == 50


def test_the_stall_rule_leaves_converging_tasks_alone():
    law = TowardGoal(DESIRED)

    def move(pose, v, dt):
        law.pose = pose @ mivs.expm_twist(v * dt)
        return law.pose

    res = servo_loop(lambda pose: np.zeros((4, 4)), law, START, DESIRED, move=move,
                     stop=StopRule(max_iter=60, tol_t=0, tol_r=0, stall_window=10, stall_progress=0.5))
    assert res.reason == "iteration limit"
    assert res.errors_t[-1] < 0.01 * res.errors_t[0]


def test_a_run_within_tolerance_at_the_iteration_limit_says_so():
    law = TowardGoal(DESIRED)

    def move(pose, v, dt):
        law.pose = pose @ mivs.expm_twist(v * dt)
        return law.pose

    e0 = mivs.pose_error(START, DESIRED)
    loose = StopRule(max_iter=60, tol_t=0.01 * e0[0], tol_r=0.01 * e0[1] + 1e-9, stall_window=0,
                     stop_on_success=False)
    res = servo_loop(lambda pose: np.zeros((4, 4)), law, START, DESIRED, move=move, stop=loose)
    assert res.converged and res.reason == "within tolerance at the iteration limit"
    law.pose = START
    strict = StopRule(max_iter=60, tol_t=1e-9, tol_r=1e-9, stall_window=0)
    res = servo_loop(lambda pose: np.zeros((4, 4)), law, START, DESIRED, move=move, stop=strict)
    assert not res.converged and res.reason == "iteration limit"


@pytest.mark.parametrize(("kw", "match"), [({"stall_window": -1}, "stall_window"),
                                           ({"stall_window": 2.5}, "stall_window: expected a whole number"),
                                           ({"stall_window": "50"}, "stall_window: expected a whole number"),
                                           ({"max_error_t": float("nan")}, "max_error_t: expected a value > 0"),
                                           ({"max_error_t": 0.0}, "max_error_t: expected a value > 0"),
                                           ({"stall_progress": 1.0}, "stall_progress"),
                                           ({"patience": 0}, "patience: expected a positive integer, got 0"),
                                           ({"patience": 2.5}, "patience: expected a positive integer"),
                                           ({"max_iter": float("nan")}, "max_iter: expected a positive integer"),
                                           ({"max_iter": "300"}, "max_iter: expected a positive integer")])
def test_bad_stop_rules_are_refused(kw, match):  # patience 0 ended every run "at rest" at iteration 1
    with pytest.raises(ValueError, match=match):
        StopRule(**kw)


@pytest.mark.parametrize("workspace", [((1, 0), (0, 1), (0, 1)), ((0, 1), (0, 1)), "abc",
                                       ((0, 1), (0, 1), (0, float("nan")))])
def test_a_bad_workspace_is_refused(workspace):  # an inverted box stopped every run; two ranges left z unchecked
    with pytest.raises(ValueError, match=r"workspace: expected \(\(xmin, xmax\), \(ymin, ymax\), \(zmin, zmax\)\)"):
        Safety(workspace=workspace)
    assert Safety(workspace=((-np.inf, np.inf), (-1, 1), (0.1, 2))).inside([5.0, 0.0, 1.0])


@pytest.mark.parametrize(("kw", "match"), [({"dt": 0.0}, "dt: expected a finite value > 0"),
                                           ({"dt": float("nan")}, "dt: expected a finite value > 0"),
                                           ({"stop": "fast"}, "stop: expected a StopRule"),
                                           ({"safety": 3}, "safety: expected a Safety")])
def test_bad_loop_settings_are_refused_before_the_first_image(kw, match):
    with pytest.raises(ValueError, match=match):
        servo_loop(lambda pose: np.zeros((4, 4)), ConstantLaw([0.0] * 6), START, DESIRED, **kw)


def test_a_law_without_velocity_is_refused():
    with pytest.raises(ValueError, match="law: expected an object with velocity"):
        servo_loop(lambda pose: np.zeros((4, 4)), None, START, DESIRED)


@pytest.mark.parametrize("name", ["move", "cost", "check", "progress"])
def test_a_loop_callback_that_is_not_a_function_is_refused(name):
    with pytest.raises(ValueError, match=f"{name}: expected a function, got 3"):
        servo_loop(lambda pose: np.zeros((4, 4)), ConstantLaw([0.0] * 6), START, DESIRED, **{name: 3})
    with pytest.raises(ValueError, match="render: expected a function, got 'render'"):
        servo_loop("render", ConstantLaw([0.0] * 6), START, DESIRED)


def test_a_bad_start_or_desired_pose_is_refused():
    with pytest.raises(ValueError, match="w_T_c0: expected a finite 4x4 pose"):
        servo_loop(lambda pose: np.zeros((4, 4)), ConstantLaw([0.0] * 6), np.full((4, 4), np.nan), DESIRED)
    with pytest.raises(ValueError, match=r"w_T_cd: expected a 4x4 pose, got shape \(3, 3\)"):
        servo_loop(lambda pose: np.zeros((4, 4)), ConstantLaw([0.0] * 6), START, np.eye(3))
