"""Tests of the run directory: layout, round trips, refusals, locking and survival of SIGKILL."""

from __future__ import annotations

import hashlib
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pilco_cli import __version__
from pilco_cli.errors import PilcoUserError
from pilco_cli.integrity import group_digest
from pilco_cli.record import RolloutRecord, group_name
from pilco_cli.store import (
    RunDirectory,
    processor_description,
    software_versions,
    usable_cpus,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
TASK_YAML = "name: cartpole\nsystem:\n  kind: cartpole\n# comment kept verbatim\r\n"

# The writer run as a child process by the crash tests; the parent execs the same source to get the
# generators of the expected contents, so both sides agree on what every group must hold.
WRITER_SOURCE = textwrap.dedent(
    """
    import sys
    from pathlib import Path

    import numpy as np

    def rollout_record(index):
        rng = np.random.default_rng(index)
        steps = 5 + index % 7
        states = rng.normal(size=(steps + 1, 4))
        return dict(
            states=states,
            observed=states + 0.01 * rng.normal(size=states.shape),
            actions=rng.uniform(-1.0, 1.0, size=(steps, 1)),
            kind="random" if index < 2 else "policy",
            policy_search=-1 if index < 2 else index - 2,
            dt=0.05 + 0.01 * index,
            aborted=index % 5 == 4,
        )

    def search_record(index):
        rng = np.random.default_rng(1000 + index)
        horizon = 20 + index % 5
        factor = rng.normal(size=(horizon + 1, 4, 4))
        tree = {
            "model": {
                "inputs": rng.normal(size=(40 + index, 5)),
                "log_hyp": rng.normal(size=(4, 7)),
            },
            "policy": {"centres": rng.normal(size=(10, 4)), "name": f"rbf-{index}"},
            "prediction": {
                "state_mean": rng.normal(size=(horizon + 1, 4)),
                "state_cov": factor @ np.swapaxes(factor, 1, 2),
                "cost_mean": rng.uniform(size=horizon + 1),
                "cost_var": rng.uniform(size=horizon + 1),
            },
            "optimizer": {"objective": rng.normal(size=30), "iterations": 30 + index},
        }
        return tree, {"seconds": 0.5 + index, "converged": bool(index % 2)}

    def evaluation_record(counter):
        rng = np.random.default_rng(5000 + counter)
        return {"returns": rng.normal(size=300), "counter": counter}

    if __name__ == "__main__":
        from pilco_cli.record import RolloutRecord
        from pilco_cli.store import RunDirectory

        run = RunDirectory.open(Path(sys.argv[1]), write=True)
        print("ready", flush=True)
        while True:
            n_rollouts = len(run.files.group_names("rollouts"))
            n_searches = len(run.files.group_names("searches"))
            if n_rollouts <= n_searches + 1:
                run.append_rollout(RolloutRecord(**rollout_record(n_rollouts)))
            else:
                run.files.write_group(f"searches/{n_searches:03d}", *search_record(n_searches))
            run.files.write_group("evaluation", evaluation_record(n_rollouts + n_searches))
    """
)
WRITER = {}
exec(compile(WRITER_SOURCE, "writer", "exec"), WRITER)


def assert_trees_equal(actual: dict, expected: dict) -> None:
    assert sorted(actual) == sorted(expected)
    for name, value in expected.items():
        if isinstance(value, dict):
            assert_trees_equal(actual[name], value)
        elif isinstance(value, np.ndarray | list | tuple):
            expected_array = np.asarray(value)
            assert isinstance(actual[name], np.ndarray)
            assert actual[name].shape == expected_array.shape
            assert actual[name].dtype.kind == expected_array.dtype.kind
            np.testing.assert_array_equal(actual[name], expected_array)
        else:
            assert type(actual[name]) is type(value) and actual[name] == value, name


def make_run(tmp_path: Path, name: str = "run") -> RunDirectory:
    return RunDirectory.create(
        tmp_path / name, runs_root=tmp_path, task_name="cartpole", task_yaml=TASK_YAML, seed=7
    )


def rollout(steps: int = 3, state_dim: int = 4, action_dim: int = 1, **overrides) -> dict:
    rng = np.random.default_rng(steps)
    record = dict(
        states=rng.normal(size=(steps + 1, state_dim)),
        observed=rng.normal(size=(steps + 1, state_dim)),
        actions=rng.normal(size=(steps, action_dim)),
        kind="random",
        policy_search=-1,
        dt=0.1,
        aborted=False,
    )
    return record | overrides


def remove_group(run: RunDirectory, path: str) -> None:
    """Delete a group by a repacking commit, as the learning benchmark drops an evaluation."""
    with h5py.File(run.path / "run.h5", "r") as handle:
        exists = path in handle
    if exists:
        run.files.commit(lambda handle: None, replacing=path)


# ---- layout ---------------------------------------------------------------------------------


def test_layout_of_a_new_run_and_of_a_rollout_is_exactly_as_documented(tmp_path):
    run = make_run(tmp_path)
    assert sorted(os.listdir(run.path)) == ["run.h5", "run.lock", "task.yaml"]
    assert run.task_yaml() == TASK_YAML
    record = rollout(steps=5, kind="policy", policy_search=0, dt=0.025, aborted=True)
    assert run.append_rollout(RolloutRecord(**record)) == 0
    with h5py.File(run.path / "run.h5", "r") as handle:
        assert set(handle.attrs) == {
            "pilco_version",
            "task",
            "seed",
            "created",
            "layout_version",
            "software",
            "cpus",
            "processor",
            "task_fingerprint",
            "checksum",
        }
        assert handle.attrs["task_fingerprint"] == hashlib.sha256(TASK_YAML.encode()).hexdigest()
        assert handle.attrs["pilco_version"] == __version__
        assert handle.attrs["task"] == "cartpole" and handle.attrs["seed"] == 7
        created = datetime.strptime(handle.attrs["created"], "%Y-%m-%dT%H:%M:%SZ")
        assert abs(created.replace(tzinfo=UTC) - datetime.now(UTC)).total_seconds() < 60
        assert set(handle) == {"rollouts", "searches"} and list(handle["searches"]) == []
        assert list(handle["rollouts"]) == ["000"]
        group = handle["rollouts/000"]
        assert set(group) == {"states", "observed", "actions"}
        assert {name: group[name].shape for name in group} == {
            "states": (6, 4),
            "observed": (6, 4),
            "actions": (5, 1),
        }
        assert all(group[name].dtype == np.float64 for name in group)
        assert all(
            group[name].fletcher32 and group[name].chunks == group[name].shape for name in group
        )
        np.testing.assert_array_equal(group["states"][()], record["states"])
        assert dict(group.attrs) == {
            "kind": "policy",
            "policy_search": 0,
            "dt": 0.025,
            "aborted": True,
            "complete": True,
            "checksum": group_digest(group).encode(),
        }
        for path in ("", "rollouts", "searches"):
            assert (
                handle[path or "/"].attrs["checksum"] == group_digest(handle[path or "/"]).encode()
            )
    assert run.attributes() == {
        "pilco_version": __version__,
        "task": "cartpole",
        "seed": 7,
        "created": run.attributes()["created"],
        "layout_version": 2,
        "software": software_versions(),
        "cpus": usable_cpus(),
        "processor": processor_description(),
        "task_fingerprint": hashlib.sha256(TASK_YAML.encode()).hexdigest(),
    }
    assert run.attributes()["software"].startswith("python 3.")
    assert "jax " in run.attributes()["software"]


def test_the_processor_is_described_by_its_model_and_vector_extensions(tmp_path):
    x86 = tmp_path / "x86"
    x86.write_text(
        "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 17\n"
        "model name\t: AMD EPYC 9B14\nflags\t\t: fpu sse4_2 avx avx2 fma avx512f avx512vl\n\n"
        "processor\t: 1\nmodel name\t: another\nflags\t\t: fpu\n"
    )
    assert processor_description(x86) == (
        "AMD EPYC 9B14 (family 25, model 17), sse4_2 avx avx2 fma avx512f avx512vl"
    )
    arm = tmp_path / "arm"
    arm.write_text("processor\t: 0\nFeatures\t: fp asimd evtstrm sve\nCPU part\t: 0xd40\n")
    assert processor_description(arm) == "0xd40, asimd sve"
    assert processor_description(tmp_path / "absent")  # falls back to platform's words


def test_rollouts_come_back_in_order_with_their_attributes(tmp_path):
    run = make_run(tmp_path)
    records = [rollout(steps=2 + index) for index in range(3)]
    records[2] |= dict(kind="policy", policy_search=1, aborted=True, dt=0.05)
    assert [run.append_rollout(RolloutRecord(**record)) for record in records] == [0, 1, 2]
    stored = RunDirectory.open(run.path).rollouts()
    assert [item.index for item in stored] == [0, 1, 2]
    for item, record in zip(stored, records, strict=True):
        for name in ("states", "observed", "actions"):
            np.testing.assert_array_equal(getattr(item, name), record[name])
        assert (item.kind, item.policy_search, item.dt, item.aborted) == (
            record["kind"],
            record["policy_search"],
            record["dt"],
            record["aborted"],
        )
    assert group_name(7) == "007" and group_name(1234) == "1234"


def test_inconsistent_rollouts_are_refused_and_leave_the_file_unchanged(tmp_path):
    run = make_run(tmp_path)
    run.append_rollout(RolloutRecord(**rollout()))
    before = (run.path / "run.h5").read_bytes()
    bad = [
        rollout(actions=np.zeros((4, 1))),  # steps of actions != steps of states - 1
        rollout(observed=np.zeros((3, 4))),
        rollout(kind="manual"),
        rollout(kind="policy", policy_search=-1),
        rollout(kind="random", policy_search=2),
        rollout(dt=0.0),
        rollout(state_dim=6),  # differs from the stored rollout
    ]
    for record in bad:
        with pytest.raises(ValueError):
            run.append_rollout(RolloutRecord(**record))
    assert (run.path / "run.h5").read_bytes() == before
    assert not (run.path / "run.h5.tmp").exists()
    # A rollout aborted at once has no actions at all and is still stored.
    assert run.append_rollout(RolloutRecord(**rollout(steps=0, aborted=True))) == 1


# ---- groups ---------------------------------------------------------------------------------


def test_nested_group_round_trip_with_attributes(tmp_path):
    run = make_run(tmp_path)
    rng = np.random.default_rng(0)
    tree = {
        "model": {
            "inputs": rng.normal(size=(30, 5)),
            "counts": np.arange(6, dtype=np.int32).reshape(2, 3),
            "mask": np.array([True, False, True]),
            "empty": np.zeros((0, 4)),
            "deeper": {"still": {"deeper": {"value": 2.5, "label": "ünïcode"}}},
        },
        "prediction": {"state_cov": rng.normal(size=(11, 4, 4)), "names": np.array(["x", "dx"])},
        "optimizer": {"objective": [3.0, 2.0, 1.5], "iterations": 3, "converged": False},
        "nothing": {},
    }
    attrs = {"seconds": 12.25, "line_searches": 4, "method": "L-BFGS", "ok": True, "v": [1, 2]}
    run.files.write_group("searches/000", tree, attrs)
    reopened = RunDirectory.open(run.path)
    assert_trees_equal(reopened.files.read_group("searches/000"), tree)
    read_attrs = reopened.files.group_attributes("searches/000")
    np.testing.assert_array_equal(read_attrs.pop("v"), [1, 2])
    assert read_attrs == {"seconds": 12.25, "line_searches": 4, "method": "L-BFGS", "ok": True}
    assert reopened.files.read_group("searches/000/model/deeper") == {
        "still": {"deeper": {"value": 2.5, "label": "ünïcode"}}
    }
    assert reopened.files.has_group("searches/000/model") and not reopened.files.has_group(
        "searches/001"
    )
    assert reopened.files.group_names("searches/000") == [
        "model",
        "nothing",
        "optimizer",
        "prediction",
    ]
    with pytest.raises(ValueError):
        run.files.write_group("searches/001", {"bad": None})
    with pytest.raises(ValueError):
        run.files.write_group("searches/001", {"a/b": 1.0})
    with pytest.raises(ValueError):
        run.files.write_group("searches/001", {"a": 1.0}, {"complete": True})
    assert not run.files.has_group("searches/001")


def test_rewrite_replace_delete_and_sorted_names(tmp_path):
    run = make_run(tmp_path)
    for index in (10, 2, 0, 1):
        run.files.write_group(f"searches/{group_name(index)}", {"index": index})
    run.files.write_group("searches/1000", {"index": 1000})
    assert run.files.group_names("searches") == ["000", "001", "002", "010", "1000"]
    assert run.files.group_names("") == ["rollouts", "searches"]
    run.files.write_group("searches/002", {"replaced": np.ones(3)}, {"note": "second"})
    assert_trees_equal(run.files.read_group("searches/002"), {"replaced": np.ones(3)})
    assert run.files.group_attributes("searches/002") == {"note": "second"}
    remove_group(run, "searches/010")
    remove_group(run, "searches/does-not-exist")
    assert run.files.group_names("searches") == ["000", "001", "002", "1000"]
    run.files.write_group("evaluation", {"returns": np.arange(4.0)})
    assert run.files.group_names("") == ["evaluation", "rollouts", "searches"]
    assert run.files.read_group("searches/000") == {"index": 0}
    with pytest.raises(KeyError):
        run.files.read_group("searches/010")
    with run.snapshot():  # reads inside see one state; writes inside still go to the current file
        run.files.write_group("evaluation", {"returns": np.arange(5.0)})
        run.files.write_group("evaluation", {"returns": np.arange(6.0)})
        run.files.write_group("searches/2000", {"first": 1})
        run.files.write_group("searches/2000", {"second": 2})
        remove_group(run, "searches/000")
        assert len(run.files.read_group("evaluation")["returns"]) == 4
        assert run.files.group_names("searches") == ["000", "001", "002", "1000"]
    assert len(run.files.read_group("evaluation")["returns"]) == 6
    assert run.files.group_names("searches") == ["001", "002", "1000", "2000"]
    assert run.files.read_group("searches/2000") == {"second": 2}


def test_replacing_and_deleting_groups_repacks_the_file(tmp_path):
    run = make_run(tmp_path)
    empty_size = (run.path / "run.h5").stat().st_size
    payload = np.random.default_rng(1).normal(size=25_000)  # 200 kB
    run.files.write_group("evaluation", {"returns": payload})
    one_copy = (run.path / "run.h5").stat().st_size
    for counter in range(10):
        run.files.write_group("evaluation", {"returns": payload + counter})
    assert (run.path / "run.h5").stat().st_size < 1.1 * one_copy
    np.testing.assert_array_equal(run.files.read_group("evaluation")["returns"], payload + 9)
    remove_group(run, "evaluation")
    assert (run.path / "run.h5").stat().st_size < empty_size + 10_000


def test_a_partly_written_group_is_damage(tmp_path):
    """Commits never leave one in run.h5; one that a writer modifying the file in place would
    leave is refused, naming it, and the run resumes from the groups before it."""
    run = make_run(tmp_path)
    run.append_rollout(RolloutRecord(**rollout()))
    run.files.write_group("searches/000", {"a": 1.0})
    run.close()
    with h5py.File(run.path / "run.h5", "r+") as handle:
        handle.create_group("searches/001/model").attrs["complete"] = True
        handle["searches/001"].attrs["complete"] = False
    with pytest.raises(PilcoUserError, match=r"searches/001 \(is marked incomplete"):
        RunDirectory.open(run.path)
    with RunDirectory.open(run.path, write=True, drop_damaged=True) as resumed:
        assert resumed.files.group_names("searches") == ["000"]
        assert "dropped searches from 001 on" in resumed.recovered
    assert len(RunDirectory.open(run.path).rollouts()) == 1


@st.composite
def trees(draw, depth: int = 0) -> dict:
    names = st.text(
        st.characters(codec="utf-8", exclude_characters="/.\x00"), min_size=1, max_size=6
    )
    leaves = st.one_of(
        st.floats(allow_nan=False),
        st.integers(-(2**62), 2**62),
        st.booleans(),
        st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=8),
        st.lists(st.floats(allow_nan=False), max_size=5).map(np.array),
        st.tuples(st.integers(0, 3), st.integers(0, 3)).map(
            lambda shape: np.arange(np.prod(shape), dtype=np.int16).reshape(shape)
        ),
    )
    children = leaves if depth >= 2 else st.one_of(leaves, trees(depth + 1))
    return draw(st.dictionaries(names, children, max_size=4))


