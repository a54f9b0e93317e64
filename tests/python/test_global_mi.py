"""mi-global: the batched warped MI of the C++ kernel, the candidate geometry and the global search."""

import math
from dataclasses import replace

import numpy as np
import pytest
import reference_mi as ref_mi
from conftest import smooth_random_image, texture
from mivs import _core
from mivs.camera import CameraIntrinsics
from mivs.geometry import pose_error, pose_from_offset
from mivs.global_mi import GlobalMIServo, GlobalSearch, candidate_pose, candidate_poses, parameters_of, plane_homography
from mivs.reach import REACH_STARTS, run_case
from mivs.sim.planar import PlanarScene, fronto_parallel_pose
from mivs.tasks import TaskConfig, check_task, run_task, task_stop
from mivs.textures import load_texture

#: The first SIFT-less start of benchmarks/multimodal.py (seed 0): 0.127 m, 21.9 deg away.
MULTIMODAL_START = (0.02404814678348298, -0.025267410775340747, 0.12249225180227198, -8.055030511684505,
                    5.437419695999878, 19.608662874967198)


def _bilinear(image, x, y):
    h, w = image.shape
    c = np.minimum(np.floor(x).astype(int), max(w - 2, 0))
    r = np.minimum(np.floor(y).astype(int), max(h - 2, 0))
    a, b = x - c, y - r
    c1, r1 = np.minimum(c + 1, w - 1), np.minimum(r + 1, h - 1)
    top = (1 - a) * image[r, c] + a * image[r, c1]
    return (1 - b) * top + b * ((1 - a) * image[r1, c] + a * image[r1, c1])


def _entropy(p):
    p = p[p > 0]
    return float(-np.sum(p * np.log(p)))


def _oracle(image, reference, h):
    """Warped MI, overlap and entropies from the NumPy transcription of eqs. (6), (10), (13)."""
    rows, cols = reference.shape
    v, u = np.mgrid[0:rows, 0:cols].astype(float)
    p = np.einsum("ij,jrc->irc", h, np.stack([u, v, np.ones_like(u)]))
    z = p[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = p[0] / z, p[1] / z
    keep = (z > 0) & (x >= 0) & (x <= image.shape[1] - 1) & (y >= 0) & (y <= image.shape[0] - 1)
    if not keep.any():
        return 0.0, 0.0, 0.0, 0.0
    warped = _bilinear(image, x[keep], y[keep])
    p = ref_mi.joint_histogram(warped, reference[keep], 8)
    return (ref_mi.mutual_information(warped, reference[keep], bins=8), keep.mean(), _entropy(p.sum(1)),
            _entropy(p.sum(0)))


@pytest.fixture
def pair(rng):
    image = smooth_random_image(rng, (60, 80), sigma=2.0)
    return image, image[10:40, 20:60].copy()


def _homographies(rng, n):
    hs = np.tile(np.eye(3), (n, 1, 1))
    hs[:, :2, 2] += rng.uniform(-30, 50, (n, 2))
    hs[:, :2, :2] += rng.normal(0, 0.2, (n, 2, 2))
    hs[:, 2, :2] = rng.normal(0, 2e-3, (n, 2))
    return hs


def test_warped_mi_equals_the_numpy_oracle(rng, pair):
    image, reference = pair
    hs = _homographies(rng, 12)
    hs[0] = np.array([[1, 0, 20], [0, 1, 10], [0, 0, 1.0]])  # the crop itself: full overlap
    mi, overlap, h_img, h_ref = _core.warped_mutual_information(image, reference, hs)
    for i, h in enumerate(hs):
        want = _oracle(image, reference, h)
        assert overlap[i] == pytest.approx(want[1], abs=1e-12)
        assert mi[i] == pytest.approx(want[0], rel=1e-10, abs=1e-12)
        assert h_img[i] == pytest.approx(want[2], rel=1e-10) and h_ref[i] == pytest.approx(want[3], rel=1e-10)
    assert 0.0 < overlap[1:].min() < 1.0  # partial overlaps are among the cases
    assert overlap[0] == 1.0 and mi[0] == pytest.approx(ref_mi.mutual_information(reference, reference), rel=1e-10)


def test_the_batch_equals_single_calls_exactly(rng, pair):
    image, reference = pair
    hs = _homographies(rng, 40)
    batch = _core.warped_mutual_information(image, reference, hs, bins=6)
    for i in (0, 7, 39):
        one = _core.warped_mutual_information(image, reference, hs[i:i + 1], bins=6)
        assert all(o[0] == b[i] for o, b in zip(one, batch, strict=True))
    # the order of the candidates changes nothing
    perm = rng.permutation(40)
    permuted = _core.warped_mutual_information(image, reference, hs[perm], bins=6)
    assert all(np.array_equal(p, b[perm]) for p, b in zip(permuted, batch, strict=True))


@pytest.mark.parametrize("path", [p for p in _core.SUPPORTED if p != "portable"])
def test_warped_mi_equals_the_portable_path(rng, pair, path):
    image, reference = pair
    hs = _homographies(rng, 20)
    fast = _core.load(path).warped_mutual_information(image, reference, hs)
    slow = _core.load("portable").warped_mutual_information(image, reference, hs)
    for f, s in zip(fast, slow, strict=True):
        np.testing.assert_allclose(f, s, rtol=1e-12, atol=1e-15)


def test_warped_mi_leaves_out_what_falls_outside_or_behind(pair):
    image, reference = pair
    away = np.array([[[1, 0, 1000], [0, 1, 0], [0, 0, 1.0]], [[1, 0, 0], [0, 1, 0], [0, 0, -1.0]]])
    for out in _core.warped_mutual_information(image, reference, away):
        assert np.array_equal(out, [0.0, 0.0])
    for out in _core.warped_mutual_information(image, reference, np.zeros((0, 3, 3))):
        assert out.shape == (0,)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros((3, 3)),), "homographies: expected an \\(n, 3, 3\\) array"),
        ((np.full((1, 3, 3), np.nan),), "homographies: candidate 0 is not finite"),
    ],
)
def test_bad_homographies_are_refused(pair, args, match):
    image, reference = pair
    with pytest.raises(ValueError, match=match):
        _core.warped_mutual_information(image, reference, *args)


