"""FITC sparse GP with inducing inputs shared by E targets (report section 2.4, eqs. 2.29-2.31).

Each target keeps the hyperparameters of the full GP (section 3.8.1); M inducing inputs X_bar,
shared by all targets, replace the n training inputs. With ``K_MM = k(X_bar, X_bar)``,
``Q_nn = K_nM K_MM^{-1} K_Mn`` and ``Gamma = diag(K_nn - Q_nn) + sigma_eps^2 I`` (FITC) the
marginal likelihood is ``N(y | 0, Q_nn + Gamma)``. Only M x M matrices are factorized: with
``L L^T = K_MM``, ``V = L^{-1} K_Mn`` and ``A = I + V Gamma^{-1} V^T`` (eigenvalues >= 1),
``log|Q_nn + Gamma| = log|Gamma| + log|A|`` and ``(Q_nn + Gamma)^{-1} = Gamma^{-1} -
Gamma^{-1} V^T A^{-1} V Gamma^{-1}`` (the matrix inversion lemma of section 2.4), at cost
O(n M^2) per target. ``B = K_MM + K_Mn Gamma^{-1} K_nM = L A L^T``.

``K_MM`` carries a diagonal jitter of ``jitter_floor`` (relative, default 1e-8) times alpha^2,
raised along the full GP's jitter ladder when a factorization fails; it is part of the model
(the inducing values are observed with that tiny noise), so the likelihood, the predictions and
the moments all use the same ``K_MM + jitter I``. Inducing inputs may carry a 0/1 ``mask``: a
masked inducing input is removed exactly (its row of V is zero, its row of A is the identity's),
which lets every candidate set of the swap heuristic share one compiled function.

The predictive representation is the full GP's :class:`PredictiveGP` with ``inputs = X_bar``,
``beta = B^{-1} K_Mn Gamma^{-1} y`` (eq. 2.30) and ``inv_gram = K_MM^{-1} - B^{-1}`` (eq. 2.31),
so :func:`moment_match_core` gives the sparse model's exact moments; variances are latent.
LAPACK calls are unrolled over targets, never batched with ``vmap``: batched triangular solves
running concurrently deadlocked jaxlib 0.10's two-thread CPU pool.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.jitter import with_stable_jitter
from pilco_cli.gp.kernel import se_ard_gram
from pilco_cli.gp.model import (
    ConditionedGP,
    GPHyperparameters,
    PredictiveGP,
    as_hyperparameters,
    check_data,
    frozen,
    padded_predictive,
)

JITTER_FLOOR = 1e-8
FITC_FAILURE = "FITC matrices do not factorize even with large jitter"


class FitcFactors(NamedTuple):
    """Factors of one target's FITC model (eq. 2.29): everything else is computed from them.

    ``chol_mm`` (M, M): ``L``, Cholesky factor of ``K_MM + jitter I`` (masked rows decoupled).
    ``whitened`` (M, n): ``V = L^{-1} K_Mn`` (zero on masked rows), so ``Q_nn = V^T V``.
    ``gamma`` (n,): FITC diagonal ``alpha^2 - diag(Q_nn) + sigma_eps^2``.
    ``chol_a`` (M, M): Cholesky factor of ``A = I + V Gamma^{-1} V^T``.
    ``projected`` (M,): ``c = chol_a^{-1} V Gamma^{-1} y``.
    """

    chol_mm: jnp.ndarray
    whitened: jnp.ndarray
    gamma: jnp.ndarray
    chol_a: jnp.ndarray
    projected: jnp.ndarray


def target_hyperparameters(hyper: GPHyperparameters, target: int) -> tuple[jnp.ndarray, ...]:
    """``(log_lengthscales (D,), log_signal_std, log_noise_std)`` of one target."""
    return hyper.log_lengthscales[target], hyper.log_signal_std[target], hyper.log_noise_std[target]


def fitc_factors(
    inducing: jnp.ndarray,
    mask: jnp.ndarray,
    inputs: jnp.ndarray,
    targets: jnp.ndarray,
    log_lengthscales: jnp.ndarray,
    log_signal_std: jnp.ndarray,
    log_noise_std: jnp.ndarray,
    jitter: jnp.ndarray,
) -> FitcFactors:
    """The factors of one target's FITC marginal likelihood, eq. (2.29), in O(n M^2).

    ``inducing`` (M, D), ``mask`` (M,) of 0/1 (0 removes an inducing input exactly), ``inputs``
    (n, D), ``targets`` (n,), the target's log-hyperparameters, and ``jitter``: absolute jitter
    on the diagonal of K_MM. NaN entries mean a factorization failed (more jitter is needed).
    """
    signal = jnp.exp(2.0 * log_signal_std)
    keep = mask[:, None] * mask[None, :]
    gram = se_ard_gram(inducing, inducing, log_lengthscales, log_signal_std) * keep
    gram = gram + jnp.diag((1.0 - mask) * signal + jitter)
    cross = se_ard_gram(inducing, inputs, log_lengthscales, log_signal_std) * mask[:, None]
    chol_mm = jnp.linalg.cholesky(gram)
    whitened = jax.scipy.linalg.solve_triangular(chol_mm, cross, lower=True)
    # diag(K_nn - Q_nn) >= 0 exactly; the clip removes rounding below zero.
    gamma = jnp.maximum(signal - jnp.sum(whitened**2, axis=0), 0.0) + jnp.exp(2.0 * log_noise_std)
    scaled = whitened / gamma
    chol_a = jnp.linalg.cholesky(jnp.eye(inducing.shape[0]) + scaled @ whitened.T)
    projected = jax.scipy.linalg.solve_triangular(chol_a, scaled @ targets, lower=True)
    return FitcFactors(chol_mm, whitened, gamma, chol_a, projected)


def fitc_nlml(factors: FitcFactors, targets: jnp.ndarray) -> jnp.ndarray:
    """Negative of the FITC log marginal likelihood of eq. (2.29) (no VB term) of one target.

    ``-log q(y | X_bar) = 1/2 log|Gamma| + 1/2 log|A| + 1/2 y^T Gamma^{-1} y - 1/2 c^T c +
    n/2 log(2 pi)``, with the factors of :func:`fitc_factors`.
    """
    return (
        0.5 * jnp.sum(jnp.log(factors.gamma))
        + jnp.sum(jnp.log(jnp.diag(factors.chol_a)))
        + 0.5 * jnp.sum(targets**2 / factors.gamma)
        - 0.5 * jnp.sum(factors.projected**2)
        + 0.5 * targets.shape[0] * jnp.log(2.0 * jnp.pi)
    )


def nlml_per_target(
    inducing: jnp.ndarray,
    mask: jnp.ndarray,
    inputs: jnp.ndarray,
    targets: jnp.ndarray,
    hyper: GPHyperparameters,
    jitters: jnp.ndarray,
) -> jnp.ndarray:
    """FITC negative log marginal likelihoods (E,) of the E targets, eq. (2.29), shared X_bar."""
    values = []
    for target in range(targets.shape[1]):
        factors = fitc_factors(
            inducing,
            mask,
            inputs,
            targets[:, target],
            *target_hyperparameters(hyper, target),
            jitters[target],
        )
        values.append(fitc_nlml(factors, targets[:, target]))
    return jnp.stack(values)


nlml_per_target_jit = jax.jit(nlml_per_target)


def _conditioned(inducing, inputs, targets, hyper, jitters):
    """nlml (E,), beta (E, M) of eq. (2.30) and K_MM^{-1} - B^{-1} (E, M, M) of eq. (2.31)."""
    size = inducing.shape[0]
    identity = jnp.eye(size)
    mask = jnp.ones(size)
    nlmls, betas, inverses = [], [], []
    for target in range(targets.shape[1]):
        y = targets[:, target]
        factors = fitc_factors(
            inducing, mask, inputs, y, *target_hyperparameters(hyper, target), jitters[target]
        )
        nlmls.append(fitc_nlml(factors, y))
        # B^{-1} = L^{-T} A^{-1} L^{-1}, so beta = L^{-T} chol_a^{-T} c and
        # K_MM^{-1} - B^{-1} = L^{-T} (I - A^{-1}) L^{-1}.
        solve = jax.scipy.linalg.solve_triangular
        inner = solve(factors.chol_a, factors.projected, lower=True, trans="T")
        betas.append(solve(factors.chol_mm, inner, lower=True, trans="T"))
        chol_mm_inv = solve(factors.chol_mm, identity, lower=True)
        chol_a_inv = solve(factors.chol_a, identity, lower=True)
        middle = identity - chol_a_inv.T @ chol_a_inv
        inverse = chol_mm_inv.T @ middle @ chol_mm_inv
        inverses.append(0.5 * (inverse + inverse.T))
    return jnp.stack(nlmls), jnp.stack(betas), jnp.stack(inverses)


_conditioned_jit = jax.jit(_conditioned)


def _jax_hyper(hyper: GPHyperparameters) -> GPHyperparameters:
    return GPHyperparameters(*(jnp.asarray(value) for value in hyper))


def check_inducing(inducing_inputs: np.ndarray, input_dim: int) -> np.ndarray:
    """Validated float64 copy of inducing inputs (M, D) with M >= 1."""
    inducing = np.asarray(inducing_inputs, dtype=np.float64)
    if inducing.ndim != 2 or inducing.shape[0] < 1 or inducing.shape[1] != input_dim:
        raise ValueError(
            f"inducing inputs must have shape (M >= 1, {input_dim}), got {inducing.shape}"
        )
    if not np.all(np.isfinite(inducing)):
        raise ValueError("inducing inputs contain NaN or infinite values")
    return inducing


class FitcProblem:
    """The data of one FITC fit with fixed hyperparameters (JAX arrays) and its exact NLML.

    ``signal``: alpha^2 per target, the scale of the jitter ladder on K_MM; ``evaluations``
    counts the calls of :meth:`nlml`.
    """

    def __init__(self, hyper, inputs, targets, jitter_floor: float) -> None:
        self.hyper = _jax_hyper(hyper)
        self.inputs = jnp.asarray(inputs)
        self.targets = jnp.asarray(targets)
        self.signal = np.exp(2.0 * np.asarray(hyper.log_signal_std))
        self.jitter_floor = jitter_floor
        self.evaluations = 0

    def arguments(self, inducing, mask) -> tuple:
        """``(inducing, mask, inputs, targets, hyper)`` as JAX arrays: the leading arguments of
        the jitted FITC functions (their last one is the jitters)."""
        return (jnp.asarray(inducing), jnp.asarray(mask), self.inputs, self.targets, self.hyper)

    def stable(self, evaluate):
        """:func:`~pilco_cli.gp.jitter.with_stable_jitter` on this problem's K_MM ladder."""
        return with_stable_jitter(evaluate, self.signal, self.jitter_floor, failure=FITC_FAILURE)

    def nlml(self, inducing: np.ndarray, mask: np.ndarray) -> float:
        """FITC NLML (2.29) summed over targets for inducing inputs (M, D) with a 0/1 mask (M,)."""
        self.evaluations += 1
        arguments = self.arguments(inducing, mask)

        def evaluate(jitters):
            values = nlml_per_target_jit(*arguments, jitters)
            return np.isfinite(np.asarray(values)), values

        _, values = self.stable(evaluate)
        return float(np.sum(values))  # values is a JAX array: np.sum calls its own sum


