"""Long-term prediction p(x_1), ..., p(x_T) and the policy-search objective (sections 3.4.3-3.4.4).

One step follows Figure 3.8 of the report:

    p(x_{t-1}) -> p(x_{t-1}, sin/cos of its angles)     (appendix A.1, exact moments)
               -> p(u_{t-1}) = p(u_max sin(pi~(x)))    (policy and squashing, 3.7-3.12)
               -> p(x_{t-1}, u_{t-1})                  (joint, cross-covariances chained)
               -> p(Delta x_{t-1})                     (GP moment matching, 2.16-2.28)
               -> p(x_t) with x_t = x_{t-1} + Delta    (3.3)

All quantities live in one joint Gaussian over the vector ``v = [s, sin(A s), cos(A s), u]``, where
``s`` is the propagated state (the system's state, followed by the previous action under
first-order hold, section 3.7.1) and ``A`` selects its angles. Each module returns the covariance
between its input and its output; the covariance with the rest of ``v`` is obtained, as in the
report's step 2(b), as ``cov[v, out] = cov[v, in] cov[in, in]^{-1} cov[in, out]``.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.costs import CostModel
from pilco_cli.gp.moments import PAIR_PRODUCTS, PredictiveGP, moment_match_core
from pilco_cli.policies import PolicyConfig, prepare_policy, prepared_policy_moments
from pilco_cli.trig import angle_matrix, augment_moments

# Relative regulariser of the small (input x input) covariance solves in the chain rule above. A
# covariance with an exactly deterministic entry (the previous action at t = 0 under first-order
# hold) is singular; the entry's cross-covariances are zero too, so the regulariser only decides
# 0/0 = 0 there and changes the result elsewhere by about this relative amount.
_CHAIN_JITTER = 1e-12


@dataclass(frozen=True)
class PropagationSetup:
    """Static description of what is propagated: which entries are angles, what the GP sees.

    Index conventions (all tuples, so that the setup is hashable and can be a static jit argument):

    - ``state_dim`` D: the system's learned state; ``action_dim`` F.
    - ``first_order_hold``: the propagated state is ``s = [x, u_prev]`` (dimension D + F).
    - ``angle_indices``: indices into x of the angles; ``v = [s, sin, cos, u]``.
    - ``policy_inputs``: indices into v the policy sees (non-angle entries of x, then sin, cos).
    - ``gp_inputs``: indices into v the dynamics GP sees (policy inputs, the previous action
      under first-order hold, then the action).
    - ``cost``: the immediate cost over x (section 3.6, eqs. 3.35-3.47),
      :class:`pilco_cli.costs.CostModel`.
    - ``model_variance``: whether the GP's own predictive variance enters (eq. 2.26); without
      it the model is the report's deterministic "non-parametric RBF network" (section 3.7.1).
    - ``added_variance``: a constant added to the variance of each change Delta x (D entries,
      or empty for none), the report's healing of the deterministic model.
    """

    state_dim: int
    action_dim: int
    angle_indices: tuple[int, ...]
    first_order_hold: bool
    cost: CostModel
    model_variance: bool = True
    added_variance: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.cost.state_dim != self.state_dim:
            raise ValueError(f"the cost is over {self.cost.state_dim} states, not {self.state_dim}")
        if self.added_variance and len(self.added_variance) != self.state_dim:
            raise ValueError(f"added_variance needs {self.state_dim} entries")

    @property
    def propagated_dim(self) -> int:
        return self.state_dim + (self.action_dim if self.first_order_hold else 0)

    @property
    def angle_selector(self) -> np.ndarray:
        """A with (A s) = the angles of x, as rows of the identity over s."""
        return angle_matrix(self.propagated_dim, self.angle_indices)

    @property
    def policy_inputs(self) -> tuple[int, ...]:
        plain = tuple(i for i in range(self.state_dim) if i not in self.angle_indices)
        k = len(self.angle_indices)
        trig = tuple(range(self.propagated_dim, self.propagated_dim + 2 * k))
        return plain + trig

    @property
    def action_slice(self) -> tuple[int, ...]:
        start = self.propagated_dim + 2 * len(self.angle_indices)
        return tuple(range(start, start + self.action_dim))

    @property
    def gp_inputs(self) -> tuple[int, ...]:
        previous = (
            tuple(range(self.state_dim, self.state_dim + self.action_dim))
            if self.first_order_hold
            else ()
        )
        return self.policy_inputs + previous + self.action_slice


class Prediction(NamedTuple):
    """Predicted state and cost distributions along the horizon, t = 0..T."""

    state_mean: jnp.ndarray  # (T+1, Ds)
    state_cov: jnp.ndarray  # (T+1, Ds, Ds)
    cost_mean: jnp.ndarray  # (T+1,)
    cost_var: jnp.ndarray  # (T+1,)


_SAVED_IN_THE_SCAN = jax.checkpoint_policies.save_only_these_names(PAIR_PRODUCTS)


def _chain(cov_all_in: jnp.ndarray, cov_in: jnp.ndarray, cov_in_out: jnp.ndarray) -> jnp.ndarray:
    """cov[v, out] = cov[v, in] cov[in]^{-1} cov[in, out] (report section 3.4.3, step 2(b))."""
    dim = cov_in.shape[0]
    scale = jnp.maximum(jnp.max(jnp.abs(jnp.diag(cov_in))), 1e-300)
    regularised = cov_in + _CHAIN_JITTER * scale * jnp.eye(dim)
    return cov_all_in @ jnp.linalg.solve(regularised, cov_in_out)


def _symmetrise(matrix: jnp.ndarray) -> jnp.ndarray:
    return 0.5 * (matrix + matrix.T)


def _state_cost(setup: PropagationSetup, mean: jnp.ndarray, cov: jnp.ndarray):
    """Cost moments of the learned state x, the first D entries of p(s) = N(mean, cov)."""
    d = setup.state_dim
    return setup.cost.moments(mean[:d], cov[:d, :d])


def state_action_joint(
    setup: PropagationSetup,
    prepared_policy,
    policy_config: PolicyConfig,
    mean: jnp.ndarray,
    cov: jnp.ndarray,
    measurement_var: jnp.ndarray | None = None,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """p(s) -> the joint Gaussian of v = [s, sin(A s), cos(A s), u] (Figure 3.8, steps 1-2).

    ``prepared_policy`` is :func:`pilco_cli.policies.prepare_policy` of the policy. With
    ``measurement_var`` (Ds,), the policy acts on a measured state s + nu, nu ~ N(0,
    diag(measurement_var)) independent of s, as on the real system (section 3.8.2: the controller
    sees noisy measurements); the GP still sees the latent state.
    """
    angle_selector = jnp.asarray(setup.angle_selector)
    p_idx = np.asarray(setup.policy_inputs)
    if measurement_var is None:
        # 1. Trigonometric augmentation (appendix A.1), exact moments.
        v_mean, v_cov, _ = augment_moments(mean, cov, angle_selector)
        p_mean, p_cov = v_mean[p_idx], v_cov[np.ix_(p_idx, p_idx)]
        cov_v_p = v_cov[:, p_idx]
    else:
        # The latent state s and the measurement s + nu are jointly Gaussian; augmenting both at
        # once gives the exact joint of v = [s, sin, cos] and the policy's measured inputs.
        ds, k = setup.propagated_dim, len(setup.angle_indices)
        both_mean = jnp.concatenate([mean, mean])
        both_cov = jnp.block([[cov, cov], [cov, cov + jnp.diag(measurement_var)]])
        both_selector = jnp.kron(jnp.eye(2), angle_selector)
        w_mean, w_cov, _ = augment_moments(both_mean, both_cov, both_selector)
        # w = [s, s+nu, sin(A s), sin(A (s+nu)), cos(A s), cos(A (s+nu))].
        v_idx = np.concatenate(
            [np.arange(ds), 2 * ds + np.arange(k), 2 * ds + 2 * k + np.arange(k)]
        )
        measured = np.concatenate([ds + np.arange(ds), v_idx[ds:] + k])
        v_mean, v_cov = w_mean[v_idx], w_cov[np.ix_(v_idx, v_idx)]
        p_mean = w_mean[measured[p_idx]]
        p_cov = w_cov[np.ix_(measured[p_idx], measured[p_idx])]
        cov_v_p = w_cov[np.ix_(v_idx, measured[p_idx])]
    # 2. The policy on its inputs (3.7-3.12), then its covariance with the rest of v.
    u_mean, u_cov, cov_p_u = prepared_policy_moments(prepared_policy, policy_config, p_mean, p_cov)
    cov_v_u = _chain(cov_v_p, p_cov, cov_p_u)
    v_mean = jnp.concatenate([v_mean, u_mean])
    v_cov = jnp.block([[v_cov, cov_v_u], [cov_v_u.T, _symmetrise(u_cov)]])
    return v_mean, v_cov


def successor_state(
    setup: PropagationSetup,
    dynamics: PredictiveGP,
    v_mean: jnp.ndarray,
    v_cov: jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Joint p(v) -> p(s_t) through the dynamics GP (Figure 3.8, steps 3-4; eqs. 2.16-2.28, 3.3).

    x_t = x_{t-1} + Delta; under first-order hold the new previous action is u_{t-1}. The
    variance of Delta is the setup's: with or without the model's own, plus the added constant.
    """
    d, f, ds = setup.state_dim, setup.action_dim, setup.propagated_dim
    g_idx = jnp.asarray(setup.gp_inputs)
    g_cov = v_cov[jnp.ix_(g_idx, g_idx)]
    delta_mean, delta_cov, cov_g_delta = moment_match_core(
        dynamics, v_mean[g_idx], g_cov, model_variance=setup.model_variance
    )
    if setup.added_variance:
        delta_cov = delta_cov + jnp.diag(jnp.asarray(setup.added_variance))
    cov_v_delta = _chain(v_cov[:, g_idx], g_cov, cov_g_delta)

    # s_t = G v + H Delta.
    select = np.zeros((ds, v_mean.shape[0]))
    select[np.arange(d), np.arange(d)] = 1.0
    if setup.first_order_hold:
        select[d + np.arange(f), np.asarray(setup.action_slice)] = 1.0
    add = np.zeros((ds, d))
    add[np.arange(d), np.arange(d)] = 1.0
    select, add = jnp.asarray(select), jnp.asarray(add)

    new_mean = select @ v_mean + add @ delta_mean
    cross = select @ cov_v_delta @ add.T
    new_cov = select @ v_cov @ select.T + add @ delta_cov @ add.T + cross + cross.T
    return new_mean, _symmetrise(new_cov)


