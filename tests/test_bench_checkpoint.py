"""The learning benchmark's checkpoints: an unfinished scratch run copied out and put back."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from pilco_cli.store import RunDirectory

REPO_ROOT = Path(__file__).resolve().parents[1]
TASK_YAML = "name: cartpole\nsystem:\n  kind: cartpole\n"


@pytest.fixture()
def bench(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    spec = importlib.util.spec_from_file_location(
        "bench_learning", REPO_ROOT / "benchmarks" / "bench_learning.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "SCRATCH", tmp_path / "scratch")
    monkeypatch.setattr(module, "CHECKPOINTS", tmp_path / "checkpoints")
    return module


def _append_rollout(run: RunDirectory, value: float) -> None:
    states = np.full((4, 4), value)
    run.append_rollout(
        states=states,
        observed=states + 0.5,
        actions=np.zeros((3, 1)),
        kind="random",
        policy_search=-1,
        dt=0.1,
        aborted=False,
    )


def _unfinished_run(scratch: Path, rollouts: int) -> Path:
    path = scratch / "cartpole-seed3"
    run = RunDirectory.create(
        path, runs_root=scratch, task_name="cartpole", task_yaml=TASK_YAML, seed=3
    )
    with run:
        for index in range(rollouts):
            _append_rollout(run, float(index))
    return path


def test_a_checkpoint_restores_the_run_where_scratch_lost_it(bench, tmp_path: Path) -> None:
    run_path = _unfinished_run(tmp_path / "scratch", rollouts=2)
    saved = bench.save_checkpoint(run_path)
    assert sorted(p.name for p in saved.iterdir()) == ["run.h5", "task.yaml"]
    # The run goes on after the checkpoint: the checkpoint keeps what it copied.
    with RunDirectory.open(run_path, write=True) as run:
        _append_rollout(run, 9.0)
    assert not bench.restore_checkpoint(run_path)  # scratch still has its run: left alone
    with RunDirectory.open(run_path) as run:
        assert len(run.rollouts()) == 3

    for child in run_path.iterdir():
        child.unlink()
    run_path.rmdir()
    assert bench.restore_checkpoint(run_path)
    with RunDirectory.open(run_path, write=True) as run:
        restored = run.rollouts()
        assert run.task_yaml() == TASK_YAML
    assert len(restored) == 2
    np.testing.assert_array_equal(restored[1].states, np.full((4, 4), 1.0))


def test_without_a_checkpoint_nothing_is_restored(bench, tmp_path: Path) -> None:
    run_path = tmp_path / "scratch" / "cartpole-seed3"
    assert not bench.restore_checkpoint(run_path)
    assert not run_path.exists()


def test_a_task_with_more_searches_continues_the_other_tasks_run(bench, tmp_path: Path) -> None:
    from pilco_cli.spec import load_task, parse_task

    source_path = _unfinished_run(tmp_path / "scratch", rollouts=2)
    with RunDirectory.open(source_path, write=True) as run:
        run.write_group("evaluation", {"distance": np.ones(3)})
    source_task_file = REPO_ROOT / "tasks" / "cartpole.yaml"
    source_task = load_task(source_task_file)
    more = source_task.updated(
        {"name": "cartpole-more", "policy_searches": source_task.policy_searches + 10}
    )
    run_path = tmp_path / "scratch" / "cartpole-more-seed3"

    assert bench.continue_run(run_path, more, source_task_file, 3) == "cartpole-seed3"
    with RunDirectory.open(run_path) as run:
        assert len(run.rollouts()) == 2
        assert not run.has_group("evaluation")
        assert run.attributes()["task"] == "cartpole-more"
        stored = parse_task(run.task_yaml())
        assert (stored.policy_searches, stored.seed) == (more.policy_searches, 3)
    with RunDirectory.open(source_path) as run:  # the source run is left as it was
        assert run.has_group("evaluation")
        assert run.attributes()["task"] == "cartpole"
    # A run that exists is not replaced.
    assert bench.continue_run(run_path, more, source_task_file, 3) is None

    # An amendable setting may differ: the copy keeps the source's, for amend_to_task to change.
    patient = more.updated({"name": "cartpole-patient", "optimizer.restart_patience": 2})
    patient_path = tmp_path / "scratch" / "cartpole-patient-seed3"
    assert bench.continue_run(patient_path, patient, source_task_file, 3) == "cartpole-seed3"
    with RunDirectory.open(patient_path) as run:
        copied = parse_task(run.task_yaml())
    assert copied.optimizer == source_task.optimizer and copied.name == "cartpole-patient"
    assert bench.amend_to_task(patient_path, patient.updated({"seed": 3})) is not None
    with RunDirectory.open(patient_path) as run:
        assert parse_task(run.task_yaml()).optimizer.restart_patience == 2

    other = more.updated({"name": "cartpole-other", "dt": 0.05})
    with pytest.raises(SystemExit, match="differ in dt"):
        bench.continue_run(
            tmp_path / "scratch" / "cartpole-other-seed3", other, source_task_file, 3
        )
    fewer = source_task.updated({"name": "cartpole-fewer", "policy_searches": 1})
    with pytest.raises(SystemExit, match="fewer policy searches"):
        bench.continue_run(
            tmp_path / "scratch" / "cartpole-fewer-seed3", fewer, source_task_file, 3
        )
    assert (
        bench.continue_run(run_path.with_name("cartpole-more-seed4"), more, source_task_file, 4)
        is None
    )


def _run_with_searches(scratch: Path, task, winners: list[int]) -> Path:
    from pilco_cli.spec import dump_task

    path = scratch / f"{task.name}-seed{task.seed}"
    run = RunDirectory.create(
        path, runs_root=scratch, task_name=task.name, task_yaml=dump_task(task), seed=task.seed
    )
    with run:
        for index, winner in enumerate(winners):
            summary = {"restarts": 3, "winner": winner, "final_cost_mean": 0.95}
            run.write_group(f"searches/{index:03d}", {"summary": summary})
    return path


@pytest.mark.parametrize(
    ("winners", "amendable"),
    [([2, 0, 0, 0, 0], True), ([0, 0, 0], True), ([2, 0, 0, 0, 1], False), ([1, 2], True)],
)
def test_the_restart_patience_is_amended_only_where_no_stored_search_would_change(
    bench, tmp_path: Path, winners: list[int], amendable: bool
) -> None:
    from pilco_cli.spec import load_task, parse_task

    task = load_task(REPO_ROOT / "tasks" / "cartpole.yaml").updated(
        {"seed": 3, "optimizer.policy_restarts": 3, "optimizer.restart_patience": None}
    )
    run_path = _run_with_searches(tmp_path / "scratch", task, winners)
    patient = task.updated({"optimizer.restart_patience": 3})
    if not amendable:
        with pytest.raises(SystemExit, match="search 5 ran 3 restarts and kept start 1"):
            bench.amend_to_task(run_path, patient)
        with RunDirectory.open(run_path) as run:
            assert parse_task(run.task_yaml()).optimizer.restart_patience is None
            assert not run.has_group("amendments")
        return
    reason = bench.amend_to_task(run_path, patient)
    assert reason.startswith(f"after search {len(winners)}: optimizer.restart_patience None -> 3")
    with RunDirectory.open(run_path) as run:
        assert parse_task(run.task_yaml()).optimizer.restart_patience == 3
        record = run.read_group("amendments/000")
        assert record["reason"] == reason
        assert parse_task(record["previous_task_yaml"]).optimizer.restart_patience is None
    assert bench.amend_to_task(run_path, patient) is None  # already the task: nothing to do
    with pytest.raises(SystemExit, match="differs from the run's task in dt"):
        bench.amend_to_task(run_path, patient.updated({"dt": 0.05}))
