"""The linear preliminary policy ``u~ = W x + nu`` (report eq. 3.9), squashed by the sine."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from pilco_cli._jax import jnp
from pilco_cli.policies.squash import squash, squash_gaussian

__all__ = [
    "LinearPolicy",
    "init_linear_policy",
    "linear_actions",
    "linear_moments",
    "linear_preliminary_actions",
    "linear_preliminary_moments",
]

# Footnote 20: "sampled from a zero-mean Gaussian with variance 0.01".
INIT_STD = 0.1


class LinearPolicy(NamedTuple):
    """Parameters of ``u~ = W x + nu``: ``weights`` W (F, Dp) and ``offset`` nu (F,)."""

    weights: jnp.ndarray
    offset: jnp.ndarray


def init_linear_policy(rng: np.random.Generator, input_dim: int, action_dim: int) -> LinearPolicy:
    """Random initial linear policy: every weight and offset ~ N(0, 0.01) (report footnote 20)."""
    weights = rng.normal(0.0, INIT_STD, size=(action_dim, input_dim))
    offset = rng.normal(0.0, INIT_STD, size=action_dim)
    return LinearPolicy(jnp.asarray(weights), jnp.asarray(offset))


def linear_preliminary_moments(
    policy: LinearPolicy, mean: jnp.ndarray, cov: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Exact moments of ``u~ = W x + nu`` for ``x ~ N(mean, cov)`` (text after eq. 3.9).

    Returns ``(W mean + nu, W cov W^T, cov[x, u~] = cov W^T)``.
    """
    weights, offset = policy
    cross = cov @ weights.T
    return weights @ mean + offset, weights @ cross, cross


def linear_preliminary_actions(policy: LinearPolicy, inputs: jnp.ndarray) -> jnp.ndarray:
    """``u~ = W x + nu`` for a batch of inputs (B, Dp) -> (B, F) (eq. 3.9)."""
    return inputs @ policy.weights.T + policy.offset


def linear_moments(
    policy: LinearPolicy,
    u_max: Sequence[float] | jnp.ndarray,
    mean: jnp.ndarray,
    cov: jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Moments of the squashed linear policy ``u = u_max sin(W x + nu)`` (eqs. 3.7-3.9).

    Exact, because ``u~`` is exactly Gaussian.
    Returns ``(M_u (F,), S_u (F, F), cov[x, u] (Dp, F))``.
    """
    u_tilde_mean, u_tilde_cov, state_u_tilde_cov = linear_preliminary_moments(policy, mean, cov)
    u_mean, u_cov, gain = squash_gaussian(u_tilde_mean, u_tilde_cov, u_max)
    return u_mean, u_cov, state_u_tilde_cov * gain[None, :]


def linear_actions(
    policy: LinearPolicy, u_max: Sequence[float] | jnp.ndarray, inputs: jnp.ndarray
) -> jnp.ndarray:
    """The squashed linear policy ``u_max sin(W x + nu)`` for a batch (B, Dp) -> (B, F)."""
    return squash(linear_preliminary_actions(policy, inputs), u_max)
