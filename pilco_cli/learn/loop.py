"""Algorithm 2 of the report: random rollouts, then PS times (fit, search, grow T, interact).

Each step is written to the run directory as soon as it completes, so a run can be resumed from
its last completed step (``resume``) with the same results as an uninterrupted run:

1. ``/rollouts/000 .. J-1``: the random rollouts (uniform actions in [-u_max, u_max]).
2. For search j = 0 .. PS-1 (fewer where the task's stopping rule ends the run):
   ``/searches/j`` (the model, the policy, the prediction, the
   optimiser's trace, timings, the horizon), then ``/rollouts/J+j``: the policy applied to the
   system for the (possibly grown) horizon.

A search whose group exists but whose rollout does not is completed by applying its stored policy.
The random draws of every step come from streams indexed by the step (see :mod:`pilco_cli.context`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from pilco_cli import gp
from pilco_cli.context import LearningContext, Stream, stream_rng
from pilco_cli.interaction import (
    interact,
    policy_controller,
    random_controller,
    rollout_cost,
    rollout_record,
)
from pilco_cli.learn.data import training_set
from pilco_cli.learn.policy_search import SearchResult, search_policy
from pilco_cli.learn.stopping import holds_policy, prediction_succeeds, stopping_search
from pilco_cli.pegasus import Scenarios, draw_scenarios, target_noise_variance
from pilco_cli.propagate import objective_from_prediction
from pilco_cli.record import (
    OptimizerTrace,
    Prediction,
    RolloutRecord,
    SearchRecord,
    SearchSummary,
    StoredModel,
)
from pilco_cli.spec import Task
from pilco_cli.store import RunDirectory

Event = Callable[[str, dict[str, Any]], None]


def _quiet(kind: str, data: dict[str, Any]) -> None:
    return None


class WarmStart(NamedTuple):
    """What a policy search takes over from the one before it (or from the task, for the first)."""

    policy: Any
    horizon: int  # steps
    hyperparameters: Any  # of the previous dynamics GP, or None
    inducing_inputs: np.ndarray | None  # of the previous sparse GP, or None
    stage: int = 0  # the start distribution (LearningContext.at_stage) of the next search
    spread: bool = True  # whether the next search optimises on p(x_0) widened by start_spread

    @classmethod
    def initial(cls, context: LearningContext) -> WarmStart:
        spread = context.task.optimizer.start_spread_from == "first_search"
        return cls(context.initial_policy(), context.initial_horizon, None, None, 0, spread)

    @classmethod
    def after(cls, search: SearchRecord) -> WarmStart:
        model = search.model
        return cls(
            search.policy,
            int(search.summary.next_horizon),
            model.hyperparameters,
            model.inducing_inputs,
            int(search.summary.next_stage),
            bool(search.summary.spread),
        )


def collect_random_rollouts(
    context: LearningContext,
    run: RunDirectory,
    *,
    count: int | None = None,
    on_event: Event = _quiet,
) -> list[RolloutRecord]:
    """Store the random rollouts (Algorithm 2, line 3) the run does not have yet; returns all.

    ``count`` defaults to the task's J; rollout j draws from the random-rollout stream j.
    """
    task = context.task
    context = context.at_stage(0)  # a continuation's random rollouts start from its first stage
    count = task.random_rollouts.count if count is None else int(count)
    random_done = sum(1 for r in run.rollouts() if r.kind == "random")
    steps = context.steps(task.random_rollouts.duration)
    for index in range(random_done, count):
        rng = stream_rng(context.seed, Stream.RANDOM_ROLLOUT, index)
        result = interact(context, random_controller(context, rng), steps, rng)
        run.append_rollout(rollout_record(context, result, -1))
        on_event(
            "random_rollout",
            {
                "index": index,
                "steps": int(result.length[0]),
                "interaction_s": run.experience().total,
            },
        )
    return [r for r in run.rollouts() if r.kind == "random"]


def train(
    context: LearningContext, run: RunDirectory, *, on_event: Event = _quiet
) -> list[SearchSummary]:
    """Run (or resume) Algorithm 2 in ``run``; returns the summary of every policy search.

    The run ends after ``policy_searches`` searches, or earlier where the task's stopping rule
    says the task is learned (:mod:`pilco_cli.learn.stopping`; event ``stopped``)."""
    task = context.task
    collect_random_rollouts(context, run, on_event=on_event)

    done = run.search_indices()
    summaries = run.search_summaries()
    warm = WarmStart.initial(context.at_stage(0))
    if done:
        last = run.search(done[-1])
        warm = WarmStart.after(last)
        policy_rollouts = sum(1 for r in run.rollouts() if r.kind == "policy")
        if policy_rollouts < len(done):
            trial_context = context.at_stage(int(last.summary.stage))
            _apply_policy(trial_context, run, warm.policy, len(done) - 1, warm.horizon, on_event)

    for search in range(len(done), task.policy_searches):
        rollouts = run.rollouts()
        stopped = stopping_search(context, summaries, rollouts)
        if stopped is not None:
            on_event(
                "stopped",
                {
                    "search": stopped,
                    "successful_trials": task.stopping.successful_trials,
                    "interaction_s": run.experience().total,
                },
            )
            break
        hold = holds_policy(context, summaries, rollouts)
        restarts = 0 if hold else restarts_for_next_search(summaries, task)
        stage_context = context.at_stage(warm.stage)
        record, model = _one_search(stage_context, run, search, warm, restarts, on_event, hold)
        warm = WarmStart(
            record.policy,
            record.summary.next_horizon,
            model.hyperparameters,
            model.inducing_inputs,
            record.summary.next_stage,
            record.summary.spread,
        )
        summaries.append(record.summary)
        _apply_policy(stage_context, run, warm.policy, search, warm.horizon, on_event)
    return summaries


def restarts_for_next_search(summaries: list[SearchSummary], task: Task) -> int:
    """How many fresh restarts the next policy search runs besides its warm start.

    Fresh restarts guard against a search stuck far from the target. Once the previous search
    predicted success at its horizon, the warm start is better than any fresh start could become
    in one search, so they are skipped (saving a core); with ``optimizer.restart_patience`` = k
    they also stop once the warm start (winner 0) has won the last k searches, each of those
    searches having kept the policy a search without restarts would have found.
    """
    optimizer = task.optimizer
    if summaries and _restarts_done(task, summaries[-1]):
        return 0
    patience = optimizer.restart_patience
    if patience is not None and len(summaries) >= patience:
        if all(int(summary.winner) == 0 for summary in summaries[-patience:]):
            return 0
    return optimizer.policy_restarts


def _restarts_done(task: Task, summary: SearchSummary) -> bool:
    """Whether ``summary``'s prediction ends the fresh restarts (``optimizer.restarts_until``)."""
    if task.optimizer.restarts_until == "predicted_success":
        return prediction_succeeds(task, summary.final_cost_mean, summary.final_cost_std)
    return float(summary.final_cost_mean) < task.horizon.grow_below


