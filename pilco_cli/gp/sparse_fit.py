"""Fit of the FITC sparse GP: the shared inducing inputs alone (section 3.8.1, Algorithm 5).

The hyperparameters stay those of the full GP; the inducing inputs start from the previous
ones (warm start) or a random subset of the training inputs, are improved by the swap heuristic
of Algorithm 5 and then by L-BFGS-B on the FITC negative log marginal likelihood (eq. 2.29,
summed over targets) with a jitted JAX value-and-gradient.

The swap heuristic is :mod:`pilco_cli.gp.swap`.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.optimize

from pilco_cli._jax import jax, jnp
from pilco_cli.gp.model import GPHyperparameters, GPModel
from pilco_cli.gp.sparse import (
    JITTER_FLOOR,
    FitcProblem,
    SparseGPModel,
    build_sparse_model,
    check_inducing,
    nlml_per_target,
)
from pilco_cli.gp.swap import swap_inducing_inputs
from pilco_cli.optimize import non_finite_step


def _total_nlml(inducing, mask, inputs, targets, hyper, jitters):
    values = nlml_per_target(inducing, mask, inputs, targets, hyper, jitters)
    return jnp.sum(values), values


_total_value_and_grad = jax.jit(jax.value_and_grad(_total_nlml, has_aux=True))


class _InducingObjective:
    """NLML (2.29) summed over targets and its gradient w.r.t. the flattened inducing inputs."""

    def __init__(self, problem: FitcProblem, shape: tuple[int, int]) -> None:
        self.problem = problem
        self.shape = shape
        self.mask = jnp.ones(shape[0])
        self.best_value = np.inf
        self.max_jitter = 0.0

    def __call__(self, flat: np.ndarray) -> tuple[float, np.ndarray]:
        problem = self.problem
        inducing = jnp.asarray(flat.reshape(self.shape))

        def evaluate(jitters):
            (total, values), grad = _total_value_and_grad(
                *problem.arguments(inducing, self.mask), jitters
            )
            # A non-finite gradient with finite values moves every target up the ladder.
            ok = np.isfinite(np.asarray(values)) & np.all(np.isfinite(np.asarray(grad)))
            return ok, (total, grad)

        try:
            jitters, (total, grad) = problem.stable(evaluate)
        except np.linalg.LinAlgError:
            # Unreachable for finite inputs; a large value sends the line search back.
            return non_finite_step(flat, above=self.best_value)
        self.max_jitter = max(self.max_jitter, float(np.max(jitters)))
        self.best_value = min(self.best_value, float(total))
        return float(total), np.asarray(grad, dtype=np.float64).ravel()


def optimize_inducing_inputs(
    hyperparameters: GPHyperparameters,
    inducing_inputs: np.ndarray,
    inputs: np.ndarray,
    targets: np.ndarray,
    *,
    max_iterations: int = 100,
    jitter_floor: float = JITTER_FLOOR,
) -> tuple[np.ndarray, scipy.optimize.OptimizeResult]:
    """Minimize the FITC NLML (2.29), summed over targets, w.r.t. the shared inducing inputs.

    L-BFGS-B (no bounds) on a jitted JAX value-and-gradient, hyperparameters fixed. Returns the
    inducing inputs (M, D) and SciPy's result (``nit``, ``nfev``, ``success``, ``message``).
    """
    inducing = np.asarray(inducing_inputs, dtype=np.float64)
    objective = _InducingObjective(
        FitcProblem(hyperparameters, inputs, targets, jitter_floor), inducing.shape
    )
    result = scipy.optimize.minimize(
        objective,
        inducing.ravel(),
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": max_iterations, "maxfun": 2 * max_iterations + 20},
    )
    return np.asarray(result.x, dtype=np.float64).reshape(inducing.shape), result


def initial_inducing_inputs(
    inputs: np.ndarray,
    count: int,
    rng: np.random.Generator,
    init_inducing: np.ndarray | None = None,
) -> np.ndarray:
    """Starting inducing inputs (count, D): the first ``count`` rows of ``init_inducing`` (the
    previous fit's, so that the set tracks new data), topped up (or, without it, made up) by
    training inputs drawn without replacement with ``rng``."""
    chosen = np.zeros((0, inputs.shape[1]))
    if init_inducing is not None:
        chosen = check_inducing(init_inducing, inputs.shape[1])[:count]
    missing = count - chosen.shape[0]
    if missing > 0:
        drawn = inputs[rng.choice(inputs.shape[0], size=missing, replace=False)]
        chosen = np.concatenate([chosen, drawn])
    return chosen


def fit_sparse(
    full_model: GPModel,
    inducing_points: int,
    *,
    rng: np.random.Generator,
    init_inducing: np.ndarray | None = None,
    max_iterations: int = 100,
    max_swaps: int = 20,
    min_swap_improvement: float = 0.0,
    jitter_floor: float = JITTER_FLOOR,
) -> SparseGPModel:
    """FITC sparse GP (eqs. 2.29-2.31) with the full GP's hyperparameters, section 3.8.1.

    Only the M = ``inducing_points`` inducing inputs, shared by the E targets, are fitted: from
    ``init_inducing`` (warm start, see :func:`initial_inducing_inputs`) or a random subset of
    the training inputs drawn with ``rng``, first by at most ``max_swaps`` swaps of Algorithm 5
    (:func:`swap_inducing_inputs`; a swap must lower the NLML by more than
    ``min_swap_improvement``), then by at most ``max_iterations`` L-BFGS-B iterations on the
    summed FITC NLML (none with 0: the swapped training inputs are the inducing inputs).
    Neither stage increases the NLML. Needs at least M training points (with fewer the full GP
    is the model). ``fit_info``: ``nlml_initial``, ``nlml_after_swaps``,
    ``nlml``, ``swaps``, ``exact_evaluations``, ``iterations``, ``evaluations``, ``converged``,
    ``message``, ``warm_started``, ``max_jitter``, ``seconds_swaps``, ``seconds_optimization``,
    ``seconds``.
    """
    inputs, targets = np.asarray(full_model.inputs), np.asarray(full_model.targets)
    hyper = full_model.hyperparameters
    if not 1 <= inducing_points <= inputs.shape[0]:
        raise ValueError(
            f"a sparse GP needs 1 <= inducing_points <= {inputs.shape[0]} training points, "
            f"got {inducing_points}"
        )
    start = time.perf_counter()
    inducing = initial_inducing_inputs(inputs, inducing_points, rng, init_inducing)
    swapped = swap_inducing_inputs(
        hyper,
        inducing,
        inputs,
        targets,
        max_swaps=max_swaps,
        min_improvement=min_swap_improvement,
        jitter_floor=jitter_floor,
    )
    after_swaps = time.perf_counter()
    iterations = evaluations = 0
    converged, message = True, "no location iterations"
    model = None
    if max_iterations > 0:
        optimized, result = optimize_inducing_inputs(
            hyper,
            swapped.inducing_inputs,
            inputs,
            targets,
            max_iterations=max_iterations,
            jitter_floor=jitter_floor,
        )
        moved = build_sparse_model(inputs, targets, hyper, optimized, jitter_floor=jitter_floor)
        if moved.nlml <= swapped.nlml:
            model = moved
        iterations, evaluations = int(result.nit), int(result.nfev)
        converged, message = bool(result.success), str(result.message)
    if model is None:  # no iterations, or they did not lower the NLML
        model = build_sparse_model(
            inputs, targets, hyper, swapped.inducing_inputs, jitter_floor=jitter_floor
        )
    end = time.perf_counter()
    info = {
        "nlml_initial": swapped.nlml_start,
        "nlml_after_swaps": swapped.nlml,
        "nlml": model.nlml,
        "swaps": swapped.swaps,
        "exact_evaluations": swapped.exact_evaluations,
        "iterations": iterations,
        "evaluations": evaluations,
        "converged": converged,
        "message": message,
        "warm_started": init_inducing is not None,
        "max_jitter": float(np.max(model.jitter)),
        "seconds_swaps": after_swaps - start,
        "seconds_optimization": end - after_swaps,
        "seconds": end - start,
    }
    return dataclasses.replace(model, fit_info=info)
