"""A conditioned GP model, its fixed-shape predictive representation, and point prediction.

E independent GPs with SE-ARD kernels (report eq. 2.2) share n training inputs of dimension D and
have zero prior mean (section 2.2.1). A :class:`GPModel` holds NumPy arrays and is what callers
outside the differentiable core use; :class:`PredictiveGP` is the JAX pytree that the jitted
moment-matching core consumes, padded to a size bucket so that a growing data set does not
recompile the objective at every policy search.

Variance convention, used everywhere in this package: *latent* variance, the variance of the
function value h(x) without the observation noise sigma_eps^2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.jitter import with_stable_jitter
from pilco_cli.gp.kernel import se_ard_gram_per_target

BUCKET_STEP = 50


class GPHyperparameters(NamedTuple):
    """Log-hyperparameters of E independent SE-ARD GPs (eq. 2.2 plus noise).

    All entries are natural logarithms: ``log_lengthscales`` (E, D) of ell_i, ``log_signal_std``
    (E,) of alpha, ``log_noise_std`` (E,) of sigma_eps. Pass it as ``init=`` to :func:`gp.fit` to
    warm-start the next fit.
    """

    log_lengthscales: np.ndarray
    log_signal_std: np.ndarray
    log_noise_std: np.ndarray


@dataclass(frozen=True)
class FitInfo:
    """How the ML-II fit (eq. 2.9) of each output went; every array has one entry per output.

    ``nlml`` is the negative log marginal likelihood at the returned hyperparameters (without the
    barrier penalty, which is reported separately as ``penalty``). ``max_jitter`` is the largest
    diagonal jitter any likelihood evaluation needed and ``jitter_retries`` how many evaluations
    had to be retried with more jitter (0 when every Cholesky factorization succeeded at once).
    ``cold_refits``: the warm-started outputs whose all-noise fit was tried again from the
    data-driven start (:func:`pilco_cli.gp.fit`).
    """

    nlml: np.ndarray
    penalty: np.ndarray
    iterations: np.ndarray
    evaluations: np.ndarray
    converged: tuple[bool, ...]
    messages: tuple[str, ...]
    max_jitter: np.ndarray
    jitter_retries: np.ndarray
    warm_started: bool
    restarts: int
    cold_refits: tuple[int, ...] = ()  # warm-started outputs fitted again from the data


class PredictiveGP(NamedTuple):
    """Fixed-shape predictive representation of E GPs: a JAX pytree of float64 arrays.

    ``inputs`` (m, D): training (or inducing) inputs, padded rows arbitrary.
    ``beta`` (E, m): ``(K + sn^2 I)^{-1} y`` per target (eq. 2.11), 0 on padded rows.
    ``inv_gram`` (E, m, m): ``(K + sn^2 I)^{-1}``, 0 on padded rows and columns; a sparse GP puts
    ``K_MM^{-1} - B^{-1}`` here and its eq. (2.30) weights in ``beta``.
    ``log_lengthscales`` (E, D), ``log_signal_std`` (E,).
    """

    inputs: jnp.ndarray
    beta: jnp.ndarray
    inv_gram: jnp.ndarray
    log_lengthscales: jnp.ndarray
    log_signal_std: jnp.ndarray


def frozen(array: np.ndarray) -> np.ndarray:
    """A read-only float64 copy of ``array``: the models' arrays cannot be changed in place."""
    array = np.array(array, dtype=np.float64)
    array.flags.writeable = False
    return array


def as_hyperparameters(hyperparameters: GPHyperparameters, shape: tuple[int, int]):
    """float64 NumPy log-hyperparameters, checked against the (E, D) shape of the data."""
    hyper = GPHyperparameters(*(np.asarray(value, dtype=np.float64) for value in hyperparameters))
    if hyper.log_lengthscales.shape != shape or hyper.log_signal_std.shape != shape[:1]:
        raise ValueError(
            f"hyperparameters are for shape {hyper.log_lengthscales.shape}, data need {shape}"
        )
    return hyper


