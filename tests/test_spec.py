"""Task models: the shipped tasks carry the report's values, defaults resolve, round trips hold,
durations convert to whole steps, and every bad input is one PilcoUserError line."""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from pilco_cli.catalog import STATE_LAYOUTS
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import (
    CovarianceSpec,
    dump_task,
    duration_to_steps,
    load_task,
    parse_task,
    task_from_data,
    updated_task,
)
from pilco_cli.spec.limits import MAX_STEPS, limits_markdown
from pilco_cli.spec.reference import (
    BEGIN_MARKER,
    END_MARKER,
    LIMITS_BEGIN_MARKER,
    LIMITS_END_MARKER,
    reference_markdown,
    task_rows,
)

ROOT = Path(__file__).resolve().parent.parent
TASK_FILES = sorted((ROOT / "tasks").glob("*.yaml"))
PI = math.pi


def raw(name: str) -> dict[str, Any]:
    return yaml.safe_load((ROOT / "tasks" / f"{name}.yaml").read_text())


# --- The shipped tasks against the report's tables -----------------------------------------

# name: (dt, u_max, 1/a^2 from the tables, b, T_init steps, T_max steps, PS, basis functions,
#        mean of x_0, Sigma_0 diagonal, evaluation steps)
REPORT = {
    "cartpole": (0.1, [10], 1 / 16, -0.2, 25, 63, 12, 100, [0, 0, 0, 0], 1e-2, 63),
    "cartpole-report-settings": (0.1, [10], 1 / 16, -0.2, 25, 63, 12, 100, [0] * 4, 1e-2, 63),
    "cartpole-first-order-hold": (0.1, [10], 1 / 16, -0.2, 25, 63, 12, 100, [0] * 4, 1e-2, 63),
    "pendubot": (0.075, [3.5], 1 / 4, -0.1, 34, 134, 30, 150, [0, 0, PI, PI], 1e-2, 134),
    "pendubot-two-actuators": (
        0.1,
        [2, 2],
        1 / 4,
        -0.1,
        25,
        100,
        30,
        150,
        [0, 0, PI, PI],
        1e-2,
        100,
    ),
    "cartdouble": (0.075, [20], 1 / 4, -0.2, 40, 99, 25, 200, [0, 0, 0, 0, PI, PI], 1e-2, 267),
    "unicycle": (0.05, [10, 50], 1 / 100, 0.0, 20, 200, 11, None, [0] * 12, 0.25**2, 600),
    # Section 3.7.1, hardware experiment: 10 Hz, 1/a ~ 0.07 m, T_init = T_max = 2.5 s; the
    # report gives no number of searches (it needed 5) nor basis functions: ours, in the file.
    "cartpole-hardware": (0.1, [10], 0.07**2, 0.0, 25, 25, 10, 100, [0] * 4, 1e-2, 25),
    "cartpole-hardware-socket": (0.1, [10], 0.07**2, 0.0, 25, 25, 10, 100, [0] * 4, 1e-2, 25),
}


# Where a shipped task departs from its table, with the reason in the task file's comments.
DEPARTURES = {
    # PS = 30 in Table C.2; with 30 the horizon of seed 0 had reached 54 of 134 steps.
    "pendubot": {"policy_searches": 40},
    # A fixed 4-s horizon instead of 2.5 s growing to 6.3 s (with the stopping rule and the
    # start spread: benchmarks/notes/cartpole-data-efficiency.md); the report's schedule is
    # tasks/cartpole-report-settings.yaml's.
    "cartpole": {"horizon_steps": (40, 40)},
    "cartpole-first-order-hold": {"horizon_steps": (40, 40)},
}


# The environments of issue 35 (Gymnasium, MuJoCo) are not the report's: tests/test_gymnasium.py.
ENVIRONMENT_TASKS = {"gym-pendulum", "mujoco-inverted-pendulum", "mujoco-inverted-double-pendulum"}


