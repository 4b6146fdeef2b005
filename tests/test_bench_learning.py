"""benchmarks/bench_learning.py's committed copy of a sweep (``benchmarks/results/NAME/sweep/``):
--keep-runs copies a finished sweep's run directories once, without locks and status files, and
an unfinished one not at all; --save-progress copies a stopped sweep's state as it is, a later
command on a fresh checkout resumes from it, and the finished sweep's manifest replaces it."""

from __future__ import annotations

import fcntl
import json
import sys
from pathlib import Path

import pytest
from benchmark_script import benchmark_script


def _sweep(sweep: Path, states: list[str], data: bytes = b"data") -> Path:
    runs = []
    for seed, state in enumerate(states):
        run = sweep / "base" / f"seed-{seed}"
        run.mkdir(parents=True)
        (run / "run.h5").write_bytes(data)
        (run / "run.lock").write_text("")
        runs.append(
            {"variant": "base", "seed": seed, "state": state, "directory": f"base/seed-{seed}"}
        )
    (sweep / "status").mkdir()
    (sweep / "status" / "base--seed-0.json").write_text("{}")
    (sweep / ".stop").write_text("")
    (sweep / "sweep.json").write_text(json.dumps({"runs": runs}))
    return sweep


def _files(directory: Path) -> list[str]:
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*") if p.is_file())


@pytest.mark.parametrize("unfinished", ["pending", "running", "interrupted"])
def test_an_unfinished_sweep_keeps_its_manifest_only(tmp_path: Path, capsys, unfinished) -> None:
    sweep = _sweep(tmp_path / "scratch", ["complete", unfinished])
    kept = tmp_path / "kept"
    assert benchmark_script("bench_learning").settle_kept(sweep, kept, keep=True) == sweep
    assert _files(kept) == ["sweep.json"]
    assert "1 run(s) unfinished; nothing copied" in capsys.readouterr().out


def test_a_finished_sweep_is_copied_once_without_locks_and_status(tmp_path: Path) -> None:
    sweep = _sweep(tmp_path / "scratch", ["complete", "failed"])
    kept = tmp_path / "kept"
    assert benchmark_script("bench_learning").settle_kept(sweep, kept, keep=True) == kept
    assert _files(kept) == ["base/seed-0/run.h5", "base/seed-1/run.h5", "sweep.json"]


def test_a_saved_state_stays_until_the_sweep_has_finished(tmp_path: Path, capsys) -> None:
    tool = benchmark_script("bench_learning")
    kept = _sweep(tmp_path / "kept", ["complete", "interrupted"], data=b"saved")
    for path in kept.rglob("*.lock"):
        path.unlink()
    sweep = _sweep(tmp_path / "scratch", ["complete", "running"], data=b"newer")
    assert tool.settle_kept(sweep, kept, keep=False) == sweep
    assert (kept / "base" / "seed-1" / "run.h5").read_bytes() == b"saved"
    assert json.loads((kept / "sweep.json").read_text())["runs"][1]["state"] == "interrupted"
    assert "left as it was" in capsys.readouterr().out
    finished = _sweep(tmp_path / "finished", ["complete", "complete"])
    assert tool.settle_kept(finished, kept, keep=False) == finished
    assert _files(kept) == ["sweep.json"]
    assert (kept / "sweep.json").read_text() == (finished / "sweep.json").read_text()


def test_a_stopped_sweep_is_saved_as_it_is(tmp_path: Path, capsys) -> None:
    sweep = _sweep(tmp_path / "scratch", ["complete", "interrupted", "pending"])
    kept = tmp_path / "kept"
    tool = benchmark_script("bench_learning")
    assert not tool.holds_runs(kept)
    tool.save_progress(sweep, kept)
    assert _files(kept) == [f"base/seed-{seed}/run.h5" for seed in range(3)] + ["sweep.json"]
    assert tool.holds_runs(kept)
    assert "runs: 1 complete, 1 interrupted, 1 pending" in capsys.readouterr().out


def test_a_sweep_being_written_is_not_saved(tmp_path: Path) -> None:
    sweep = _sweep(tmp_path / "scratch", ["complete", "running"])
    kept = tmp_path / "kept"
    tool = benchmark_script("bench_learning")
    with open(sweep / "base" / "seed-1" / "run.lock", "a+") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)  # a live writer's lock
        with pytest.raises(SystemExit, match="base/seed-1 still running"):
            tool.save_progress(sweep, kept)
    assert not kept.exists()
    tool.save_progress(sweep, kept)  # the writer gone, its run's state is whatever it stored
    assert tool.holds_runs(kept)
    with pytest.raises(SystemExit, match="no sweep in"):
        tool.save_progress(tmp_path / "absent", kept)


def test_a_manifest_alone_holds_no_runs(tmp_path: Path) -> None:
    kept = tmp_path / "sweep"
    kept.mkdir()
    (kept / "sweep.json").write_text(
        json.dumps({"runs": [{"variant": "base", "seed": 0, "directory": "base/seed-0"}]})
    )
    assert not benchmark_script("bench_learning").holds_runs(kept)


def test_a_fresh_checkout_resumes_from_the_saved_state(tmp_path: Path, monkeypatch) -> None:
    tool = benchmark_script("bench_learning")
    results, sweeps = tmp_path / "results", tmp_path / "scratch"
    kept = _sweep(results / "name" / "sweep", ["complete", "interrupted"], data=b"saved")
    monkeypatch.setattr(tool, "RESULTS", results)
    monkeypatch.setattr(tool, "SWEEPS", sweeps)
    monkeypatch.setattr(tool, "NOTES", tmp_path / "notes")
    calls = []

    def pilco(*arguments: str) -> int:
        calls.append(arguments[0])
        if arguments[0] == "sweep":  # resumed from the saved state: it finishes the sweep
            out = Path(arguments[arguments.index("--out") + 1])
            assert (out / "base" / "seed-1" / "run.h5").read_bytes() == b"saved"
            manifest = json.loads((out / "sweep.json").read_text())
            for run in manifest["runs"]:
                run["state"] = "complete"
            (out / "sweep.json").write_text(json.dumps(manifest))
        return 0

    monkeypatch.setattr(tool, "pilco", pilco)
    monkeypatch.setattr(sys, "argv", ["bench_learning.py", "task.yaml", "--name", "name"])
    tool.main()
    assert calls[:2] == ["sweep", "report"]
    assert _files(kept) == ["sweep.json"]  # the finished sweep's manifest replaced the state
    assert json.loads((kept / "sweep.json").read_text())["runs"][1]["state"] == "complete"
