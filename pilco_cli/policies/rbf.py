"""The RBF-network preliminary policy, a "deterministic GP" (report eqs. 3.10-3.12).

``u~_f(x) = sum_s beta_fs k_f(x_s, x)`` with ``beta_f = (K_f + sigma_pi^2 I)^{-1} y_f`` (eq. 3.10):
the centres ``x_s`` are the pseudo-inputs, ``y`` the pseudo-targets, and ``k_f`` the SE-ARD kernel
of the GP layer with the policy's own length-scales and a fixed signal std. Its moments for a
Gaussian input are those of GP moment matching without the model-variance term (eqs. 3.11-3.12),
so they are computed by :func:`pilco_cli.gp.moments.moment_match_core` with
``model_variance=False``: one piece of code for one job.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.kernel import se_ard_gram_per_target
from pilco_cli.gp.moments import PredictiveGP, moment_match_core
from pilco_cli.policies.squash import squash, squash_gaussian

__all__ = [
    "RBFPolicy",
    "init_rbf_policy",
    "rbf_actions",
    "rbf_moments",
    "rbf_moments_from_predictive",
    "rbf_predictive_gp",
    "rbf_preliminary_actions",
    "rbf_preliminary_moments",
]

# Footnote 20: pseudo-targets "sampled from a zero-mean Gaussian with variance 0.01".
INIT_TARGET_STD = 0.1


class RBFPolicy(NamedTuple):
    """Parameters of the RBF policy: ``centres`` (N, Dp), ``pseudo_targets`` (N, F),
    ``log_lengthscales`` (F, Dp), one set of length-scales per action dimension."""

    centres: jnp.ndarray
    pseudo_targets: jnp.ndarray
    log_lengthscales: jnp.ndarray


def init_rbf_policy(
    rng: np.random.Generator,
    basis_functions: int,
    input_mean: np.ndarray,
    input_cov: np.ndarray,
    action_dim: int,
    lengthscales: Sequence[float] | np.ndarray | None = None,
) -> RBFPolicy:
    """Random initial RBF policy (report footnote 20).

    The centres are drawn from ``N(input_mean, input_cov)`` (the learning context passes the
    distribution of the policy input under p(x0), or footnote 20's variance 0.1 around its mean
    when the task sets ``policy.centre_variance``), the pseudo-targets from ``N(0, 0.01)``,
    and the length-scales are ``lengthscales`` (one per input, shared by all actions; default 1).
    """
    input_mean = np.asarray(input_mean, dtype=float)
    input_dim = input_mean.shape[0]
    centres = rng.multivariate_normal(
        input_mean, np.asarray(input_cov, dtype=float), size=basis_functions, method="eigh"
    )
    pseudo_targets = rng.normal(0.0, INIT_TARGET_STD, size=(basis_functions, action_dim))
    if lengthscales is None:
        lengthscales = np.ones(input_dim)
    lengthscales = np.broadcast_to(np.asarray(lengthscales, dtype=float), (action_dim, input_dim))
    return RBFPolicy(
        jnp.asarray(centres), jnp.asarray(pseudo_targets), jnp.asarray(np.log(lengthscales))
    )


def rbf_predictive_gp(policy: RBFPolicy, signal_std: float, noise_std: float) -> PredictiveGP:
    """The deterministic GP of the policy: weights ``beta = (K + noise^2 I)^{-1} y`` (eq. 3.10).

    ``K`` (one per action) is the SE-ARD Gram matrix of the centres with the policy's length-scales
    and signal std; ``noise_std`` is fixed and keeps ``K + noise^2 I`` well conditioned.
    """
    action_dim = policy.pseudo_targets.shape[1]
    log_signal_std = jnp.full(action_dim, jnp.log(signal_std))
    gram = se_ard_gram_per_target(
        policy.centres, policy.centres, policy.log_lengthscales, log_signal_std
    )
    gram = gram + noise_std**2 * jnp.eye(policy.centres.shape[0])

    def weights(gram_f: jnp.ndarray, targets_f: jnp.ndarray) -> jnp.ndarray:
        factor = jax.scipy.linalg.cho_factor(gram_f, lower=True)
        return jax.scipy.linalg.cho_solve(factor, targets_f)

    beta = jax.vmap(weights)(gram, policy.pseudo_targets.T)
    return PredictiveGP(
        inputs=policy.centres,
        beta=beta,
        inv_gram=None,
        log_lengthscales=policy.log_lengthscales,
        log_signal_std=log_signal_std,
    )


def rbf_preliminary_moments(
    policy: RBFPolicy, signal_std: float, noise_std: float, mean: jnp.ndarray, cov: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Exact mean (eq. 3.11), covariance (eq. 3.12, multivariate) and input-output covariance
    ``cov[x, u~]`` of the unsquashed RBF policy for ``x ~ N(mean, cov)``."""
    predictive = rbf_predictive_gp(policy, signal_std, noise_std)
    return moment_match_core(predictive, mean, cov, model_variance=False)


def rbf_preliminary_actions(
    policy: RBFPolicy, signal_std: float, noise_std: float, inputs: jnp.ndarray
) -> jnp.ndarray:
    """``u~(x) = sum_s beta_s k(x_s, x)`` (eq. 3.10) for a batch of inputs (B, Dp) -> (B, F)."""
    predictive = rbf_predictive_gp(policy, signal_std, noise_std)
    cross_gram = se_ard_gram_per_target(
        inputs, predictive.inputs, predictive.log_lengthscales, predictive.log_signal_std
    )  # (F, B, N)
    return jnp.einsum("fbn,fn->bf", cross_gram, predictive.beta)


def rbf_moments(
    policy: RBFPolicy,
    u_max: Sequence[float] | jnp.ndarray,
    signal_std: float,
    noise_std: float,
    mean: jnp.ndarray,
    cov: jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Moments of the squashed RBF policy ``u = u_max sin(u~(x))`` (eqs. 3.7-3.8, 3.10-3.12).

    ``u~`` is moment matched to a Gaussian jointly with ``x``; the squashing moments and
    ``cov[x, u] = cov[x, u~] diag(u_max E[cos u~])`` are exact for that Gaussian.
    Returns ``(M_u (F,), S_u (F, F), cov[x, u] (Dp, F))``.
    """
    predictive = rbf_predictive_gp(policy, signal_std, noise_std)
    return rbf_moments_from_predictive(predictive, u_max, mean, cov)


def rbf_moments_from_predictive(
    predictive: PredictiveGP,
    u_max: Sequence[float] | jnp.ndarray,
    mean: jnp.ndarray,
    cov: jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """:func:`rbf_moments` from the policy's deterministic GP (:func:`rbf_predictive_gp`), which
    does not depend on the input distribution: a long-term prediction computes it once."""
    u_tilde_mean, u_tilde_cov, state_u_tilde_cov = moment_match_core(
        predictive, mean, cov, model_variance=False
    )
    u_mean, u_cov, gain = squash_gaussian(u_tilde_mean, u_tilde_cov, u_max)
    return u_mean, u_cov, state_u_tilde_cov * gain[None, :]


def rbf_actions(
    policy: RBFPolicy,
    u_max: Sequence[float] | jnp.ndarray,
    signal_std: float,
    noise_std: float,
    inputs: jnp.ndarray,
) -> jnp.ndarray:
    """The squashed RBF policy ``u_max sin(u~(x))`` for a batch of inputs (B, Dp) -> (B, F)."""
    return squash(rbf_preliminary_actions(policy, signal_std, noise_std, inputs), u_max)
