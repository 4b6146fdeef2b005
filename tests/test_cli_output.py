"""What the command line prints: help and tables at 80 columns, and the progress of ``train`` in
a log (stdout not a terminal): one flushed line per event, as it happens."""

from __future__ import annotations

import io
import itertools
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer
from rich.console import Console
from test_learn import _cheap_task

from pilco_cli.cli import app, main
from pilco_cli.progress import TrainDisplay, TrainLog, key_value_table, search_table
from pilco_cli.report import summary_rows
from pilco_cli.spec import load_task
from pilco_cli.spec.reference import task_rows

ROOT = Path(__file__).resolve().parents[1]
TASK_FILES = sorted(str(path) for path in (ROOT / "tasks").glob("*.yaml"))
WIDTH = 80
COMMANDS = sorted(typer.main.get_command(app).commands)  # type: ignore[attr-defined]
FILL = WIDTH - 2  # click fills help text to the terminal's width less 2 columns
STAMP = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ "


def _help(capsys, monkeypatch, *command: str) -> str:
    monkeypatch.setenv("COLUMNS", str(WIDTH))
    assert main([*command, "--help"]) == 0
    return capsys.readouterr().out


def _refilled(lines: list[str]) -> list[str]:
    """The pairs of lines of one paragraph where the next line's first word would have fit on
    the line before (a line break the formatter did not choose)."""
    early = []
    for before, after in itertools.pairwise(lines):
        if len(before.rstrip()) + 1 + len(after.split()[0]) <= FILL:
            early.append(f"{before!r} / {after!r}")
    return early


@pytest.mark.parametrize("command", [[], *([name] for name in COMMANDS)], ids=["pilco", *COMMANDS])
def test_help_at_80_columns_has_no_bool_and_refilled_paragraphs(
    capsys, monkeypatch, command: list[str]
) -> None:
    text = _help(capsys, monkeypatch, *command)
    assert "<bool>" not in text
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= WIDTH, text
    sections = [i for i, line in enumerate(lines) if re.fullmatch(r"[A-Z]\w+:", line)]
    early: list[str] = []
    # The description: paragraphs separated by blank lines, each filled to the width.
    paragraph: list[str] = []
    for line in [*lines[1 : sections[0] if sections else len(lines)], ""]:
        if line.strip():
            paragraph.append(line)
        else:
            early += _refilled(paragraph)
            paragraph = []
    # Options, arguments and commands: an item's help continues on more deeply indented lines.
    for start in sections:
        for before, after in itertools.pairwise(lines[start + 1 :]):
            if after.startswith("   ") and after.strip():
                early += _refilled([before, after])
    assert not early, "\n".join(early)
    # Every option's help text is there, unbroken but for the line breaks between its words.
    click_command = typer.main.get_command(app)
    for name in command:
        click_command = click_command.commands[name]  # type: ignore[attr-defined]
    flat = " ".join(text.split())
    for param in click_command.params:
        if getattr(param, "help", None):
            assert " ".join(param.help.split()) in flat, param.help


def test_task_tables_at_80_columns_break_no_key_value_or_unit(capsys, monkeypatch) -> None:
    monkeypatch.setenv("COLUMNS", str(WIDTH))
    assert main(["validate", *TASK_FILES]) == 0
    text = capsys.readouterr().out
    # The tables fit; the line that names each file is not wrapped (a path is not broken).
    assert max(len(line) for line in text.splitlines() if "valid task" not in line) <= WIDTH
    for path in TASK_FILES:
        for key, value, unit in task_rows(load_task(path)):
            assert f"│ {key} " in text, key
            for word in (*value.split(), *unit.split()):
                assert word in text, (key, word)


def _rendered(table) -> str:
    console = Console(file=io.StringIO(), width=WIDTH)
    console.print(table)
    return console.file.getvalue()  # type: ignore[attr-defined]


def test_result_tables_fit_80_columns_unbroken() -> None:
    # The widest figures a shipped task reaches (and more): 5-digit n, hours of search time.
    row = {
        "search": 39,
        "n": 12345,
        "horizon": 600,
        "interaction": "192.2",
        "gp": "1234.5",
        "policy": "12345.6",
        "iterations": 150,
        "V": "123.456",
        "final": "0.912 ± 0.045",
        "incurred": "12.34",
    }
    text = _rendered(search_table([row, row]))
    assert max(len(line) for line in text.splitlines()) <= WIDTH and "…" not in text
    line = next(line for line in text.splitlines() if "12345.6" in line)
    assert (
        line.split() == "39 12345 600 192.2 1234.5 12345.6 150 123.456 0.912 ± 0.045 12.34".split()
    )
    summary = {
        "interaction_time_s": 192.2,
        "total_interaction_s": 196.4,
        "learned_after_s": 118.3,
        "learned_after_trials": 31,
        "all_trials_successful_from": 27,
        "failure_rate": 0.019,
        "success_rate": 0.977,
        "V_predicted": 10.2,
        "V_empirical": 11.3,
        "rollouts": 10000,
    }
    rows = summary_rows(summary)
    text = _rendered(key_value_table("pendubot-20250101T000000Z: policy of search 39", rows))
    assert max(len(line) for line in text.splitlines()) <= WIDTH
    for name, value in rows:
        assert re.search(rf"│ {re.escape(name)} +│ +{re.escape(value)} │", text), name


