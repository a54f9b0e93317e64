"""Bad input: a ValueError (or TypeError) that names the argument, never a crash."""

import mivs
import mivs.global_search
import mivs.navigation
import mivs.sim
import mivs.sweep
import mivs.tasks
import numpy as np
import pytest
from conftest import smooth_random_image
from mivs import protocol, reach


@pytest.fixture
def images(rng):
    return smooth_random_image(rng, (24, 32)), smooth_random_image(rng, (24, 32))


@pytest.fixture
def cam():
    return mivs.CameraIntrinsics.from_fovy(60, 32, 24)


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros(10), "2-D"),
        (np.zeros((2, 3, 4)), "2-D"),
        (np.zeros((0, 5)), "empty"),
        (np.full((24, 32), np.nan), "NaN"),
        (np.full((24, 32), np.inf), "NaN or inf"),
        (np.full((24, 32), 300.0), r"\[0, 255\]"),
        (np.full((24, 32), -1.0), r"\[0, 255\]"),
    ],
)
def test_bad_images(images, image, match):
    _, ref = images
    with pytest.raises(ValueError, match="image: .*" + match):
        mivs.mutual_information(image, ref if image.shape == ref.shape else image)


def test_bad_dtypes(images):
    a, b = images
    with pytest.raises(TypeError, match="image"):
        mivs.mutual_information(a > 100, b)
    with pytest.raises(TypeError, match="image"):
        mivs.mutual_information(a.astype(complex), b)
    # the wrong kind of argument is a ValueError too, as every other bad argument
    cam = mivs.CameraIntrinsics.from_fovy(60.0, a.shape[1], a.shape[0])
    for call in (lambda: mivs.mutual_information(a > 100, b), lambda: mivs.MIServo(b, cam, mask=a.astype(str)),
                 lambda: mivs.MIServo(b, (100, 100, 16, 12))):
        with pytest.raises(ValueError, match="image|mask|camera"):
            call()


def test_shape_mismatch(images):
    a, b = images
    with pytest.raises(ValueError, match="image: shape"):
        mivs.mutual_information(a[:, :-1], b)
    with pytest.raises(ValueError, match="mask: expected shape"):
        mivs.mutual_information(a, b, mask=np.ones((3, 3), bool))


def test_empty_mask(images):
    a, b = images
    with pytest.raises(ValueError, match="mask: no pixel"):
        mivs.mutual_information(a, b, mask=np.zeros(a.shape, bool))


@pytest.mark.parametrize("bins", [3, 257, 0, -8, 8.0, True, "8"])
def test_bins_out_of_range(images, bins):
    a, b = images
    with pytest.raises(ValueError, match="bins"):
        mivs.mutual_information(a, b, bins=bins)


@pytest.mark.parametrize(
    ("px", "py", "u0", "name"),
    [(0.0, 1.0, 0.0, "px"), (1.0, -2.0, 0.0, "py"), (np.nan, 1.0, 0.0, "px"), (np.inf, 1.0, 0.0, "px"),
     (1e-300, 1.0, 0.0, "px"), (1.0, 1e12, 0.0, "py"), (1.0, 1.0, 1e20, "u0"), ("wide", 1.0, 0.0, "px")],
)
def test_bad_intrinsics(px, py, u0, name):
    with pytest.raises(ValueError, match=name):
        mivs.CameraIntrinsics(px, py, u0, 0.0)


