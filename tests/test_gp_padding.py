"""Padding the predictive representation is exact, and compiles once per size bucket."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from pilco_cli import gp
from pilco_cli._jax import jax, jnp


def conditioned_model(rng, num_points, dim=3, num_targets=2):
    inputs = rng.normal(size=(num_points, dim))
    targets = np.sin(inputs @ rng.normal(size=(dim, num_targets)))
    hyper = gp.GPHyperparameters(
        np.log(rng.uniform(0.8, 1.6, size=(num_targets, dim))),
        np.zeros(num_targets),
        np.full(num_targets, np.log(0.1)),
    )
    return gp.build_model(inputs, targets, hyper)


def test_bucket_size_is_the_next_multiple_of_the_step():
    assert [gp.bucket_size(n) for n in (1, 49, 50, 51, 300, 301)] == [50, 50, 50, 100, 300, 350]
    assert gp.bucket_size(7, step=5) == 10
    with pytest.raises(ValueError):
        gp.bucket_size(0)


@pytest.mark.slow
def test_padded_rows_are_exact_no_ops():
    rng = np.random.default_rng(20)
    model = conditioned_model(rng, 43)
    exact = model.predictive(pad_to=43)
    padded = model.predictive(pad_to=80)
    assert padded.inputs.shape == (80, 3) and padded.inv_gram.shape == (2, 80, 80)
    # Padded inputs are arbitrary: put them anywhere, including on top of the input mean.
    garbage = np.asarray(padded.inputs).copy()
    garbage[43:] = 3.0 * rng.normal(size=(37, 3))
    garbage[60] = 0.1
    padded = padded._replace(inputs=jnp.asarray(garbage))
    mu = jnp.asarray([0.1, 0.2, -0.3])
    sigma = jnp.asarray(np.diag([0.3, 0.5, 0.2]) + 0.1)
    weights = [rng.normal(size=2), rng.normal(size=(2, 2)), rng.normal(size=(3, 2))]

    def objective(pred, mu, sigma):
        moments = gp.moment_match_core(pred, mu, sigma)
        return sum(jnp.sum(w * m) for w, m in zip(weights, moments, strict=True)), moments

    value_and_grad = jax.jit(jax.value_and_grad(objective, argnums=(0, 1, 2), has_aux=True))
    (value_exact, moments_exact), grads_exact = value_and_grad(exact, mu, sigma)
    (value_padded, moments_padded), grads_padded = value_and_grad(padded, mu, sigma)
    for got, want in zip(moments_padded, moments_exact, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(value_padded, value_exact, rtol=1e-11)
    for position in (1, 2):
        np.testing.assert_allclose(grads_padded[position], grads_exact[position], rtol=1e-11,
                                   atol=1e-13)  # fmt: skip
    pred_exact, pred_padded = grads_exact[0], grads_padded[0]
    np.testing.assert_allclose(pred_padded.inputs[:43], pred_exact.inputs, rtol=1e-10, atol=1e-13)
    assert np.all(np.asarray(pred_padded.inputs[43:]) == 0.0)
    np.testing.assert_allclose(pred_padded.beta[:, :43], pred_exact.beta, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(pred_padded.log_lengthscales, pred_exact.log_lengthscales,
                               rtol=1e-10, atol=1e-13)  # fmt: skip
    np.testing.assert_allclose(
        pred_padded.inv_gram[:, :43, :43], pred_exact.inv_gram, rtol=1e-10, atol=1e-13
    )
    deterministic = jax.jit(functools.partial(gp.moment_match_core, model_variance=False))
    for got, want in zip(
        deterministic(padded, mu, sigma), deterministic(exact, mu, sigma), strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-14)


def test_one_compilation_per_bucket():
    rng = np.random.default_rng(21)
    traces = []

    @jax.jit
    def counted(pred, mu, sigma):
        traces.append(pred.inputs.shape[0])  # runs only while JAX traces
        return gp.moment_match_core(pred, mu, sigma)

    mu, sigma = jnp.zeros(3), 0.2 * jnp.eye(3)
    sizes = (20, 35, 50, 51, 64, 99, 100)
    results = {}
    for n in sizes:
        model = conditioned_model(rng, n)
        pred = model.predictive()
        assert pred.inputs.shape[0] == gp.bucket_size(n)
        results[n] = counted(pred, mu, sigma)
        # The public front end pads the same way.
        np.testing.assert_allclose(gp.moment_match(model, mu, sigma)[1], results[n][1],
                                   rtol=1e-12)  # fmt: skip
    assert traces == [50, 100]
    cache_before = gp.moments._moment_match_jit._cache_size()
    gp.moment_match(conditioned_model(rng, 77), mu, sigma)
    assert gp.moments._moment_match_jit._cache_size() == cache_before
