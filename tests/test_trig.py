"""Trig augmentation (report appendix A.1) against Monte Carlo and its deterministic limit."""

from __future__ import annotations

import numpy as np
import pytest

from pilco_cli._jax import jax, jnp
from pilco_cli.catalog import STATE_LAYOUTS
from pilco_cli.trig import (
    angle_matrix,
    augment,
    augment_moments,
    augmented_dim,
    replace_angles_indices,
    sin_cos_moments,
)

SAMPLES = 200_000
MC_STANDARD_ERRORS = 4.0


def assert_mc_mean(exact, samples, label):
    """``exact`` (p,) within MC_STANDARD_ERRORS standard errors of the sample mean of (n, p)."""
    estimate = samples.mean(axis=0)
    standard_error = samples.std(axis=0) / np.sqrt(samples.shape[0])
    score = np.abs(np.asarray(exact) - estimate) / standard_error
    assert score.max() < MC_STANDARD_ERRORS, f"{label}: {score.max():.1f} standard errors off"


def assert_mc_cov(exact, first, second, label):
    """``exact`` (p, q) within MC_STANDARD_ERRORS standard errors of sample cov[first, second]."""
    count = first.shape[0]
    first = first - first.mean(axis=0)
    second = second - second.mean(axis=0)
    estimate = first.T @ second / count
    product_second_moment = (first**2).T @ (second**2) / count
    standard_error = np.sqrt((product_second_moment - estimate**2) / count)
    score = np.abs(np.asarray(exact) - estimate) / standard_error
    assert score.max() < MC_STANDARD_ERRORS, f"{label}: {score.max():.1f} standard errors off"


def correlated_cov(rng, dim, scale, correlation):
    """A covariance with equal variances ``scale**2`` and strong (random-sign) correlations."""
    signs = rng.choice([-1.0, 1.0], size=dim)
    corr = correlation * np.outer(signs, signs) + (1 - correlation) * np.eye(dim)
    rotation = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
    stretch = np.diag(rng.uniform(0.5, 1.5, size=dim))
    cov = scale**2 * corr
    return 0.5 * (cov + stretch @ rotation @ cov @ rotation.T @ stretch)


@pytest.mark.parametrize(
    ("scale", "correlation"), [(0.4, 0.0), (0.8, 0.95), (1.7, 0.9)], ids=["mild", "corr", "wide"]
)
def test_augment_moments_match_monte_carlo(scale, correlation):
    rng = np.random.default_rng(11)
    state_dim = 4
    mean = rng.normal(size=state_dim)
    cov = correlated_cov(rng, state_dim, scale, correlation)
    # Two raw angles and the difference and sum of two of them (the unicycle's chi and xi).
    angle_map = np.array(
        [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 1, -1], [0, 1, 1, 1]],
        dtype=float,
    )
    z_mean, z_cov, cross = augment_moments(jnp.asarray(mean), jnp.asarray(cov), angle_map)
    assert z_mean.shape == (augmented_dim(state_dim, 4),)
    assert z_cov.shape == (12, 12) and cross.shape == (4, 12)

    states = rng.multivariate_normal(mean, cov, size=SAMPLES)
    augmented = np.asarray(augment(jnp.asarray(states), angle_map))
    assert_mc_mean(z_mean, augmented, "mean")
    assert_mc_cov(z_cov, augmented, augmented, "covariance")
    assert_mc_cov(cross, states, augmented, "cross-covariance")
    np.testing.assert_allclose(z_cov, z_cov.T, atol=1e-15)
    np.testing.assert_allclose(cross, z_cov[:state_dim], atol=1e-15)
    assert np.linalg.eigvalsh(np.asarray(z_cov)).min() > -1e-12


def test_univariate_formulas_of_appendix_a1():
    mean, variance = 0.7, 0.3
    sc_mean, sc_cov, _ = sin_cos_moments(jnp.array([mean]), jnp.array([[variance]]))
    e_sin = np.exp(-variance / 2) * np.sin(mean)
    e_cos = np.exp(-variance / 2) * np.cos(mean)
    e_sin2 = 0.5 * (1 - np.exp(-2 * variance) * np.cos(2 * mean))
    e_cos2 = 0.5 * (1 + np.exp(-2 * variance) * np.cos(2 * mean))
    e_sincos = 0.5 * np.exp(-2 * variance) * np.sin(2 * mean)
    np.testing.assert_allclose(sc_mean, [e_sin, e_cos], rtol=1e-14)
    np.testing.assert_allclose(
        sc_cov,
        [
            [e_sin2 - e_sin**2, e_sincos - e_sin * e_cos],
            [e_sincos - e_sin * e_cos, e_cos2 - e_cos**2],
        ],
        rtol=1e-12,
    )


