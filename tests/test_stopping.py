"""The stopping rule (pilco_cli.learn.stopping): a run ends once the task is learned, judged from
the model's predictions and the trials' measured states only.

One cheap run serves the module: balancing the cart-pole from upright with a linear policy (up to
six searches of 1.5 s), which with seed 0 predicts success with negligible error bars and balances
in its first two trials. The rule's conditions are then checked one by one on its stored records,
changed where a condition must fail.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
from pathlib import Path

import pytest
from benchmark_script import benchmark_script
from test_learn import _cheap_task

from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.context import run_context
from pilco_cli.learn.stopping import (
    learned_search,
    prediction_succeeds,
    predicts_success,
    stopping_search,
)
from pilco_cli.spec import updated_task
from pilco_cli.store import RunDirectory

SEARCHES = 6


def _balance_task(path: Path, **changes) -> Path:
    settings = {
        "initial_state": {"mean": [0, 0, 0, math.pi], "covariance": {"diagonal": [1e-4] * 4}},
        "horizon": {"initial": 1.5, "max": 1.5},
        "policy": {"kind": "linear"},
        "random_rollouts": {"count": 2, "duration": 1.5},
        "optimizer": {"gp_iterations": 30, "policy_iterations": 20, "policy_restarts": 0},
        "stopping": {"successful_trials": 2},
    }
    return _cheap_task(path, searches=SEARCHES, **{**settings, **changes})


def _trained(base: Path, task: Path) -> tuple[Path, str]:
    """(run directory, the training log on stdout) of ``task`` trained under ``base``."""
    log = io.StringIO()
    with contextlib.redirect_stdout(log):
        assert main(["train", str(task), "--run-dir", str(base / "run")]) == 0
    (base / "run" / "run.lock").unlink(missing_ok=True)
    return base / "run", log.getvalue()


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> tuple[Path, str]:
    """(run directory, training log) of the balance task with ``successful_trials: 2``."""
    base = tmp_path_factory.mktemp("stopping")
    return _trained(base, _balance_task(base / "task.yaml"))


def test_the_run_stops_once_two_searches_in_a_row_are_learned(stopped) -> None:
    run_dir, log = stopped
    run = RunDirectory.open(run_dir)
    context = run_context(run)
    summaries, rollouts = run.search_summaries(), run.rollouts()
    assert 2 <= len(summaries) < SEARCHES
    last = len(summaries) - 1
    assert stopping_search(context, summaries, rollouts) == last
    # It stopped at the first search that satisfied the rule: not one search later.
    assert stopping_search(context, summaries[:-1], rollouts) is None
    for summary in summaries[-2:]:
        assert predicts_success(context.task, summary)
        assert summary.horizon == context.max_horizon
    assert len([r for r in rollouts if r.kind == "policy"]) == len(summaries)  # every trial ran
    assert f"up to search {last}, predicted success at the maximum horizon" in log
    run.close()


def test_a_resumed_stopped_run_adds_nothing_and_evaluate_reports_the_stop(
    stopped, tmp_path: Path, capsys
) -> None:
    import shutil

    run_dir = Path(shutil.copytree(stopped[0], tmp_path / "run"))
    (run_dir / "run.lock").unlink(missing_ok=True)
    before = len(RunDirectory.open(run_dir).search_summaries())
    assert main(["train", "--resume", str(run_dir)]) == 0
    assert len(RunDirectory.open(run_dir).search_summaries()) == before
    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--rollouts", "5"]) == 0
    summary = RunDirectory.open(run_dir).evaluation().summary
    assert summary["stopped_after_search"] == before - 1


def test_each_condition_of_the_rule_is_needed(stopped) -> None:
    run = RunDirectory.open(stopped[0])
    context = run_context(run)
    summaries, rollouts = run.search_summaries(), run.rollouts()
    last = len(summaries) - 1
    trial = {r.policy_search: i for i, r in enumerate(rollouts) if r.kind == "policy"}

    def rule(k: int | None, summaries=summaries, rollouts=rollouts) -> int | None:
        task = updated_task(context.task, {"stopping.successful_trials": k})
        return stopping_search(dataclasses.replace(context, task=task), summaries, rollouts)

    assert rule(None) is None  # off
    assert rule(len(summaries) + 1) is None  # not enough searches yet
    first_good = rule(1)
    assert first_good is not None and first_good >= last - 1

    def changed_trial(search: int, **fields) -> list:
        changed = list(rollouts)
        changed[trial[search]] = changed[trial[search]]._replace(**fields)
        return changed

    # An aborted trial, or one whose measured end lies off the target, breaks the streak.
    assert rule(2, rollouts=changed_trial(last, aborted=True)) is None
    observed = rollouts[trial[last]].observed.copy()
    observed[-1, 0] += 0.5  # the cart half a metre off: the tip is too
    assert rule(2, rollouts=changed_trial(last, observed=observed)) is None
    # ... but the true state is not what the rule looks at: a real system does not report it.
    states = rollouts[trial[last]].states.copy()
    states[-1, 0] += 0.5
    assert rule(2, rollouts=changed_trial(last, states=states)) == last
    # A search below the maximum horizon, or with a 2-sigma error bar over 0.05, breaks it too.
    short = [*summaries[:-1], summaries[-1]._replace(horizon=summaries[-1].horizon - 1)]
    assert rule(2, summaries=short) is None
    wide = [*summaries[:-1], summaries[-1]._replace(final_cost_std=0.03)]
    assert rule(2, summaries=wide) is None
    assert learned_search(context.task, wide) is None
    # ... unless the task's stopping.error_bar is wider (0.07 > 0.06 = 2 x 0.03).
    loose = updated_task(
        context.task, {"stopping.successful_trials": 2, "stopping.error_bar": 0.07}
    )
    loose_context = dataclasses.replace(context, task=loose)
    assert stopping_search(loose_context, wide, rollouts) == last
    assert learned_search(loose, wide) is not None
    assert not prediction_succeeds(loose, 0.01, 0.036)  # 2 sigma = 0.072 > 0.07
    assert prediction_succeeds(loose, 0.01, 0.034) and not prediction_succeeds(loose, 0.25, 0.0)
    run.close()


def test_a_rule_without_a_notion_of_success_is_refused(tmp_path: Path, capsys) -> None:
    task = _balance_task(tmp_path / "task.yaml")
    text = task.read_text().replace("success_distance: 0.03", "success_distance: null")
    task.write_text(text)
    assert main(["validate", str(task)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stopping.successful_trials" in err[0], err
    assert "set evaluation.success_distance" in err[0]


def test_the_offline_tool_reads_the_stop_and_its_success_off_a_finished_run(
    stopped, tmp_path: Path, capsys
) -> None:
    """benchmarks/stopping_offline.py on the stopped run, evaluated with its learning curve: the
    rule with k = 2 stops where the run stopped; k = 3 never does, and reports the whole run."""
    import shutil

    stop_figures = benchmark_script("stopping_offline").stop_figures

    run_dir = Path(shutil.copytree(stopped[0], tmp_path / "run"))
    assert main(["evaluate", str(run_dir), "--all-searches", "--rollouts", "6"]) == 0
    capsys.readouterr()
    with RunDirectory.open(run_dir) as run:
        curve, searches = run.evaluation_curve(), len(run.search_summaries())
        total = run.experience().total
    two, three = stop_figures(run_dir, [2, 3])
    assert two["stops_after_search"] == searches - 1 and three["stops_after_search"] is None
    assert two["interaction_s"] == three["interaction_s"] == total
    assert two["success"] == float(curve.success_rate[-1]) == three["final_success"]


@pytest.fixture(scope="module")
def held(tmp_path_factory) -> tuple[Path, str]:
    """(run directory, training log) of the balance task with ``successful_trials: 3`` and
    ``hold_policy``."""
    base = tmp_path_factory.mktemp("held")
    task = _balance_task(base / "task.yaml", stopping={"successful_trials": 3, "hold_policy": True})
    return _trained(base, task)


def test_a_held_policy_is_tested_by_the_trials_that_end_the_run(held) -> None:
    """After the first search that counts, the searches keep its policy (fit and predict, no
    optimisation) until three of its trials have succeeded: then the run stops."""
    import jax
    import numpy as np

    from pilco_cli.learn.stopping import holds_policy

    run_dir, log = held
    assert log.count("policy held for the stopping rule's count (no optimisation)") == 2
    with RunDirectory.open(run_dir) as run:
        context = run_context(run)
        records, rollouts = run.searches(), run.rollouts()
    summaries = [r.summary for r in records]
    last = len(summaries) - 1
    assert stopping_search(context, summaries, rollouts) == last < SEARCHES - 1
    first = last - 2  # the search that began the count of three
    assert not summaries[first].held and [s.held for s in summaries[first + 1 :]] == [True, True]
    for record in records[first + 1 :]:
        assert record.summary.iterations == 0 and record.summary.restarts == 0
        same = jax.tree_util.tree_map(np.array_equal, record.policy, records[first].policy)
        assert all(jax.tree_util.tree_leaves(same))
        assert predicts_success(context.task, record.summary)  # refit and predicted again
    # The hold follows the count: none before the first search that counts, none once a trial
    # of the held policy fails (an aborted one here).
    assert not holds_policy(context, summaries[:first], rollouts)
    assert holds_policy(context, summaries[: first + 1], rollouts)
    index = next(i for i, r in enumerate(rollouts) if r.policy_search == first + 1)
    failed = [*rollouts[:index], rollouts[index]._replace(aborted=True), *rollouts[index + 1 :]]
    assert not holds_policy(context, summaries[: first + 2], failed)
    off = dataclasses.replace(
        context, task=updated_task(context.task, {"stopping.hold_policy": False})
    )
    assert not holds_policy(off, summaries[: first + 1], rollouts)


def test_a_hold_without_the_rule_is_refused(tmp_path: Path, capsys) -> None:
    task = _balance_task(
        tmp_path / "task.yaml", stopping={"successful_trials": None, "hold_policy": True}
    )
    assert main(["validate", str(task)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "stopping.hold_policy" in err[0], err


def test_the_prediction_through_the_test_is_a_condition_when_asked_for(stopped) -> None:
    """stopping.predicted_through_test: a counted search's prediction over the test's duration
    must end in success too; a run that did not compute it (+inf) never satisfies it."""
    run = RunDirectory.open(stopped[0])
    context = run_context(run)
    summaries, rollouts = run.search_summaries(), run.rollouts()
    last = len(summaries) - 1
    task = updated_task(
        context.task, {"stopping.successful_trials": 2, "stopping.predicted_through_test": True}
    )
    on = dataclasses.replace(context, task=task)
    assert math.isinf(summaries[-1].test_cost_mean)  # the fixture's task does not ask for it
    assert stopping_search(on, summaries, rollouts) is None

    def with_test_cost(mean: float, std: float) -> list:
        return [s._replace(test_cost_mean=mean, test_cost_std=std) for s in summaries]

    assert stopping_search(on, with_test_cost(0.01, 0.001), rollouts) == last
    assert stopping_search(on, with_test_cost(0.5, 0.001), rollouts) is None  # drifted away
    assert stopping_search(on, with_test_cost(0.01, 0.2), rollouts) is None  # not certain
    run.close()


def test_the_loop_stores_the_prediction_through_the_test(tmp_path: Path) -> None:
    task = _balance_task(
        tmp_path / "task.yaml",
        stopping={"successful_trials": 2, "predicted_through_test": True},
        evaluation={
            "duration": 3.0,
            "rollouts": 10,
            "distance_bins": [0.03, 0.1, 0.6],
            "success_distance": 0.03,
            "failure_distance": 0.6,
        },
    )
    run_dir, _ = _trained(tmp_path, task)
    run = RunDirectory.open(run_dir)
    context = run_context(run)
    record = run.searches()[-1]
    dynamics, noise = context.propagation_model(record.model.build())
    steps = context.steps(context.task.evaluation.duration)
    assert steps > record.summary.horizon
    predicted = context.predict(steps, record.policy, dynamics, noise)
    assert record.summary.test_cost_mean == float(predicted.cost_mean[-1])
    assert record.summary.test_cost_std == math.sqrt(max(float(predicted.cost_var[-1]), 0.0))
    assert len(run.search_summaries()) < SEARCHES  # it balances through 3 s: the rule stopped
    run.close()


def test_the_prediction_through_the_test_needs_the_rule(tmp_path: Path, capsys) -> None:
    task = _balance_task(
        tmp_path / "task.yaml",
        stopping={"successful_trials": None, "predicted_through_test": True},
    )
    assert main(["validate", str(task)]) == EXIT_BAD_INPUT
    assert "stopping.predicted_through_test" in capsys.readouterr().err
