"""FITC sparse GP (eqs. 2.29-2.31) and the fit of its inducing inputs (section 3.8.1, Algorithm 5).

The references are independent: a dense NumPy FITC written from the textbook formulas with
n x n matrices (``Q_nn + Gamma``, ``B = K_MM + K_Mn Gamma^{-1} K_nM``, ``np.linalg.solve``), the
full GP, Monte Carlo over Gaussian inputs, finite differences and brute-force recomputation.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pilco_cli import gp
from pilco_cli._jax import jax, jnp
from pilco_cli.gp.sparse import (
    FitcProblem,
    build_sparse_model,
    nlml_per_target_jit,
    sparse_nlml,
)
from pilco_cli.gp.sparse_fit import (
    _InducingObjective,
    fit_sparse,
    initial_inducing_inputs,
    optimize_inducing_inputs,
)
from pilco_cli.gp.swap import (
    SwapProblem,
    addition_vectors,
    estimated_changes,
    removal_vectors,
    swap_inducing_inputs,
)
from pilco_cli.gp.training import negative_log_marginal_likelihood

NUM_POINTS, DIM, NUM_TARGETS, NUM_INDUCING = 30, 2, 2, 8
moment_match_jit = jax.jit(gp.moment_match_core)


def kernel(first, second, log_lengthscales, log_signal_std):
    """SE-ARD Gram matrix (eq. 2.2) in plain NumPy."""
    left, right = first * np.exp(-log_lengthscales), second * np.exp(-log_lengthscales)
    squared = np.sum(left**2, 1)[:, None] + np.sum(right**2, 1)[None, :] - 2.0 * left @ right.T
    return np.exp(2.0 * log_signal_std - 0.5 * np.maximum(squared, 0.0))


def dense_fitc(hyper, inducing, inputs, targets, jitters):
    """Per target: NLML of N(y | 0, Q_nn + Gamma_FITC), B^-1 K_Mn Gamma^-1 y, K_MM^-1 - B^-1."""
    nlmls, betas, inverses = [], [], []
    for a in range(targets.shape[1]):
        ell, sf, sn = (hyper.log_lengthscales[a], hyper.log_signal_std[a], hyper.log_noise_std[a])
        k_mm = kernel(inducing, inducing, ell, sf) + jitters[a] * np.eye(len(inducing))
        k_mn = kernel(inducing, inputs, ell, sf)
        q_nn = k_mn.T @ np.linalg.solve(k_mm, k_mn)
        gamma = np.exp(2 * sf) - np.diag(q_nn) + np.exp(2 * sn)
        covariance = q_nn + np.diag(gamma)
        y = targets[:, a]
        _, log_det = np.linalg.slogdet(covariance)
        nlmls.append(
            0.5 * log_det
            + 0.5 * y @ np.linalg.solve(covariance, y)
            + 0.5 * len(y) * np.log(2 * np.pi)
        )
        b = k_mm + (k_mn / gamma) @ k_mn.T
        betas.append(np.linalg.solve(b, (k_mn / gamma) @ y))
        inverses.append(np.linalg.inv(k_mm) - np.linalg.inv(b))
    return np.array(nlmls), np.array(betas), np.array(inverses)


def problem(seed, num_points=NUM_POINTS, noise=0.1, scale=1.0):
    rng = np.random.default_rng(seed)
    inputs = scale * rng.normal(size=(num_points, DIM))
    mixing = rng.normal(size=(DIM, NUM_TARGETS))
    targets = np.sin(1.5 * inputs @ mixing) + 0.3 * np.cos(inputs[:, :1])
    targets += noise * rng.normal(size=targets.shape)
    hyper = gp.GPHyperparameters(
        np.log(rng.uniform(0.6, 1.2, size=(NUM_TARGETS, DIM))),
        np.log(rng.uniform(0.7, 1.3, size=NUM_TARGETS)),
        np.full(NUM_TARGETS, np.log(noise)),
    )
    return rng, inputs, targets, hyper


def full_nlml(hyper, inputs, targets):
    total = 0.0
    for a in range(targets.shape[1]):
        params = np.concatenate(
            [hyper.log_lengthscales[a], [hyper.log_signal_std[a], hyper.log_noise_std[a]]]
        )
        total += float(
            negative_log_marginal_likelihood(
                jnp.asarray(params), jnp.asarray(inputs), jnp.asarray(targets[:, a]), 0.0
            )
        )
    return total


@pytest.mark.slow
def test_inducing_inputs_at_the_training_inputs_reproduce_the_full_gp():
    rng, inputs, targets, hyper = problem(0, num_points=25, scale=1.5)
    full = gp.build_model(inputs, targets, hyper)
    tests = rng.normal(size=(9, DIM))
    mu = np.array([0.2, -0.3])
    sigma = np.array([[0.4, 0.1], [0.1, 0.3]])
    full_moments = gp.moment_match(full, mu, sigma, pad_to=25)
    full_mean, full_var = full.predict(tests)

    # Without jitter, Q_nn = K_nn and Gamma = sigma_eps^2 I: the FITC model is the full GP.
    exact = build_sparse_model(inputs, targets, hyper, inputs, jitter_floor=0.0)
    assert np.all(exact.jitter == 0.0)
    mean, var = exact.predict(tests)
    np.testing.assert_allclose(mean, full_mean, atol=1e-9)
    np.testing.assert_allclose(var, full_var, atol=1e-9)
    np.testing.assert_allclose(exact.nlml, full_nlml(hyper, inputs, targets), rtol=1e-11)
    moments = moment_match_jit(exact.predictive(pad_to=25), mu, sigma)
    for got, want in zip(moments, full_moments, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-9)

    # The default jitter delta = 1e-8 alpha^2 on K_MM leaves K_nn - Q_nn = delta K (K + delta)^-1
    # (eigenvalues <= delta) and so perturbs Q_nn + Gamma by O(delta): relative to the noise
    # variance, O(delta / sigma_eps^2) = O(1e-6) changes in the predictions.
    default = build_sparse_model(inputs, targets, hyper, inputs)
    relative = np.max(default.jitter) / np.exp(2 * hyper.log_noise_std).min()
    assert 0 < relative < 1e-5
    mean, var = default.predict(tests)
    np.testing.assert_allclose(mean, full_mean, atol=10 * relative)
    np.testing.assert_allclose(var, full_var, atol=10 * relative)
    moments = moment_match_jit(default.predictive(pad_to=25), mu, sigma)
    for got, want in zip(moments, full_moments, strict=True):
        np.testing.assert_allclose(got, want, atol=10 * relative)


def test_nlml_and_predictive_weights_match_the_dense_textbook_fitc():
    rng, inputs, targets, hyper = problem(1)
    inducing = rng.normal(size=(NUM_INDUCING, DIM))
    model = build_sparse_model(inputs, targets, hyper, inducing)
    nlmls, betas, inverses = dense_fitc(hyper, inducing, inputs, targets, model.jitter)
    np.testing.assert_allclose(model.nlml, nlmls.sum(), rtol=1e-10)
    assert sparse_nlml(hyper, inducing, inputs, targets) == model.nlml
    np.testing.assert_allclose(model.beta, betas, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(model.inv_gram, inverses, rtol=1e-7, atol=1e-8)

    # A masked inducing input is removed exactly.
    mask = np.ones(NUM_INDUCING)
    mask[3] = 0.0
    hyper_jax = gp.GPHyperparameters(*(jnp.asarray(value) for value in hyper))
    masked = nlml_per_target_jit(
        jnp.asarray(inducing),
        jnp.asarray(mask),
        jnp.asarray(inputs),
        jnp.asarray(targets),
        hyper_jax,
        jnp.asarray(model.jitter),
    )
    reduced, _, _ = dense_fitc(hyper, np.delete(inducing, 3, 0), inputs, targets, model.jitter)
    np.testing.assert_allclose(np.asarray(masked), reduced, rtol=1e-10)


def test_moment_matching_the_sparse_representation_agrees_with_monte_carlo():
    rng, inputs, targets, hyper = problem(2)
    inducing = inputs[rng.choice(NUM_POINTS, NUM_INDUCING, replace=False)]
    model = build_sparse_model(inputs, targets, hyper, inducing)
    _, betas, inverses = dense_fitc(hyper, inducing, inputs, targets, model.jitter)
    mu = np.array([0.3, -0.2])
    sigma = np.array([[0.5, 0.2], [0.2, 0.4]])
    mean, covariance, input_output = (
        np.asarray(value) for value in moment_match_jit(model.predictive(), mu, sigma)
    )

    samples = rng.multivariate_normal(mu, sigma, size=400_000)
    means = np.empty((len(samples), NUM_TARGETS))
    variances = np.empty((len(samples), NUM_TARGETS))
    for a in range(NUM_TARGETS):  # eqs. (2.30)-(2.31) with the dense weights
        cross = kernel(samples, inducing, hyper.log_lengthscales[a], hyper.log_signal_std[a])
        means[:, a] = cross @ betas[a]
        variances[:, a] = np.exp(2 * hyper.log_signal_std[a]) - np.sum(
            (cross @ inverses[a]) * cross, axis=1
        )
    centred = means - means.mean(0)
    offsets = samples - samples.mean(0)
    # Per-sample contributions whose averages are the moments; their spread gives the MC error.
    contributions = {
        "mean": (mean, means),
        "covariance": (
            covariance,
            centred[:, :, None] * centred[:, None, :]
            + np.eye(NUM_TARGETS)[None] * variances[:, :, None],
        ),
        "input_output": (input_output, offsets[:, :, None] * centred[:, None, :]),
    }
    for name, (exact, terms) in contributions.items():
        estimate = terms.mean(0)
        standard_error = terms.std(0) / np.sqrt(len(samples))
        tolerance = np.maximum(4 * standard_error, 0.01 * np.abs(exact))
        assert np.all(np.abs(estimate - exact) <= tolerance), (name, estimate, exact)


def test_nlml_gradient_matches_finite_differences():
    rng, inputs, targets, hyper = problem(3)
    inducing = rng.normal(size=(5, DIM))
    objective = _InducingObjective(FitcProblem(hyper, inputs, targets, 1e-8), inducing.shape)
    value, gradient = objective(inducing.ravel())
    assert value == pytest.approx(sparse_nlml(hyper, inducing, inputs, targets), rel=1e-12)
    step = 1e-3
    numeric = np.empty(inducing.size)
    for index in range(inducing.size):

        def shifted(amount, index=index):
            moved = inducing.ravel().copy()
            moved[index] += amount
            return sparse_nlml(hyper, moved.reshape(inducing.shape), inputs, targets)

        numeric[index] = (  # fourth-order central difference
            8 * (shifted(step) - shifted(-step)) - (shifted(2 * step) - shifted(-2 * step))
        ) / (12 * step)
    np.testing.assert_allclose(gradient, numeric, rtol=1e-6, atol=1e-6 * np.abs(numeric).max())


def test_optimizing_inducing_inputs_decreases_the_nlml():
    rng, inputs, targets, hyper = problem(4)
    start = rng.normal(size=(NUM_INDUCING, DIM))
    before = sparse_nlml(hyper, start, inputs, targets)
    optimized, result = optimize_inducing_inputs(hyper, start, inputs, targets, max_iterations=50)
    after = sparse_nlml(hyper, optimized, inputs, targets)
    assert result.nit > 0
    assert after < before - 1.0


def test_fit_sparse_stages_never_increase_the_nlml_and_are_reproducible():
    _, inputs, targets, hyper = problem(5)
    full = gp.build_model(inputs, targets, hyper)
    model = fit_sparse(full, NUM_INDUCING, rng=np.random.default_rng(7), max_iterations=30)
    info = model.fit_info
    assert info["nlml"] <= info["nlml_after_swaps"] <= info["nlml_initial"]
    assert info["nlml"] < info["nlml_initial"] and not info["warm_started"]
    assert model.nlml == info["nlml"] == sparse_nlml(hyper, model.inducing_inputs, inputs, targets)
    assert model.num_points == NUM_INDUCING and model.beta.shape == (NUM_TARGETS, NUM_INDUCING)
    again = fit_sparse(full, NUM_INDUCING, rng=np.random.default_rng(7), max_iterations=30)
    np.testing.assert_array_equal(again.inducing_inputs, model.inducing_inputs)
    # Rebuilding from the stored inducing inputs restores the model exactly.
    rebuilt = build_sparse_model(inputs, targets, hyper, model.inducing_inputs)
    np.testing.assert_array_equal(rebuilt.beta, model.beta)
    np.testing.assert_array_equal(rebuilt.inv_gram, model.inv_gram)
    assert rebuilt.nlml == model.nlml
    with pytest.raises(ValueError):
        model.beta[0, 0] = 1.0
    # A warm start keeps the given inducing inputs as the starting point.
    warm = fit_sparse(
        full,
        NUM_INDUCING,
        rng=np.random.default_rng(8),
        init_inducing=model.inducing_inputs,
        max_iterations=30,
    )
    assert warm.fit_info["warm_started"]
    assert warm.fit_info["nlml_initial"] == pytest.approx(model.nlml, rel=1e-12)
    assert warm.nlml <= model.nlml


def test_without_location_iterations_the_inducing_inputs_are_training_inputs():
    """model.sparse.location_iterations: 0: Algorithm 5's swaps alone, no L-BFGS-B moves."""
    _, inputs, targets, hyper = problem(5)
    full = gp.build_model(inputs, targets, hyper)
    model = fit_sparse(full, NUM_INDUCING, rng=np.random.default_rng(7), max_iterations=0)
    info = model.fit_info
    assert (info["iterations"], info["evaluations"]) == (0, 0)
    assert info["nlml"] == info["nlml_after_swaps"] <= info["nlml_initial"]
    distances = np.linalg.norm(model.inducing_inputs[:, None] - inputs[None], axis=-1)
    assert np.all(distances.min(axis=1) == 0.0)  # every inducing input is a training input
    moved = fit_sparse(full, NUM_INDUCING, rng=np.random.default_rng(7), max_iterations=30)
    np.testing.assert_array_equal(moved.fit_info["nlml_after_swaps"], info["nlml_after_swaps"])
    assert moved.nlml < model.nlml  # the locations' iterations go on from the same swaps
    assert np.any(
        np.linalg.norm(moved.inducing_inputs[:, None] - inputs[None], axis=-1).min(axis=1) > 0.0
    )


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.3, 3.0), offset=st.floats(-2.0, 2.0))
def test_swaps_never_increase_the_exact_nlml(seed, scale, offset):
    rng, inputs, targets, hyper = problem(seed, scale=scale)
    start = offset + rng.normal(size=(NUM_INDUCING, DIM))
    start[1] = start[0]  # a duplicated inducing input
    result = swap_inducing_inputs(hyper, start, inputs, targets, max_swaps=5, jitter_floor=1e-8)
    assert result.nlml_start == sparse_nlml(hyper, start, inputs, targets)
    assert result.nlml == sparse_nlml(hyper, result.inducing_inputs, inputs, targets)
    assert result.nlml <= result.nlml_start
    if result.swaps:
        assert result.nlml < result.nlml_start
    # Every row is either one of the start's or a training input (swapped in).
    for row in result.inducing_inputs:
        assert np.any(np.all(row == start, axis=1)) or np.any(np.all(row == inputs, axis=1))


