"""The ``pyramid`` option: coarse MI levels on images halved with cv2.pyrDown, then a
narrower Gaussian, with the camera scaled to the reduced pixels."""

import sys
from pathlib import Path

import cv2
import mivs
import mivs.sim
import mivs.textures
import numpy as np
import pytest
from conftest import planar_scene, texture
from mivs.coarse_to_fine import PYRAMID_FLOOR, PYRAMID_SIDE, pyramid_halvings
from mivs.information import pyramid_sigma
from mivs.tasks import PAPER_TASKS, TaskConfig, run_task, task_stop

#: Rendered images: relative error of L_MI against central differences (as in test_derivatives).
RENDER_RTOL_GRADIENT = 0.06


@pytest.fixture(scope="module")
def scene():
    cam = mivs.CameraIntrinsics.from_fovy(60, 320, 240)
    return mivs.sim.PlanarScene(mivs.textures.load_texture("coffee"), 2.4, cam), cam, mivs.sim.fronto_parallel_pose(1.0)


@pytest.mark.parametrize(("sigma", "halvings"), [(16.0, 2), (8.0, 1), (4.0, 1), (6.0, 2)])
def test_the_halvings_and_the_gaussian_after_them_blur_as_the_prefilter_does(sigma, halvings):
    """The impulse response's variance, in px of the full image, is sigma^2."""
    size, centre = 257 * 2 ** halvings, 128 * 2 ** halvings  # the centre on a reduced pixel
    img = np.zeros((size, size))
    img[centre, centre] = 1.0
    x = img
    for _ in range(halvings):
        x = cv2.pyrDown(x, borderType=cv2.BORDER_REPLICATE)
    s = pyramid_sigma(sigma, halvings)
    k = 2 * int(np.ceil(4 * s)) + 1
    y = cv2.GaussianBlur(x, (k, k), sigmaX=s, sigmaY=s)
    r = np.arange(y.shape[1]) * 2 ** halvings - centre  # full-image px
    profile = y.sum(axis=0)
    variance = (profile * r ** 2).sum() / profile.sum()
    assert variance == pytest.approx(sigma ** 2, rel=0.02)


def test_too_many_halvings_for_a_prefilter_are_refused():
    assert pyramid_sigma(2.0, 0) == 2.0
    with pytest.raises(ValueError, match="pyramid: 1 halvings blur more than a prefilter of sigma 1.0"):
        pyramid_sigma(1.0, 1)


def test_the_halvings_of_the_ladder():
    assert [pyramid_halvings(s, (240, 320)) for s in (16.0, 8.0, 4.0, 2.0, 1.0)] == [2, 2, 1, 0, 0]
    assert [pyramid_halvings(s, (120, 160)) for s in (8.0, 4.0, 2.0, 1.0)] == [1, 1, 0, 0]
    assert pyramid_halvings(64.0, (2 * PYRAMID_SIDE - 1, 1000)) == 0  # a half would be under PYRAMID_SIDE px
    for s, n in ((8.0, 2), (4.0, 1)):  # the most halvings that leave PYRAMID_FLOOR px
        assert pyramid_sigma(s, n) >= PYRAMID_FLOOR > pyramid_sigma(s, n + 1)
    assert pyramid_halvings(16.0, (256, 320)) == 3  # at 240 rows, a third halving leaves 30 < PYRAMID_SIDE
    assert [pyramid_halvings(s, (240, 320), floor=3.0) for s in (16.0, 8.0, 4.0)] == [2, 1, 0]


@pytest.mark.parametrize("offset", [[0.02, -0.01, 0.02, 2.0, -1.0, 3.0], [-0.04, 0.03, -0.03, -3.0, 2.0, -5.0]])
def test_gradient_of_a_halved_level_matches_finite_differences(camera, desired_pose, offset):
    """The derivatives on the reduced images, with the camera scaled to them, are the
    derivatives of the MI the level computes (a wrong principal point or focal length fails)."""
    scene = planar_scene(texture("camera.png"), camera, blur_texels=4.0)
    servo = mivs.MIServo(scene.render(desired_pose), camera, prefilter_sigma=8.0, pyramid=2, bins=16)
    assert servo.reference.shape == (60, 80)
    pose = mivs.pose_from_offset(desired_pose, offset)

    def mi(d):
        return servo.mutual_information(scene.render(pose @ mivs.expm_twist(d)))

    h = 1e-3
    fd = np.array([(mi(h * e) - mi(-h * e)) / (2 * h) for e in np.eye(6)])
    g = servo.gradient(scene.render(pose))
    assert np.linalg.norm(g - fd) / np.linalg.norm(fd) < RENDER_RTOL_GRADIENT


def test_a_halved_level_is_the_plain_level_of_the_reduced_images(scene):
    """pyramid=1 equals MIServo on images reduced by hand, with K halved, the mask and the
    depth map read at the reduced pixels' centres (pixel (r, c) sits on (2r, 2c))."""
    sc, cam, w_T_cd = scene
    ref, cur = sc.render(w_T_cd), sc.render(mivs.pose_from_offset(w_T_cd, [0.03, 0.02, 0.0, 1.0, 0.0, 2.0]))
    mask = np.ones(ref.shape, bool)
    mask[:, :100] = False
    depth = np.full(ref.shape, 1.0) + np.linspace(0.0, 0.2, ref.shape[1])
    halved = mivs.MIServo(ref, cam, prefilter_sigma=4.0, pyramid=1, mask=mask, depth=depth)
    sigma = pyramid_sigma(4.0, 1)
    small = mivs.CameraIntrinsics(cam.px / 2, cam.py / 2, cam.u0 / 2, cam.v0 / 2)

    def down(img):
        return cv2.pyrDown(np.asarray(img, float), borderType=cv2.BORDER_REPLICATE)

    plain = mivs.MIServo(down(ref), small, prefilter_sigma=sigma, mask=mask[::2, ::2], depth=depth[::2, ::2])
    assert halved.border == plain.border == 7 and halved.pixel_count == plain.pixel_count
    assert np.array_equal(halved.reference, plain.reference)
    assert halved.mutual_information(cur) == plain.mutual_information(down(cur))
    np.testing.assert_array_equal(halved.gradient(cur), plain.gradient(down(cur)))
    np.testing.assert_array_equal(halved.velocity(cur), plain.velocity(down(cur)))