# The experiments of section 3.7.1 that replace one of PILCO's components (issue 34): each extends
# a task and differs from it in these top-level keys only.
VARIANTS = {
    # The report's learning schedule, from which tasks/cartpole.yaml departs.
    "cartpole-report-settings": ("cartpole", {"name", "horizon", "optimizer", "stopping"}),
    "cartpole-quadratic-cost": ("cartpole-report-settings", {"name", "reproduces", "cost"}),
    # These three also keep the restarts that tasks/cartpole.yaml had when their benchmarks ran.
    "cartpole-deterministic-model": ("cartpole", {"name", "reproduces", "model", "optimizer"}),
    "cartpole-deterministic-model-noise": ("cartpole-deterministic-model", {"name", "model"}),
    "cartpole-pegasus": ("cartpole", {"name", "reproduces", "propagation", "optimizer"}),
    "cartpole-position-independent": (
        "cartpole",
        {"name", "reproduces", "initial_state", "policy", "optimizer"},
    ),
}
EARLIER_RESTARTS = {"restart_centres": "initial", "restarts_until": "cost_below"}


def test_every_shipped_task_is_checked_here() -> None:
    assert {path.stem for path in TASK_FILES} == set(REPORT) | ENVIRONMENT_TASKS | set(VARIANTS)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_a_shipped_variant_changes_only_its_component(name: str) -> None:
    base_name, changed = VARIANTS[name]
    variant = load_task(ROOT / "tasks" / f"{name}.yaml").model_dump()
    base = load_task(ROOT / "tasks" / f"{base_name}.yaml").model_dump()
    assert variant["name"] == name
    assert {key for key in variant if variant[key] != base[key]} == changed
    if "optimizer" in changed and name != "cartpole-report-settings":
        optimizer, base_optimizer = variant["optimizer"], base["optimizer"]
        keys = {key for key in optimizer if optimizer[key] != base_optimizer[key]}
        assert keys == set(EARLIER_RESTARTS)
        assert {key: optimizer[key] for key in keys} == EARLIER_RESTARTS
    if name == "cartpole-quadratic-cost":
        assert (variant["cost"]["kind"], variant["cost"]["exploration"]) == ("quadratic", 0.0)
        assert variant["cost"]["width"] == base["cost"]["width"]
    if "model" in changed:
        keys = {key for key in variant["model"] if variant["model"][key] != base["model"][key]}
        expected = "added_variance" if name.endswith("-noise") else "predictive_variance"
        assert keys == {expected}
    if "model" in changed:
        from pilco_cli.context import build_context

        setup = build_context(load_task(ROOT / "tasks" / f"{name}.yaml")).setup
        assert setup.model_variance is False
        assert setup.added_variance == tuple(variant["model"]["added_variance"] or ())
    if name == "cartpole-position-independent":  # Table 3.4 and its text
        stages = load_task(ROOT / "tasks" / f"{name}.yaml").initial_state.stages()
        assert [stage[0] for stage in stages] == ["narrow", "task"]
        np.testing.assert_array_equal(stages[0][2], 1e-2 * np.eye(4))
        np.testing.assert_array_equal(stages[1][2], np.diag([5.0, 1e-2, 1e-2, 1e-2]))
        assert variant["policy"]["basis_functions"] == 200


