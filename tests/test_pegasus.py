"""PEGASUS (report section 3.7.1, Algorithm 4): the sampled value against a plain NumPy version of
the algorithm, its gradient against central differences, its mean against an independent Monte
Carlo rollout of the same stochastic model, a cheap training run with it, and its task section."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from jax.flatten_util import ravel_pytree
from problems import cartpole_setup, random_dynamics, random_rbf_policy

from pilco_cli import gp
from pilco_cli._jax import jnp
from pilco_cli.errors import PilcoUserError
from pilco_cli.pegasus import (
    draw_scenarios,
    pegasus_objective,
    pegasus_value_and_grad,
    sample_trajectories_jit,
)
from pilco_cli.propagate import PropagationSetup
from pilco_cli.spec import load_task, parse_task

ROOT = Path(__file__).resolve().parent.parent
NOISE_VARIANCE = np.array([4e-4, 1e-4, 9e-4, 2.5e-3])  # the GP's noise variance of its targets


def _start(
    setup: PropagationSetup, variance: float = 0.02, angle: float = 0.3
) -> tuple[np.ndarray, np.ndarray]:
    """p(s_0): the cart-pole at rest, the pendulum at ``angle`` (0: hanging down); the previous
    action (first-order hold) is 0."""
    ds = setup.propagated_dim
    mean = np.concatenate([[0.0, 0.0, 0.0, angle], np.zeros(ds - 4)])
    cov = np.zeros((ds, ds))
    cov[:4, :4] = variance * np.eye(4)
    return mean, cov


# --- A plain NumPy version of Algorithm 4 -----------------------------------------------------


def _se_ard(a: np.ndarray, b: np.ndarray, log_lengthscales, log_signal_std) -> np.ndarray:
    scaled = (a[:, None, :] - b[None, :, :]) / np.exp(log_lengthscales)
    return np.exp(2.0 * log_signal_std - 0.5 * np.sum(scaled**2, axis=-1))


def _numpy_policy(policy, config, inputs: np.ndarray) -> np.ndarray:
    """u_max sin(sum_s beta_s k(c_s, x)) with beta = (K + noise^2 I)^{-1} y (eqs. 3.7, 3.10)."""
    centres = np.asarray(policy.centres)
    targets = np.asarray(policy.pseudo_targets)
    log_sf = np.log(config.signal_std)
    actions = []
    for f in range(targets.shape[1]):
        log_ell = np.asarray(policy.log_lengthscales)[f]
        gram = _se_ard(centres, centres, log_ell, log_sf) + config.noise_std**2 * np.eye(
            len(centres)
        )
        beta = np.linalg.solve(gram, targets[:, f])
        actions.append(config.u_max[f] * np.sin(_se_ard(inputs, centres, log_ell, log_sf) @ beta))
    return np.stack(actions, axis=1)


def _numpy_gp(dynamics, inputs: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """The GP's latent mean and variance (eqs. 2.11-2.12) at deterministic inputs, from its first
    ``points`` training points only (without the rows that pad them)."""
    means, variances = [], []
    for e in range(np.asarray(dynamics.beta).shape[0]):
        log_ell = np.asarray(dynamics.log_lengthscales)[e]
        log_sf = np.asarray(dynamics.log_signal_std)[e]
        cross = _se_ard(inputs, np.asarray(dynamics.inputs)[:points], log_ell, log_sf)
        means.append(cross @ np.asarray(dynamics.beta)[e, :points])
        inv_gram = np.asarray(dynamics.inv_gram)[e, :points, :points]
        explained = np.sum((cross @ inv_gram) * cross, axis=1)
        variances.append(np.maximum(np.exp(2.0 * log_sf) - explained, 0.0))
    return np.stack(means, axis=1), np.stack(variances, axis=1)


def _numpy_trajectory_costs(
    setup: PropagationSetup,
    policy,
    config,
    dynamics,
    start_states: np.ndarray,
    transition_draws: np.ndarray,
    measurement_draws: np.ndarray,
    measurement_var: np.ndarray | None,
    points: int,
) -> np.ndarray:
    """The costs (S, T+1) of Algorithm 4's trajectories, one scenario and one step at a time;
    the GP from its ``points`` training points."""
    d = setup.state_dim
    (angle,) = setup.angle_indices
    costs = np.zeros((len(start_states), transition_draws.shape[0] + 1))
    for i, start in enumerate(start_states):
        s = np.array(start, dtype=float)
        costs[i, 0] = setup.cost.of_states(s[None, :d])[0]
        for t in range(transition_draws.shape[0]):
            measured = (
                s
                if measurement_var is None
                else s + np.sqrt(measurement_var) * (measurement_draws[t, i])
            )
            features = np.array([*measured[:3], np.sin(measured[angle]), np.cos(measured[angle])])
            u = _numpy_policy(policy, config, features[None])[0]
            latent = np.array([*s[:3], np.sin(s[angle]), np.cos(s[angle])])
            gp_input = np.concatenate([latent, s[d:], u])  # [x, sin, cos], u_{t-1} (FOH), u_t
            mean, variance = (row[0] for row in _numpy_gp(dynamics, gp_input[None], points))
            x = s[:d] + mean + np.sqrt(variance + NOISE_VARIANCE) * transition_draws[t, i]
            s = np.concatenate([x, u]) if setup.first_order_hold else x
            costs[i, t + 1] = setup.cost.of_states(x[None])[0]
    return costs


MEASUREMENT_VAR = np.array([1e-3, 2e-3, 1e-3, 3e-3, 0.0])  # none on the previous action


def _small_problem(first_order_hold: bool, seed: int):
    """A cart-pole problem of 30 GP points (padded to 50, as the loop pads them), 6 scenarios of
    5 steps; with first-order hold, measurement noise too. The same shapes in each test, so the
    jit-compiled objective is compiled once per hold."""
    setup = cartpole_setup(first_order_hold)
    dynamics = random_dynamics(setup, 30, seed=seed)
    policy, config = random_rbf_policy(setup, seed=seed + 1)
    mean, cov = _start(setup)
    scenarios = draw_scenarios(np.random.default_rng(seed), mean, cov, 6, 5, setup.state_dim)
    noise = MEASUREMENT_VAR if first_order_hold else None
    return setup, dynamics, policy, config, scenarios, noise


@pytest.mark.parametrize("first_order_hold", [False, True])
def test_value_equals_a_numpy_version_of_algorithm_4(first_order_hold: bool) -> None:
    """Zero-order hold on latent states; first-order hold with measurement noise. The NumPy
    version uses the GP's 30 points, the objective the padded 50: padding is neutral."""
    setup, dynamics, policy, config, scenarios, noise = _small_problem(first_order_hold, seed=2)
    assert dynamics.inputs.shape[0] == 50
    assert scenarios.start_states.shape == (6, setup.propagated_dim)
    if first_order_hold:  # u_{-1} = 0 exactly
        assert np.all(scenarios.start_states[:, 4] == 0.0)
    expected = _numpy_trajectory_costs(setup, policy, config, dynamics, *scenarios, noise, 30)
    value, _ = pegasus_value_and_grad(
        setup, policy, config, dynamics, NOISE_VARIANCE, scenarios, noise
    )
    assert float(value) == pytest.approx(expected.sum(axis=1).mean(), rel=1e-11)


