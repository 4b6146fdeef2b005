"""Algorithm 3 of the report: test a learned policy on many rollouts, and the report's table rows.

Rollouts start from x_0 ~ p(x_0), follow the chosen search's policy (fixed) on the simulated
system for the task's evaluation duration, with the task's measurement noise and hold, all in
one vectorised batch. The predicted cost distribution over the same duration comes from the same
search's dynamics model by moment matching.

Definitions used for the table rows (Tables 3.2-3.12):

- interaction time: the experience the tested policy was learned from, i.e. the total duration of
  the rollouts before its policy search (the report's accounting: Fig. 3.16(f), "a policy based
  on 46.1 s experience" after 12 policy searches, is Table 3.2's interaction time of 46.1 s); the
  total including the tested policy's own trial is reported as ``total_interaction_s``;
- success / failure: the tip distance d(x_T) at the end of a test rollout is at most the success
  distance / larger than the failure distance; an aborted rollout (e.g. a fallen unicycle) is a
  failure and not a success; a task without a success distance whose rollouts can be aborted
  counts every rollout that was not as a success (the unicycle, Table 3.12);
- V_empirical: the mean over the test rollouts of sum_t c(x_t), t = 0..T, with full cost 1 per
  step after an abort (saturating cost); V_predicted: sum_t E[c(x_t)] of the prediction;
- learned after (the report's notion, Fig. 3.16: "the error bars at the end of the trajectories
  are negligible and do not increase when the prediction horizon increases"): the first policy
  search j such that every search k >= j predicts, at the end of its horizon, a cost mean below
  the task's ``grow_below`` and a 2-sigma error bar of at most ``NEGLIGIBLE_ERROR_BAR``. It is
  reported as the interaction time of the data that search was trained on and the number of
  trials in it (random ones included, as footnote 29 counts them);
- first trial from which every trial succeeds: the first learning rollout from which all later
  learning rollouts end within the success distance.
"""

from __future__ import annotations

import json
from typing import Any, NamedTuple

import numpy as np

from pilco_cli import gp
from pilco_cli.errors import PilcoUserError
from pilco_cli.learn.context import LearningContext, Stream, build_context, stream_rng
from pilco_cli.learn.data import measurement_variance
from pilco_cli.learn.loop import interact, make_controller, rollout_cost
from pilco_cli.policies import policy_from_group
from pilco_cli.spec import parse_task
from pilco_cli.store import RunDirectory

NEGLIGIBLE_ERROR_BAR = 0.05
JSON_KEYS = (
    "rollouts",
    "interaction_time_s",
    "learned_after_s",
    "learned_after_trials",
    "success_rate",
    "failure_rate",
    "V_predicted",
    "V_empirical",
)


class EvaluationResult(NamedTuple):
    """The stored datasets of ``/evaluation/`` and the table rows."""

    states: np.ndarray  # (R, steps+1, D)
    actions: np.ndarray  # (R, steps, F)
    distance: np.ndarray  # (R, steps+1)
    cost: np.ndarray  # (R, steps+1)
    aborted: np.ndarray  # (R,)
    predicted_cost_mean: np.ndarray  # (steps+1,)
    predicted_cost_var: np.ndarray  # (steps+1,)
    summary: dict[str, Any]


def run_context(run: RunDirectory, seed: int | None = None) -> LearningContext:
    """The learning context of a run, from its stored task and seed."""
    task = parse_task(run.task_yaml(), source=str(run.path / "task.yaml"))
    stored_seed = int(run.attributes()["seed"])
    return build_context(task, seed=stored_seed if seed is None else seed)


def _search_name(run: RunDirectory, search: int | None) -> str:
    names = run.group_names("searches")
    if not names:
        raise PilcoUserError(
            "the run has no completed policy search",
            where=str(run.path),
            fix="train it first with `pilco train`",
        )
    if search is None:
        return names[-1]
    if search < 0 or f"{search:03d}" not in names:
        raise PilcoUserError(
            f"policy search {search} does not exist (searches 0..{len(names) - 1})",
            where=str(run.path),
            fix="pass --search with an existing index",
        )
    return f"{search:03d}"


def learning_statistics(context: LearningContext, run: RunDirectory, search: int) -> dict[str, Any]:
    """Interaction time, 'learned after' and the first always-successful trial (module doc) for
    the policy of search ``search``."""
    rollouts = run.rollouts()
    durations = np.array([len(r.actions) * r.dt for r in rollouts])
    before = np.array([r.kind == "random" or r.policy_search < search for r in rollouts])
    interaction = float(durations[before].sum())
    summaries = [
        run.read_group(f"searches/{name}")["summary"] for name in run.group_names("searches")
    ]
    random_count = sum(1 for r in rollouts if r.kind == "random")

    learned_search = None
    for j in range(len(summaries)):
        good = all(
            float(s["final_cost_mean"]) < context.task.horizon.grow_below
            and 2.0 * float(s["final_cost_std"]) <= NEGLIGIBLE_ERROR_BAR
            for s in summaries[j:]
        )
        if good:
            learned_search = j
            break
    learned_after_s = learned_after_trials = None
    if learned_search is not None:
        trials = random_count + learned_search
        learned_after_trials = int(trials)
        learned_after_s = float(durations[:trials].sum())

    success_distance = context.task.evaluation.success_distance
    first_successful = None
    if success_distance is not None:
        ends = []
        for r in rollouts:
            final = context.system.tip_distance(r.states[-1], context.params)
            ends.append((not r.aborted) and float(final) <= success_distance)
        for index in range(len(ends)):
            if all(ends[index:]) and rollouts[index].kind == "policy":
                first_successful = index + 1  # trials are counted from 1
                break
    return {
        "interaction_time_s": interaction,
        "total_interaction_s": float(durations.sum()),
        "learned_after_s": learned_after_s,
        "learned_after_trials": learned_after_trials,
        "learned_after_search": learned_search,
        "all_trials_successful_from": first_successful,
        "trials": len(rollouts),
    }