def test_swaps_move_inducing_inputs_from_an_empty_region_to_the_data():
    rng, inputs, targets, hyper = problem(6)
    start = 8.0 + 0.5 * rng.normal(size=(NUM_INDUCING, DIM))  # far from every training input
    result = swap_inducing_inputs(hyper, start, inputs, targets, max_swaps=4, jitter_floor=1e-8)
    assert result.swaps == 4
    assert result.nlml < result.nlml_start - 10.0
    swapped_in = [np.any(np.all(row == inputs, axis=1)) for row in result.inducing_inputs]
    assert sum(swapped_in) == 4


@pytest.mark.parametrize("lengthscale", [1.0, 80.0])
def test_one_swap_is_the_brute_force_swap_of_algorithm_5(lengthscale):
    # Long length-scales make the data redundant: every training input is then explained by the
    # inducing inputs up to a Schur complement k(x, x) - Q_xx below 1e-6 alpha^2.
    rng, inputs, targets, hyper = problem(11, noise=0.01)
    hyper = hyper._replace(log_lengthscales=np.full((NUM_TARGETS, DIM), np.log(lengthscale)))
    start = inputs[rng.choice(NUM_POINTS, NUM_INDUCING, replace=False)]
    state = SwapProblem(hyper, inputs, targets, 1e-8)
    ones = np.ones(NUM_INDUCING)
    removals = []
    for index in range(NUM_INDUCING):
        mask = ones.copy()
        mask[index] = 0.0
        removals.append(state.nlml(start, mask))
    removed = int(np.argmin(removals))  # lines 4-8 of Algorithm 5
    additions = []
    for row in inputs:  # lines 9-12, over every training input
        candidate = start.copy()
        candidate[removed] = row
        additions.append(state.nlml(candidate, ones))
    before = state.nlml(start, ones)
    assert min(additions) < before
    result = swap_inducing_inputs(hyper, start, inputs, targets, max_swaps=1, jitter_floor=1e-8)
    assert result.swaps == 1
    assert result.nlml == pytest.approx(min(additions), rel=1e-12, abs=1e-12)
    if lengthscale > 10:
        mask = ones.copy()
        mask[removed] = 0.0
        whitened = state.statistics(start, mask)[1][4]
        schur = np.exp(2 * hyper.log_signal_std)[:, None] - np.sum(whitened**2, axis=1)
        assert np.max(schur / np.exp(2 * hyper.log_signal_std)[:, None]) < 1e-6


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_estimated_nlml_changes_are_exact_with_every_coordinate(sign):
    rng, inputs, targets, hyper = problem(7)
    inducing = rng.normal(size=(NUM_INDUCING, DIM))
    state = SwapProblem(hyper, inputs, targets, 1e-8)
    mask = np.ones(NUM_INDUCING)
    if sign > 0:
        mask[2] = 0.0  # add candidates to the set without inducing input 2
    base = state.nlml(inducing, mask)
    jitters, (gamma, projector, weights, diagonal, whitened, chol_inv) = state.statistics(
        inducing, mask
    )
    candidates = NUM_INDUCING if sign < 0 else NUM_POINTS
    exact = np.empty(candidates)
    for index in range(candidates):
        if sign < 0:
            reduced = mask.copy()
            reduced[index] = 0.0
            exact[index] = state.nlml(inducing, reduced) - base
        else:
            moved = inducing.copy()
            moved[2] = inputs[index]
            exact[index] = state.nlml(moved, np.ones(NUM_INDUCING)) - base
    # All coordinates: exact; 16: the estimate used to rank (same best candidate); 0: rank-one
    # part exact, diagonal first order (only finite is asserted: it is a poor estimate).
    for coordinates, tolerance in ((NUM_POINTS, 1e-9), (16, 0.05), (0, None)):
        estimate = np.zeros(candidates)
        for a in range(NUM_TARGETS):
            if sign < 0:
                vectors = removal_vectors(whitened[a], chol_inv[a])
            else:
                gram = kernel(inputs, inputs, hyper.log_lengthscales[a], hyper.log_signal_std[a])
                signal = np.exp(2 * hyper.log_signal_std[a])
                vectors, valid = addition_vectors(whitened[a], gram, signal + jitters[a], 0.0)
                assert valid.all()
            estimate += estimated_changes(
                gamma[a], projector[a], weights[a], diagonal[a], vectors, sign, coordinates
            )
        if tolerance is None:
            assert np.all(np.isfinite(estimate))
            continue
        np.testing.assert_allclose(estimate, exact, atol=tolerance * max(1.0, np.abs(exact).max()))
        assert np.argmin(estimate) == np.argmin(exact)


