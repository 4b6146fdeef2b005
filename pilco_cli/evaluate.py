"""Algorithm 3 of the report: test a learned policy on many rollouts, and the report's table rows.

Rollouts start from x_0 ~ p(x_0), follow the chosen search's policy (fixed) on the simulated
system for the task's evaluation duration, with the task's measurement noise and hold, all in
one vectorised batch. The predicted cost distribution over the same duration comes from the same
search's dynamics model by moment matching.

Definitions used for the table rows (Tables 3.2-3.12):

- interaction time: the experience the tested policy was learned from, i.e. the total duration of
  the rollouts before its policy search (:class:`pilco_cli.record.Experience`); the total
  including the tested policy's own trial is reported as ``total_interaction_s``;
- success / failure: the tip distance d(x_T) at the end of a test rollout is at most the success
  distance / larger than the failure distance; an aborted rollout (e.g. a fallen unicycle) is a
  failure and not a success; a task without a success distance whose rollouts can be aborted
  counts every rollout that was not as a success (the unicycle, Table 3.12);
- V_empirical: the mean over the test rollouts of sum_t c(x_t), t = 0..T, with full cost 1 per
  step after an abort (saturating cost); V_predicted: sum_t E[c(x_t)] of the prediction;
- learned after (the report's notion, Fig. 3.16: "the error bars at the end of the trajectories
  are negligible and do not increase when the prediction horizon increases"): the first policy
  search j such that every search k >= j predicts, at the end of its horizon, a cost mean below
  the task's ``grow_below`` and a 2-sigma error bar of at most its ``stopping.error_bar``. It is
  reported as the interaction time of the data that search was trained on and the number of
  trials in it (random ones included, as footnote 29 counts them);
- first trial from which every trial succeeds: the first learning rollout from which all later
  learning rollouts succeed by their true final state (the test rollouts' definition above),
  given as its rollout index;
- stopped after: the search after whose trial the task's stopping rule ended the run
  (:mod:`pilco_cli.learn.stopping`), or None.

Searches and rollouts are numbered as their groups in ``run.h5``: from 0 (``searches/000`` is
search 0, the first policy search). ``--json`` prints :data:`JSON_KEYS`, floats rounded to
:data:`JSON_DIGITS` significant digits; the stored summary keeps every digit.

The learning curve (:func:`evaluate_all_searches`, ``pilco evaluate --all-searches``) tests the
policy of every search the same way, on the same test rollouts (the same seed: the same start
states and noise for every search, common random numbers), and records per search the interaction
time its policy learned from, the success and failure rates and V (:class:`LearningCurve`); the
last search's evaluation is the one stored as ``/evaluation/``.

An evaluation simulates all its test rollouts at once, so their number is bounded as
``evaluation.rollouts`` in a task file is (:mod:`pilco_cli.spec.limits`): at most
``MAX_TEST_ROLLOUTS``, and rollouts x steps at most ``MAX_TEST_SAMPLES`` (about 2 GB of states,
actions and costs for the unicycle). ``--rollouts`` is held to the same bounds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pilco_cli.context import LearningContext, Stream, build_context, run_context, stream_rng
from pilco_cli.errors import PilcoUserError
from pilco_cli.interaction import (
    incurred_distance_and_cost,
    interact,
    policy_controller,
    rollouts_succeeded,
    success_and_failure,
)
from pilco_cli.learn.stopping import learned_search, stopping_search
from pilco_cli.record import CURVE_ARRAYS, EvaluationRecord, LearningCurve
from pilco_cli.spec import task_on_changed_system
from pilco_cli.spec.limits import (
    LIMITS_DOC,
    MAX_TEST_ROLLOUTS,
    MAX_TEST_SAMPLES,
    most_test_rollouts,
)
from pilco_cli.store import RunDirectory

JSON_DIGITS = 6
JSON_KEYS = (
    "search",
    "rollouts",
    "interaction_time_s",
    "learned_after_s",
    "learned_after_trials",
    "success_rate",
    "failure_rate",
    "V_predicted",
    "V_empirical",
)


def _search_index(run: RunDirectory, search: int | None) -> int:
    done = run.search_indices()
    if not done:
        raise PilcoUserError(
            "the run has no completed policy search",
            where=str(run.path),
            fix="train it first with `pilco train`",
        )
    if search is None:
        return done[-1]
    if search not in done:
        raise PilcoUserError(
            f"policy search {search} does not exist (searches 0..{len(done) - 1})",
            where=str(run.path),
            fix=f"pass --search 0..{len(done) - 1}",
        )
    return search


def rollout_count(requested: int | None, default: int, steps: int) -> int:
    """The number of test rollouts, ``requested`` (``--rollouts``) or the task's ``default``,
    refused outside 1..MAX_TEST_ROLLOUTS or above MAX_TEST_SAMPLES steps in all."""
    name = "--rollouts" if requested is not None else "evaluation.rollouts"
    count = int(default if requested is None else requested)
    most = most_test_rollouts(steps)
    if not 1 <= count <= MAX_TEST_ROLLOUTS:
        raise PilcoUserError(
            f"{count} is outside 1..{MAX_TEST_ROLLOUTS:,} (the limit of an evaluation)",
            where=name,
            fix=f"pass 1..{most:,}; {LIMITS_DOC}",
        )
    if count > most:
        raise PilcoUserError(
            f"{count:,} rollouts of {steps:,} steps are more than {MAX_TEST_SAMPLES:,} steps, the "
            "most an evaluation simulates at once",
            where=name,
            fix=f"pass 1..{most:,} for this task's evaluation duration; {LIMITS_DOC}",
        )
    return count


def json_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The keys of ``--json`` (:data:`JSON_KEYS`), floats rounded to JSON_DIGITS digits."""
    return {
        key: float(f"{value:.{JSON_DIGITS}g}") if isinstance(value, float) else value
        for key, value in ((key, summary[key]) for key in JSON_KEYS)
    }