def test_the_kernel_checks_its_own_inputs():
    """The C++ boundary validates too, for callers of mivs._core."""
    ref = np.full((8, 8), 100.0)
    ref[::2] = 50.0
    with pytest.raises(ValueError, match=r"reference: contains NaN or inf \(nan at \(0, 0\)\)"):
        mivs._core.MIKernel(np.full((8, 8), np.nan), px=1.0, py=1.0, u0=0.0, v0=0.0, depth=1.0)
    kernel = mivs._core.MIKernel(ref, px=1.0, py=1.0, u0=0.0, v0=0.0, depth=1.0)
    with pytest.raises(ValueError, match=r"image: intensities must lie in \[0, 255\], got 256 at \(0, 0\)"):
        kernel.value(np.full((8, 8), 256.0))
    bad = ref.copy()
    bad[5, 3] = -0.5  # the culprit is found wherever it is; -0.0 is a valid zero
    bad[2, 2] = -0.0
    with pytest.raises(ValueError, match=r"got -0.5 at \(5, 3\)"):
        mivs._core.check_intensities(bad, "image")
    mivs._core.check_intensities(np.where(bad < 0, 0.0, bad), "image")
    with pytest.raises(ValueError, match="camera: px"):
        mivs._core.MIKernel(ref, px=1e-300, py=1.0, u0=0.0, v0=0.0, depth=1.0)
    with pytest.raises(ValueError, match="depth"):
        mivs._core.MIKernel(ref, px=1.0, py=1.0, u0=0.0, v0=0.0, depth=1e9)
    with pytest.raises(ValueError, match="J_I_v: contains NaN"):
        mivs._core.mi_derivatives(np.ones(4), np.ones(4), np.full((4, 6), np.nan))


@pytest.mark.parametrize("bins", [8, 48])  # the per-pair and the direct histogram pass
@pytest.mark.parametrize("masked", [False, True])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, -1.0, 255.5])
def test_the_kernel_finds_a_bad_pixel_wherever_it_is(rng, bins, masked, value):
    """The passes check the pixels they sum over as they read them and the kernel
    the others (border, masked out) up front: each place is caught, with its name,
    by every entry point, and the kernel is unharmed afterwards."""
    h, w = 24, 32
    ref, img = smooth_random_image(rng, (h, w)), smooth_random_image(rng, (h, w))
    mask = np.ones((h, w), np.uint8)
    if masked:
        mask[5:9, 10:20] = 0
    kernel = mivs._core.MIKernel(ref, mask if masked else None, px=40.0, py=40.0, u0=15.5, v0=11.5,
                                 depth=1.0, bins=bins)
    places = [(0, 0), (1, 7), (12, 16), (h - 3, w - 3), (h - 1, w - 1), (12, w - 2)]
    if masked:
        places.append((6, 12))  # masked out
    expected = (kernel.value(img), kernel.derivatives(img, kind="none").gradient)
    for r, c in places:
        bad = img.copy()
        bad[r, c] = value
        where = rf"at \({r}, {c}\)"
        for call in (kernel.value, kernel.histogram, lambda a: kernel.derivatives(a, kind="none"),
                     lambda a: kernel.derivatives(a, kind="full")):
            with pytest.raises(ValueError, match=rf"^image: .*{where}"):
                call(bad)
    assert kernel.value(img) == expected[0]
    np.testing.assert_array_equal(kernel.derivatives(img, kind="none").gradient, expected[1])


@pytest.mark.parametrize(("args", "match"), [
    ((0.0, 320, 240), "fovy_deg: expected a value in"), (("wide", 320, 240), "fovy_deg: expected a value in"),
    ((60.0, 0, 240), "width: expected a whole number of pixels >= 1, got 0"),
    ((60.0, 320.5, 240), "width: expected a whole number of pixels >= 1, got 320.5"),
    ((60.0, 320, True), "height: expected a whole number"), ((60.0, 320, "240"), "height: expected a whole number")])
def test_bad_fovy_or_size(args, match):
    with pytest.raises(ValueError, match=match):
        mivs.CameraIntrinsics.from_fovy(*args)
    assert mivs.CameraIntrinsics.from_fovy(60.0, 320.0, np.int64(240)).u0 == 159.5


@pytest.mark.parametrize("depth", [0.0, -1.0, np.nan, np.inf, "far", 1e-9, 1e9])
def test_bad_depth(images, cam, depth):
    _, ref = images
    with pytest.raises(ValueError, match="depth"):
        mivs.MIServo(ref, cam, depth=depth)
    with pytest.raises(ValueError, match="depth"):
        mivs.PhotometricServo(ref, cam, depth=depth)


