"""The catalog of system facts: what each system is, described once for the whole tool.

A :class:`SystemDescription` says everything about a kind of system that does not need its
physics: the names, units and meanings of its state entries (in the order of every vector and
file of the tool), which of them are angles, the default cost target ("don't care" = ``None``),
its actuators, its physical parameters (default, unit, meaning, lower bound) and its options
(the Pendubot's ``actuated``, which decides which actuators exist). The task specification
(:mod:`pilco_cli.spec.system_params`) builds its system models from it, and the simulators
(:mod:`pilco_cli.systems`) build their parameter types from it; neither writes a name or a
default of its own.

This is the first half of the interface a system implements. The second half is the behaviour:
a :class:`pilco_cli.systems.System` with the continuous dynamics ``dxdt``, the tip distance and
the cost geometry, which reads its description from here. This module is the lowest layer: it
imports nothing of the package but :mod:`pilco_cli.errors`, so that the task specification can
validate vector lengths and names without the simulators.

The shipped systems are the report's (state orders of tables C.1-C.4; the unicycle as in
``docs/unicycle.md``); the actuators keep the report's symbols as :attr:`Action.symbol`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from pilco_cli.errors import PilcoUserError

__all__ = [
    "CATALOG",
    "GRAVITY",
    "STATE_LAYOUTS",
    "SYSTEM_KINDS",
    "Action",
    "Option",
    "Parameter",
    "State",
    "StateLayout",
    "SystemDescription",
    "describe",
]

GRAVITY = 9.82  # m/s^2, as everywhere in the report


@dataclass(frozen=True)
class StateLayout:
    """Names of the state entries of a system, and which of them are angles (radians)."""

    state_names: tuple[str, ...]
    angle_names: tuple[str, ...]

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def angle_indices(self) -> tuple[int, ...]:
        return tuple(self.state_names.index(name) for name in self.angle_names)

    def index(self, name: str) -> int:
        return self.state_names.index(name)


@dataclass(frozen=True)
class State:
    """One entry of the state vector.

    ``angle``: the entry is an angle in radians; the tool then works with its sine and cosine
    (policy inputs, cost coordinates) and never wraps it. ``target``: its entry of the default
    cost target (``None``: "don't care"); an angle's target holds modulo 2 pi.
    """

    name: str
    unit: str
    description: str
    angle: bool = False
    target: float | None = None


@dataclass(frozen=True)
class Action:
    """One control input (actuator), in the order of ``control.u_max`` and of the actions.

    ``symbol`` is the report's name for it. ``when = (option, choice)``: the actuator exists
    only when the system's option has that choice (the Pendubot's outer torque); ``None``:
    always. ``limit``: the largest magnitude the actuator can apply, the default of its entry
    of ``control.u_max`` and the most that entry may be; ``None``: no limit of its own.
    """

    name: str
    unit: str
    description: str
    symbol: str
    when: tuple[str, str] | None = None
    limit: float | None = None


@dataclass(frozen=True)
class Parameter:
    """A physical parameter: a finite number above ``lower_bound`` (or equal to it where
    ``bound_allowed``, as a friction coefficient of 0), ``default`` unless the task sets it."""

    name: str
    default: float
    unit: str
    description: str
    lower_bound: float = 0.0
    bound_allowed: bool = False

    @property
    def bound_text(self) -> str:
        """The admissible values in words: "positive", "at least 0", "greater than 1"."""
        if self.bound_allowed:
            return f"at least {self.lower_bound:g}"
        return "positive" if self.lower_bound == 0 else f"greater than {self.lower_bound:g}"

    def admits(self, value: Any) -> bool:
        """Whether ``value`` is an admissible value (a finite real number within the bound)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if not math.isfinite(value):
            return False
        return value >= self.lower_bound if self.bound_allowed else value > self.lower_bound


@dataclass(frozen=True)
class Option:
    """A discrete setting of a system, one of ``choices``; ``default`` unless the task sets it."""

    name: str
    choices: tuple[str, ...]
    default: str
    description: str


