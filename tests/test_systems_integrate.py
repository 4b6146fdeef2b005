"""Batched integration and simulation: order of the Runge-Kutta scheme, agreement with a
high-accuracy adaptive solver, the hold rules, measurement noise and abort masking."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pilco_cli.systems import get_system, simulate, step
from pilco_cli.systems.integrate import rk6_step

# Control intervals of tables C.1-C.4, and bounds of the random test inputs: half the tables'
# bounds, a quarter for the cart-double (see the accuracy test).
INTERVALS = {"cartpole": 0.1, "pendubot": 0.075, "cartdouble": 0.075, "unicycle": 0.05}
INPUT_BOUNDS = {"cartpole": [5.0], "pendubot": [1.75], "cartdouble": [5.0], "unicycle": [5.0, 25.0]}


def reference_interval(system, params, x, start, end, dt):
    """DOP853 at rtol = atol = 1e-12 over one interval, input ramping from start to end."""
    slope = (np.asarray(end) - np.asarray(start)) / dt

    def derivative(tau, y):
        return system.dxdt(y, start + slope * tau, params)

    solution = solve_ivp(derivative, (0.0, dt), x, method="DOP853", rtol=1e-12, atol=1e-12)
    assert solution.success
    return solution.y[:, -1]


def test_rk6_step_has_order_six():
    """Global error of a forced pendulum over [0, 4] shrinks 2^6-fold when the step halves."""

    def derivative(t, y):
        return np.array([y[1], -np.sin(y[0]) + np.cos(t)])

    y0 = np.array([1.0, 0.0])
    exact = solve_ivp(derivative, (0, 4), y0, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    errors = []
    for count in (10, 20, 40):
        y, h = y0, 4.0 / count
        for index in range(count):
            y = rk6_step(derivative, y, index * h, h)
        errors.append(np.max(np.abs(y - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] > 1e-11  # still far above the reference's own error
    assert np.all((orders > 5.7) & (orders < 6.4)), (errors, orders)


def random_start(kind: str, rng: np.random.Generator) -> np.ndarray:
    system = get_system(kind)
    if kind == "unicycle":  # the evaluation's start distribution, N(0, 0.25^2 I)
        x = np.zeros(12)
        x[[0, 1, 2, 3, 4, 7, 8, 9, 10, 11]] = 0.25 * rng.normal(size=10)
        return x
    x = 0.1 * rng.normal(size=system.layout.state_dim)
    if kind != "cartpole":  # hanging down: the report's start states
        x[list(system.layout.angle_indices)] += np.pi
    return x


@pytest.mark.parametrize("hold", ["zero_order", "first_order"])
@pytest.mark.parametrize("kind", ["cartpole", "pendubot", "cartdouble", "unicycle"])
def test_step_agrees_with_dop853_over_5_s_of_random_actions(kind, hold):
    """Within 1e-8 of DOP853 (rtol = atol = 1e-12, each interval integrated separately).

    Random actions are uniform within INPUT_BOUNDS. The comparison only means something where the
    reference is itself accurate to well below 1e-8. At the full bounds, the cart-double's
    motion is so chaotic that DOP853 at 1e-12 and at 1e-14 already differ by up to 3e-5 after
    5 s; at half the bounds they still differ by up to 6e-8 (benchmarks/results/simulate.md).
    The unicycle is compared until the abort limit |theta| or |psi_f| = pi/3. Without control
    it falls within about a second.
    """
    system = get_system(kind)
    params = system.default_params()
    dt = INTERVALS[kind]
    rng = np.random.default_rng(7)
    x_ours = x_reference = random_start(kind, rng)
    steps = round(5.0 / dt)
    actions = rng.uniform(-1, 1, (steps, len(INPUT_BOUNDS[kind]))) * INPUT_BOUNDS[kind]
    previous = np.zeros_like(actions[0])
    worst = 0.0
    transitions = 0
    for u in actions:
        start = u if hold == "zero_order" else previous
        x_reference = reference_interval(system, params, x_reference, start, u, dt)
        x_ours = step(system, params, x_ours, start, dt, hold, next_action=u)
        previous = u
        worst = max(worst, float(np.max(np.abs(x_ours - x_reference))))
        transitions += 1
        if kind == "unicycle" and np.any(np.abs(x_reference[[7, 10]]) > np.pi / 3):
            break
    assert transitions >= (5 if kind == "unicycle" else steps)
    assert worst < 1e-8, worst


def test_first_order_hold_with_equal_actions_is_zero_order_hold():
    system = get_system("pendubot")
    params = system.default_params()
    rng = np.random.default_rng(8)
    x = rng.normal(size=(4, 4))
    u = rng.normal(size=(4, 1))
    zero = step(system, params, x, u, 0.075)
    first = step(system, params, x, u, 0.075, "first_order", next_action=u.copy())
    np.testing.assert_array_equal(first, zero)
    ramp = step(system, params, x, u, 0.075, "first_order", next_action=u + 1.0)
    assert np.max(np.abs(ramp - zero)) > 1e-4


def test_first_order_hold_ramps_from_the_previous_decision():
    """simulate under first-order hold: the interval after x_t ramps from u_{t-1} (u_{-1} = 0)."""
    system = get_system("cartdouble")
    params = system.default_params()
    decisions = np.random.default_rng(9).uniform(-20, 20, (6, 3, 1))
    x0 = np.random.default_rng(10).normal(size=(3, 6))
    result = simulate(
        system, params, x0, lambda obs, t: decisions[t], 6, 0.075, "first_order", 0.0,
        np.random.default_rng(0),
    )  # fmt: skip
    np.testing.assert_array_equal(result.actions, decisions.transpose(1, 0, 2))
    x, previous = x0, np.zeros((3, 1))
    for t in range(6):
        x = step(system, params, x, previous, 0.075, "first_order", next_action=decisions[t])
        previous = decisions[t]
        np.testing.assert_allclose(result.states[:, t + 1], x, rtol=0, atol=1e-13)


def test_zero_order_simulation_chains_steps_and_the_controller_sees_noisy_states():
    system = get_system("cartpole")
    params = system.default_params()
    noise_std = np.array([0.01, 0.02, 0.05, 0.1])
    batch, steps = 300, 15
    seen = []

    def controller(observed, t):
        seen.append(observed.copy())
        return -np.clip(observed[:, [0]] + observed[:, [1]], -5, 5)

    x0 = np.random.default_rng(11).normal(0.0, 0.1, (batch, 4))
    result = simulate(
        system, params, x0, controller, steps, 0.1, "zero_order", noise_std,
        np.random.default_rng(12),
    )  # fmt: skip
    assert result.states.shape == result.observed.shape == (batch, steps + 1, 4)
    assert result.actions.shape == (batch, steps, 1)
    np.testing.assert_array_equal(result.length, steps)
    assert not result.aborted.any()
    for t in range(steps):
        np.testing.assert_array_equal(seen[t], result.observed[:, t])
        np.testing.assert_array_equal(result.actions[:, t], controller(seen[t], t))
        expected = step(system, params, result.states[:, t], result.actions[:, t], 0.1)
        np.testing.assert_allclose(result.states[:, t + 1], expected, rtol=0, atol=1e-13)
    errors = (result.observed - result.states).reshape(-1, 4)
    np.testing.assert_allclose(errors.std(axis=0), noise_std, rtol=0.05)
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * noise_std / np.sqrt(len(errors)))
    again = simulate(
        system, params, x0, controller, steps, 0.1, "zero_order", noise_std,
        np.random.default_rng(12),
    )  # fmt: skip
    np.testing.assert_array_equal(again.observed, result.observed)


def test_abort_stops_rollouts_and_masks_their_later_entries():
    system = get_system("cartpole")
    params = system.default_params()
    batch, steps = 40, 30
    x0 = np.random.default_rng(13).normal(0.0, 0.05, (batch, 4))
    x0[0, 0] = 0.9  # aborted at the start

    def controller(observed, t):
        assert observed.shape == (batch, 4)  # always the whole batch
        return np.full((batch, 1), 10.0) * np.sign(np.arange(batch) % 3 - 1)[:, None]

    def abort(states):
        return np.abs(states[:, 0]) > 0.5

    def run(with_abort):
        return simulate(
            system, params, x0, controller, steps, 0.1, "zero_order", 0.01,
            np.random.default_rng(14), abort=abort if with_abort else None,
        )  # fmt: skip

    free, masked = run(False), run(True)
    hits = np.abs(free.states[:, :, 0]) > 0.5
    first_hit = np.where(hits.any(axis=1), hits.argmax(axis=1), steps)
    np.testing.assert_array_equal(masked.length, first_hit)
    np.testing.assert_array_equal(masked.aborted, hits.any(axis=1))
    assert masked.length[0] == 0 and 0 < masked.aborted.sum() < batch
    for b in range(batch):
        n = masked.length[b]
        np.testing.assert_array_equal(masked.states[b, : n + 1], free.states[b, : n + 1])
        np.testing.assert_array_equal(masked.observed[b, : n + 1], free.observed[b, : n + 1])
        np.testing.assert_array_equal(masked.actions[b, :n], free.actions[b, :n])
        assert np.isnan(masked.states[b, n + 1 :]).all()
        assert np.isnan(masked.observed[b, n + 1 :]).all()
        assert np.isnan(masked.actions[b, n:]).all()


def test_simulate_rejects_wrong_shapes_and_holds():
    system = get_system("cartpole")
    params = system.default_params()
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"x0 must have shape \(B, 4\)"):
        simulate(system, params, np.zeros(4), lambda o, t: np.zeros((1, 1)), 2, 0.1,
                 "zero_order", 0.0, rng)  # fmt: skip
    with pytest.raises(ValueError, match="controller returned shape"):
        simulate(system, params, np.zeros((2, 4)), lambda o, t: np.zeros(2), 2, 0.1,
                 "zero_order", 0.0, rng)  # fmt: skip
    with pytest.raises(ValueError, match=r"noise_std must be a scalar or \(4,\)"):
        simulate(system, params, np.zeros((2, 4)), lambda o, t: np.zeros((2, 1)), 2, 0.1,
                 "zero_order", np.ones(3), rng)  # fmt: skip
    with pytest.raises(ValueError, match="hold must be one of"):
        step(system, params, np.zeros(4), np.zeros(1), 0.1, "second_order")
    with pytest.raises(ValueError, match="needs next_action"):
        step(system, params, np.zeros(4), np.zeros(1), 0.1, "first_order")


def test_an_actuation_delay_applies_the_previous_decision_first():
    """With control.delay, each interval is u_{t-1} over [0, delay) then u_t: checked against
    DOP853 over both pieces, and the controller still sees the states at the interval ends."""
    system = get_system("cartpole")
    params = system.default_params()
    dt, delay, steps = 0.1, 0.03, 20
    rng = np.random.default_rng(3)
    actions = rng.uniform(-5, 5, (steps, 1))
    x0 = np.array([[0.1, -0.2, 0.3, 0.4]])
    rollouts = simulate(system, params, x0, lambda o, t: actions[t][None], steps, dt,
                        "zero_order", 0.0, np.random.default_rng(0), delay=delay)  # fmt: skip
    x, previous = x0[0], np.zeros(1)
    for t, u in enumerate(actions):
        x = reference_interval(system, params, x, previous, previous, delay)
        x = reference_interval(system, params, x, u, u, dt - delay)
        previous = u
        np.testing.assert_allclose(rollouts.states[0, t + 1], x, atol=1e-8)
    on_time = simulate(system, params, x0, lambda o, t: actions[t][None], steps, dt,
                       "zero_order", 0.0, np.random.default_rng(0))  # fmt: skip
    assert np.max(np.abs(on_time.states - rollouts.states)) > 1e-3  # the delay matters
    with pytest.raises(ValueError, match="zero-order hold of a continuous system"):
        simulate(system, params, x0, lambda o, t: actions[t][None], steps, dt,
                 "first_order", 0.0, np.random.default_rng(0), delay=delay)  # fmt: skip