def test_unknown_options(images, cam):
    a, ref = images
    with pytest.raises(ValueError, match="hessian: expected one of"):
        mivs.MIServo(ref, cam, hessian="newton")
    with pytest.raises(ValueError, match="kind: expected one of"):
        mivs.MIServo(ref, cam).hessian(a, kind="exact")
    with pytest.raises(ValueError, match="interaction: expected one of"):
        mivs.PhotometricServo(ref, cam, interaction="both")
    with pytest.raises(ValueError, match="gain"):
        mivs.MIServo(ref, cam, gain=0.0)
    with pytest.raises(ValueError, match="mu"):
        mivs.PhotometricServo(ref, cam, mu=-1.0)
    with pytest.raises(TypeError, match="camera"):
        mivs.MIServo(ref, (100, 100, 16, 12))


@pytest.mark.parametrize(
    "reference",
    [np.full((24, 32), 128.0), np.tile(np.where(np.arange(32) < 16, 50.0, 200.0), (24, 1))],
    ids=["constant", "single-edge"],
)
def test_textureless_reference_is_refused_at_construction(cam, reference):
    with pytest.raises(ValueError, match="reference: too little texture"):
        mivs.MIServo(reference, cam)
    with pytest.raises(ValueError, match="reference: too little texture"):
        mivs.PhotometricServo(reference, cam)


def test_tiny_reference(cam):
    with pytest.raises(ValueError, match="at least 3x3"):
        mivs.MIServo(np.zeros((2, 2)), cam)


def test_wrong_image_shape_at_servo_time(images, cam):
    a, ref = images
    servo = mivs.MIServo(ref, cam)
    with pytest.raises(ValueError, match="image: shape"):
        servo.velocity(a[:-1])


def test_results_are_bit_identical_across_calls(images, cam):
    a, ref = images
    servo = mivs.MIServo(ref, cam)
    first = (servo.velocity(a), servo.hessian(a), servo.mutual_information(a))
    for _ in range(3):
        again = (servo.velocity(a), servo.hessian(a), servo.mutual_information(a))
        for x, y in zip(first, again, strict=True):
            assert np.array_equal(x, y)


