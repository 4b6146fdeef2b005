"""benchmarks/diagnose_run.py on the session's cheap run: one row per search whose prediction is
the search's own, the Gaussian KL against closed forms, and the restart and rich-data figures."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from benchmark_script import benchmark_script

from pilco_cli.store import RunDirectory


def test_gaussian_kl_matches_closed_forms() -> None:
    gaussian_kl = benchmark_script("diagnose_run").gaussian_kl
    rng = np.random.default_rng(3)
    root = rng.normal(size=(3, 3))
    cov = root @ root.T + np.eye(3)
    mean = rng.normal(size=3)
    assert gaussian_kl(mean, cov, mean, cov) == pytest.approx(0.0, abs=1e-9)
    # 1-d: KL(N(0, s^2) || N(m, 1)) = (s^2 + m^2 - 1) / 2 - log s
    s, m = 0.5, 1.5
    expected = (s**2 + m**2 - 1) / 2 - np.log(s)
    got = gaussian_kl(np.zeros(1), np.eye(1) * s**2, np.full(1, m), np.eye(1))
    assert got == pytest.approx(expected, rel=1e-7)  # the jitter of 1e-9 on each variance


def test_one_row_per_search_with_its_own_prediction(
    cheap_trained_run, tmp_path: Path, monkeypatch, capsys
) -> None:
    run_dir = Path(shutil.copytree(cheap_trained_run[1], tmp_path / "run"))
    arguments = ["--rollouts", "20", "--restarts", "1", "--iterations", "2", "--rich-data", "10"]
    monkeypatch.setattr(sys, "argv", ["diagnose_run.py", str(run_dir), *arguments, "--json"])
    benchmark_script("diagnose_run").main()
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    with RunDirectory.open(run_dir) as run:
        summaries = run.search_summaries()
    assert [row["search"] for row in rows] == [s.search for s in summaries]
    for row, summary in zip(rows, summaries, strict=True):
        assert row["V_predicted"] == pytest.approx(float(summary.predicted_V), rel=1e-8)
        assert row["stored_objective"] == float(summary.objective)
        assert np.isfinite(row["best_fresh_objective"]) and row["rich_n"] > summary.n
        assert 0.0 <= row["V_empirical"] <= row["horizon"] + 1  # costs lie in [0, 1]
        assert row["verdict"].startswith("model")


def test_the_warm_replay_with_the_tasks_own_b_is_the_stored_search(
    cheap_trained_run, tmp_path: Path, monkeypatch, capsys
) -> None:
    """--warm-exploration b: search j again from search j-1's policy on the same model. With the
    task's own b it is the stored search wherever the warm start won it."""
    run_dir = Path(shutil.copytree(cheap_trained_run[1], tmp_path / "run"))
    from pilco_cli.context import run_context

    with RunDirectory.open(run_dir) as run:
        summaries = run.search_summaries()
        b = float(run_context(run).task.cost.exploration)
    arguments = ["--rollouts", "5", "--warm-exploration", str(b), "--json"]
    monkeypatch.setattr(sys, "argv", ["diagnose_run.py", str(run_dir), *arguments])
    benchmark_script("diagnose_run").main()
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert "warm_objective" not in rows[0]  # search 0 has no earlier policy
    replayed = [(row, s) for row, s in zip(rows[1:], summaries[1:], strict=True) if s.winner == 0]
    assert replayed, "no later search of the cheap run was won by its warm start"
    for row, summary in replayed:
        assert row["warm_objective"] == pytest.approx(float(summary.objective), rel=1e-9)
        assert np.isfinite(row["warm_V_empirical"])


def test_a_run_as_its_own_donor_predicts_no_worse_than_each_search(
    cheap_trained_run, tmp_path: Path, monkeypatch, capsys
) -> None:
    """--donor: the donor's policies include search j's own, so on model j the donor's best
    predicted V is at most the search's own."""
    run_dir = Path(shutil.copytree(cheap_trained_run[1], tmp_path / "run"))
    arguments = ["--rollouts", "5", "--donor", str(run_dir), "--json"]
    monkeypatch.setattr(sys, "argv", ["diagnose_run.py", str(run_dir), *arguments])
    benchmark_script("diagnose_run").main()
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rows
    for row in rows:
        assert row["donor_V_predicted"] <= row["V_predicted"] * (1 + 1e-9)
        assert isinstance(row["donor_search"], int) and np.isfinite(row["donor_V_empirical"])