def test_bad_images_and_bins_are_refused(pair):
    image, reference = pair
    h = np.eye(3)[None]
    with pytest.raises(ValueError, match="image"):
        _core.warped_mutual_information(np.full_like(image, 300.0), reference, h)
    with pytest.raises(ValueError, match="reference"):
        _core.warped_mutual_information(image, np.full_like(reference, np.nan), h)
    with pytest.raises(ValueError, match="bins"):
        _core.warped_mutual_information(image, reference, h, bins=3)


def test_candidate_parameters_round_trip(rng):
    depth = 1.2
    for _ in range(20):
        p = np.array([*rng.uniform(-0.5, 0.5, 2), math.log(rng.uniform(0.5, 3.0)), *rng.uniform(-1.0, 1.0, 2),
                      rng.uniform(-3.0, 3.0)])
        if math.hypot(p[3], p[4]) > 1.3:
            continue
        t = candidate_pose(p, depth)
        np.testing.assert_allclose(candidate_poses(p[None], depth)[0], t, atol=1e-12)
        np.testing.assert_allclose(parameters_of(t, depth), p, atol=1e-9)


def test_the_plane_homography_maps_the_plane_as_the_renderer_does():
    """A point of the plane seen in the desired view lands where the current camera sees it."""
    camera = CameraIntrinsics.from_fovy(60.0, 320, 240)
    depth = 1.1
    w_T_cd = fronto_parallel_pose(depth)
    w_T_c = pose_from_offset(w_T_cd, (0.2, -0.1, 0.3, 10.0, -5.0, 20.0))
    cd_T_c = np.linalg.inv(w_T_cd) @ w_T_c
    h = plane_homography(cd_T_c[None], depth, camera.K, camera.K)[0]
    u, v = 50.0, 200.0
    x_d = depth * np.linalg.inv(camera.K) @ [u, v, 1.0]  # on the plane z = depth of the desired frame
    x_c = np.linalg.inv(cd_T_c) @ np.append(x_d, 1.0)
    want = camera.K @ (x_c[:3] / x_c[2])
    got = h @ [u, v, 1.0]
    np.testing.assert_allclose(got[:2] / got[2], want[:2], atol=1e-9)


@pytest.mark.parametrize("offset", [(0.25, -0.15, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0, 40.0),
                                    (0.0, 0.0, -0.5, 0.0, 0.0, 0.0), (0.1, 0.05, 0.3, 0.0, 0.0, -25.0)])
def test_the_global_search_finds_a_shift_a_turn_and_a_scale(offset):
    """Pure shifts, turns about the optical axis and zooms of a textured plane, recovered
    within one cell of the candidate grid (its finest steps: 15 deg of roll, a factor
    1.4 in distance) before the refinement, and closely after it."""
    camera = CameraIntrinsics.from_fovy(60.0, 320, 240)
    depth = 1.0
    scene = PlanarScene(texture("gravel.png"), 2.4, camera)
    w_T_cd = fronto_parallel_pose(depth)
    w_T_c = pose_from_offset(w_T_cd, offset)
    law = GlobalMIServo(scene.render(w_T_cd), camera, depth=depth)
    estimate = law.register(scene.render(w_T_c))
    et, er = pose_error(estimate, np.linalg.inv(w_T_cd) @ w_T_c)
    assert et < 0.02 and er < 1.0, (et, er)
    assert law.evaluations > 10_000  # the grid was searched, not just a local step