def json_curve(curve: LearningCurve) -> dict[str, Any]:
    """The ``curve`` key of ``--json --all-searches``: a list per array of the curve (one entry
    per search; floats rounded to JSON_DIGITS digits, NaN, a missing success rate, as null), and
    its ``rollouts`` and ``test_seed``."""

    def rounded(value: int | float) -> int | float | None:
        if isinstance(value, float):
            return None if np.isnan(value) else float(f"{value:.{JSON_DIGITS}g}")
        return value

    lists = {name: [rounded(v) for v in getattr(curve, name).tolist()] for name in CURVE_ARRAYS}
    return {**lists, "rollouts": curve.rollouts, "test_seed": curve.test_seed}


def learning_statistics(context: LearningContext, run: RunDirectory, search: int) -> dict[str, Any]:
    """Interaction time, 'learned after' and the first always-successful trial (module doc) for
    the policy of search ``search``."""
    rollouts = run.rollouts()
    experience = run.experience()
    summaries = run.search_summaries()
    learned = learned_search(context.task, summaries)
    learned_after_s = learned_after_trials = None
    if learned is not None:
        learned_after_trials = experience.trials_before(learned)
        learned_after_s = experience.before(learned)

    first_successful = None
    trials_succeeded = rollouts_succeeded(
        context,
        np.stack([r.states[-1] for r in rollouts]),
        np.array([r.aborted for r in rollouts]),
    )
    if trials_succeeded is not None:
        for index in range(len(rollouts)):
            if trials_succeeded[index:].all() and rollouts[index].kind == "policy":
                first_successful = index  # the rollout's index, as /rollouts/NNN
                break
    return {
        "interaction_time_s": experience.before(search),
        "total_interaction_s": experience.total,
        "learned_after_s": learned_after_s,
        "learned_after_trials": learned_after_trials,
        "learned_after_search": learned,
        "all_trials_successful_from": first_successful,
        "stopped_after_search": stopping_search(context, summaries, rollouts),
        "trials": len(rollouts),
    }


def parse_system_changes(assignments: Sequence[str]) -> dict[str, float]:
    """``--system NAME=VALUE`` options as {name: value}: each name once, each value a finite
    number (whether the name is a parameter of the system is the task's to say)."""
    changes: dict[str, float] = {}
    for text in assignments:
        name, equals, value = (part.strip() for part in text.partition("="))
        if not equals or not name.isidentifier():
            raise PilcoUserError(
                f"'{text}' is not NAME=VALUE", where="--system", fix="pass e.g. --system m2=0.55"
            )
        if name in changes:
            raise PilcoUserError(f"'{name}' is changed twice", where="--system", fix="name it once")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not math.isfinite(number):
            raise PilcoUserError(
                f"'{value}' is not a finite number", where=f"--system {name}", fix="e.g. 0.55"
            )
        changes[name] = number
    return changes


