"""Algorithm 2 of the report: random rollouts, then PS times (fit, search, grow T, interact).

Each step is written to the run directory as soon as it completes, so a run can be resumed from
its last completed step (``resume``) with the same results as an uninterrupted run:

1. ``/rollouts/000 .. J-1``: the random rollouts (uniform actions in [-u_max, u_max]).
2. For search j = 0 .. PS-1: ``/searches/j`` (the model, the policy, the prediction, the
   optimiser's trace, timings, the horizon), then ``/rollouts/J+j``: the policy applied to the
   system for the (possibly grown) horizon.

A search whose group exists but whose rollout does not is completed by applying its stored policy.
The random draws of every step come from streams indexed by the step (see ``learn.context``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from pilco_cli import gp
from pilco_cli.learn.context import LearningContext, Stream, stream_rng
from pilco_cli.learn.data import measurement_variance, policy_features, training_set
from pilco_cli.learn.policy_search import search_policy
from pilco_cli.policies import policy_actions, policy_from_group, policy_to_group
from pilco_cli.systems.integrate import simulate

if TYPE_CHECKING:  # the run directory is passed in: the store is a layer above learning
    from pilco_cli.spec import Task
    from pilco_cli.store import RunDirectory

Event = Callable[[str, dict[str, Any]], None]


def _quiet(kind: str, data: dict[str, Any]) -> None:
    return None


def make_controller(context: LearningContext, policy) -> Callable[[np.ndarray, int], np.ndarray]:
    """The deterministic policy pi(x) (3.7) on measured system states (B, D_sys) -> (B, F)."""
    learned = list(context.learned_indices)

    def controller(observed: np.ndarray, t: int) -> np.ndarray:
        features = policy_features(np.asarray(observed)[:, learned], context.angle_indices)
        return np.asarray(policy_actions(policy, context.policy_config, features))

    return controller


def random_controller(context: LearningContext, rng: np.random.Generator):
    """Actions drawn uniformly from [-u_max, u_max] at every step (Algorithm 2, line 3)."""
    u_max = context.u_max

    def controller(observed: np.ndarray, t: int) -> np.ndarray:
        return rng.uniform(-u_max, u_max, size=(observed.shape[0], u_max.size))

    return controller


def abort_condition(context: LearningContext):
    """The task's abort test on true states (B, D_sys) -> (B,) bool, or None."""
    limits = context.task.evaluation.abort_limits(context.system.layout)
    if not limits:
        return None
    indices = np.array([index for index, _ in limits])
    bounds = np.array([bound for _, bound in limits])

    def abort(states: np.ndarray) -> np.ndarray:
        return np.any(np.abs(states[:, indices]) > bounds, axis=1)

    return abort


def interact(context: LearningContext, controller, steps: int, rng: np.random.Generator, count=1):
    """Apply a controller to the simulated system from x_0 ~ p(x_0) (Algorithm 2, line 11)."""
    x0 = rng.multivariate_normal(context.system_initial_mean, context.system_initial_cov, count)
    return simulate(
        context.system,
        context.params,
        x0,
        controller,
        steps,
        context.dt,
        context.task.control.hold,
        np.asarray(context.task.measurement_noise, dtype=np.float64),
        rng,
        abort=abort_condition(context),
    )


def _store_rollout(run: RunDirectory, context, rollouts, kind: str, search: int) -> int:
    length = int(rollouts.length[0])
    return run.append_rollout(
        states=rollouts.states[0, : length + 1],
        observed=rollouts.observed[0, : length + 1],
        actions=rollouts.actions[0, :length],
        kind=kind,
        policy_search=search,
        dt=context.dt,
        aborted=bool(rollouts.aborted[0]),
    )


def rollout_cost(context: LearningContext, states: np.ndarray) -> np.ndarray:
    """The incurred immediate cost c(x) (3.18 or 3.29) of system states (..., D_sys)."""
    from pilco_cli.costs import immediate_cost

    setup = context.setup
    x = states[:, list(context.learned_indices)]
    return np.asarray(
        immediate_cost(
            setup.cost_kind,
            x,
            np.asarray(setup.cost_angle_combinations).reshape(-1, setup.state_dim),
            setup.cost_j_indices,
            np.asarray(setup.cost_C),
            np.asarray(setup.cost_j_target),
            setup.cost_width,
        )
    )