@pytest.mark.parametrize("name", sorted(REPORT))
def test_shipped_task_has_the_reports_values(name: str) -> None:
    dt, u_max, inv_a2, b, t_init, t_max, ps, basis, mean, var, eval_steps = REPORT[name]
    task = load_task(ROOT / "tasks" / f"{name}.yaml")
    assert task.name == name
    assert task.dt == dt
    assert list(task.control.u_max) == u_max
    assert task.cost.kind == "saturating"
    assert task.cost.width**2 == pytest.approx(inv_a2, rel=1e-12)
    assert task.cost.exploration == b
    horizon_steps = DEPARTURES.get(name, {}).get("horizon_steps", (t_init, t_max))
    assert (task.steps(task.horizon.initial), task.steps(task.horizon.max)) == horizon_steps
    assert task.steps(task.evaluation.duration) == eval_steps
    assert task.policy_searches == DEPARTURES.get(name, {}).get("policy_searches", ps)
    assert (task.horizon.growth, task.horizon.grow_below) == (1.25, 0.2)
    if basis is None:
        assert task.policy.kind == "linear"
    else:
        assert (task.policy.kind, task.policy.basis_functions) == ("rbf", basis)
    np.testing.assert_allclose(task.initial_state.mean, mean, atol=1e-15)
    np.testing.assert_allclose(
        task.initial_state.covariance_matrix(), var * np.eye(len(mean)), atol=0
    )
    assert task.evaluation.rollouts == 1000


def test_the_socket_task_is_the_hardware_task_through_a_socket() -> None:
    simulated = load_task(ROOT / "tasks" / "cartpole-hardware.yaml")
    socket = load_task(ROOT / "tasks" / "cartpole-hardware-socket.yaml")
    assert (simulated.system.m1, simulated.system.m2, simulated.system.l) == (0.7, 0.325, 0.125)
    assert socket.system.kind == "socket"
    assert socket.system.describes == simulated.system  # the same facts, Table 3.5
    assert socket.measurement_noise == (0.0,) * 4  # the rig measures; the tool adds nothing
    differences = {
        key for key, value in socket.model_dump().items() if simulated.model_dump()[key] != value
    }
    assert differences == {"name", "reproduces", "system", "control", "measurement_noise"}
    assert (simulated.control.delay, socket.control.delay) == (0.01, 0.0)  # the rig delays


def test_table_values_of_the_variants_and_the_unicycle() -> None:
    first_order = load_task(ROOT / "tasks" / "cartpole-first-order-hold.yaml")
    zero_order = load_task(ROOT / "tasks" / "cartpole.yaml")
    assert first_order.control.hold == "first_order" and zero_order.control.hold == "zero_order"
    differences = {
        key
        for key, value in first_order.model_dump().items()
        if zero_order.model_dump()[key] != value
    }
    # "the same parameter setup" (section 3.7.1), with the restarts of its benchmark's time
    assert differences == {"name", "control", "reproduces", "optimizer"}
    optimizer = first_order.model_dump()["optimizer"]
    assert {key: optimizer[key] for key in EARLIER_RESTARTS} == EARLIER_RESTARTS

    two = load_task(ROOT / "tasks" / "pendubot-two-actuators.yaml")
    assert two.system.actuated == "both" and two.system.action_dim == 2

    unicycle = load_task(ROOT / "tasks" / "unicycle.yaml")
    layout = unicycle.state_layout
    assert unicycle.random_rollouts.count == 15
    # The report's 10-D state without x, y (section 3.7.4); ours also leaves out the angles no
    # equation depends on (tasks/unicycle.yaml), the full-state variant keeps them.
    invariant = ("x", "y", "phi", "psi_w", "psi_t")
    learned = unicycle.learned_state_names(layout)
    assert learned == tuple(name for name in layout.state_names if name not in invariant)
    full = load_task(ROOT / "benchmarks" / "tasks" / "unicycle-full-state.yaml")
    assert full.learned_state_names(layout) == tuple(
        name for name in layout.state_names if name not in ("x", "y")
    )
    shipped, variant = unicycle.model_dump(), full.model_dump()
    assert {key for key in shipped if shipped[key] != variant[key]} == {
        "name",
        "model",
        "reproduces",
    }
    assert {key for key in shipped["model"] if shipped["model"][key] != variant["model"][key]} == {
        "learned_state"
    }
    # The learned state is Markov: shifting the left-out entries changes no learned derivative.
    from pilco_cli.systems import get_system

    system = get_system("unicycle")
    params = unicycle.system_params(system.params_type)
    rng = np.random.default_rng(0)
    states = rng.normal(0.0, 0.5, size=(20, layout.state_dim))
    actions = rng.uniform(-1.0, 1.0, size=(20, 2)) * np.asarray(unicycle.control.u_max)
    shifted = states.copy()
    for name in invariant:
        shifted[:, layout.index(name)] += rng.uniform(-10.0, 10.0, size=20)
    keep = [layout.index(name) for name in learned]
    np.testing.assert_allclose(
        system.dxdt(shifted, actions, params)[:, keep],
        system.dxdt(states, actions, params)[:, keep],
        rtol=1e-12,
        atol=1e-12,
    )
    assert unicycle.evaluation.abort_limits(layout) == (
        (layout.index("theta"), PI / 3),
        (layout.index("psi_f"), PI / 3),
    )
    assert unicycle.evaluation.success_distance is None
    targets = dict(zip(layout.state_names, unicycle.cost.target_values(layout), strict=True))
    assert {name for name, value in targets.items() if value is not None} == {"theta", "psi_f"}