EVENTS = [
    ("random_rollout", {"index": 0, "steps": 10, "interaction_s": 1.0}),
    ("search_start", {"search": 0, "n": 10, "horizon": 8}),
    ("gp_fit", {"search": 0, "seconds": 2.5, "n": 10}),
    *(
        ("policy_iteration", {"search": 0, "iteration": i, "objective": 9.0 - i / 100})
        for i in range(1, 22)
    ),
    (
        "search_done",
        {
            "search": 0,
            "horizon": 8,
            "next_horizon": 10,
            "policy_search_seconds": 40.5,
            "iterations": 21,
            "predicted_V": 8.986,
            "final_cost_mean": 0.195,
            "final_cost_std": 0.026,
        },
    ),
    (
        "policy_rollout",
        {
            "search": 0,
            "index": 1,
            "steps": 10,
            "incurred_cost": 7.5,
            "aborted": False,
            "seconds": 0.1,
            "interaction_s": 2.0,
        },
    ),
]
LOGGED = [
    "cartpole: training, 3 policy searches",
    "random rollout 0: 10 steps, interaction 1.0 s",
    "search 0: fitting the dynamics GP on 10 points, horizon 8 steps",
    "search 0: GP fitted in 2.5 s; policy search (compiling)",
    "search 0: policy search iteration 1, objective 8.9900",
    "search 0: policy search iteration 10, objective 8.9000",
    "search 0: policy search iteration 20, objective 8.8000",
    "search 0: policy search done in 40.5 s, 21 iterations, predicted V 8.986, "
    "A_T 0.195 ± 0.026; applying the policy",
    "search 0: horizon 8 -> 10 steps (its trial and the next search)",
    "search 0: trial done (rollout 1), 10 steps, incurred cost 7.50, interaction 2.0 s",
]


def test_the_log_is_one_line_per_event_then_the_table() -> None:
    out = io.StringIO()
    log = TrainLog("cartpole", 3, Console(file=out, width=WIDTH))
    with log:
        for kind, data in EVENTS:
            log(kind, data)
    lines = out.getvalue().splitlines()
    logged = len(LOGGED)
    assert all(re.match(STAMP, line) for line in lines[: logged + 1])
    assert [line[21:] for line in lines[:logged]] == LOGGED
    assert re.fullmatch(
        r"cartpole: 1/3 policy searches, interaction 2.0 s, wall time \d+ s", lines[logged][21:]
    )
    assert lines[logged + 1].strip() == "Policy searches"
    assert lines[logged + 4].split() == "0 10 8 2.0 2.5 40.5 21 8.986 0.195 ± 0.026 7.50".split()


def test_on_a_terminal_the_display_is_live() -> None:
    out = io.StringIO()
    display = TrainDisplay("cartpole", 3, Console(file=out, width=WIDTH, force_terminal=True))
    with display:
        for kind, data in EVENTS:
            display(kind, data)
    text = out.getvalue()
    assert "\x1b[" in text  # cursor movements and styles of the live view
    assert "search 0: trial done (rollout 1)" not in text  # the status line ends with the run
    assert "Policy searches" in text and "7.50" in text


@pytest.mark.slow
def test_train_logs_each_event_as_it_happens_and_interrupts_on_stderr(tmp_path: Path) -> None:
    # grow_below above any saturating cost: the horizon grows after every search.
    horizon = {"initial": 0.8, "max": 1.2, "grow_below": 1.5}
    task = _cheap_task(tmp_path / "task.yaml", horizon=horizon)
    log_path = tmp_path / "train.log"
    with log_path.open("w") as log:
        process = subprocess.Popen(
            [sys.executable, "-m", "pilco_cli.cli", "train", str(task), "--run-dir", "run"],
            stdout=log,
            stderr=subprocess.PIPE,
            cwd=tmp_path,
            env={**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": str(WIDTH)},
        )
    seen: dict[str, float] = {}  # line -> when it was first read from the file
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not any("search 1: fitting" in s for s in seen):
        if process.poll() is not None:
            pytest.fail(f"train ended early: {process.communicate()}")
        for line in log_path.read_text().splitlines():
            seen.setdefault(line, time.monotonic())
        time.sleep(0.1)
    assert process.poll() is None  # the lines were there while it ran
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=240)
    assert process.returncode == 130, stderr.decode()
    last = stderr.decode().splitlines()[-1]
    assert last.startswith("interrupted: everything completed is stored in ") and "--resume" in last
    text = log_path.read_text()
    assert "interrupted" not in text and "Traceback" not in stderr.decode()

    lines = text.splitlines()
    events = [line for line in lines if re.match(STAMP, line)]
    assert lines[: len(events)] == events  # every event is one whole line, then the table
    expected = [
        "cartpole-cheap: training, 2 policy searches",
        "random rollout 0: 10 steps",
        "search 0: fitting the dynamics GP on 10 points, horizon 8 steps",
        "search 0: GP fitted in",
        "search 0: policy search iteration 1,",
        "search 0: policy search done in",
        "search 0: horizon 8 -> 10 steps",
        "search 0: trial done (rollout 1), 10 steps",
        "search 1: fitting the dynamics GP on 20 points, horizon 10 steps",
    ]
    order = [
        next(i for i, line in enumerate(events) if line[21:].startswith(start))
        for start in expected
    ]
    assert order == sorted(order), events
    assert all(line in seen for line in events[: order[-1] + 1])  # read while train ran
    assert lines[len(events)].strip() == "Policy searches"
    assert max(len(line) for line in lines[len(events) :]) <= WIDTH  # the table


def test_rollout_progress_is_throttled_and_ends_with_the_last(monkeypatch) -> None:
    from pilco_cli import progress

    clock = iter([0.0, 1.0, 6.0, 7.0, 8.0])
    monkeypatch.setattr(progress.time, "monotonic", lambda: next(clock))
    lines: list[str] = []
    on_rollouts = progress.rollout_progress(lines.append)
    for done in (64, 128, 192, 200):
        on_rollouts(done, 200)
    assert lines == ["test rollouts: 128 of 200", "test rollouts: 200 of 200"]
