"""Plug-in systems (``system.kind: python``, docs/plugins.md): the shipped example's physics
against an independent ODE solver and its energy, loading from the task file's directory, the
one-line errors of a broken plug-in, discrete plug-ins, and the shipped systems passing the
same behaviour check."""

from __future__ import annotations

import math
import pickle
import uuid
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.context import build_context, run_context
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import dump_task, load_task, parse_task
from pilco_cli.store import RunDirectory
from pilco_cli.systems import SYSTEM_KINDS, get_system, simulate, step, system_of
from pilco_cli.systems.plugin import check_behaviour

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "plugin-pendulum"
EXAMPLE_TASK = EXAMPLE / "task.yaml"


def example_system():
    task = load_task(EXAMPLE_TASK)
    system = system_of(task.system)
    return task, system, task.system_params(system.params_type)


# --- The shipped example ------------------------------------------------------------------------


def test_the_example_validates_and_takes_its_limit_from_the_plugin() -> None:
    task, system, params = example_system()
    assert system.kind == task.system_kind == "frictional_pendulum"
    assert task.system.path == str(EXAMPLE.resolve())
    assert task.control.u_max == (2.5,)  # the actuator's limit, not written in the task
    assert task.state_layout.state_names == ("dtheta", "theta")
    assert task.state_layout.angle_names == ("theta",)
    assert (params.m, params.c, params.w_c) == (1.0, 0.05, 0.05)  # task value and a default


