"""Properties of the Parzen histograms and of MI [DM11, eqs. (6)-(13)]."""

import mivs
import numpy as np
import pytest
from conftest import smooth_random_image
from mivs import _core
from reference_mi import joint_histogram


def _kernel(ref, bins=8, border=0):
    return _core.MIKernel(ref, None, px=1.0, py=1.0, u0=0.0, v0=0.0, depth=1.0, bins=bins, border=border)


@pytest.mark.parametrize("bins", [4, 8, 32])
def test_histogram_sums_to_one_and_marginals_match(rng, bins):
    a, b = rng.random((20, 30)) * 255, rng.random((20, 30)) * 255
    p, pi, pj = _kernel(b, bins).histogram(a)
    assert p.shape == (bins + 3, bins + 3)
    assert p.sum() == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(p.sum(1), pi, atol=1e-15)
    np.testing.assert_allclose(p.sum(0), pj, atol=1e-15)
    # the reference marginal does not depend on the current image
    _, _, pj2 = _kernel(b, bins).histogram(rng.random((20, 30)) * 255)
    np.testing.assert_allclose(pj, pj2, atol=1e-15)
    np.testing.assert_allclose(p, joint_histogram(a, b, bins), atol=1e-15)


def test_mi_is_symmetric(rng):
    a, b = smooth_random_image(rng, (30, 40)), smooth_random_image(rng, (30, 40))
    assert mivs.mutual_information(a, b) == pytest.approx(mivs.mutual_information(b, a), rel=1e-12)


def test_mi_is_non_negative_and_bounded_by_the_entropies(rng):
    for _ in range(20):
        a, b = smooth_random_image(rng, (25, 25)), smooth_random_image(rng, (25, 25))
        mi = mivs.mutual_information(a, b, prefilter=False)
        h_a, h_b, _ = _kernel(b).entropies(a)
        assert 0.0 <= mi <= min(h_a, h_b) + 1e-12


def test_mi_of_an_image_with_itself(rng):
    """MI(a, a) = H(a) + H(a) - H(a, a) under the Parzen model: below H(a), since the
    Parzen joint histogram of (a, a) is not diagonal; MI(a, a) >= MI(a, b)."""
    a = smooth_random_image(rng, (40, 40))
    h_a, h_a2, h_aa = _kernel(a).entropies(a)
    mi = mivs.mutual_information(a, a, prefilter=False)
    assert h_a == pytest.approx(h_a2, rel=1e-14)
    assert mi == pytest.approx(2 * h_a - h_aa, rel=1e-12)
    assert 0.0 < mi < h_a
    b = smooth_random_image(rng, (40, 40))
    assert mi > mivs.mutual_information(b, a, prefilter=False)


def test_hard_binned_mi_of_an_image_with_itself_is_its_entropy(rng):
    a = rng.integers(0, 256, (40, 50))
    _, counts = np.unique(a, return_counts=True)
    p = counts / a.size
    assert mivs.mutual_information_256(a, a) == pytest.approx(-(p * np.log(p)).sum(), rel=1e-12)


def test_mi_with_a_constant_image_is_zero(rng):
    a = smooth_random_image(rng, (30, 30))
    for c in (0.0, 100.0, 255.0):
        assert abs(mivs.mutual_information(np.full_like(a, c), a)) < 1e-14
        assert abs(mivs.mutual_information_256(np.full_like(a, c), a)) < 1e-14


def test_mi_is_invariant_to_one_permutation_of_both_images(rng):
    a, b = smooth_random_image(rng, (30, 30)), smooth_random_image(rng, (30, 30))
    perm = rng.permutation(a.size)
    mi = mivs.mutual_information(a, b, prefilter=False)
    mi_p = mivs.mutual_information(a.ravel()[perm].reshape(a.shape), b.ravel()[perm].reshape(b.shape), prefilter=False)
    assert mi_p == pytest.approx(mi, rel=1e-12)


def test_mi_256_equals_a_numpy_histogram(rng):
    a = rng.integers(0, 256, (60, 80)).astype(float)
    b = np.clip(a + rng.normal(0, 20, a.shape), 0, 255).round()
    p, _, _ = np.histogram2d(a.ravel(), b.ravel(), bins=256, range=[[-0.5, 255.5], [-0.5, 255.5]])
    p /= p.sum()
    pa, pb = p.sum(1), p.sum(0)
    nz = p > 0
    expected = (p[nz] * np.log(p[nz] / np.outer(pa, pb)[nz])).sum()
    assert mivs.mutual_information_256(a, b) == pytest.approx(expected, rel=1e-12)


def test_mask_restricts_the_pixels(rng):
    a, b = smooth_random_image(rng, (30, 40)), smooth_random_image(rng, (30, 40))
    mask = np.zeros(a.shape, bool)
    mask[5:20, 10:30] = True
    full = mivs.mutual_information(a[5:20, 10:30], b[5:20, 10:30], prefilter=False)
    assert mivs.mutual_information(a, b, prefilter=False, mask=mask) == pytest.approx(full, rel=1e-12)


def test_fewer_bins_smooth_the_cost(rng):
    """Fig. 2: MI_256 of a noisy image is dominated by noise; 8 bins keep the peak."""
    a = smooth_random_image(rng, (60, 60), sigma=3)
    noisy = np.clip(a + rng.normal(0, 10, a.shape), 0, 255)
    shifted = np.roll(noisy, 3, axis=1)
    assert mivs.mutual_information(noisy, a) > mivs.mutual_information(shifted, a)


def test_a_kernel_keeps_what_it_needs_of_its_reference(rng):
    """MIKernel bins the reference once (it keeps no copy of the image): overwriting the
    caller's array afterwards changes nothing, and an image of another shape is refused."""
    ref = smooth_random_image(rng, (40, 50))
    img = np.clip(np.roll(ref, 2, axis=1) + rng.normal(0, 3, ref.shape), 0, 255)
    cam = {"px": 60.0, "py": 60.0, "u0": 24.5, "v0": 19.5, "depth": 1.0, "border": 2}
    kernel = _core.MIKernel(ref, None, **cam)
    before = kernel.derivatives(img, kind="full")
    assert before.value == _core.MIKernel(ref.copy(), None, **cam).derivatives(img, kind="full").value
    ref[:] = 0.0
    after = kernel.derivatives(img, kind="full")
    assert after.value == before.value > 0.1
    assert np.array_equal(after.gradient, before.gradient) and np.array_equal(after.hessian, before.hessian)
    with pytest.raises(ValueError, match=r"image: shape \(40, 49\) differs from the reference's \(40, 50\)"):
        kernel.value(img[:, :49])
