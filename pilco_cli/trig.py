"""Gaussian moments of sines and cosines: the trig augmentation of a state (report appendix A.1).

Angles are represented by their sine and cosine wherever the tool needs a smooth, periodic
function of the state: the policy inputs, the cost coordinates (report eqs. 3.36, 3.41, 3.45) and
the sine squashing of the actions (eq. 3.7). For a Gaussian state ``x ~ N(m, S)`` and a matrix
``A`` (k x D) whose rows pick the angles (or sums and differences of angles, as the unicycle's cost
does), this module computes the exact mean and covariance of

    z = [x, sin(A x), cos(A x)]

jointly, cross-covariances included. The univariate integrals are those of appendix A.1; the
cross terms follow from the same identity, ``E[exp(i w^T y)] = exp(i w^T m - w^T S w / 2)``, applied
to ``y_i + y_j`` and ``y_i - y_j``, and ``cov[x, g(y)] = cov[x, y] E[dg/dy]`` (Stein's lemma) gives
the covariance between the state and its sines and cosines.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np

from pilco_cli._jax import jnp

__all__ = [
    "angle_matrix",
    "augment",
    "augment_moments",
    "augmented_dim",
    "replace_angles_indices",
    "sin_cos_moments",
]


def _damped_expm1(c: jnp.ndarray, half_sum: jnp.ndarray) -> jnp.ndarray:
    """``exp(-half_sum) * (exp(c) - 1)`` for ``|c| <= half_sum`` (a covariance and the mean of the
    two variances), accurate for small ``c`` and free of overflow for large variances: a long
    prediction that has lost track of an angle reaches variances of hundreds, where ``expm1(c)``
    alone overflows and ``0 * inf`` gave NaN. Both branches are finite, so gradients are too."""
    large = jnp.abs(c) > 1.0
    small_c = jnp.where(large, 0.0, c)
    return jnp.where(
        large,
        jnp.exp(c - half_sum) - jnp.exp(-half_sum),
        jnp.exp(-half_sum) * jnp.expm1(small_c),
    )


def sin_cos_moments(mean: jnp.ndarray, cov: jnp.ndarray) -> tuple[jnp.ndarray, ...]:
    """Exact mean and covariance of ``[sin(y), cos(y)]`` for ``y ~ N(mean, cov)`` (appendix A.1).

    Args:
        mean: (k,) mean of the angles ``y``.
        cov: (k, k) covariance of ``y`` (positive semi-definite; may be singular or zero).

    Returns:
        ``(sc_mean (2k,), sc_cov (2k, 2k), expected_jacobian (k, 2k))``. The vector is ordered
        ``[sin y_1..sin y_k, cos y_1..cos y_k]``. ``expected_jacobian = E[d[sin y, cos y]/dy]``
        ``= [diag(E cos y), -diag(E sin y)]``, so that for any ``v`` jointly Gaussian with ``y``,
        ``cov[v, [sin y, cos y]] = cov[v, y] @ expected_jacobian`` (Stein's lemma).

    The covariances are written as ``exp(-(s_i + s_j)/2) * expm1(+-c_ij) * (...)`` rather than as
    ``E[product] - E E``, which keeps them accurate (and exactly zero) for small variances, and
    without overflow for large ones (:func:`_damped_expm1`).
    """
    variances = jnp.diagonal(cov)
    damping = jnp.exp(-0.5 * variances)
    expected_sin = damping * jnp.sin(mean)
    expected_cos = damping * jnp.cos(mean)

    half_sum = 0.5 * (variances[:, None] + variances[None, :])
    grow = _damped_expm1(cov, half_sum)  # from E[cos/sin(y_i - y_j)]
    shrink = _damped_expm1(-cov, half_sum)  # from E[cos/sin(y_i + y_j)]
    mean_diff = mean[:, None] - mean[None, :]
    mean_sum = mean[:, None] + mean[None, :]

    cov_sin_sin = 0.5 * (grow * jnp.cos(mean_diff) - shrink * jnp.cos(mean_sum))
    cov_cos_cos = 0.5 * (grow * jnp.cos(mean_diff) + shrink * jnp.cos(mean_sum))
    cov_sin_cos = 0.5 * (shrink * jnp.sin(mean_sum) + grow * jnp.sin(mean_diff))

    sc_mean = jnp.concatenate([expected_sin, expected_cos])
    sc_cov = jnp.block([[cov_sin_sin, cov_sin_cos], [cov_sin_cos.T, cov_cos_cos]])
    expected_jacobian = jnp.concatenate([jnp.diag(expected_cos), -jnp.diag(expected_sin)], axis=1)
    return sc_mean, sc_cov, expected_jacobian


def augment_moments(
    mean: jnp.ndarray, cov: jnp.ndarray, angle_map: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Mean and covariance of ``z = [x, sin(A x), cos(A x)]`` for ``x ~ N(mean, cov)`` (app. A.1).

    Args:
        mean: (D,) state mean.
        cov: (D, D) state covariance.
        angle_map: ``A``, (k, D); row i defines the angle ``(A x)_i``.

    Returns:
        ``(z_mean (D+2k,), z_cov (D+2k, D+2k), cross (D, D+2k))`` with ``cross = cov[x, z]``
        (its first D columns are ``cov`` itself). All moments are exact: the only approximation
        made downstream is to treat ``z`` as Gaussian.
    """
    angle_map = jnp.asarray(angle_map, dtype=mean.dtype)
    angle_mean = angle_map @ mean
    state_angle_cov = cov @ angle_map.T  # cov[x, A x], (D, k)
    angle_cov = angle_map @ state_angle_cov
    sc_mean, sc_cov, expected_jacobian = sin_cos_moments(angle_mean, angle_cov)
    state_sc_cov = state_angle_cov @ expected_jacobian  # (D, 2k)

    z_mean = jnp.concatenate([mean, sc_mean])
    z_cov = jnp.block([[cov, state_sc_cov], [state_sc_cov.T, sc_cov]])
    cross = jnp.concatenate([cov, state_sc_cov], axis=1)
    return z_mean, z_cov, cross


def augment(states: Any, angle_map: Any, xp: ModuleType = jnp) -> Any:
    """The deterministic augmentation ``z = [x, sin(A x), cos(A x)]``, batched over leading axes.

    The one place that builds these coordinates, for the policy inputs, the GP inputs and the cost
    coordinates alike (report eqs. 3.36, 3.41, 3.45 slice them).

    Args:
        states: (..., D), an array of the module ``xp``.
        angle_map: ``A``, (k, D).
        xp: the array module, ``jax.numpy`` (the default) or ``numpy``. NumPy callers pass
            ``numpy`` and get NumPy arrays, JAX callers get JAX arrays: the two modules' sines
            and cosines may differ in the last bit, so each caller stays with its own.

    Returns:
        (..., D + 2k), the same coordinates as :func:`augment_moments`.
    """
    angles = states @ xp.asarray(angle_map, dtype=states.dtype).T
    return xp.concatenate([states, xp.sin(angles), xp.cos(angles)], axis=-1)


def angle_matrix(state_dim: int, angle_indices: Sequence[int]) -> np.ndarray:
    """The matrix ``A`` (k x D) that selects the listed state entries as the angles to augment."""
    selector = np.zeros((len(angle_indices), state_dim))
    selector[np.arange(len(angle_indices)), list(angle_indices)] = 1.0
    return selector


def replace_angles_indices(state_dim: int, angle_indices: Sequence[int]) -> tuple[int, ...]:
    """Indices into ``z = [x, sin(A x), cos(A x)]`` that keep the non-angle state entries and the
    sines and cosines, i.e. the state with every angle replaced by its sine and cosine (the policy
    inputs of report section 3.7.1). ``A`` must be :func:`angle_matrix` of the same angles."""
    angles = set(angle_indices)
    kept = [index for index in range(state_dim) if index not in angles]
    return (*kept, *range(state_dim, state_dim + 2 * len(angle_indices)))


def augmented_dim(state_dim: int, angle_count: int) -> int:
    """Length ``D + 2k`` of the augmented vector ``z``."""
    return state_dim + 2 * angle_count