@dataclass(frozen=True, eq=False)
class SparseGPModel(ConditionedGP):
    """E FITC sparse GPs with shared inducing inputs, conditioned on data (eqs. 2.29-2.31).

    Read-only NumPy arrays: ``inducing_inputs`` (M, D), ``inputs`` (n, D), ``targets`` (n, E),
    ``hyperparameters`` (the full GP's), ``beta`` (E, M) of eq. (2.30), ``inv_gram`` (E, M, M)
    ``= K_MM^{-1} - B^{-1}`` of eq. (2.31), ``jitter`` (E,): absolute jitter on K_MM's diagonal,
    ``nlml``: negative log marginal likelihood (2.29) summed over targets, ``fit_info``: how
    :func:`fit_sparse` went (empty when built from given inducing inputs). A
    :class:`~pilco_cli.gp.dynamics.DynamicsModel`; its :meth:`predict` gives the latent mean
    (eq. 2.30) and variance (eq. 2.31).
    """

    inducing_inputs: np.ndarray
    inputs: np.ndarray
    targets: np.ndarray
    hyperparameters: GPHyperparameters
    beta: np.ndarray
    inv_gram: np.ndarray
    jitter: np.ndarray
    nlml: float
    fit_info: dict[str, Any] = field(default_factory=dict)

    @property
    def num_points(self) -> int:
        """M, the number of inducing inputs: the size of the predictive representation."""
        return self.inducing_inputs.shape[0]

    @property
    def is_sparse(self) -> bool:
        return True

    def predictive(self, pad_to: int | None = None) -> PredictiveGP:
        """The :class:`PredictiveGP` of the sparse model: inducing inputs, eq. (2.30) weights and
        ``K_MM^{-1} - B^{-1}`` of eq. (2.31), padded with zero-weight rows as the full GP's.

        ``pad_to=None`` pads to :func:`bucket_size` of M; pass ``pad_to=model.num_points`` for no
        padding. Padded inputs are zeros with ``beta`` and ``inv_gram`` entries exactly 0.
        """
        return padded_predictive(
            self.inducing_inputs, self.beta, self.inv_gram, self.hyperparameters, pad_to
        )

    def to_group(self) -> dict[str, Any]:
        """The stored form (:mod:`pilco_cli.gp.dynamics`): data, hyperparameters, jitter, the
        ``inducing_inputs`` and the ``sparse_nlml``."""
        group = self._stored_conditioning()
        group["inducing_inputs"] = np.asarray(self.inducing_inputs)
        group["sparse_nlml"] = float(self.nlml)
        return group


