"""Policies: linear (report eq. 3.9) and RBF network (eq. 3.10), both squashed by the sine (3.7).

A policy is an immutable pytree of its parameters (:class:`LinearPolicy` or :class:`RBFPolicy`);
the fixed settings that are not optimised live in :class:`PolicyConfig`, a static (hashable)
argument of the jit-compiled functions below. The inputs of a policy
are the trig-augmented state (angles replaced by their sines and cosines, see
:func:`pilco_cli.trig.replace_angles_indices`). Every function here is pure JAX, differentiable
with respect to every field of the policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.errors import PilcoUserError
from pilco_cli.gp.model import PredictiveGP
from pilco_cli.policies.linear import (
    LinearPolicy,
    init_linear_policy,
    linear_actions,
    linear_moments,
    linear_preliminary_actions,
    linear_preliminary_moments,
)
from pilco_cli.policies.rbf import (
    RBFPolicy,
    init_rbf_policy,
    rbf_actions,
    rbf_moments,
    rbf_moments_from_predictive,
    rbf_predictive_gp,
    rbf_preliminary_actions,
    rbf_preliminary_moments,
)
from pilco_cli.policies.squash import squash, squash_gaussian, squash_moments

__all__ = [
    "LinearPolicy",
    "Policy",
    "PolicyConfig",
    "RBFPolicy",
    "init_linear_policy",
    "init_rbf_policy",
    "policy_actions",
    "policy_from_group",
    "policy_moments",
    "policy_to_group",
    "preliminary_actions",
    "preliminary_moments",
    "prepare_policy",
    "prepared_policy_moments",
    "squash",
    "squash_gaussian",
    "squash_moments",
]

Policy = LinearPolicy | RBFPolicy
_KINDS = {"rbf": RBFPolicy, "linear": LinearPolicy}


@dataclass(frozen=True)
class PolicyConfig:
    """Fixed (not optimised) policy settings; hashable, so it can be a static jit argument.

    ``u_max``: action bounds, one per action (eq. 3.7). ``signal_std`` and ``noise_std``: the RBF
    network's kernel amplitude and the noise of its pseudo-targets (eq. 3.10); the noise keeps
    ``K + noise^2 I`` well conditioned.
    """

    u_max: tuple[float, ...]
    signal_std: float = 1.0
    noise_std: float = 0.01

    def __post_init__(self) -> None:
        object.__setattr__(self, "u_max", tuple(float(bound) for bound in self.u_max))
        if not self.u_max or any(not bound > 0 for bound in self.u_max):
            raise PilcoUserError(
                f"action bounds u_max={self.u_max} must be positive", fix="give one bound > 0 each"
            )
        if not (self.signal_std > 0 and self.noise_std > 0):
            raise PilcoUserError(
                f"RBF signal_std={self.signal_std} and noise_std={self.noise_std} must be positive"
            )

    @property
    def action_dim(self) -> int:
        return len(self.u_max)


def _unknown(policy: object) -> TypeError:
    return TypeError(f"not a policy: {type(policy).__name__}")


@partial(jax.jit, static_argnums=1)
def preliminary_moments(
    policy: Policy, config: PolicyConfig, mean: jnp.ndarray, cov: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Moments ``(M (F,), S (F, F), cov[x, u~] (Dp, F))`` of the unsquashed policy ``u~`` for
    ``x ~ N(mean, cov)``: exact for the linear policy (eq. 3.9), eqs. 3.11-3.12 for the RBF."""
    if isinstance(policy, LinearPolicy):
        return linear_preliminary_moments(policy, mean, cov)
    if isinstance(policy, RBFPolicy):
        return rbf_preliminary_moments(policy, config.signal_std, config.noise_std, mean, cov)
    raise _unknown(policy)