@pytest.mark.parametrize("sigma", [16.0, 8.0, 4.0])
def test_a_halved_level_reads_the_border_of_the_plain_level(scene, sigma):
    """The border is the plain level's in reduced px (rounded up). What lies beyond the image
    then weighs under 0.2 % in every pixel the kernel reads (central differences included):
    the Gaussian's tails beyond its 3 sigma, which the plain level truncates."""
    sc, cam, w_T_cd = scene
    n = pyramid_halvings(sigma, (240, 320))
    halved = mivs.MIServo(sc.render(w_T_cd), cam, prefilter_sigma=sigma, pyramid=n)
    plain = mivs.MIServo(sc.render(w_T_cd), cam, prefilter_sigma=sigma)
    step, k, pad = 2 ** n, halved.border - 1, 100
    assert n > 0 and halved.border == -(-(plain.border - 1) // step) + 1
    beyond = np.full((240 + 2 * pad, 320 + 2 * pad), 255.0)
    beyond[pad:-pad, pad:-pad] = 0.0  # 255 beyond the image, 0 on it
    weight = halved._filter(beyond)[pad // step:(pad + 240) // step, pad // step:(pad + 320) // step] / 255.0
    assert 0.0 < weight[k:-k, k:-k].max() < 0.002
    assert weight[k - 2:-(k - 2), k - 2:-(k - 2)].max() > weight[k:-k, k:-k].max()  # the border is tight


def test_bad_pyramids_are_refused(scene):
    sc, cam, w_T_cd = scene
    ref = sc.render(w_T_cd)
    for kw, match in (({"pyramid": -1}, "pyramid: expected an integer >= 0"),
                      ({"pyramid": True}, "pyramid: expected an integer >= 0"),
                      ({"pyramid": 1, "prefilter": False}, "pyramid: the halvings are part of the prefilter"),
                      ({"pyramid": 1}, "pyramid: 1 halvings blur more")):
        with pytest.raises(ValueError, match=match):
            mivs.MIServo(ref, cam, **kw)
    with pytest.raises(ValueError, match="needs at least 24x24 pixels"):
        mivs.MIServo(ref[:20, :40], cam, prefilter_sigma=8.0, pyramid=3)
    halved = mivs.MIServo(ref, cam, prefilter_sigma=8.0, pyramid=2)
    with pytest.raises(ValueError, match=r"image: shape \(240, 319\) differs from the reference's \(240, 320\)"):
        halved.velocity(ref[:, 1:])
    for kw, match in (({"pyramid": "yes"}, "pyramid: expected True or False"),
                      ({"pyramid": True, "pyramid_floor": 0.0}, "pyramid_floor")):
        with pytest.raises(ValueError, match=match):
            mivs.CoarseToFineServo(ref, cam, **kw)


def test_the_ladder_with_a_pyramid(scene):
    sc, cam, w_T_cd = scene
    ref = sc.render(w_T_cd)
    assert [lv.pyramid for lv in mivs.CoarseToFineServo(ref, cam).levels] == [0, 0, 0, 0, 0]
    law = mivs.CoarseToFineServo(ref, cam, pyramid=True)
    assert [lv.pyramid for lv in law.levels] == [2, 2, 1, 0, 0]
    assert law.sigmas == (16.0, 8.0, 4.0, 2.0, 1.0)
    v = law.velocity(ref)  # at the desired image: straight to the last level, which stays still
    assert law.at_finest_level and np.linalg.norm(v) < 1e-9


def test_mi_with_a_pyramid_converges_on_the_nominal_task():
    s = run_task(TaskConfig(method="mi", renderer="planar", start=PAPER_TASKS["nominal"],
                            stop=task_stop(max_iter=300), law_options={"pyramid": True})).summary.to_dict()
    assert s["converged"] and s["final_error_t_m"] < 1e-4 and s["final_error_r_deg"] < 0.01, s["reason"]
    assert len(s["events"]["switch_iterations"]) == 4


def test_law_options_check_the_pyramid_flag():
    from mivs import laws
    with pytest.raises(ValueError, match="pyramid: expected True or False"):
        laws.check_options(laws.get("mi"), {"pyramid": "on"})
    laws.check_options(laws.get("mi"), {"pyramid": True})
    with pytest.raises(ValueError, match="pyramid: the MI law as printed, or across modalities, is one MIServo level"):
        laws.check_options(laws.get("mi"), {"pyramid": True}, single_level=True)
    laws.check_options(laws.get("mi"), {"pyramid": 1}, single_level=True)  # MIServo's count


def test_the_pyramid_benchmark_prints_a_row_per_coarse_level(capsys):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_pyramid

    assert bench_pyramid.main(["--sizes", "160x120", "--calls", "1", "--rounds", "1"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| 160x120")]
    assert [r.split("|")[3].strip() for r in rows] == ["1", "1", "0", ""]  # three coarse levels, construction