@dataclass(frozen=True)
class SystemDescription:
    """Everything the tool knows about a kind of system apart from its physics.

    ``kind`` names it in task files (``system.kind``); ``description`` is one line with the
    report's sections; ``states``, ``actions``, ``parameters`` and ``options`` are in the order
    of the vectors and task files. The constructor checks the description and raises
    :class:`PilcoUserError` for a malformed one.
    """

    kind: str
    description: str
    states: tuple[State, ...]
    actions: tuple[Action, ...]
    parameters: tuple[Parameter, ...]
    options: tuple[Option, ...] = ()

    def __post_init__(self) -> None:
        where = f"system {self.kind!r}"
        if not self.kind.isidentifier():
            raise PilcoUserError("the kind is not a name of letters, digits and '_'", where)
        groups = {"state": self.states, "action": self.actions}
        groups["parameter or option"] = (*self.parameters, *self.options)
        for group, entries in groups.items():
            names = [entry.name for entry in entries]
            if (not names and group != "parameter or option") or len(set(names)) != len(names):
                raise PilcoUserError(f"{group} names {names} are empty or repeated", where)
        for parameter in self.parameters:
            if not parameter.admits(parameter.default):
                raise PilcoUserError(
                    f"parameter {parameter.name}'s default {parameter.default!r} is not "
                    f"{parameter.bound_text}",
                    where,
                )
        options = {option.name: option.choices for option in self.options}
        for option in self.options:
            if option.default not in option.choices:
                raise PilcoUserError(f"option {option.name}'s default is not a choice", where)
        for action in self.actions:
            if action.when is not None and action.when[1] not in options.get(action.when[0], ()):
                raise PilcoUserError(f"action {action.name} depends on no option choice", where)
            if action.limit is not None and not _positive(action.limit):
                raise PilcoUserError(f"action {action.name}'s limit is not positive", where)
        for state in self.states:
            if state.target is not None and not _finite(state.target):
                raise PilcoUserError(f"state {state.name}'s target is not a finite number", where)

    @property
    def layout(self) -> StateLayout:
        """The state names and angle names, in the state's order."""
        return StateLayout(
            tuple(state.name for state in self.states),
            tuple(state.name for state in self.states if state.angle),
        )

    @property
    def default_cost_target(self) -> tuple[float | None, ...]:
        """The default ``cost.target``, one entry per state (``None``: "don't care")."""
        return tuple(state.target for state in self.states)

    def actions_with(
        self, settings: Mapping[str, Any] = MappingProxyType({})
    ) -> tuple[Action, ...]:
        """The actuators that exist with the options in ``settings`` (missing options take their
        defaults; other keys are ignored), in the order of the actions."""
        chosen = {option.name: settings.get(option.name, option.default) for option in self.options}
        return tuple(
            action
            for action in self.actions
            if action.when is None or chosen[action.when[0]] == action.when[1]
        )

    def action_names(self, settings: Mapping[str, Any] = MappingProxyType({})) -> tuple[str, ...]:
        """Names of the actuators that exist with the options in ``settings`` (missing options
        take their defaults; other keys are ignored); their number is the action dimension F."""
        return tuple(action.name for action in self.actions_with(settings))

    def defaults(self) -> dict[str, Any]:
        """The default value of every parameter and option, in the task file's order."""
        values: dict[str, Any] = {p.name: p.default for p in self.parameters}
        values.update((option.name, option.default) for option in self.options)
        return values


def _finite(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)


def _positive(value: Any) -> bool:
    return _finite(value) and value > 0


_GRAVITY = Parameter("g", GRAVITY, "m/s^2", "Acceleration of gravity.")
_FRICTION = Parameter(
    "b",
    0.1,
    "N s/m",
    "Friction coefficient between cart and ground; 0 for none.",
    bound_allowed=True,
)
_FORCE = Action("force", "N", "Horizontal force on the cart.", "u")


def _rate(angle: str, description: str) -> State:
    return State(f"d{angle}", "rad/s", description)


def _angle(name: str, what: str, target: float | None = None) -> State:
    return State(name, "rad", what, angle=True, target=target)


_CART = (
    State("x", "m", "Position of the cart.", target=0.0),
    State("dx", "m/s", "Velocity of the cart."),
)
_CART_MASS = Parameter("m1", 0.5, "kg", "Mass of the cart.")
_LINKS = ((2, "inner"), (3, "outer"))  # the report numbers the links 2 and 3


def _link_states(noun: str) -> tuple[State, ...]:
    """Rates, then angles (anticlockwise from upright, target upright) of two links."""
    rates = tuple(
        _rate(f"theta{i}", f"Angular velocity of the {side} {noun}.") for i, side in _LINKS
    )
    angles = tuple(
        _angle(f"theta{i}", f"Angle of the {side} {noun}, anticlockwise from upright.", 0.0)
        for i, side in _LINKS
    )
    return rates + angles


def _link_parameters(noun: str) -> tuple[Parameter, ...]:
    """Masses, then lengths of two links (thin rods)."""
    masses = tuple(
        Parameter(f"m{i}", 0.5, "kg", f"Mass of the {side} {noun}.") for i, side in _LINKS
    )
    lengths = tuple(
        Parameter(f"l{i}", 0.6, "m", f"Length of the {side} {noun}.") for i, side in _LINKS
    )
    return masses + lengths


