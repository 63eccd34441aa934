"""The one Gaussian sampler, saddlectl.linalg.gaussian_samples."""

import numpy as np
import pytest

import saddlectl.linalg
from saddlectl.errors import ConfigError
from saddlectl.linalg.gaussian_samples import gaussian_samples, sqrt_factor


def _state_covariance():
    """A correlated (position [m], velocity [m/s]) covariance with 1e6 between the scales."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((6, 6))
    scale = np.array([1e-9] * 3 + [1e-3] * 3)
    return (a @ a.T + 0.5 * np.eye(6)) * np.outer(scale, scale)


def test_face_name_is_the_sampler():
    assert saddlectl.linalg.gaussian_samples is gaussian_samples
    x = saddlectl.linalg.gaussian_samples(np.eye(2), 3, seed=1)
    assert x.shape == (3, 2)


def test_sample_covariance_within_its_sigma():
    cov = _state_covariance()
    n = 40000
    x = gaussian_samples(cov, n, seed=np.random.SeedSequence(7), mean=np.arange(6.0))
    np.testing.assert_allclose(x.mean(axis=0), np.arange(6.0), rtol=0,
                               atol=float(5 * np.sqrt(np.diag(cov).max() / n)))
    sample = np.cov(x.T)
    # each entry of a sample covariance has sigma sqrt((C_ii C_jj + C_ij^2) / n): test at 5 sigma
    sigma = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / n)
    assert np.all(np.abs(sample - cov) < 5 * sigma)


def test_singular_covariance_is_sampled_exactly_in_its_range():
    # rank 2 in 3 dimensions (a pure direction missing), and a coordinate of zero variance
    v = np.array([[1.0, 2.0, 0.0], [0.5, -1.0, 0.0]])
    cov = v.T @ v
    x = gaussian_samples(cov, 5000, seed=3)
    null = np.cross(v[0], v[1])
    assert np.max(np.abs(x @ null)) < 1e-12 * np.max(np.abs(x)) * np.linalg.norm(null)
    assert np.all(x[:, 2] == 0.0)
    sample = x.T @ x / len(x)
    sigma = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / len(x))
    assert np.all(np.abs(sample - cov) <= 5 * sigma)


def test_same_seed_same_samples_any_seed_form():
    cov = _state_covariance()
    a = gaussian_samples(cov, 10, seed=42)
    b = gaussian_samples(cov, 10, seed=np.random.SeedSequence(42))
    c = gaussian_samples(cov, 10, seed=np.random.default_rng(42))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    children = np.random.SeedSequence(42).spawn(2)
    assert not np.array_equal(gaussian_samples(cov, 10, seed=children[0]),
                              gaussian_samples(cov, 10, seed=children[1]))


def test_scaled_eigh_recipe_is_kept_bit_for_bit():
    """The recipe the samplers it replaced used (control.sampled, force_sensitivity): balance by the
    standard deviations, eigh of the symmetrised matrix, one standard_normal draw."""
    cov = _state_covariance()
    scale = np.sqrt(np.diag(cov))
    corr = cov / np.outer(scale, scale)
    w, v = np.linalg.eigh(0.5 * (corr + corr.T))
    root = v * np.sqrt(np.clip(w, 0.0, None))
    old = (np.random.default_rng(5).standard_normal((7, 6)) @ root.T) * scale
    np.testing.assert_array_equal(gaussian_samples(cov, 7, seed=np.random.default_rng(5)), old)


def test_sqrt_factor_reproduces_the_covariance():
    cov = _state_covariance()
    root, s = sqrt_factor(cov)
    full = s[:, None] * root
    np.testing.assert_allclose(full @ full.T, cov, rtol=1e-10, atol=1e-12 * np.abs(cov).max())


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"covariance": np.diag([1.0, -1.0])}, "not positive semidefinite"),
    ({"covariance": np.ones((2, 3))}, "covariance: expected a finite square"),
    ({"covariance": np.eye(2), "n": -1}, "n: got -1"),
    ({"covariance": np.eye(2), "seed": "a"}, "seed: got 'a'"),
    ({"covariance": np.eye(2), "mean": np.zeros(3)}, r"mean: expected shape \(2,\)"),
    ({"covariance": np.eye(2), "scale": [1.0, 0.0]}, "scale: expected 2 positive values"),
])
def test_bad_input_is_refused(kwargs, match):
    args = {"covariance": np.eye(2), "n": 2, "seed": 0, **kwargs}
    cov, n = args.pop("covariance"), args.pop("n")
    with pytest.raises(ConfigError, match=match):
        gaussian_samples(cov, n, **args)
