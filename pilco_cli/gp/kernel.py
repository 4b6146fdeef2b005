"""The squared-exponential ARD kernel (report eq. 2.2) and how its matrices are computed.

A kernel is written on a single pair of points; :func:`gram_matrix` turns any such pairwise
function into a matrix by mapping it over two sets of points (``jax.vmap``), so the definition of
a kernel stays apart from the computation of its Gram matrix. Everything is float64 JAX.
"""

from __future__ import annotations

from collections.abc import Callable

from pilco_cli._jax import jax, jnp

PairKernel = Callable[..., jnp.ndarray]


def se_ard(
    x: jnp.ndarray,
    x_other: jnp.ndarray,
    log_lengthscales: jnp.ndarray,
    log_signal_std: jnp.ndarray,
) -> jnp.ndarray:
    """SE-ARD covariance of two points, eq. (2.2).

    ``k(x, x') = alpha^2 exp(-1/2 (x - x')^T Lambda^{-1} (x - x'))`` with
    ``Lambda = diag(exp(2 log_lengthscales))`` and ``alpha = exp(log_signal_std)``.
    ``x`` and ``x_other`` have shape (D,); the result is a scalar. The noise term of the report's
    covariance function is not part of the kernel (it is added on the Gram matrix diagonal).
    """
    scaled_difference = (x - x_other) * jnp.exp(-log_lengthscales)
    return jnp.exp(2.0 * log_signal_std - 0.5 * jnp.sum(scaled_difference**2))


def gram_matrix(
    kernel: PairKernel, inputs: jnp.ndarray, other_inputs: jnp.ndarray, *kernel_parameters
) -> jnp.ndarray:
    """Matrix ``K[i, j] = kernel(inputs[i], other_inputs[j], *kernel_parameters)``.

    ``inputs`` (n, D) and ``other_inputs`` (m, D) give an (n, m) matrix; the parameters are shared
    by all pairs.
    """

    def row(point: jnp.ndarray) -> jnp.ndarray:
        return jax.vmap(lambda other: kernel(point, other, *kernel_parameters))(other_inputs)

    return jax.vmap(row)(inputs)


def se_ard_gram(
    inputs: jnp.ndarray,
    other_inputs: jnp.ndarray,
    log_lengthscales: jnp.ndarray,
    log_signal_std: jnp.ndarray,
) -> jnp.ndarray:
    """SE-ARD Gram matrix of eq. (2.2) between ``inputs`` (n, D) and ``other_inputs`` (m, D)."""
    return gram_matrix(se_ard, inputs, other_inputs, log_lengthscales, log_signal_std)


def se_ard_gram_per_target(
    inputs: jnp.ndarray,
    other_inputs: jnp.ndarray,
    log_lengthscales: jnp.ndarray,
    log_signal_std: jnp.ndarray,
) -> jnp.ndarray:
    """SE-ARD Gram matrices (E, n, m) of E independent GPs sharing their inputs, eq. (2.2).

    ``log_lengthscales`` has shape (E, D) and ``log_signal_std`` shape (E,).
    """
    return jax.vmap(se_ard_gram, in_axes=(None, None, 0, 0))(
        inputs, other_inputs, log_lengthscales, log_signal_std
    )