class ConditionedGP:
    """What the full and the sparse GP share (a mixin of :class:`GPModel` and
    :class:`~pilco_cli.gp.sparse.SparseGPModel`, which hold ``inputs``, ``targets``,
    ``hyperparameters`` and ``jitter`` and define ``predictive``): sizes, point prediction and
    the stored entries common to both."""

    @property
    def input_dim(self) -> int:
        return self.inputs.shape[1]

    @property
    def target_dim(self) -> int:
        return self.targets.shape[1]

    def predict(self, test_inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latent predictive mean and variance at deterministic inputs: eqs. (2.11)-(2.12) for the
        full GP, eqs. (2.30)-(2.31) for the sparse one.

        ``test_inputs`` (m, D) -> ``(mean (m, E), variance (m, E))``. The variance is that of
        h(x), without observation noise (add ``exp(2 log_noise_std)`` for a noisy observation).
        """
        points = np.atleast_2d(np.asarray(test_inputs, dtype=np.float64))
        count = points.shape[0]
        # Both sets are padded to size buckets, so that new sizes rarely recompile.
        padded = np.pad(points, ((0, bucket_size(max(count, 1)) - count), (0, 0)))
        mean, variance = _predict_jit(self.predictive(), jnp.asarray(padded))
        return np.asarray(mean)[:count], np.asarray(variance)[:count]

    def _stored_conditioning(self) -> dict[str, Any]:
        """The stored entries both GPs have (:mod:`pilco_cli.gp.dynamics`): training data,
        log-hyperparameters and jitter."""
        hyper = self.hyperparameters
        return {
            "inputs": np.asarray(self.inputs),
            "targets": np.asarray(self.targets),
            "log_lengthscales": np.asarray(hyper.log_lengthscales),
            "log_signal_std": np.asarray(hyper.log_signal_std),
            "log_noise_std": np.asarray(hyper.log_noise_std),
            "jitter": np.asarray(self.jitter),
        }


@dataclass(frozen=True, eq=False)
class GPModel(ConditionedGP):
    """E independent GPs conditioned on training data (eqs. 2.11-2.12); NumPy arrays, read-only.

    ``inputs`` (n, D), ``targets`` (n, E), ``hyperparameters`` (log-arrays), ``beta`` (E, n),
    ``inv_gram`` (E, n, n), ``jitter`` (E,): the jitter added to the diagonal of
    ``K + sn^2 I`` so that it factorized (0 almost always), ``fit_info``: None when the model was
    built from given hyperparameters rather than fitted. A
    :class:`~pilco_cli.gp.dynamics.DynamicsModel`.
    """

    inputs: np.ndarray
    targets: np.ndarray
    hyperparameters: GPHyperparameters
    beta: np.ndarray
    inv_gram: np.ndarray
    jitter: np.ndarray
    fit_info: FitInfo | None = None

    @property
    def num_points(self) -> int:
        return self.inputs.shape[0]

    @property
    def inducing_inputs(self) -> None:
        """None: a full GP has no inducing inputs."""
        return None

    @property
    def is_sparse(self) -> bool:
        return False

    def predictive(self, pad_to: int | None = None) -> PredictiveGP:
        """The fixed-shape :class:`PredictiveGP` of the model, padded with zero-weight rows.

        ``pad_to=None`` pads to :func:`bucket_size` of the number of training points; pass
        ``pad_to=model.num_points`` for no padding. Padded inputs are zeros, and their ``beta``
        and ``inv_gram`` entries are exactly 0, so they contribute nothing to any prediction.
        """
        return padded_predictive(
            self.inputs, self.beta, self.inv_gram, self.hyperparameters, pad_to
        )

    def to_group(self) -> dict[str, Any]:
        """The stored form (:mod:`pilco_cli.gp.dynamics`): data, hyperparameters, jitter and, when
        fitted, the fit's ``nlml``, ``iterations`` and ``jitter_retries`` per output."""
        group = self._stored_conditioning()
        if self.fit_info is not None:
            group["nlml"] = np.asarray(self.fit_info.nlml)
            group["iterations"] = np.asarray(self.fit_info.iterations)
            group["jitter_retries"] = np.asarray(self.fit_info.jitter_retries)
        return group


def bucket_size(n: int, step: int = BUCKET_STEP) -> int:
    """The padded size for n training points: the next multiple of ``step`` (50), at least one step.

    Padded points are exact no-ops but still cost time (the moment-matching cost grows as m^2),
    and a recompilation of the whole objective costs about 5 s, so the bucket is a fixed step:
    at most ``step - 1`` wasted points.
    """
    if n < 1:
        raise ValueError(f"bucket_size needs n >= 1, got {n}")
    return step * -(-n // step)


def padded_predictive(
    points: np.ndarray,
    beta: np.ndarray,
    inv_gram: np.ndarray,
    hyperparameters: GPHyperparameters,
    pad_to: int | None = None,
) -> PredictiveGP:
    """A :class:`PredictiveGP` from its points (training or inducing inputs) and weights, padded
    to ``pad_to`` (default :func:`bucket_size` of the points) with zero inputs whose ``beta`` and
    ``inv_gram`` entries are exactly 0. Shared by the full and the sparse GP."""
    n = points.shape[0]
    size = bucket_size(n) if pad_to is None else int(pad_to)
    if size < n:
        raise ValueError(f"pad_to={size} is smaller than the {n} points")
    pad = size - n
    # Symmetric to the last bit: the moment matching's reverse rule for a diagonal target pair
    # relies on it (pilco_cli.gp.moments); the inverses come out symmetric only to rounding.
    symmetric = 0.5 * (inv_gram + np.swapaxes(inv_gram, -1, -2))
    return PredictiveGP(
        inputs=jnp.asarray(np.pad(points, ((0, pad), (0, 0)))),
        beta=jnp.asarray(np.pad(beta, ((0, 0), (0, pad)))),
        inv_gram=jnp.asarray(np.pad(symmetric, ((0, 0), (0, pad), (0, pad)))),
        log_lengthscales=jnp.asarray(hyperparameters.log_lengthscales, dtype=jnp.float64),
        log_signal_std=jnp.asarray(hyperparameters.log_signal_std, dtype=jnp.float64),
    )


def predict_core(pred: PredictiveGP, test_inputs: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Latent mean and variance (m, E) at deterministic inputs (m, D), eqs. (2.11)-(2.14).

    Pure JAX on the predictive representation; the variance is clipped at 0 from below.
    """
    cross = se_ard_gram_per_target(
        test_inputs, pred.inputs, pred.log_lengthscales, pred.log_signal_std
    )  # (E, m, n)
    mean = jnp.einsum("emn,en->me", cross, pred.beta)
    explained = jnp.sum(jnp.matmul(cross, pred.inv_gram) * cross, axis=-1)  # (E, m)
    variance = jnp.exp(2.0 * pred.log_signal_std)[:, None] - explained
    return mean, jnp.maximum(variance, 0.0).T


_predict_jit = jax.jit(predict_core)


def _as_2d(array: np.ndarray, name: str) -> np.ndarray:
    array = np.asarray(array, dtype=np.float64)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[0] < 1:
        raise ValueError(f"{name} must have shape (n, ...) with n >= 1, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return array


def check_data(inputs: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 copies of training inputs (n, D) and targets (n, E) (1-D -> one column)."""
    inputs = _as_2d(inputs, "GP inputs")
    targets = _as_2d(targets, "GP targets")
    if inputs.shape[0] != targets.shape[0]:
        raise ValueError(
            f"GP inputs have {inputs.shape[0]} rows but targets have {targets.shape[0]}"
        )
    return inputs, targets


def factorize_with_jitter(matrix: np.ndarray) -> tuple[tuple[np.ndarray, bool], float]:
    """Cholesky factor of a symmetric PSD matrix, adding diagonal jitter until it factorizes.

    Tries the jitter ladder (:mod:`pilco_cli.gp.jitter`) times the mean diagonal; returns the
    factor (as ``scipy.linalg.cho_factor`` gives it) and the jitter that was added.
    """
    scale = float(np.mean(np.diag(matrix)))
    scale = scale if np.isfinite(scale) and scale > 0 else 1.0
    identity = np.eye(matrix.shape[0])

    def evaluate(jitters: np.ndarray):
        try:
            factor = scipy.linalg.cho_factor(matrix + jitters[0] * identity, lower=True)
        except np.linalg.LinAlgError:
            return False, None
        return np.all(np.isfinite(factor[0])), factor

    jitters, factor = with_stable_jitter(
        evaluate,
        [scale],
        failure="matrix does not factorize even with jitter equal to its diagonal",
    )
    return factor, float(jitters[0])


@jax.jit
def _noisy_grams(inputs, log_lengthscales, log_signal_std, log_noise_std):
    grams = se_ard_gram_per_target(inputs, inputs, log_lengthscales, log_signal_std)
    noise = jnp.exp(2.0 * log_noise_std)[:, None, None] * jnp.eye(inputs.shape[0])
    return grams + noise


def build_model(
    inputs: np.ndarray,
    targets: np.ndarray,
    hyperparameters: GPHyperparameters,
    fit_info: FitInfo | None = None,
) -> GPModel:
    """Condition E GPs with given log-hyperparameters on data: beta and (K + sn^2 I)^{-1}, eq. 2.11.

    A Gram matrix that fails to factorize is retried with more diagonal jitter; the jitter used
    is recorded in ``GPModel.jitter``.
    """
    inputs, targets = check_data(inputs, targets)
    num_targets = targets.shape[1]
    hyper = as_hyperparameters(hyperparameters, (num_targets, inputs.shape[1]))
    grams = np.asarray(
        _noisy_grams(
            jnp.asarray(inputs),
            jnp.asarray(hyper.log_lengthscales),
            jnp.asarray(hyper.log_signal_std),
            jnp.asarray(hyper.log_noise_std),
        )
    )
    betas, inverses, jitters = [], [], []
    identity = np.eye(inputs.shape[0])
    for target in range(num_targets):
        factor, jitter = factorize_with_jitter(grams[target])
        inverse = scipy.linalg.cho_solve(factor, identity)
        inverses.append(0.5 * (inverse + inverse.T))
        betas.append(scipy.linalg.cho_solve(factor, targets[:, target]))
        jitters.append(jitter)
    return GPModel(
        inputs=frozen(inputs),
        targets=frozen(targets),
        hyperparameters=GPHyperparameters(*(frozen(value) for value in hyper)),
        beta=frozen(np.stack(betas)),
        inv_gram=frozen(np.stack(inverses)),
        jitter=frozen(np.array(jitters)),
        fit_info=fit_info,
    )