def collect_random_rollouts(
    context: LearningContext,
    run: RunDirectory,
    *,
    count: int | None = None,
    on_event: Event = _quiet,
) -> list:
    """Store the random rollouts (Algorithm 2, line 3) the run does not have yet; returns all.

    ``count`` defaults to the task's J; rollout j draws from the random-rollout stream j.
    """
    task = context.task
    count = task.random_rollouts.count if count is None else int(count)
    random_done = sum(1 for r in run.rollouts() if r.kind == "random")
    steps = context.steps(task.random_rollouts.duration)
    for index in range(random_done, count):
        rng = stream_rng(context.seed, Stream.RANDOM_ROLLOUT, index)
        result = interact(context, random_controller(context, rng), steps, rng)
        _store_rollout(run, context, result, "random", -1)
        on_event("random_rollout", {"index": index, "steps": int(result.length[0])})
    return [r for r in run.rollouts() if r.kind == "random"]


def train(
    context: LearningContext, run: RunDirectory, *, on_event: Event = _quiet
) -> list[dict[str, Any]]:
    """Run (or resume) Algorithm 2 in ``run``; returns one summary row per policy search."""
    task = context.task
    collect_random_rollouts(context, run, on_event=on_event)

    searches = run.group_names("searches")
    summaries = [run.read_group(f"searches/{name}")["summary"] for name in searches]
    policy = context.initial_policy()
    horizon = context.initial_horizon
    hyperparameters = None
    inducing = None
    if searches:
        last = run.read_group(f"searches/{searches[-1]}")
        policy = policy_from_group(last["policy"])
        horizon = int(last["summary"]["next_horizon"])
        hyperparameters = gp.hyperparameters_from_group(last["model"])
        inducing = last["model"].get("inducing_inputs")
        policy_rollouts = sum(1 for r in run.rollouts() if r.kind == "policy")
        if policy_rollouts < len(searches):
            _apply_policy(context, run, policy, len(searches) - 1, horizon, on_event)

    for search in range(len(searches), task.policy_searches):
        restarts = restarts_for_next_search(summaries, task)
        summary, policy, dynamics_model, horizon = _one_search(
            context, run, search, policy, horizon, hyperparameters, inducing, restarts, on_event
        )
        hyperparameters = dynamics_model.hyperparameters
        inducing = dynamics_model.inducing_inputs
        summaries.append(summary)
        _apply_policy(context, run, policy, search, horizon, on_event)
    return summaries


def restarts_for_next_search(summaries: list[dict], task: Task) -> int:
    """How many fresh restarts the next policy search runs besides its warm start.

    Fresh restarts guard against a search stuck far from the target. Once the previous search
    predicted success at its horizon, the warm start is better than any fresh start could become
    in one search, so they are skipped (saving a core); with ``optimizer.restart_patience`` = k
    they also stop once the warm start (winner 0) has won the last k searches, each of those
    searches having kept the policy a search without restarts would have found.
    """
    optimizer = task.optimizer
    if summaries and float(summaries[-1]["final_cost_mean"]) < task.horizon.grow_below:
        return 0
    patience = optimizer.restart_patience
    if patience is not None and len(summaries) >= patience:
        if all(int(summary["winner"]) == 0 for summary in summaries[-patience:]):
            return 0
    return optimizer.policy_restarts


def _apply_policy(context, run, policy, search: int, horizon: int, on_event: Event) -> None:
    began = time.perf_counter()
    rng = stream_rng(context.seed, Stream.POLICY_ROLLOUT, search)
    result = interact(context, make_controller(context, policy), horizon, rng)
    index = _store_rollout(run, context, result, "policy", search)
    length = int(result.length[0])
    cost = rollout_cost(context, result.states[0, : length + 1])
    on_event(
        "policy_rollout",
        {
            "search": search,
            "index": index,
            "steps": length,
            "incurred_cost": float(cost.sum()),
            "aborted": bool(result.aborted[0]),
            "seconds": time.perf_counter() - began,
        },
    )