_SYSTEMS = (
    SystemDescription(
        kind="cartpole",
        description="Cart with a freely swinging pendulum (report appendix B.1, table C.1).",
        states=(
            *_CART,
            _rate("theta", "Angular velocity of the pendulum."),
            # Table C.1: x = [0, *, *, pi + 2k pi].
            _angle("theta", "Angle of the pendulum, anticlockwise from hanging down.", math.pi),
        ),
        actions=(_FORCE,),
        parameters=(
            _CART_MASS,
            Parameter("m2", 0.5, "kg", "Mass of the pendulum."),
            Parameter("l", 0.6, "m", "Length of the pendulum."),
            _FRICTION,
            _GRAVITY,
        ),
    ),
    SystemDescription(
        kind="pendubot",
        description="Two-link arm, torque at the inner joint, optionally also at the outer one "
        "(B.2, C.2).",
        # Table C.2: x = [*, *, 2 k2 pi, 2 k3 pi].
        states=_link_states("link"),
        actions=(
            Action("torque_inner", "N m", "Torque at the inner joint (ground to link 2).", "u2"),
            Action(
                "torque_outer",
                "N m",
                "Torque at the outer joint, exerted by link 2 on link 3.",
                "u3",
                when=("actuated", "both"),
            ),
        ),
        parameters=(*_link_parameters("link"), _GRAVITY),
        options=(
            Option(
                "actuated",
                ("inner", "both"),
                "inner",
                "Actuated joints: 'inner' (the Pendubot) or 'both' (section 3.7.2, second "
                "experiment); sets the number of entries of control.u_max.",
            ),
        ),
    ),
    SystemDescription(
        kind="cartdouble",
        description="Cart with an attached double pendulum (report appendix B.3, table C.3).",
        # Table C.3: x = [0, *, *, *, 2 k2 pi, 2 k3 pi].
        states=(*_CART, *_link_states("pendulum")),
        actions=(_FORCE,),
        parameters=(_CART_MASS, *_link_parameters("pendulum"), _FRICTION, _GRAVITY),
    ),
    SystemDescription(
        kind="unicycle",
        description="Robotic unicycle: wheel, frame and turntable (table C.4, "
        "``docs/unicycle.md``).",
        # docs/unicycle.md: z = [rates of (theta, phi, psi_w, psi_f, psi_t), x, y, angles].
        # Table C.4: theta = 2 k1 pi and psi_f = 2 k2 pi; x and y (simulator only) "don't care".
        states=(
            _rate("theta", "Roll rate."),
            _rate("phi", "Yaw rate."),
            _rate("psi_w", "Angular velocity of the wheel about its axle."),
            _rate("psi_f", "Pitch rate of the frame."),
            _rate("psi_t", "Angular velocity of the turntable."),
            State("x", "m", "Contact point of the wheel on the ground, first coordinate."),
            State("y", "m", "Contact point of the wheel on the ground, second coordinate."),
            _angle("theta", "Roll angle of the wheel plane, from upright.", 0.0),
            _angle("phi", "Yaw angle (heading)."),
            _angle("psi_w", "Angle of the wheel about its axle."),
            _angle("psi_f", "Pitch angle of the frame about the axle, from upright.", 0.0),
            _angle("psi_t", "Angle of the turntable about the frame's long axis."),
        ),
        actions=(
            Action("turntable_torque", "N m", "Torque on the turntable.", "V"),
            Action("wheel_torque", "N m", "Torque between frame and wheel.", "U"),
        ),
        parameters=(
            Parameter("mt", 10.0, "kg", "Mass of the turntable."),
            Parameter("mw", 1.0, "kg", "Mass of the wheel."),
            Parameter("mf", 23.5, "kg", "Mass of the frame."),
            Parameter("rw", 0.225, "m", "Radius of the wheel (table C.4 rounds it to 0.22)."),
            Parameter("rf", 0.54, "m", "Frame length, wheel axle to frame centre of mass."),
            Parameter("rt", 0.27, "m", "Turntable offset above the frame."),
            Parameter("Cw", 0.0484, "kg m^2", "Wheel moment of inertia about its spin axis."),
            Parameter("Aw", 0.0242, "kg m^2", "Wheel moment of inertia about a diameter."),
            Parameter("Cf", 0.8292, "kg m^2", "Frame moment of inertia C."),
            Parameter("Bf", 0.4608, "kg m^2", "Frame moment of inertia B."),
            Parameter("Af", 0.4248, "kg m^2", "Frame moment of inertia A."),
            Parameter("Ct", 0.2, "kg m^2", "Turntable moment of inertia about its spin axis."),
            Parameter("At", 1.3, "kg m^2", "Turntable moment of inertia about a diameter."),
            _GRAVITY,
        ),
    ),
)

CATALOG: Mapping[str, SystemDescription] = MappingProxyType(
    {system.kind: system for system in _SYSTEMS}
)
"""The shipped systems by kind, in the order the tool lists them."""

SYSTEM_KINDS: tuple[str, ...] = tuple(CATALOG)

STATE_LAYOUTS: Mapping[str, StateLayout] = MappingProxyType(
    {kind: system.layout for kind, system in CATALOG.items()}
)
"""The :class:`StateLayout` of each shipped system (``describe(kind).layout``)."""


def describe(kind: str) -> SystemDescription:
    """The description of the shipped system ``kind``; an unknown kind is a user error."""
    try:
        return CATALOG[kind]
    except KeyError:
        raise PilcoUserError(
            f"unknown system kind {kind!r}", fix=f"use one of {', '.join(SYSTEM_KINDS)}"
        ) from None