def test_scenarios_are_the_generators_draws() -> None:
    setup = cartpole_setup(True)
    mean, cov = _start(setup)
    one = draw_scenarios(np.random.default_rng([3, 7, 0]), mean, cov, 4, 3, 4)
    two = draw_scenarios(np.random.default_rng([3, 7, 0]), mean, cov, 4, 3, 4)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (one.count, one.horizon, one.transition_draws.shape) == (4, 3, (3, 4, 4))
    assert one.measurement_draws.shape == (3, 4, 5)
    np.testing.assert_allclose(np.cov(one.start_states.T)[4], 0.0)
    with pytest.raises(ValueError, match="at least one scenario"):
        draw_scenarios(np.random.default_rng(0), mean, cov, 0, 3, 4)


def test_gradient_matches_central_differences() -> None:
    """dV/dpsi of the sampled objective, first-order hold and measurement noise included."""
    setup, dynamics, policy, config, scenarios, noise = _small_problem(True, seed=3)
    value, grad = pegasus_value_and_grad(
        setup, policy, config, dynamics, NOISE_VARIANCE, scenarios, noise
    )
    flat, unravel = ravel_pytree(policy)
    grad_flat = np.asarray(ravel_pytree(grad)[0])

    def objective(parameters) -> float:
        return float(
            pegasus_value_and_grad(
                setup, unravel(parameters), config, dynamics, NOISE_VARIANCE, scenarios, noise
            )[0]
        )

    assert objective(flat) == float(value)
    for index in range(flat.size):
        step = 1e-5 * max(1.0, abs(float(flat[index])))
        plus = objective(flat.at[index].add(step))
        minus = objective(flat.at[index].add(-step))
        numeric = (plus - minus) / (2 * step)
        assert np.isclose(grad_flat[index], numeric, rtol=1e-6, atol=1e-9), index


