"""The simulated systems: equations of motion against energy, power, equilibria, the unicycle's
reference values (the notes, written down in ``docs/unicycle.md``), and the report's cost
matrices."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pilco_cli.catalog import SYSTEM_KINDS
from pilco_cli.costs import CostModel
from pilco_cli.errors import PilcoUserError
from pilco_cli.systems import get_system, step

# Targets of tables C.1-C.4 (NaN = "don't care"), in each system's state order.
NAN = np.nan
TARGETS = {
    "cartpole": np.array([0.0, NAN, NAN, np.pi]),
    "pendubot": np.array([NAN, NAN, 0.0, 0.0]),
    "cartdouble": np.array([0.0, NAN, NAN, NAN, 0.0, 0.0]),
    "unicycle": np.array([NAN] * 7 + [0.0, NAN, NAN, 0.0, NAN]),
}
J_TARGETS = {
    "cartpole": [0.0, 0.0, -1.0],  # eq. 3.36
    "pendubot": [0.0, 1.0, 0.0, 1.0],  # eq. 3.41
    "cartdouble": [0.0, 0.0, 1.0, 0.0, 1.0],  # eq. 3.45
    "unicycle": [1.0, 1.0, 1.0],  # eq. 3.47
}


def frictionless(kind: str):
    system = get_system(kind)
    params = system.default_params()
    if hasattr(params, "b"):
        params = dataclasses.replace(params, b=0.0)
    return system, params


def random_states(kind: str, count: int, rng: np.random.Generator) -> np.ndarray:
    """States with angles anywhere on the circle and rates of a few rad/s."""
    layout = get_system(kind).layout
    states = rng.normal(size=(count, layout.state_dim))
    states[:, list(layout.angle_indices)] = rng.uniform(
        -np.pi, np.pi, (count, len(layout.angle_indices))
    )
    return states


def mechanical_power(kind: str, state: np.ndarray, action: np.ndarray, params) -> np.ndarray:
    """Power of the inputs and the friction, from the generalised forces of each system."""
    if kind in ("cartpole", "cartdouble"):  # force u - b dx on the cart
        return (action[..., 0] - params.b * state[..., 1]) * state[..., 1]
    if kind == "pendubot":  # torques u2 on theta2, u3 on theta3 - theta2
        u3 = action[..., 1] if action.shape[-1] == 2 else 0.0
        return action[..., 0] * state[..., 0] + u3 * (state[..., 1] - state[..., 0])
    # unicycle: V on the turntable angle, U between wheel and frame
    return action[..., 0] * state[..., 4] + action[..., 1] * (state[..., 2] - state[..., 3])


@pytest.mark.parametrize("kind", [*SYSTEM_KINDS, "unicycle-falling"])
def test_energy_is_conserved_without_friction_and_input(kind):
    """Relative drift below 1e-8 over 10 s from three states, zero input, no friction.

    The unicycle cannot stay up for 10 s without control (and its coordinates are singular
    when it lies flat, |theta| = pi/2). So it swings for 10 s with its frame hanging below the
    axle (psi_f near pi, a stable state), and, as "unicycle-falling", it falls from near
    upright until the task's abort limit |theta| or |psi_f| = pi/3.
    """
    system, params = frictionless(kind.split("-")[0])
    rng = np.random.default_rng(1)
    if system.kind == "unicycle":
        x = np.zeros((3, 12))
        x[:, [0, 1, 2, 3, 4, 7, 10]] = 0.3 * rng.normal(size=(3, 7))
        x[:, 10] += np.pi if kind == "unicycle" else 0.0
    else:
        x = random_states(kind, 3, rng)
    u = np.zeros((3, len(system.action_names(params))))
    energy0 = system.energy(x, params)
    assert np.all(np.abs(energy0) > 0.1)
    drift = np.zeros(3)
    steps = 0
    for _ in range(200):  # 10 s
        x = step(system, params, x, u, 0.05)
        if kind == "unicycle-falling" and np.any(np.abs(x[:, [7, 10]]) > np.pi / 3):
            break
        steps += 1
        drift = np.maximum(drift, np.abs(system.energy(x, params) - energy0))
    assert steps >= (4 if kind == "unicycle-falling" else 200)
    assert np.all(drift / np.abs(energy0) < 1e-8), drift / np.abs(energy0)


@pytest.mark.parametrize("kind", [*SYSTEM_KINDS, "pendubot-both"])
def test_energy_changes_at_the_rate_of_the_input_and_friction_power(kind):
    system = get_system(kind.split("-")[0])
    params = system.default_params()
    if kind == "pendubot-both":
        params = dataclasses.replace(params, actuated="both")
    rng = np.random.default_rng(2)
    x = random_states(system.kind, 5, rng)
    u = 3.0 * rng.normal(size=(5, len(system.action_names(params))))
    h = 1e-6
    gradient = np.stack(
        [
            (system.energy(x + h * e, params) - system.energy(x - h * e, params)) / (2 * h)
            for e in np.eye(system.layout.state_dim)
        ],
        axis=-1,
    )
    rate = np.sum(gradient * system.dxdt(x, u, params), axis=-1)
    expected = mechanical_power(system.kind, x, u, params)
    np.testing.assert_allclose(rate, expected, rtol=1e-6, atol=1e-6)


EQUILIBRIA = {
    "cartpole": [[0.3, 0, 0, 0.0], [-1.0, 0, 0, np.pi]],
    "pendubot": [[0, 0, a, b] for a in (0.0, np.pi) for b in (0.0, np.pi)],
    "cartdouble": [[0.7, 0, 0, 0, a, b] for a in (0.0, np.pi) for b in (0.0, -np.pi)],
    # upright; frame hanging below the axle; x, y, phi, psi_w, psi_t do not enter the dynamics
    "unicycle": [
        [0, 0, 0, 0, 0, 1.0, -2.0, 0.0, 0.4, 1.1, 0.0, -0.6],
        [0, 0, 0, 0, 0, 0.0, 0.0, 0.0, -1.0, 0.0, np.pi, 2.0],
    ],
}


@pytest.mark.parametrize("kind", SYSTEM_KINDS)
def test_upright_and_hanging_states_are_equilibria(kind):
    system = get_system(kind)
    params = system.default_params()
    states = np.array(EQUILIBRIA[kind], dtype=float)
    actions = np.zeros((len(states), len(system.action_names(params))))
    np.testing.assert_allclose(system.dxdt(states, actions, params), 0.0, atol=1e-12)
    # ...and an equilibrium is left under a push (the test would pass for a system that ignores u).
    pushed = system.dxdt(states, np.ones_like(actions), params)
    assert np.all(np.max(np.abs(pushed), axis=-1) > 1e-3)


def printed(value: str) -> tuple[float, float]:
    """A value as printed in the notes, and one unit of its last printed digit.

    One unit, not half: the notes print theta'' = 0.514455 where the equations give 0.51445446
    (0.514454 to six digits; 0.5144545 rounded again gives the printed value). Every other value
    agrees to within half a unit.
    """
    decimals = len(value.split(".")[1])
    return float(value), 10.0**-decimals


@pytest.mark.parametrize(
    ("setting", "action", "expected"),
    [
        ({"theta": 0.1}, (0.0, 0.0), {"dtheta": "1.064302"}),
        ({"psi_f": 0.1}, (0.0, 0.0), {"dpsi_w": "-19.624531", "dpsi_f": "7.568203"}),
        (
            {
                "dtheta": 0.1, "dphi": -0.2, "dpsi_w": 0.3, "dpsi_f": 0.05, "dpsi_t": -0.1,
                "theta": 0.05, "phi": 0.2, "psi_f": -0.03,
            },
            (1.0, 2.0),
            {
                "dtheta": "0.514455", "dphi": "-2.206509", "dpsi_w": "14.39308",
                "dpsi_f": "-5.306702", "dpsi_t": "7.191627", "x": "0.066154", "y": "0.013410",
            },
        ),
    ],
)  # fmt: skip
def test_unicycle_matches_the_reference_values_of_the_notes(setting, action, expected):
    system = get_system("unicycle")
    layout = system.layout
    state = np.zeros(layout.state_dim)
    for name, value in setting.items():
        state[layout.index(name)] = value
    derivative = system.dxdt(state, np.array(action), system.default_params())
    # d/dt of a rate is the acceleration the notes print; d/dt of x, y is the velocity.
    for name, text in expected.items():
        value, tolerance = printed(text)
        assert abs(derivative[layout.index(name)] - value) <= tolerance, name
    others = [i for i in range(7) if layout.state_names[i] not in expected]
    np.testing.assert_allclose(derivative[others], 0.0, atol=1e-12)


def test_unicycle_at_rest_upright_does_not_move():
    system = get_system("unicycle")
    derivative = system.dxdt(np.zeros(12), np.zeros(2), system.default_params())
    np.testing.assert_array_equal(derivative, 0.0)


@pytest.mark.parametrize("kind", SYSTEM_KINDS)
def test_tip_distance_equals_the_cost_distance_and_vanishes_at_the_target(kind):
    system = get_system(kind)
    params = system.default_params()
    geometry = system.cost_geometry(params)
    # The squared distance d^2 = |C (j - j_target)|^2 is the quadratic cost of width 1 (eq. 3.29).
    cost = CostModel.from_geometry(geometry, system.layout, TARGETS[kind], "quadratic", 1.0)
    np.testing.assert_allclose(cost.j_target, J_TARGETS[kind], atol=1e-15)
    states = random_states(kind, 50, np.random.default_rng(3))
    distance = system.tip_distance(states, params)
    offset = cost.coordinates(states) - np.asarray(cost.j_target)
    np.testing.assert_allclose(np.linalg.norm(offset @ geometry.C.T, axis=-1), distance, rtol=1e-12)
    np.testing.assert_allclose(np.sqrt(cost.of_states(states)), distance, rtol=1e-12)
    # At the target, whatever the "don't care" entries and however many turns the angles made.
    targets = np.where(np.isnan(TARGETS[kind]), states[:5], TARGETS[kind])
    targets[:, list(system.layout.angle_indices)] += 2 * np.pi * np.arange(-2, 3)[:, None]
    np.testing.assert_allclose(system.tip_distance(targets, params), 0.0, atol=1e-14)


def test_tip_distances_of_known_configurations():
    cartpole = get_system("cartpole")
    params = cartpole.default_params()  # hanging down below x = 0: 2 l below the target
    assert cartpole.tip_distance(np.zeros(4), params) == pytest.approx(2 * params.l)
    pendubot = get_system("pendubot")  # outer link horizontal: tip at (-l3, l2) from (0, l2 + l3)
    p = pendubot.default_params()
    expected = math.hypot(p.l3, p.l3)
    assert pendubot.tip_distance(np.array([0, 0, 0, np.pi / 2]), p) == pytest.approx(expected)
    unicycle = get_system("unicycle")  # lying flat: the frame's top is at height 0
    u = unicycle.default_params()
    state = np.zeros(12)
    state[7] = np.pi / 2
    assert unicycle.tip_distance(state, u) == pytest.approx(u.rw + u.rf)


def test_cost_matrices_are_the_reports():
    """a^2 C^T C must be the printed T^{-1} / a^2 of eqs. 3.38, 3.42, 3.46 and section 3.7.4."""
    l = 0.6
    printed_matrices = {
        "cartpole": [[1, l, 0], [l, l**2, 0], [0, 0, l**2]],
        "pendubot": [
            [l**2, 0, l * l, 0], [0, l**2, 0, l * l], [l * l, 0, l**2, 0], [0, l * l, 0, l**2],
        ],
        "cartdouble": [
            [1, -l, 0, -l, 0], [-l, l**2, 0, l * l, 0], [0, 0, l**2, 0, l * l],
            [-l, l * l, 0, l**2, 0], [0, 0, l * l, 0, l**2],
        ],
    }  # fmt: skip
    rw, rf = 0.225, 0.54
    printed_matrices["unicycle"] = [
        [rw**2, rw * rf / 2, rw * rf / 2],
        [rw * rf / 2, rf**2 / 4, rf**2 / 4],
        [rw * rf / 2, rf**2 / 4, rf**2 / 4],
    ]
    for kind, matrix in printed_matrices.items():
        system = get_system(kind)
        C = system.cost_geometry(system.default_params()).C
        np.testing.assert_allclose(C.T @ C, matrix, atol=1e-15, err_msg=kind)


def test_j_ignores_nan_entries_it_does_not_use():
    system = get_system("cartdouble")
    geometry = system.cost_geometry(system.default_params())
    state = np.array([0.2, NAN, NAN, NAN, 0.1, -0.3])
    j = CostModel.from_geometry(geometry, system.layout, TARGETS["cartdouble"]).coordinates(state)
    np.testing.assert_allclose(j, [0.2, np.sin(0.1), np.cos(0.1), np.sin(-0.3), np.cos(-0.3)])


def test_dxdt_is_batched_over_leading_axes():
    for kind in SYSTEM_KINDS:
        system = get_system(kind)
        params = system.default_params()
        states = random_states(kind, 6, np.random.default_rng(4)).reshape(2, 3, -1)
        actions = np.random.default_rng(5).normal(size=(2, 3, len(system.action_names(params))))
        batched = system.dxdt(states, actions, params)
        single = system.dxdt(states[1, 2], actions[1, 2], params)
        np.testing.assert_allclose(batched[1, 2], single, rtol=1e-14, atol=1e-14)
        assert batched.shape == states.shape
        assert system.energy(states, params).shape == (2, 3)
        assert system.tip_distance(states, params).shape == (2, 3)


def test_action_names_and_parameters():
    cartpole = get_system("cartpole")
    assert cartpole.action_names(cartpole.default_params()) == ("force",)
    pendubot = get_system("pendubot")
    both = pendubot.params_from_mapping({"actuated": "both", "m2": 0.7})
    assert pendubot.action_names(both) == ("torque_inner", "torque_outer")
    assert both.m2 == 0.7 and both.l3 == 0.6
    assert pendubot.action_names(pendubot.default_params()) == ("torque_inner",)
    assert get_system("unicycle").action_names(get_system("unicycle").default_params()) == (
        "turntable_torque",
        "wheel_torque",
    )
    with pytest.raises(ValueError, match="actions of shape"):
        pendubot.dxdt(np.zeros(4), np.zeros(2), pendubot.default_params())


@pytest.mark.parametrize(
    ("kind", "values", "message"),
    [
        ("cartpole", {"m1": -1.0}, "m1 = -1.0 is not a finite number positive"),
        ("cartpole", {"l": float("nan")}, "parameter l = nan"),
        ("cartdouble", {"b": -0.1}, "b = -0.1 is not a finite number at least 0"),
        ("pendubot", {"actuated": "outer"}, "actuated = 'outer' is not one of"),
        ("unicycle", {"rw": 0.2, "radius": 1.0}, "unknown unicycle parameter"),
    ],
)
def test_bad_parameters_give_one_line_errors(kind, values, message):
    with pytest.raises(PilcoUserError, match=message) as raised:
        get_system(kind).params_from_mapping(values, where="task.yaml: system")
    assert "\n" not in str(raised.value)
    assert str(raised.value).startswith("task.yaml: system: ")


def test_unknown_system_kind():
    with pytest.raises(PilcoUserError, match="unknown system kind 'segway'; use one of cartpole"):
        get_system("segway")
