"""benchmarks/fork_run.py on the session's cheap run: the fork holds the run's steps up to the
chosen search under the changed task, and resuming it redoes the later searches with the change."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from benchmark_script import benchmark_script

from pilco_cli.store import RunDirectory


def test_a_fork_resumes_after_its_search_with_the_changed_setting(
    cheap_trained_run, tmp_path: Path
) -> None:
    from pilco_cli.cli import main
    from pilco_cli.spec import parse_task

    source = Path(shutil.copytree(cheap_trained_run[1], tmp_path / "run"))
    out = benchmark_script("fork_run").fork_run(
        source, 0, tmp_path / "fork", {"optimizer.policy_iterations": 3}
    )
    with RunDirectory.open(source) as run:
        original_rollouts, original_searches = run.rollouts(), run.searches()
        seed = run.attributes()["seed"]
    with RunDirectory.open(out) as fork:
        assert fork.search_indices() == [0] and fork.attributes()["seed"] == seed
        task = parse_task(fork.task_yaml())
        kept = fork.rollouts()
    assert task.optimizer.policy_iterations == 3
    expected = [r for r in original_rollouts if r.kind == "random" or r.policy_search <= 0]
    assert len(kept) == len(expected) < len(original_rollouts)
    for mine, theirs in zip(kept, expected, strict=True):
        np.testing.assert_array_equal(mine.observed, theirs.observed)
    assert main(["train", "--resume", str(out)]) == 0
    with RunDirectory.open(out) as fork:
        resumed = fork.searches()
    assert len(resumed) == len(original_searches)
    np.testing.assert_array_equal(resumed[0].policy.centres, original_searches[0].policy.centres)
    assert int(resumed[1].summary.iterations) <= 3 < int(original_searches[1].summary.iterations)


def test_a_fork_goes_on_at_the_changed_horizon(cheap_trained_run, tmp_path: Path) -> None:
    """The next search's horizon is the original's choice clamped into the changed task's."""
    from pilco_cli.context import run_context

    source = Path(shutil.copytree(cheap_trained_run[1], tmp_path / "run"))
    with RunDirectory.open(source) as run:
        dt = float(run_context(run).task.dt)
        chosen = int(run.searches()[0].summary.next_horizon)
    longer = round((chosen + 3) * dt, 6)
    settings = {"horizon.initial": longer, "horizon.max": longer}
    out = benchmark_script("fork_run").fork_run(source, 0, tmp_path / "fork", settings)
    with RunDirectory.open(out) as fork:
        assert int(fork.searches()[0].summary.next_horizon) == chosen + 3
    unchanged = benchmark_script("fork_run").fork_run(source, 0, tmp_path / "same", {})
    with RunDirectory.open(unchanged) as fork:
        assert int(fork.searches()[0].summary.next_horizon) == chosen


def test_forking_after_a_search_the_run_lacks_is_refused(cheap_trained_run, tmp_path) -> None:
    from pilco_cli.errors import PilcoUserError

    source = Path(shutil.copytree(cheap_trained_run[1], tmp_path / "run"))
    with pytest.raises(PilcoUserError, match="stores searches"):
        benchmark_script("fork_run").fork_run(source, 99, tmp_path / "fork", {})
    assert not (tmp_path / "fork").exists()
