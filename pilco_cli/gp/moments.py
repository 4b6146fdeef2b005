"""Exact moment matching of E SE-ARD GPs at a Gaussian input x ~ N(mu, Sigma) (section 2.3.2-3).

:func:`moment_match_core` is pure JAX on a :class:`PredictiveGP`, differentiable with respect to
``mu``, ``Sigma`` and every field of the representation; the lead's objective jits it together
with the rest of a propagation step. Only small D x D matrices are inverted (no batched solve
with n right-hand sides, which is pathologically slow on XLA CPU), the E (E+1) / 2 target pairs
of the symmetric covariance are computed once each, and padded rows (zero weights) are exact
no-ops. The variances are *latent* (no observation noise).

The weighted sums over the m x m matrices Q of eq. (2.25) have a custom reverse-mode rule: it
obtains the gradients of the row and column terms and of the bilinear factors from one matrix
product per side, which makes value-and-gradient about a third faster on XLA CPU than plain
autodiff. Differentiate with reverse mode (``jax.grad``, ``jax.vjp``); forward mode
(``jax.jvp``, ``jax.jacfwd``) is not available through a custom VJP.
"""

from __future__ import annotations

import functools

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.dynamics import DynamicsModel
from pilco_cli.gp.model import PredictiveGP


def _spd_inverse_and_logdet(matrix: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Inverse and log-determinant of a small symmetric positive definite matrix."""
    factor = jnp.linalg.cholesky(matrix)
    identity = jnp.eye(matrix.shape[-1], dtype=matrix.dtype)
    inverse_factor = jax.scipy.linalg.solve_triangular(factor, identity, lower=True)
    inverse = inverse_factor.T @ inverse_factor
    return inverse, 2.0 * jnp.sum(jnp.log(jnp.diag(factor)))


def _weighted_q_forward(row, column, left, right, row_weights, column_weights, *subtracted):
    """The weighted sum and the residuals of its reverse rule (one m x m matrix, W * Q)."""
    q_matrix = jnp.exp(row[:, None] + column[None, :] + left @ right.T)
    weights = row_weights[:, None] * column_weights[None, :]
    if subtracted:
        weights = weights - subtracted[0]
    weighted = weights * q_matrix
    return jnp.sum(weighted), (row, column, left, right, row_weights, column_weights, weighted)


def _weighted_q_backward(subtracted: bool, residuals, cotangent):
    """Reverse rule of the weighted sums; XLA drops the gradients nobody uses (and Q with them)."""
    row, column, left, right, row_weights, column_weights, weighted = residuals
    ones = jnp.ones((left.shape[0], 1), dtype=left.dtype)
    # One product per side gives the gradients of the row (column) terms and of the factors.
    by_rows = cotangent * (weighted @ jnp.concatenate([right, ones], axis=1))
    by_columns = cotangent * (weighted.T @ jnp.concatenate([left, ones], axis=1))
    q_matrix = jnp.exp(row[:, None] + column[None, :] + left @ right.T)
    grads = (
        by_rows[:, -1],
        by_columns[:, -1],
        by_rows[:, :-1],
        by_columns[:, :-1],
        cotangent * (q_matrix @ column_weights),
        cotangent * (q_matrix.T @ row_weights),
    )
    return (*grads, -cotangent * q_matrix) if subtracted else grads


@jax.custom_vjp
def _weighted_q_sum(row, column, left, right, row_weights, column_weights):
    """``sum_ij u_i v_j Q_ij`` with ``Q_ij = exp(row_i + column_j + left_i . right_j)``."""
    return _weighted_q_forward(row, column, left, right, row_weights, column_weights)[0]


@jax.custom_vjp
def _weighted_q_sum_minus(row, column, left, right, row_weights, column_weights, subtracted):
    """``sum_ij (u_i v_j - subtracted_ij) Q_ij``, Q as for :func:`_weighted_q_sum`."""
    return _weighted_q_forward(row, column, left, right, row_weights, column_weights, subtracted)[0]


_weighted_q_sum.defvjp(_weighted_q_forward, functools.partial(_weighted_q_backward, False))
_weighted_q_sum_minus.defvjp(_weighted_q_forward, functools.partial(_weighted_q_backward, True))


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