def evaluate_run(
    run: RunDirectory,
    *,
    rollouts: int | None = None,
    seed: int | None = None,
    search: int | None = None,
    on_rollouts: Callable[[int, int], None] | None = None,
    start: str | None = None,
    system_changes: Mapping[str, float] | None = None,
) -> EvaluationRecord:
    """Algorithm 3 on a run: R test rollouts of the chosen search's policy, and the prediction,
    from p(x_0) or from the continuation stage named ``start`` (both rollouts and prediction);
    ``on_rollouts(done, R)`` follows the rollouts of a system that runs them a group at a time
    (a Gymnasium environment, a rig).

    With ``system_changes`` (physical parameter -> value) the rollouts run on a system that
    differs from the one the policy was learned on (a robustness test: model mismatch); their
    distance, cost and success are measured on it, while the prediction stays the model's, of
    the system it learned."""
    context = run_context(run)
    tested_on = context
    if system_changes:
        changed = task_on_changed_system(context.task, system_changes, where="--system")
        tested_on = build_context(changed, seed=context.seed)
    if start is not None:
        context = context.at_stage(context.stage_index(start))
        tested_on = tested_on.at_stage(tested_on.stage_index(start))
    task = context.task
    index = _search_index(run, search)
    steps = context.steps(task.evaluation.duration)
    count = rollout_count(rollouts, task.evaluation.rollouts, steps)
    tested = run.search(index)
    rng = stream_rng(context.seed if seed is None else seed, Stream.EVALUATION)
    controller = policy_controller(context, tested.policy)
    result = interact(tested_on, controller, steps, rng, count, on_rollouts)
    states = np.asarray(result.states)
    distance, cost = incurred_distance_and_cost(tested_on, result)

    model = tested.model.build()
    prediction = context.predict(steps, tested.policy, *context.propagation_model(model))
    cost_mean = np.asarray(prediction.cost_mean)
    cost_var = np.asarray(prediction.cost_var)

    aborted = np.asarray(result.aborted, dtype=bool)
    final = distance[np.arange(count), np.asarray(result.length)]
    success, failure = success_and_failure(task.evaluation, aborted, final)
    summary = {
        "rollouts": count,
        "search": index,
        **learning_statistics(context, run, index),
        "success_rate": None if success is None else float(np.mean(success)),
        "failure_rate": float(np.mean(failure)),
        "V_predicted": float(cost_mean.sum()),
        "V_empirical": float(cost.sum(axis=1).mean()),
        "evaluation_duration_s": float(steps * context.dt),
        "start": "task" if start is None else start,
    }
    if system_changes:
        summary["system_changes"] = {name: float(v) for name, v in system_changes.items()}
    return EvaluationRecord(
        states=states,
        actions=np.asarray(result.actions),
        distance=distance,
        cost=cost,
        aborted=aborted,
        predicted_cost_mean=cost_mean,
        predicted_cost_var=cost_var,
        summary=summary,
    )


def learning_curve(summaries: list[dict[str, Any]], test_seed: int) -> LearningCurve:
    """The learning curve of the evaluations whose summaries are ``summaries`` (one per search,
    in order, all on the same ``test_seed``'s rollouts): a missing success rate becomes NaN."""

    def column(key: str) -> np.ndarray:
        values = [np.nan if summary[key] is None else summary[key] for summary in summaries]
        return np.asarray(values, dtype=np.float64)

    return LearningCurve(
        search=np.asarray([summary["search"] for summary in summaries], dtype=np.int64),
        interaction_s=column("interaction_time_s"),
        success_rate=column("success_rate"),
        failure_rate=column("failure_rate"),
        V_empirical=column("V_empirical"),
        V_predicted=column("V_predicted"),
        rollouts=int(summaries[-1]["rollouts"]),
        test_seed=int(test_seed),
    ).checked()


def evaluate_all_searches(
    run: RunDirectory,
    rollouts: int | None = None,
    seed: int | None = None,
    on_search: Callable[[int, int, dict[str, Any]], None] | None = None,
    on_rollouts: Callable[[int, int], None] | None = None,
) -> tuple[EvaluationRecord, LearningCurve]:
    """Algorithm 3 for the policy of every completed search, each on the same ``rollouts`` test
    rollouts (default: the task's) drawn with ``seed`` (default: the run's): the last search's
    evaluation, exactly as :func:`evaluate_run` of that search gives it, and the learning curve.

    ``on_search(done, total, summary)`` is called after each search with the count of searches
    evaluated so far, their total and the evaluation's summary (the table rows);
    ``on_rollouts`` is :func:`evaluate_run`'s, for each search.
    """
    searches = run.search_indices()
    if not searches:
        _search_index(run, None)  # refuses a run without a completed search
    test_seed = int(run.attributes()["seed"]) if seed is None else int(seed)
    summaries = []
    for done, index in enumerate(searches, start=1):
        evaluation = evaluate_run(
            run, rollouts=rollouts, seed=test_seed, search=index, on_rollouts=on_rollouts
        )
        summaries.append(evaluation.summary)
        if on_search is not None:
            on_search(done, len(searches), evaluation.summary)
    return evaluation, learning_curve(summaries, test_seed)
