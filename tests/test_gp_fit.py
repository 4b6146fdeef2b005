"""GP kernel, marginal likelihood, ML-II fit and point prediction, against independent evidence.

Independent evidence here: explicit NumPy loops for the kernel, SciPy's multivariate normal density
for the marginal likelihood, central differences for its gradient, a from-scratch NumPy GP for
the predictions, and held-out standardized errors for the calibration of a fit.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from pilco_cli import gp
from pilco_cli._jax import jax, jnp


def smooth_function(points: np.ndarray) -> np.ndarray:
    """A closed-form smooth map R^2 -> R^2."""
    return np.stack(
        [
            np.sin(points[:, 0]) + 0.5 * np.cos(2.0 * points[:, 1]),
            0.3 * points[:, 0] * points[:, 1] + np.exp(-(points[:, 1] ** 2)),
        ],
        axis=1,
    )


def reference_latent(inputs, targets, hyper, points):
    """Latent GP mean and variance (eqs. 2.11-2.12) computed from scratch with NumPy solves."""
    means, variances = [], []
    for target in range(targets.shape[1]):
        ell = np.exp(hyper.log_lengthscales[target])
        signal = np.exp(2.0 * hyper.log_signal_std[target])
        noise = np.exp(2.0 * hyper.log_noise_std[target])

        def kernel(a, b, ell=ell, signal=signal):
            diff = (a[:, None, :] - b[None, :, :]) / ell
            return signal * np.exp(-0.5 * np.sum(diff**2, axis=-1))

        gram = kernel(inputs, inputs) + noise * np.eye(len(inputs))
        cross = kernel(points, inputs)
        means.append(cross @ np.linalg.solve(gram, targets[:, target]))
        variances.append(signal - np.sum(cross * np.linalg.solve(gram, cross.T).T, axis=1))
    return np.stack(means, axis=1), np.stack(variances, axis=1)


def test_se_ard_gram_matches_explicit_loops():
    rng = np.random.default_rng(1)
    first, second = rng.normal(size=(7, 3)), rng.normal(size=(5, 3))
    log_ell, log_sf = np.log([0.5, 1.3, 2.0]), np.log(1.7)
    gram = np.asarray(gp.se_ard_gram(jnp.asarray(first), jnp.asarray(second), log_ell, log_sf))
    expected = np.empty((7, 5))
    for i in range(7):
        for j in range(5):
            quad = sum((first[i, d] - second[j, d]) ** 2 / np.exp(2 * log_ell[d]) for d in range(3))
            expected[i, j] = 1.7**2 * np.exp(-0.5 * quad)
    np.testing.assert_allclose(gram, expected, rtol=1e-13)


def test_negative_log_marginal_likelihood_is_a_gaussian_density():
    rng = np.random.default_rng(2)
    inputs, targets = rng.normal(size=(30, 2)), rng.normal(size=30)
    params = np.array([0.2, -0.4, 0.3, -1.0])
    ell = np.exp(params[:2])
    diff = (inputs[:, None, :] - inputs[None, :, :]) / ell
    cov = np.exp(0.6) * np.exp(-0.5 * np.sum(diff**2, -1)) + np.exp(-2.0) * np.eye(30)
    expected = -scipy.stats.multivariate_normal(np.zeros(30), cov).logpdf(targets)
    value = gp.negative_log_marginal_likelihood(
        jnp.asarray(params), jnp.asarray(inputs), jnp.asarray(targets), 0.0
    )
    assert abs(float(value) - expected) < 1e-10 * abs(expected)


def test_marginal_likelihood_gradient_matches_central_differences():
    rng = np.random.default_rng(3)
    inputs, targets = jnp.asarray(rng.normal(size=(25, 3))), jnp.asarray(rng.normal(size=25))
    params = np.array([0.1, 0.5, -0.3, 0.2, -1.5])
    log_std = jnp.zeros(3)

    def objective(p):
        return gp.negative_log_marginal_likelihood(p, inputs, targets, 0.0) + gp.barrier_penalty(
            p, log_std, np.log(3.0), np.log(1.5)
        )

    value_and_grad = jax.jit(jax.value_and_grad(objective))
    grad = np.asarray(value_and_grad(jnp.asarray(params))[1])

    def value(point):
        return float(value_and_grad(jnp.asarray(point))[0])

    step = 1e-4
    for index in range(params.size):
        shift = np.zeros_like(params)
        shift[index] = step
        # Fourth-order central difference: truncation error O(step^4).
        numeric = (
            8.0 * (value(params + shift) - value(params - shift))
            - (value(params + 2 * shift) - value(params - 2 * shift))
        ) / (12.0 * step)
        assert abs(grad[index] - numeric) < 1e-8 * max(1.0, abs(numeric))


def test_predict_matches_from_scratch_gp():
    rng = np.random.default_rng(4)
    inputs = rng.normal(size=(40, 2))
    targets = smooth_function(inputs)
    hyper = gp.GPHyperparameters(
        np.log([[0.8, 1.2], [1.5, 0.6]]), np.log([1.0, 0.7]), np.log([0.05, 0.1])
    )
    model = gp.build_model(inputs, targets, hyper)
    points = rng.normal(size=(15, 2)) * 2.0
    mean, variance = model.predict(points)
    ref_mean, ref_variance = reference_latent(inputs, targets, hyper, points)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(variance, ref_variance, rtol=1e-8, atol=1e-11)
    assert model.jitter.tolist() == [0.0, 0.0]


@pytest.fixture(scope="module")
def calibration_data():
    rng = np.random.default_rng(5)
    inputs = rng.uniform(-3.0, 3.0, size=(250, 2))
    targets = smooth_function(inputs) + 0.1 * rng.normal(size=(250, 2))
    return inputs, targets, gp.fit(inputs, targets, seed=0)


def test_fit_is_calibrated_on_held_out_data(calibration_data):
    _, _, model = calibration_data
    assert all(model.fit_info.converged)
    rng = np.random.default_rng(55)
    held_out = rng.uniform(-3.0, 3.0, size=(2000, 2))
    observed = smooth_function(held_out) + 0.1 * rng.normal(size=(2000, 2))
    mean, variance = model.predict(held_out)
    noise = np.exp(2.0 * model.hyperparameters.log_noise_std)
    standardized = (observed - mean) / np.sqrt(variance + noise)
    assert np.all(np.abs(standardized.mean(axis=0)) < 0.1)
    assert np.all(np.abs(standardized.var(axis=0) - 1.0) < 0.2)
    # The learned noise level is the true one within 20 %.
    np.testing.assert_allclose(np.exp(model.hyperparameters.log_noise_std), 0.1, rtol=0.2)


def test_warm_start_reaches_the_same_optimum_quickly(calibration_data):
    inputs, targets, cold = calibration_data
    warm = gp.fit(inputs, targets, seed=0, init=cold.hyperparameters)
    assert warm.fit_info.warm_started and not cold.fit_info.warm_started
    assert np.all(warm.fit_info.iterations <= 3)
    assert np.all(warm.fit_info.nlml <= cold.fit_info.nlml + 1e-6)
    # Deterministic: the same call gives the same model; restarts never do worse.
    again = gp.fit(inputs, targets, seed=0)
    np.testing.assert_array_equal(again.hyperparameters.log_lengthscales,
                                  cold.hyperparameters.log_lengthscales)  # fmt: skip
    restarted = gp.fit(inputs, targets, seed=3, restarts=1, max_iterations=100)
    objective = restarted.fit_info.nlml + restarted.fit_info.penalty
    assert np.all(objective <= cold.fit_info.nlml + cold.fit_info.penalty + 1e-6)


def test_all_noise_warm_start_is_refitted_from_the_data(calibration_data):
    # Length-scales far below the inputs' spacing make K diagonal: the fit calls every target
    # noise, and their gradients vanish, so a warm start there cannot leave.
    inputs, targets, cold = calibration_data
    target_std = targets.std(axis=0)
    all_noise = gp.GPHyperparameters(
        log_lengthscales=np.log(1e-3 * np.tile(inputs.std(axis=0), (2, 1))),
        log_signal_std=np.log(1e-2 * target_std),
        log_noise_std=np.log(target_std),
    )
    kept = gp.fit(inputs, targets, init=all_noise, min_warm_signal_to_noise=0.0)
    hyper = kept.hyperparameters
    assert np.all(hyper.log_signal_std < hyper.log_noise_std) and kept.fit_info.cold_refits == ()
    refitted = gp.fit(inputs, targets, init=all_noise)
    assert refitted.fit_info.cold_refits == (0, 1)
    assert np.all(refitted.fit_info.nlml < kept.fit_info.nlml - 100.0)
    np.testing.assert_allclose(refitted.fit_info.nlml, cold.fit_info.nlml, atol=1e-3)
    # A healthy warm start is not refitted.
    assert gp.fit(inputs, targets, init=cold.hyperparameters).fit_info.cold_refits == ()


def test_barrier_keeps_signal_to_noise_and_lengthscales_bounded():
    # Noise-free targets that ignore inputs 2 and 3: unpenalized ML-II drives the noise to the
    # floor and their length-scales to infinity.
    rng = np.random.default_rng(7)
    inputs = rng.uniform(-2.0, 2.0, size=(30, 3))
    targets = np.sin(2.0 * inputs[:, :1])
    model = gp.fit(inputs, targets, seed=0, max_signal_to_noise=100.0, noise_floor=1e-6)
    hyper = model.hyperparameters
    # The barrier is soft: the likelihood's pull (at most about n per unit log) balances the
    # barrier's slope 30 u^29 / log(threshold) a little past u = 1, well below threshold^1.15.
    snr = np.exp(hyper.log_signal_std - hyper.log_noise_std)
    assert 30.0 < snr[0] < 100.0**1.15
    ratio = np.exp(hyper.log_lengthscales[0, 1:]) / inputs[:, 1:].std(axis=0)
    assert np.all(30.0 < ratio) and np.all(ratio < 100.0**1.15)


@pytest.mark.parametrize(
    "case", ["duplicated", "constant_zero", "constant_offset", "five_points", "constant_input"]
)
def test_fit_is_robust_to_degenerate_data(case):
    rng = np.random.default_rng(8)
    inputs = rng.normal(size=(30, 3))
    targets = np.sin(inputs[:, :2])
    if case == "duplicated":
        inputs, targets = np.repeat(inputs[:10], 3, axis=0), np.repeat(targets[:10], 3, axis=0)
    elif case == "constant_zero":
        targets = np.zeros_like(targets)
    elif case == "constant_offset":
        targets = np.full_like(targets, 3.5)
    elif case == "five_points":
        inputs, targets = inputs[:5], targets[:5]
    elif case == "constant_input":
        inputs[:, 1] = 2.0
    model = gp.fit(inputs, targets, seed=0, max_iterations=100)
    for value in model.hyperparameters:
        assert np.all(np.isfinite(value))
    assert np.all(np.exp(model.hyperparameters.log_noise_std) >= 1e-4 * (1 - 1e-12))
    assert np.all(np.isfinite(model.fit_info.nlml))
    mean, variance = model.predict(rng.normal(size=(10, 3)))
    assert np.all(np.isfinite(mean)) and np.all(variance >= 0)
    moments = gp.moment_match(model, np.zeros(3), 0.3 * np.eye(3))
    assert all(np.all(np.isfinite(moment)) for moment in moments)
    if case == "constant_offset":
        np.testing.assert_allclose(mean, 3.5, rtol=1e-2)


def test_cholesky_failure_is_retried_with_recorded_jitter():
    rng = np.random.default_rng(9)
    inputs = np.repeat(rng.normal(size=(15, 3)), 2, axis=0)
    targets = np.sin(inputs[:, :2])
    # Noise far below double precision of the signal: the Gram matrix of duplicated points is
    # singular to working precision.
    hyper = gp.GPHyperparameters(np.zeros((2, 3)), np.zeros(2), np.full(2, -40.0))
    model = gp.build_model(inputs, targets, hyper)
    assert np.all(model.jitter > 0)
    mean, variance = model.predict(inputs)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(variance))
    np.testing.assert_allclose(mean, targets, atol=1e-3)
    fitted = gp.fit(inputs, targets, noise_floor=1e-12, max_signal_to_noise=1e9, seed=0)
    assert np.all(np.isfinite(fitted.fit_info.nlml))
    assert np.all(fitted.fit_info.max_jitter[fitted.fit_info.jitter_retries > 0] > 0)


def cartpole_transitions(rng, count, noise_std=0.01):
    """Cart-pole transitions (dt = 0.1 s) from uniform random states and forces.

    GP inputs are [x, dx, dtheta, sin theta, cos theta, u], targets the state change plus
    measurement noise.
    """
    from pilco_cli.systems import get_system, step

    system = get_system("cartpole")
    states = np.column_stack(
        [
            rng.uniform(-1.0, 1.0, count),
            rng.uniform(-2.0, 2.0, count),
            rng.uniform(-4.0, 4.0, count),
            rng.uniform(-np.pi, np.pi, count),
        ]
    )
    forces = rng.uniform(-10.0, 10.0, size=(count, 1))
    following = step(system, system.default_params(), states, forces, 0.1)
    inputs = np.column_stack([states[:, :3], np.sin(states[:, 3]), np.cos(states[:, 3]), forces])
    return inputs, following - states + noise_std * rng.normal(size=states.shape)


def test_fit_on_cartpole_transitions_is_calibrated():
    rng = np.random.default_rng(0)
    inputs, targets = cartpole_transitions(rng, 300)
    model = gp.fit(inputs, targets, seed=0)
    np.testing.assert_allclose(np.exp(model.hyperparameters.log_noise_std), 0.01, rtol=0.2)
    held_out, observed = cartpole_transitions(rng, 2000)
    mean, variance = model.predict(held_out)
    noise = np.exp(2.0 * model.hyperparameters.log_noise_std)
    standardized = (observed - mean) / np.sqrt(variance + noise)
    # Pooled over the four targets: mean 0 and variance 1 within 20 %. Per target the bound is
    # looser: the stationary SE-ARD model of these non-stationary dynamics is a little
    # overconfident in places, most for the angular acceleration (variance 1.2-1.46 over
    # seeds 0-9).
    assert abs(standardized.mean()) < 0.1
    assert abs(standardized.var() - 1.0) < 0.2
    assert np.all(np.abs(standardized.mean(axis=0)) < 0.2)
    assert np.all(np.abs(standardized.var(axis=0) - 1.0) < 0.6)