def test_success_and_failure_distances_follow_the_results_tables() -> None:
    # Tables 3.2/3.3 (d <= 3 cm, d > l), 3.9/3.10 (d <= 6 cm, d > l3), 3.11 (d <= 6 cm, d > l3).
    expected = {"cartpole": (0.03, 0.6), "pendubot": (0.06, 0.6), "cartdouble": (0.06, 0.6)}
    for name, (success, failure) in expected.items():
        task = load_task(ROOT / "tasks" / f"{name}.yaml")
        assert (task.evaluation.success_distance, task.evaluation.failure_distance) == (
            success,
            failure,
        )
        length = task.system.l if name == "cartpole" else task.system.l3
        assert failure == length


# --- Defaults, helpers and round trips ----------------------------------------------------

MINIMAL = {
    "name": "tiny",
    "system": {"kind": "pendubot"},
    "dt": 0.075,
    "control": {"u_max": [3.5]},
    "initial_state": {"mean": [0, 0, PI, PI], "covariance": {"diagonal": [0.01] * 4}},
    "cost": {"kind": "saturating", "width": 0.5},
    "horizon": {"initial": 2.55, "max": 10.05},
    "policy": {"kind": "linear"},
    "random_rollouts": {"duration": 2.55},
    "policy_searches": 2,
    "evaluation": {"duration": 3.0, "distance_bins": [0.06, 0.6]},
}


def test_minimal_task_resolves_every_default() -> None:
    task = task_from_data(MINIMAL)
    assert task.measurement_noise == (0.01,) * 4
    assert task.cost.target == (None, None, 0.0, 0.0)
    assert task.model.learned_state == STATE_LAYOUTS["pendubot"].state_names
    assert task.system.m2 == 0.5 and task.system.g == 9.82 and task.system.actuated == "inner"
    assert task.seed == 0 and task.control.hold == "zero_order"
    assert task.model.sparse.threshold == 250 and task.model.noise_std_floor == 1e-4
    text = dump_task(task)
    for key in ("measurement_noise", "learned_state", "inducing_points", "abort", "g: 9.82"):
        assert key in text
    assert parse_task(text) == task


@pytest.mark.parametrize("path", TASK_FILES, ids=lambda path: path.stem)
def test_dump_load_round_trip(path: Path) -> None:
    task = load_task(path)
    again = parse_task(dump_task(task), "dumped.yaml")
    assert again == task
    assert dump_task(again) == dump_task(task)


