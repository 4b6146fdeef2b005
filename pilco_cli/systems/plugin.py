"""Checking a plug-in system's behaviour before the tool relies on it (``system.kind: python``).

:mod:`pilco_cli.plugins` finds the plug-in and its description; this module checks that the
object is a :class:`System` that implements its dynamics (``dxdt`` or a discrete ``step``, one of
the two), its tip distance and its cost geometry, and that each gives arrays of the shapes its
description implies: it calls them on a few random states and actions, one at a time and as a
batch. Whatever is wrong, or whatever the plug-in's code raises, is one
:class:`PilcoUserError` that names the plug-in and the method.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from pilco_cli.errors import PilcoUserError
from pilco_cli.plugins import LoadedPlugin, brief
from pilco_cli.systems.base import CostGeometry, System

PROBE_BATCH = 3
_FIX = "see docs/plugins.md"


def plugin_system(loaded: LoadedPlugin, values: Mapping[str, Any], where: str) -> System:
    """The plug-in's :class:`System`, checked with the parameters ``values`` (the task's)."""
    system, entry = loaded.system, loaded.entry
    if not isinstance(system, System):
        raise PilcoUserError(
            f"plug-in {entry} is a {type(system).__name__}, not a pilco_cli.systems.System",
            where,
            "subclass pilco_cli.systems.System; see docs/plugins.md",
        )
    cls = type(system)
    continuous = cls.dxdt is not System.dxdt
    if continuous == system.discrete:
        what = "both dxdt and step" if continuous else "neither dxdt nor step"
        raise PilcoUserError(
            f"plug-in {entry} implements {what}",
            where,
            "implement dxdt (continuous dynamics) or step (discrete), one of them",
        )
    for method in ("tip_distance", "cost_geometry"):
        if getattr(cls, method) is getattr(System, method):
            raise PilcoUserError(f"plug-in {entry} does not implement {method}", where, _FIX)
    substep = system.max_substep
    number = isinstance(substep, int | float) and not isinstance(substep, bool)
    if not system.discrete and not (number and np.isfinite(substep) and substep > 0):
        raise PilcoUserError(
            f"plug-in {entry}'s max_substep {system.max_substep!r} is not a positive number",
            where,
            "set max_substep to the longest Runge-Kutta substep, in seconds",
        )
    params = system.params_from_mapping(values, where)
    check_behaviour(system, params, f"plug-in {entry}", where)
    return system


def check_behaviour(system: System, params: Any, name: str, where: str) -> None:
    """Call the dynamics, tip distance and cost geometry of ``system`` (called ``name`` in
    errors) on random states and actions, and check the shapes and values they return; the
    shipped systems pass the same check (``tests/test_plugins.py``)."""
    d, f = system.layout.state_dim, len(system.action_names(params))
    rng = np.random.default_rng(0)
    states, actions = rng.standard_normal((PROBE_BATCH, d)), rng.standard_normal((PROBE_BATCH, f))

    def called(method: str, function: Callable[..., Any], *args: Any) -> Any:
        try:
            return function(*args)
        except Exception as error:  # the plug-in's own code: any error is the plug-in's
            raise PilcoUserError(f"{name}'s {method} raised {brief(error)}", where, _FIX) from None

    def expect(method: str, result: Any, shape: tuple[int, ...], meaning: str) -> None:
        try:
            array = np.asarray(result, dtype=np.float64)
        except (TypeError, ValueError):
            raise PilcoUserError(
                f"{name}'s {method} returned a {type(result).__name__}, not an array of numbers",
                where,
                _FIX,
            ) from None
        if array.shape != shape:
            raise PilcoUserError(
                f"{name}'s {method} returned shape {array.shape}, not {shape} ({meaning})",
                where,
                _FIX,
            )
        if not np.all(np.isfinite(array)):
            raise PilcoUserError(
                f"{name}'s {method} returned a value that is not finite", where, _FIX
            )

    if system.discrete:
        method, dynamics = "step", lambda x, u: system.step(x, u, params, 0.05)
    else:
        method, dynamics = "dxdt", lambda x, u: system.dxdt(x, u, params)
    batch = f"a batch of {PROBE_BATCH} states of {d} entries"
    expect(method, called(method, dynamics, states, actions), (PROBE_BATCH, d), batch)
    expect(method, called(method, dynamics, states[0], actions[0]), (d,), f"{d} state entries")
    distance = called("tip_distance", system.tip_distance, states, params)
    expect("tip_distance", distance, (PROBE_BATCH,), "one distance per state of a batch")
    if np.any(np.asarray(distance, dtype=np.float64) < 0):
        raise PilcoUserError(f"{name}'s tip_distance is negative", where, _FIX)
    geometry = called("cost_geometry", system.cost_geometry, params)
    if not isinstance(geometry, CostGeometry):
        raise PilcoUserError(
            f"{name}'s cost_geometry returned a {type(geometry).__name__}, not a "
            "pilco_cli.systems.CostGeometry",
            where,
            _FIX,
        )
    _check_geometry(geometry, d, name, where)


def _check_geometry(geometry: CostGeometry, d: int, name: str, where: str) -> None:
    """The shapes of eqs. 3.36-3.38: A (k, D), indices into [x, sin A x, cos A x], C (m, |j|)."""
    try:
        combinations = np.asarray(geometry.angle_combinations, dtype=np.float64)
        matrix = np.asarray(geometry.C, dtype=np.float64)
        indices = tuple(geometry.j_indices)
    except (TypeError, ValueError):
        raise PilcoUserError(
            f"{name}'s cost geometry holds something that is not an array of numbers", where, _FIX
        ) from None
    problem = None
    if combinations.ndim != 2 or combinations.shape[1] != d:
        problem = f"angle_combinations has shape {combinations.shape}, not (k, {d})"
    elif not indices or not all(isinstance(i, int | np.integer) for i in indices):
        problem = "j_indices is not a non-empty tuple of integers"
    elif len(set(indices)) != len(indices) or not all(
        0 <= i < d + 2 * combinations.shape[0] for i in indices
    ):
        problem = (
            f"j_indices {indices} repeat an entry or fall outside the "
            f"{d + 2 * combinations.shape[0]} entries of [x, sin(A x), cos(A x)]"
        )
    elif matrix.ndim != 2 or matrix.shape[1] != len(indices):
        problem = (
            f"C has shape {matrix.shape}, not (m, {len(indices)}) for {len(indices)} j_indices"
        )
    elif not (np.all(np.isfinite(matrix)) and np.all(np.isfinite(combinations))):
        problem = "C or angle_combinations holds a value that is not finite"
    if problem is not None:
        raise PilcoUserError(f"{name}'s cost geometry: {problem}", where, _FIX)