def test_padded_inducing_rows_are_exact_no_ops():
    rng, inputs, targets, hyper = problem(8)
    model = build_sparse_model(inputs, targets, hyper, rng.normal(size=(NUM_INDUCING, DIM)))
    exact = model.predictive(pad_to=NUM_INDUCING)
    padded = model.predictive()
    assert padded.inputs.shape == (gp.bucket_size(NUM_INDUCING), DIM)
    assert np.all(np.asarray(padded.beta)[:, NUM_INDUCING:] == 0.0)
    assert np.all(np.asarray(padded.inv_gram)[:, NUM_INDUCING:, :] == 0.0)
    assert np.all(np.asarray(padded.inv_gram)[:, :, NUM_INDUCING:] == 0.0)
    mu, sigma = jnp.asarray([0.1, -0.4]), jnp.asarray([[0.3, 0.05], [0.05, 0.2]])

    def objective(pred, mu, sigma):
        mean, covariance, input_output = gp.moment_match_core(pred, mu, sigma)
        return jnp.sum(mean) + jnp.sum(covariance**2) + jnp.sum(jnp.sin(input_output))

    value_and_grad = jax.jit(jax.value_and_grad(objective, argnums=(1, 2)))
    value_exact, grads_exact = value_and_grad(exact, mu, sigma)
    value_padded, grads_padded = value_and_grad(padded, mu, sigma)
    np.testing.assert_allclose(value_padded, value_exact, rtol=1e-12)
    for got, want in zip(grads_padded, grads_exact, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-13)
    with pytest.raises(ValueError):
        model.predictive(pad_to=NUM_INDUCING - 1)