def propagation_step(
    setup: PropagationSetup,
    policy,
    policy_config: PolicyConfig,
    dynamics: PredictiveGP,
    mean: jnp.ndarray,
    cov: jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """p(s_{t-1}) = N(mean, cov) -> p(s_t), the four steps of Figure 3.8 (section 3.4.3)."""
    v_mean, v_cov = state_action_joint(
        setup, prepare_policy(policy, policy_config), policy_config, mean, cov
    )
    return successor_state(setup, dynamics, v_mean, v_cov)


def predict_trajectory(
    setup: PropagationSetup,
    horizon: int,
    policy,
    policy_config: PolicyConfig,
    dynamics: PredictiveGP,
    initial_mean: jnp.ndarray,
    initial_cov: jnp.ndarray,
    measurement_var: jnp.ndarray | None = None,
) -> Prediction:
    """The long-term prediction p(s_0), ..., p(s_T) and the cost moments of each (3.2, 3.20-3.24).

    ``measurement_var``: the policy acts on measured states (see :func:`state_action_joint`).
    The scan body is checkpointed but keeps the pair products of moment matching
    (:data:`~pilco_cli.gp.moments.PAIR_PRODUCTS`, m x (D+1) per target pair and step): the
    backward pass recomputes only the cheap parts of each step, not its m x m exponentials, and
    memory stays at O(T E^2 m D) instead of O(T E^2 m^2).
    """

    prepared = prepare_policy(policy, policy_config)

    @functools.partial(jax.checkpoint, policy=_SAVED_IN_THE_SCAN)
    def body(carry, _):
        mean, cov = carry
        v_mean, v_cov = state_action_joint(
            setup, prepared, policy_config, mean, cov, measurement_var
        )
        new_mean, new_cov = successor_state(setup, dynamics, v_mean, v_cov)
        cost_mean, cost_var = _state_cost(setup, new_mean, new_cov)
        return (new_mean, new_cov), (new_mean, new_cov, cost_mean, cost_var)

    initial_mean = jnp.asarray(initial_mean, dtype=jnp.float64)
    initial_cov = jnp.asarray(initial_cov, dtype=jnp.float64)
    _, (means, covs, cost_means, cost_vars) = jax.lax.scan(
        body, (initial_mean, initial_cov), None, length=horizon
    )
    c0_mean, c0_var = _state_cost(setup, initial_mean, initial_cov)
    return Prediction(
        state_mean=jnp.concatenate([initial_mean[None], means]),
        state_cov=jnp.concatenate([initial_cov[None], covs]),
        cost_mean=jnp.concatenate([c0_mean[None], cost_means]),
        cost_var=jnp.concatenate([c0_var[None], cost_vars]),
    )


def split_gaussian(
    mean: np.ndarray, cov: np.ndarray, indices: tuple[int, ...], components: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """An equal-weight Gaussian mixture with the mean and covariance of N(mean, cov).

    Along each entry i in ``indices``, K = ``components`` components: with a_i = cov[:, i] /
    sqrt(2 cov[i, i]) and the multipliers m_k = (2k - K + 1) sqrt(6 / (K (K + 1))), k = 0..K-1
    (+-1 for K = 2), the K^k components are N(mean + sum_i m_{k_i} a_i, cov - g sum_i a_i a_i^T)
    with g = 2 (K - 1) / K, for every choice of one k_i per entry. The multipliers are centred
    and their mean square is g, so the mixture's mean and covariance are again those of
    N(mean, cov); each component has 1/K of the entry's variance, spaced evenly. Used to estimate
    V(x_0) = E_{x_0}[V] (3.25) more finely than one Gaussian does when some start states in the
    tails of p(x_0) fail, or when the policy acts differently across a wide p(x_0). Returns means
    (K^k, d) and covariances (K^k, d, d); ``indices=()`` gives the single Gaussian.
    """
    if components < 2:
        raise ValueError(f"a split needs at least 2 components per entry, got {components}")
    mean = np.asarray(mean, dtype=np.float64)
    cov = np.asarray(cov, dtype=np.float64)
    if any(cov[i, i] <= 0.0 for i in indices):
        raise ValueError("cannot split p(x_0) along an entry without variance")
    offsets = [cov[:, i] / np.sqrt(2.0 * cov[i, i]) for i in indices]
    shrink = 2.0 * (components - 1) / components  # 1.0 exactly for K = 2
    shrunk = cov - shrink * sum((np.outer(a, a) for a in offsets), np.zeros_like(cov))
    if np.linalg.eigvalsh(0.5 * (shrunk + shrunk.T)).min() < -1e-12 * np.abs(cov).max():
        raise ValueError("the split entries are too strongly correlated to split independently")
    spacing = np.sqrt(6.0 / (components * (components + 1)))  # 1.0 exactly for K = 2
    multipliers = [(2.0 * k - components + 1.0) * spacing for k in range(components)]
    choices = np.array(list(itertools.product(multipliers, repeat=len(indices))))
    shift = choices @ np.asarray(offsets).reshape(len(indices), mean.shape[0])
    means = mean[None, :] + shift.reshape(-1, mean.shape[0])
    covs = np.broadcast_to(shrunk, (means.shape[0], *cov.shape)).copy()
    return means, covs


def objective_from_prediction(prediction: Prediction, exploration: float) -> jnp.ndarray:
    """V = sum_{t=0}^T E[c(x_t)] + b sigma[c(x_t)] (3.25)."""
    std = jnp.sqrt(jnp.maximum(prediction.cost_var, 0.0) + 1e-300)
    return jnp.sum(prediction.cost_mean + exploration * std)


def policy_objective(
    setup: PropagationSetup,
    horizon: int,
    exploration: float,
    policy,
    policy_config: PolicyConfig,
    dynamics: PredictiveGP,
    initial_mean: jnp.ndarray,
    initial_cov: jnp.ndarray,
    measurement_var: jnp.ndarray | None = None,
) -> jnp.ndarray:
    """The objective (3.25) of a policy under the dynamics model, from p(s_0)."""
    prediction = predict_trajectory(
        setup, horizon, policy, policy_config, dynamics, initial_mean, initial_cov, measurement_var
    )
    return objective_from_prediction(prediction, exploration)


# Compiled once per (setup, horizon, exploration, policy config, policy structure, padded size):
# everything static is hashable; arrays are traced.
objective_value_and_grad = jax.jit(
    jax.value_and_grad(policy_objective, argnums=3), static_argnums=(0, 1, 2, 4)
)
"""(setup, horizon, b, policy, config, dynamics, m0, S0[, measurement_var]) -> (V, dV/dpolicy);
jit-compiled."""

predict_trajectory_jit = jax.jit(predict_trajectory, static_argnums=(0, 1, 3))
"""Jit-compiled :func:`predict_trajectory` (setup, horizon, policy config static)."""


def predict_mixture(
    setup: PropagationSetup,
    horizon: int,
    policy,
    policy_config: PolicyConfig,
    dynamics: PredictiveGP,
    initial_means: np.ndarray,
    initial_covs: np.ndarray,
    measurement_var: jnp.ndarray | None = None,
) -> Prediction:
    """The long-term prediction from an equal-weight mixture for p(s_0) (:func:`split_gaussian`):
    each component propagated by moment matching, the results combined by their moments (mean
    of the means; mean of the covariances plus the covariance of the means; likewise for the
    costs). One component gives :func:`predict_trajectory` itself.
    """
    predictions = [
        predict_trajectory_jit(
            setup, horizon, policy, policy_config, dynamics, mean, cov, measurement_var
        )
        for mean, cov in zip(np.asarray(initial_means), np.asarray(initial_covs), strict=True)
    ]
    if len(predictions) == 1:
        return predictions[0]
    state_means = np.stack([np.asarray(p.state_mean) for p in predictions])
    cost_means = np.stack([np.asarray(p.cost_mean) for p in predictions])
    state_mean = state_means.mean(axis=0)
    spread = state_means - state_mean
    state_cov = np.mean([np.asarray(p.state_cov) for p in predictions], axis=0) + np.einsum(
        "kti,ktj->tij", spread, spread
    ) / len(predictions)
    cost_mean = cost_means.mean(axis=0)
    cost_var = np.mean([np.asarray(p.cost_var) for p in predictions], axis=0) + cost_means.var(
        axis=0
    )
    return Prediction(
        state_mean=jnp.asarray(state_mean),
        state_cov=jnp.asarray(state_cov),
        cost_mean=jnp.asarray(cost_mean),
        cost_var=jnp.asarray(cost_var),
    )
