"""Exact moment matching of E SE-ARD GPs at a Gaussian input x ~ N(mu, Sigma) (section 2.3.2-3).

:func:`moment_match_core` is pure JAX on a :class:`PredictiveGP`, differentiable with respect to
``mu``, ``Sigma`` and every field of the representation; the lead's objective jits it together
with the rest of a propagation step. Only small D x D matrices are inverted (no batched solve
with n right-hand sides, which is pathologically slow on XLA CPU), the E (E+1) / 2 target pairs
of the symmetric covariance are computed once each, and padded rows (zero weights) are exact
no-ops. The variances are *latent* (no observation noise).
"""

from __future__ import annotations

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.model import GPModel, PredictiveGP, predictive


def _spd_inverse_and_logdet(matrix: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Inverse and log-determinant of a small symmetric positive definite matrix."""
    factor = jnp.linalg.cholesky(matrix)
    identity = jnp.eye(matrix.shape[-1], dtype=matrix.dtype)
    inverse_factor = jax.scipy.linalg.solve_triangular(factor, identity, lower=True)
    inverse = inverse_factor.T @ inverse_factor
    return inverse, 2.0 * jnp.sum(jnp.log(jnp.diag(factor)))


def _pair_expected_kernel_product(
    offsets: jnp.ndarray,
    sigma: jnp.ndarray,
    inv_lambda_a: jnp.ndarray,
    inv_lambda_b: jnp.ndarray,
    log_signal_a: jnp.ndarray,
    log_signal_b: jnp.ndarray,
) -> jnp.ndarray:
    """Q_ij = E_x[k_a(x_i, x) k_b(x_j, x)] for x ~ N(mu, Sigma), eq. (2.25); shape (m, m).

    ``offsets`` are ``x_i - mu`` (m, D), ``inv_lambda_*`` the diagonals of Lambda^{-1} (D,).
    With ``P = diag(Lambda_a^{-1} + Lambda_b^{-1})^{1/2}`` the matrix ``R = Sigma P^2 + I`` is
    similar to the symmetric ``R~ = P Sigma P + I`` (eigenvalues >= 1) and
    ``R^{-1} Sigma = P^{-1} (I - R~^{-1}) P^{-1}``, so no inverse of Sigma is needed.
    """
    root = jnp.sqrt(inv_lambda_a + inv_lambda_b)
    dim = sigma.shape[0]
    r_tilde = root[:, None] * sigma * root[None, :] + jnp.eye(dim, dtype=sigma.dtype)
    r_tilde_inv, log_det_r = _spd_inverse_and_logdet(r_tilde)
    middle = jnp.eye(dim, dtype=sigma.dtype) - r_tilde_inv
    scaled_a = offsets * (inv_lambda_a / root)  # rows: P^{-1} Lambda_a^{-1} (x_i - mu)
    scaled_b = offsets * (inv_lambda_b / root)
    scaled_a_middle = scaled_a @ middle
    scaled_b_middle = scaled_b @ middle
    row_terms = 2.0 * log_signal_a + 0.5 * jnp.sum(
        scaled_a_middle * scaled_a - offsets * offsets * inv_lambda_a, axis=-1
    )
    column_terms = 2.0 * log_signal_b + 0.5 * jnp.sum(
        scaled_b_middle * scaled_b - offsets * offsets * inv_lambda_b, axis=-1
    )
    exponent = row_terms[:, None] + column_terms[None, :] + scaled_a_middle @ scaled_b.T
    return jnp.exp(exponent - 0.5 * log_det_r)


def moment_match_core(
    pred: PredictiveGP, mu: jnp.ndarray, sigma: jnp.ndarray, *, model_variance: bool = True
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Exact mean, covariance and input-output covariance of h(x) for x ~ N(mu, Sigma).

    Returns ``M`` (E,): eqs. (2.16)-(2.17), (2.20); ``S`` (E, E): eqs. (2.21)-(2.26), latent (no
    observation noise), exactly symmetric; ``C`` (D, E): ``cov[x, h(x)]`` itself (section 2.3.3,
    eq. 2.28ff), not ``Sigma^{-1} cov``. With ``model_variance=False`` the diagonal term
    ``alpha_a^2 - tr((K + sn^2 I)^{-1} Q)`` of eq. (2.26) is omitted: the "deterministic GP" of
    the RBF policy, eqs. (3.11)-(3.12), for which ``inv_gram`` is not used.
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

    # Covariance over the E (E+1) / 2 target pairs a <= b, eq. (2.26): the E diagonal pairs and
    # the E (E-1) / 2 pairs a < b are mapped separately, so that the diagonal's extra term folds
    # into one weighted sum <beta_a beta_a^T - inv_gram_a, Q> = beta_a^T Q beta_a - tr(inv_gram_a Q)
    inv_lambda = inv_lengthscales**2
    pair_map = jax.vmap(_pair_expected_kernel_product, in_axes=(None, None, 0, 0, 0, 0))
    log_signal = pred.log_signal_std
    q_diagonal = pair_map(offsets, sigma, inv_lambda, inv_lambda, log_signal, log_signal)
    if model_variance:
        weights = pred.beta[:, :, None] * pred.beta[:, None, :] - pred.inv_gram
        diagonal = jnp.sum(weights * q_diagonal, axis=(-2, -1)) + jnp.exp(2.0 * log_signal)
    else:
        diagonal = jnp.einsum("ei,eij,ej->e", pred.beta, q_diagonal, pred.beta)
    diagonal = diagonal - mean**2
    covariance = jnp.diag(diagonal)
    if num_targets > 1:
        first, second = np.triu_indices(num_targets, 1)
        q_off = pair_map(
            offsets,
            sigma,
            inv_lambda[first],
            inv_lambda[second],
            log_signal[first],
            log_signal[second],
        )
        off = jnp.einsum("pi,pij,pj->p", pred.beta[first], q_off, pred.beta[second])
        off = off - mean[first] * mean[second]
        covariance = covariance.at[first, second].set(off).at[second, first].set(off)
    return mean, covariance, input_output


_moment_match_jit = jax.jit(moment_match_core, static_argnames="model_variance")


def moment_match(
    model: GPModel,
    mu: np.ndarray,
    sigma: np.ndarray,
    *,
    model_variance: bool = True,
    pad_to: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """NumPy front end of :func:`moment_match_core` for a fitted :class:`GPModel`.

    ``mu`` (D,), ``sigma`` (D, D) -> ``M`` (E,), ``S`` (E, E), ``C = cov[x, h(x)]`` (D, E);
    eqs. (2.16)-(2.28), latent variances (at ``sigma = 0``, ``M`` and ``diag(S)`` equal
    :meth:`GPModel.predict` at ``mu``). The model is padded to its size bucket (``pad_to``, see
    :func:`predictive`), so models of similar size share one compilation.
    """
    mean, covariance, input_output = _moment_match_jit(
        predictive(model, pad_to=pad_to),
        jnp.asarray(mu, dtype=jnp.float64),
        jnp.asarray(sigma, dtype=jnp.float64),
        model_variance=model_variance,
    )
    return np.asarray(mean), np.asarray(covariance), np.asarray(input_output)
