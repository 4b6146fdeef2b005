"""benchmarks/pegasus_landscape.py on the session's cheap run: per search, both objectives from the
same warm start, the line starting at the warm start, and searches that never end worse."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest
from benchmark_script import benchmark_script

from pilco_cli.store import RunDirectory


def test_both_searches_from_the_warm_start_of_every_later_search(
    cheap_trained_run, tmp_path: Path, monkeypatch, capsys
) -> None:
    run_dir = Path(shutil.copytree(cheap_trained_run[1], tmp_path / "run"))
    arguments = ["--scenarios", "3", "--iterations", "2", "--rollouts", "4", "--json"]
    monkeypatch.setattr(sys, "argv", ["pegasus_landscape.py", str(run_dir), *arguments])
    benchmark_script("pegasus_landscape").main()
    reports = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    with RunDirectory.open(run_dir) as run:
        searches = [int(s.search) for s in run.search_summaries()]
    assert [r["search"] for r in reports] == [j for j in searches if j >= 1]
    for report in reports:
        moment_matched, pegasus = report["rows"]
        assert moment_matched["objective"] == "moment matching"
        assert pegasus["objective"] == "PEGASUS S=3"
        assert pegasus["line"][0] == pytest.approx(pegasus["warm_value"], rel=1e-12)
        assert len(pegasus["line"]) == 9
        for row in (moment_matched, pegasus):
            assert row["warm_grad_norm"] > 0.0
            # a search keeps its start where it cannot improve on it
            assert row["search"]["objective"] <= row["warm_value"] + 1e-9
            assert 0.0 <= row["search"]["V_empirical"] <= report["horizon"] + 1


def test_a_search_without_predecessor_is_refused(cheap_trained_run, monkeypatch) -> None:
    monkeypatch.setattr(
        sys, "argv", ["pegasus_landscape.py", str(cheap_trained_run[1]), "--searches", "0"]
    )
    with pytest.raises(SystemExit) as raised:
        benchmark_script("pegasus_landscape").main()
    assert raised.value.code == 2
