"""The learning benchmark's checkpoints: an unfinished scratch run copied out and put back."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

from pilco_cli.record import Amendment, RolloutRecord, SearchSummary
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
        RolloutRecord(states, states + 0.5, np.zeros((3, 1)), "random", -1, 0.1, False)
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
    from pilco_cli.spec import load_task, parse_task, updated_task

    source_path = _unfinished_run(tmp_path / "scratch", rollouts=2)
    with RunDirectory.open(source_path, write=True) as run:
        run.files.write_group("evaluation", {"distance": np.ones(3)})
    source_task_file = REPO_ROOT / "tasks" / "cartpole.yaml"
    source_task = load_task(source_task_file)
    more = updated_task(
        source_task, {"name": "cartpole-more", "policy_searches": source_task.policy_searches + 10}
    )
    run_path = tmp_path / "scratch" / "cartpole-more-seed3"

    assert bench.continue_run(run_path, more, source_task_file, 3) == "cartpole-seed3"
    with RunDirectory.open(run_path) as run:
        assert len(run.rollouts()) == 2
        assert not run.has_evaluation()
        assert run.attributes()["task"] == "cartpole-more"
        stored = parse_task(run.task_yaml())
        assert (stored.policy_searches, stored.seed) == (more.policy_searches, 3)
    with RunDirectory.open(source_path) as run:  # the source run is left as it was
        assert run.has_evaluation()
        assert run.attributes()["task"] == "cartpole"
    # A run that exists is not replaced.
    assert bench.continue_run(run_path, more, source_task_file, 3) is None

    # An amendable setting may differ: the copy keeps the source's, for amend_to_task to change.
    patient = updated_task(more, {"name": "cartpole-patient", "optimizer.restart_patience": 2})
    patient_path = tmp_path / "scratch" / "cartpole-patient-seed3"
    assert bench.continue_run(patient_path, patient, source_task_file, 3) == "cartpole-seed3"
    with RunDirectory.open(patient_path) as run:
        copied = parse_task(run.task_yaml())
    assert copied.optimizer == source_task.optimizer and copied.name == "cartpole-patient"
    assert bench.amend_to_task(patient_path, updated_task(patient, {"seed": 3})) is not None
    with RunDirectory.open(patient_path) as run:
        assert parse_task(run.task_yaml()).optimizer.restart_patience == 2

    other = updated_task(more, {"name": "cartpole-other", "dt": 0.05})
    with pytest.raises(SystemExit, match="differ in dt"):
        bench.continue_run(
            tmp_path / "scratch" / "cartpole-other-seed3", other, source_task_file, 3
        )
    fewer = updated_task(source_task, {"name": "cartpole-fewer", "policy_searches": 1})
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
            summary = dict.fromkeys(SearchSummary._fields, 0) | {
                "search": index,
                "restarts": 3,
                "winner": winner,
                "final_cost_mean": 0.95,
                "recovered": "",
            }
            # Only the summaries matter to the amendment check: the rest of the search is left out.
            run.files.write_group(f"searches/{index:03d}", {"summary": summary})
    return path


@pytest.mark.parametrize(
    ("winners", "amendable"),
    [([2, 0, 0, 0, 0], True), ([0, 0, 0], True), ([2, 0, 0, 0, 1], False), ([1, 2], True)],
)
def test_the_restart_patience_is_amended_only_where_no_stored_search_would_change(
    bench, tmp_path: Path, winners: list[int], amendable: bool
) -> None:
    from pilco_cli.spec import load_task, parse_task, updated_task

    task = updated_task(
        load_task(REPO_ROOT / "tasks" / "cartpole.yaml"),
        {"seed": 3, "optimizer.policy_restarts": 3, "optimizer.restart_patience": None},
    )
    run_path = _run_with_searches(tmp_path / "scratch", task, winners)
    patient = updated_task(task, {"optimizer.restart_patience": 3})
    if not amendable:
        with pytest.raises(SystemExit, match="search 4 ran 3 restarts and kept start 1"):
            bench.amend_to_task(run_path, patient)
        with RunDirectory.open(run_path) as run:
            assert parse_task(run.task_yaml()).optimizer.restart_patience is None
            assert run.amendments() == []
        return
    reason = bench.amend_to_task(run_path, patient)
    assert reason.startswith(f"after search {len(winners)}: optimizer.restart_patience None -> 3")
    with RunDirectory.open(run_path) as run:
        assert parse_task(run.task_yaml()).optimizer.restart_patience == 3
        (record,) = run.amendments()
        assert record.reason == reason
        assert parse_task(record.previous_task_yaml).optimizer.restart_patience is None
    assert bench.amend_to_task(run_path, patient) is None  # already the task: nothing to do
    with pytest.raises(SystemExit, match="differs from the run's task in dt"):
        bench.amend_to_task(run_path, updated_task(patient, {"dt": 0.05}))


class Died(BaseException):
    """Stands for the process stopping abruptly at the patched step."""


def test_an_amended_task_is_swapped_in_after_its_record(bench, tmp_path, monkeypatch) -> None:
    path = _unfinished_run(tmp_path / "scratch", rollouts=1)
    run = RunDirectory.open(path, write=True)
    bench.amend_task(run, "name: cartpole\nseed: 2\n", "first")
    bench.amend_task(run, "name: cartpole\nseed: 3\n", "second")
    assert run.task_yaml() == "name: cartpole\nseed: 3\n"
    assert run.amendments() == [
        Amendment("first", TASK_YAML, "name: cartpole\nseed: 2\n"),
        Amendment("second", "name: cartpole\nseed: 2\n", "name: cartpole\nseed: 3\n"),
    ]
    replace = os.replace

    def replace_only_run_file(source, target):  # stopped after the record, before the swap
        if Path(target).name != "run.h5":
            raise Died
        replace(source, target)

    monkeypatch.setattr("os.replace", replace_only_run_file)
    with pytest.raises(Died):
        bench.amend_task(run, "name: cartpole\nseed: 4\n", "third")
    monkeypatch.undo()
    assert (run.path / "task.yaml.tmp").exists()
    run.close()
    # The record (and the task's fingerprint) was committed: opening the run finishes the swap.
    reopened = RunDirectory.open(run.path, write=True)
    assert reopened.task_yaml() == "name: cartpole\nseed: 4\n"
    assert reopened.amendments()[2].reason == "third"
    assert not (run.path / "task.yaml.tmp").exists() and len(reopened.rollouts()) == 1
    reopened.close()


def test_dropping_the_evaluation_repacks_the_run(bench, tmp_path) -> None:
    path = _unfinished_run(tmp_path / "scratch", rollouts=1)
    with RunDirectory.open(path, write=True) as run:
        before = (path / "run.h5").stat().st_size
        run.files.write_group("evaluation", {"states": np.zeros(50_000)})
        assert run.has_evaluation()
        bench.drop_evaluation(run)
        bench.drop_evaluation(run)  # nothing left to drop
        assert not run.has_evaluation() and len(run.rollouts()) == 1
    assert (path / "run.h5").stat().st_size < before + 10_000
