"""What every simulated system provides: dynamics, energy, tip distance and cost geometry.

A :class:`System` is an immutable description of one kind of system; its physical parameters are a
separate frozen dataclass (``System.params_type``) so that one system can be simulated with many
parameter sets. Everything here is NumPy and batched over leading axes: states ``(..., D)``,
actions ``(..., F)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pilco_cli.errors import PilcoUserError
from pilco_cli.layouts import StateLayout


@dataclass(frozen=True)
class CostGeometry:
    """The report's cost coordinates j(x) and matrix C (eqs. 3.36-3.38, 3.41-3.42, 3.45, 3.47).

    ``j = concat([x, sin(A x), cos(A x)])[j_indices]`` with ``A = angle_combinations`` (k, D), and
    the squared distance of the cost is ``d^2 = |C (j - j_target)|^2`` (``T^{-1} = a^2 C^T C``).
    """

    angle_combinations: np.ndarray
    j_indices: tuple[int, ...]
    C: np.ndarray

    def j_of(self, state: np.ndarray) -> np.ndarray:
        """j(x) of states (..., D) -> (..., len(j_indices)).

        Only the state entries that j depends on are read, so "don't care" entries may be NaN.
        """
        state = np.asarray(state, dtype=np.float64)
        combos = np.asarray(self.angle_combinations, dtype=np.float64)
        dim = combos.shape[1]
        used = [index for index in self.j_indices if index < dim]
        used_columns = sorted(set(np.flatnonzero(np.any(combos != 0, axis=0)).tolist()))
        angles = state[..., used_columns] @ combos[:, used_columns].T
        # NaN entries that j ignores must not leak through the concatenation below.
        plain = np.zeros((*state.shape[:-1], dim))
        plain[..., used] = state[..., used]
        augmented = np.concatenate([plain, np.sin(angles), np.cos(angles)], axis=-1)
        return augmented[..., list(self.j_indices)]

    def j_target(self, target_state: np.ndarray) -> np.ndarray:
        """j of a target state (D,), whose ignored entries may be NaN (e.g. [0, *, *, pi])."""
        return self.j_of(np.asarray(target_state, dtype=np.float64))

    def distance(self, state: np.ndarray, target_state: np.ndarray) -> np.ndarray:
        """|C (j(x) - j_target)| of states (..., D): the distance d the cost measures."""
        offset = self.j_of(state) - self.j_target(target_state)
        return np.linalg.norm(offset @ np.asarray(self.C, dtype=np.float64).T, axis=-1)


@dataclass(frozen=True)
class System:
    """One kind of simulated system. Subclasses implement the physics; instances are immutable.

    ``max_substep`` (s) is the longest Runge-Kutta substep :func:`pilco_cli.systems.integrate.step`
    takes for this system, chosen so that simulations stay within 1e-8 of a high-accuracy
    reference (see ``benchmarks/results/simulate.md``).
    """

    kind: str
    layout: StateLayout
    params_type: type
    max_substep: float

    def default_params(self) -> Any:
        """The parameters of the report's experiments (appendix C, unicycle notes)."""
        return self.params_type()

    def params_from_mapping(self, values: Mapping[str, Any], where: str | None = None) -> Any:
        """Parameters with the defaults replaced by ``values`` (names as in the task files)."""
        names = [field.name for field in dataclasses.fields(self.params_type)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise PilcoUserError(
                f"unknown {self.kind} parameter(s) {', '.join(unknown)}",
                where,
                f"use only {', '.join(names)}",
            )
        try:
            return dataclasses.replace(self.default_params(), **dict(values))
        except PilcoUserError as error:
            raise PilcoUserError(error.what, where or error.where, error.fix) from None

    def action_names(self, params: Any) -> tuple[str, ...]:
        """Names of the control inputs; their number is the action dimension F."""
        raise NotImplementedError

    def dxdt(self, state: np.ndarray, action: np.ndarray, params: Any) -> np.ndarray:
        """Time derivative of states (..., D) under actions (..., F) held at their value."""
        raise NotImplementedError

    def tip_distance(self, state: np.ndarray, params: Any) -> np.ndarray:
        """Distance d(x) (m) from the tip to its target, as the report's evaluation measures it."""
        raise NotImplementedError

    def energy(self, state: np.ndarray, params: Any) -> np.ndarray:
        """Total mechanical energy (J) of states (..., D), conserved without friction and input."""
        raise NotImplementedError

    def cost_geometry(self, params: Any) -> CostGeometry:
        """The cost coordinates j and matrix C of the report's saturating cost for this system."""
        raise NotImplementedError


def check_parameters(kind: str, params: Any, nonnegative: tuple[str, ...] = ()) -> None:
    """Raise :class:`PilcoUserError` unless every numeric field of ``params`` is finite and positive
    (or, for the names in ``nonnegative``, at least zero)."""
    for field in dataclasses.fields(params):
        value = getattr(params, field.name)
        if isinstance(value, str):
            continue
        ok = isinstance(value, int | float) and math.isfinite(value)
        ok = ok and (value >= 0 if field.name in nonnegative else value > 0)
        if not ok:
            bound = "at least 0" if field.name in nonnegative else "positive"
            raise PilcoUserError(
                f"{kind} parameter {field.name} = {value!r} is not a finite number {bound}",
                f"{kind} parameters",
                f"set {field.name} to a {bound} number",
            )


def columns(array: np.ndarray) -> list[np.ndarray]:
    """The entries of the last axis of ``array`` as a list of arrays (..., ) (as float64)."""
    array = np.asarray(array, dtype=np.float64)
    return [array[..., index] for index in range(array.shape[-1])]


def check_action(action: np.ndarray, count: int, kind: str) -> list[np.ndarray]:
    """The ``count`` entries of actions (..., count) as a list; a wrong width is a ValueError."""
    action = np.asarray(action, dtype=np.float64)
    if action.shape[-1:] != (count,):
        raise ValueError(f"{kind} takes actions of shape (..., {count}), got {action.shape}")
    return columns(action)


def solve_2x2(a11, a12, a21, a22, r1, r2):
    """Solve [[a11, a12], [a21, a22]] x = [r1, r2] elementwise over batched entries (Cramer)."""
    determinant = a11 * a22 - a12 * a21
    return (a22 * r1 - a12 * r2) / determinant, (a11 * r2 - a21 * r1) / determinant


def solve_3x3(a11, a12, a13, a21, a22, a23, a31, a32, a33, r1, r2, r3):
    """Solve the 3x3 system with rows (a11, a12, a13), ... and right-hand side (r1, r2, r3)
    elementwise over batched entries (Cramer's rule)."""
    minor1 = a22 * a33 - a23 * a32
    minor2 = a21 * a33 - a23 * a31
    minor3 = a21 * a32 - a22 * a31
    determinant = a11 * minor1 - a12 * minor2 + a13 * minor3
    x1 = r1 * minor1 - a12 * (r2 * a33 - a23 * r3) + a13 * (r2 * a32 - a22 * r3)
    x2 = a11 * (r2 * a33 - a23 * r3) - r1 * minor2 + a13 * (a21 * r3 - r2 * a31)
    x3 = a11 * (a22 * r3 - r2 * a32) - a12 * (a21 * r3 - r2 * a31) + r1 * minor3
    return x1 / determinant, x2 / determinant, x3 / determinant