def _apply_policy(context, run, policy, search: int, horizon: int, on_event: Event) -> None:
    """Algorithm 2, line 11: the trial of search ``search``'s policy, stored as the next rollout."""
    began = time.perf_counter()
    rng = stream_rng(context.seed, Stream.POLICY_ROLLOUT, search)
    result = interact(context, policy_controller(context, policy), horizon, rng)
    index = run.append_rollout(rollout_record(context, result, search))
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
            "interaction_s": run.experience().total,
        },
    )


def _one_search(
    context: LearningContext,
    run: RunDirectory,
    search: int,
    warm: WarmStart,
    restarts: int,
    on_event: Event,
    hold: bool = False,
) -> tuple[SearchRecord, Any]:
    """Algorithm 2, lines 5-9 for search ``search``: fit, search, predict, grow T; store it all.
    With ``hold`` (:func:`pilco_cli.learn.stopping.holds_policy`) the search keeps the warm
    start's policy: fit and predict, no optimisation; its objective is the single-Gaussian
    prediction's V (3.25). Before ``optimizer.start_spread_from: predicted_success`` is met, the
    search optimises on p(x_0) itself, and once its policy predicts success at the maximum
    horizon it continues from that policy with the spread (:func:`_widen`).

    Returns the stored record and the fitted dynamics model.
    """
    rollouts = run.rollouts()
    inputs, targets = training_set(
        [(r.observed, r.actions) for r in rollouts],
        context.learned_indices,
        context.angle_indices,
        context.first_order_hold,
    )
    on_event("search_start", {"search": search, "n": len(inputs), "horizon": warm.horizon})
    began = time.perf_counter()
    model, cold_refits = _fit_dynamics(context, search, inputs, targets, warm)
    fit_seconds = time.perf_counter() - began
    on_event("gp_fit", {"search": search, "seconds": fit_seconds, "n": len(inputs)})

    dynamics, noise = context.propagation_model(model)
    result, spread = None, warm.spread
    if not hold:
        pegasus = _pegasus_inputs(context, search, warm.horizon, model, spread)
        visited = (
            np.concatenate([np.asarray(r.observed) for r in rollouts])
            if restarts and context.task.optimizer.restart_centres == "visited"
            else None
        )
        result = _search_policy(
            context, search, warm, restarts, dynamics, noise, on_event, pegasus, spread, visited
        )
    policy = warm.policy if result is None else result.policy
    began = time.perf_counter()
    predicted = context.predict(warm.horizon, policy, dynamics, noise)
    predict_seconds = time.perf_counter() - began
    if result is not None and not spread and _spread_due(context, warm.horizon, predicted):
        result, widened_prediction, seconds = _widen(
            context, search, warm, result, predicted, model, dynamics, noise, on_event
        )
        policy = result.policy
        if widened_prediction is not None:
            predicted, predict_seconds, spread = widened_prediction, seconds, True
    prediction = Prediction.of(predicted)
    test_cost = _test_cost(context, policy, dynamics, noise)
    if result is None:
        exploration = float(context.task.cost.exploration)
        result = _held(policy, float(objective_from_prediction(predicted, exploration)))

    final_mean, final_std = _final_cost(prediction)
    summary = SearchSummary(
        search=search,
        n=len(inputs),
        sparse=model.is_sparse,
        horizon=warm.horizon,
        next_horizon=_next_horizon(context, warm.horizon, final_mean),
        stage=warm.stage,
        next_stage=_next_stage(context, warm.stage, final_mean),
        objective=result.objective,
        initial_objective=result.initial_objective,
        predicted_V=float(prediction.cost_mean.sum()),
        final_cost_mean=final_mean,
        final_cost_std=final_std,
        gp_fit_seconds=fit_seconds,
        policy_search_seconds=result.seconds,
        prediction_seconds=predict_seconds,
        iterations=result.iterations,
        evaluations=result.evaluations,
        recovered=result.recovered,
        restarts=restarts,
        winner=result.winner,
        held=hold,
        spread=spread,
        test_cost_mean=test_cost[0],
        test_cost_std=test_cost[1],
    )
    record = SearchRecord(
        summary=summary,
        model=StoredModel.of(model, cold_refits),
        policy=result.policy,
        prediction=prediction,
        optimizer=OptimizerTrace(result.trace, result.restart_objectives, result.message),
    )
    run.write_search(record)
    on_event("search_done", summary._asdict())
    return record, model