def test_default_targets_are_upright() -> None:
    # Check against the geometry: each default target puts the system's tip highest.
    for kind in STATE_LAYOUTS:
        data = copy.deepcopy(MINIMAL) | {"system": {"kind": kind}}
        data.pop("initial_state")
        layout = STATE_LAYOUTS[kind]
        data["initial_state"] = {
            "mean": [0.0] * layout.state_dim,
            "covariance": {"diagonal": [1.0] * layout.state_dim},
        }
        data["control"] = {"u_max": [1.0, 1.0] if kind == "unicycle" else [1.0]}
        data["dt"] = 0.05
        data["horizon"] = {"initial": 1.0, "max": 2.0}
        data["random_rollouts"] = {"duration": 1.0}
        target = dict(zip(layout.state_names, task_from_data(data).cost.target, strict=True))
        if kind == "cartpole":  # theta from hanging down: tip height -l cos(theta) is max at pi
            assert -math.cos(target["theta"]) == 1.0 and target["x"] == 0.0
        else:  # angles from upright: cos(angle) = 1
            for angle in ("theta2", "theta3") if kind != "unicycle" else ("theta", "psi_f"):
                assert math.cos(target[angle]) == 1.0
        assert all(value is None for name, value in target.items() if name.startswith("d"))


def test_updated_revalidates() -> None:
    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    smaller = updated_task(task, {"policy.basis_functions": 10, "cost.target.0": 0.5})
    assert smaller.policy.basis_functions == 10 and smaller.cost.target[0] == 0.5
    assert task.policy.basis_functions == 100  # the original is untouched (frozen)
    with pytest.raises(PilcoUserError, match=r"^<updated task>: cost\.width: "):
        updated_task(task, {"cost.width": 0.0})
    with pytest.raises(Exception, match="frozen"):
        task.dt = 0.2  # type: ignore[misc]


def test_system_params_by_field_name() -> None:
    task = load_task(ROOT / "tasks" / "cartpole.yaml")

    @dataclasses.dataclass(frozen=True)
    class CartpoleParams:
        m1: float
        m2: float
        l: float
        b: float
        g: float

    class Masses(NamedTuple):
        m1: float
        m2: float

    assert task.system_params(CartpoleParams) == CartpoleParams(0.5, 0.5, 0.6, 0.1, 9.82)
    assert task.system_params(Masses) == Masses(0.5, 0.5)
    with pytest.raises(ValueError, match="mass"):
        task.system_params(NamedTuple("Wrong", [("mass", float)]))


def test_layer_helpers() -> None:
    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    layout = task.state_layout
    assert task.model.fit_options() == {
        "noise_floor": 1e-4,
        "max_signal_to_noise": 500.0,
        "max_lengthscale_ratio": 100.0,
    }
    assert task.policy.fixed_settings() == {"signal_std": 1.0, "noise_std": 0.01}
    assert task.measurement_noise_std(layout) == (0.001,) * 4
    with pytest.raises(ValueError):
        task.learned_state_names(STATE_LAYOUTS["pendubot"])


# --- Durations -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("seconds", "dt", "steps"),
    [
        (2.5, 0.1, 25),
        (6.3, 0.1, 63),
        (2.55, 0.075, 34),
        (10.05, 0.075, 134),
        (7.425, 0.075, 99),
        (3.0, 0.075, 40),
        (20.025, 0.075, 267),
        (1.0, 0.05, 20),
        (30.0, 0.05, 600),
    ],
)
def test_report_durations_are_whole_steps(seconds: float, dt: float, steps: int) -> None:
    assert duration_to_steps(seconds, dt) == steps


@pytest.mark.parametrize(("seconds", "dt"), [(2.55, 0.1), (20.0, 0.075), (0.12, 0.05)])
def test_fractional_durations_are_rejected_with_the_neighbours(seconds: float, dt: float) -> None:
    below, above = math.floor(seconds / dt), math.ceil(seconds / dt)
    with pytest.raises(ValueError, match=rf"\({below} steps\) or .* \({above} steps\)"):
        duration_to_steps(seconds, dt)


@settings(max_examples=200, deadline=None)
@given(
    steps=st.integers(min_value=1, max_value=MAX_STEPS),
    dt=st.sampled_from([0.001, 0.01, 0.025, 0.05, 0.075, 0.1, 0.2, 1 / 3]),
)
def test_any_multiple_of_dt_converts_back(steps: int, dt: float) -> None:
    seconds = float(f"{steps * dt:.12g}")  # as a user would write it in a file
    assert duration_to_steps(seconds, dt) == steps
    with pytest.raises(ValueError):
        duration_to_steps(seconds + 0.5 * dt, dt)


