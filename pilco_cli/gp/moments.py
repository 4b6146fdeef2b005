"""Exact moment matching of E SE-ARD GPs at a Gaussian input x ~ N(mu, Sigma) (section 2.3.2-3).

:func:`moment_match_core` is pure JAX on a :class:`PredictiveGP`, differentiable with respect to
``mu``, ``Sigma`` and every field of the representation; the lead's objective jits it together
with the rest of a propagation step. Only small D x D matrices are inverted (no batched solve
with n right-hand sides, which is pathologically slow on XLA CPU), the E (E+1) / 2 target pairs
of the symmetric covariance are computed once each, and padded rows (zero weights) are exact
no-ops. The variances are *latent* (no observation noise).

The weighted sums over the m x m matrices Q of eq. (2.25) have a custom reverse-mode rule. The
products their gradients need do not depend on the cotangent, so the forward pass computes them
from the one Q it builds (two products of Q with m x (D+1) matrices; one for a diagonal pair,
whose Q is symmetric) and keeps only those m x (D+1) results: no m x m residual, and Q is never
rebuilt. The products are tagged :data:`PAIR_PRODUCTS`, so a checkpointed caller (the
propagation's scan) can save them and recompute only the cheap rest of a step. Differentiate
with reverse mode (``jax.grad``, ``jax.vjp``); forward mode (``jax.jvp``, ``jax.jacfwd``) is
not available through a custom VJP.
"""

from __future__ import annotations

import numpy as np
from jax.ad_checkpoint import checkpoint_name

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.dynamics import DynamicsModel
from pilco_cli.gp.model import PredictiveGP

PAIR_PRODUCTS = "moments.pair_products"
"""Name of the products of the pair sums' forward pass: what a checkpointed caller should save."""


