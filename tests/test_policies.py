"""Sine squashing (report eqs. 3.7-3.8), linear (3.9) and RBF (3.10-3.12) policies.

Evidence: Monte Carlo with 200,000 samples from a fixed seed (strongly correlated inputs), the
deterministic limit, and central finite differences of the moments w.r.t. the policy parameters.
"""

from __future__ import annotations

import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from pilco_cli._jax import jax, jnp
from pilco_cli.errors import PilcoUserError
from pilco_cli.policies import (
    LinearPolicy,
    PolicyConfig,
    RBFPolicy,
    init_linear_policy,
    init_rbf_policy,
    policy_actions,
    policy_from_group,
    policy_moments,
    policy_to_group,
    preliminary_actions,
    preliminary_moments,
    squash,
    squash_moments,
)

SAMPLES = 200_000
MC_STANDARD_ERRORS = 4.0


def mc_scores_mean(exact, samples):
    estimate = samples.mean(axis=0)
    return np.abs(np.asarray(exact) - estimate) / (samples.std(axis=0) / np.sqrt(len(samples)))


def mc_scores_cov(exact, first, second):
    count = first.shape[0]
    first = first - first.mean(axis=0)
    second = second - second.mean(axis=0)
    estimate = first.T @ second / count
    standard_error = np.sqrt(((first**2).T @ (second**2) / count - estimate**2) / count)
    return np.abs(np.asarray(exact) - estimate) / standard_error


def assert_mc_moments(moments, inputs, outputs):
    """(mean, cov, cov[inputs, outputs]) within MC_STANDARD_ERRORS of the samples' moments."""
    mean, cov, cross = moments
    for label, score in (
        ("mean", mc_scores_mean(mean, outputs)),
        ("covariance", mc_scores_cov(cov, outputs, outputs)),
        ("input-output covariance", mc_scores_cov(cross, inputs, outputs)),
    ):
        assert score.max() < MC_STANDARD_ERRORS, f"{label}: {score.max():.1f} standard errors off"


def correlated_gaussian(rng, dim, correlation, scale):
    signs = rng.choice([-1.0, 1.0], size=dim)
    corr = correlation * np.outer(signs, signs) + (1 - correlation) * np.eye(dim)
    scales = scale * rng.uniform(0.6, 1.4, size=dim)
    return rng.normal(size=dim), scales[:, None] * corr * scales[None, :]


CONFIG = PolicyConfig(u_max=(2.0, 5.0))


@pytest.mark.parametrize("correlation", [0.0, 0.9, -0.9])
def test_squash_matches_monte_carlo(correlation):
    rng = np.random.default_rng(5)
    mean = np.array([0.4, -1.1])
    stds = np.array([0.9, 1.3])
    cov = stds[:, None] * np.array([[1.0, correlation], [correlation, 1.0]]) * stds[None, :]
    exact = squash_moments(jnp.asarray(mean), jnp.asarray(cov), CONFIG.u_max)
    u_tilde = rng.multivariate_normal(mean, cov, size=SAMPLES)
    actions = np.asarray(squash(jnp.asarray(u_tilde), CONFIG.u_max))
    assert_mc_moments(exact, u_tilde, actions)
    assert np.all(np.abs(actions) <= np.asarray(CONFIG.u_max))


def test_linear_policy_matches_monte_carlo_with_joint_action_covariance():
    rng = np.random.default_rng(7)
    input_dim = 5
    mean, cov = correlated_gaussian(rng, input_dim, 0.9, 0.5)
    first_row = rng.normal(0.0, 0.8, size=input_dim)
    second_row = -0.8 * first_row + rng.normal(0.0, 0.3, size=input_dim)
    policy = LinearPolicy(
        weights=jnp.asarray(np.stack([first_row, second_row])), offset=jnp.asarray([0.3, -0.5])
    )
    exact = policy_moments(policy, CONFIG, jnp.asarray(mean), jnp.asarray(cov))
    inputs = rng.multivariate_normal(mean, cov, size=SAMPLES)
    actions = np.asarray(policy_actions(policy, CONFIG, jnp.asarray(inputs)))
    assert_mc_moments(exact, inputs, actions)

    # The two actions are strongly coupled through the correlated state: the joint covariance is
    # far from diagonal, and ignoring the coupling would be detected.
    action_cov = np.asarray(exact[1])
    correlation = action_cov[0, 1] / np.sqrt(action_cov[0, 0] * action_cov[1, 1])
    assert abs(correlation) > 0.3
    decoupled = np.diag(np.diag(action_cov))
    assert mc_scores_cov(decoupled, actions, actions).max() > 10 * MC_STANDARD_ERRORS


