"""Command-line arguments: every value of every option gives exit 0, or exit 2 with one line on
stderr (what, where, how to fix), never a traceback.

One cheap trained run serves the whole module (a copy of the session's: two searches on the cheap
cart-pole, evaluated on 12-step rollouts).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.errors import PilcoUserError
from pilco_cli.evaluate import JSON_DIGITS, JSON_KEYS, rollout_count
from pilco_cli.spec import limits

SEED_LIMIT = 2**63  # seeds are 0..2**63-1


@pytest.fixture(scope="module")
def trained(cheap_trained_run, tmp_path_factory) -> tuple[Path, Path]:
    """(task file, trained and evaluated run directory): a copy of the session's cheap run
    (conftest.py), searches 0 and 1."""
    task, source = cheap_trained_run
    run = tmp_path_factory.mktemp("arguments") / "run"
    shutil.copytree(source, run)
    assert main(["evaluate", str(run), "--rollouts", "5"]) == 0
    return task, run


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main([str(arg) for arg in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code: int, err: str) -> str:
    assert code == EXIT_BAD_INPUT, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pilco: error: "), err
    return lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["evaluate", "RUN", "--seed", "-1"], "--seed: -1 is outside 0..9223372036854775807"),
        (["evaluate", "RUN", "--seed", str(SEED_LIMIT)], "pass 0..9223372036854775807"),
        (
            ["evaluate", "RUN", "--rollouts", "99999999999999999999"],
            "--rollouts: 99999999999999999999 is outside 1..10,000",
        ),
        (["evaluate", "RUN", "--rollouts", "0"], "pass 1..10,000"),
        (["evaluate", "RUN", "--search", "2"], "search 2 does not exist (searches 0..1)"),
        (["evaluate", "RUN", "--search", "-1"], "; pass --search 0..1"),
        (["evaluate", "RUN", "--rollouts", "many"], "Invalid value for '--rollouts'"),
        (["simulate", "TASK", "--rollouts", str(10**30)], "--rollouts: 1" + "0" * 30),
        (["simulate", "TASK", "--rollouts", "1001"], "outside 1..1000"),
        (["simulate", "TASK", "--seed", str(SEED_LIMIT)], "--seed: 9223372036854775808"),
        (["train", "TASK", "--seed", "-5"], "see 'Limits' in docs/task-reference.md"),
        (["report", "RUN", "--out", "RUN/run.h5"], "run.h5: is not a directory; pass --out"),
        (["report", "RUN", "--out", "/proc/nope"], "/proc/nope: cannot create the report"),
        (["report", "RUN", "--out", "RUN/run.h5/sub"], "cannot create the report directory"),
    ],
)
def test_bad_arguments_are_one_line_exit_2(capsys, trained, args, message: str) -> None:
    task, run = trained
    args = [a.replace("RUN", str(run)).replace("TASK", str(task)) for a in args]
    line = one_line_error(*run_cli(capsys, *args)[::2])
    assert message.replace("RUN", str(run)) in line


def test_a_new_report_directory_is_created(capsys, trained, tmp_path: Path) -> None:
    _, run = trained
    out_dir = tmp_path / "new" / "report"
    code, out, err = run_cli(capsys, "report", run, "--out", out_dir)
    assert (code, err) == (0, "") and len(out.splitlines()) == 4
    if os.geteuid() != 0:  # root may write anywhere
        out_dir.chmod(0o500)
        try:
            line = one_line_error(*run_cli(capsys, "report", run, "--out", out_dir)[::2])
        finally:
            out_dir.chmod(0o700)
        assert line.endswith(
            "report: the report directory is not writable; pass --out a new "
            "directory, or an existing one you may write to"
        )


def test_evaluate_json_names_the_search_and_rounds(capsys, trained) -> None:
    _, run = trained
    code, out, err = run_cli(capsys, "evaluate", run, "--json", "--rollouts", "7", "--seed", "0")
    assert (code, err) == (0, "")
    result = json.loads(out)
    assert list(result) == list(JSON_KEYS) and result["search"] == 1 and result["rollouts"] == 7
    for key, value in result.items():
        if isinstance(value, float):
            assert value == float(f"{value:.{JSON_DIGITS}g}"), key
    code, out, _ = run_cli(capsys, "evaluate", run, "--search", "0", "--rollouts", "3")
    assert code == 0 and "policy of search 0" in out


def test_test_rollouts_are_bounded_by_count_and_by_steps() -> None:
    assert rollout_count(None, 1000, 600) == 1000
    assert rollout_count(limits.MAX_TEST_ROLLOUTS, 1000, 1000) == limits.MAX_TEST_ROLLOUTS
    with pytest.raises(PilcoUserError, match=r"9,000 rollouts of 1,200 steps .* pass 1\.\.8,333"):
        rollout_count(9000, 1000, 1200)
    with pytest.raises(PilcoUserError, match=r"^evaluation.rollouts: 0 is outside"):
        rollout_count(None, 0, 10)


def test_the_help_states_the_limits(capsys) -> None:
    """The bounds written in the options' help are those of spec.limits."""
    assert limits.MAX_INTEGER == 2**63 - 1 and limits.MAX_TRIALS == 1000
    assert (limits.MAX_TEST_ROLLOUTS, limits.MAX_TEST_SAMPLES) == (10_000, 10_000_000)
    texts = {}
    for command in ("simulate", "train", "evaluate"):
        assert main([command, "--help"]) == 0
        texts[command] = " ".join(capsys.readouterr().out.split())
    assert all("0..2**63-1" in text for text in texts.values())
    assert "random rollouts, 1..1000" in texts["simulate"]
    assert "1..10000, and R times the steps" in texts["evaluate"]
    assert "at most 10,000,000" in texts["evaluate"]


INTEGERS = st.one_of(
    st.integers(-3, 3),
    st.sampled_from([999, 1000, 1001, 9999, 10_000, 10_001, 2**63 - 1, 2**63, -(2**63), 10**20]),
    st.integers(-(2**70), 2**70),
)
VALUES = st.one_of(
    INTEGERS.map(str),
    st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=6),
)
# Each command with the integer options it takes. simulate and train write into the trained
# run's directory, which they refuse after checking their options (exit 2 at the latest there):
# the test never starts a training or a large simulation.
OPTIONS = {
    "simulate": ("--seed", "--rollouts"),
    "train": ("--seed",),
    "evaluate": ("--seed", "--rollouts", "--search"),
}


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_any_option_value_is_exit_0_or_one_line_exit_2(capsys, trained, data) -> None:
    task, run = trained
    command = data.draw(st.sampled_from(sorted(OPTIONS)))
    names = data.draw(st.lists(st.sampled_from(OPTIONS[command]), min_size=1, unique=True))
    options = [item for name in names for item in (name, data.draw(VALUES, label=name))]
    if command == "evaluate":
        args = ["evaluate", run, *options]
    else:
        args = [command, task, "--run-dir", run, *options]
    code, _, err = run_cli(capsys, *args)
    event(f"{command}: exit {code}")
    assert code in (0, EXIT_BAD_INPUT), err
    if code == 0:
        assert err == ""
        assert command == "evaluate"
    else:
        one_line_error(code, err)
