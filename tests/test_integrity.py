"""Run directories that prove their integrity: damaged bytes and a mismatched task file are
refused in one line (never a traceback, never read silently), `pilco check` changes nothing, a
damaged run resumes from its last intact step, layout 1 runs are read and rebuilt exactly, and
SIGTERM during a resume exits 130 and leaves a run that resumes to the uninterrupted result.

Every test works on a copy of one cheap trained and evaluated run (the module's fixture).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_learn import _learning_content

from pilco_cli.cli import main
from pilco_cli.store import RunDirectory

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT = ROOT / "benchmarks" / "checkpoints" / "cartdouble-t5-seed0"  # layout 1, cart-double
IGNORED = ("checksum", "task_fingerprint", "layout_version")  # what layout 2 adds or changes


@pytest.fixture(scope="module")
def trained(cheap_trained_run, tmp_path_factory) -> Path:
    """The session's cheap run (conftest.py), copied and evaluated."""
    base = tmp_path_factory.mktemp("integrity")
    shutil.copytree(cheap_trained_run[1], base / "run")
    assert main(["evaluate", str(base / "run"), "--rollouts", "5", "--json"]) == 0
    (base / "run" / "run.lock").unlink()
    return base / "run"


@pytest.fixture(scope="module")
def reference(trained: Path) -> dict:
    return _learning_content(trained)


def copy_run(source: Path, tmp_path: Path, name: str = "run") -> Path:
    return Path(shutil.copytree(source, tmp_path / name))


def cli(capsys, *args: str) -> tuple[int, str, list[str]]:
    code = main([str(arg) for arg in args])
    out, err = capsys.readouterr()
    return code, out, err.splitlines()


def hdf5_content(path: Path) -> dict | None:
    """Every value and attribute of an HDF5 file by path (bit for bit), HDF5's bookkeeping of
    every object read too; None if HDF5 raises anything (the oracle for "the file still holds
    what it held")."""
    content: dict = {}

    def exactly(value) -> object:
        array = np.asarray(value)
        return (
            repr(value)
            if array.dtype == object
            else (array.dtype.str, array.shape, array.tobytes())
        )

    def visit(name: str, item) -> None:
        h5py.h5o.get_info(item.id)
        content.update({f"{name}@{key}": exactly(value) for key, value in item.attrs.items()})
        if isinstance(item, h5py.Dataset):
            content[name] = exactly(item[()])

    try:
        with h5py.File(path, "r") as handle:
            handle.visititems(visit)
            visit("", handle)
    except Exception:
        return None
    return content


def damage(run: Path, offset: int, data: bytes) -> None:
    with open(run / "run.h5", "r+b") as handle:
        handle.seek(offset)
        handle.write(data)


def flip(run: Path, offset: int) -> None:
    original = (run / "run.h5").read_bytes()[offset]
    damage(run, offset, bytes([original ^ 0xFF]))


def storage_of(run: Path, dataset: str) -> tuple[int, int]:
    """The file offset and size of a dataset's stored bytes (its one chunk, if chunked)."""
    with h5py.File(run / "run.h5", "r") as handle:
        item = handle[dataset]
        if item.chunks is None:
            return item.id.get_offset(), item.id.get_storage_size()
        chunk = item.id.get_chunk_info(0)
        return chunk.byte_offset, chunk.size


def assert_refused(code: int, err: list[str], *words: str) -> None:
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("pilco: error: ") and all(word in err[0] for word in words), err[0]


def assert_same_learning(run: Path, reference: dict) -> None:
    resumed = _learning_content(run)
    assert resumed.keys() == reference.keys()
    for key, value in reference.items():
        np.testing.assert_array_equal(resumed[key], value, err_msg=key)


def directory_state(path: Path) -> dict:
    return {entry.name: (entry.read_bytes(), entry.stat().st_mtime_ns) for entry in path.iterdir()}


# ---- pilco check ----------------------------------------------------------------------------


