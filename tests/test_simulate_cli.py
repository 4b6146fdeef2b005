"""`pilco simulate`: random rollouts into a new run directory, re-integrated independently."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pilco_cli.cli import main
from pilco_cli.spec import load_task
from pilco_cli.store import RunDirectory
from pilco_cli.systems import get_system

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("task_name", ["cartpole", "cartpole-first-order-hold"])
def test_simulated_states_reintegrate_from_their_actions(task_name: str, tmp_path: Path) -> None:
    task_path = ROOT / "tasks" / f"{task_name}.yaml"
    assert main(["simulate", str(task_path), "--run-dir", str(tmp_path / "run")]) == 0
    task = load_task(task_path)
    system = get_system(task.system.kind)
    params = task.system_params(system.params_type)
    with RunDirectory.open(tmp_path / "run") as run:
        (rollout,) = run.rollouts()
    assert rollout.kind == "random" and rollout.policy_search == -1
    assert rollout.states.shape == (task.steps(task.random_rollouts.duration) + 1, 4)
    assert np.all(np.abs(rollout.actions) <= task.control.u_max[0])
    noise = rollout.observed - rollout.states
    std = task.measurement_noise[0]
    assert 0.5 * std < noise.std() < 2 * std  # the task's measurement noise

    dt = rollout.dt
    state = rollout.states[0]
    previous = np.zeros(rollout.actions.shape[1])
    for t, action in enumerate(rollout.actions):
        start = previous if task.control.hold == "first_order" else action

        def rhs(tau, x, start=start, end=action):
            u = start + (end - start) * tau / dt
            return system.dxdt(x, u, params)

        solution = solve_ivp(rhs, (0.0, dt), state, method="DOP853", rtol=1e-12, atol=1e-12)
        state = solution.y[:, -1]
        np.testing.assert_allclose(rollout.states[t + 1], state, rtol=0, atol=1e-6)
        state = rollout.states[t + 1]
        previous = action


def test_simulate_refuses_an_existing_run_directory(tmp_path: Path, capsys) -> None:
    task = str(ROOT / "tasks" / "cartpole.yaml")
    assert main(["simulate", task, "--run-dir", str(tmp_path / "run")]) == 0
    before = (tmp_path / "run" / "run.h5").read_bytes()
    capsys.readouterr()
    assert main(["simulate", task, "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run" in err[0]
    assert (tmp_path / "run" / "run.h5").read_bytes() == before


def test_simulate_rollouts_option_and_seed(tmp_path: Path) -> None:
    task = str(ROOT / "tasks" / "cartpole.yaml")
    assert main(["simulate", task, "--run-dir", str(tmp_path / "a"), "--rollouts", "3"]) == 0
    assert main(["simulate", task, "--run-dir", str(tmp_path / "b"), "--seed", "7"]) == 0
    with RunDirectory.open(tmp_path / "a") as a, RunDirectory.open(tmp_path / "b") as b:
        assert len(a.rollouts()) == 3
        assert b.attributes()["seed"] == 7
        assert not np.allclose(a.rollouts()[0].actions, b.rollouts()[0].actions)
