"""`pilco evaluate --system NAME=VALUE`: a learned policy tested on a system whose physical
parameters differ from the ones it learned on (model mismatch), and the refusal of a simulation
that diverges."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from benchmark_script import benchmark_script
from hypothesis import given
from hypothesis import strategies as st

from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.errors import PilcoUserError
from pilco_cli.evaluate import evaluate_run, parse_system_changes
from pilco_cli.spec import load_task, task_on_changed_system
from pilco_cli.store import RunDirectory

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def evaluated(cheap_trained_run, tmp_path_factory) -> Path:
    """A copy of the session's cheap cart-pole run (conftest.py), evaluated on 20 rollouts."""
    run = tmp_path_factory.mktemp("robustness") / "run"
    shutil.copytree(cheap_trained_run[1], run)
    assert main(["evaluate", str(run), "--rollouts", "20"]) == 0
    return run


def _evaluated(run: Path, capsys, *options: str) -> dict:
    capsys.readouterr()
    assert main(["evaluate", str(run), "--rollouts", "20", "--json", *options]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_systems_own_values_reproduce_the_plain_evaluation(evaluated, capsys) -> None:
    plain = _evaluated(evaluated, capsys)
    own = _evaluated(evaluated, capsys, "--system", "m2=0.5", "--system", "l=0.6")
    assert own.pop("system_changes") == {"m2": 0.5, "l": 0.6}
    assert own == plain


def test_a_heavier_pendulum_changes_the_rollouts_not_the_prediction(evaluated, capsys) -> None:
    stored = RunDirectory.open(evaluated).evaluation()
    with RunDirectory.open(evaluated) as run:
        changed = evaluate_run(run, rollouts=20, system_changes={"m2": 0.65})
    # Same start states and measurement noise (same seed), other dynamics from the first step.
    np.testing.assert_array_equal(changed.states[:, 0], stored.states[:, 0])
    assert not np.allclose(changed.states[:, 1:], stored.states[:, 1:])
    np.testing.assert_array_equal(changed.predicted_cost_mean, stored.predicted_cost_mean)
    assert changed.summary["system_changes"] == {"m2": 0.65}
    # The printed evaluation is not stored: the run keeps the one of its own system.
    capsys.readouterr()
    assert main(["evaluate", str(evaluated), "--rollouts", "20", "--system", "m2=0.65"]) == 0
    shown = " ".join(capsys.readouterr().out.split())
    assert "on the system with m2=0.65 (not stored)" in shown
    np.testing.assert_array_equal(RunDirectory.open(evaluated).evaluation().states, stored.states)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--system", "m9=1"], "'m9' is not a physical parameter of the cartpole; change one of"),
        (["--system", "m2=heavy"], "--system m2: 'heavy' is not a finite number"),
        (["--system", "m2=nan"], "'nan' is not a finite number"),
        (["--system", "m2"], "'m2' is not NAME=VALUE"),
        (["--system", "m2=-1"], "--system: system.m2: must be greater than 0"),
        (["--system", "m2=1", "--system", "m2=2"], "'m2' is changed twice"),
        (["--system", "m2=1", "--all-searches"], "pass one of --all-searches and --system"),
        (["--system", "g=1e20"], "the simulation diverged: the state of rollout 0 is not finite"),
    ],
)
def test_bad_changes_are_one_line_exit_2(evaluated, capsys, options, message) -> None:
    capsys.readouterr()
    code = main(["evaluate", str(evaluated), "--rollouts", "5", *options])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert len(err.splitlines()) == 1 and message in err, err


def test_a_system_outside_pilco_has_no_parameters_to_change() -> None:
    task = load_task(ROOT / "tasks" / "cartpole-hardware-socket.yaml")
    with pytest.raises(PilcoUserError, match="a socket system runs outside pilco"):
        task_on_changed_system(task, {"m2": 0.55}, where="--system")


def test_a_diverging_training_simulation_is_refused(tmp_path: Path, capsys) -> None:
    task = tmp_path / "task.yaml"
    task.write_text(f"extends: {ROOT / 'tasks' / 'cartpole.yaml'}\nsystem: {{g: 1.0e+20}}\n")
    capsys.readouterr()
    assert main(["simulate", str(task), "--run-dir", str(tmp_path / "run")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "system (cartpole): the simulation diverged" in err


@given(st.lists(st.text(max_size=12), max_size=4))
def test_any_change_text_parses_to_finite_numbers_or_is_refused(texts) -> None:
    try:
        changes = parse_system_changes(texts)
    except PilcoUserError as error:
        assert "\n" not in error.one_line()
        return
    assert len(changes) == len(texts)
    assert all(name.isidentifier() and math.isfinite(v) for name, v in changes.items())


def test_the_robustness_benchmark_tabulates_each_scaled_parameter(evaluated, capsys) -> None:
    """benchmarks/robustness.py: the own system's column is the plain evaluation's success."""
    robustness = benchmark_script("robustness")

    plain = _evaluated(evaluated, capsys)
    row = robustness.robustness(evaluated, [("m2", [0.9, 1.1])], rollouts=20, stopping=None)
    assert list(row["variants"]) == ["own", "m2 x0.9", "m2 x1.1"]
    assert row["variants"]["own"]["success_rate"] == pytest.approx(plain["success_rate"])
    assert row["variants"]["m2 x1.1"]["system_changes"] == {"m2": pytest.approx(0.55)}
    table = robustness.markdown([row, row], rollouts=20, stopping=None)
    assert "| run | search | own | m2 x0.9 | m2 x1.1 |" in table
    assert table.count("| median |") == 1 and table.count("| worst |") == 1