@pytest.mark.parametrize(
    ("duration", "dt", "message"),
    [
        (1e-12, 0.1, r"1e-12 s is less than one time step of 0.1 s; use at least 0.1 s \(1 step\)"),
        (2.5, 1e100, "less than one time step of 1e[+]100 s"),
        (0.07, 0.1, r"0.7 time steps of 0.1 s, not a whole number; use 0.1 s \(1 step\)$"),
        (1000.1, 0.1, "more than the limit of 10,000 time steps of 0.1 s; use dt >= 0.10001 s"),
        (2.5, 1e-320, "more than the limit of 10,000 time steps"),
        (1e308, 1e-300, "more than the limit of 10,000 time steps"),
    ],
)
def test_durations_outside_1_to_max_steps(duration: float, dt: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        duration_to_steps(duration, dt)
    assert duration_to_steps(MAX_STEPS * 0.1, 0.1) == MAX_STEPS


# --- Covariance ------------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(
    dim=st.integers(1, 6),
    seed=st.integers(0, 2**32 - 1),
    shift=st.floats(-2.0, 2.0),
)
def test_covariance_accepted_exactly_when_positive_definite(dim: int, seed: int, shift: float):
    rng = np.random.default_rng(seed)
    factor = rng.standard_normal((dim, dim))
    matrix = factor @ factor.T / dim
    matrix = matrix + shift * np.eye(dim)
    matrix = (matrix + matrix.T) / 2
    smallest = np.linalg.eigvalsh(matrix).min()
    if abs(smallest) < 1e-9:  # too close to singular to call either way
        return
    try:
        spec = CovarianceSpec(full=matrix.tolist())
    except ValueError as error:
        assert smallest < 0, error
        assert "positive definite" in str(error)
    else:
        assert smallest > 0
        np.testing.assert_array_equal(spec.matrix(), matrix)


def test_asymmetric_covariance_rejected() -> None:
    with pytest.raises(ValueError, match="not symmetric"):
        CovarianceSpec(full=[[1.0, 0.1], [0.0, 1.0]])
    with pytest.raises(ValueError, match="square"):
        CovarianceSpec(full=[[1.0, 0.0]])


# --- Bad inputs: one line naming the file and the field -------------------------------------


def mutate(name: str, change) -> dict[str, Any]:
    data = raw(name)
    change(data)
    return data