def build_sparse_model(
    inputs: np.ndarray,
    targets: np.ndarray,
    hyperparameters: GPHyperparameters,
    inducing_inputs: np.ndarray,
    *,
    fit_info: dict[str, Any] | None = None,
    jitter_floor: float = JITTER_FLOOR,
) -> SparseGPModel:
    """Condition E FITC GPs on data for given inducing inputs: beta (2.30), K_MM^-1 - B^-1 (2.31).

    Deterministic: the same arguments rebuild the same model (used to restore a stored one).
    The jitter on K_MM is ``jitter_floor * alpha^2``, raised along the jitter ladder for a target
    whose matrices do not factorize; it is recorded in ``jitter``.
    """
    inputs, targets = check_data(inputs, targets)
    inducing = check_inducing(inducing_inputs, inputs.shape[1])
    hyper = as_hyperparameters(hyperparameters, (targets.shape[1], inputs.shape[1]))
    arguments = (
        jnp.asarray(inducing),
        jnp.asarray(inputs),
        jnp.asarray(targets),
        _jax_hyper(hyper),
    )

    def evaluate(jitters):
        nlmls, betas, inverses = (
            np.asarray(value) for value in _conditioned_jit(*arguments, jitters)
        )
        finite = np.isfinite(betas).all(axis=1) & np.isfinite(inverses).all(axis=(1, 2))
        return finite & np.isfinite(nlmls), (nlmls, betas, inverses)

    jitters, (nlmls, betas, inverses) = with_stable_jitter(
        evaluate, np.exp(2.0 * hyper.log_signal_std), jitter_floor, failure=FITC_FAILURE
    )
    return SparseGPModel(
        inducing_inputs=frozen(inducing),
        inputs=frozen(inputs),
        targets=frozen(targets),
        hyperparameters=GPHyperparameters(*(frozen(value) for value in hyper)),
        beta=frozen(betas),
        inv_gram=frozen(inverses),
        jitter=frozen(jitters),
        nlml=float(np.sum(nlmls)),
        fit_info=dict(fit_info or {}),
    )


def sparse_nlml(
    hyperparameters: GPHyperparameters,
    inducing_inputs: np.ndarray,
    inputs: np.ndarray,
    targets: np.ndarray,
    *,
    jitter_floor: float = JITTER_FLOOR,
) -> float:
    """Exact FITC negative log marginal likelihood, eq. (2.29) without the VB term, summed over
    the E targets for inducing inputs (M, D) shared by them; the same value as
    :attr:`SparseGPModel.nlml` of :func:`build_sparse_model` on the same arguments.
    """
    inputs, targets = check_data(inputs, targets)
    inducing = check_inducing(inducing_inputs, inputs.shape[1])
    hyper = as_hyperparameters(hyperparameters, (targets.shape[1], inputs.shape[1]))
    problem = FitcProblem(hyper, inputs, targets, jitter_floor)
    return problem.nlml(inducing, np.ones(inducing.shape[0]))