def _numpy_monte_carlo(setup, policy, config, dynamics, mean, cov, count, horizon, rng):
    """Mean and standard error of the cost per step of ``count`` rollouts of the stochastic
    model x_{t+1} ~ N(x_t + mu, sigma^2), vectorised, with random numbers of its own."""
    states = rng.multivariate_normal(mean, cov, count)
    costs = [setup.cost.of_states(states)]
    for _ in range(horizon):
        features = np.column_stack([states[:, :3], np.sin(states[:, 3]), np.cos(states[:, 3])])
        actions = _numpy_policy(policy, config, features)
        mu, variance = _numpy_gp(dynamics, np.hstack([features, actions]), len(dynamics.inputs))
        states = states + mu + np.sqrt(variance + NOISE_VARIANCE) * rng.standard_normal(mu.shape)
        costs.append(setup.cost.of_states(states))
    costs = np.stack(costs, axis=1)
    return costs.mean(axis=0), costs.std(axis=0) / np.sqrt(count)


def _small_variance_dynamics(setup: PropagationSetup):
    """The dynamics of :func:`problems.random_dynamics` learned from 50 points around where the
    trajectories go (the pendulum near theta = 2.9, close to the upright): the latent variance
    there is 0.2-4 % of the signal variance over 6 steps, costs 0.3-0.9."""
    rng = np.random.default_rng(4)
    dim = len(setup.gp_inputs)
    inputs = 0.5 * rng.normal(size=(50, dim))
    inputs[:, 3:5] += [np.sin(2.9), np.cos(2.9)]
    targets = 0.3 * np.column_stack(
        [
            np.sin(inputs[:, 0] + inputs[:, -1]),
            np.cos(inputs[:, 1]) * inputs[:, 2],
            0.5 * np.tanh(inputs[:, 3] - inputs[:, -1]),
            np.sin(inputs[:, 4]),
        ]
    )
    hyper = gp.GPHyperparameters(
        np.log(np.full((4, dim), 2.0)), np.log(np.full(4, 0.4)), np.log(np.full(4, 0.02))
    )
    return gp.build_model(inputs, targets, hyper).predictive()


def test_many_scenarios_give_the_models_expected_cost() -> None:
    """With S = 20000 and a GP whose variance is small, the PEGASUS cost per step is the
    expectation of the sampled model: it agrees with an independent Monte Carlo rollout of that
    model (fresh random numbers, NumPy) within the two estimates' standard errors."""
    setup = cartpole_setup()
    dynamics = _small_variance_dynamics(setup)
    policy, config = random_rbf_policy(setup, seed=2)
    policy = policy._replace(pseudo_targets=0.1 * policy.pseudo_targets)  # |u| ~ 0.3 N, in the data
    mean, cov = _start(setup, variance=0.01, angle=2.9)
    horizon, count = 6, 20_000
    scenarios = draw_scenarios(np.random.default_rng(5), mean, cov, count, horizon, 4)
    trajectories = sample_trajectories_jit(
        setup, policy, config, dynamics, NOISE_VARIANCE, scenarios
    )
    states, costs = np.asarray(trajectories.states), np.asarray(trajectories.costs)
    np.testing.assert_array_equal(states[:, 0], scenarios.start_states)
    pegasus_mean, pegasus_error = costs.mean(axis=0), costs.std(axis=0) / np.sqrt(count)
    mc_mean, mc_error = _numpy_monte_carlo(
        setup, policy, config, dynamics, mean, cov, count, horizon, np.random.default_rng(6)
    )
    assert np.all(pegasus_error > 0)
    np.testing.assert_array_less(
        np.abs(pegasus_mean - mc_mean), 4.5 * np.hypot(pegasus_error, mc_error)
    )


# --- The task section and a training run ----------------------------------------------------


def _cartpole_data() -> dict:
    return yaml.safe_load((ROOT / "tasks" / "cartpole.yaml").read_text())


def test_propagation_defaults_to_moment_matching_and_the_variant_uses_pegasus() -> None:
    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    assert (task.propagation.method, task.propagation.scenarios) == ("moment_matching", 10)
    variant = load_task(ROOT / "tasks" / "cartpole-pegasus.yaml")
    assert (variant.propagation.method, variant.propagation.scenarios) == ("pegasus", 10)


