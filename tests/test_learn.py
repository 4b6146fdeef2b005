"""The learning loop (Algorithm 2) end to end on a cheap cart-pole configuration.

These tests make no claim about learning quality (the benchmarks do): they check that every
artefact is stored, that an interrupted run resumes to exactly the results of an uninterrupted
one, that SIGINT leaves a resumable run (exit 130), and that evaluate and report run on it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from pilco_cli.cli import main
from pilco_cli.store import RunDirectory

ROOT = Path(__file__).resolve().parents[1]


def _cheap_task(path: Path, searches: int = 2, **changes) -> Path:
    data = yaml.safe_load((ROOT / "tasks" / "cartpole.yaml").read_text())
    data.update(
        name="cartpole-cheap",
        horizon={"initial": 0.8, "max": 1.2},
        policy={"kind": "rbf", "basis_functions": 8},
        random_rollouts={"count": 1, "duration": 1.0},
        policy_searches=searches,
        optimizer={"gp_iterations": 30, "policy_iterations": 6, "policy_restarts": 1},
    )
    data["evaluation"].update(rollouts=30, duration=1.2)
    data.update(changes)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _arrays(tree, prefix=""):
    for key, value in sorted(tree.items()):
        if isinstance(value, dict):
            yield from _arrays(value, f"{prefix}{key}/")
        elif not key.endswith("seconds"):
            yield f"{prefix}{key}", value


def _learning_content(run_path: Path) -> dict:
    """Everything a run learned, without wall times."""
    run = RunDirectory.open(run_path)
    content = {}
    for rollout in run.rollouts():
        for field in ("states", "observed", "actions"):
            content[f"rollouts/{rollout.index}/{field}"] = getattr(rollout, field)
    for name in run.files.group_names("searches"):
        group = run.files.read_group(f"searches/{name}")
        for key, value in _arrays(group):
            if "seconds" not in key:
                content[f"searches/{name}/{key}"] = value
    run.close()
    return content


@pytest.fixture(scope="module")
def trained(cheap_trained_run, tmp_path_factory) -> Path:
    """A copy of the session's cheap run (conftest.py): ``_cheap_task()`` trained."""
    return Path(shutil.copytree(cheap_trained_run[1], tmp_path_factory.mktemp("learn") / "run"))


@pytest.mark.slow
def test_training_stores_every_artefact(trained: Path) -> None:
    run = RunDirectory.open(trained)
    rollouts = run.rollouts()
    assert [r.kind for r in rollouts] == ["random", "policy", "policy"]
    assert [r.policy_search for r in rollouts] == [-1, 0, 1]
    assert run.search_indices() == [0, 1]
    for record in run.searches():
        horizon = record.summary.horizon
        assert record.prediction.state_mean.shape == (horizon + 1, 4)
        assert record.prediction.state_cov.shape == (horizon + 1, 4, 4)
        assert record.prediction.cost_mean.shape == (horizon + 1,)
        assert record.prediction.cost_var.shape == (horizon + 1,)
        n = record.summary.n
        assert record.model.group["inputs"].shape == (n, 6)  # [x, dx, dtheta, sin, cos] + u
        assert record.model.group["targets"].shape == (n, 4)
        assert record.policy.centres.shape == (8, 5)
        assert len(record.optimizer.objective) >= 1
        assert record.summary.gp_fit_seconds > 0
    # The interaction time before each search: the random rollout (1 s), then each trial.
    experience = run.experience()
    assert [experience.before(j) for j in range(3)] == pytest.approx([1.0, 1.8, 2.6])
    assert experience.total == pytest.approx(2.6) and experience.trials_before(1) == 2
    run.close()


@pytest.mark.slow
def test_resume_after_interruption_gives_identical_results(trained: Path, tmp_path: Path) -> None:
    from pilco_cli.context import run_context
    from pilco_cli.learn.loop import train

    task = _cheap_task(tmp_path / "task.yaml")
    assert main(["simulate", str(task), "--run-dir", str(tmp_path / "run")]) == 0
    run = RunDirectory.open(tmp_path / "run", write=True)
    context = run_context(run)

    def interrupt_after_first_search(kind: str, data: dict) -> None:
        if kind == "search_done":
            raise KeyboardInterrupt  # between storing search 0 and applying its policy

    with pytest.raises(KeyboardInterrupt):
        train(context, run, on_event=interrupt_after_first_search)
    run.close()
    assert RunDirectory.open(tmp_path / "run").search_indices() == [0]

    assert main(["train", "--resume", str(tmp_path / "run")]) == 0
    resumed, reference = _learning_content(tmp_path / "run"), _learning_content(trained)
    assert resumed.keys() == reference.keys()
    for key, value in reference.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(resumed[key], value, err_msg=key)
        else:
            assert resumed[key] == value, key


