"""PEGASUS policy evaluation (report section 3.7.1, Algorithm 4; Ng & Jordan 2000).

Instead of the Gaussian long-term prediction of :mod:`pilco_cli.propagate`, the value of a policy
is estimated from S sampled trajectories, the *scenarios*, whose randomness is fixed before the
search starts (Algorithm 4):

- S start states ``s_0^(i) ~ p(s_0)`` (the propagated state: under first-order hold its previous
  action is ``u_{-1} = 0``, exactly);
- one standard normal ``q_{t,i}`` per learned-state entry and step, for the transition;
- one standard normal ``r_{t,i}`` per propagated-state entry and step, for the measurement noise
  the policy sees (used only where the propagation has a ``measurement_var``).

Each step of scenario i applies the policy as it acts on the real system, then the GP model:

    u_t = pi(z(s_t + sqrt(measurement_var) r_{t,i}))     (3.7; z: angles as sin/cos)
    p(x_{t+1} | x_t, u_t) = N(x_t + mu, diag(sigma^2))   (the GP's predictive distribution)
    x_{t+1} = x_t + mu + sqrt(sigma^2) q_{t,i}           (Algorithm 4: the augmented state)

(and ``s_{t+1} = [x_{t+1}, u_t]`` under first-order hold), so that given the scenarios the
trajectories, and the value, are deterministic, differentiable functions of the policy's
parameters. The value is the sample average of eq. (3.2),

    V = (1/S) sum_i sum_{t=0}^{T} c(x_t^(i)),

with the task's immediate cost c. Conventions (docs/pegasus.md):

- ``sigma^2`` is the GP's predictive variance of the *target* Delta: the latent variance plus the
  learned noise variance of the targets (the GP predicts the observed differences y), plus the
  task's ``added_variance``. With ``predictive_variance: zero`` the model is deterministic (the
  report's RBF network): neither the latent nor the noise variance enters, only
  ``added_variance``.
- The exploration term ``b sigma[c(x_t)]`` of eq. (3.25) is a statement about a Gaussian cost
  distribution; PEGASUS has samples, not a predicted distribution, and its value ignores b.
- The GP (and the cost) see the latent state, the policy the measured one, as in
  :func:`pilco_cli.propagate.state_action_joint`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.dynamics import DynamicsModel
from pilco_cli.gp.kernel import se_ard_gram_per_target
from pilco_cli.gp.model import PredictiveGP, predict_core
from pilco_cli.policies import LinearPolicy, Policy, PolicyConfig, prepare_policy, squash
from pilco_cli.policies.linear import linear_actions
from pilco_cli.propagate import PropagationSetup
from pilco_cli.trig import augment


class Scenarios(NamedTuple):
    """The fixed randomness of PEGASUS (Algorithm 4) for S scenarios and T steps.

    ``start_states`` (S, Ds): s_0^(i) ~ p(s_0). ``transition_draws`` (T, S, D): the standard
    normals q_{t,i} of the transitions. ``measurement_draws`` (T, S, Ds): the standard normals of
    the measurement noise the policy sees. Time-major, as the scan over the horizon reads them.
    """

    start_states: np.ndarray
    transition_draws: np.ndarray
    measurement_draws: np.ndarray

    @property
    def count(self) -> int:
        return int(self.start_states.shape[0])

    @property
    def horizon(self) -> int:
        return int(self.transition_draws.shape[0])


class SampledTrajectories(NamedTuple):
    """The S trajectories of the scenarios: ``states`` (S, T+1, Ds), ``costs`` (S, T+1)."""

    states: jnp.ndarray
    costs: jnp.ndarray


def draw_scenarios(
    rng: np.random.Generator,
    initial_mean: np.ndarray,
    initial_cov: np.ndarray,
    count: int,
    horizon: int,
    state_dim: int,
) -> Scenarios:
    """S = ``count`` scenarios of ``horizon`` steps (Algorithm 4), drawn from ``rng``.

    ``initial_mean`` (Ds,) and ``initial_cov`` (Ds, Ds) are p(s_0); entries without variance
    (the previous action under first-order hold) are their mean exactly. ``state_dim`` is D, the
    learned state's dimension. The draws are made in a fixed order (start states, transitions,
    measurements), so one generator state gives one set of scenarios.
    """
    mean = np.asarray(initial_mean, dtype=np.float64)
    cov = np.asarray(initial_cov, dtype=np.float64)
    if count < 1 or horizon < 1:
        raise ValueError(f"need at least one scenario and one step, got {count} and {horizon}")
    free = np.flatnonzero(np.diag(cov) > 0.0)
    factor = np.linalg.cholesky(cov[np.ix_(free, free)])
    start_states = np.broadcast_to(mean, (count, mean.size)).copy()
    start_states[:, free] += rng.standard_normal((count, free.size)) @ factor.T
    transition_draws = rng.standard_normal((horizon, count, state_dim))
    measurement_draws = rng.standard_normal((horizon, count, mean.size))
    return Scenarios(start_states, transition_draws, measurement_draws)


def target_noise_variance(model: DynamicsModel) -> np.ndarray:
    """The GP's learned noise variance of its targets Delta (D,), ``exp(2 log_noise_std)``: what
    its predictive distribution of an observed difference adds to the latent variance."""
    return np.exp(2.0 * np.asarray(model.hyperparameters.log_noise_std, dtype=np.float64))


def transition_variance(
    setup: PropagationSetup, latent_variance: jnp.ndarray, noise_variance: jnp.ndarray
) -> jnp.ndarray:
    """sigma^2 of Delta (S, D): the GP's predictive variance of its targets, latent (eq. 2.12)
    plus noise, where the setup keeps the model's variance; plus the setup's added variance."""
    variance = jnp.zeros_like(latent_variance)
    if setup.model_variance:
        variance = latent_variance + jnp.asarray(noise_variance, dtype=jnp.float64)
    if setup.added_variance:
        variance = variance + jnp.asarray(setup.added_variance, dtype=jnp.float64)
    return variance


def _standard_deviation(variance: jnp.ndarray) -> jnp.ndarray:
    """sqrt(variance), with a finite gradient where the variance is exactly zero."""
    positive = variance > 0.0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, variance, 1.0)), 0.0)


def _state_costs(setup: PropagationSetup, states: jnp.ndarray) -> jnp.ndarray:
    """c(x) of deterministic states (S, Ds) -> (S,): the task's cost (3.18 or 3.29) as the
    cost moments' mean at zero covariance, so that it is the moment-matched path's cost."""
    d = setup.state_dim
    zero = jnp.zeros((d, d), dtype=jnp.float64)
    return jax.vmap(lambda x: setup.cost.moments(x, zero)[0])(states[:, :d])


def _prepared_policy_actions(
    prepared: LinearPolicy | PredictiveGP, config: PolicyConfig, inputs: jnp.ndarray
) -> jnp.ndarray:
    """pi(x) = u_max sin(u~(x)) (eqs. 3.7, 3.9-3.10) for a batch of inputs (B, Dp) -> (B, F), from
    :func:`pilco_cli.policies.prepare_policy`'s result: the value of
    :func:`pilco_cli.policies.policy_actions`, with the RBF network's weights computed once per
    trajectory instead of once per step (half the time of an evaluation at S = 10)."""
    if isinstance(prepared, LinearPolicy):
        return linear_actions(prepared, config.u_max, inputs)
    cross = se_ard_gram_per_target(
        inputs, prepared.inputs, prepared.log_lengthscales, prepared.log_signal_std
    )  # (F, B, N)
    return squash(jnp.einsum("fbn,fn->bf", cross, prepared.beta), config.u_max)


def sample_trajectories(
    setup: PropagationSetup,
    policy: Policy,
    policy_config: PolicyConfig,
    dynamics: PredictiveGP,
    noise_variance: jnp.ndarray,
    scenarios: Scenarios,
    measurement_var: jnp.ndarray | None = None,
) -> SampledTrajectories:
    """The scenarios' trajectories s_0^(i), ..., s_T^(i) and their costs (Algorithm 4).

    ``dynamics``: the GP's :class:`PredictiveGP`, padded or not (padded rows have zero weights:
    :func:`pilco_cli.gp.predict_core` gives the same mean and variance). ``noise_variance`` (D,):
    the GP's noise variance of its targets. ``measurement_var`` (Ds,): the policy acts on
    ``s_t + sqrt(measurement_var) r_{t,i}``; None: on the latent state.
    """
    d = setup.state_dim
    angle_selector = jnp.asarray(setup.angle_selector)
    policy_inputs = np.asarray(setup.policy_inputs)
    gp_inputs = np.asarray(setup.gp_inputs)
    prepared = prepare_policy(policy, policy_config)

    def step(states, draws):
        transition, measurement = draws
        measured = states
        if measurement_var is not None:
            measured = states + _standard_deviation(measurement_var) * measurement
        features = augment(measured, angle_selector)[:, policy_inputs]
        actions = _prepared_policy_actions(prepared, policy_config, features)
        joint = jnp.concatenate([augment(states, angle_selector), actions], axis=1)
        mean, latent_variance = predict_core(dynamics, joint[:, gp_inputs])
        variance = transition_variance(setup, latent_variance, noise_variance)
        successors = states[:, :d] + mean + _standard_deviation(variance) * transition
        if setup.first_order_hold:
            successors = jnp.concatenate([successors, actions], axis=1)
        return successors, (successors, _state_costs(setup, successors))

    start = jnp.asarray(scenarios.start_states, dtype=jnp.float64)
    draws = (
        jnp.asarray(scenarios.transition_draws, dtype=jnp.float64),
        jnp.asarray(scenarios.measurement_draws, dtype=jnp.float64),
    )
    _, (states, costs) = jax.lax.scan(step, start, draws)
    states = jnp.concatenate([start[None], states])  # (T+1, S, Ds)
    costs = jnp.concatenate([_state_costs(setup, start)[None], costs])
    return SampledTrajectories(jnp.swapaxes(states, 0, 1), costs.T)


def pegasus_objective(
    setup: PropagationSetup,
    policy: Policy,
    policy_config: PolicyConfig,
    dynamics: PredictiveGP,
    noise_variance: jnp.ndarray,
    scenarios: Scenarios,
    measurement_var: jnp.ndarray | None = None,
) -> jnp.ndarray:
    """V = (1/S) sum_i sum_{t=0}^T c(x_t^(i)), the sample average of eq. (3.2) over the scenarios
    (Algorithm 4); no exploration term (module docstring)."""
    trajectories = sample_trajectories(
        setup, policy, policy_config, dynamics, noise_variance, scenarios, measurement_var
    )
    return jnp.mean(jnp.sum(trajectories.costs, axis=1))


sample_trajectories_jit = jax.jit(sample_trajectories, static_argnums=(0, 2))
"""Jit-compiled :func:`sample_trajectories` (setup and policy config static)."""

pegasus_value_and_grad = jax.jit(
    jax.value_and_grad(pegasus_objective, argnums=1), static_argnums=(0, 2)
)
"""(setup, policy, config, dynamics, noise_variance, scenarios[, measurement_var]) ->
(V, dV/dpolicy) of :func:`pegasus_objective`; jit-compiled once per setup, config, array shapes
and policy structure (the scenarios' count and horizon are shapes)."""