@pytest.mark.parametrize(
    ("propagation", "field", "reason"),
    [
        ({"method": "sampling"}, "propagation.method", "'moment_matching' or 'pegasus'"),
        ({"method": "pegasus", "scenarios": 0}, "propagation.scenarios", "or equal to 1"),
        ({"scenarios": 10_001}, "propagation.scenarios", "10000"),
        ({"scenarios": 2.5}, "propagation.scenarios", "integer"),
        ({"samples": 10}, "propagation.samples", ""),
    ],
)
def test_bad_propagation_gives_one_line(propagation: dict, field: str, reason: str) -> None:
    data = _cartpole_data()
    data["propagation"] = propagation
    with pytest.raises(PilcoUserError) as caught:
        parse_task(yaml.safe_dump(data), "tasks/bad.yaml")
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"tasks/bad.yaml: {field}"), message
    assert reason in message, message


def _cheap_pegasus_task(path: Path) -> Path:
    data = _cartpole_data()
    data.update(
        name="cartpole-pegasus-cheap",
        horizon={"initial": 0.6, "max": 0.8},
        policy={"kind": "rbf", "basis_functions": 6},
        random_rollouts={"count": 1, "duration": 1.0},
        policy_searches=1,
        optimizer={"gp_iterations": 20, "policy_iterations": 5, "policy_restarts": 1},
        propagation={"method": "pegasus", "scenarios": 5},
    )
    data["evaluation"].update(rollouts=10, duration=0.8)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _train(task_file: Path, run_dir: Path):
    from pilco_cli.context import build_context, create_run
    from pilco_cli.learn.loop import train

    context = build_context(load_task(task_file))
    run = create_run(context.task, run_dir)
    try:
        train(context, run)
        searches = run.searches()
        rollouts = run.rollouts()
    finally:
        run.close()
    return context, searches, rollouts


@pytest.mark.slow
def test_a_pegasus_training_run_completes_and_repeats(tmp_path: Path) -> None:
    from pilco_cli.context import Stream, stream_rng
    from pilco_cli.pegasus import target_noise_variance

    task_file = _cheap_pegasus_task(tmp_path / "task.yaml")
    context, searches, rollouts = _train(task_file, tmp_path / "one")
    _, again, rollouts_again = _train(task_file, tmp_path / "two")
    assert [r.kind for r in rollouts] == ["random", "policy"]
    assert searches[0].summary.restarts == 1  # a fresh restart ran beside the warm start
    for first, second in zip(rollouts, rollouts_again, strict=True):
        np.testing.assert_array_equal(first.states, second.states)
    for record, repeat in zip(searches, again, strict=True):
        assert record.summary.objective == repeat.summary.objective
        np.testing.assert_array_equal(
            np.asarray(ravel_pytree(record.policy)[0]), np.asarray(ravel_pytree(repeat.policy)[0])
        )
    # The search's objective is PEGASUS's value of its policy over the search's scenarios; the
    # stored prediction (and predicted V) stays the moment-matched one.
    record = searches[0]
    model = gp.model_from_group(record.model.group)
    horizon = record.summary.horizon
    scenarios = draw_scenarios(
        stream_rng(context.seed, Stream.PEGASUS_SCENARIOS, 0),
        context.initial_mean,
        context.initial_cov,
        5,
        horizon,
        context.setup.state_dim,
    )
    dynamics, noise = context.propagation_model(model)
    value = pegasus_objective(
        context.setup,
        record.policy,
        context.policy_config,
        dynamics,
        target_noise_variance(model),
        scenarios,
        jnp.asarray(noise),
    )
    assert float(value) == pytest.approx(record.summary.objective, rel=1e-9)
    predicted = context.predict(horizon, record.policy, dynamics, noise)
    assert record.summary.predicted_V == pytest.approx(float(np.sum(predicted.cost_mean)))
    assert record.prediction.cost_mean.shape == (horizon + 1,)


@pytest.mark.parametrize("kind", ["rbf", "linear"])
def test_the_policy_acts_as_on_the_real_system(kind: str) -> None:
    """The trajectories' actions are :func:`pilco_cli.policies.policy_actions` (eq. 3.7)."""
    from pilco_cli.pegasus import _prepared_policy_actions
    from pilco_cli.policies import init_linear_policy, policy_actions, prepare_policy

    setup = cartpole_setup()
    policy, config = random_rbf_policy(setup)
    if kind == "linear":
        policy = init_linear_policy(np.random.default_rng(2), len(setup.policy_inputs), 1)
    inputs = np.random.default_rng(3).normal(size=(7, len(setup.policy_inputs)))
    np.testing.assert_allclose(
        np.asarray(_prepared_policy_actions(prepare_policy(policy, config), config, inputs)),
        np.asarray(policy_actions(policy, config, inputs)),
        rtol=1e-12,
        atol=1e-14,
    )