BAD_DATA = [
    (
        "misspelt key",
        lambda d: d["cost"].update(widht=d["cost"].pop("width")),
        "cost.widht",
        "did you mean 'width'",
    ),
    (
        "bad kind, no model",
        lambda d: (d["system"].update(kind="x"), d.pop("model")),
        "system.kind",
        "unicycle",
    ),
    ("negative width", lambda d: d["cost"].update(width=-0.25), "cost.width", "greater than 0"),
    ("zero dt", lambda d: d.update(dt=0), "dt", "greater than 0"),
    ("width is text", lambda d: d["cost"].update(width="wide"), "cost.width", "number"),
    ("quoted number", lambda d: d["cost"].update(width="0.25"), "cost.width", "number"),
    ("bool as count", lambda d: d["policy"].update(basis_functions=True), "policy.basis_f", "int"),
    ("unknown key", lambda d: d["cost"].update(widht=1), "cost.widht", "did you mean 'width'"),
    ("unknown top key", lambda d: d.update(colour=1), "colour", "unknown key"),
    ("missing width", lambda d: d["cost"].pop("width"), "cost.width", "missing"),
    ("unknown system", lambda d: d["system"].update(kind="bicycle"), "system.kind", "cartdouble"),
    ("no system kind", lambda d: d["system"].pop("kind"), "system.kind", "one of"),
    ("unknown cost", lambda d: d["cost"].update(kind="cubic"), "cost.kind", "quadratic"),
    ("short mean", lambda d: d["initial_state"].update(mean=[0, 0]), "initial_state.mean", "4"),
    ("long noise", lambda d: d.update(measurement_noise=[0.1] * 5), "measurement_noise", "5"),
    (
        "negative noise",
        lambda d: d.update(measurement_noise=[-0.1] * 4),
        "measurement_noise.0",
        "greater than or equal to 0",
    ),
    ("short target", lambda d: d["cost"].update(target=[0]), "cost.target", "1 entries"),
    (
        "asymmetric Sigma",
        lambda d: d["initial_state"].update(covariance={"full": np.triu(np.ones((4, 4))).tolist()}),
        "initial_state.covariance.full",
        "symmetric",
    ),
    (
        "indefinite Sigma",
        lambda d: d["initial_state"].update(
            covariance={"full": (np.ones((4, 4)) - 2 * np.eye(4)).tolist()}
        ),
        "initial_state.covariance.full",
        "positive definite",
    ),
    (
        "negative variance",
        lambda d: d["initial_state"]["covariance"].update(diagonal=[1, -1, 1, 1]),
        "initial_state.covariance.diagonal.1",
        "greater than 0",
    ),
    (
        "Sigma wrong size",
        lambda d: d["initial_state"].update(covariance={"diagonal": [1.0] * 3}),
        "initial_state.covariance",
        "3 rows",
    ),
    (
        "two Sigma forms",
        lambda d: d["initial_state"]["covariance"].update(full=[[1.0]]),
        "initial_state.covariance",
        "exactly one",
    ),
    ("max < initial", lambda d: d["horizon"].update(max=2.0), "horizon.max", "shorter"),
    ("fractional steps", lambda d: d["horizon"].update(initial=2.55), "horizon.initial", "2.6 s"),
    ("u_max length", lambda d: d["control"].update(u_max=[10, 10]), "control.u_max", "1 actuator"),
    ("u_max zero", lambda d: d["control"].update(u_max=[0]), "control.u_max.0", "greater than 0"),
    ("hold", lambda d: d["control"].update(hold="second_order"), "control.hold", "first_order"),
    ("delay >= dt", lambda d: d["control"].update(delay=0.1), "control.delay", "not shorter"),
    ("delay < 0", lambda d: d["control"].update(delay=-0.01), "control.delay", "0"),
    (
        "delay with first-order hold",
        lambda d: d["control"].update(hold="first_order", delay=0.01),
        "control.delay",
        "first_order",
    ),
    (
        "learned unknown",
        lambda d: d.update(model={"learned_state": ["x", "z"]}),
        "model.learned_state",
        "'z'",
    ),
    (
        "learned order",
        lambda d: d.update(model={"learned_state": ["theta", "x"]}),
        "model.learned_state",
        "order",
    ),
    (
        "target not learned",
        lambda d: d.update(model={"learned_state": ["dx", "theta"]}),
        "cost.target",
        "'x'",
    ),
    (
        "abort unknown",
        lambda d: d["evaluation"].update(abort={"phi": 1.0}),
        "evaluation.abort.phi",
        "state",
    ),
    (
        "bins decreasing",
        lambda d: d["evaluation"].update(distance_bins=[0.6, 0.1]),
        "evaluation.distance_bins",
        "increasing",
    ),
    (
        "success > failure",
        lambda d: d["evaluation"].update(success_distance=1.0),
        "evaluation.success_distance",
        "exceeds",
    ),
    (
        "inducing > threshold",
        lambda d: d["model"].update(sparse={"inducing_points": 300}),
        "model.sparse.inducing_points",
        "exceeds",
    ),
    ("bad name", lambda d: d.update(name="my task/1"), "name", "letters"),
    ("nan", lambda d: d.update(dt=float("nan")), "dt", "finite"),
    ("section is list", lambda d: d.update(horizon=[2.5, 6.3]), "horizon", "mapping"),
    ("float count", lambda d: d.update(policy_searches=12.5), "policy_searches", "integer"),
]


