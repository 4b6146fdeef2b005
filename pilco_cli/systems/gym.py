"""A Gymnasium environment as a system the tool drives (``system.kind: gymnasium``).

:class:`GymSystem` reads PILCO's state from the environment as the task says (``states[i].read``:
an entry of the observation, or an attribute path such as ``unwrapped.state[0]`` or MuJoCo's
``unwrapped.data.qpos[1]``), scales PILCO's actions into the environment's, and ends a rollout
where the environment ends its episode (``terminated``, or ``truncated`` by a limit of its
own: the tool lifts the time limit), which then counts as aborted. With
``start: task`` every rollout starts from the x_0 the tool drew from p(x_0): after the
environment's own reset (seeded from the run), each state entry is written into its attribute
path, and a MuJoCo environment recomputes its derived quantities (``set_state``). With
``start: environment`` the environment's reset decides, and the run records the start.

The distance the cost and the evaluation measure is the task's: per state entry a weight
``scale`` and a target, linear entries by their difference and angles by the chord between the
angle and its target (:meth:`GymSystem.cost_geometry`, the report's eqs. 3.36-3.38 with a
diagonal C).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from pilco_cli.catalog import SystemDescription
from pilco_cli.environments import environment
from pilco_cli.errors import PilcoUserError
from pilco_cli.systems.base import CostGeometry, params_type
from pilco_cli.systems.external import ExternalSystem

_PATH = re.compile(r"^(?P<root>obs|unwrapped(?:\.[A-Za-z_][A-Za-z0-9_]*)+)\[(?P<index>[0-9]+)\]$")


class _Location:
    """Where one state entry lives: entry ``index`` of the observation (``attributes`` None) or
    of the array at the attribute path ``attributes`` of the environment."""

    def __init__(self, text: str) -> None:
        match = _PATH.match(text)
        if match is None:
            raise ValueError(f"not a state location: {text!r}")
        root, self.index, self.text = match["root"], int(match["index"]), text
        self.attributes = None if root == "obs" else tuple(root.split("."))

    def array(self, env: Any, observation: Any) -> Any:
        if self.attributes is None:
            return observation
        value = env
        for name in self.attributes:
            value = getattr(value, name)
        return value


class GymSystem(ExternalSystem):
    """The environment ``env_id`` (made with ``make``), read and written as ``spec`` says; up to
    ``parallel_sessions`` copies of it drive rollouts in lockstep (an evaluation)."""

    parallel_sessions = 64

    def __init__(self, spec: Any) -> None:
        self.spec = spec
        self.env_id, self.make = spec.id, dict(spec.make)
        self.description: SystemDescription = spec.description
        self.locations = tuple(_Location(state.read) for state in spec.states)
        self.action_scale = np.array([action.scale for action in spec.actions])
        self.scales = np.array([state.scale for state in spec.states])
        self.targets = np.array([0.0 if s.target is None else s.target for s in spec.states])
        self.angles = np.array([state.angle for state in spec.states])
        self.start_from_task = spec.start == "task"
        self.params = params_type(self.description, "EnvironmentParams", __name__)
        self._copies, self._free = 0, []  # copies of the environment made, and those not in use

    def __repr__(self) -> str:
        return f"GymSystem({self.env_id!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, GymSystem) and other.spec == self.spec

    def __hash__(self) -> int:
        return hash(self.env_id)

    @property
    def catalog_entry(self) -> SystemDescription:  # type: ignore[override]
        return self.description

    @property
    def params_type(self) -> type:  # type: ignore[override]
        return self.params

    def open(self, params: Any, dt: float) -> GymSession:
        """A session on a copy of the environment no other open session of this process uses
        (the copies are made once and kept)."""
        copy = self._free.pop() if self._free else self._copies
        self._copies = max(self._copies, copy + 1)
        return GymSession(self, environment(self.env_id, self.make, copy), copy)

    def tip_distance(self, state: np.ndarray, params: Any) -> np.ndarray:
        """d(x): the weighted distance of ``state`` (..., D) to the targets (module docstring)."""
        x = np.asarray(state, dtype=np.float64)
        linear = (self.scales * (x - self.targets)) ** 2
        chord = self.scales**2 * (
            (np.sin(x) - np.sin(self.targets)) ** 2 + (np.cos(x) - np.cos(self.targets)) ** 2
        )
        return np.sqrt(np.sum(np.where(self.angles, chord, linear), axis=-1))

    def cost_geometry(self, params: Any) -> CostGeometry:
        """j = [weighted linear entries, sin and cos of weighted angles], C = diag(scales)."""
        d = self.scales.size
        weighted = self.scales > 0
        linear = [i for i in range(d) if weighted[i] and not self.angles[i]]
        angles = [i for i in range(d) if weighted[i] and self.angles[i]]
        k = len(angles)
        combinations = np.zeros((k, d))
        combinations[np.arange(k), angles] = 1.0
        indices = (*linear, *(d + i for i in range(k)), *(d + k + i for i in range(k)))
        weights = [*self.scales[linear], *self.scales[angles], *self.scales[angles]]
        return CostGeometry(combinations, tuple(int(i) for i in indices), np.diag(weights))

    def check(self) -> None:
        """Reset the environment once and read every state entry (and write it back, for
        ``start: task``); a location that does not hold a number is a one-line error."""
        session = self.open(None, 0.0)
        try:
            session.reset(np.zeros(len(self.locations)), 0, probe=True)
        finally:
            session.close()


class GymSession:
    """Rollouts of one environment; the environment itself stays open for the next batch."""

    def __init__(self, system: GymSystem, env: Any, copy: int) -> None:
        self.system, self.env, self.copy = system, env, copy
        self.observation: Any = None

    def reset(self, start: np.ndarray, seed: int, probe: bool = False) -> np.ndarray:
        try:
            self.observation, _ = self.env.reset(seed=seed % 2**32)
        except Exception as error:  # the environment's own code
            raise PilcoUserError(
                f"{self.system.env_id}'s reset raised {type(error).__name__}: {error}", "system.id"
            ) from None
        if self.system.start_from_task:
            if probe:
                start = self._read()
            written = zip(self.system.locations, start, strict=True)
            for index, (location, value) in enumerate(written):
                array = location.array(self.env, self.observation)
                try:
                    array[location.index] = value
                except (TypeError, IndexError, KeyError, ValueError) as error:
                    raise PilcoUserError(
                        f"cannot write the start state into {location.text} ({error})",
                        f"system.states.{index}.read",
                        "read the state from an array attribute, or use start: environment",
                    ) from None
            unwrapped = self.env.unwrapped
            if hasattr(unwrapped, "set_state") and hasattr(unwrapped, "data"):
                unwrapped.set_state(unwrapped.data.qpos.copy(), unwrapped.data.qvel.copy())
        return self._read()

    def act(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        scaled = np.asarray(action, dtype=np.float64) * self.system.action_scale
        scaled = scaled.astype(self.env.action_space.dtype)
        self.observation, _, terminated, truncated, _ = self.env.step(scaled)
        return self._read(), bool(terminated or truncated)

    def close(self) -> None:
        """Give the copy of the environment back: it serves the next batch of this process."""
        self.system._free.append(self.copy)

    def _read(self) -> np.ndarray:
        values = np.empty(len(self.system.locations))
        for index, location in enumerate(self.system.locations):
            try:
                value = float(location.array(self.env, self.observation)[location.index])
            except (AttributeError, TypeError, IndexError, KeyError, ValueError) as error:
                raise PilcoUserError(
                    f"{location.text} of {self.system.env_id} is not a number ({error})",
                    f"system.states.{index}.read",
                    "give the attribute path of an array entry, or 'obs[i]'",
                ) from None
            values[index] = value
        return values
