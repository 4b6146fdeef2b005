"""Gymnasium environments as the tool meets them: made once per process, their facts read.

A task with ``system: {kind: gymnasium, id: Pendulum-v1, make: {...}}`` names an environment of
the optional Gymnasium package (``pip install -e '.[gym]'``; MuJoCo's environments come with
it). :func:`environment` makes it (``gymnasium.make(id, **make)``, without the time limit on
its episodes: the task's durations decide how long a rollout is) once per process and keeps it:
the task specification reads its control interval and action bounds (:func:`environment_facts`),
and the simulator (:mod:`pilco_cli.systems.gym`) drives the same object through its rollouts.
Everything that can go wrong (no Gymnasium, an unknown id, arguments ``make`` refuses, an action
space that is not a box) is a :class:`PilcoUserError` of one line.
"""

from __future__ import annotations

import importlib.util
import json
import threading
from collections.abc import Mapping
from typing import Any, NamedTuple

from pilco_cli.errors import PilcoUserError

__all__ = ["EnvironmentFacts", "environment", "environment_facts"]

INSTALL_FIX = "install the gym extra: pip install -e '.[gym]' in the repository"
UNLIMITED_STEPS = 2**62  # "no time limit": longer than any rollout a task allows


class EnvironmentFacts(NamedTuple):
    """What a task needs to know of an environment: its control interval dt (s) and the bounds
    of its actions (one entry per action)."""

    dt: float
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]


_MADE: dict[str, Any] = {}
_LOCK = threading.Lock()


def environment(env_id: str, make: Mapping[str, Any], copy: int = 0) -> Any:
    """Copy number ``copy`` of the environment ``gymnasium.make(env_id, **make)`` of this
    process (made at the first call, then the same object)."""
    key = json.dumps([env_id, dict(make), copy], sort_keys=True)
    with _LOCK:
        if key not in _MADE:
            _MADE[key] = _make(env_id, make)
        return _MADE[key]


def environment_facts(env_id: str, make: Mapping[str, Any]) -> EnvironmentFacts:
    """The control interval and action bounds of the environment ``env_id``."""
    env = environment(env_id, make)
    space = env.action_space
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    shape = getattr(space, "shape", None)
    if low is None or high is None or shape is None or len(shape) != 1:
        raise PilcoUserError(
            f"environment {env_id}'s actions are a {type(space).__name__}, not a box of numbers",
            fix="use an environment with continuous actions (a Box action space)",
        )
    dt = getattr(env.unwrapped, "dt", None)
    if not isinstance(dt, int | float) or not dt > 0:
        raise PilcoUserError(
            f"environment {env_id} does not say its control interval (no positive unwrapped.dt)",
            fix="use an environment whose unwrapped.dt gives the time per step",
        )
    return EnvironmentFacts(float(dt), tuple(float(v) for v in low), tuple(float(v) for v in high))


def _make(env_id: str, make: Mapping[str, Any]) -> Any:
    if importlib.util.find_spec("gymnasium") is None:
        raise PilcoUserError(
            "system.kind gymnasium needs Gymnasium, which is not installed", fix=INSTALL_FIX
        )
    import gymnasium

    try:
        return gymnasium.make(env_id, max_episode_steps=UNLIMITED_STEPS, **dict(make))
    except gymnasium.error.Error as error:
        raise PilcoUserError(
            f"Gymnasium cannot make {env_id!r}: {error}",
            fix="check system.id (gymnasium.pprint_registry() lists the ids)",
        ) from None
    except ModuleNotFoundError as error:
        raise PilcoUserError(
            f"environment {env_id!r} needs the module {error.name!r}, which is not installed",
            fix=INSTALL_FIX + " (MuJoCo's environments need gymnasium[mujoco])",
        ) from None
    except Exception as error:  # the environment's own code: any error is about the environment
        raise PilcoUserError(
            f"Gymnasium cannot make {env_id!r} with {dict(make)} ({type(error).__name__}: {error})",
            fix="check system.id and system.make (the keyword arguments of the environment)",
        ) from None
