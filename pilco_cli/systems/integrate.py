"""Batched simulation of the continuous-time systems under sampled control (report eq. 3.34).

One control interval of length dt is integrated with a fixed-step sixth-order Runge-Kutta method:
Butcher's seven-stage scheme, in ``ceil(dt / system.max_substep)`` equal substeps, vectorised over
the batch. Over 5 s rollouts with random actions it stays within 1e-8 of ``solve_ivp(DOP853,
rtol=atol=1e-12)``, wherever that reference is itself accurate to better than 1e-8. In strongly
chaotic motion (the cart-double at full force) no double-precision solution is that accurate
after 5 s. See ``benchmarks/results/simulate.md`` and ``tests/test_systems_integrate.py``.

Control signals over the interval [t dt, (t + 1) dt], with ``u_t`` the decision taken at x_t:

- zero-order hold: u(tau) = u_t;
- first-order hold (eq. 3.39): u(tau) = (1 - tau/dt) u_{t-1} + (tau/dt) u_t, with u_{-1} = 0, so the
  decision u_t reaches full effect only at the end of its interval. This is the report's state
  augmentation: the next state depends on [x_t, u_{t-1}] and on u_t.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from pilco_cli.systems.base import System
from pilco_cli.systems.external import ExternalSystem, drive

HOLDS = ("zero_order", "first_order")

# Butcher's seven-stage Runge-Kutta method of order 6 (J. C. Butcher, 1964): nodes, rows of the
# stage matrix, weights. tests/test_systems_integrate.py measures its order of convergence.
_NODES = (0.0, 1 / 3, 2 / 3, 1 / 3, 1 / 2, 1 / 2, 1.0)
_STAGES = (
    (),
    (1 / 3,),
    (0.0, 2 / 3),
    (1 / 12, 1 / 3, -1 / 12),
    (-1 / 16, 9 / 8, -3 / 16, -3 / 8),
    (0.0, 9 / 8, -3 / 8, -3 / 4, 1 / 2),
    (9 / 44, -9 / 11, 63 / 44, 18 / 11, 0.0, -16 / 11),
)
_WEIGHTS = (11 / 120, 0.0, 27 / 40, 27 / 40, -4 / 15, -4 / 15, 11 / 120)


def rk6_step(
    derivative: Callable[[float, np.ndarray], np.ndarray], x: np.ndarray, t: float, h: float
) -> np.ndarray:
    """One step of length h of Butcher's sixth-order Runge-Kutta method for dx/dt = f(t, x)."""
    slopes: list[np.ndarray] = []
    for node, row in zip(_NODES, _STAGES, strict=True):
        stage = x
        for coefficient, slope in zip(row, slopes, strict=False):
            if coefficient != 0.0:
                stage = stage + (h * coefficient) * slope
        slopes.append(derivative(t + node * h, stage))
    increment = sum(w * slope for w, slope in zip(_WEIGHTS, slopes, strict=True) if w != 0.0)
    return x + h * increment


def substep_count(system: System, dt: float) -> int:
    """Number of Runge-Kutta substeps per control interval dt (each at most system.max_substep)."""
    return max(1, math.ceil(dt / system.max_substep - 1e-9))


def step(
    system: System,
    params: Any,
    state: np.ndarray,
    action: np.ndarray,
    dt: float,
    hold: str = "zero_order",
    next_action: np.ndarray | None = None,
    substeps: int | None = None,
) -> np.ndarray:
    """Integrate one control interval of length dt (eq. 3.34) from states (..., D).

    Zero-order hold applies ``action`` throughout. First-order hold (eq. 3.39) ramps linearly from
    ``action`` (u_{t-1}) at the start to ``next_action`` (u_t) at the end of the interval. A
    discrete system (:attr:`System.discrete`) takes the interval in its own ``step``.
    """
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {HOLDS}, got {hold!r}")
    x = np.asarray(state, dtype=np.float64)
    start = np.asarray(action, dtype=np.float64)
    if system.discrete:
        if hold != "zero_order":
            raise ValueError(f"the {system.kind} steps discretely: it takes zero-order hold only")
        return np.asarray(system.step(x, start, params, dt), dtype=np.float64)
    if hold == "first_order":
        if next_action is None:
            raise ValueError("first-order hold needs next_action (the decision u_t)")
        change = np.asarray(next_action, dtype=np.float64) - start

        def derivative(tau: float, y: np.ndarray) -> np.ndarray:
            return system.dxdt(y, start + (tau / dt) * change, params)
    else:

        def derivative(tau: float, y: np.ndarray) -> np.ndarray:
            return system.dxdt(y, start, params)

    count = substep_count(system, dt) if substeps is None else int(substeps)
    h = dt / count
    for index in range(count):
        x = rk6_step(derivative, x, index * h, h)
    return x


def delayed_step(
    system: System,
    params: Any,
    state: np.ndarray,
    previous: np.ndarray,
    action: np.ndarray,
    dt: float,
    delay: float,
) -> np.ndarray:
    """One zero-order-hold interval whose decision ``action`` arrives ``delay`` seconds late:
    ``previous`` acts over [0, delay), ``action`` over [delay, dt) (an actuation delay, 0 <=
    delay < dt)."""
    if not 0.0 <= delay < dt:
        raise ValueError(f"the delay {delay} s must lie in [0, dt = {dt} s)")
    x = np.asarray(state, dtype=np.float64)
    if delay > 0:
        x = step(system, params, x, previous, delay)
    return step(system, params, x, action, dt - delay)


