"""Exact moment matching of E SE-ARD GPs at a Gaussian input x ~ N(mu, Sigma) (section 2.3.2-3).

:func:`moment_match_core` is pure JAX on a :class:`PredictiveGP`, differentiable with respect to
``mu``, ``Sigma`` and every field of the representation; the lead's objective jits it together
with the rest of a propagation step. Only small D x D matrices are inverted (no batched solve
with n right-hand sides, which is pathologically slow on XLA CPU), the E (E+1) / 2 target pairs
of the symmetric covariance are computed once each, and padded rows (zero weights) are exact
no-ops. The variances are *latent* (no observation noise).

The weighted sums over the m x m matrices Q of eq. (2.25) have a custom reverse-mode rule.
``log Q_ij`` is a constant plus quadratic forms in the offsets ``x_i - mu`` (a row form, a column
form and a cross form, all D x D), and the products the gradient needs do not depend on the
cotangent, so the forward pass computes them from the one Q it builds and keeps only m x (D+1)
results: no m x m residual, and Q is never rebuilt. Where only mu and Sigma are differentiated
(the policy objective: the GP's points and weights are fixed), one product of Q with an
m x (D+1) matrix and one with a vector suffice, since mu shifts every offset alike; the second
m x (D+1) product is formed only where the points are differentiated (the RBF policy's centres:
``symbolic_zeros`` tells the rule which inputs are). The products are tagged
:data:`PAIR_PRODUCTS`, so a checkpointed caller (the propagation's scan) can save them and
recompute only the cheap rest of a step. Differentiate with reverse mode (``jax.grad``,
``jax.vjp``); forward mode (``jax.jvp``, ``jax.jacfwd``) is not available through a custom VJP.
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


def _q_matrix(offsets, const, row_form, column_form, cross_form):
    """``Q_ij = exp(const + o_i' A o_i + o_j' B o_j + o_i' C o_j)`` (m x m) for the offsets
    ``o_i = x_i - mu`` (m, D) and the D x D forms A (row), B (column), C (cross)."""
    row = jnp.sum((offsets @ row_form) * offsets, axis=-1)
    column = jnp.sum((offsets @ column_form) * offsets, axis=-1)
    return jnp.exp(const + row[:, None] + column[None, :] + (offsets @ cross_form) @ offsets.T)


def _form_cotangents(offsets, row_sums, column_sums, by_rows):
    """Cotangents of the constant, the three forms and mu from the row and column sums of
    ``W∘Q`` and ``(W∘Q) @ offsets`` (see :func:`_pair_sum_forward`), per unit output cotangent."""
    return (
        jnp.sum(row_sums),
        (offsets * row_sums[:, None]).T @ offsets,
        (offsets * column_sums[:, None]).T @ offsets,
        offsets.T @ by_rows,
    )


def _mu_cotangent(offsets, row_sums, column_sums, row_form, column_form, cross_form):
    """-sum_k dV/do_k: mu shifts every offset alike, so only the row and column sums enter."""
    row_moment, column_moment = offsets.T @ row_sums, offsets.T @ column_sums
    return -(
        (row_form + row_form.T) @ row_moment
        + (column_form + column_form.T) @ column_moment
        + cross_form @ column_moment
        + cross_form.T @ row_moment
    )


def _points_cotangent(offsets, row_sums, column_sums, by_rows, by_columns, forms):
    """dV/dx_k for the points themselves (their offsets' cotangents), from both products."""
    row_form, column_form, cross_form = forms
    return (
        row_sums[:, None] * (offsets @ (row_form + row_form.T))
        + column_sums[:, None] * (offsets @ (column_form + column_form.T))
        + by_rows @ cross_form.T
        + by_columns @ cross_form
    )


def _values(primals):
    return tuple(primal.value for primal in primals), tuple(p.perturbed for p in primals)


def _pair_sum_forward(points, mu, const, row_form, column_form, cross_form, u, v):
    """``u^T Q v`` and the products its gradient needs, from one Q (no m x m residuals).

    With ``W = u v^T`` the gradients with respect to the constant, the forms and mu need only the
    row sums ``r = u∘(Q v)``, the column sums ``c = v∘(Q^T u)`` and ``P = (W∘Q) @ offsets``: one
    product of Q with an m x (D+1) matrix and one with a vector. Only where the points themselves
    are differentiated (the RBF policy's centres) is the second product ``(W∘Q)^T @ offsets``
    formed; the weights' gradients are ``Q v`` and ``Q^T u``.
    """
    (points, mu, const, *forms, u, v), perturbed = _values(
        (points, mu, const, row_form, column_form, cross_form, u, v)
    )
    offsets = points - mu
    q_matrix = _q_matrix(offsets, const, *forms)
    q_v_products = q_matrix @ jnp.concatenate([v[:, None] * offsets, v[:, None]], 1)
    if perturbed[0]:
        q_t_u_products = q_matrix.T @ jnp.concatenate([u[:, None] * offsets, u[:, None]], 1)
    else:
        q_t_u_products = (u @ q_matrix)[:, None]
    q_v_products, q_t_u_products = checkpoint_name((q_v_products, q_t_u_products), PAIR_PRODUCTS)
    value = jnp.dot(u, q_v_products[:, -1])
    return value, (offsets, tuple(forms), u, v, q_v_products, q_t_u_products, perturbed[0])


def _pair_sum_backward(residuals, cotangent):
    offsets, forms, u, v, q_v_products, q_t_u_products, points_perturbed = residuals
    q_v, q_t_u = q_v_products[:, -1], q_t_u_products[:, -1]
    row_sums, column_sums = u * q_v, v * q_t_u
    by_rows = u[:, None] * q_v_products[:, :-1]
    const, row_form, column_form, cross_form = _form_cotangents(
        offsets, row_sums, column_sums, by_rows
    )
    points = None
    if points_perturbed:
        by_columns = v[:, None] * q_t_u_products[:, :-1]
        points = cotangent * _points_cotangent(
            offsets, row_sums, column_sums, by_rows, by_columns, forms
        )
    return (
        points,
        cotangent * _mu_cotangent(offsets, row_sums, column_sums, *forms),
        cotangent * const,
        cotangent * row_form,
        cotangent * column_form,
        cotangent * cross_form,
        cotangent * q_v,
        cotangent * q_t_u,
    )


@jax.custom_vjp
def _pair_sum(points, mu, const, row_form, column_form, cross_form, u, v):
    """``sum_ij u_i v_j Q_ij``, Q of :func:`_q_matrix` at the offsets ``points - mu``."""
    return u @ _q_matrix(points - mu, const, row_form, column_form, cross_form) @ v


def _pair_sum_minus_forward(points, mu, const, row_form, column_form, cross_form, u, v, inverse):
    """``sum_ij W_ij Q_ij`` with ``W = u v^T - inverse`` and the products of its gradient.

    Only for a diagonal target pair (a = a): Q is symmetric (the row and column forms are equal
    and the cross form is symmetric), u = v and ``inverse`` (the inverse Gram matrix) is
    symmetric, so ``W∘Q`` is symmetric and one product ``(W∘Q) @ [offsets, 1]`` gives both the
    row and the column sums. The weights' gradient needs ``Q v``, formed only where they are
    differentiated; the gradient with respect to ``inverse`` is ``-Q``, rebuilt in the backward
    pass only where it is used.
    """
    primals = (points, mu, const, row_form, column_form, cross_form, u, v, inverse)
    (points, mu, const, *forms, u, v, inverse), perturbed = _values(primals)
    offsets = points - mu
    q_matrix = _q_matrix(offsets, const, *forms)
    weighted = (u[:, None] * v[None, :] - inverse) * q_matrix
    ones = jnp.ones((offsets.shape[0], 1), dtype=offsets.dtype)
    products = weighted @ jnp.concatenate([offsets, ones], axis=1)
    q_v = q_matrix @ v if perturbed[6] or perturbed[7] else jnp.zeros_like(v)
    products, q_v = checkpoint_name((products, q_v), PAIR_PRODUCTS)
    residuals = (offsets, const, tuple(forms), products, q_v, perturbed[0], perturbed[8])
    return jnp.sum(products[:, -1]), residuals


def _pair_sum_minus_backward(residuals, cotangent):
    offsets, const, forms, products, q_v, points_perturbed, inverse_perturbed = residuals
    sums, by_rows = products[:, -1], products[:, :-1]
    d_const, row_form, column_form, cross_form = _form_cotangents(offsets, sums, sums, by_rows)
    points = None
    if points_perturbed:
        points = cotangent * _points_cotangent(offsets, sums, sums, by_rows, by_rows, forms)
    inverse = -cotangent * _q_matrix(offsets, const, *forms) if inverse_perturbed else None
    return (
        points,
        cotangent * _mu_cotangent(offsets, sums, sums, *forms),
        cotangent * d_const,
        cotangent * row_form,
        cotangent * column_form,
        cotangent * cross_form,
        cotangent * q_v,
        cotangent * q_v,
        inverse,
    )


@jax.custom_vjp
def _pair_sum_minus(points, mu, const, row_form, column_form, cross_form, u, v, inverse):
    """``sum_ij (u_i v_j - inverse_ij) Q_ij``, Q as for :func:`_pair_sum`, for a diagonal
    target pair (see :func:`_pair_sum_minus_forward`)."""
    weights = u[:, None] * v[None, :] - inverse
    return jnp.sum(weights * _q_matrix(points - mu, const, row_form, column_form, cross_form))


_pair_sum.defvjp(_pair_sum_forward, _pair_sum_backward, symbolic_zeros=True)
_pair_sum_minus.defvjp(_pair_sum_minus_forward, _pair_sum_minus_backward, symbolic_zeros=True)


def _pair_forms(
    sigma: jnp.ndarray,
    inv_lambda_a: jnp.ndarray,
    inv_lambda_b: jnp.ndarray,
    log_signal_a: jnp.ndarray,
    log_signal_b: jnp.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """``log Q_ij = const + o_i' A o_i + o_j' B o_j + o_i' C o_j`` of eq. (2.25), o = x - mu.

    ``Q_ij = E_x[k_a(x_i, x) k_b(x_j, x)]`` for x ~ N(mu, Sigma); ``inv_lambda_*`` are the
    diagonals of Lambda^{-1} (D,). With ``P = diag(Lambda_a^{-1} + Lambda_b^{-1})^{1/2}`` the
    matrix ``R = Sigma P^2 + I`` is similar to the symmetric ``R~ = P Sigma P + I`` (eigenvalues
    >= 1) and ``R^{-1} Sigma = P^{-1} (I - R~^{-1}) P^{-1}``, so no inverse of Sigma is needed.
    With ``s_* = Lambda_*^{-1} P^{-1}`` and ``N = I - R~^{-1}``: ``A = (s_a N s_a -
    Lambda_a^{-1}) / 2``, ``B`` likewise, ``C = s_a N s_b``. Returns const, A, B, C.
    """
    root = jnp.sqrt(inv_lambda_a + inv_lambda_b)
    dim = sigma.shape[0]
    r_tilde = root[:, None] * sigma * root[None, :] + jnp.eye(dim, dtype=sigma.dtype)
    r_tilde_inv, log_det_r = _spd_inverse_and_logdet(r_tilde)
    middle = jnp.eye(dim, dtype=sigma.dtype) - r_tilde_inv
    scale_a, scale_b = inv_lambda_a / root, inv_lambda_b / root
    const = 2.0 * log_signal_a + 2.0 * log_signal_b - 0.5 * log_det_r
    row_form = 0.5 * (scale_a[:, None] * middle * scale_a[None, :] - jnp.diag(inv_lambda_a))
    column_form = 0.5 * (scale_b[:, None] * middle * scale_b[None, :] - jnp.diag(inv_lambda_b))
    cross_form = scale_a[:, None] * middle * scale_b[None, :]
    return const, row_form, column_form, cross_form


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
    pair_forms = jax.vmap(_pair_forms, in_axes=(None, 0, 0, 0, 0))
    shared = (None, None, 0, 0, 0, 0, 0, 0)  # the points and mu; per pair the rest

    def weighted_sums(first, second, subtract_inverse):
        forms = pair_forms(
            sigma, inv_lambda[first], inv_lambda[second], log_signal[first], log_signal[second]
        )
        arguments = (pred.inputs, mu, *forms, pred.beta[first], pred.beta[second])
        if subtract_inverse:
            pair_sum = jax.vmap(_pair_sum_minus, in_axes=(*shared, 0))  # inv_gram_a per a
            sums = pair_sum(*arguments, pred.inv_gram)
        else:
            sums = jax.vmap(_pair_sum, in_axes=shared)(*arguments)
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
