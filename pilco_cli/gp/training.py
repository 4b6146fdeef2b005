"""ML-II fit of E independent SE-ARD GPs: minimize the negative log marginal likelihood (eq. 2.9).

Each output is fitted on its own log-hyperparameters ``[log ell_1..D, log alpha, log sigma_eps]``
with SciPy's L-BFGS-B on a jitted JAX value-and-gradient; the fits are independent, so they run
in a small thread pool (JAX releases the GIL while it computes). Degenerate optima are kept away by
a smooth barrier penalty on the signal-to-noise ratio and on over-long length-scales, and the
noise standard deviation is bounded below by a noise floor.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.jitter import with_stable_jitter
from pilco_cli.gp.kernel import se_ard_gram
from pilco_cli.gp.model import (
    FitInfo,
    GPHyperparameters,
    GPModel,
    as_hyperparameters,
    build_model,
    check_data,
)
from pilco_cli.optimize import all_finite, non_finite_step

BARRIER_POWER = 30.0


def negative_log_marginal_likelihood(
    params: jnp.ndarray, inputs: jnp.ndarray, targets: jnp.ndarray, jitter: float | jnp.ndarray
) -> jnp.ndarray:
    """Negative of the log marginal likelihood of eq. (2.9) for one output.

    ``params`` = ``[log ell (D), log alpha, log sigma_eps]``, ``inputs`` (n, D), ``targets``
    (n,); ``jitter`` is added to the diagonal of ``K + sigma_eps^2 I``. (The report's constant
    ``D/2 log 2 pi`` is a typo for ``n/2 log 2 pi``.) NaN when the Cholesky factorization fails.
    """
    num_inputs = inputs.shape[1]
    gram = se_ard_gram(inputs, inputs, params[:num_inputs], params[num_inputs])
    gram = gram + (jnp.exp(2.0 * params[num_inputs + 1]) + jitter) * jnp.eye(inputs.shape[0])
    factor = jnp.linalg.cholesky(gram)
    whitened = jax.scipy.linalg.solve_triangular(factor, targets, lower=True)
    return (
        0.5 * jnp.sum(whitened**2)
        + jnp.sum(jnp.log(jnp.diag(factor)))
        + 0.5 * targets.shape[0] * jnp.log(2.0 * jnp.pi)
    )


def barrier_penalty(
    params: jnp.ndarray,
    log_input_std: jnp.ndarray,
    log_max_signal_to_noise: float | jnp.ndarray,
    log_max_lengthscale_ratio: float | jnp.ndarray,
) -> jnp.ndarray:
    """Smooth barrier against degenerate ML-II optima (added to the negative of eq. 2.9).

    ``u^30`` of ``u = log(alpha / sigma_eps) / log(max_signal_to_noise)`` (both signs, so that a
    vanishing signal is kept off too) plus ``max(u, 0)^30`` of ``u = log(ell_i / std(x_i)) /
    log(max_lengthscale_ratio)``: below about 80 % of either threshold (in log-space) it is
    negligible, at the threshold it is 1, and it grows steeply beyond.
    """
    num_inputs = log_input_std.shape[0]
    snr = (params[num_inputs] - params[num_inputs + 1]) / log_max_signal_to_noise
    length = jnp.maximum((params[:num_inputs] - log_input_std) / log_max_lengthscale_ratio, 0.0)
    return snr**BARRIER_POWER + jnp.sum(length**BARRIER_POWER)


def _objective(params, inputs, targets, jitter, log_input_std, log_max_snr, log_max_ratio):
    nlml = negative_log_marginal_likelihood(params, inputs, targets, jitter)
    penalty = barrier_penalty(params, log_input_std, log_max_snr, log_max_ratio)
    return nlml + penalty, (nlml, penalty)


_objective_value_and_grad = jax.jit(jax.value_and_grad(_objective, has_aux=True))


@dataclass(frozen=True)
class _OutputProblem:
    inputs: jnp.ndarray
    targets: jnp.ndarray
    log_input_std: jnp.ndarray
    log_max_snr: float
    log_max_ratio: float
    bounds: list[tuple[float, float]]


@dataclass(frozen=True)
class _OutputResult:
    params: np.ndarray
    objective: float
    nlml: float
    penalty: float
    iterations: int
    evaluations: int
    converged: bool
    message: str
    max_jitter: float
    jitter_retries: int


class _JitteredObjective:
    """Value and gradient of the penalized objective for SciPy, retrying failed factorizations."""

    def __init__(self, problem: _OutputProblem) -> None:
        self.problem = problem
        self.max_jitter = 0.0
        self.retries = 0
        self.best_value = np.inf
        self.last_terms = (np.nan, np.nan)

    def __call__(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        problem = self.problem
        params_jax = jnp.asarray(params)
        scale = float(np.exp(2.0 * params[-2]) + np.exp(2.0 * params[-1]))

        def evaluate(jitters: np.ndarray):
            (value, terms), grad = _objective_value_and_grad(
                params_jax,
                problem.inputs,
                problem.targets,
                float(jitters[0]),
                problem.log_input_std,
                problem.log_max_snr,
                problem.log_max_ratio,
            )
            value, grad = float(value), np.asarray(grad, dtype=np.float64)
            ok = all_finite(value, grad)
            if not ok:
                self.retries += 1
            return ok, (value, terms, grad)

        try:
            jitters, (value, terms, grad) = with_stable_jitter(evaluate, [scale])
        except np.linalg.LinAlgError:
            # Unreachable for finite data (jitter equal to the diagonal makes K positive
            # definite); a large finite value sends the line search back.
            self.last_terms = (np.nan, np.nan)
            return non_finite_step(params, above=self.best_value)
        self.max_jitter = max(self.max_jitter, float(jitters[0]))
        self.best_value = min(self.best_value, value)
        self.last_terms = (float(terms[0]), float(terms[1]))
        return value, grad


def _minimize_output(
    problem: _OutputProblem, starts: list[np.ndarray], max_iterations: int
) -> _OutputResult:
    best: _OutputResult | None = None
    lower, upper = np.array(problem.bounds).T
    for start in starts:
        objective = _JitteredObjective(problem)
        result = scipy.optimize.minimize(
            objective,
            np.clip(start, lower, upper),
            jac=True,
            method="L-BFGS-B",
            bounds=problem.bounds,
            options={"maxiter": max_iterations, "maxfun": 2 * max_iterations + 20},
        )
        params = np.asarray(result.x, dtype=np.float64)
        value, _ = objective(params)
        candidate = _OutputResult(
            params=params,
            objective=value,
            nlml=objective.last_terms[0],
            penalty=objective.last_terms[1],
            iterations=int(result.nit),
            evaluations=int(result.nfev),
            converged=bool(result.success),
            message=str(result.message),
            max_jitter=objective.max_jitter,
            jitter_retries=objective.retries,
        )
        if best is None or candidate.objective < best.objective:
            best = candidate
    assert best is not None
    return best


def _output_params(hyper: GPHyperparameters, target: int) -> np.ndarray:
    """One output's ``[log ell_1..D, log alpha, log sigma_eps]``, the vector L-BFGS-B optimises."""
    scales = [hyper.log_signal_std[target], hyper.log_noise_std[target]]
    return np.concatenate([hyper.log_lengthscales[target], scales])


