"""Long-term prediction: one step against Monte Carlo of the moment-matched chain, layer by layer,
and the objective's gradient against central finite differences.

Monte Carlo is taken stage by stage from the Gaussian the previous stage produced: the Gaussian
approximation of a whole step differs from the true non-Gaussian distribution by about 5 %, and
that is the method (moment matching, section 3.4.3), not a bug. Given a jointly Gaussian
input, every stage is exact, so each must agree with sampling to within Monte Carlo error.
"""

from __future__ import annotations

import numpy as np
import pytest
from jax.flatten_util import ravel_pytree
from problems import cartpole_setup, random_dynamics, random_rbf_policy

from pilco_cli import gp
from pilco_cli._jax import jax, jnp
from pilco_cli.policies import (
    init_linear_policy,
    policy_actions,
    preliminary_actions,
    preliminary_moments,
    prepare_policy,
)
from pilco_cli.propagate import (
    objective_value_and_grad,
    policy_objective,
    predict_trajectory_jit,
    state_action_joint,
    successor_state,
)

SAMPLES = 200_000

# The stages compiled, as the training loop runs them (inside its jit-compiled objective). Called
# eagerly, each of their few hundred operations would be compiled on its own for every new shape:
# most of this module's time, for the same arithmetic.
joint_jit = jax.jit(state_action_joint, static_argnums=(0, 2))
successor_jit = jax.jit(successor_state, static_argnums=0)
predict_core_jit = jax.jit(gp.predict_core)