def _one_search(
    context,
    run,
    search: int,
    policy,
    horizon: int,
    hyperparameters,
    inducing,
    restarts: int,
    on_event,
):
    task = context.task
    stored = run.rollouts()
    data = [(r.observed, r.actions) for r in stored]
    inputs, targets = training_set(
        data, context.learned_indices, context.angle_indices, context.first_order_hold
    )
    on_event("search_start", {"search": search, "n": len(inputs), "horizon": horizon})

    began = time.perf_counter()
    model = gp.fit(
        inputs,
        targets,
        seed=int(stream_rng(context.seed, Stream.GP_FIT, search).integers(2**31)),
        init=hyperparameters,
        **task.model.fit_options(),
        max_iterations=task.optimizer.gp_iterations,
    )
    cold_refits = np.asarray(model.fit_info.cold_refits, dtype=np.int64)
    sparse = task.model.sparse
    if len(inputs) > max(sparse.threshold, sparse.inducing_points):
        # Section 3.8.1: the full GP's hyperparameters, inducing inputs optimised (Algorithm 5),
        # warm-started from the previous search's inducing inputs.
        model = gp.fit_sparse(
            model,
            sparse.inducing_points,
            rng=stream_rng(context.seed, Stream.SPARSE_FIT, search),
            init_inducing=None if inducing is None else np.asarray(inducing),
        )
    fit_seconds = time.perf_counter() - began
    on_event("gp_fit", {"search": search, "seconds": fit_seconds, "n": len(inputs)})

    dynamics = model.predictive()
    noise = measurement_variance(model, context.setup.propagated_dim)
    start_means, start_covs = context.start_components()

    def progress(iteration: int, value: float) -> None:
        on_event("policy_iteration", {"search": search, "iteration": iteration, "objective": value})

    restarts_rng = stream_rng(context.seed, Stream.POLICY_RESTARTS, search)
    restart_policies = tuple(context.initial_policy(restarts_rng) for _ in range(restarts))
    result = search_policy(
        context.setup,
        horizon,
        float(task.cost.exploration),
        policy,
        context.policy_config,
        dynamics,
        start_means,
        start_covs,
        max_iterations=task.optimizer.policy_iterations,
        restart_policies=restart_policies,
        fallback_policy=context.initial_policy(),
        measurement_var=noise,
        on_iteration=progress,
    )
    policy = result.policy

    began = time.perf_counter()
    prediction = context.predict(horizon, policy, dynamics, noise)
    predict_seconds = time.perf_counter() - began
    cost_mean = np.asarray(prediction.cost_mean)
    final_cost = float(cost_mean[-1])
    next_horizon = horizon
    if final_cost < task.horizon.grow_below and horizon < context.max_horizon:
        next_horizon = context.grown_horizon(horizon)

    summary = {
        "search": search,
        "n": len(inputs),
        "sparse": model.is_sparse,
        "horizon": horizon,
        "next_horizon": next_horizon,
        "objective": result.objective,
        "initial_objective": result.initial_objective,
        "predicted_V": float(cost_mean.sum()),
        "final_cost_mean": final_cost,
        "final_cost_std": float(np.sqrt(max(float(prediction.cost_var[-1]), 0.0))),
        "gp_fit_seconds": fit_seconds,
        "policy_search_seconds": result.seconds,
        "prediction_seconds": predict_seconds,
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "recovered": result.recovered,
        "restarts": restarts,
        "winner": result.winner,
    }
    run.write_group(
        f"searches/{search:03d}",
        {
            "summary": summary,
            "model": {**model.to_group(), "cold_refits": cold_refits},
            "policy": policy_to_group(policy),
            "prediction": {
                "state_mean": np.asarray(prediction.state_mean),
                "state_cov": np.asarray(prediction.state_cov),
                "cost_mean": cost_mean,
                "cost_var": np.asarray(prediction.cost_var),
            },
            "optimizer": {
                "objective": result.trace,
                "restart_objectives": result.restart_objectives,
                "message": result.message,
            },
        },
    )
    on_event("search_done", summary)
    return summary, policy, model, next_horizon