def _held(policy: Any, objective: float) -> SearchResult:
    """The outcome of a search that keeps ``policy`` (no optimisation)."""
    return SearchResult(
        policy=policy,
        objective=objective,
        initial_objective=objective,
        trace=np.zeros(0),
        iterations=0,
        evaluations=0,
        restart_objectives=np.asarray([objective]),
        winner=0,
        recovered="",
        message="held: the stopping rule counts this policy's trials",
        seconds=0.0,
    )


def _test_cost(
    context: LearningContext, policy: Any, dynamics: Any, noise: np.ndarray
) -> tuple[float, float]:
    """Mean and standard deviation of the cost at the end of ``policy``'s prediction over the
    test's duration (``stopping.predicted_through_test``, read by the stopping rule); +inf where
    the task does not ask for it."""
    if not context.task.stopping.predicted_through_test:
        return float("inf"), float("inf")
    steps = context.steps(context.task.evaluation.duration)
    return _final_cost(context.predict(steps, policy, dynamics, noise))


def _final_cost(predicted: Any) -> tuple[float, float]:
    """Mean and standard deviation of the cost at the end of a prediction (its variance clipped
    at 0 against rounding)."""
    return float(predicted.cost_mean[-1]), float(np.sqrt(max(float(predicted.cost_var[-1]), 0.0)))


def _spread_due(context: LearningContext, horizon: int, predicted: Any) -> bool:
    """Whether a search's policy, optimised on p(x_0) itself, switches the start spread on: its
    prediction succeeds (:func:`pilco_cli.learn.stopping.prediction_succeeds`) at the maximum
    horizon."""
    return horizon == context.max_horizon and prediction_succeeds(
        context.task, *_final_cost(predicted)
    )