def _spd_inverse_and_logdet(matrix: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Inverse and log-determinant of a small symmetric positive definite matrix."""
    factor = jnp.linalg.cholesky(matrix)
    identity = jnp.eye(matrix.shape[-1], dtype=matrix.dtype)
    inverse_factor = jax.scipy.linalg.solve_triangular(factor, identity, lower=True)
    inverse = inverse_factor.T @ inverse_factor
    return inverse, 2.0 * jnp.sum(jnp.log(jnp.diag(factor)))


def _q_matrix(row, column, left, right):
    """``Q_ij = exp(row_i + column_j + left_i . right_j)`` (m x m)."""
    return jnp.exp(row[:, None] + column[None, :] + left @ right.T)


def _q_sum_forward(row, column, left, right, row_weights, column_weights):
    """``u^T Q v`` and every product its gradient needs, from one Q (no m x m residuals).

    The gradients of ``sum_ij u_i v_j Q_ij`` with respect to the row (column) terms, the factors
    and the weights are ``u * (Q v)``, ``u * (Q (v * right))``, ``Q v`` (and their transposes),
    and none depends on the cotangent: two products of Q with m x (D+1) matrices give them all,
    so the backward pass only scales them and never rebuilds Q.
    """
    q_matrix = _q_matrix(row, column, left, right)
    by_rows = q_matrix @ jnp.concatenate(
        [column_weights[:, None] * right, column_weights[:, None]], 1
    )
    by_columns = q_matrix.T @ jnp.concatenate(
        [row_weights[:, None] * left, row_weights[:, None]], 1
    )
    by_rows, by_columns = checkpoint_name((by_rows, by_columns), PAIR_PRODUCTS)
    value = jnp.dot(row_weights, by_rows[:, -1])
    return value, (row_weights, column_weights, by_rows, by_columns)


def _q_sum_backward(residuals, cotangent):
    row_weights, column_weights, by_rows, by_columns = residuals
    q_v, q_t_u = cotangent * by_rows[:, -1], cotangent * by_columns[:, -1]
    return (
        row_weights * q_v,
        column_weights * q_t_u,
        (cotangent * row_weights)[:, None] * by_rows[:, :-1],
        (cotangent * column_weights)[:, None] * by_columns[:, :-1],
        q_v,
        q_t_u,
    )


@jax.custom_vjp
def _weighted_q_sum(row, column, left, right, row_weights, column_weights):
    """``sum_ij u_i v_j Q_ij`` with ``Q_ij = exp(row_i + column_j + left_i . right_j)``."""
    return row_weights @ _q_matrix(row, column, left, right) @ column_weights


def _q_sum_minus_forward(row, column, left, right, row_weights, column_weights, subtracted):
    """``sum_ij W_ij Q_ij`` with ``W = u v^T - subtracted`` and the products of its gradient.

    Only for a diagonal target pair (a = a), where Q is symmetric (``left_i . right_j`` is, and
    ``row - column`` is a constant), u = v, and ``subtracted`` (the inverse Gram matrix) is
    symmetric: then ``W * Q`` is symmetric, and one product with ``[right, left, 1]`` gives the
    row and column sums of the gradient at once. The gradient with respect to ``subtracted`` is
    ``-Q``: the backward pass rebuilds Q only if it is used.
    """
    q_matrix = _q_matrix(row, column, left, right)
    weighted = (row_weights[:, None] * column_weights[None, :] - subtracted) * q_matrix
    ones = jnp.ones((left.shape[0], 1), dtype=left.dtype)
    products = weighted @ jnp.concatenate([right, left, ones], axis=1)
    products, q_v = checkpoint_name((products, q_matrix @ column_weights), PAIR_PRODUCTS)
    return jnp.sum(products[:, -1]), (row, column, left, right, products, q_v)


def _q_sum_minus_backward(residuals, cotangent):
    row, column, left, right, products, q_v = residuals
    dim = left.shape[1]
    sums = cotangent * products[:, -1]
    return (
        sums,
        sums,
        cotangent * products[:, :dim],
        cotangent * products[:, dim : 2 * dim],
        cotangent * q_v,
        cotangent * q_v,
        -cotangent * _q_matrix(row, column, left, right),
    )


@jax.custom_vjp
def _weighted_q_sum_minus(row, column, left, right, row_weights, column_weights, subtracted):
    """``sum_ij (u_i v_j - subtracted_ij) Q_ij``, Q as for :func:`_weighted_q_sum`, for a
    diagonal target pair (see :func:`_q_sum_minus_forward`)."""
    weights = row_weights[:, None] * column_weights[None, :] - subtracted
    return jnp.sum(weights * _q_matrix(row, column, left, right))


_weighted_q_sum.defvjp(_q_sum_forward, _q_sum_backward)
_weighted_q_sum_minus.defvjp(_q_sum_minus_forward, _q_sum_minus_backward)


def _pair_log_factors(
    offsets: jnp.ndarray,
    sigma: jnp.ndarray,
    inv_lambda_a: jnp.ndarray,
    inv_lambda_b: jnp.ndarray,
    log_signal_a: jnp.ndarray,
    log_signal_b: jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Terms of ``log Q_ij = row_i + column_j + left_i . right_j`` of eq. (2.25).

    ``Q_ij = E_x[k_a(x_i, x) k_b(x_j, x)]`` for x ~ N(mu, Sigma); ``offsets`` are ``x_i - mu``
    (m, D), ``inv_lambda_*`` the diagonals of Lambda^{-1} (D,). With
    ``P = diag(Lambda_a^{-1} + Lambda_b^{-1})^{1/2}`` the matrix ``R = Sigma P^2 + I`` is similar
    to the symmetric ``R~ = P Sigma P + I`` (eigenvalues >= 1) and
    ``R^{-1} Sigma = P^{-1} (I - R~^{-1}) P^{-1}``, so no inverse of Sigma is needed. Returns
    row (m,), column (m,), left and right (m, D): the rank-D factors of the cross term.
    """
    root = jnp.sqrt(inv_lambda_a + inv_lambda_b)
    dim = sigma.shape[0]
    r_tilde = root[:, None] * sigma * root[None, :] + jnp.eye(dim, dtype=sigma.dtype)
    r_tilde_inv, log_det_r = _spd_inverse_and_logdet(r_tilde)
    middle = jnp.eye(dim, dtype=sigma.dtype) - r_tilde_inv
    scaled_a = offsets * (inv_lambda_a / root)  # rows: P^{-1} Lambda_a^{-1} (x_i - mu)
    scaled_b = offsets * (inv_lambda_b / root)
    scaled_a_middle = scaled_a @ middle
    row = (
        2.0 * log_signal_a
        - 0.5 * log_det_r
        + 0.5 * jnp.sum(scaled_a_middle * scaled_a - offsets * offsets * inv_lambda_a, axis=-1)
    )
    column = 2.0 * log_signal_b + 0.5 * jnp.sum(
        (scaled_b @ middle) * scaled_b - offsets * offsets * inv_lambda_b, axis=-1
    )
    return row, column, scaled_a_middle, scaled_b


def moment_match_core(
    pred: PredictiveGP, mu: jnp.ndarray, sigma: jnp.ndarray, *, model_variance: bool = True
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Exact mean, covariance and input-output covariance of h(x) for x ~ N(mu, Sigma).

    Returns ``M`` (E,): eqs. (2.16)-(2.17), (2.20); ``S`` (E, E): eqs. (2.21)-(2.26), latent (no
    observation noise), exactly symmetric; ``C`` (D, E): ``cov[x, h(x)]`` itself (section 2.3.3,
    eq. 2.28ff), not ``Sigma^{-1} cov``. With ``model_variance=False`` the diagonal term
    ``alpha_a^2 - tr((K + sn^2 I)^{-1} Q)`` of eq. (2.26) is omitted: the "deterministic GP" of
    the RBF policy, eqs. (3.11)-(3.12), for which ``inv_gram`` is not used (it may be None).
    ``inv_gram`` must be exactly symmetric (as :func:`~pilco_cli.gp.model.padded_predictive`
    makes it): the reverse rule of the diagonal pairs relies on it.
    """
    num_targets, dim = pred.log_lengthscales.shape
    offsets = pred.inputs - mu  # (m, D)
    inv_lengthscales = jnp.exp(-pred.log_lengthscales)  # (E, D)
    identity = jnp.eye(dim, dtype=sigma.dtype)

    # Mean and input-output covariance: q_ai of eq. (2.17) through the symmetric
    # B_a = Lambda_a^{-1/2} Sigma Lambda_a^{-1/2} + I, whose determinant is |Sigma Lambda_a^-1 + I|.
    b_matrices = inv_lengthscales[:, :, None] * sigma[None] * inv_lengthscales[:, None, :]
    b_inverses, log_det_b = jax.vmap(_spd_inverse_and_logdet)(b_matrices + identity)
    scaled_offsets = offsets[None] * inv_lengthscales[:, None, :]  # (E, m, D)
    solved = jnp.matmul(scaled_offsets, b_inverses)  # rows: B^{-1} Lambda^{-1/2} (x_i - mu)
    q = jnp.exp(
        2.0 * pred.log_signal_std[:, None]
        - 0.5 * log_det_b[:, None]
        - 0.5 * jnp.sum(scaled_offsets * solved, axis=-1)
    )  # (E, m)
    weighted = pred.beta * q
    mean = jnp.sum(weighted, axis=-1)
    # cov[x, h_a] = Sigma (Sigma + Lambda_a)^{-1} sum_i beta_ai q_ai (x_i - mu)
    pulled = inv_lengthscales * jnp.einsum("em,emd->ed", weighted, solved)
    input_output = sigma @ pulled.T

    # Covariance over the E (E+1) / 2 target pairs a <= b, eq. (2.26), as weighted sums
    # <W, Q> with W = beta_a beta_b^T, minus inv_gram_a on the diagonal when the model variance
    # is included: <beta_a beta_a^T - inv_gram_a, Q> = beta_a^T Q beta_a - tr(inv_gram_a Q).
    inv_lambda = inv_lengthscales**2
    log_signal = pred.log_signal_std
    pair_factors = jax.vmap(_pair_log_factors, in_axes=(None, None, 0, 0, 0, 0))

    def weighted_sums(first, second, subtract_inverse):
        factors = pair_factors(
            offsets, sigma, inv_lambda[first], inv_lambda[second], log_signal[first],
            log_signal[second],
        )  # fmt: skip
        arguments = (*factors, pred.beta[first], pred.beta[second])
        if subtract_inverse:
            sums = jax.vmap(_weighted_q_sum_minus)(*arguments, pred.inv_gram)
        else:
            sums = jax.vmap(_weighted_q_sum)(*arguments)
        return sums - mean[first] * mean[second]

    targets = np.arange(num_targets)
    diagonal = weighted_sums(targets, targets, model_variance)
    if model_variance:
        diagonal = diagonal + jnp.exp(2.0 * log_signal)
    covariance = jnp.diag(diagonal)
    if num_targets > 1:
        first, second = np.triu_indices(num_targets, 1)
        off_diagonal = weighted_sums(first, second, False)
        covariance = covariance.at[first, second].set(off_diagonal)
        covariance = covariance.at[second, first].set(off_diagonal)
    return mean, covariance, input_output


_moment_match_jit = jax.jit(moment_match_core, static_argnames="model_variance")


def moment_match(
    model: DynamicsModel,
    mu: np.ndarray,
    sigma: np.ndarray,
    *,
    model_variance: bool = True,
    pad_to: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """NumPy front end of :func:`moment_match_core` for a dynamics model, full or sparse.

    ``mu`` (D,), ``sigma`` (D, D) -> ``M`` (E,), ``S`` (E, E), ``C = cov[x, h(x)]`` (D, E);
    eqs. (2.16)-(2.28), latent variances (at ``sigma = 0``, ``M`` and ``diag(S)`` equal
    ``model.predict`` at ``mu``). The model is padded to its size bucket (``pad_to``, see
    :meth:`~pilco_cli.gp.dynamics.DynamicsModel.predictive`), so models of similar size share
    one compilation.
    """
    mean, covariance, input_output = _moment_match_jit(
        model.predictive(pad_to=pad_to),
        jnp.asarray(mu, dtype=jnp.float64),
        jnp.asarray(sigma, dtype=jnp.float64),
        model_variance=model_variance,
    )
    return np.asarray(mean), np.asarray(covariance), np.asarray(input_output)
