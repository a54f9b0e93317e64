"""Closed loops on the planar renderer: eq. (21), its debiased form, SSD, eq. (22)."""

import cv2
import mivs
import numpy as np
import pytest
from conftest import planar_scene, texture
from mivs.servo import StopRule, servo_loop, trajectory_metrics

#: About 5 cm and 5 degrees from the desired pose (camera frame, m and deg).
START = [0.04, -0.03, 0.02, 3.0, -2.0, 4.0]
ACCURATE = StopRule(max_iter=300, tol_t=1e-4, tol_r=0.01)


@pytest.fixture(scope="module")
def scene(camera):
    return planar_scene(texture("camera.png"), camera)


def _run(scene, law, desired_pose, stop=ACCURATE, start=START):
    return servo_loop(scene.render, law, mivs.pose_from_offset(desired_pose, start), desired_pose, stop=stop)


def test_eq21_converges_to_the_maximum_of_mi(scene, camera, desired_pose):
    """The paper's law stops where L_MI = 0, which is not exactly the desired pose:
    the final offset is the one predicted from the desired image alone,
    -H*^-1 L_MI(I*), to first order."""
    servo = mivs.MIServo(scene.render(desired_pose), camera)
    res = _run(scene, servo, desired_pose, stop=StopRule(max_iter=150, tol_t=0, tol_r=0))
    et0, er0 = res.initial_error
    assert et0 > 0.05 and er0 > 5.0
    cd_T_c = np.linalg.inv(desired_pose) @ res.poses[-1]
    offset = np.concatenate([cd_T_c[:3, 3], cv2.Rodrigues(cd_T_c[:3, :3])[0].ravel()])
    predicted = servo.velocity(scene.render(desired_pose))  # -H*^-1 L_MI(I*)
    assert res.errors_t[-1] < 2e-3 and res.errors_r[-1] < 0.1
    # compared in the metric of -H*, which weighs each direction by how much it changes
    # MI (a y translation and an x rotation that cancel barely do, and settle slowly)
    metric = -servo.hessian_at_desired
    miss = offset - predicted
    assert miss @ metric @ miss < 0.2**2 * (predicted @ metric @ predicted)
    assert np.linalg.norm(res.velocities[-1]) < 1e-4  # at rest: under 0.1 mm per step


def test_debiased_eq21_converges_accurately(scene, camera, desired_pose):
    servo = mivs.MIServo(scene.render(desired_pose), camera, debias=True)
    res = _run(scene, servo, desired_pose)
    assert res.converged, res.reason
    et, er = res.final_error
    assert et < 1e-4 and er < 0.01


def test_photometric_law_converges_accurately(scene, camera, desired_pose):
    servo = mivs.PhotometricServo(scene.render(desired_pose), camera)
    res = _run(scene, servo, desired_pose)
    assert res.converged, res.reason
    assert res.iterations < 150


def test_newton_with_the_eq22_hessian_moves_away(scene, camera, desired_pose):
    """Appendix: the positive eq. (22) Hessian turns Newton's step into descent of MI,
    while eq. (21) from the same start converges."""
    ref = scene.render(desired_pose)
    start = [0.01, -0.01, 0.0, 0.5, -0.5, 1.0]
    stop = StopRule(max_iter=60, tol_t=2e-3, tol_r=0.1)
    good = _run(scene, mivs.MIServo(ref, camera), desired_pose, stop=stop, start=start)
    bad = _run(scene, mivs.MIServo(ref, camera, hessian="approx"), desired_pose, stop=stop, start=start)
    assert good.converged
    assert not bad.converged
    assert bad.final_error[0] > bad.initial_error[0]