def _assert_moments(samples: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> None:
    """Mean and covariance within 5 Monte Carlo standard errors (estimated from the samples)."""
    count = len(samples)
    sample_mean = samples.mean(axis=0)
    centred = samples - sample_mean
    sample_cov = centred.T @ centred / (count - 1)
    mean_error = centred.std(axis=0) / np.sqrt(count)
    assert np.all(np.abs(mean - sample_mean) <= 5 * mean_error + 1e-12)
    products = centred[:, :, None] * centred[:, None, :]
    cov_error = products.std(axis=0) / np.sqrt(count)
    assert np.all(np.abs(cov - sample_cov) <= 5 * cov_error + 1e-12)


@pytest.mark.parametrize("first_order_hold", [False, True])
def test_one_step_agrees_with_monte_carlo_of_each_stage(first_order_hold: bool) -> None:
    setup = cartpole_setup(first_order_hold)
    dynamics = random_dynamics(setup, 40)
    policy, config = random_rbf_policy(setup)
    ds = setup.propagated_dim
    rng = np.random.default_rng(7)
    root = rng.normal(size=(ds, ds)) * 0.25
    mean = rng.normal(size=ds) * 0.5
    cov = root @ root.T + 0.05 * np.eye(ds)

    # Stage 1-2: p(s) -> joint p(s, sin, cos, u). Sample s exactly, apply trig and the policy.
    v_mean, v_cov = (
        np.asarray(a) for a in joint_jit(setup, prepare_policy(policy, config), config, mean, cov)
    )
    s = rng.multivariate_normal(mean, cov, SAMPLES)
    angles = s[:, list(setup.angle_indices)]
    z = np.hstack([s, np.sin(angles), np.cos(angles)])
    # The policy acts on a Gaussian approximation of its input (the chain's own assumption): draw
    # the inputs and the rest of v jointly from the Gaussian of stage 1.
    z_mean, z_cov = v_mean[: z.shape[1]], v_cov[: z.shape[1], : z.shape[1]]
    _assert_moments(z, z_mean, z_cov)
    z_gauss = rng.multivariate_normal(z_mean, z_cov, SAMPLES)
    inputs = list(setup.policy_inputs)
    # Stage 2a: the preliminary (unsquashed) RBF policy on the Gaussian z is exact.
    pre_mean, pre_cov, pre_cross = (
        np.asarray(a)
        for a in preliminary_moments(
            policy, config, jnp.asarray(z_mean[inputs]), jnp.asarray(z_cov[np.ix_(inputs, inputs)])
        )
    )
    pre = np.asarray(preliminary_actions(policy, config, jnp.asarray(z_gauss[:, inputs])))
    cross_z_pre = z_cov[:, inputs] @ np.linalg.solve(z_cov[np.ix_(inputs, inputs)], pre_cross)
    joint_mean = np.concatenate([z_mean, pre_mean])
    joint_cov = np.block([[z_cov, cross_z_pre], [cross_z_pre.T, pre_cov]])
    _assert_moments(np.hstack([z_gauss, pre]), joint_mean, joint_cov)
    # Stage 2b: the sine squashing (3.7) of the Gaussian approximation of (z, u~).
    joint = rng.multivariate_normal(joint_mean, joint_cov, SAMPLES)
    u = np.asarray(config.u_max) * np.sin(joint[:, z.shape[1] :])
    _assert_moments(np.hstack([joint[:, : z.shape[1]], u]), v_mean, v_cov)

    # Stage 3-4: Gaussian v -> s' = G v + H Delta, Delta ~ GP at the GP inputs of v.
    new_mean, new_cov = (np.asarray(a) for a in successor_jit(setup, dynamics, v_mean, v_cov))
    v = rng.multivariate_normal(v_mean, v_cov, SAMPLES)
    latent_mean, latent_var = predict_core_jit(dynamics, jnp.asarray(v[:, list(setup.gp_inputs)]))
    delta = np.asarray(latent_mean) + np.sqrt(np.asarray(latent_var)) * rng.standard_normal(
        latent_mean.shape
    )
    successor = v[:, : setup.state_dim] + delta
    if first_order_hold:
        successor = np.hstack([successor, v[:, list(setup.action_slice)]])
    _assert_moments(successor, new_mean, new_cov)


def test_the_deterministic_model_and_its_added_variance_agree_with_monte_carlo() -> None:
    """``model_variance=False``: Delta is the GP's mean function at the sampled inputs (the
    "non-parametric RBF network"), with ``added_variance`` an independent Gaussian term."""
    import dataclasses

    base = cartpole_setup()
    dynamics = random_dynamics(base, 40)
    policy, config = random_rbf_policy(base)
    rng = np.random.default_rng(11)
    samples = SAMPLES // 4
    root = rng.normal(size=(4, 4)) * 0.25
    mean, cov = rng.normal(size=4) * 0.5, root @ root.T + 0.05 * np.eye(4)
    v_mean, v_cov = (
        np.asarray(a) for a in joint_jit(base, prepare_policy(policy, config), config, mean, cov)
    )
    v = rng.multivariate_normal(v_mean, v_cov, samples)
    latent_mean, _ = predict_core_jit(dynamics, jnp.asarray(v[:, list(base.gp_inputs)]))
    added = np.array([0.01, 0.02, 0.5, 0.03])
    for variance in (np.zeros(4), added):
        setup = dataclasses.replace(
            base, model_variance=False, added_variance=tuple(variance) if variance.any() else ()
        )
        new_mean, new_cov = (np.asarray(a) for a in successor_jit(setup, dynamics, v_mean, v_cov))
        noise = np.sqrt(variance) * rng.standard_normal((samples, 4))
        _assert_moments(v[:, :4] + np.asarray(latent_mean) + noise, new_mean, new_cov)
    # From (nearly) a point, the deterministic model predicts (nearly) a point, or the added
    # variance; the GP's own variance is much larger.
    point = 1e-12 * np.eye(4)
    for variance, setup in (
        (np.zeros(4), dataclasses.replace(base, model_variance=False)),
        (added, dataclasses.replace(base, model_variance=False, added_variance=tuple(added))),
    ):
        prediction = predict_trajectory_jit(setup, 1, policy, config, dynamics, mean, point)
        np.testing.assert_allclose(
            np.asarray(prediction.state_cov[1]), np.diag(variance), atol=1e-9
        )
    with_model = predict_trajectory_jit(base, 1, policy, config, dynamics, mean, point)
    assert np.all(np.diag(np.asarray(with_model.state_cov[1])) > 1e-4)


@pytest.mark.parametrize(("policy_kind", "first_order_hold"), [("rbf", False), ("linear", True)])
def test_objective_gradient_matches_central_differences(
    policy_kind: str, first_order_hold: bool
) -> None:
    """dV/dpsi of (3.25) against central differences, for every policy parameter."""
    setup = cartpole_setup(first_order_hold)
    dynamics = random_dynamics(setup, 25, seed=3)
    policy, config = random_rbf_policy(setup, seed=4)
    if policy_kind == "linear":
        rng = np.random.default_rng(4)
        policy = init_linear_policy(rng, len(setup.policy_inputs), setup.action_dim)
        policy = policy._replace(weights=rng.normal(size=policy.weights.shape))
    m0 = np.concatenate([[0.0, 0.0, 0.0, 0.3], np.zeros(setup.propagated_dim - 4)])
    S0 = np.zeros((setup.propagated_dim,) * 2)
    S0[:4, :4] = 0.02 * np.eye(4)  # the previous action starts known (u_{-1} = 0)
    # The horizon and exploration of test_policy_search and test_start_split: one compilation of
    # objective_value_and_grad serves the three modules (zero-order hold).
    horizon, exploration = 5, -0.2
    value, grad = objective_value_and_grad(
        setup, horizon, exploration, policy, config, dynamics, m0, S0
    )
    flat, unravel = ravel_pytree(policy)
    grad_flat = np.asarray(ravel_pytree(grad)[0])

    objective = jax.jit(
        lambda p: policy_objective(
            setup, horizon, exploration, unravel(p), config, dynamics, m0, S0
        )
    )
    assert np.isclose(float(objective(flat)), float(value), rtol=1e-12)
    for index in range(flat.size):
        step = 1e-5 * max(1.0, abs(float(flat[index])))
        plus = float(objective(flat.at[index].add(step)))
        minus = float(objective(flat.at[index].add(-step)))
        numeric = (plus - minus) / (2 * step)
        assert np.isclose(grad_flat[index], numeric, rtol=1e-6, atol=1e-9), index


def test_padding_the_training_set_is_exact() -> None:
    setup = cartpole_setup()
    policy, config = random_rbf_policy(setup)
    inputs_model = random_dynamics(setup, 33)
    padded = inputs_model._replace(
        inputs=jnp.pad(inputs_model.inputs, ((0, 17), (0, 0))),
        beta=jnp.pad(inputs_model.beta, ((0, 0), (0, 17))),
        inv_gram=jnp.pad(inputs_model.inv_gram, ((0, 0), (0, 17), (0, 17))),
    )
    m0, S0 = np.zeros(4), 0.01 * np.eye(4)
    a = predict_trajectory_jit(setup, 6, policy, config, inputs_model, m0, S0)
    b = predict_trajectory_jit(setup, 6, policy, config, padded, m0, S0)
    np.testing.assert_allclose(np.asarray(a.cost_mean), np.asarray(b.cost_mean), rtol=1e-11)
    np.testing.assert_allclose(
        np.asarray(a.state_cov), np.asarray(b.state_cov), rtol=1e-9, atol=1e-14
    )


def test_prediction_starts_at_the_initial_distribution_and_costs_are_valid() -> None:
    setup = cartpole_setup()
    dynamics = random_dynamics(setup, 30)
    policy, config = random_rbf_policy(setup)
    m0, S0 = np.zeros(4), 0.01 * np.eye(4)
    prediction = predict_trajectory_jit(setup, 5, policy, config, dynamics, m0, S0)
    assert prediction.state_mean.shape == (6, 4)
    assert prediction.state_cov.shape == (6, 4, 4)
    np.testing.assert_allclose(np.asarray(prediction.state_mean[0]), m0)
    np.testing.assert_allclose(np.asarray(prediction.state_cov[0]), S0)
    costs = np.asarray(prediction.cost_mean)
    assert np.all((costs >= 0) & (costs <= 1))
    assert np.all(np.asarray(prediction.cost_var) >= -1e-12)
    for cov in np.asarray(prediction.state_cov):
        assert np.all(np.linalg.eigvalsh(cov) > -1e-10)


def test_policy_on_measured_states() -> None:
    """With measurement noise the policy acts on s + nu: zero noise reproduces the noise-free
    joint, and with noise the action moments and cov[s, u] follow sampling of the true noisy
    controller (within the moment matching of the RBF network and of the sine, ~2 %)."""
    setup = cartpole_setup()
    policy, config = random_rbf_policy(setup, seed=6)
    prepared = prepare_policy(policy, config)
    rng = np.random.default_rng(11)
    mean = np.array([0.1, -0.2, 0.3, 2.5])
    cov = np.diag([0.02, 0.05, 0.1, 0.03])
    exact = joint_jit(setup, prepared, config, mean, cov)
    zero_noise = joint_jit(setup, prepared, config, mean, cov, jnp.zeros(4))
    for a, b in zip(exact, zero_noise, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-9, atol=1e-12)

    noise = np.array([0.05, 0.05, 0.1, 0.05]) ** 2
    v_mean, v_cov = (np.asarray(a) for a in joint_jit(setup, prepared, config, mean, cov, noise))
    s = rng.multivariate_normal(mean, cov, SAMPLES)
    measured = s + np.sqrt(noise) * rng.standard_normal(s.shape)
    features = np.hstack([measured[:, :3], np.sin(measured[:, 3:]), np.cos(measured[:, 3:])])
    u = np.asarray(policy_actions(policy, config, jnp.asarray(features)))[:, 0]
    u_index = v_mean.size - 1
    assert abs(v_mean[u_index] - u.mean()) <= 0.02 * u.std()
    assert v_cov[u_index, u_index] == pytest.approx(u.var(), rel=0.02)
    sample_cross = ((s - s.mean(0)) * (u - u.mean())[:, None]).mean(0)
    np.testing.assert_allclose(v_cov[:4, u_index], sample_cross, rtol=0.03, atol=0.01 * u.std())
    # The noise decorrelates action and state: |cov[s, u]| shrinks against the noise-free joint.
    assert np.linalg.norm(v_cov[:4, u_index]) < np.linalg.norm(np.asarray(exact[1])[:4, -1])


def test_value_and_gradient_build_each_m_by_m_matrix_once_and_store_none_per_step() -> None:
    """The compiled objective computes the exponentials of the m x m matrices Q (eq. 2.25) once
    per step, in the forward pass: one batch for the diagonal target pairs, one for the others.
    The reverse pass reuses the pair products (an m x (D+1) array per pair and step) instead of
    rebuilding Q, and no m x m array is stacked over the horizon."""
    import re

    setup = cartpole_setup()
    dynamics = random_dynamics(setup, 25, seed=3)
    policy, config = random_rbf_policy(setup, seed=4)
    m, horizon = dynamics.inputs.shape[0], 5
    m0, S0 = np.zeros(4), 0.01 * np.eye(4)
    compiled = objective_value_and_grad.lower(
        setup, horizon, -0.2, policy, config, dynamics, m0, S0
    ).compile()
    text = compiled.as_text()
    square = rf"f64\[(\d+,)*{m},{m}\]"
    exponentials = [
        line for line in text.splitlines() if " exponential(" in line and re.search(square, line)
    ]
    assert len(exponentials) == 2, exponentials
    assert not re.search(rf"f64\[{horizon},(\d+,)*{m},{m}\]", text)
