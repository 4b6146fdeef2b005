"""benchmarks/bench_learning.py's --keep-runs (run directories copied once, when their sweep has
finished, without locks and status files; an unfinished sweep copies nothing) and
--save-progress (a stopped sweep's state copied as it is, for a later session to resume from)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _tool():
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    import bench_learning

    return bench_learning


def _sweep(root: Path, states: list[str]) -> Path:
    sweep = root / "scratch" / "name"
    runs = []
    for seed, state in enumerate(states):
        run = sweep / "base" / f"seed-{seed}"
        run.mkdir(parents=True)
        (run / "run.h5").write_bytes(b"data")
        (run / "run.lock").write_text("")
        runs.append(
            {"variant": "base", "seed": seed, "state": state, "directory": f"base/seed-{seed}"}
        )
    (sweep / "status").mkdir()
    (sweep / "status" / "base--seed-0.json").write_text("{}")
    (sweep / ".stop").write_text("")
    (sweep / "sweep.json").write_text(json.dumps({"runs": runs}))
    return sweep


@pytest.mark.parametrize("unfinished", ["pending", "running", "interrupted"])
def test_an_unfinished_sweep_copies_nothing(tmp_path: Path, capsys, unfinished: str) -> None:
    sweep = _sweep(tmp_path, ["complete", unfinished])
    kept = tmp_path / "results" / "name" / "sweep"
    assert _tool().keep_runs(sweep, kept) == sweep
    assert not kept.exists()
    assert "1 run(s) unfinished; nothing copied" in capsys.readouterr().out


def test_a_finished_sweep_is_copied_once_without_locks_and_status(tmp_path: Path) -> None:
    sweep = _sweep(tmp_path, ["complete", "failed"])
    kept = tmp_path / "results" / "name" / "sweep"
    assert _tool().keep_runs(sweep, kept) == kept
    copied = sorted(str(path.relative_to(kept)) for path in kept.rglob("*") if path.is_file())
    assert copied == ["base/seed-0/run.h5", "base/seed-1/run.h5", "sweep.json"]


def test_a_stopped_sweep_is_saved_as_it_is(tmp_path: Path, capsys) -> None:
    sweep = _sweep(tmp_path, ["complete", "interrupted", "pending"])
    kept = tmp_path / "results" / "name" / "sweep"
    tool = _tool()
    assert not tool.holds_runs(kept)
    tool.save_progress(sweep, kept)
    copied = sorted(str(path.relative_to(kept)) for path in kept.rglob("*") if path.is_file())
    assert copied == [f"base/seed-{seed}/run.h5" for seed in range(3)] + ["sweep.json"]
    assert tool.holds_runs(kept)
    assert "runs: 1 complete, 1 interrupted, 1 pending" in capsys.readouterr().out


def test_a_running_sweep_is_not_saved(tmp_path: Path) -> None:
    sweep = _sweep(tmp_path, ["complete", "running"])
    kept = tmp_path / "results" / "name" / "sweep"
    with pytest.raises(SystemExit, match="base/seed-1 still running"):
        _tool().save_progress(sweep, kept)
    assert not kept.exists()


def test_a_manifest_alone_holds_no_runs(tmp_path: Path) -> None:
    kept = tmp_path / "sweep"
    kept.mkdir()
    (kept / "sweep.json").write_text(
        json.dumps({"runs": [{"variant": "base", "seed": 0, "directory": "base/seed-0"}]})
    )
    assert not _tool().holds_runs(kept)
