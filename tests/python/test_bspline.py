"""The cubic B-spline Parzen window [DM11, Fig. 3]: values, derivatives, partition of unity."""

import numpy as np
import pytest
from mivs import _core
from reference_mi import bspline3

H = np.cbrt(np.finfo(float).eps)  # ~6e-6, central-difference step


def _away_from_knots(rng, n):
    t = rng.uniform(-2.2, 2.2, n)
    return t[np.abs(t - np.round(t)) > 1e-3]


def test_values_match_the_definition(rng):
    t = rng.uniform(-3, 3, 1000)
    np.testing.assert_allclose(_core.bspline3(t), bspline3(t), rtol=0, atol=1e-15)
    assert _core.bspline3(0.0) == pytest.approx(2 / 3)
    assert _core.bspline3(1.0) == pytest.approx(1 / 6)
    assert _core.bspline3(2.0) == 0.0


def test_partition_of_unity(rng):
    x = rng.uniform(0, 8, 200)
    k = np.arange(-3, 12)[:, None]
    t = k - x[None, :]
    np.testing.assert_allclose(_core.bspline3(t).sum(0), 1.0, atol=1e-14)
    np.testing.assert_allclose(_core.bspline3_d1(t).sum(0), 0.0, atol=1e-14)
    np.testing.assert_allclose(_core.bspline3_d2(t).sum(0), 0.0, atol=1e-14)


def test_first_derivative_against_finite_differences(rng):
    t = _away_from_knots(rng, 500)
    fd = (_core.bspline3(t + H) - _core.bspline3(t - H)) / (2 * H)
    np.testing.assert_allclose(_core.bspline3_d1(t), fd, rtol=1e-6, atol=1e-9)


def test_second_derivative_against_finite_differences(rng):
    t = _away_from_knots(rng, 500)
    fd = (_core.bspline3_d1(t + H) - _core.bspline3_d1(t - H)) / (2 * H)
    np.testing.assert_allclose(_core.bspline3_d2(t), fd, rtol=1e-6, atol=1e-9)


def test_second_derivative_is_continuous_at_the_knots():
    for knot in (-2.0, -1.0, 0.0, 1.0, 2.0):
        left, right = _core.bspline3_d2(knot - 1e-12), _core.bspline3_d2(knot + 1e-12)
        assert left == pytest.approx(right, abs=1e-9)