def rbf_example(rng, input_dim=3, basis_functions=20, action_dim=2):
    """An RBF policy with targets large enough for strongly nonlinear, saturating actions."""
    policy = init_rbf_policy(
        rng, basis_functions, np.zeros(input_dim), np.eye(input_dim), action_dim, [0.8, 1.0, 1.3]
    )
    return policy._replace(pseudo_targets=3.0 * policy.pseudo_targets / 0.1)


@pytest.fixture(scope="module")
def rbf_case():
    rng = np.random.default_rng(13)
    policy = rbf_example(rng)
    mean, cov = correlated_gaussian(rng, 3, 0.85, 0.7)
    mean = 0.3 * mean
    return policy, jnp.asarray(mean), jnp.asarray(cov), rng


@pytest.mark.slow
def test_rbf_preliminary_moments_match_monte_carlo(rbf_case):
    """The deterministic GP of eqs. 3.11-3.12 (moment matching without model variance)."""
    policy, mean, cov, rng = rbf_case
    exact = preliminary_moments(policy, CONFIG, mean, cov)
    inputs = rng.multivariate_normal(np.asarray(mean), np.asarray(cov), size=SAMPLES)
    u_tilde = np.asarray(preliminary_actions(policy, CONFIG, jnp.asarray(inputs)))
    assert np.all(np.asarray(exact[1]).diagonal() > 0.5)  # genuinely spread over the sine
    assert_mc_moments(exact, inputs, u_tilde)


def test_rbf_policy_squashes_the_moment_matched_preliminary_action(rbf_case):
    """Layer by layer: with (x, u~) jointly Gaussian at the moments of the RBF network, the
    squashed action's moments and cov[x, u] agree with Monte Carlo of that Gaussian."""
    policy, mean, cov, rng = rbf_case
    u_tilde_mean, u_tilde_cov, cross = preliminary_moments(policy, CONFIG, mean, cov)
    joint_mean = np.concatenate([mean, u_tilde_mean])
    joint_cov = np.block([[cov, cross], [cross.T, u_tilde_cov]])
    joint = rng.multivariate_normal(joint_mean, joint_cov, size=SAMPLES)
    inputs, u_tilde = joint[:, :3], joint[:, 3:]
    actions = np.asarray(squash(jnp.asarray(u_tilde), CONFIG.u_max))
    assert_mc_moments(policy_moments(policy, CONFIG, mean, cov), inputs, actions)