@pytest.fixture(scope="module")
def shared_run_path(tmp_path_factory) -> Path:
    run = make_run(tmp_path_factory.mktemp("shared"))
    run.close()
    return run.path


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=trees())
def test_round_trip_of_generated_trees(shared_run_path, tree):
    with RunDirectory.open(shared_run_path) as run:
        run.files.write_group("searches/000", tree)
    assert_trees_equal(RunDirectory.open(shared_run_path).files.read_group("searches/000"), tree)


# ---- creating and opening -------------------------------------------------------------------


def test_create_refuses_to_overwrite(tmp_path):
    run = make_run(tmp_path)
    run.append_rollout(RolloutRecord(**rollout()))
    run.close()
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("keep me")
    (tmp_path / "a-file").write_text("keep me too")
    for name in ("run", "other", "a-file"):
        with pytest.raises(PilcoUserError, match="refusing to overwrite"):
            make_run(tmp_path, name)
    assert len(RunDirectory.open(tmp_path / "run").rollouts()) == 1
    assert (tmp_path / "other" / "notes.txt").read_text() == "keep me"
    assert (tmp_path / "a-file").read_text() == "keep me too"
    assert sorted(os.listdir(tmp_path)) == ["a-file", "other", "run"]  # no staging left behind
    (tmp_path / "empty").mkdir()
    assert make_run(tmp_path, "empty").attributes()["seed"] == 7
    with pytest.raises(PilcoUserError, match="cannot create a run directory"):
        make_run(tmp_path, "a-file/run")