def test_trajectory_metrics_on_known_paths():
    goal = np.zeros(3)
    straight = np.linspace([1.0, 0, 0], goal, 11)
    assert trajectory_metrics(straight, goal) == pytest.approx((1.0, 0.0))
    # out along y by 0.5 then to the goal: an isoceles triangle over the segment
    bent = np.array([[1.0, 0, 0], [0.5, 0.5, 0], [0.0, 0, 0]])
    length, integral = trajectory_metrics(bent, goal)
    assert length == pytest.approx(2 * np.sqrt(0.5))
    assert integral == pytest.approx(2 * 0.25 * np.sqrt(0.5))


def test_the_mi_of_the_last_velocity_image_is_reused_only_for_the_same_values(scene, camera, desired_pose):
    """MIServo keeps the MI of the image of its last velocity call (a servo loop asks
    for both); an array changed in place afterwards is recomputed, not mistaken for it."""
    ref = scene.render(desired_pose)
    img = scene.render(mivs.pose_from_offset(desired_pose, START))
    servo, fresh = mivs.MIServo(ref, camera), mivs.MIServo(ref, camera)
    servo.velocity(img)
    assert servo.mutual_information(img) == fresh.mutual_information(img)
    changed = img.copy()
    servo.velocity(changed)
    changed[40:80, 40:80] = 0.0
    assert servo.mutual_information(changed) == fresh.mutual_information(changed)
    assert servo.mutual_information(changed) != fresh.mutual_information(img)


def test_the_reused_buffers_keep_only_the_last_image(scene, camera, desired_pose):
    """The servo reuses its buffers from call to call: after a velocity call on another
    image, or on the same values in another dtype or with another memory layout, every
    result equals that of a fresh servo."""
    ref = scene.render(desired_pose)
    a = scene.render(mivs.pose_from_offset(desired_pose, START))
    b = scene.render(mivs.pose_from_offset(desired_pose, [-0.02, 0.01, 0.0, 1.0, 2.0, -1.0]))
    servo = mivs.MIServo(ref, camera)
    fresh = {name: mivs.MIServo(ref, camera) for name in ("a", "b", "a8", "b8")}
    a8, b8 = np.round(a).astype(np.uint8), np.round(b).astype(np.uint8)
    for _ in range(2):
        np.testing.assert_array_equal(servo.velocity(a), fresh["a"].velocity(a))
        assert servo.mutual_information(a) == fresh["a"].mutual_information(a)
        np.testing.assert_array_equal(servo.velocity(b8), fresh["b8"].velocity(b8))
        assert servo.mutual_information(b8.astype(np.float64)) == fresh["b8"].mutual_information(b8)
        assert servo.mutual_information(a8) == fresh["a8"].mutual_information(a8)
        np.testing.assert_array_equal(servo.gradient(np.asfortranarray(b)), fresh["b"].gradient(b))
        assert servo.mutual_information(b) == fresh["b"].mutual_information(b)
    with pytest.raises(ValueError, match="image"):
        servo.velocity(np.full_like(a, np.nan))
    assert servo.mutual_information(a) == fresh["a"].mutual_information(a)


def test_one_servo_shared_by_threads_gives_the_sequential_results(scene, camera, desired_pose):
    """Calls on one servo from several threads run one at a time on its buffers: each
    result equals the one computed alone."""
    from concurrent.futures import ThreadPoolExecutor

    ref = scene.render(desired_pose)
    images = [scene.render(mivs.pose_from_offset(desired_pose, [0.01 * i, -0.01, 0.0, 0.5 * i, 1.0, 0.0]))
              for i in range(4)]
    alone = mivs.MIServo(ref, camera)
    expected = [(alone.velocity(im), alone.mutual_information(im)) for im in images]
    shared = mivs.MIServo(ref, camera)

    def work(i):
        out = []
        for r in range(12):
            k = (i + r) % len(images)
            out.append((k, shared.velocity(images[k]), shared.mutual_information(images[k])))
        return out

    with ThreadPoolExecutor(max_workers=4) as pool:
        results = [x for chunk in pool.map(work, range(4)) for x in chunk]
    for k, v, mi in results:
        np.testing.assert_array_equal(v, expected[k][0])
        assert mi == expected[k][1]