def test_the_example_integrates_as_an_independent_solver_does() -> None:
    _, system, params = example_system()
    x0 = np.array([[0.5, 0.3], [-2.0, 3.0]])
    action = np.array([[1.0], [-2.0]])
    got = step(system, params, x0, action, 0.1)
    for start, u, end in zip(x0, action, got, strict=True):

        def derivative(t, x, u=u):
            inertia = params.m * params.l**2 / 3
            dtheta, theta = x
            friction = params.b * dtheta + params.c * math.tanh(dtheta / params.w_c)
            gravity = params.m * params.g * params.l / 2 * math.sin(theta)
            return [(u[0] - friction - gravity) / inertia, dtheta]

        reference = solve_ivp(derivative, (0, 0.1), start, method="DOP853", rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(end, reference.y[:, -1], atol=1e-8)


def test_friction_only_takes_energy_and_without_it_energy_is_kept() -> None:
    _, system, params = example_system()
    x0 = np.array([[3.0, 0.2], [-1.0, 2.5]])
    rng = np.random.default_rng(0)

    def unforced(observed, t):
        return np.zeros((observed.shape[0], 1))

    for friction, conserved in ((params, False), (params.__class__(b=0.0, c=0.0), True)):
        rollouts = simulate(system, friction, x0, unforced, 50, 0.1, "zero_order", 0.0, rng)
        energy = system.energy(rollouts.states, friction)
        if conserved:
            np.testing.assert_allclose(energy, energy[:, :1] * np.ones_like(energy), atol=1e-8)
        else:
            assert np.all(np.diff(energy, axis=1) < 1e-12)
            assert np.all(energy[:, -1] < energy[:, 0] - 0.1)


def test_the_example_simulates_trains_and_reads_back_from_elsewhere(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    data = yaml.safe_load(EXAMPLE_TASK.read_text())
    data.update(policy_searches=1, horizon={"initial": 0.5, "max": 0.5})
    data["policy"] = {"kind": "linear"}
    data["random_rollouts"]["duration"] = 0.5
    data["optimizer"] = {"policy_iterations": 3, "gp_iterations": 20}
    data["evaluation"].update(rollouts=10, duration=0.5)
    data["system"]["path"] = str(EXAMPLE)
    task_file = tmp_path / "cheap.yaml"
    task_file.write_text(yaml.safe_dump(data))
    monkeypatch.chdir(tmp_path)
    run_dir = tmp_path / "run"
    assert main(["train", str(task_file), "--run-dir", str(run_dir)]) == 0
    assert main(["evaluate", str(run_dir)]) == 0
    capsys.readouterr()
    stored = RunDirectory.open(run_dir)
    resolved = yaml.safe_load(stored.task_yaml())["system"]
    assert resolved["path"] == str(EXAMPLE.resolve())  # absolute: the run reads back anywhere
    assert resolved["params"] == {"m": 1.0, "l": 1.0, "b": 0.01, "c": 0.05, "w_c": 0.05, "g": 9.82}
    monkeypatch.chdir(ROOT)
    context = run_context(stored)
    assert context.system.kind == "frictional_pendulum"
    assert stored.evaluation().states.shape == (10, 6, 2)
    assert main(["report", str(run_dir), "--animate"]) == 0
    assert (run_dir / "report" / "animation.gif").stat().st_size > 1000


def test_plugin_parameters_pickle_as_ray_sends_them() -> None:
    params = example_system()[2]
    assert pickle.loads(pickle.dumps(params)) == params
    assert type(params).__name__ == "FrictionalPendulumParams"


@pytest.mark.parametrize("kind", SYSTEM_KINDS)
def test_the_shipped_systems_pass_the_plugin_behaviour_check(kind: str) -> None:
    system = get_system(kind)
    check_behaviour(system, system.default_params(), kind, "system")


# --- Broken plug-ins: one line, exit 2 ----------------------------------------------------------

GOOD = """
import math
import numpy as np
from pilco_cli.catalog import Action, Parameter, State, SystemDescription
from pilco_cli.systems import CostGeometry, System

DESCRIPTION = SystemDescription(
    kind="wheel",
    description="A flywheel turned by a torque.",
    states=(State("w", "rad/s", "Rate."), State("a", "rad", "Angle.", angle=True, target=1.0)),
    actions=(Action("torque", "N m", "Torque.", "u", limit=2.0),),
    parameters=(Parameter("J", 1.0, "kg m^2", "Inertia."),),
)


class Wheel(System):
    catalog_entry = DESCRIPTION

    def dxdt(self, state, action, params):
        return np.stack([action[..., 0] / params.J, state[..., 0]], axis=-1)

    def tip_distance(self, state, params):
        a = state[..., 1]
        return np.hypot(np.sin(a) - math.sin(1.0), np.cos(a) - math.cos(1.0))

    def cost_geometry(self, params):
        return CostGeometry(np.array([[0.0, 1.0]]), (2, 3), np.eye(2))
"""

RENAMED = "DESCRIPTION = dataclasses.replace(DESCRIPTION, kind='cartpole')"
BROKEN = [
    ("missing-module", None, {"entry": "no_such_module_xyz:Wheel"},
     "system.entry: plug-in module 'no_such_module_xyz' is not found"),
    ("bad-entry", None, {"entry": "wheel.Wheel"}, "system.entry"),
    ("raises", "raise RuntimeError('no licence')", {}, "raised RuntimeError: no licence"),
    ("imports-missing", "import no_such_dependency_xyz", {}, "raised ModuleNotFoundError"),
    ("missing-attribute", None, {"entry": "MODULE:Wheely"}, "has no attribute 'Wheely'"),
    ("no-description", "Wheel.catalog_entry = None", {}, "has no catalog_entry"),
    ("not-a-system", "class Plain:\n    catalog_entry = DESCRIPTION", {"entry": "MODULE:Plain"},
     "not a pilco_cli.systems.System"),
    ("no-tip", "del Wheel.tip_distance", {}, "does not implement tip_distance"),
    ("no-dynamics", "del Wheel.dxdt", {}, "implements neither dxdt nor step"),
    ("wrong-dims", "Wheel.dxdt = lambda self, x, u, p: x[..., :1]", {},
     "dxdt returned shape (3, 1), not (3, 2)"),
    ("dxdt-raises", "Wheel.dxdt = lambda self, x, u, p: 1 / 0", {},
     "dxdt raised ZeroDivisionError"),
    ("bad-geometry",
     "Wheel.cost_geometry = lambda self, p: CostGeometry(np.eye(3), (2, 3), np.eye(2))", {},
     "angle_combinations has shape (3, 3), not (k, 2)"),
    ("unknown-parameter", None, {"params": {"mass": 1.0}},
     "system.params.mass: is not a parameter of the wheel"),
    ("bad-parameter", None, {"params": {"J": -1.0}}, "system.params.J"),
    ("over-limit", None, {"u_max": [3.0]},
     "control.u_max.0: 3 N m is over the wheel's torque limit of 2 N m"),
    ("shipped-kind", f"import dataclasses\n{RENAMED}\nWheel.catalog_entry = DESCRIPTION", {},
     "calls itself 'cartpole', a kind the tool ships"),
]  # fmt: skip


def plugin_task(tmp_path: Path, source: str, changes: dict) -> tuple[Path, str]:
    """A task file and a plug-in module (a fresh module name) in ``tmp_path``."""
    module = f"plugin_{uuid.uuid4().hex}"
    (tmp_path / f"{module}.py").write_text(source)
    entry = changes.get("entry", "MODULE:Wheel").replace("MODULE", module)
    system = {"kind": "python", "entry": entry, "params": changes.get("params", {})}
    data = {
        "name": "wheel",
        "system": system,
        "dt": 0.1,
        "control": {"u_max": changes["u_max"]} if "u_max" in changes else {},
        "initial_state": {"mean": [0.0, 0.0], "covariance": {"diagonal": [0.01, 0.01]}},
        "cost": {"kind": "saturating", "width": 0.5},
        "horizon": {"initial": 1.0, "max": 1.0},
        "policy": {"kind": "linear"},
        "random_rollouts": {"count": 1, "duration": 1.0},
        "policy_searches": 1,
        "model": {},
        "evaluation": {"rollouts": 10, "duration": 1.0, "distance_bins": [0.1],
                       "success_distance": 0.1, "failure_distance": 1.0},
    }  # fmt: skip
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(data))
    return path, module


@pytest.mark.parametrize(
    ("addition", "changes", "message"),
    [case[1:] for case in BROKEN],
    ids=[case[0] for case in BROKEN],
)
def test_a_broken_plugin_is_one_line_and_exit_2(
    tmp_path: Path, capsys, addition: str | None, changes: dict, message: str
) -> None:
    path, _ = plugin_task(tmp_path, GOOD + "\n" + (addition or "") + "\n", changes)
    run_dir = tmp_path / "run"
    for command in (["validate"], ["simulate", "--run-dir", str(run_dir)], ["train"]):
        code = main([*command, str(path)])
        err = capsys.readouterr().err
        assert code == EXIT_BAD_INPUT, err
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"pilco: error: {path}: "), err
        assert message in lines[0], lines[0]
        assert "Traceback" not in err
        assert not run_dir.exists()  # nothing written for a system that cannot run