class Rollouts(NamedTuple):
    """Simulated trajectories of a batch of B rollouts of ``steps`` control intervals.

    ``states`` (B, steps+1, D) are the true states and ``observed`` (B, steps+1, D) the measured
    ones the controller saw; ``actions`` (B, steps, F) holds the decision u_t taken at step t.
    Rollout b is valid up to ``states[b, length[b]]``: it made ``length[b]`` transitions, and every
    later entry is NaN. ``aborted[b]`` says that the abort test stopped it (its last valid state is
    the one that triggered the test).
    """

    states: np.ndarray
    observed: np.ndarray
    actions: np.ndarray
    aborted: np.ndarray
    length: np.ndarray


def simulate(
    system: System,
    params: Any,
    x0: np.ndarray,
    controller: Callable[[np.ndarray, int], np.ndarray],
    steps: int,
    dt: float,
    hold: str,
    noise_std: float | np.ndarray,
    rng: np.random.Generator,
    abort: Callable[[np.ndarray], np.ndarray] | None = None,
    on_rollouts: Callable[[int, int], None] | None = None,
    delay: float = 0.0,
) -> Rollouts:
    """Run B rollouts from true start states x0 (B, D) for ``steps`` intervals of length dt
    (the interaction of Algorithms 2 and 3; control signal of eq. 3.34 / 3.39).

    At each step t the controller sees ``observed_t = x_t + noise_std * rng.standard_normal((B,
    D))`` and returns decisions u_t (B, F). These act over [t, t+1] by the ``hold`` rule of the
    module docstring: u_t held, or ramped from u_{t-1} (zero at t = 0) to u_t; with a ``delay``
    (zero-order hold only) u_{t-1} acts for its first ``delay`` seconds. A rollout for which
    ``abort(x) (B, D) -> (B,) bool`` is true for its start state or after a transition stops
    there. The controller always gets all B rows; stopped rows carry their last observation, and
    their decisions are discarded. The noise is drawn for all B rows at every step, so a rollout's
    noise does not depend on the others. An external system (:mod:`pilco_cli.systems.external`)
    runs the rollouts a group at a time (``on_rollouts(done, B)`` after each group), its
    controller seeing the rows of the group.
    """
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {HOLDS}, got {hold!r}")
    x = np.array(x0, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != system.layout.state_dim:
        raise ValueError(f"x0 must have shape (B, {system.layout.state_dim}), got {x.shape}")
    batch, dim = x.shape
    width = len(system.action_names(params))
    noise = np.asarray(noise_std, dtype=np.float64)
    if noise.shape not in ((), (dim,)) or np.any(noise < 0):
        raise ValueError(f"noise_std must be a scalar or ({dim},) and not negative, got {noise}")
    external = isinstance(system, ExternalSystem)
    if delay and (hold != "zero_order" or system.discrete or external):
        raise ValueError(
            "an actuation delay needs zero-order hold of a continuous system the tool simulates"
        )
    if external:
        if hold != "zero_order":
            raise ValueError("an external system holds each action itself: zero_order only")
        driven = drive(system, params, x, controller, steps, dt, noise, rng, abort, on_rollouts)
        return Rollouts(*driven)

    def measure(true_states: np.ndarray) -> np.ndarray:
        return true_states + noise * rng.standard_normal((batch, dim))

    states = np.full((batch, steps + 1, dim), np.nan)
    observed = np.full((batch, steps + 1, dim), np.nan)
    actions = np.full((batch, steps, width), np.nan)
    length = np.zeros(batch, dtype=np.int64)
    aborted = np.zeros(batch, dtype=bool)
    last_observed = measure(x)
    states[:, 0] = x
    observed[:, 0] = last_observed
    if abort is not None:
        aborted[:] = np.asarray(abort(x), dtype=bool)
    previous = np.zeros((batch, width))
    for t in range(steps):
        active = np.flatnonzero(~aborted)
        if active.size == 0:
            break
        decision = np.asarray(controller(last_observed.copy(), t), dtype=np.float64)
        if decision.shape != (batch, width):
            raise ValueError(f"controller returned shape {decision.shape}, not {(batch, width)}")
        u = decision[active]
        if delay:
            x_next = delayed_step(system, params, x[active], previous[active], u, dt, delay)
        elif hold == "zero_order":
            x_next = step(system, params, x[active], u, dt)
        else:
            x_next = step(system, params, x[active], previous[active], dt, hold, next_action=u)
        previous[active] = u
        actions[active, t] = u
        x[active] = x_next
        states[active, t + 1] = x_next
        measured = measure(x)
        last_observed[active] = measured[active]
        observed[active, t + 1] = measured[active]
        length[active] += 1
        if abort is not None:
            aborted[active] = np.asarray(abort(x_next), dtype=bool)
    return Rollouts(states, observed, actions, aborted, length)