def _widen(
    context: LearningContext,
    search: int,
    warm: WarmStart,
    first: SearchResult,
    first_prediction: Any,
    model: Any,
    dynamics: Any,
    noise: np.ndarray,
    on_event: Event,
) -> tuple[SearchResult, Any, float]:
    """``optimizer.start_spread_from: predicted_success``, in the search whose policy ``first``,
    optimised on p(x_0), predicts success at the maximum horizon (``first_prediction``): continue
    from that policy on p(x_0) widened by ``optimizer.start_spread``. The continuation is kept
    when its policy still predicts success on p(x_0), and the spread is then on for every later
    search; otherwise the search keeps ``first``'s policy and the next search tries again (a
    policy in a narrow basin can lose the swing-up while the optimiser adapts it to the wider
    start).

    Returns the search's outcome (:func:`_continued`), the kept continuation's prediction (None:
    dropped) and the seconds of that prediction."""
    on_event(
        "start_spread",
        {
            "search": search,
            "final_cost_mean": float(first_prediction.cost_mean[-1]),
            "start_spread": float(context.task.optimizer.start_spread),
        },
    )
    pegasus = _pegasus_inputs(context, search, warm.horizon, model, True)
    warm = warm._replace(policy=first.policy)
    widened = _search_policy(context, search, warm, 0, dynamics, noise, on_event, pegasus, True)
    began = time.perf_counter()
    predicted = context.predict(warm.horizon, widened.policy, dynamics, noise)
    seconds = time.perf_counter() - began
    kept = _spread_due(context, warm.horizon, predicted)
    on_event(
        "start_spread_done",
        {"search": search, "kept": kept, "final_cost_mean": float(predicted.cost_mean[-1])},
    )
    return _continued(first, widened, kept), predicted if kept else None, seconds


def _continued(first: SearchResult, widened: SearchResult, kept: bool) -> SearchResult:
    """One search's outcome from its optimisation on p(x_0) followed by the optimisation on the
    widened start from the policy found. Kept: the second's policy and objective (V on the
    widened start), both traces one after the other. Dropped: the first's policy, objective and
    trace. Either way the iterations, evaluations and time of both are added."""
    final = widened if kept else first
    trace = [first.trace, widened.trace] if kept else [first.trace]
    if kept:
        note = f"continued on the widened start after {first.iterations} iterations on p(x_0)"
    else:
        note = (
            f"its continuation on the widened start ({widened.iterations} iterations) was "
            "dropped: that policy does not predict success on p(x_0)"
        )
    return SearchResult(
        policy=final.policy,
        objective=final.objective,
        initial_objective=first.initial_objective,
        trace=np.concatenate([np.asarray(part) for part in trace]),
        iterations=first.iterations + widened.iterations,
        evaluations=first.evaluations + widened.evaluations,
        restart_objectives=first.restart_objectives,
        winner=first.winner,
        recovered=" ".join(text for text in (first.recovered, widened.recovered) if text),
        message=f"{final.message} ({note})",
        seconds=first.seconds + widened.seconds,
    )


def _fit_dynamics(
    context: LearningContext, search: int, inputs: np.ndarray, targets: np.ndarray, warm: WarmStart
) -> tuple[Any, np.ndarray]:
    """Algorithm 2, line 5: the dynamics GP on all transitions so far, warm-started from the
    previous search's hyperparameters; FITC sparse above the task's threshold (section 3.8.1).

    Returns the model and the outputs whose fit was redone from a cold start.
    """
    task = context.task
    model = gp.fit(
        inputs,
        targets,
        seed=int(stream_rng(context.seed, Stream.GP_FIT, search).integers(2**31)),
        init=warm.hyperparameters,
        **task.model.fit_options(),
        max_iterations=task.optimizer.gp_iterations,
    )
    cold_refits = np.asarray(model.fit_info.cold_refits, dtype=np.int64)
    sparse, inducing = task.model.sparse, warm.inducing_inputs
    if len(inputs) > max(sparse.threshold, sparse.inducing_points):
        # Section 3.8.1: the full GP's hyperparameters, inducing inputs optimised (Algorithm 5),
        # warm-started from the previous search's inducing inputs.
        model = gp.fit_sparse(
            model,
            sparse.inducing_points,
            rng=stream_rng(context.seed, Stream.SPARSE_FIT, search),
            init_inducing=None if inducing is None else np.asarray(inducing),
            max_iterations=sparse.location_iterations,
        )
    return model, cold_refits