@partial(jax.jit, static_argnums=1)
def preliminary_actions(policy: Policy, config: PolicyConfig, inputs: jnp.ndarray) -> jnp.ndarray:
    """The unsquashed policy ``u~(x)`` (eqs. 3.9-3.10) for a batch (B, Dp) -> (B, F)."""
    if isinstance(policy, LinearPolicy):
        return linear_preliminary_actions(policy, inputs)
    if isinstance(policy, RBFPolicy):
        return rbf_preliminary_actions(policy, config.signal_std, config.noise_std, inputs)
    raise _unknown(policy)


@partial(jax.jit, static_argnums=1)
def policy_moments(
    policy: Policy, config: PolicyConfig, mean: jnp.ndarray, cov: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Moments of the squashed action ``u = u_max sin(u~(x))`` for ``x ~ N(mean, cov)``
    (eqs. 3.7-3.12): ``(M_u (F,), S_u (F, F), C_xu = cov[x, u] (Dp, F))``."""
    if isinstance(policy, LinearPolicy):
        return linear_moments(policy, config.u_max, mean, cov)
    if isinstance(policy, RBFPolicy):
        return rbf_moments(policy, config.u_max, config.signal_std, config.noise_std, mean, cov)
    raise _unknown(policy)


@partial(jax.jit, static_argnums=1)
def policy_actions(policy: Policy, config: PolicyConfig, inputs: jnp.ndarray) -> jnp.ndarray:
    """The deterministic squashed policy ``pi(x) = u_max sin(u~(x))`` (eq. 3.7), (B, Dp) -> (B, F).

    Equals the mean of :func:`policy_moments` at zero input covariance."""
    if isinstance(policy, LinearPolicy):
        return linear_actions(policy, config.u_max, inputs)
    if isinstance(policy, RBFPolicy):
        return rbf_actions(policy, config.u_max, config.signal_std, config.noise_std, inputs)
    raise _unknown(policy)


def prepare_policy(policy: Policy, config: PolicyConfig) -> LinearPolicy | PredictiveGP:
    """What a policy's moments need that does not depend on the input distribution: the RBF
    network's deterministic GP with its weights ``beta = (K + noise^2 I)^{-1} y`` (eq. 3.10), or
    the linear policy itself. A long-term prediction prepares once and calls
    :func:`prepared_policy_moments` at every step."""
    if isinstance(policy, LinearPolicy):
        return policy
    if isinstance(policy, RBFPolicy):
        return rbf_predictive_gp(policy, config.signal_std, config.noise_std)
    raise _unknown(policy)


def prepared_policy_moments(
    prepared: LinearPolicy | PredictiveGP, config: PolicyConfig, mean: jnp.ndarray, cov: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """:func:`policy_moments` from :func:`prepare_policy`'s result (same values)."""
    if isinstance(prepared, LinearPolicy):
        return linear_moments(prepared, config.u_max, mean, cov)
    if isinstance(prepared, PredictiveGP):
        return rbf_moments_from_predictive(prepared, config.u_max, mean, cov)
    raise _unknown(prepared)


def policy_to_group(policy: Policy) -> dict[str, Any]:
    """The stored form of a policy (``policy/`` of ``/searches/NNN/``): its ``kind`` ("rbf" |
    "linear") and one float64 array per parameter (``centres``, ``pseudo_targets``,
    ``log_lengthscales`` or ``weights``, ``offset``)."""
    kind = next((name for name, cls in _KINDS.items() if isinstance(policy, cls)), None)
    if kind is None:
        raise _unknown(policy)
    group: dict[str, Any] = {"kind": kind}
    for name, value in policy._asdict().items():
        group[name] = np.asarray(value, dtype=np.float64)
    return group


def policy_from_group(group: dict[str, Any]) -> Policy:
    """The policy stored by :func:`policy_to_group` (``kind`` may be stored as bytes)."""
    kind = group["kind"]
    kind = kind.decode() if isinstance(kind, bytes) else str(kind)
    cls = _KINDS[kind]
    return cls(**{name: np.asarray(group[name], dtype=np.float64) for name in cls._fields})