def test_uint8_and_float_inputs_agree(images, cam):
    a, ref = images
    a8, ref8 = a.round().astype(np.uint8), ref.round().astype(np.uint8)
    assert mivs.mutual_information(a8, ref8) == mivs.mutual_information(a8.astype(float), ref8.astype(float))
    f32 = mivs.mutual_information(a8.astype(np.float32), ref8)
    assert f32 == mivs.mutual_information(a8, ref8)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: mivs.expm_twist([0.0, 0.0, np.nan, 0.0, 0.0, 0.0]), r"twist: expected 6 finite numbers \(vx"),
    (lambda: mivs.expm_twist([0.1, 0.2]), "twist: expected 6 finite numbers"),
    (lambda: mivs.pose_from_offset(np.eye(4), [0, 0, np.inf, 0, 0, 0]), r"offset: expected 6 finite numbers \(tx"),
    (lambda: mivs.pose_from_offset(np.eye(4), "far"), "offset: expected 6 finite numbers"),
    (lambda: mivs.pose_from_offset(np.eye(3), np.zeros(6)), r"w_T_cd: expected a 4x4 pose, got shape \(3, 3\)"),
    (lambda: mivs.pose_error(np.full((4, 4), np.nan), np.eye(4)), "w_T_c: expected a finite 4x4 pose"),
    (lambda: mivs.pose_error(np.eye(4), np.eye(3)), "w_T_cd: expected a 4x4 pose"),
    (lambda: mivs.pose_error(np.eye(4), np.ones((4, 4))), r"w_T_cd: expected a rigid 4x4 pose .* got one 3 off"),
    (lambda: mivs.pose_error(np.diag([1.01, 1, 1, 1]), np.eye(4)), "w_T_c: expected a rigid 4x4 pose"),
    (lambda: mivs.pose_from_offset(np.diag([1, 1, -1, 1]), np.zeros(6)), "w_T_cd: expected a rigid 4x4 pose"),
    (lambda: mivs.pose_from_offset(np.diag([1, 1, 1, 2]), np.zeros(6)), "w_T_cd: expected a rigid 4x4 pose"),
])
def test_the_pose_helpers_name_a_bad_pose_or_twist(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_a_pose_printed_to_six_digits_is_rigid_enough():
    w_T_c = mivs.pose_from_offset(np.eye(4), [0.1, -0.2, 0.3, 20, -35, 50])
    t, _ = mivs.pose_error(np.round(w_T_c, 6), w_T_c)
    assert t < 1e-6


def test_the_rigidity_check_agrees_with_numpy_on_random_poses():
    """as_pose's check (in Python floats) against the same test written in numpy, on rigid poses
    and on poses scaled, sheared, mirrored or with a wrong last row, either side of its tolerance."""
    from mivs._validate import POSE_TOLERANCE, as_pose

    rng = np.random.default_rng(3)
    for k in range(300):
        t = mivs.pose_from_offset(np.eye(4), np.concatenate([rng.normal(size=3), rng.uniform(-180, 180, 3)]))
        kind = k % 5
        size = POSE_TOLERANCE * (0.1 if k % 2 else 10.0)
        if kind == 1:
            t[:3, :3] *= 1.0 + size
        elif kind == 2:
            t[0, 1] += size
        elif kind == 3:
            t[:3, 2] *= -1.0
        elif kind == 4:
            t[3, rng.integers(4)] += size
        r = t[:3, :3]
        off = max(np.abs(r.T @ r - np.eye(3)).max(), np.abs(t[3] - (0.0, 0.0, 0.0, 1.0)).max())
        rigid = off <= POSE_TOLERANCE and np.linalg.det(r) > 0.0
        if rigid:
            assert as_pose(t, "w_T_c").tobytes() == t.tobytes()
        else:
            with pytest.raises(ValueError, match="w_T_c: expected a rigid 4x4 pose"):
                as_pose(t, "w_T_c")


def test_the_planar_scene_names_a_bad_size_or_pose():
    from mivs.sim import PlanarScene

    cam = mivs.CameraIntrinsics.from_fovy(60, 32, 24)
    texture = np.tile(np.arange(64.0), (48, 1))
    with pytest.raises(ValueError, match=r"size: expected \(width, height\) in pixels, integers >= 1, got \(0, 24\)"):
        PlanarScene(texture, 1.0, cam, size=(0, 24))
    with pytest.raises(ValueError, match=r"size: expected \(width, height\) .* got \(32.5, 24\)"):
        PlanarScene(texture, 1.0, cam, size=(32.5, 24))
    scene = PlanarScene(texture, 1.0, cam, size=(32, 24))
    for call in (scene.render, scene.depth, scene.homography):
        with pytest.raises(ValueError, match="w_T_c: expected a finite 4x4 pose"):
            call(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match=r"w_T_c: expected a 4x4 pose, got shape \(3, 3\)"):
        scene.render(np.eye(3))
    # a camera of another image than the default 320 x 240 names its size, or is refused
    with pytest.raises(ValueError, match=r"size: the camera's principal point \(15.5, 11.5\) is not the centre"):
        PlanarScene(texture, 1.0, cam)
    assert PlanarScene(texture, 1.0, mivs.CameraIntrinsics(870.0, 870.0, 160.0, 120.0)).size == (320, 240)  # ViSP's
    with pytest.raises(ValueError, match="camera: expected a CameraIntrinsics"):
        PlanarScene(texture, 1.0, (100.0, 100.0, 15.5, 11.5), size=(32, 24))


@pytest.mark.parametrize("size", [(160.5, 120), (0, 120), "160x120"])
def test_a_task_names_a_bad_image_size(size):
    from mivs.tasks import TaskConfig

    with pytest.raises(ValueError, match=r"size: expected \(width, height\) in pixels, integers >= 1"):
        TaskConfig(size=size).validate()


@pytest.mark.parametrize("flag", ["no", "False", 2, None, 0.5])
def test_a_flag_that_is_not_true_or_false_is_refused(images, cam, flag):  # 'no' was read as True
    image, reference = images
    calls = [
        (lambda: mivs.mutual_information(image, reference, prefilter=flag), "prefilter"),
        (lambda: mivs.MIServo(reference, cam, prefilter=flag), "prefilter"),
        (lambda: mivs.MIServo(reference, cam, debias=flag), "debias"),
        (lambda: mivs.CoarseToFineServo(reference, cam, debias_coarse=flag), "debias_coarse"),
        (lambda: mivs.PhotometricServo(reference, cam, prefilter=flag), "prefilter"),
        (lambda: mivs.servo.StopRule(stop_on_success=flag), "stop_on_success"),
    ]
    for call, name in calls:
        with pytest.raises(ValueError, match=f"{name}: expected True or False, got {flag!r}"):
            call()
    assert mivs.MIServo(reference, cam, prefilter=np.bool_(False), debias=1).prefilter is False


def test_a_task_or_sweep_names_a_flag_that_is_not_true_or_false():
    from mivs.sweep import SweepConfig
    from mivs.tasks import TaskConfig

    for config in (TaskConfig, SweepConfig):
        with pytest.raises(ValueError, match="as_printed: expected True or False, got 'yes'"):
            config(as_printed="yes").validate()
        with pytest.raises(ValueError, match="debias: expected True or False, got 'off'"):
            config(debias="off").validate()


def test_coarse_to_fine_prefilter_widths_go_widest_first(images, cam):
    _, reference = images
    for sigmas in [(1.0, 4.0), (2.0, 2.0, 1.0)]:
        with pytest.raises(ValueError, match="sigmas: expected prefilter widths widest first"):
            mivs.CoarseToFineServo(reference, cam, sigmas=sigmas)


@pytest.mark.parametrize(("options", "match"), [({"mu_switch": float("nan")}, "mu_switch: expected an integer >= 0"),
                                                ({"mu_switch": "90"}, "mu_switch: expected an integer >= 0"),
                                                ({"border": "2"}, "border: expected an integer >= 1"),
                                                ({"border": 1.5}, "border: expected an integer >= 1")])
def test_photometric_counts_are_named(images, cam, options, match):
    _, reference = images
    with pytest.raises(ValueError, match=match):
        mivs.PhotometricServo(reference, cam, **options)
    assert mivs.PhotometricServo(reference, cam, mu_switch=90.0, border=2.0).border == 2


@pytest.mark.parametrize(("call", "match"), [
    (lambda: protocol.desired_pose(1.0, 95.0), r"tilt: expected an angle in \(-90, 90\) deg, got 95"),
    (lambda: protocol.desired_pose(1.0, "x"), "tilt: expected an angle"),
    (lambda: protocol.desired_pose(1.0, 0.0, "dome"), "scene: expected one of 'plane', 'drape', got 'dome'"),
    (lambda: protocol.look_at_start(1.0, (np.nan, 0, 1), 0), r"position: expected 3 finite coordinates \(m\)"),
    (lambda: protocol.look_at_start(1.0, (0, 0), 0), "position: expected 3 finite coordinates"),
    (lambda: protocol.look_at_start(1.0, (0.2, 0, -1.0), 0), r"position: expected a camera above the plane \(z > 0\)"),
    (lambda: protocol.look_at_start(1.0, (0.2, 0, 1.0), "a"), "rz: expected a finite angle in degrees, got 'a'"),
    (lambda: protocol.look_at_start(1.0, (0.2, 0, 1.0), 0, target=(1,)), "target: expected 2 finite coordinates"),
    (lambda: reach.failure_mode({}), "summary: expected a task summary with 'converged' and 'reason'"),
    (lambda: reach.run_case("coffee", [0] * 6, nonsense=1), r"config: \['nonsense'\] are not TaskConfig fields"),
    (lambda: reach.run_case("coffee", [0] * 6, renderer="mujoco"), r"config: \['renderer'\] are set by run_case"),
])
def test_the_protocol_helpers_and_run_case_name_a_bad_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize(("law", "option", "value"), [
    ("MIServo", "gain", True), ("MIServo", "depth", np.True_), ("MIServo", "prefilter_sigma", "2"),
    ("MIServo", "damping", None), ("MIServo", "damping", [1, 2]), ("CoarseToFineServo", "switch_ratio", True),
    ("CoarseToFineServo", "damping", None), ("CoarseToFineServo", "sigmas", 2.5), ("PhotometricServo", "mu", None),
    ("PhotometricServo", "mu_final", [1, 2]), ("PhotometricServo", "gain", True), ("GlobalMIServo", "dt", True),
])
def test_a_number_given_as_a_flag_a_string_none_or_a_list_is_refused_by_name(images, cam, law, option, value):
    _, reference = images  # True was taken as 1, '2' as 2.0; None and lists failed in float() with a TypeError
    with pytest.raises(ValueError, match=f"{option}: expected"):
        getattr(mivs, law)(reference, cam, **{option: value})


def test_a_prefilter_wider_than_the_image_allows_is_refused_before_it_runs(images, cam):
    _, reference = images  # 1e9 px made OpenCV fail on the kernel's size
    for sigma in (4.0, 1e9):
        with pytest.raises(ValueError, match=r"prefilter_sigma: no pixel left to compute on inside its border"):
            mivs.MIServo(reference, cam, prefilter_sigma=sigma)
    assert mivs.MIServo(reference, cam).border == 3  # the paper's 5x5 Gaussian: 2 px, + 1 for the gradient


def test_a_fine_law_that_is_no_law_is_refused(images, cam):
    _, reference = images  # an AttributeError at the hand-over, after the global search
    with pytest.raises(ValueError, match="fine: expected a law with velocity"):
        mivs.GlobalMIServo(reference, cam, fine="mi")


@pytest.mark.parametrize(("make", "match"), [
    (lambda: mivs.tasks.TaskConfig(method=["mi"]).validate(), "method: expected one of"),  # unhashable: a TypeError
    (lambda: mivs.tasks.TaskConfig(start=2.5).validate(), "start: expected 6 numbers"),
    (lambda: mivs.tasks.TaskConfig(tilt="x").validate(), "tilt: expected an angle"),
    (lambda: mivs.tasks.TaskConfig(fovy=True).validate(), r"fovy: expected an angle in \(0, 180\)"),
    (lambda: mivs.tasks.TaskConfig(fovy=200.0).validate(), r"fovy: expected an angle in \(0, 180\) deg, got 200"),
    (lambda: mivs.tasks.TaskConfig(mu=None).validate(), "mu: expected a finite value >= 0"),
    (lambda: mivs.tasks.TaskConfig(mu=float("nan")).validate(), "mu: expected a finite value >= 0"),
    (lambda: mivs.tasks.TaskConfig(diverge_factor=float("nan")).validate(), "diverge_factor: expected"),
    (lambda: mivs.sweep.SweepConfig(protocol=["paper"]).validate(), "protocol: expected one of"),
    (lambda: mivs.navigation.NavigationConfig(rest_t="x").validate(), "rest_t: expected"),
    (lambda: mivs.navigation.NavigationConfig(size=1e9).validate(), "size, spacing: a path of 1e.09 m .* than 10000"),
    (lambda: mivs.global_search.GlobalSearch(min_overlap=None), "min_overlap: expected a fraction"),
    (lambda: mivs.global_search.GlobalSearch(objective=["mi"]), "objective: expected one of"),
    (lambda: mivs.servo.Safety(max_linear=None), "max_linear: expected a value > 0"),
    (lambda: mivs.servo.StopRule(tol_t="x"), "tol_t: expected a finite value >= 0"),
    (lambda: mivs.servo.StopRule(stall_progress=None), r"stall_progress: expected a fraction in \[0, 1\)"),
    (lambda: mivs.CameraIntrinsics.from_fovy(True, 32, 24), r"fovy_deg: expected a value in \(0, 180\), got True"),
    (lambda: mivs.sim.PlanarScene(np.ones((8, 8)), 1.0, mivs.CameraIntrinsics.from_fovy(60, 32, 24), size=(32, 24),
                                  background=None), "background: expected 'mean', 'black' or a grey level"),
])
def test_a_configuration_names_a_setting_of_the_wrong_kind(make, match):  # each was a TypeError (or MemoryError)
    with pytest.raises(ValueError, match=match):
        make()