def _search_policy(
    context: LearningContext,
    search: int,
    warm: WarmStart,
    restarts: int,
    dynamics,
    noise: np.ndarray,
    on_event: Event,
    pegasus: dict[str, Any],
    spread: bool,
    visited_states: np.ndarray | None = None,
) -> SearchResult:
    """Algorithm 2, lines 6-8: minimise V (3.25) over the policy parameters from the warm start
    and ``restarts`` fresh initial policies, under the fitted dynamics; ``pegasus``: the
    scenarios and noise variance of :func:`_pegasus_inputs` (empty: moment matching); on
    p(x_0) widened by ``optimizer.start_spread`` where ``spread``; ``visited_states`` (N, D):
    the measured states of every rollout so far, given where ``optimizer.restart_centres`` is
    ``visited``: the restarts' centres (None: footnote 20's)."""
    task = context.task

    def progress(iteration: int, value: float) -> None:
        on_event("policy_iteration", {"search": search, "iteration": iteration, "objective": value})

    restarts_rng = stream_rng(context.seed, Stream.POLICY_RESTARTS, search)
    restart_policies = tuple(
        context.initial_policy(restarts_rng, centres_from=visited_states) for _ in range(restarts)
    )
    start_means, start_covs = context.search_start_components(spread)
    return search_policy(
        context.setup,
        warm.horizon,
        float(task.cost.exploration),
        warm.policy,
        context.policy_config,
        dynamics,
        start_means,
        start_covs,
        max_iterations=task.optimizer.policy_iterations,
        restart_policies=restart_policies,
        fallback_policy=context.initial_policy(),
        measurement_var=noise,
        on_iteration=progress,
        **pegasus,
    )


def _pegasus_inputs(
    context: LearningContext, search: int, horizon: int, model, spread: bool
) -> dict[str, Any]:
    """What the PEGASUS objective of search ``search`` needs (Algorithm 4), when the task's
    ``propagation.method`` is ``pegasus``: its scenarios over ``horizon`` steps, drawn from p(s_0)
    (the single Gaussian, widened by ``optimizer.start_spread`` where ``spread``:
    ``optimizer.start_split`` is moment matching's) with the run's scenario stream of this
    search, the same for every iteration and restart of the search; and the GP's noise variance
    of its targets. Empty for moment matching."""
    propagation = context.task.propagation
    if propagation.method != "pegasus":
        return {}
    scenarios = search_scenarios(context, search, horizon, spread, propagation.scenarios)
    return {"scenarios": scenarios, "noise_variance": target_noise_variance(model)}


def search_scenarios(
    context: LearningContext, search: int, horizon: int, spread: bool, count: int
) -> Scenarios:
    """The ``count`` PEGASUS scenarios of search ``search`` (Algorithm 4) over ``horizon`` steps:
    drawn from p(s_0) (widened by ``optimizer.start_spread`` where ``spread``) with the run's
    scenario stream of that search, so that a diagnostic draws what the run drew."""
    return draw_scenarios(
        stream_rng(context.seed, Stream.PEGASUS_SCENARIOS, search),
        context.initial_mean,
        context.search_initial_cov(spread),
        count,
        horizon,
        context.setup.state_dim,
    )


def _next_stage(context: LearningContext, stage: int, final_cost: float) -> int:
    """The report's continuation (section 3.7.1): once a search predicts success (the test of
    :func:`_next_horizon`, the report's task_learned heuristic, footnote 30), the next search
    starts from the next, broader start distribution, warm-started by this search's policy."""
    last = len(context.task.initial_state.stages()) - 1
    if final_cost < context.task.horizon.grow_below and stage < last:
        return stage + 1
    return stage


def _next_horizon(context: LearningContext, horizon: int, final_cost: float) -> int:
    """Algorithm 2, line 9: T grows once the predicted cost at the horizon is below the task's
    ``grow_below``, up to the maximum horizon."""
    if final_cost < context.task.horizon.grow_below and horizon < context.max_horizon:
        return context.grown_horizon(horizon)
    return horizon