@pytest.mark.parametrize(
    ("change", "field", "reason"),
    [case[1:] for case in BAD_DATA],
    ids=[case[0] for case in BAD_DATA],
)
def test_bad_task_data_gives_one_line(change, field: str, reason: str) -> None:
    data = mutate("cartpole", change)
    with pytest.raises(PilcoUserError) as caught:
        parse_task(yaml.safe_dump(data), "tasks/bad.yaml")
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"tasks/bad.yaml: {field}"), message
    assert reason in message, message


BAD_TEXT = [
    ("name: x\ndt: [0.1\n", r"^t\.yaml:3:1: YAML syntax error"),
    ("name: x\n  dt: 0.1\n", r"^t\.yaml:2:5: YAML syntax error: mapping values"),
    ("name: x\nname: y\n", r"^t\.yaml:2:1: YAML syntax error: duplicate key 'name'"),
    ("\tname: x\n", r"^t\.yaml:1:1: YAML syntax error"),
    ("", r"^t\.yaml: the task file is empty"),
    ("- 1\n- 2\n", r"^t\.yaml: \(top level\): must be a mapping"),
    ("a: &a [*a]\n", r"^t\.yaml: "),
]


@pytest.mark.parametrize(("text", "pattern"), BAD_TEXT)
def test_bad_yaml_gives_one_line_with_position(text: str, pattern: str) -> None:
    with pytest.raises(PilcoUserError, match=pattern) as caught:
        parse_task(text, "t.yaml")
    assert "\n" not in str(caught.value)


def test_yaml_number_forms() -> None:
    text = (ROOT / "tasks" / "cartpole.yaml").read_text().replace("dt: 0.1 ", "dt: 1e-1 ")
    assert "dt: 1e-1" in text
    assert parse_task(text).dt == 0.1


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(PilcoUserError, match=r"missing\.yaml: task file not found; check"):
        load_task(tmp_path / "missing.yaml")
    with pytest.raises(PilcoUserError, match="is a directory"):
        load_task(tmp_path)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(PilcoUserError, match="UTF-8"):
        load_task(binary)


# --- Documentation ---------------------------------------------------------------------------


@pytest.mark.parametrize("document", ["docs/task-reference.md", "README.md"])
def test_reference_document_matches_the_models(document: str) -> None:
    text = (ROOT / document).read_text()
    generated = text.split(BEGIN_MARKER, 1)[1].split(END_MARKER, 1)[0]
    assert generated.strip() == reference_markdown().strip(), (
        f"run: python -m pilco_cli.spec.reference {document}"
    )
    for path in TASK_FILES:  # every key the shipped tasks use is documented
        for key, _, _ in task_rows(load_task(path)):
            assert f"`{key}`" in text, key


def test_limits_section_matches_the_limits() -> None:
    text = (ROOT / "docs" / "task-reference.md").read_text()
    generated = text.split(LIMITS_BEGIN_MARKER, 1)[1].split(LIMITS_END_MARKER, 1)[0]
    assert generated.strip() == limits_markdown().strip(), (
        "run: python -m pilco_cli.spec.reference docs/task-reference.md"
    )


def test_task_rows_show_steps_of_durations() -> None:
    task = load_task(ROOT / "tasks" / "cartdouble.yaml")
    rows = {key: (value, unit) for key, value, unit in task_rows(task)}
    assert rows["horizon.max"] == ("7.425 (99 steps)", "s")
    assert rows["evaluation.duration"] == ("20.025 (267 steps)", "s")
    assert rows["dt"] == ("0.075", "s")
    assert rows["system.m1"] == ("0.5", "kg")
    assert rows["cost.target"] == ("[0.0, null, null, null, 0.0, 0.0]", "state units")