def test_mi_times_overlap_registers_a_multimodal_view_that_sqrt_overlap_turns_upside_down():
    """Case 17 of benchmarks/multimodal.py (seed 0; 0.43 m farther, nearly no turn): scored by
    MI x overlap the search registers it; by MI x sqrt(overlap), which rewards seeing less
    of the reference (docs/math.md), it lands on a view turned by more than 150 deg."""
    camera = CameraIntrinsics.from_fovy(60.0, 320, 240)
    w_T_cd = fronto_parallel_pose(1.0)
    start = (-0.17782516699925813, -0.16439388844618869, -0.4301745563602498, 1.600268200815152,
             -0.945656048698714, 0.32424632045520957)
    w_T_c = pose_from_offset(w_T_cd, start)
    reference = PlanarScene(load_texture("map_mediterranean"), 2.4, camera).render(w_T_cd)
    image = PlanarScene(load_texture("satellite_mediterranean"), 2.4, camera).render(w_T_c)
    truth = np.linalg.inv(w_T_cd) @ w_T_c
    ours = pose_error(GlobalMIServo(reference, camera).register(image), truth)
    assert ours[0] < 0.05 and ours[1] < 3.0, ours
    earlier = GlobalSearch(objective="mi*sqrt(overlap)", keeps=(256, 32, 8, 2))
    theirs = pose_error(GlobalMIServo(reference, camera, search=earlier).register(image), truth)
    assert theirs[1] > 150.0, theirs


# -- the closed loop -------------------------------------------------------------------------------

def test_a_reach_case_mi_fails_converges_with_mi_global():
    """The 50 %-overlap start of the reach benchmark on coffee: `mi` leaves the workspace
    (docs/results.md), `mi-global` registers the view first and converges."""
    coffee = texture("coffee")
    start = REACH_STARTS["overlap 50%"]
    mi = run_case(coffee, start, "mi", max_iter=300)
    ours = run_case(coffee, start, "mi-global", max_iter=300)
    assert not mi["converged"], mi["mode"]
    assert ours["converged"] and ours["strict"], ours["mode"]
    assert ours["events"]["switch_iteration"] < 100  # the approach hands over to eq. (21)


def test_a_multimodal_task_sift_fails_converges_with_mi_global():
    """The map as the reference, the satellite image as the scene (the first start of
    benchmarks/multimodal.py): SIFT finds no match at the start, `mi-global` converges."""
    start = MULTIMODAL_START
    cfg = TaskConfig(method="sift", renderer="planar", texture="satellite_mediterranean",
                     reference_texture="map_mediterranean", start=start, stop=task_stop(max_iter=300))
    sift = run_task(cfg).summary.to_dict()
    assert not sift["converged"] and "too few SIFT matches" in sift["reason"], sift["reason"]
    cfg.method = "mi-global"
    ours = run_task(cfg).summary.to_dict()
    assert ours["converged"], ours["reason"]
    assert ours["initial_error_t_m"] > 0.1 and ours["initial_error_r_deg"] > 20.0


def test_the_reference_texture_renders_the_desired_image():
    cfg = TaskConfig(renderer="planar", texture="satellite_mediterranean", reference_texture="map_mediterranean")
    camera = CameraIntrinsics.from_fovy(cfg.fovy, *cfg.size)
    scene = PlanarScene(load_texture("map_mediterranean"), cfg.width_m, camera, cfg.size)
    want = scene.render(fronto_parallel_pose(cfg.distance))
    out = run_task(replace(cfg, stop=task_stop(max_iter=1), method="ssd"))
    np.testing.assert_array_equal(out.desired, want)
    assert out.summary.to_dict()["config"]["reference_texture"] == "map_mediterranean"
    with pytest.raises(ValueError, match="reference_texture: no such file"):
        check_task(TaskConfig(reference_texture="no/such/map.png"))


@pytest.mark.parametrize(("options", "match"), [({"objective": "ssd"}, "objective"), ({"bins": 2}, "bins"),
                                                ({"roll_step": 0.0}, "roll_step"), ({"distances": ()}, "distances"),
                                                ({"keeps": (8, 16, 4, 2)}, "keeps"), ({"keeps": (8, 4)}, "keeps"),
                                                ({"keeps": (8, 4, 2, 0)}, "keeps"), ({"keeps": 256}, "keeps"),
                                                ({"distances": (1.0, "a")}, "distances"),
                                                ({"coarse_width": 0}, "coarse_width: expected a positive integer"),
                                                ({"view_points": 2.5}, "view_points: expected a positive integer"),
                                                ({"min_overlap": 1.5}, "min_overlap: expected a fraction in"),
                                                ({"min_overlap": float("nan")}, "min_overlap")])
def test_bad_search_options_are_refused(options, match):
    with pytest.raises(ValueError, match=match):
        GlobalSearch(**options)


@pytest.mark.parametrize(("options", "match"), [({"track_width": 0}, "track_width: expected a positive integer"),
                                                ({"search": {"bins": 16}}, "search: expected a GlobalSearch")])
def test_bad_law_options_are_refused(pair, options, match):
    _, reference = pair
    with pytest.raises(ValueError, match=match):
        GlobalMIServo(reference, CameraIntrinsics.from_fovy(60.0, *reference.shape[::-1]), **options)