def test_deterministic_state_gives_point_mass():
    rng = np.random.default_rng(3)
    mean = rng.normal(size=5)
    angle_map = angle_matrix(5, (1, 4))
    z_mean, z_cov, cross = augment_moments(jnp.asarray(mean), jnp.zeros((5, 5)), angle_map)
    np.testing.assert_allclose(z_mean, augment(jnp.asarray(mean), angle_map), rtol=1e-15)
    assert np.all(np.asarray(z_cov) == 0.0) and np.all(np.asarray(cross) == 0.0)


def test_small_variance_is_accurate():
    """No cancellation: for tiny variance the covariance is the linearisation J S J^T."""
    mean = jnp.array([0.3, -1.2])
    cov = 1e-10 * jnp.array([[2.0, 0.9], [0.9, 1.0]])
    _, sc_cov, _ = sin_cos_moments(mean, cov)
    jacobian = jnp.concatenate([jnp.diag(jnp.cos(mean)), -jnp.diag(jnp.sin(mean))], axis=1)
    np.testing.assert_allclose(sc_cov, jacobian.T @ cov @ jacobian, rtol=1e-8, atol=1e-24)


def test_moments_are_differentiable_and_jit_compatible():
    angle_map = angle_matrix(3, (2,))

    def scalar(mean, cov):
        z_mean, z_cov, cross = augment_moments(mean, cov, angle_map)
        return jnp.sum(z_mean) + jnp.sum(z_cov**2) + jnp.sum(cross)

    mean = jnp.array([0.1, -0.4, 2.0])
    cov = jnp.diag(jnp.array([0.2, 0.3, 0.5]))
    gradient = jax.jit(jax.grad(scalar, argnums=(0, 1)))(mean, cov)
    step = 1e-6
    direction = jnp.array([0.3, -0.2, 0.9])
    numeric = (scalar(mean + step * direction, cov) - scalar(mean - step * direction, cov)) / (
        2 * step
    )
    np.testing.assert_allclose(gradient[0] @ direction, numeric, rtol=1e-7)


def test_replace_angles_gives_policy_inputs_of_the_cartpole():
    layout = STATE_LAYOUTS["cartpole"]
    angle_map = angle_matrix(layout.state_dim, layout.angle_indices)
    state = jnp.array([0.5, -0.1, 0.3, 2.0])
    inputs = augment(state, angle_map)[np.asarray(replace_angles_indices(4, layout.angle_indices))]
    np.testing.assert_allclose(inputs, [0.5, -0.1, 0.3, np.sin(2.0), np.cos(2.0)], rtol=1e-15)


def test_large_variances_give_finite_moments_and_gradients() -> None:
    """A prediction that lost track of an angle has variances of hundreds: the moments of sin/cos
    tend to those of a uniform angle (means 0, variances 1/2) and stay finite, as do gradients."""
    mean = jnp.array([0.3, -1.0])
    cov = jnp.array([[870.0, 100.0], [100.0, 60.0]])
    sc_mean, sc_cov, _ = sin_cos_moments(mean, cov)
    np.testing.assert_allclose(np.asarray(sc_mean), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(np.asarray(sc_cov)), 0.5, atol=1e-12)
    gradient = jax.grad(lambda c: jnp.sum(sin_cos_moments(mean, c)[1]))(cov)
    assert np.all(np.isfinite(np.asarray(gradient)))


def test_augment_stays_in_the_callers_array_module():
    """One function builds [x, sin(A x), cos(A x)]: NumPy in, NumPy out; JAX in, JAX out."""
    rng = np.random.default_rng(61)
    states = rng.normal(size=(3, 2, 4))
    angle_map = np.array([[0, 0, 1, 0], [0, 0, 1, -1]], dtype=float)
    from_numpy = augment(states, angle_map, xp=np)
    assert type(from_numpy) is np.ndarray and from_numpy.shape == (3, 2, 8)
    angles = states @ angle_map.T
    np.testing.assert_array_equal(
        from_numpy, np.concatenate([states, np.sin(angles), np.cos(angles)], -1)
    )
    from_jax = augment(jnp.asarray(states), angle_map)
    assert isinstance(from_jax, jax.Array)
    np.testing.assert_allclose(np.asarray(from_jax), from_numpy, rtol=1e-15, atol=1e-15)