@pytest.mark.slow
def test_check_reports_every_part_of_an_intact_run_and_changes_nothing(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    (run / "run.h5.tmp").write_bytes(b"left by a killed writer")  # check must leave it
    before = directory_state(run)
    code, out, err = cli(capsys, "check", run)
    assert (code, err) == (0, [])
    assert out.splitlines() == [
        f"{run}: layout_version 2, checksums verified",
        "  root attributes   intact",
        "  task fingerprint  matches task.yaml",
        "  rollouts          3 intact (000-002)",
        "  searches          2 intact (000-001)",
        "  evaluation        intact",
        "  learning curve    none",
        "  amendments        none",
    ]
    assert directory_state(run) == before  # no lock file, no clean-up, nothing touched
    with RunDirectory.open(run, write=True):  # a writer holding the lock does not stop check
        assert cli(capsys, "check", run)[0] == 0


# ---- damaged bytes ----------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("offset", [24, 40, 800, 1000, 2000, 8000])
def test_a_flipped_byte_is_refused_in_one_line_or_was_in_unused_space(
    trained, tmp_path, capsys, monkeypatch, offset
):
    """Exit 2 with one line from evaluate, report and train --resume (check: one line per
    problem), unless the byte is one HDF5 never reads: then every value is as it was, exit 0."""
    run = copy_run(trained, tmp_path)
    flip(run, offset)
    unused = hdf5_content(run / "run.h5") == hdf5_content(trained / "run.h5")
    code, out, err = cli(capsys, "check", run)
    assert code == (0 if unused else 2) and "Traceback" not in out
    assert all(line.startswith("pilco: error: ") for line in err) and bool(err) != unused
    for command in (["evaluate", run, "--rollouts", "2"], ["report", run, "--out", tmp_path / "r"]):
        code, _, err = cli(capsys, *command)
        if unused:
            assert (code, err) == (0, [])
        else:
            assert_refused(code, err, str(run), "run.h5")
    resumable = not unused and "goes on from the last intact step" in _refusal(run)
    trained_steps: list[str] = []
    monkeypatch.setattr("pilco_cli.learn.loop.train", lambda *a, **k: trained_steps.append("on"))
    code, _, err = cli(capsys, "train", "--resume", run)
    if unused or resumable:  # the training itself is the resume test's
        assert code == 0 and trained_steps == ["on"] and len(err) == resumable
        assert hdf5_content(run / "run.h5") is not None and cli(capsys, "check", run)[0] == 0
    else:
        assert_refused(code, err, "restore run.h5 from a copy")
    assert list(run.glob("run.h5.damaged-*")) == ([run / err[0].split()[-1]] if resumable else [])


def _refusal(run: Path) -> str:
    from pilco_cli.check import inspect

    return inspect(run).refusal().one_line()


@pytest.mark.slow
@pytest.mark.parametrize(
    "dataset",
    [
        "rollouts/002/states",  # an array: Fletcher-32
        "searches/001/prediction/state_cov",
        "searches/001/summary/objective",  # a scalar: the group's checksum
        "evaluation/cost",
    ],
)
def test_random_bytes_inside_a_dataset_are_never_read(trained, tmp_path, capsys, dataset):
    run = copy_run(trained, tmp_path)
    offset, size = storage_of(run, dataset)
    count = min(64, size)
    damage(run, offset + (size - count) // 2, np.random.default_rng(size).bytes(count))
    record = "/".join(dataset.split("/")[:2]) if not dataset.startswith("evaluation") else ""
    code, out, err = cli(capsys, "check", run)
    assert code == 2 and len(err) == 1 and f"{record or 'evaluation'} is damaged" in err[0]
    assert "damaged" in out
    for command in (["evaluate", run, "--rollouts", "2"], ["report", run]):
        assert_refused(*cli(capsys, *command)[::2], f"{record or 'evaluation'} (", "intact: ")


@pytest.mark.slow
def test_resume_after_damage_of_the_last_step_continues_from_the_last_intact_one(
    trained, reference, tmp_path, capsys
):
    run = copy_run(trained, tmp_path)
    offset, _ = storage_of(run, "searches/001/prediction/state_cov")
    damage(run, offset + 16, bytes(64))
    damaged = (run / "run.h5").read_bytes()
    code, _, err = cli(capsys, "evaluate", run)
    assert_refused(code, err, "searches/001 (prediction/state_cov fails its Fletcher-32 checksum)")
    assert "intact: root attributes, task fingerprint, rollouts 000-002, searches 000" in err[0]
    assert "dropping rollouts from 002 on, searches from 001 on and the evaluation" in err[0]
    assert (run / "run.h5").read_bytes() == damaged  # never rewritten
    code, _, err = cli(capsys, "train", "--resume", run)
    assert code == 0 and len(err) == 1 and "searches/001" in err[0], err
    (kept,) = run.glob("run.h5.damaged-*")
    assert kept.read_bytes() == damaged and err[0].endswith(kept.name)
    assert_same_learning(run, reference)


@pytest.mark.slow
def test_a_task_file_of_another_run_is_refused_in_one_line(trained, tmp_path, capsys):
    run = copy_run(trained, tmp_path)
    (run / "task.yaml").write_text((CHECKPOINT / "task.yaml").read_text())  # a cart-double task
    expected = "task.yaml holds task 'cartdouble-t5', run.h5 a run of task 'cartpole-cheap'"
    for command in (["evaluate", run], ["report", run], ["train", "--resume", run]):
        assert_refused(*cli(capsys, *command)[::2], expected, "put back the task.yaml")
    code, out, err = cli(capsys, "check", run)
    assert code == 2 and "task fingerprint  differs" in out and len(err) == 1
    # A layout 1 run records no fingerprint: there the task names are compared.
    checkpoint = copy_run(CHECKPOINT, tmp_path, "checkpoint")
    (checkpoint / "task.yaml").write_text((trained / "task.yaml").read_text())
    message = "task.yaml holds task 'cartpole-cheap', run.h5 a run of task 'cartdouble-t5'"
    assert_refused(*cli(capsys, "report", checkpoint)[::2], message)


# ---- layout 1 -------------------------------------------------------------------------------


def test_a_layout_1_run_is_read_unverified_and_rebuilt_exactly_before_a_write(tmp_path, capsys):
    run = copy_run(CHECKPOINT, tmp_path)
    original = hdf5_content(CHECKPOINT / "run.h5")
    code, out, err = cli(capsys, "check", run)
    assert (code, err) == (0, []) and "layout_version 1, no checksums" in out
    with RunDirectory.open(run) as reader:  # read as it is
        assert len(reader.rollouts()) == 8 and reader.search_indices() == list(range(7))
    assert (run / "run.h5").read_bytes() == (CHECKPOINT / "run.h5").read_bytes()
    RunDirectory.open(run, write=True).close()  # rebuilt as layout 2, value for value
    rebuilt = hdf5_content(run / "run.h5")
    assert {k: v for k, v in rebuilt.items() if not k.endswith(IGNORED)} == {
        k: v for k, v in original.items() if not k.endswith(IGNORED)
    }
    code, out, _ = cli(capsys, "check", run)
    assert code == 0 and "layout_version 2, checksums verified" in out
    assert "task fingerprint  matches task.yaml" in out


# ---- SIGTERM during a resume ----------------------------------------------------------------

# `pilco train` in a child process that says on stderr when it enters the GP fit and the policy
# search, so that the test can send SIGTERM while the process is inside them.
MARKED_TRAIN = textwrap.dedent(
    """
    import sys

    import pilco_cli.learn.loop as loop
    from pilco_cli.cli import main

    def marked(phase, function):
        def run(*args, **kwargs):
            print(f"phase {phase}", file=sys.stderr, flush=True)
            return function(*args, **kwargs)
        return run

    loop._fit_dynamics = marked("fit", loop._fit_dynamics)
    loop.search_policy = marked("search", loop.search_policy)
    sys.exit(main(sys.argv[1:]))
    """
)


def interrupted_resume(run: Path, phase: str, delays: tuple[float, ...]) -> None:
    """Resume ``run`` in a child process and send it SIGTERM ``delays`` seconds (each) after it
    entered ``phase``; it must stop with exit 130 and no traceback or abort."""
    child = subprocess.Popen(
        [sys.executable, "-c", MARKED_TRAIN, "train", "--resume", str(run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    lines = []
    for line in child.stderr:
        lines.append(line)
        if line.strip() == f"phase {phase}":
            break
    for delay in delays:
        time.sleep(delay)
        child.send_signal(signal.SIGTERM)
    out, err = child.communicate(timeout=300)
    err = "".join(lines) + err
    assert child.returncode == 130, err
    assert "Traceback" not in err and "terminate called" not in err
    assert "interrupted: everything completed is stored" in out + err


@pytest.mark.slow
def test_sigterm_during_a_resume_exits_130_and_the_run_resumes_to_the_same_result(
    trained, reference, tmp_path
):
    run = copy_run(trained, tmp_path)
    with RunDirectory.open(run, write=True) as stopped:  # as if stopped after search 0's trial
        for path in ("evaluation", "searches/001", "rollouts/002"):
            stopped.files.commit(lambda handle: None, replacing=path)
    interrupted_resume(run, "fit", (0.2, 0.05))  # during the GP fit, twice
    interrupted_resume(run, "search", (0.5, 0.3, 0.3))  # inside the policy search, thrice
    with RunDirectory.open(run) as stopped:
        assert stopped.search_indices() == [0] and len(stopped.rollouts()) == 2
    assert main(["train", "--resume", str(run)]) == 0
    assert_same_learning(run, reference)
