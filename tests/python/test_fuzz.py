"""Fuzzing the Python API with hypothesis: every generated case returns finite
numbers or raises ValueError / TypeError naming the offending argument.

The default run draws FUZZ_EXAMPLES cases per test; ``-m slow`` runs the
dedicated 10,000-case test. Out-of-range intensities are refused (ValueError),
never clipped: see mivs/_validate.py.
"""

import mivs
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

FUZZ_EXAMPLES = 300
ARGUMENT_NAMES = ("image", "reference", "mask", "bins", "depth", "px", "py", "u0", "v0", "camera", "gain",
                  "Hessian", "normal equations", "mu")
DTYPES = (np.uint8, np.uint16, np.int32, np.int64, np.float32, np.float64, np.bool_)


@st.composite
def images(draw, shape=None):
    if shape is None:
        shape = (draw(st.integers(1, 14)), draw(st.integers(1, 14)))
    dtype = draw(st.sampled_from(DTYPES))
    kind = draw(st.sampled_from(["random", "constant", "out_of_range", "nonfinite"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    a = rng.uniform(0, 255, shape)
    if kind == "constant":
        a[:] = draw(st.sampled_from([0.0, 17.0, 255.0]))
    elif kind == "out_of_range":
        a.flat[rng.integers(a.size)] = draw(st.sampled_from([-1.0, 256.0, 1e6]))
    elif kind == "nonfinite":
        a.flat[rng.integers(a.size)] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    if dtype == np.bool_:
        a = np.nan_to_num(a) > 128
    elif np.issubdtype(dtype, np.integer):
        a = np.clip(np.nan_to_num(a, posinf=1e6, neginf=-1e6), np.iinfo(dtype).min, np.iinfo(dtype).max).astype(dtype)
    else:
        a = a.astype(dtype)
    layout = draw(st.sampled_from(["c", "fortran", "strided", "readonly"]))
    if layout == "fortran":
        a = np.asfortranarray(a)
    elif layout == "strided":
        a = np.repeat(np.repeat(a, 2, 0), 2, 1)[::2, ::2]
    elif layout == "readonly":
        a = a.copy()
        a.setflags(write=False)
    return a


def _check_outcome(fn):
    try:
        out = fn()
    except (ValueError, TypeError) as exc:
        message = str(exc)
        assert any(name in message for name in ARGUMENT_NAMES), message
        return
    values = np.concatenate([np.ravel(np.asarray(o, dtype=float)) for o in (out if isinstance(out, tuple) else (out,))])
    assert np.isfinite(values).all()


cameras = st.builds(
    mivs.CameraIntrinsics,
    px=st.sampled_from([1e-6, 0.5, 50.0, 1e9]),
    py=st.sampled_from([1e-6, 0.5, 50.0, 1e9]),
    u0=st.floats(-1e3, 1e3),
    v0=st.floats(-1e3, 1e3),
)


def _mi_functions(a, b, bins, prefilter, mask):
    _check_outcome(lambda: mivs.mutual_information(a, b, bins=bins, prefilter=prefilter, mask=mask))
    _check_outcome(lambda: mivs.mutual_information_256(a, b))


def _servo_functions(ref, img, camera, depth, hessian):
    def mi():
        servo = mivs.MIServo(ref, camera, depth=depth, hessian=hessian)
        return servo.velocity(img), servo.hessian(img), servo.mutual_information(img)

    def ssd():
        servo = mivs.PhotometricServo(ref, camera, depth=depth)
        return servo.velocity(img), servo.cost(img)

    _check_outcome(mi)
    _check_outcome(ssd)


mi_cases = dict(
    a=images(), b=images(), bins=st.one_of(st.integers(-2, 300), st.just(8)), prefilter=st.booleans(),
    mask=st.one_of(st.none(), images()),
)
servo_cases = dict(
    ref=images(), img=images(), camera=cameras,
    depth=st.sampled_from([1e-6, 0.3, 1.0, 1e6, 0.0, -1.0]),
    hessian=st.sampled_from(["desired", "current", "approx", "none"]),
)
FAST = settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
LONG = settings(max_examples=10_000, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FAST
@given(**mi_cases)
def test_fuzz_mutual_information(a, b, bins, prefilter, mask):
    _mi_functions(a, b, bins, prefilter, mask)


@FAST
@given(**servo_cases)
def test_fuzz_servo_laws(ref, img, camera, depth, hessian):
    _servo_functions(ref, img, camera, depth, hessian)


@FAST
@given(ref=images(shape=(12, 16)), img=images(shape=(12, 16)), camera=cameras)
def test_fuzz_servo_laws_with_matching_shapes(ref, img, camera):
    _servo_functions(ref, img, camera, 1.0, "desired")


@pytest.mark.slow
@LONG
@given(**mi_cases)
def test_fuzz_mutual_information_10000(a, b, bins, prefilter, mask):
    _mi_functions(a, b, bins, prefilter, mask)


@pytest.mark.slow
@LONG
@given(ref=images(shape=(12, 16)), img=images(shape=(12, 16)), camera=cameras,
       depth=st.sampled_from([1e-6, 0.3, 1.0, 1e6]), hessian=st.sampled_from(["desired", "current", "approx", "none"]))
def test_fuzz_servo_laws_10000(ref, img, camera, depth, hessian):
    _servo_functions(ref, img, camera, depth, hessian)
