"""Sine squashing of the preliminary policy: ``u = u_max * sin(u~)`` (report eqs. 3.7-3.8).

For a Gaussian preliminary action ``u~ ~ N(m, S)`` (F-dimensional, correlated), the mean and
covariance of the squashed action and its covariance with ``u~`` are exact; they come from the
sine moments of :mod:`pilco_cli.trig` (appendix A.1).
"""

from __future__ import annotations

from collections.abc import Sequence

from pilco_cli._jax import jnp
from pilco_cli.trig import sin_cos_moments

__all__ = ["squash", "squash_gaussian", "squash_moments"]


def squash(preliminary_actions: jnp.ndarray, u_max: Sequence[float] | jnp.ndarray) -> jnp.ndarray:
    """The deterministic squashing ``u = u_max * sin(u~)`` (eq. 3.7), batched over leading axes."""
    return jnp.asarray(u_max, dtype=preliminary_actions.dtype) * jnp.sin(preliminary_actions)


def squash_gaussian(
    mean: jnp.ndarray, cov: jnp.ndarray, u_max: Sequence[float] | jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Moments of ``u = u_max * sin(u~)`` for ``u~ ~ N(mean, cov)`` (eq. 3.8, appendix A.1).

    Returns:
        ``(u_mean (F,), u_cov (F, F), gain (F,))`` where ``gain = u_max * E[cos u~]`` is the
        expected derivative of the squashing, so that ``cov[v, u] = cov[v, u~] * gain`` for any
        ``v`` jointly Gaussian with ``u~`` (Stein's lemma). With it the state-action covariance
        needs no inverse of ``cov[u~]`` (which is singular for a deterministic state).
    """
    u_max = jnp.asarray(u_max, dtype=mean.dtype)
    action_dim = mean.shape[0]
    sc_mean, sc_cov, expected_jacobian = sin_cos_moments(mean, cov)
    u_mean = u_max * sc_mean[:action_dim]
    u_cov = u_max[:, None] * sc_cov[:action_dim, :action_dim] * u_max[None, :]
    gain = u_max * jnp.diagonal(expected_jacobian[:, :action_dim])
    return u_mean, u_cov, gain


def squash_moments(
    mean: jnp.ndarray, cov: jnp.ndarray, u_max: Sequence[float] | jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Mean, covariance and input-output covariance ``cov[u~, u]`` of ``u = u_max * sin(u~)``
    for ``u~ ~ N(mean, cov)`` (eqs. 3.7-3.8, appendix A.1); all three (F,), (F, F), (F, F)."""
    u_mean, u_cov, gain = squash_gaussian(mean, cov, u_max)
    return u_mean, u_cov, cov * gain[None, :]
