"""Policy search (Algorithm 2, line 6): minimise the objective (3.25) over the policy parameters.

The objective and its gradient come from one jit-compiled ``jax.value_and_grad`` over the whole
horizon (:mod:`pilco_cli.propagate`), or with the task's ``propagation.method: pegasus`` from
PEGASUS's sampled trajectories (:mod:`pilco_cli.pegasus`); the optimiser is SciPy's L-BFGS-B on
the flattened parameters. Restarts run in two Python threads: one jit call keeps about one core
busy, so two independent searches nearly double the throughput on two cores.

Recovery from numerical trouble, recorded in :class:`SearchResult`:

- a non-finite objective or gradient at a trial point is reported to L-BFGS-B as a very large value
  with a zero gradient (:mod:`pilco_cli.optimize`), so its line search backs off instead of
  crashing;
- a search that ends with a non-finite objective, or worse than where it started, returns its
  starting parameters (``recovered = "kept start"``);
- restarts from fresh random initialisations (``restart_policies``) guard against poor local
  optima (the pendulum that never swings up), the best result is kept.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import numpy as np
import scipy.optimize
from jax.flatten_util import ravel_pytree

from pilco_cli._jax import jnp
from pilco_cli.gp.moments import PredictiveGP
from pilco_cli.optimize import NON_FINITE_PENALTY, all_finite, non_finite_step
from pilco_cli.pegasus import Scenarios, pegasus_value_and_grad
from pilco_cli.policies import PolicyConfig
from pilco_cli.propagate import PropagationSetup, objective_value_and_grad

EVALUATIONS_PER_ITERATION = 2  # the evaluation budget of one search, per allowed iteration


class _Stopped(Exception):
    """Raised inside a worker thread when the main thread was interrupted."""


class SearchResult(NamedTuple):
    """Outcome of one policy search: the best policy over all restarts and what happened."""

    policy: Any
    objective: float
    initial_objective: float
    trace: np.ndarray  # objective after each accepted iteration of the winning search
    iterations: int
    evaluations: int
    restart_objectives: np.ndarray  # final objective of each start (index 0: warm start)
    winner: int
    recovered: str  # "" when nothing needed recovering
    message: str
    seconds: float


class _Objective:
    """Flattened-parameter view of the jitted objective, counting evaluations (thread-local).

    With several start components (``m0`` (K, d), ``S0`` (K, d, d), see
    :func:`pilco_cli.propagate.split_gaussian`) the objective is their mean, the components
    evaluated concurrently on ``pool``.
    """

    def __init__(
        self, setup, horizon, exploration, config, dynamics, m0, S0, noise, template, stop, pool
    ):
        flat, self.unravel = ravel_pytree(template)
        self.stop = stop
        self.size = flat.shape[0]
        self.args = (setup, horizon, exploration, config, dynamics, noise)
        self.components = list(zip(m0, S0, strict=True))
        self.pool = pool
        self.evaluations = 0

    def _component(self, policy, mean, cov):
        setup, horizon, exploration, config, dynamics, noise = self.args
        return objective_value_and_grad(
            setup, horizon, exploration, policy, config, dynamics, mean, cov, noise
        )

    def _results(self, policy) -> list:
        """(V, dV/dpolicy) of each start component."""
        if len(self.components) == 1:
            return [self._component(policy, *self.components[0])]
        futures = [self.pool.submit(self._component, policy, *c) for c in self.components]
        return [future.result() for future in futures]

    def __call__(self, flat: np.ndarray) -> tuple[float, np.ndarray]:
        if self.stop.is_set():
            raise _Stopped
        policy = self.unravel(jnp.asarray(flat))
        results = self._results(policy)
        self.evaluations += 1
        value = float(np.mean([float(v) for v, _ in results]))
        grad_flat = np.mean(
            [np.asarray(ravel_pytree(g)[0], dtype=np.float64) for _, g in results], axis=0
        )
        if not all_finite(value, grad_flat):
            return non_finite_step(grad_flat)
        return value, grad_flat


class _PegasusObjective(_Objective):
    """The same view of the PEGASUS objective (:mod:`pilco_cli.pegasus`, Algorithm 4): one
    value and gradient over the fixed scenarios, which replace p(s_0) and its components."""

    def __init__(self, setup, config, dynamics, noise_variance, scenarios, noise, template, stop):
        flat, self.unravel = ravel_pytree(template)
        self.stop = stop
        self.size = flat.shape[0]
        self.args = (setup, config, dynamics, noise_variance, scenarios, noise)
        self.evaluations = 0

    def _results(self, policy) -> list:
        setup, config, dynamics, noise_variance, scenarios, noise = self.args
        return [
            pegasus_value_and_grad(
                setup, policy, config, dynamics, noise_variance, scenarios, noise
            )
        ]


def _single_search(objective: _Objective, start: np.ndarray, max_iterations: int, on_iteration):
    trace: list[float] = []
    start_value, _ = objective(start)
    last = {"value": start_value}

    def callback(intermediate):
        value = float(intermediate.fun) if hasattr(intermediate, "fun") else last["value"]
        trace.append(value)
        if on_iteration is not None:
            on_iteration(len(trace), value)

    def fun(flat):
        value, grad = objective(flat)
        last["value"] = value
        return value, grad

    result = scipy.optimize.minimize(
        fun,
        start,
        jac=True,
        method="L-BFGS-B",
        callback=callback,
        # A search normally needs 1.1-1.3 evaluations per iteration; a line search that keeps
        # backtracking (seen once in 60 cart-pole searches: 407 evaluations for 150 iterations)
        # is cut off at twice the iterations, deterministically.
        options={
            "maxiter": max_iterations,
            "maxfun": EVALUATIONS_PER_ITERATION * max_iterations,
            "maxcor": 20,
            # No gradient-norm stop (SciPy's default is an absolute 1e-5): the saturating cost
            # (3.18) is flat to ~1e-5 where the model predicts the system far from the target,
            # and a search there (two-actuator Pendubot seed 2, searches 2-3) stopped after 0-1
            # iterations. The quasi-Newton steps do not depend on the gradient's scale; the
            # search ends at maxiter, the evaluation budget, ftol or a failed line search.
            "gtol": 0.0,
        },
    )
    return result, start_value, np.asarray(trace, dtype=np.float64)


def search_policy(
    setup: PropagationSetup,
    horizon: int,
    exploration: float,
    start_policy: Any,
    config: PolicyConfig,
    dynamics: PredictiveGP,
    initial_mean: np.ndarray,
    initial_cov: np.ndarray,
    *,
    max_iterations: int,
    restart_policies: tuple = (),
    fallback_policy: Any = None,
    measurement_var: np.ndarray | None = None,
    on_iteration: Callable[[int, float], None] | None = None,
    scenarios: Scenarios | None = None,
    noise_variance: np.ndarray | None = None,
) -> SearchResult:
    """Minimise V (3.25) from ``start_policy`` and from each of ``restart_policies`` (fresh
    initialisations of the same structure); the lowest objective wins.

    ``initial_mean`` (d,) and ``initial_cov`` (d, d) are p(s_0); stacked (K, d) and (K, d, d)
    they are the equal-weight components of a mixture for p(s_0) (the objective is their mean).

    When the objective is not finite at ``start_policy`` (the warm start does not suit the new
    model), the search starts from ``fallback_policy`` (a fresh initialisation) instead, recorded
    as ``recovered = "fresh start"``. ``on_iteration(iteration, objective)`` reports the first
    search's progress. ``measurement_var``: the policy acts on measured states (propagate).

    With ``scenarios`` (:func:`pilco_cli.pegasus.draw_scenarios`, for ``horizon`` steps) the
    objective is PEGASUS's sample average of (3.2) over them instead (Algorithm 4; no exploration
    term, p(s_0) unused); ``noise_variance`` (D,) is then the GP's noise variance of its targets.
    """
    if scenarios is not None:
        return _search_pegasus(
            setup,
            horizon,
            start_policy,
            config,
            dynamics,
            scenarios,
            noise_variance,
            max_iterations=max_iterations,
            restart_policies=restart_policies,
            fallback_policy=fallback_policy,
            measurement_var=measurement_var,
            on_iteration=on_iteration,
        )
    began = time.perf_counter()
    m0 = jnp.asarray(initial_mean, dtype=jnp.float64)
    S0 = jnp.asarray(initial_cov, dtype=jnp.float64)
    if m0.ndim == 1:
        m0, S0 = m0[None], S0[None]
    noise = None if measurement_var is None else jnp.asarray(measurement_var, dtype=jnp.float64)
    stop = threading.Event()
    component_pool = ThreadPoolExecutor(max_workers=2) if m0.shape[0] > 1 else None

    def new_objective(template: Any) -> _Objective:
        return _Objective(
            setup,
            horizon,
            exploration,
            config,
            dynamics,
            m0,
            S0,
            noise,
            template,
            stop,
            component_pool,
        )

    try:
        return _search(
            new_objective,
            stop,
            start_policy,
            restart_policies,
            fallback_policy,
            max_iterations,
            on_iteration,
            began,
        )
    finally:
        if component_pool is not None:
            component_pool.shutdown(wait=True, cancel_futures=True)


def _search_pegasus(
    setup: PropagationSetup,
    horizon: int,
    start_policy: Any,
    config: PolicyConfig,
    dynamics: PredictiveGP,
    scenarios: Scenarios,
    noise_variance: np.ndarray | None,
    *,
    max_iterations: int,
    restart_policies: tuple,
    fallback_policy: Any,
    measurement_var: np.ndarray | None,
    on_iteration: Callable[[int, float], None] | None,
) -> SearchResult:
    """:func:`search_policy` with the PEGASUS objective over fixed ``scenarios``."""
    began = time.perf_counter()
    if scenarios.horizon != horizon:
        raise ValueError(f"the scenarios have {scenarios.horizon} steps, the horizon {horizon}")
    if noise_variance is None:
        raise ValueError("PEGASUS needs the GP's noise variance of its targets")
    noise = None if measurement_var is None else jnp.asarray(measurement_var, dtype=jnp.float64)
    fixed = Scenarios(*(jnp.asarray(draws, dtype=jnp.float64) for draws in scenarios))
    target_noise = jnp.asarray(noise_variance, dtype=jnp.float64)
    stop = threading.Event()

    def new_objective(template: Any) -> _Objective:
        return _PegasusObjective(
            setup, config, dynamics, target_noise, fixed, noise, template, stop
        )

    return _search(
        new_objective,
        stop,
        start_policy,
        restart_policies,
        fallback_policy,
        max_iterations,
        on_iteration,
        began,
    )


def _search(
    new_objective: Callable[[Any], _Objective],
    stop: threading.Event,
    start_policy: Any,
    restart_policies: tuple,
    fallback_policy: Any,
    max_iterations: int,
    on_iteration: Callable[[int, float], None] | None,
    began: float,
) -> SearchResult:
    """The body of :func:`search_policy`, with its objective factory and stop event."""
    lock = threading.Lock()
    recovered = ""
    if fallback_policy is not None:
        probe = new_objective(start_policy)
        start_value, _ = probe(np.asarray(ravel_pytree(start_policy)[0]))
        if start_value >= NON_FINITE_PENALTY:
            start_policy, recovered = fallback_policy, "fresh start"
    template_flat, _ = ravel_pytree(start_policy)
    template_flat = np.asarray(template_flat, dtype=np.float64)
    starts = [template_flat] + [
        np.asarray(ravel_pytree(restart)[0], dtype=np.float64) for restart in restart_policies
    ]

    def run(index: int):
        objective = new_objective(start_policy)
        report = None
        if index == 0 and on_iteration is not None:

            def report(iteration: int, value: float) -> None:
                with lock:
                    on_iteration(iteration, value)

        result, start_value, trace = _single_search(
            objective, starts[index], max_iterations, report
        )
        return result, start_value, trace, objective.evaluations, objective.unravel

    if len(starts) == 1:
        outcomes = [run(0)]
    else:
        pool = ThreadPoolExecutor(max_workers=2)
        futures = [pool.submit(run, index) for index in range(len(starts))]
        try:
            outcomes = [future.result() for future in futures]
        except BaseException:
            # Ctrl-C lands in this (main) thread: make the workers stop at their next evaluation.
            stop.set()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown()

    finals = np.array(
        [o[0].fun if np.isfinite(o[0].fun) else np.inf for o in outcomes], dtype=np.float64
    )
    winner = int(np.argmin(finals))
    result, _, trace, _, unravel = outcomes[winner]
    initial_objective = outcomes[0][1]
    best_flat = np.asarray(result.x)
    best_value = float(result.fun)
    if not np.isfinite(best_value) or best_value >= NON_FINITE_PENALTY:
        best_flat, best_value = template_flat, initial_objective
        recovered = ", ".join(filter(None, [recovered, "kept start"]))
    elif best_value > initial_objective:
        best_flat, best_value = template_flat, initial_objective
        recovered = ", ".join(filter(None, [recovered, "kept start"]))
    return SearchResult(
        policy=unravel(jnp.asarray(best_flat)),
        objective=best_value,
        initial_objective=float(initial_objective),
        trace=trace,
        iterations=int(result.nit),
        evaluations=int(sum(o[3] for o in outcomes)),
        restart_objectives=finals,
        winner=winner,
        recovered=recovered,
        message=str(result.message),
        seconds=time.perf_counter() - began,
    )