def test_automatic_names_are_task_and_utc_stamp_and_never_collide(tmp_path):
    runs_root = tmp_path / "runs" / "nested"
    created = [
        RunDirectory.create(
            None, runs_root=runs_root, task_name="cart pole/v2", task_yaml=TASK_YAML, seed=1
        )
        for _ in range(3)
    ]
    names = [run.path.name for run in created]
    assert len(set(names)) == 3
    for name in names:
        assert re.fullmatch(r"cart-pole-v2-\d{8}T\d{6}Z(-\d+)?", name), name
        assert (runs_root / name).parent == runs_root
    assert all(RunDirectory.open(run.path).task_yaml() == TASK_YAML for run in created)


def test_automatic_names_keep_the_letters_of_any_script(tmp_path):
    decomposed = "Pe\u0301ndulo カートポール"  # "e" + combining acute accent
    run = RunDirectory.create(
        None, runs_root=tmp_path, task_name=decomposed, task_yaml=TASK_YAML, seed=1
    )
    assert re.fullmatch(r"P\u00e9ndulo-カートポール-\d{8}T\d{6}Z", run.path.name), run.path.name


def test_half_created_runs_of_dead_processes_are_removed(tmp_path):
    stale = tmp_path / ".old.creating-999999"
    stale.mkdir()
    (stale / "run.lock").write_text("999999\n")
    alive = make_run(tmp_path, "alive")  # still holds its lock: must survive as it is
    os.rename(alive.path, tmp_path / ".alive.creating-1")
    exited = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        check=True,
        capture_output=True,
        text=True,
    )
    (tmp_path / f".unlocked.creating-{int(exited.stdout)}").mkdir()  # killed before locking
    (tmp_path / f".window.creating-{os.getppid()}").mkdir()  # live, between mkdir and lock
    make_run(tmp_path, "new")
    assert sorted(os.listdir(tmp_path)) == [
        ".alive.creating-1",
        f".window.creating-{os.getppid()}",
        "new",
    ]


