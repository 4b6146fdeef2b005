"""The continuation of start distributions (section 3.7.1, position-independent controller):
learning moves from stage to stage after a predicted success, each search and trial from its
stage's p(x0), resumable, and the test rollouts from the task's p(x0) or a named stage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from benchmark_script import benchmark_script
from test_learn import _cheap_task

from pilco_cli.cli import main
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import load_task
from pilco_cli.store import RunDirectory

ROOT = Path(__file__).resolve().parent.parent
FAR, NEAR = 2.0, -1.0  # cart positions of the two stages' means: far apart, narrow


def _staged_task(path: Path, searches: int = 3) -> Path:
    """The cheap cart-pole with two stages before p(x0); grow_below 1 makes every search a
    predicted success, so the stage moves on after every search."""
    tiny = {"diagonal": [1e-6, 1e-6, 1e-6, 1e-6]}
    return _cheap_task(
        path,
        searches,
        initial_state={
            "mean": [0.0, 0.0, 0.0, 0.0],
            "covariance": {"diagonal": [1e-6, 1e-6, 1e-6, 1e-6]},
            "continuation": [
                {"name": "far", "mean": [FAR, 0.0, 0.0, 0.0], "covariance": tiny},
                {"name": "near", "mean": [NEAR, 0.0, 0.0, 0.0], "covariance": tiny},
            ],
        },
        horizon={"initial": 0.8, "max": 1.2, "grow_below": 1.0},
    )


@pytest.fixture(scope="module")
def staged(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("continuation")
    task = _staged_task(base / "task.yaml")
    assert main(["train", str(task), "--run-dir", str(base / "run")]) == 0
    return task, base / "run"


def test_each_search_and_trial_starts_from_its_stage(staged) -> None:
    _, run_path = staged
    with RunDirectory.open(run_path) as run:
        summaries = run.search_summaries()
        rollouts = run.rollouts()
        predictions = [run.search(index).prediction for index in run.search_indices()]
    assert [(s.stage, s.next_stage) for s in summaries] == [(0, 1), (1, 2), (2, 2)]
    random = [r for r in rollouts if r.kind == "random"]
    trials = {r.policy_search: r for r in rollouts if r.kind == "policy"}
    assert random[0].states[0, 0] == pytest.approx(FAR, abs=0.01)
    expected_start = {0: FAR, 1: NEAR, 2: 0.0}
    for search, x0 in expected_start.items():
        assert trials[search].states[0, 0] == pytest.approx(x0, abs=0.01)
        assert predictions[search].state_mean[0, 0] == pytest.approx(x0, abs=1e-12)


def test_a_resumed_continuation_learns_the_same(staged, tmp_path: Path) -> None:
    """Interrupted after storing search 1 (stage 1, next stage 2) and before its trial: the
    resumed run takes the stage from the stored search and ends as the uninterrupted one."""
    from test_learn import _learning_content

    from pilco_cli.context import run_context
    from pilco_cli.learn.loop import train

    _, reference = staged
    task = _staged_task(tmp_path / "task.yaml")
    assert main(["simulate", str(task), "--run-dir", str(tmp_path / "run")]) == 0
    run = RunDirectory.open(tmp_path / "run", write=True)
    context = run_context(run)

    def interrupt_after_second_search(kind: str, data: dict) -> None:
        if kind == "search_done" and data["search"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(context, run, on_event=interrupt_after_second_search)
    run.close()
    assert main(["train", "--resume", str(tmp_path / "run")]) == 0
    resumed, expected = _learning_content(tmp_path / "run"), _learning_content(reference)
    assert resumed.keys() == expected.keys()
    for key, value in expected.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(resumed[key], value, err_msg=key)
        else:
            assert resumed[key] == value, key


def test_evaluation_tests_from_the_task_or_a_named_stage(staged, capsys) -> None:
    _, run_path = staged
    capsys.readouterr()
    assert main(["evaluate", str(run_path), "--rollouts", "5", "--start", "far", "--json"]) == 0
    far = json.loads(capsys.readouterr().out)
    assert far["start"] == "far"
    assert main(["evaluate", str(run_path), "--rollouts", "5", "--json"]) == 0
    task_start = json.loads(capsys.readouterr().out)
    assert "start" not in task_start  # the keys of an ordinary evaluation
    with RunDirectory.open(run_path) as run:
        evaluation = run.evaluation()
    assert np.all(np.abs(evaluation.states[:, 0, 0]) < 0.01)  # the stored one: p(x0)
    assert main(["evaluate", str(run_path), "--start", "nowhere"]) == 2
    error = capsys.readouterr().err
    assert "nowhere" in error and "far, near, task" in error and "\n" == error[-1]


def test_without_a_continuation_every_search_is_at_the_task_start(tmp_path: Path) -> None:
    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    ((name, mean, cov),) = task.initial_state.stages()
    assert name == "task"
    np.testing.assert_array_equal(mean, task.initial_state.mean)
    np.testing.assert_array_equal(cov, task.initial_state.covariance_matrix())


@pytest.mark.parametrize(
    "continuation, message",
    [
        ([{"name": "task", "covariance": {"diagonal": [1.0] * 4}}], "'task' is reserved"),
        (
            [{"name": "a", "covariance": {"diagonal": [1.0] * 4}}] * 2,
            "'a' is used twice",
        ),
        ([{"name": "a", "covariance": {"diagonal": [1.0] * 3}}], "has 3 rows"),
        ([{"name": "a", "mean": [0.0], "covariance": {"diagonal": [1.0] * 4}}], "has 1 entries"),
        ([{"name": "a b", "covariance": {"diagonal": [1.0] * 4}}], "continuation.0.name"),
    ],
)
def test_a_bad_stage_is_one_line(tmp_path: Path, continuation, message: str) -> None:
    path = _cheap_task(
        tmp_path / "t.yaml",
        initial_state={
            "mean": [0.0] * 4,
            "covariance": {"diagonal": [0.01] * 4},
            "continuation": continuation,
        },
    )
    with pytest.raises(PilcoUserError) as caught:
        load_task(path)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_report_predicts_from_a_chosen_start_beside_the_system(staged, tmp_path: Path) -> None:
    """Figure 3.20: the prediction starts at the given state with the narrowest stage's
    covariance, the system's rollouts start there too, and a bad start is one line."""
    from pilco_cli.context import run_context
    from pilco_cli.prediction_figure import prediction_from

    _, run_path = staged
    assert main(["evaluate", str(run_path), "--rollouts", "5"]) == 0
    out = tmp_path / "report"
    assert main(["report", str(run_path), "--out", str(out), "--predict-from", "1.5,0,0,0"]) == 0
    assert (out / "prediction_from_start.png").stat().st_size > 0
    assert "Prediction from x0 = [1.5,0,0,0]" in (out / "summary.md").read_text()
    with RunDirectory.open(run_path) as run:
        context = run_context(run)
        result = prediction_from(context, run, 2, np.array([1.5, 0.0, 0.0, 0.0]), 0)
    assert result["mean"][0] == pytest.approx([1.5, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(result["std"][0], 1e-3, rtol=1e-9)  # the stage 'far': 1e-6
    assert np.all(np.abs(result["true"][:, 0, 0] - 1.5) < 0.01)
    assert np.all((0 <= result["inside"]) & (result["inside"] <= 1))
    for bad in ("1,2", "a,b,c,d", "1,2,3,nan"):
        assert (
            main(["report", str(run_path), "--out", str(tmp_path / bad), "--predict-from", bad])
            == 2
        )


def test_no_continuation_where_the_environment_draws_its_own_starts(tmp_path: Path) -> None:
    pytest.importorskip("gymnasium")
    path = tmp_path / "env.yaml"
    path.write_text(
        f"extends: {ROOT / 'tasks' / 'gym-pendulum.yaml'}\n"
        "system: {start: environment}\n"
        "initial_state:\n"
        "  continuation: [{name: a, covariance: {diagonal: [0.01, 0.01]}}]\n"
    )
    with pytest.raises(PilcoUserError, match="draws its own start states"):
        load_task(path)


def test_the_benchmark_tests_each_run_of_a_sweep_from_a_stage(
    staged, tmp_path: Path, capsys
) -> None:
    """benchmarks/evaluate_start.py: one row per complete run, the CLI's own numbers."""
    import shutil

    evaluate_start = benchmark_script("evaluate_start")

    _, run_path = staged
    sweep = tmp_path / "sweep"
    shutil.copytree(run_path, sweep / "base" / "seed-0")
    runs = [
        {"variant": "base", "seed": 0, "state": "complete", "directory": "base/seed-0"},
        {"variant": "base", "seed": 1, "state": "interrupted", "directory": "base/seed-1"},
    ]
    (sweep / "sweep.json").write_text(json.dumps({"runs": runs}))
    rows = evaluate_start.sweep_rows(sweep, "far", rollouts=5)
    assert [(row["variant"], row["seed"]) for row in rows] == [("base", 0)]
    capsys.readouterr()
    assert main(["evaluate", str(run_path), "--rollouts", "5", "--start", "far", "--json"]) == 0
    direct = json.loads(capsys.readouterr().out)  # the command line in this process
    assert {key: rows[0][key] for key in direct} == direct and direct["start"] == "far"
    text = evaluate_start.markdown(rows, "far")
    assert f"| base | 0 | 5 | {100 * direct['success_rate']:.1f} % |" in text
    assert "base, 1 seeds: success median" in text