def test_a_good_plugin_validates(tmp_path: Path, capsys) -> None:
    path, _ = plugin_task(tmp_path, GOOD, {})
    assert main(["validate", str(path)]) == 0
    assert "valid task 'wheel'" in capsys.readouterr().out
    task = load_task(path)
    assert task.control.u_max == (2.0,) and task.cost.target == (None, 1.0)
    # the resolved task reads back as the same task, from any directory
    assert parse_task(dump_task(task), "dumped") == task


# --- Discrete plug-ins --------------------------------------------------------------------------

DISCRETE = GOOD.replace(
    "    def dxdt(self, state, action, params):",
    "    def step(self, state, action, params, dt):\n"
    "        w = state[..., 0] + dt * action[..., 0] / params.J\n"
    "        return np.stack([w, state[..., 1] + dt * w], axis=-1)\n\n"
    "    def unused(self, state, action, params):",
)


def test_a_discrete_plugin_steps_with_its_own_step(tmp_path: Path) -> None:
    path, _ = plugin_task(tmp_path, DISCRETE, {})
    context = build_context(load_task(path))
    assert context.system.discrete
    got = step(context.system, context.params, np.array([1.0, 0.5]), np.array([2.0]), 0.1)
    np.testing.assert_allclose(got, [1.2, 0.62])  # semi-implicit Euler, as the plug-in says


def test_a_discrete_plugin_refuses_first_order_hold(tmp_path: Path) -> None:
    path, _ = plugin_task(tmp_path, DISCRETE, {})
    data = yaml.safe_load(path.read_text())
    data["control"]["hold"] = "first_order"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(PilcoUserError, match=r"control\.hold: the wheel steps discretely"):
        build_context(load_task(path))


def test_two_plugins_of_one_module_name_are_refused(tmp_path: Path, capsys) -> None:
    module = f"plugin_{uuid.uuid4().hex}"
    paths = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        path, _ = plugin_task(tmp_path / folder, GOOD, {})
        (tmp_path / folder / next((tmp_path / folder).glob("plugin_*.py")).name).rename(
            tmp_path / folder / f"{module}.py"
        )
        data = yaml.safe_load(path.read_text())
        data["system"]["entry"] = f"{module}:Wheel"
        path.write_text(yaml.safe_dump(data))
        paths.append(str(path))
    assert main(["validate", *paths]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"pilco: error: {paths[1]}: system.entry"), err
    assert "is already loaded from" in err[0]


def test_a_sketch_without_a_tip_is_one_line() -> None:
    from pilco_cli.animate import drawing_of

    class Sketchy(example_system()[1].__class__):
        def sketch(self, states, params):
            return {"links": np.zeros((*states.shape[:-1], 2, 2))}

    drawing = drawing_of(Sketchy())
    with pytest.raises(PilcoUserError, match="sketch has no 'tip' part"):
        drawing.shapes(np.zeros((3, 2)), example_system()[2])