@pytest.mark.slow
def test_duplicated_inputs_tiny_and_full_sized_inducing_sets():
    rng, inputs, targets, hyper = problem(9)
    inputs[10:20] = inputs[:10]  # duplicated training inputs with different targets
    full = gp.build_model(inputs, targets, hyper)
    tests = rng.normal(size=(5, DIM))
    for count in (1, NUM_POINTS):
        init = np.repeat(inputs[:1], count, axis=0)  # every inducing input on one point
        model = fit_sparse(
            full,
            count,
            rng=np.random.default_rng(0),
            init_inducing=init,
            max_iterations=20,
            max_swaps=3,
        )
        mean, var = model.predict(tests)
        assert np.all(np.isfinite(mean)) and np.all(var >= 0.0)
        assert np.isfinite(model.nlml) and model.nlml <= model.fit_info["nlml_initial"]
        _, covariance, _ = moment_match_jit(model.predictive(), jnp.zeros(DIM), 0.3 * jnp.eye(DIM))
        assert np.linalg.eigvalsh(np.asarray(covariance)).min() > 0.0
    # Coincident inducing inputs make K_MM singular: without a jitter floor the ladder adds one.
    # A pair of coincident inducing inputs with jitter delta acts as one with delta / 2, so the
    # model is that of the distinct inducing inputs up to O(delta).
    coincident = build_sparse_model(
        inputs, targets, hyper, np.repeat(inputs[:3], 2, axis=0), jitter_floor=0.0
    )
    assert np.all(coincident.jitter > 0.0) and np.isfinite(coincident.nlml)
    np.testing.assert_allclose(
        coincident.nlml,
        dense_fitc(hyper, inputs[:3], inputs, targets, coincident.jitter)[0].sum(),
        rtol=1e-6,
    )
    with pytest.raises(ValueError):
        fit_sparse(full, NUM_POINTS + 1, rng=np.random.default_rng(0))
    with pytest.raises(ValueError):
        build_sparse_model(inputs, targets, hyper, np.zeros((0, DIM)))


def test_initial_inducing_inputs_warm_start_and_top_up():
    rng, inputs, _, _ = problem(10)
    previous = rng.normal(size=(5, DIM))
    chosen = initial_inducing_inputs(inputs, 8, np.random.default_rng(1), previous)
    np.testing.assert_array_equal(chosen[:5], previous)
    assert all(np.any(np.all(row == inputs, axis=1)) for row in chosen[5:])
    np.testing.assert_array_equal(
        initial_inducing_inputs(inputs, 3, np.random.default_rng(1), previous), previous[:3]
    )
    drawn = initial_inducing_inputs(inputs, 8, np.random.default_rng(2))
    assert len({tuple(row) for row in drawn}) == 8
    np.testing.assert_array_equal(
        drawn, initial_inducing_inputs(inputs, 8, np.random.default_rng(2))
    )