@pytest.mark.parametrize("kind", ["linear", "rbf"])
def test_actions_equal_moment_mean_at_zero_covariance(kind):
    rng = np.random.default_rng(17)
    if kind == "linear":
        policy = init_linear_policy(rng, 3, 2)
        policy = policy._replace(weights=10 * policy.weights)
    else:
        policy = rbf_example(rng)
    inputs = rng.normal(size=(6, 3))
    actions = policy_actions(policy, CONFIG, jnp.asarray(inputs))
    assert actions.shape == (6, 2)
    for point, action in zip(inputs, np.asarray(actions), strict=True):
        mean, cov, cross = policy_moments(policy, CONFIG, jnp.asarray(point), jnp.zeros((3, 3)))
        np.testing.assert_allclose(mean, action, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(cov, 0.0, atol=1e-10)
        np.testing.assert_allclose(cross, 0.0, atol=1e-15)


@pytest.mark.parametrize("kind", ["linear", pytest.param("rbf", marks=pytest.mark.slow)])
def test_moment_gradients_match_central_differences(kind):
    rng = np.random.default_rng(19)
    if kind == "linear":
        policy = init_linear_policy(rng, 3, 2)
        policy = policy._replace(weights=5 * policy.weights)
    else:
        policy = rbf_example(rng, basis_functions=8)
    mean, cov = correlated_gaussian(rng, 3, 0.8, 0.6)
    mean, cov = jnp.asarray(mean), jnp.asarray(cov)
    mean_weights, cov_weights, cross_weights = (
        jnp.asarray(rng.normal(size=(2,))),
        jnp.asarray(rng.normal(size=(2, 2))),
        jnp.asarray(rng.normal(size=(3, 2))),
    )
    # Differentiated w.r.t. every policy field and the input moments (propagation needs both).
    flat, unravel = ravel_pytree((policy, mean, cov))

    @jax.jit
    def objective(flat_parameters):
        parameters, input_mean, input_cov = unravel(flat_parameters)
        u_mean, u_cov, u_cross = policy_moments(parameters, CONFIG, input_mean, input_cov)
        return (
            mean_weights @ u_mean + jnp.sum(cov_weights * u_cov) + jnp.sum(cross_weights * u_cross)
        )

    gradient = np.asarray(jax.jit(jax.grad(objective))(flat))
    step = 1e-5
    basis = np.eye(flat.shape[0])
    numeric = np.array(
        [(objective(flat + step * e) - objective(flat - step * e)) / (2 * step) for e in basis]
    )
    scale = np.abs(gradient).max()
    np.testing.assert_allclose(gradient, numeric, rtol=1e-6, atol=1e-6 * scale)
    assert scale > 1e-2


def test_initialisation_follows_footnote_20():
    rng = np.random.default_rng(23)
    linear = init_linear_policy(rng, 40, 50)
    assert linear.weights.shape == (50, 40) and linear.offset.shape == (50,)
    assert abs(float(jnp.std(linear.weights)) - 0.1) < 0.005

    input_mean = np.array([0.0, 1.0, -1.0])
    input_cov = 0.1 * np.array([[1.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 0.0]])
    rbf = init_rbf_policy(rng, 20_000, input_mean, input_cov, 2, lengthscales=[1.0, 2.0, 3.0])
    assert isinstance(rbf, RBFPolicy)
    assert rbf.centres.shape == (20_000, 3) and rbf.pseudo_targets.shape == (20_000, 2)
    np.testing.assert_allclose(np.mean(rbf.centres, axis=0), input_mean, atol=0.01)
    np.testing.assert_allclose(np.cov(np.asarray(rbf.centres).T), input_cov, atol=0.005)
    assert abs(float(jnp.std(rbf.pseudo_targets)) - 0.1) < 0.005
    np.testing.assert_allclose(np.exp(rbf.log_lengthscales), [[1.0, 2.0, 3.0]] * 2, rtol=1e-15)
    default = init_rbf_policy(rng, 5, input_mean, input_cov, 1)
    np.testing.assert_allclose(default.log_lengthscales, 0.0)


def test_policy_config_rejects_bad_bounds():
    with pytest.raises(PilcoUserError, match="u_max"):
        PolicyConfig(u_max=(1.0, 0.0))
    with pytest.raises(PilcoUserError, match="noise_std"):
        PolicyConfig(u_max=(1.0,), noise_std=0.0)


def test_stored_policies_round_trip_exactly():
    rng = np.random.default_rng(4)
    policies = [
        init_rbf_policy(rng, 5, np.zeros(3), 0.2 * np.eye(3), 2),
        init_linear_policy(rng, 3, 2),
    ]
    for policy, kind in zip(policies, ["rbf", "linear"], strict=True):
        group = policy_to_group(policy)
        assert group["kind"] == kind and list(group)[1:] == list(policy._fields)
        for stored_kind in (kind, kind.encode()):  # HDF5 may hand back bytes
            restored = policy_from_group({**group, "kind": stored_kind})
            assert type(restored) is type(policy)
            for got, want in zip(restored, policy, strict=True):
                assert np.asarray(got).tobytes() == np.asarray(want).tobytes()
    with pytest.raises(TypeError):
        policy_to_group(object())
