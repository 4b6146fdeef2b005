"""What every simulated system provides: dynamics, energy, tip distance and cost geometry.

A :class:`System` is the behaviour of one kind of system, the second half of the interface a
system implements; the first half, its facts (names, angles, actuators, parameters, options), is
its :class:`pilco_cli.catalog.SystemDescription`, which the system reads as ``catalog_entry``. Its
physical parameters are a separate frozen dataclass (``System.params_type``, built from the
catalog entry by :func:`params_type`) so that one system can be simulated with many parameter
sets. A system implements :meth:`System.dxdt` (continuous dynamics, simulated under zero- or
first-order hold by :mod:`pilco_cli.systems.integrate`), :meth:`System.tip_distance`,
:meth:`System.energy` and :meth:`System.cost_geometry`. Everything here is NumPy and batched over
leading axes: states ``(..., D)``, actions ``(..., F)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from pilco_cli.catalog import StateLayout, SystemDescription
from pilco_cli.errors import PilcoUserError


@dataclass(frozen=True)
class CostGeometry:
    """The report's cost coordinates j(x) and matrix C (eqs. 3.36-3.38, 3.41-3.42, 3.45, 3.47).

    ``j = concat([x, sin(A x), cos(A x)])[j_indices]`` with ``A = angle_combinations`` (k, D), and
    the squared distance of the cost is ``d^2 = |C (j - j_target)|^2`` (``T^{-1} = a^2 C^T C``).
    A system states its geometry; :func:`pilco_cli.costs.cost_model` evaluates it.
    """

    angle_combinations: np.ndarray
    j_indices: tuple[int, ...]
    C: np.ndarray


def params_type(entry: SystemDescription, name: str, module: str) -> type:
    """The frozen dataclass ``module.name`` of the physical parameters and options of ``entry``.

    One field per parameter (float) and option (str), in the catalog's order, with the catalog's
    defaults. Constructing one checks every value against the catalog (a finite number within the
    parameter's bound; an option one of its choices) and raises :class:`PilcoUserError`.
    """
    fields: list[tuple[str, type, Any]] = [
        (parameter.name, float, dataclasses.field(default=parameter.default))
        for parameter in entry.parameters
    ]
    fields += [
        (option.name, str, dataclasses.field(default=option.default)) for option in entry.options
    ]
    units = ", ".join(f"{parameter.name} ({parameter.unit})" for parameter in entry.parameters)
    namespace = {
        "__doc__": f"Parameters of the {entry.kind}, as its catalog entry lists them: {units}.",
        "__post_init__": lambda params: _check_parameters(entry, params),
    }
    made = dataclasses.make_dataclass(name, fields, frozen=True, namespace=namespace)
    made.__module__ = module
    return made


def _check_parameters(entry: SystemDescription, params: Any) -> None:
    """Raise :class:`PilcoUserError` unless the catalog admits every field of ``params``."""
    where = f"{entry.kind} parameters"
    for parameter in entry.parameters:
        value, bound = getattr(params, parameter.name), parameter.bound_text
        if not parameter.admits(value):
            raise PilcoUserError(
                f"{entry.kind} parameter {parameter.name} = {value!r} is not a finite number "
                f"{bound}",
                where,
                f"set {parameter.name} to a {bound} number",
            )
    for option in entry.options:
        value = getattr(params, option.name)
        if value not in option.choices:
            raise PilcoUserError(
                f"{entry.kind} parameter {option.name} = {value!r} is not one of {option.choices}",
                where,
                f"use one of {', '.join(map(repr, option.choices))}",
            )


class System:
    """One kind of system. Subclasses implement the physics and set the class attributes below;
    a system holds no state of its own, so one instance serves every run.

    - ``catalog_entry``: its facts (:class:`pilco_cli.catalog.SystemDescription`).
    - ``params_type``: the frozen dataclass of its parameters; built from ``catalog_entry`` by
      :func:`params_type` when a subclass does not set it.
    - ``max_substep`` (s): the longest Runge-Kutta substep
      :func:`pilco_cli.systems.integrate.step` takes for it, chosen for the shipped systems so
      that simulations stay within 1e-8 of a high-accuracy reference (see
      ``benchmarks/results/simulate.md``).

    The dynamics are either continuous, :meth:`dxdt` (integrated under zero- or first-order
    hold), or discrete, :meth:`step` (one control interval at a time, zero-order hold only).
    """

    catalog_entry: ClassVar[SystemDescription]
    params_type: ClassVar[type]
    max_substep: ClassVar[float] = 0.01

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        entry = cls.__dict__.get("catalog_entry")
        if isinstance(entry, SystemDescription) and "params_type" not in cls.__dict__:
            made = params_type(entry, f"{cls.__name__}Params", cls.__module__)
            made.__qualname__ = f"{cls.__qualname__}.params_type"  # pickle finds it there
            cls.params_type = made

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self)

    def __hash__(self) -> int:
        return hash(type(self))

    @property
    def discrete(self) -> bool:
        """Whether the system gives its dynamics as a discrete :meth:`step`, not as
        :meth:`dxdt`."""
        return type(self).step is not System.step

    @property
    def kind(self) -> str:
        """The kind of the system, as task files name it (``system.kind``)."""
        return self.catalog_entry.kind

    @property
    def layout(self) -> StateLayout:
        """Names of the state entries and which of them are angles (the catalog entry's)."""
        return self.catalog_entry.layout

    def default_params(self) -> Any:
        """The parameters of the report's experiments (appendix C, ``docs/unicycle.md``)."""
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
        """Names of the control inputs with the options of ``params`` (the catalog entry's
        actuators); their number is the action dimension F."""
        entry = self.catalog_entry
        return entry.action_names(
            {option.name: getattr(params, option.name) for option in entry.options}
        )

    def dxdt(self, state: np.ndarray, action: np.ndarray, params: Any) -> np.ndarray:
        """Time derivative of states (..., D) under actions (..., F) held at their value."""
        raise NotImplementedError

    def step(self, state: np.ndarray, action: np.ndarray, params: Any, dt: float) -> np.ndarray:
        """The states (..., D) one control interval dt after states (..., D), under actions
        (..., F) held over the interval; only a discrete system implements it."""
        raise NotImplementedError

    def tip_distance(self, state: np.ndarray, params: Any) -> np.ndarray:
        """Distance d(x) (m) from the tip to its target, as the report's evaluation measures it."""
        raise NotImplementedError

    def energy(self, state: np.ndarray, params: Any) -> np.ndarray:
        """Total mechanical energy (J) of states (..., D), conserved without friction and input
        (optional: the tests of the shipped systems check their equations with it)."""
        raise NotImplementedError

    def cost_geometry(self, params: Any) -> CostGeometry:
        """The cost coordinates j and matrix C of the report's saturating cost for this system."""
        raise NotImplementedError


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