def test_a_sigterm_while_the_run_is_opened_stops_with_exit_130(
    trained: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    import pilco_cli.cli as cli

    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    before = _learning_content(copy)
    opened = cli._open_run

    def open_and_be_terminated(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # delivered while `train` holds its handler
        return opened(*args, **kwargs)

    monkeypatch.setattr(cli, "_open_run", open_and_be_terminated)
    assert main(["train", "--resume", str(copy)]) == 130
    assert "interrupted: everything completed is stored" in capsys.readouterr().err
    after = _learning_content(copy)
    assert before.keys() == after.keys()
    assert all(np.array_equal(before[key], after[key]) for key in before)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


@pytest.mark.slow
def test_sigint_leaves_a_resumable_run(tmp_path: Path) -> None:
    task = _cheap_task(tmp_path / "task.yaml", searches=3)
    run_dir = tmp_path / "run"
    process = subprocess.Popen(
        [sys.executable, "-m", "pilco_cli.cli", "train", str(task), "--run-dir", str(run_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
        env={**os.environ, "COLUMNS": "120"},
    )
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        if (run_dir / "run.h5").exists():
            with RunDirectory.open(run_dir) as run:
                if run.search_indices():
                    break
        if process.poll() is not None:
            pytest.fail(f"train ended early: {process.communicate()}")
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=240)
    assert process.returncode == 130, stderr.decode()
    assert b"Traceback" not in stderr
    with RunDirectory.open(run_dir) as run:
        done = run.search_indices()
        assert 1 <= len(done) <= 3
    assert main(["train", "--resume", str(run_dir)]) == 0
    with RunDirectory.open(run_dir) as run:
        assert run.search_indices() == [0, 1, 2]
        assert [r.kind for r in run.rollouts()].count("policy") == 3


def test_an_interrupt_lost_in_a_finaliser_still_stops_training(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    """SIGINT whose KeyboardInterrupt is swallowed (as in a gc callback) stops at the next event."""
    import gc

    import pilco_cli.learn.loop as loop

    events_after_interrupt: list[str] = []
    unraisable: list[object] = []

    def raise_in_gc_callback(phase: str, info: dict) -> None:
        if phase == "start":
            gc.callbacks.remove(raise_in_gc_callback)
            signal.raise_signal(signal.SIGINT)

    def training_that_loses_the_interrupt(context, run, *, on_event) -> None:
        gc.callbacks.append(raise_in_gc_callback)
        gc.collect()
        for index in range(3):
            events_after_interrupt.append(f"rollout {index}")
            on_event("random_rollout", {"index": index, "steps": 10})

    monkeypatch.setattr(loop, "train", training_that_loses_the_interrupt)
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    task = _cheap_task(tmp_path / "task.yaml")
    assert main(["train", str(task), "--run-dir", str(tmp_path / "run")]) == 130
    assert events_after_interrupt == ["rollout 0"]
    assert unraisable == []
    assert sys.unraisablehook == unraisable.append
    assert "interrupted" in capsys.readouterr().err


@pytest.mark.slow
def test_evaluate_and_report_run_on_a_trained_run(trained: Path, capsys) -> None:
    assert main(["evaluate", str(trained), "--json", "--rollouts", "25", "--seed", "3"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {
        "search",
        "rollouts",
        "interaction_time_s",
        "learned_after_s",
        "learned_after_trials",
        "success_rate",
        "failure_rate",
        "V_predicted",
        "V_empirical",
    }
    assert result["rollouts"] == 25 and result["search"] == 1
    # The tested policy (search 1, the last) learned from the random rollout and search 0's trial.
    assert result["interaction_time_s"] == pytest.approx(1.0 + 0.8)
    assert 0.0 <= result["success_rate"] <= 1.0 and 0.0 <= result["failure_rate"] <= 1.0
    with RunDirectory.open(trained) as run:
        evaluation = run.evaluation()
    steps = 12
    assert evaluation.states.shape == (25, steps + 1, 4)
    assert evaluation.actions.shape == (25, steps, 1)
    assert evaluation.distance.shape == (25, steps + 1)
    assert evaluation.cost.shape == (25, steps + 1)
    assert np.all((evaluation.cost >= 0) & (evaluation.cost <= 1))
    # The hanging-down start is 2 l = 1.2 m from the upright target.
    assert np.all(evaluation.distance[:, 0] > 1.0)
    assert evaluation.summary["search"] == 1 and evaluation.summary["rollouts"] == 25

    out = trained / "figures"
    assert main(["report", str(trained), "--out", str(out)]) == 0
    for name in ("distance_histogram.png", "cost_quantiles.png", "learning_progress.png"):
        assert (out / name).stat().st_size > 10_000
    assert "success rate" in (out / "summary.md").read_text()


def test_evaluate_on_a_missing_run_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    assert main(["evaluate", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing" in err[0]


@pytest.mark.slow
@pytest.mark.parametrize("location_iterations", [None, 0])
def test_above_the_threshold_the_dynamics_model_is_sparse(
    tmp_path: Path, capsys, location_iterations: int | None
) -> None:
    model = {"sparse": {"inducing_points": 12, "threshold": 15}}
    if location_iterations is not None:
        model["sparse"]["location_iterations"] = location_iterations
    task = _cheap_task(tmp_path / "task.yaml", searches=3, model=model)
    assert main(["train", str(task), "--run-dir", str(tmp_path / "run")]) == 0
    with RunDirectory.open(tmp_path / "run") as run:
        first, second, third = run.searches()
    assert first.summary.n == 10 and not first.summary.sparse
    assert first.model.inducing_inputs is None
    for record in (second, third):  # 18 and 26 points: FITC with 12 inducing inputs
        assert record.summary.sparse
        assert record.model.inducing_inputs.shape == (12, 6)
        assert np.all(np.isfinite(record.prediction.cost_mean))
        inputs = np.asarray(record.model.build().inputs)
        nearest = np.linalg.norm(record.model.inducing_inputs[:, None] - inputs[None], axis=-1).min(
            axis=1
        )
        # without location iterations the inducing inputs stay training inputs (the swaps')
        assert np.all(nearest == 0.0) == (location_iterations == 0)
    capsys.readouterr()  # the training display
    assert main(["evaluate", str(tmp_path / "run"), "--json", "--rollouts", "10"]) == 0
    assert json.loads(capsys.readouterr().out)["rollouts"] == 10


def test_success_and_failure_of_test_rollouts() -> None:
    from pilco_cli.interaction import success_and_failure
    from pilco_cli.spec import EvaluationSpec

    def evaluation(**fields) -> EvaluationSpec:
        return EvaluationSpec(duration=1.0, distance_bins=[0.1], **fields)

    aborted = np.array([False, False, False, True])
    final = np.array([0.01, 0.08, 0.9, 0.01])
    limits = {"success_distance": 0.06, "failure_distance": 0.6, "abort": {"theta": 1.0}}
    success, failure = success_and_failure(evaluation(**limits), aborted, final)
    assert success.tolist() == [True, False, False, False]  # an aborted rollout never succeeds
    assert failure.tolist() == [False, False, True, True]
    # The unicycle (Table 3.12): no success distance, rollouts end early when it falls over.
    success, failure = success_and_failure(evaluation(abort={"theta": 1.0}), aborted, final)
    assert success.tolist() == [True, True, True, False]
    assert failure.tolist() == [False, False, False, True]
    # Neither a success distance nor aborts: no success rate to report.
    assert not evaluation(failure_distance=0.6).defines_success
    success, _ = success_and_failure(evaluation(failure_distance=0.6), aborted, final)
    assert success is None


@pytest.mark.parametrize("centre_variance", [None, 0.1])
def test_initial_rbf_centres_follow_the_tasks_centre_variance(centre_variance) -> None:
    """Unset, the centres are drawn from the policy input's distribution under p(x0) (cos of a
    hanging link barely varies); set, from N(that mean, v I) (footnote 20 of section 3.7)."""
    from pilco_cli.context import build_context
    from pilco_cli.spec import load_task, task_from_data

    data = load_task(ROOT / "tasks" / "cartdouble.yaml").model_dump(mode="json")
    data["policy"].update(centre_variance=centre_variance)
    task = task_from_data(data)
    # 20,000 centres as a statistical sample: past the task-file limit, so set without validation.
    many = task.policy.model_copy(update={"basis_functions": 20_000})
    context = build_context(task.model_copy(update={"policy": many}))
    # Policy input order: x, dx, dtheta2, dtheta3, sin theta2, sin theta3, cos theta2, cos theta3.
    centres = np.asarray(context.initial_policy().centres)
    np.testing.assert_allclose(centres.mean(axis=0), [0, 0, 0, 0, 0, 0, -1, -1], atol=0.01)
    expected_cov = np.diag([0.01] * 6 + [5e-5] * 2) if centre_variance is None else 0.1 * np.eye(8)
    np.testing.assert_allclose(np.cov(centres.T), expected_cov, atol=0.004)


@pytest.mark.parametrize("patience", [None, 1, 2, 3])
def test_fresh_restarts_stop_after_a_predicted_success_or_patience_warm_wins(
    tmp_path: Path, patience
) -> None:
    from pilco_cli.learn.loop import restarts_for_next_search
    from pilco_cli.record import SearchSummary
    from pilco_cli.spec import load_task

    optimizer = {"policy_iterations": 6, "policy_restarts": 3, "restart_patience": patience}
    task = load_task(_cheap_task(tmp_path / "task.yaml", optimizer=optimizer))
    grow_below = task.horizon.grow_below

    def summaries(*winners, final=0.9):
        blank = dict.fromkeys(SearchSummary._fields, 0)
        return [SearchSummary(**blank | {"winner": w, "final_cost_mean": final}) for w in winners]

    assert restarts_for_next_search([], task) == 3
    assert restarts_for_next_search(summaries(0, 0, 0, 0, final=0.5 * grow_below), task) == 0
    for history in [(1,), (0,), (2, 0), (0, 0), (1, 0, 0), (0, 0, 0), (0, 3, 0, 0, 0)]:
        trailing_warm_wins = len(history) - max(
            (i + 1 for i, w in enumerate(history) if w != 0), default=0
        )
        stopped = patience is not None and trailing_warm_wins >= patience
        assert restarts_for_next_search(summaries(*history), task) == (0 if stopped else 3)


@pytest.mark.parametrize("until", ["cost_below", "predicted_success"])
def test_restarts_until_a_low_cost_or_a_predicted_success(tmp_path: Path, until) -> None:
    """optimizer.restarts_until: a low expected cost at the horizon with a wide error bar (a
    policy passing the target at T) ends the restarts only under 'cost_below'."""
    from pilco_cli.learn.loop import restarts_for_next_search
    from pilco_cli.record import SearchSummary
    from pilco_cli.spec import load_task

    optimizer = {"policy_iterations": 6, "policy_restarts": 2, "restarts_until": until}
    task = load_task(_cheap_task(tmp_path / "task.yaml", optimizer=optimizer))
    blank = dict.fromkeys(SearchSummary._fields, 0)
    low_mean = 0.5 * task.horizon.grow_below
    wide = task.stopping.error_bar  # 2 sigma = twice the bar
    narrow = 0.25 * task.stopping.error_bar
    spinning = SearchSummary(**blank | {"final_cost_mean": low_mean, "final_cost_std": wide})
    settled = SearchSummary(**blank | {"final_cost_mean": low_mean, "final_cost_std": narrow})
    assert restarts_for_next_search([spinning], task) == (0 if until == "cost_below" else 2)
    assert restarts_for_next_search([settled], task) == 0


def test_restart_centres_from_visited_states(tmp_path: Path) -> None:
    """optimizer.restart_centres: visited: the centres are policy inputs of measured states
    (angles as sin and cos), drawn from them; pseudo-targets and length-scales as footnote 20's."""
    from pilco_cli.context import build_context
    from pilco_cli.learn.data import policy_features
    from pilco_cli.spec import load_task

    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    context = build_context(task)
    rng = np.random.default_rng(0)
    visited = rng.normal(size=(500, 4)) * [1.0, 2.0, 5.0, 3.0]
    visited[7] = np.nan  # an aborted rollout's missing state is skipped
    policy = context.initial_policy(np.random.default_rng(1), centres_from=visited)
    reference = context.initial_policy(np.random.default_rng(1))
    features = policy_features(visited[np.isfinite(visited).all(axis=1)], context.angle_indices)
    centres = np.asarray(policy.centres)
    assert centres.shape == np.asarray(reference.centres).shape == (100, 5)
    # every centre is one of the visited states' policy inputs, and 100 distinct ones
    distances = np.abs(centres[:, None, :] - features[None]).max(axis=2)
    assert np.all(distances.min(axis=1) == 0.0)
    assert len({tuple(row) for row in centres}) == 100
    np.testing.assert_array_equal(policy.pseudo_targets, reference.pseudo_targets)
    np.testing.assert_array_equal(policy.log_lengthscales, reference.log_lengthscales)
    # far from the footnote's centres, which sit at the hanging start
    assert np.abs(centres[:, 0]).mean() > 0.5 > np.abs(np.asarray(reference.centres)[:, 0]).mean()