def incurred_distance_and_cost(context: LearningContext, result) -> tuple[np.ndarray, np.ndarray]:
    """Tip distance (R, T+1) and immediate cost (R, T+1) of simulated rollouts (a
    :func:`pilco_cli.systems.integrate.simulate` result): after an abort the distance is NaN and
    the cost is 1, the saturating cost's maximum (module docstring)."""
    states = np.asarray(result.states)
    count, length = states.shape[:2]
    valid = np.arange(length)[None, :] <= np.asarray(result.length)[:, None]
    distance = np.full((count, length), np.nan)
    cost = np.ones((count, length))
    flat_states = np.where(valid[..., None], states, 0.0).reshape(-1, states.shape[-1])
    distance_all = context.system.tip_distance(flat_states, context.params).reshape(count, -1)
    cost_all = rollout_cost(context, flat_states).reshape(count, -1)
    distance[valid] = distance_all[valid]
    cost[valid] = cost_all[valid]
    return distance, cost


def success_and_failure(
    aborted: np.ndarray,
    final_distance: np.ndarray,
    success_distance: float | None,
    failure_distance: float | None,
    aborts: bool,
) -> tuple[np.ndarray | None, np.ndarray]:
    """Per test rollout: success and failure (module docstring).

    With a success distance, success is "not aborted and d(x_T) <= success distance"; without
    one, a task whose rollouts can be aborted counts the rollouts that were not as successes
    (Table 3.12: the unicycle "stabilised for 30 s" against "fall-over"), and any other task has
    no success rate (None). Failure is "aborted or d(x_T) > failure distance".
    """
    aborted = np.asarray(aborted, dtype=bool)
    final_distance = np.asarray(final_distance, dtype=float)
    if success_distance:
        success = (~aborted) & (final_distance <= success_distance)
    elif aborts:
        success = ~aborted
    else:
        success = None
    failure = aborted | (final_distance > failure_distance) if failure_distance else aborted
    return success, failure


def evaluate_run(
    run: RunDirectory,
    *,
    rollouts: int | None = None,
    seed: int | None = None,
    search: int | None = None,
) -> EvaluationResult:
    """Algorithm 3 on a run: R test rollouts of the chosen search's policy, and the prediction."""
    context = run_context(run)
    task = context.task
    name = _search_name(run, search)
    group = run.read_group(f"searches/{name}")
    policy = policy_from_group(group["policy"])
    count = int(task.evaluation.rollouts if rollouts is None else rollouts)
    if count < 1:
        raise PilcoUserError(f"--rollouts {count} is not positive", fix="pass at least 1")
    steps = context.steps(task.evaluation.duration)
    rng = stream_rng(context.seed if seed is None else seed, Stream.EVALUATION)
    result = interact(context, make_controller(context, policy), steps, rng, count)
    states = np.asarray(result.states)
    distance, cost = incurred_distance_and_cost(context, result)

    model = gp.model_from_group(group["model"])
    prediction = context.predict(
        steps,
        policy,
        model.predictive(),
        measurement_variance(model, context.setup.propagated_dim),
    )
    cost_mean = np.asarray(prediction.cost_mean)
    cost_var = np.asarray(prediction.cost_var)

    aborted = np.asarray(result.aborted, dtype=bool)
    final = distance[np.arange(count), np.asarray(result.length)]
    ev = task.evaluation
    success, failure = success_and_failure(
        aborted, final, ev.success_distance, ev.failure_distance, bool(ev.abort)
    )
    summary = {
        "rollouts": count,
        "search": int(name),
        **learning_statistics(context, run, int(name)),
        "success_rate": None if success is None else float(np.mean(success)),
        "failure_rate": float(np.mean(failure)),
        "V_predicted": float(cost_mean.sum()),
        "V_empirical": float(cost.sum(axis=1).mean()),
        "evaluation_duration_s": float(steps * context.dt),
    }
    return EvaluationResult(
        states=states,
        actions=np.asarray(result.actions),
        distance=distance,
        cost=cost,
        aborted=aborted,
        predicted_cost_mean=cost_mean,
        predicted_cost_var=cost_var,
        summary=summary,
    )


def store_evaluation(run: RunDirectory, result: EvaluationResult) -> None:
    """Write ``/evaluation/`` (replacing an earlier evaluation) in one atomic step."""
    run.write_group(
        "evaluation",
        {
            "states": result.states,
            "actions": result.actions,
            "distance": result.distance,
            "cost": result.cost,
            "aborted": result.aborted,
            "predicted_cost_mean": result.predicted_cost_mean,
            "predicted_cost_var": result.predicted_cost_var,
            "summary_json": json.dumps(result.summary),
        },
    )
