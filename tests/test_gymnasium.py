"""Gymnasium environments (``system.kind: gymnasium``, docs/gymnasium.md): dt and limits from the
environment, the state read and the start written as the task says (checked against Pendulum-v1's
own equations and MuJoCo's state), the cost's distance equal to the evaluation's, episodes the
environment ends as aborts, one-line errors, and a cheap run end to end."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.context import build_context
from pilco_cli.spec import load_task
from pilco_cli.store import RunDirectory
from pilco_cli.systems import simulate

ROOT = Path(__file__).resolve().parent.parent
PENDULUM = ROOT / "tasks" / "gym-pendulum.yaml"
INVERTED = ROOT / "tasks" / "mujoco-inverted-pendulum.yaml"
DOUBLE = ROOT / "tasks" / "mujoco-inverted-double-pendulum.yaml"
ENVIRONMENT_TASKS = [PENDULUM, INVERTED, DOUBLE]


def changed(tmp_path: Path, source: Path, change) -> Path:
    data = yaml.safe_load(source.read_text())
    change(data)
    path = tmp_path / source.name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("path", "dt", "u_max"), [(PENDULUM, 0.05, 2.0), (INVERTED, 0.04, 3.0), (DOUBLE, 0.05, 1.0)]
)
def test_dt_and_limits_come_from_the_environment(path: Path, dt: float, u_max: float) -> None:
    task = load_task(path)
    assert task.dt == dt and task.control.u_max == (u_max,)
    assert "dt" not in yaml.safe_load(path.read_text())


def rollout(context, actions: np.ndarray, x0: np.ndarray):
    return simulate(
        context.system,
        context.params,
        x0[None],
        lambda observed, t: actions[t][None],
        len(actions),
        context.dt,
        "zero_order",
        0.0,
        np.random.default_rng(0),
    )


def test_pendulum_follows_its_own_equations_with_scaled_actions(tmp_path: Path) -> None:
    path = changed(tmp_path, PENDULUM, lambda d: d["system"]["actions"][0].update(scale=0.5))
    context = build_context(load_task(path))
    assert context.u_max[0] == 4.0  # the environment's 2 N m over the scale 0.5
    actions = np.random.default_rng(1).uniform(-4, 4, size=(30, 1))
    x0 = np.array([0.3, 2.0])  # [dtheta, theta]
    got = rollout(context, actions, x0)
    # Gymnasium's Pendulum-v1: thdot += (3 g / (2 l) sin th + 3 / (m l^2) u) dt, clipped to
    # +-8; th += thdot dt; with g = 10, m = l = 1 and the torque clipped to +-2.
    dtheta, theta = x0
    expected = [x0]
    for u in actions[:, 0]:
        torque = np.clip(0.5 * u, -2, 2)
        dtheta = np.clip(dtheta + (3 * 10 / 2 * math.sin(theta) + 3 * torque) * 0.05, -8, 8)
        theta = theta + dtheta * 0.05
        expected.append([dtheta, theta])
    np.testing.assert_allclose(got.states[0], expected, atol=1e-5)  # float32 inside the env
    assert got.length[0] == 30 and not got.aborted[0]


def test_mujoco_starts_where_the_task_says_and_ends_where_the_environment_does() -> None:
    context = build_context(load_task(INVERTED))
    x0 = np.array([0.05, 0.1, -0.2, 0.3])
    got = rollout(context, np.full((50, 1), 3.0), x0)
    np.testing.assert_allclose(got.states[0, 0], x0, atol=1e-12)  # written with set_state
    length = got.length[0]
    assert got.aborted[0] and 1 <= length < 50  # pushed over: |theta| > 0.2 ends the episode
    assert abs(got.states[0, length, 1]) > 0.2 and np.all(np.isnan(got.states[0, length + 1 :]))


@pytest.mark.parametrize("path", ENVIRONMENT_TASKS, ids=lambda path: path.stem)
def test_the_cost_measures_the_distance_the_evaluation_measures(path: Path) -> None:
    task = load_task(path)
    context = build_context(task)
    states = np.random.default_rng(2).normal(size=(200, len(task.state_layout.state_names)))
    states *= 2.0
    distance = context.system.tip_distance(states, context.params)
    cost = context.setup.cost.of_states(states[:, list(context.learned_indices)])
    width = task.cost.width
    np.testing.assert_allclose(cost, 1 - np.exp(-(distance**2) / (2 * width**2)), atol=1e-12)
    target = np.array([0.0 if t is None else t for t in task.cost.target])
    assert context.system.tip_distance(target, context.params) == 0.0


BAD = [
    ("unknown-id", lambda d: d["system"].update(id="NoSuchEnv-v9"),
     "system.id: Gymnasium cannot make"),
    ("bad-read", lambda d: d["system"]["states"][0].update(read="unwrapped.nothing[0]"),
     "system.states.0.read: unwrapped.nothing[0] of Pendulum-v1 is not a number"),
    ("obs-start", lambda d: d["system"]["states"][0].update(read="obs[2]"),
     "start: task writes each state"),
    ("actions", lambda d: d["system"]["actions"].append({"name": "more"}),
     "system.actions: 2 given, the environment has 1"),
    ("dt", lambda d: d.update(dt=0.1), "dt: 0.1 s is not the environment's 0.05 s per step"),
    ("no-scale", lambda d: d["system"]["states"][1].update(scale=0.0), "no entry has a scale"),
    ("hold", lambda d: d["control"].update(hold="first_order"), "control.hold"),
    ("delay", lambda d: d["control"].update(delay=0.01), "control.delay: the Pendulum_v1 holds"),
    ("over-limit", lambda d: d["control"].update(u_max=[3.0]),
     "over the Pendulum_v1's torque limit"),
]  # fmt: skip


@pytest.mark.parametrize(("change", "message"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_environment_tasks_are_one_line_exit_2(tmp_path: Path, capsys, change, message) -> None:
    path = changed(tmp_path, PENDULUM, change)
    code = main(["validate", str(path)])
    err = capsys.readouterr().err.splitlines()
    assert code == EXIT_BAD_INPUT and len(err) == 1, err
    assert err[0].startswith(f"pilco: error: {path}: ") and message in err[0], err[0]


def test_without_gymnasium_the_fix_is_the_extra(tmp_path: Path, capsys, monkeypatch) -> None:
    from pilco_cli import environments

    monkeypatch.setattr(environments, "_MADE", {})
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "gymnasium" else real(name)
    )
    assert main(["validate", str(PENDULUM)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "needs Gymnasium, which is not installed" in err and "pip install -e '.[gym]'" in err


def test_a_cheap_run_trains_evaluates_and_reports(tmp_path: Path, capsys, monkeypatch) -> None:
    def cheap(d: dict) -> None:
        d.update(policy_searches=2, horizon={"initial": 0.4, "max": 0.4})
        d["random_rollouts"]["duration"] = 0.4
        d["optimizer"] = {"policy_iterations": 10, "gp_iterations": 30}
        d["evaluation"].update(rollouts=10, duration=0.4)

    path = changed(tmp_path, INVERTED, cheap)
    monkeypatch.chdir(tmp_path)
    run_dir = tmp_path / "run"
    assert main(["train", str(path), "--run-dir", str(run_dir)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run_dir)]) == 0
    assert "test rollouts: 10 of 10" in capsys.readouterr().err  # progress of a long evaluation
    run = RunDirectory.open(run_dir)
    assert [r.kind for r in run.rollouts()] == ["random", "policy", "policy"]
    states = run.evaluation().states
    assert states.shape == (10, 11, 4)
    # every test rollout starts from its own draw of p(x_0), written into the environment
    assert len({tuple(s) for s in states[:, 0]}) == 10


def test_rollouts_in_lockstep_are_the_rollouts_one_by_one(monkeypatch) -> None:
    context = build_context(load_task(INVERTED))
    x0 = np.random.default_rng(3).multivariate_normal(np.zeros(4), 1e-4 * np.eye(4), 5)
    gain = np.array([[1.0, 20.0, 1.0, 2.0]])

    def controller(observed: np.ndarray, t: int) -> np.ndarray:
        return np.clip(observed @ gain.T, -3, 3)

    def run():
        rng = np.random.default_rng(0)
        return simulate(
            context.system, context.params, x0, controller, 30, context.dt, "zero_order", 0.0, rng
        )

    together = run()
    monkeypatch.setattr(context.system, "parallel_sessions", 1)
    one_by_one = run()
    np.testing.assert_array_equal(together.states, one_by_one.states)
    np.testing.assert_array_equal(together.length, one_by_one.length)
    np.testing.assert_allclose(together.states[:, 0], x0, atol=1e-12)
