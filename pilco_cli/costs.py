"""Immediate costs of a state: saturating (report eqs. 3.18-3.24) and quadratic (eqs. 3.29-3.31).

Both depend on the state through cost coordinates ``j`` (eqs. 3.36, 3.41, 3.45): the state
augmented with sines and cosines of angle combinations ``A x`` (:mod:`pilco_cli.trig`) and then
sliced, ``j = [x, sin(A x), cos(A x)][j_indices]``. With ``W = a C`` (``a = 1 / width``) and
``T^{-1} = W^T W`` (eq. 3.38) the squared scaled distance is ``|W (j - j_target)|^2``.

Every formula is written with the small (rows x rows) matrix ``B = I + W S W^T`` instead of the
report's ``(I + S T^{-1})``; the two agree by Sylvester's determinant identity and the
push-through identity ``T^{-1} (I + S T^{-1})^{-1} = W^T B^{-1} W``, and B is symmetric positive
definite even where ``T^{-1}`` is singular.
"""

from __future__ import annotations

from functools import partial
from typing import Literal

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.errors import PilcoUserError
from pilco_cli.trig import augment, augment_moments

__all__ = [
    "COST_KINDS",
    "CostKind",
    "cost_moments",
    "immediate_cost",
    "quadratic_cost_moments",
    "saturating_cost_moments",
]

CostKind = Literal["saturating", "quadratic"]
COST_KINDS: tuple[str, ...] = ("saturating", "quadratic")


def _gaussian_exp_moment(
    scaled_offset: jnp.ndarray, scaled_cov: jnp.ndarray, factor: float
) -> jnp.ndarray:
    """``E[exp(-factor/2 |r|^2)]`` for ``r ~ N(scaled_offset, scaled_cov)`` (eqs. 3.20, 3.23).

    ``= |I + factor R|^{-1/2} exp(-factor/2 r0^T (I + factor R)^{-1} r0)``.
    """
    identity = jnp.eye(scaled_offset.shape[0], dtype=scaled_offset.dtype)
    chol = jnp.linalg.cholesky(identity + factor * scaled_cov)
    whitened = jax.scipy.linalg.solve_triangular(chol, scaled_offset, lower=True)
    log_det = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol)))
    return jnp.exp(-0.5 * log_det - 0.5 * factor * jnp.sum(whitened**2))


def _scaled(
    mean: jnp.ndarray, cov: jnp.ndarray, weights: jnp.ndarray, target: jnp.ndarray, width: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    scale = jnp.asarray(weights, dtype=mean.dtype) / width
    scaled_offset = scale @ (mean - jnp.asarray(target, dtype=mean.dtype))
    return scaled_offset, scale @ cov @ scale.T


def saturating_cost_moments(
    mean: jnp.ndarray, cov: jnp.ndarray, weights: jnp.ndarray, target: jnp.ndarray, width: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean and variance of ``c(j) = 1 - exp(-1/2 (j - t)^T T^{-1} (j - t))`` for
    ``j ~ N(mean, cov)``, ``T^{-1} = a^2 C^T C``, ``a = 1 / width`` (eqs. 3.18-3.24).

    ``weights`` is C (rows, n), ``target`` is t (n,). Writing ``e = 1 - c``: ``E[c] = 1 - E[e]``
    (eq. 3.20) and ``var[c] = var[e] = E[e^2] - E[e]^2``, where ``E[e^2]`` is the expression of
    eq. 3.23 (the report labels it ``E[c^2]``, but it is the second moment of ``e``, not of c).
    """
    scaled_offset, scaled_cov = _scaled(mean, cov, weights, target, width)
    first = _gaussian_exp_moment(scaled_offset, scaled_cov, 1.0)
    second = _gaussian_exp_moment(scaled_offset, scaled_cov, 2.0)
    return 1.0 - first, jnp.maximum(second - first**2, 0.0)


def quadratic_cost_moments(
    mean: jnp.ndarray, cov: jnp.ndarray, weights: jnp.ndarray, target: jnp.ndarray, width: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean and variance of ``c(j) = (j - t)^T T^{-1} (j - t)`` for ``j ~ N(mean, cov)``,
    ``T^{-1} = a^2 C^T C``, ``a = 1 / width`` (eqs. 3.29-3.31)."""
    scaled_offset, scaled_cov = _scaled(mean, cov, weights, target, width)
    expected = jnp.trace(scaled_cov) + jnp.sum(scaled_offset**2)
    variance = 2.0 * jnp.sum(scaled_cov * scaled_cov.T) + 4.0 * (
        scaled_offset @ scaled_cov @ scaled_offset
    )
    return expected, variance


def _check_kind(kind: str) -> None:
    if kind not in COST_KINDS:
        raise PilcoUserError(
            f"unknown cost kind {kind!r}", fix=f"use one of {', '.join(COST_KINDS)}"
        )


@partial(jax.jit, static_argnames=("kind", "j_indices"))
def cost_moments(
    kind: CostKind,
    state_mean: jnp.ndarray,
    state_cov: jnp.ndarray,
    angle_map: jnp.ndarray,
    j_indices: tuple[int, ...],
    weights: jnp.ndarray,
    j_target: jnp.ndarray,
    width: float,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean and variance of the immediate cost of a Gaussian state ``x ~ N(state_mean, state_cov)``.

    The state is augmented with ``sin/cos(A x)`` (appendix A.1), ``j`` is sliced out with
    ``j_indices`` and treated as Gaussian (eqs. 3.36-3.37), and the cost moments follow from
    eqs. 3.20-3.24 (``kind="saturating"``) or 3.30-3.31 (``kind="quadratic"``). ``kind`` and
    ``j_indices`` (a tuple) are static arguments of the compiled function.
    """
    _check_kind(kind)
    z_mean, z_cov, _ = augment_moments(state_mean, state_cov, angle_map)
    indices = np.asarray(j_indices)
    j_mean = z_mean[indices]
    j_cov = z_cov[indices][:, indices]
    moments = saturating_cost_moments if kind == "saturating" else quadratic_cost_moments
    return moments(j_mean, j_cov, weights, j_target, width)


def immediate_cost(
    kind: CostKind,
    states: np.ndarray,
    angle_map: np.ndarray,
    j_indices: tuple[int, ...],
    weights: np.ndarray,
    j_target: np.ndarray,
    width: float,
) -> np.ndarray:
    """Cost of real states (B, D) -> (B,), in NumPy: eq. 3.18 (saturating) or 3.29 (quadratic)
    with ``d^2 = |a C (j(x) - j_target)|^2`` (eqs. 3.35-3.38)."""
    _check_kind(kind)
    augmented = augment(np.asarray(states, dtype=float), angle_map, xp=np)
    offsets = augmented[..., list(j_indices)] - np.asarray(j_target, dtype=float)
    scaled = offsets @ (np.asarray(weights, dtype=float) / width).T
    squared_distance = np.sum(scaled**2, axis=-1)
    if kind == "saturating":
        return -np.expm1(-0.5 * squared_distance)
    return squared_distance