def test_opening_something_that_is_not_a_run_is_a_one_line_user_error(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "file").write_text("x")
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "task.yaml").write_text(TASK_YAML)
    (garbage / "run.h5").write_bytes(b"not an HDF5 file" * 100)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "task.yaml").write_text(TASK_YAML)
    with h5py.File(foreign / "run.h5", "w") as handle:
        handle.attrs["task"] = "cartpole"
    truncated = tmp_path / "truncated"
    make_run(tmp_path, "truncated").close()
    data = (truncated / "run.h5").read_bytes()
    (truncated / "run.h5").write_bytes(data[: len(data) // 3])
    for name in ("missing", "empty", "file", "garbage", "foreign", "truncated"):
        with pytest.raises(PilcoUserError) as raised:
            RunDirectory.open(tmp_path / name)
        message = str(raised.value)
        assert "\n" not in message and str(tmp_path / name) in message and ";" in message


def test_open_removes_a_stale_temporary_file(tmp_path):
    run = make_run(tmp_path)
    run.append_rollout(RolloutRecord(**rollout()))
    run.close()
    (run.path / "run.h5.tmp").write_bytes(b"half written")
    assert len(RunDirectory.open(run.path).rollouts()) == 1
    assert not (run.path / "run.h5.tmp").exists()


# ---- locking and crash safety ---------------------------------------------------------------


def start_writer(tmp_path: Path, run_path: Path, source: str) -> subprocess.Popen:
    script = tmp_path / "child.py"
    script.write_text(source)
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    return subprocess.Popen(
        [sys.executable, str(script), str(run_path)],
        stdout=subprocess.PIPE,
        stdin=subprocess.PIPE,
        text=True,
        env=env,
    )


def kill(process: subprocess.Popen) -> None:
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=10)
    process.stdout.close()
    process.stdin.close()


def test_a_second_writer_is_refused_and_a_dead_writers_lock_is_stale(tmp_path):
    run = make_run(tmp_path)
    run.append_rollout(RolloutRecord(**rollout()))
    run.close()
    holder_source = (
        "import sys\nfrom pathlib import Path\nfrom pilco_cli.store import RunDirectory\n"
        "run = RunDirectory.open(Path(sys.argv[1]), write=True)\nprint('locked', flush=True)\n"
        "sys.stdin.read()\n"
    )
    holder = start_writer(tmp_path, run.path, holder_source)
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(PilcoUserError, match=rf"written by process {holder.pid}") as raised:
        RunDirectory.open(run.path, write=True)
    assert "\n" not in str(raised.value)
    reader = RunDirectory.open(run.path)  # reading needs no lock
    assert len(reader.rollouts()) == 1 and reader.task_yaml() == TASK_YAML
    with pytest.raises(PilcoUserError):
        reader.append_rollout(RolloutRecord(**rollout()))
    with pytest.raises(PilcoUserError):
        reader.files.write_group("evaluation", {"a": 1.0})
    kill(holder)
    assert (run.path / "run.lock").read_text().strip() == str(holder.pid)  # left by the dead one
    with RunDirectory.open(run.path, write=True) as writer:
        assert writer.append_rollout(RolloutRecord(**rollout())) == 1
        with pytest.raises(PilcoUserError, match=rf"process {os.getpid()}"):
            RunDirectory.open(run.path).append_rollout(
                RolloutRecord(**rollout())
            )  # same process, other object
    assert (
        RunDirectory.open(run.path).append_rollout(RolloutRecord(**rollout())) == 2
    )  # released by `with`


def verify_run(run_path: Path) -> tuple[int, int]:
    """Check every group of a run against the writer's generators; return the group counts."""
    with RunDirectory.open(run_path).snapshot() as run:
        counts = verify_snapshot(run)
    with h5py.File(run_path / "run.h5", "r") as handle:  # no partial group at all, not just hidden
        for container in ("rollouts", "searches"):
            assert all(group.attrs["complete"] for group in handle[container].values())
    return counts


def verify_snapshot(run: RunDirectory) -> tuple[int, int]:
    stored = run.rollouts()
    assert [item.index for item in stored] == list(range(len(stored)))
    for item in stored:
        expected = WRITER["rollout_record"](item.index)
        for name in ("states", "observed", "actions"):
            np.testing.assert_array_equal(getattr(item, name), expected[name])
        assert (item.kind, item.policy_search, item.dt, item.aborted) == tuple(
            expected[name] for name in ("kind", "policy_search", "dt", "aborted")
        )
    searches = run.files.group_names("searches")
    assert searches == [group_name(index) for index in range(len(searches))]
    assert len(searches) <= max(len(stored) - 1, 0)  # the writer's schedule
    for name in searches:
        tree, attrs = WRITER["search_record"](int(name))
        assert_trees_equal(run.files.read_group(f"searches/{name}"), tree)
        assert run.files.group_attributes(f"searches/{name}") == attrs
    if run.files.has_group("evaluation"):
        evaluation = run.files.read_group("evaluation")
        assert_trees_equal(evaluation, WRITER["evaluation_record"](evaluation["counter"]))
        assert 0 <= len(stored) + len(searches) - evaluation["counter"] <= 3
    return len(stored), len(searches)


@pytest.mark.slow
def test_writer_killed_at_random_moments_never_loses_or_corrupts_anything(tmp_path):
    run = make_run(tmp_path)
    run.close()
    rng = np.random.default_rng(20240611)
    counts = [(0, 0)]
    killed_mid_write = replaced = 0
    for round_index in range(8):
        writer = start_writer(tmp_path, run.path, WRITER_SOURCE)
        if round_index == 0:
            time.sleep(0.05)  # during start-up, before the run is even opened
        else:
            assert writer.stdout.readline().strip() == "ready"
            deadline = time.monotonic() + rng.uniform(0.02, 0.4)
            with open(run.path / "run.h5", "rb") as committed:
                committed_bytes = committed.read()
                while time.monotonic() < deadline:
                    if round_index % 2 == 0:  # readers meanwhile see committed states only
                        verify_run(run.path)
                    time.sleep(0.001)
                committed.seek(0)
                assert committed.read() == committed_bytes  # a committed file is never modified
                replaced += (
                    os.fstat(committed.fileno()).st_ino != (run.path / "run.h5").stat().st_ino
                )
        if round_index % 2:  # make sure to hit a commit: a random moment after it began
            give_up = time.monotonic() + 20
            while not (run.path / "run.h5.tmp").exists():
                assert writer.poll() is None and time.monotonic() < give_up
                time.sleep(0.0001)
            time.sleep(rng.uniform(0.0, 0.002))
        kill(writer)
        killed_mid_write += (run.path / "run.h5.tmp").exists()
        counts.append(verify_run(run.path))
        assert min(np.subtract(counts[-1], counts[-2])) >= 0  # completed groups are never lost
        assert not (run.path / "run.h5.tmp").exists()  # cleaned up by open
    assert sum(counts[-1]) >= 8 and killed_mid_write >= 2 and replaced >= 3
    with RunDirectory.open(run.path, write=True) as resumed:  # appending continues
        index = resumed.append_rollout(RolloutRecord(**WRITER["rollout_record"](counts[-1][0])))
    assert index == counts[-1][0]
    assert verify_run(run.path)[0] == index + 1


class Died(BaseException):
    """Stands for the process stopping abruptly at the patched step."""


def die(*args, **kwargs):
    raise Died


@pytest.mark.parametrize("stage", ["copy", "dataset", "fsync", "replace"])
def test_a_write_stopped_at_any_stage_changes_nothing(tmp_path, monkeypatch, stage):
    run = make_run(tmp_path)
    run.append_rollout(RolloutRecord(**rollout()))
    run.files.write_group("evaluation", {"a": 1.0})
    before = (run.path / "run.h5").read_bytes()
    operations = {
        "append": lambda: run.append_rollout(RolloutRecord(**rollout())),
        "new group": lambda: run.files.write_group(
            "searches/000", {"b": np.ones(3), "c": {"d": 2}}
        ),
        "replace group": lambda: run.files.write_group("evaluation", {"a": 2.0, "e": 3.0}),
        "delete group": lambda: remove_group(run, "evaluation"),
    }
    if stage == "copy":
        monkeypatch.setattr("shutil.copyfile", die)
        monkeypatch.setattr("pilco_cli.durable.copy_except", die)
    elif stage == "dataset":
        monkeypatch.setattr("h5py.Group.create_dataset", die)
        del operations["delete group"]  # creates no dataset
    else:
        monkeypatch.setattr(f"os.{stage}", die)
    for name, operation in operations.items():
        with pytest.raises(Died):
            operation()
        assert (run.path / "run.h5").read_bytes() == before, name
    monkeypatch.undo()
    run.close()
    reopened = RunDirectory.open(run.path)
    assert not (run.path / "run.h5.tmp").exists()
    assert len(reopened.rollouts()) == 1 and reopened.files.group_names("searches") == []
    assert reopened.files.read_group("evaluation") == {"a": 1.0}
    assert reopened.append_rollout(RolloutRecord(**rollout())) == 1


CREATOR_SOURCE = textwrap.dedent(
    """
    import sys
    from pathlib import Path

    from pilco_cli.store import RunDirectory

    print("ready", flush=True)
    while True:
        RunDirectory.create(
            None, runs_root=Path(sys.argv[1]), task_name="cartpole", task_yaml="a: 1\\n", seed=1
        ).close()
    """
)


def test_a_creator_killed_at_random_moments_leaves_only_complete_runs(tmp_path):
    runs_root = tmp_path / "runs"
    rng = np.random.default_rng(3)
    for _ in range(2):
        creator = start_writer(tmp_path, runs_root, CREATOR_SOURCE)
        assert creator.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.1, 0.3))
        kill(creator)
    visible = [entry for entry in runs_root.iterdir() if not entry.name.startswith(".")]
    assert len(visible) >= 2
    for entry in visible:
        opened = RunDirectory.open(entry)
        assert opened.task_yaml() == "a: 1\n" and opened.attributes()["seed"] == 1
    RunDirectory.create(None, runs_root=runs_root, task_name="x", task_yaml="", seed=0).close()
    assert [entry.name for entry in runs_root.iterdir() if entry.name.startswith(".")] == []
