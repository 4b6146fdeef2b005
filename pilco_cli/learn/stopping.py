"""When is a task learned? The report's "learned after" test, and the stopping rule of a run.

Both judge only what a real system would give: the model's predictions and the trials' measured
states, never test rollouts.

- A search *predicts success* when its prediction at the end of its horizon has an expected cost
  below the task's ``horizon.grow_below`` and a 2-sigma error bar of at most its
  ``stopping.error_bar`` (0.05 by default; Fig. 3.16: "the error bars at the end of the
  trajectories are negligible").
- "Learned after" (:func:`learned_search`): the first search from which every search predicts
  success (the report's notion; reported by ``pilco evaluate``).
- The stopping rule (:func:`stopping_search`, the task's ``stopping.successful_trials`` = k): a
  run ends after the trial of search j when each of the searches j-k+1 .. j ran at the maximum
  horizon from the last start distribution (and with the start spread where the task's
  ``optimizer.start_spread_from`` is ``predicted_success``: a policy never trained on the widened
  start does not count), predicted success there (with ``stopping.predicted_through_test``
  also at the end of a prediction over the test's duration), and had a successful trial on the
  system. A trial succeeds when it was not aborted and, with an ``evaluation.success_distance``,
  its last measured state lies within it (:func:`pilco_cli.interaction.rollouts_succeeded`, the
  test rollouts' definition, applied to the measured state). The rule is a pure function of
  what the run stores, so a resumed run stops where an uninterrupted one does.
- With ``stopping.hold_policy`` (:func:`holds_policy`), the searches after the first one that
  counts keep its policy (refit and predict, no optimisation) while the count goes on: the k
  trials then test one policy from k start states. Without it each counted search has its own
  policy, and a search can trade a policy that works for one the model is wrong about.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pilco_cli.context import LearningContext
from pilco_cli.interaction import rollouts_succeeded
from pilco_cli.record import RolloutRecord, SearchSummary
from pilco_cli.spec import Task


def predicts_success(task: Task, summary: SearchSummary) -> bool:
    """Whether the search's prediction at its horizon is a success with a negligible error bar."""
    return prediction_succeeds(task, summary.final_cost_mean, summary.final_cost_std)


def prediction_succeeds(task: Task, final_cost_mean: float, final_cost_std: float) -> bool:
    """Whether a prediction whose cost at its horizon has this mean and standard deviation is a
    success with a negligible error bar (module docstring)."""
    return (
        float(final_cost_mean) < task.horizon.grow_below
        and 2.0 * float(final_cost_std) <= task.stopping.error_bar
    )


def learned_search(task: Task, summaries: Sequence[SearchSummary]) -> int | None:
    """The first policy search from which every search predicts success ("learned after"), or
    None."""
    for j in range(len(summaries)):
        if all(predicts_success(task, s) for s in summaries[j:]):
            return j
    return None


def trial_succeeded(context: LearningContext, trial: RolloutRecord) -> bool:
    """Whether a rollout on the system ended successful by its last measured state (module
    docstring); False for a task without a notion of success (no success distance, no abort)."""
    success = rollouts_succeeded(
        context, np.asarray(trial.observed[-1])[None], np.array([trial.aborted])
    )
    return bool(success is not None and success[0])


def stopping_search(
    context: LearningContext,
    summaries: Sequence[SearchSummary],
    rollouts: Sequence[RolloutRecord],
) -> int | None:
    """The search after whose trial the stopping rule ends the run (module docstring), the first
    one among ``summaries`` that satisfies it, or None: the rule is off, or not satisfied yet."""
    needed = context.task.stopping.successful_trials
    if needed is None:
        return None
    for summary, streak in zip(summaries, _streaks(context, summaries, rollouts), strict=True):
        if streak >= needed:
            return int(summary.search)
    return None


def holds_policy(
    context: LearningContext,
    summaries: Sequence[SearchSummary],
    rollouts: Sequence[RolloutRecord],
) -> bool:
    """Whether the next search keeps the last search's policy (``stopping.hold_policy``): the
    last search counts toward the rule, whose count is not complete."""
    if not context.task.stopping.hold_policy or not summaries:
        return False
    return _streaks(context, summaries, rollouts)[-1] >= 1


def _succeeds_through_test(task: Task, summary: SearchSummary) -> bool:
    """Whether the search's prediction over the test's duration ends in success
    (``stopping.predicted_through_test``; False where it was not computed: +inf)."""
    return prediction_succeeds(task, summary.test_cost_mean, summary.test_cost_std)


def _streaks(
    context: LearningContext,
    summaries: Sequence[SearchSummary],
    rollouts: Sequence[RolloutRecord],
) -> list[int]:
    """Per search: how many searches in a row up to it ran at the maximum horizon from the last
    start distribution (with the start spread, once ``optimizer.start_spread_from:
    predicted_success`` has switched it on), predicted success there and had a successful
    trial."""
    last_stage = len(context.task.initial_state.stages()) - 1
    through_test = context.task.stopping.predicted_through_test
    trials = {r.policy_search: r for r in rollouts if r.kind == "policy"}
    streaks, streak = [], 0
    for summary in summaries:
        trial = trials.get(int(summary.search))
        good = (
            trial is not None
            and int(summary.horizon) == context.max_horizon
            and int(summary.stage) == last_stage
            and bool(summary.spread)
            and (not through_test or _succeeds_through_test(context.task, summary))
            and predicts_success(context.task, summary)
            and trial_succeeded(context, trial)
        )
        streak = streak + 1 if good else 0
        streaks.append(streak)
    return streaks
