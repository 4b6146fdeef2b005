"""Systems the tool cannot integrate but drives one control interval at a time: a real rig over a
socket (:mod:`pilco_cli.systems.remote`), a Gymnasium environment (:mod:`pilco_cli.systems.gym`).

An :class:`ExternalSystem` opens a :class:`Session` for each rollout it drives at once. The
session's ``reset`` starts a rollout and returns the measured start state; ``act`` applies an
action for one
interval dt (zero-order hold: the system holds it) and returns the state measured at its end;
``close`` ends the session. :func:`drive` runs the rollouts of a batch through up to
``parallel_sessions`` sessions in lockstep (a rig: one), with the same contract as the batched
simulation
(:func:`pilco_cli.systems.integrate.simulate`): the same :class:`Rollouts`, the same abort test,
and the task's measurement noise added to what the system measures. A rollout the system ends
itself (``act`` says so) counts as aborted there.

The facts of an external system (its states, actions, tip distance and cost geometry) are its
own (a Gymnasium environment's, from the task) or those of a system it describes
(:class:`DescribedExternalSystem`: a rig over a socket, described as a shipped kind or a
plug-in). Its dynamics are whatever the real system does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from pilco_cli.systems.base import CostGeometry, System


class Session(Protocol):
    """One connection to an external system, for the rollouts of one batch."""

    def reset(self, start: np.ndarray, seed: int) -> np.ndarray:
        """Start a rollout near ``start`` (D,) (the system may not be able to set it exactly;
        ``seed`` seeds whatever randomness its own reset has) and return the measured start
        state (D,)."""
        ...

    def act(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        """Apply ``action`` (F,) for one interval; the state (D,) measured at its end, and
        whether the system ended the rollout there (a fallen pole, a safety stop)."""
        ...

    def close(self) -> None:
        """End the session (also after an error)."""
        ...


def finite_numbers(value: Any, count: int) -> bool:
    """Whether ``value`` (parsed JSON) is a list of ``count`` finite numbers (no booleans)."""
    return (
        isinstance(value, list)
        and len(value) == count
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        and all(math.isfinite(v) for v in value)
    )


class Pace:
    """Real time, one interval dt after another: :meth:`start` at a rollout's start, then
    :meth:`wait` before each step sleeps until one interval after the previous step (or the
    start). A step that comes late is not made up for: the next interval starts from it."""

    def __init__(self, dt: float) -> None:
        self.dt, self.due = dt, 0.0

    def start(self) -> None:
        self.due = time.monotonic() + self.dt

    def wait(self) -> None:
        time.sleep(max(0.0, self.due - time.monotonic()))
        self.due = max(self.due, time.monotonic()) + self.dt


class ExternalSystem(System):
    """A system driven through a :class:`Session` (a subclass implements :meth:`open`, and the
    tip distance and cost geometry of a :class:`System`). ``parallel_sessions``: how many
    sessions may be open at once, each driving a rollout of its own (a rig: one)."""

    parallel_sessions: int = 1

    def open(self, params: Any, dt: float) -> Session:
        """A new session with the system, whose control interval is ``dt`` (s)."""
        raise NotImplementedError


class DescribedExternalSystem(ExternalSystem):
    """An external system whose facts (description, parameters, tip distance, cost geometry)
    are those of a system the tool knows, ``described``."""

    def __init__(self, described: System) -> None:
        self.described = described

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.described!r})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.__dict__ == self.__dict__

    def __hash__(self) -> int:
        return hash((type(self), self.described))

    @property
    def catalog_entry(self):  # type: ignore[override]
        return self.described.catalog_entry

    @property
    def params_type(self) -> type:  # type: ignore[override]
        return self.described.params_type

    def tip_distance(self, state: np.ndarray, params: Any) -> np.ndarray:
        return self.described.tip_distance(state, params)

    def cost_geometry(self, params: Any) -> CostGeometry:
        return self.described.cost_geometry(params)


def drive(
    system: ExternalSystem,
    params: Any,
    x0: np.ndarray,
    controller: Callable[[np.ndarray, int], np.ndarray],
    steps: int,
    dt: float,
    noise_std: np.ndarray,
    rng: np.random.Generator,
    abort: Callable[[np.ndarray], np.ndarray] | None,
    on_rollouts: Callable[[int, int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run the rollouts from the start states x0 (B, D) through sessions of ``system``: the
    fields of :class:`pilco_cli.systems.integrate.Rollouts`, whose contract
    :func:`pilco_cli.systems.integrate.simulate` states.

    Up to ``system.parallel_sessions`` rollouts run in lockstep, one session each (a Gymnasium
    environment has copies; a rig has one), and the controller gets their rows together; the
    rollouts start in order, each with a seed drawn from ``rng``, and its noise is drawn in
    order of the rollouts at every step. ``on_rollouts(done, total)`` follows the progress
    after each group of rollouts run together."""
    batch, dim = x0.shape
    width = len(system.action_names(params))
    states = np.full((batch, steps + 1, dim), np.nan)
    observed = np.full((batch, steps + 1, dim), np.nan)
    actions = np.full((batch, steps, width), np.nan)
    length = np.zeros(batch, dtype=np.int64)
    aborted = np.zeros(batch, dtype=bool)

    def stopped(x: np.ndarray) -> bool:
        return abort is not None and bool(abort(x[None])[0])

    sessions: list[Session] = []
    try:
        for _ in range(max(1, min(system.parallel_sessions, batch))):
            sessions.append(system.open(params, dt))
        for first in range(0, batch, len(sessions)):
            rows = list(range(first, min(first + len(sessions), batch)))
            for session, b in zip(sessions, rows, strict=False):
                x = session.reset(x0[b], int(rng.integers(2**63)))
                states[b, 0] = x
                observed[b, 0] = x + noise_std * rng.standard_normal(dim)
                aborted[b] = stopped(x)
            for t in range(steps):
                active = [(s, b) for s, b in zip(sessions, rows, strict=False) if not aborted[b]]
                if not active:
                    break
                chosen = [b for _, b in active]
                u = np.asarray(controller(observed[chosen, t].copy(), t), dtype=np.float64)
                if u.shape != (len(chosen), width):
                    raise ValueError(f"controller returned {u.shape}, not {(len(chosen), width)}")
                for (session, b), action in zip(active, u, strict=True):
                    x, ended = session.act(action)
                    actions[b, t], states[b, t + 1] = action, x
                    observed[b, t + 1] = x + noise_std * rng.standard_normal(dim)
                    length[b] += 1
                    aborted[b] = ended or stopped(x)
            if on_rollouts is not None:
                on_rollouts(rows[-1] + 1, batch)
    finally:
        for session in sessions:
            session.close()
    return states, observed, actions, aborted, length