def _reference_scales(inputs: np.ndarray, targets: np.ndarray, noise_floor: float):
    input_std = inputs.std(axis=0)
    input_std = np.where(input_std > 1e-12 * (1.0 + np.abs(inputs).max(axis=0)), input_std, 1.0)
    target_std = targets.std(axis=0)
    target_rms = np.sqrt(np.mean(targets**2, axis=0))
    target_scale = np.where(target_std > 10 * noise_floor, target_std, np.maximum(target_rms, 1.0))
    return input_std, np.maximum(target_scale, noise_floor)


def fit(
    inputs: np.ndarray,
    targets: np.ndarray,
    *,
    seed: int = 0,
    init: GPHyperparameters | None = None,
    noise_floor: float = 1e-4,
    max_iterations: int = 300,
    max_signal_to_noise: float = 500.0,
    max_lengthscale_ratio: float = 100.0,
    restarts: int = 0,
    threads: int = 2,
    min_warm_signal_to_noise: float = 1.0,
) -> GPModel:
    """ML-II fit (eq. 2.9) of E independent SE-ARD GPs with zero prior mean, then conditioning.

    ``inputs`` (n, D), ``targets`` (n, E) (a 1-D array is one output). ``init``: log-
    hyperparameters to warm-start from (e.g. the previous ``model.hyperparameters``); without it
    the start is data-driven: ell_i = std of input i, alpha = std of the targets, sigma_eps =
    alpha / 10. ``restarts`` extra starts per output are drawn around that start (log-space
    normal, standard deviation 0.5) from ``numpy.random.default_rng(seed)``; the best objective
    wins. A warm-started output that ends with alpha / sigma_eps below
    ``min_warm_signal_to_noise`` (the GP calls most of the targets' variance noise) is fitted again
    from the data-driven start and the lower objective kept: a warm start can carry such an
    all-noise optimum, once a new trial's data made it the nearest, through every later fit
    (benchmarks/notes/pendubot-two-actuators.md). The refitted outputs are listed in
    ``model.fit_info.cold_refits``. The noise standard deviation is bounded below by
    ``noise_floor``; a barrier (see :func:`barrier_penalty`) keeps alpha / sigma_eps below about
    ``max_signal_to_noise`` and every ell_i below about ``max_lengthscale_ratio`` times the
    input's std. A Cholesky factorization that fails is retried with more jitter, recorded in
    ``model.fit_info``. Returns a :class:`GPModel`; duplicated points, constant targets or very
    few points do not raise.
    """
    inputs, targets = check_data(inputs, targets)
    num_inputs = inputs.shape[1]
    num_targets = targets.shape[1]
    if noise_floor <= 0:
        raise ValueError(f"noise_floor must be positive, got {noise_floor}")
    input_std, target_scale = _reference_scales(inputs, targets, noise_floor)
    log_input_std = np.log(input_std)
    log_noise_floor = np.log(noise_floor)

    log_signal = np.log(target_scale)
    data_driven = GPHyperparameters(
        log_lengthscales=np.tile(log_input_std, (num_targets, 1)),
        log_signal_std=log_signal,
        log_noise_std=np.maximum(log_signal - np.log(10.0), log_noise_floor + 1e-3),
    )
    if init is None:
        init = data_driven
        warm = False
    else:
        warm = True
    init = as_hyperparameters(init, (num_targets, num_inputs))
    rng = np.random.default_rng(seed)
    inputs_jax = jnp.asarray(inputs)

    problems, starts = [], []
    for target in range(num_targets):
        log_scale = np.log(target_scale[target])
        bounds = [(s + np.log(1e-4), s + np.log(1e4)) for s in log_input_std]
        bounds.append((log_scale + np.log(1e-6), log_scale + np.log(1e6)))
        bounds.append((log_noise_floor, max(log_noise_floor + 1.0, log_scale + np.log(1e3))))
        problems.append(
            _OutputProblem(
                inputs=inputs_jax,
                targets=jnp.asarray(targets[:, target]),
                log_input_std=jnp.asarray(log_input_std),
                log_max_snr=float(np.log(max_signal_to_noise)),
                log_max_ratio=float(np.log(max_lengthscale_ratio)),
                bounds=bounds,
            )
        )
        first = _output_params(init, target)
        extra = [first + 0.5 * rng.standard_normal(first.shape) for _ in range(restarts)]
        starts.append([first, *extra])

    # Compile once before the threads start, so they do not each trace the objective.
    problem = problems[0]
    _objective_value_and_grad(
        jnp.asarray(starts[0][0]), problem.inputs, problem.targets, 0.0,
        problem.log_input_std, problem.log_max_snr, problem.log_max_ratio,
    )  # fmt: skip
    workers = max(1, min(threads, num_targets))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        results = list(
            pool.map(
                lambda job: _minimize_output(*job, max_iterations),
                zip(problems, starts, strict=True),
            )
        )

    cold_refits = []
    if warm:
        for target, result in enumerate(results):
            signal_to_noise = np.exp(result.params[num_inputs] - result.params[num_inputs + 1])
            if signal_to_noise >= min_warm_signal_to_noise:
                continue
            cold_start = _output_params(data_driven, target)
            cold = _minimize_output(problems[target], [cold_start], max_iterations)
            cold_refits.append(target)
            if cold.objective < result.objective:
                results[target] = cold

    params = np.stack([result.params for result in results])
    hyper = GPHyperparameters(
        log_lengthscales=params[:, :num_inputs],
        log_signal_std=params[:, num_inputs],
        log_noise_std=params[:, num_inputs + 1],
    )
    info = FitInfo(
        nlml=np.array([result.nlml for result in results]),
        penalty=np.array([result.penalty for result in results]),
        iterations=np.array([result.iterations for result in results]),
        evaluations=np.array([result.evaluations for result in results]),
        converged=tuple(result.converged for result in results),
        messages=tuple(result.message for result in results),
        max_jitter=np.array([result.max_jitter for result in results]),
        jitter_retries=np.array([result.jitter_retries for result in results]),
        warm_started=warm,
        restarts=restarts,
        cold_refits=tuple(cold_refits),
    )
    return build_model(inputs, targets, hyper, fit_info=info)
