"""The ``system`` sections of the systems the tool drives instead of simulating: a system over a
socket (:class:`SocketSystem`) and a Gymnasium environment (:class:`GymnasiumSystem`), and the
union of every kind of ``system`` section (:data:`SystemSpec`).

A socket system's facts are those of the system it ``describes`` (a shipped kind or a plug-in).
A Gymnasium environment's facts come from the task (its ``states`` and ``actions``: which entry
of the environment each state is, which are angles, their targets and their weights in the
distance to the target) and from the environment itself (dt and the action bounds, read by
:mod:`pilco_cli.environments`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Annotated, Any, Literal, Union

from pydantic import Field, Strict, ValidationInfo, model_validator

from pilco_cli.catalog import Action, State, SystemDescription
from pilco_cli.environments import environment_facts
from pilco_cli.errors import PilcoUserError
from pilco_cli.plugins import load_plugin
from pilco_cli.spec._base import (
    FieldError,
    Number,
    PositiveNumber,
    SpecModel,
    spec_field,
)
from pilco_cli.spec.system_params import (
    SYSTEM_MODELS,
    DescribedSystemSpec,
    PythonSystem,
    SystemModel,
    anchored_system,
    plugin_directory,
)

_ADDRESS = r"^[A-Za-z0-9_.:\-\[\]]+:[0-9]{1,5}$"


class SocketSystem(SystemModel):
    """A system driven over a line-delimited JSON protocol (``docs/socket-systems.md``): a TCP
    server, or a program started by the tool and spoken to on its stdin and stdout."""

    kind: Literal["socket"] = spec_field(description="System kind.")
    address: Annotated[str, Strict(), Field(pattern=_ADDRESS)] | None = spec_field(
        None,
        description="host:port of the system's TCP server (`pilco serve-system ... --port`). "
        "Exactly one of address and command.",
    )
    command: tuple[Annotated[str, Strict(), Field(min_length=1)], ...] | None = spec_field(
        None,
        description="A program (with its arguments) that speaks the protocol on its stdin and "
        "stdout, started for each batch of rollouts in the directory `path`.",
        min_length=1,
    )
    path: Annotated[str, Strict()] | None = spec_field(
        None,
        description="Working directory of `command`, relative to the task file; the resolved "
        "task holds it as an absolute path. Default: the directory of the task file.",
    )
    timeout: Annotated[float, Strict(), Field(gt=0, le=86400)] = spec_field(
        10.0,
        description="Longest wait for each reply of the system; a longer wait is an error, and "
        "the run stays resumable from its last complete trial.",
        unit="s",
    )
    describes: DescribedSystemSpec = spec_field(
        description="The system's facts: states, actions, parameters, tip distance and cost, as "
        "a shipped kind or a plug-in (`kind` and its parameters). Its dynamics are the real "
        "system's."
    )

    @model_validator(mode="before")
    @classmethod
    def _absolute_path(cls, data: Any, info: ValidationInfo) -> Any:
        if isinstance(data, Mapping) and data.get("kind") == "socket":
            return anchored_system(data, info.context)
        return data

    @model_validator(mode="after")
    def _one_channel(self) -> SocketSystem:
        if (self.address is None) == (self.command is None):
            raise FieldError(
                "address", "give exactly one of address and command", "e.g. address: 127.0.0.1:5555"
            )
        if self.address is not None and not 1 <= int(self.address.rsplit(":", 1)[1]) <= 65535:
            raise FieldError("address", f"{self.address!r} has no port 1 to 65535")
        return self

    @property
    def description(self) -> SystemDescription:
        return self.describes.description

    def parameter_values(self) -> dict[str, Any]:
        return self.describes.parameter_values()


READ_PATTERN = r"^(obs|unwrapped(\.[A-Za-z_][A-Za-z0-9_]*)+)\[[0-9]+\]$"
Name = Annotated[str, Strict(), Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]


class EnvironmentState(SpecModel):
    """One entry of the state PILCO learns, read from the environment after each reset and step."""

    name: Name = spec_field(description="Name of the state entry (as in model.learned_state).")
    read: Annotated[str, Strict(), Field(pattern=READ_PATTERN)] = spec_field(
        description="Where the entry is: 'obs[i]', entry i of the observation, or an attribute "
        "path into the environment such as 'unwrapped.state[0]' or 'unwrapped.data.qpos[1]' "
        "(MuJoCo); only attribute paths can be written for `start: task`."
    )
    unit: Annotated[str, Strict()] = spec_field("", description="Unit of the entry.")
    angle: bool = spec_field(
        False,
        description="The entry is an angle (radians), unwrapped: PILCO uses its sine and cosine.",
    )
    target: Number | None = spec_field(
        None, description="Target of the entry (the default of cost.target); null: don't care."
    )
    scale: Annotated[float, Strict(), Field(ge=0)] = spec_field(
        0.0,
        description="Weight of the entry in the distance d to the target that the cost and the "
        "evaluation measure (m per unit; for an angle, m per unit of the chord between the "
        "angle and its target): d^2 = sum of (scale (x - target))^2 over other entries and of "
        "scale^2 |(sin x, cos x) - (sin target, cos target)|^2 over angles; 0: not in d.",
        unit="m per unit",
    )


class EnvironmentAction(SpecModel):
    """One action of the environment: PILCO's action times ``scale`` is the environment's."""

    name: Name = spec_field(description="Name of the action.")
    unit: Annotated[str, Strict()] = spec_field("", description="Unit of PILCO's action.")
    scale: PositiveNumber = spec_field(
        1.0,
        description="The environment's action is PILCO's times scale; the limit of PILCO's "
        "action (the default of control.u_max) is the environment's bound over scale.",
    )


class GymnasiumSystem(SystemModel):
    """A Gymnasium environment (``docs/gymnasium.md``): dt and action bounds from it, the state
    PILCO learns read from it as the task says."""

    kind: Literal["gymnasium"] = spec_field(description="System kind.")
    id: Annotated[str, Strict(), Field(min_length=1)] = spec_field(
        description="The environment's id, as gymnasium.make takes it (Pendulum-v1, "
        "InvertedPendulum-v5)."
    )
    make: dict[str, Number | bool | Annotated[str, Strict()]] = spec_field(
        {}, description="Keyword arguments of gymnasium.make (an environment's own settings)."
    )
    states: tuple[EnvironmentState, ...] = spec_field(
        description="The state PILCO learns, entry by entry, in the order of every vector.",
        min_length=1,
    )
    actions: tuple[EnvironmentAction, ...] = spec_field(
        description="The environment's actions, in its order.", min_length=1
    )
    start: Literal["task", "environment"] = spec_field(
        "task",
        description="'task': every rollout starts from x_0 ~ p(x_0) of initial_state, written into "
        "the environment after its reset (every state read from an attribute path); "
        "'environment': from the environment's own reset (initial_state should describe its "
        "distribution; the run records the start states).",
    )

    @model_validator(mode="after")
    def _consistent(self) -> GymnasiumSystem:
        names = [state.name for state in self.states] + [action.name for action in self.actions]
        if len(set(names)) != len(names):
            raise FieldError("states", "a state or action name is repeated", "name each once")
        if not any(state.scale > 0 for state in self.states):
            raise FieldError(
                "states",
                "no entry has a scale > 0: the distance to the target is always 0",
                "give the entries the cost measures a scale",
            )
        for index, state in enumerate(self.states):
            if state.scale > 0 and state.target is None:
                raise FieldError(
                    f"states.{index}.target",
                    f"{state.name} has a scale but no target",
                    "give it a target, or scale 0",
                )
            if self.start == "task" and state.read.startswith("obs"):
                raise FieldError(
                    f"states.{index}.read",
                    f"start: task writes each state into the environment, and {state.read!r} is "
                    "the observation",
                    "read it from an attribute path, or use start: environment",
                )
        try:
            facts = environment_facts(self.id, self.make)
        except PilcoUserError as error:
            raise FieldError("id", error.what, error.fix) from None
        if len(facts.action_high) != len(self.actions):
            raise FieldError(
                "actions",
                f"{len(self.actions)} given, the environment has {len(facts.action_high)}",
            )
        for index, (low, high) in enumerate(zip(facts.action_low, facts.action_high, strict=True)):
            if not (math.isfinite(high) and math.isclose(low, -high)):
                raise FieldError(
                    f"actions.{index}",
                    f"the environment's bounds [{low:g}, {high:g}] are not symmetric and finite",
                )
        return self

    @property
    def facts(self):
        """The environment's dt and action bounds."""
        return environment_facts(self.id, self.make)

    @property
    def description(self) -> SystemDescription:
        high = self.facts.action_high
        states = tuple(
            State(s.name, s.unit, f"{s.read} of {self.id}", angle=s.angle, target=s.target)
            for s in self.states
        )
        actions = tuple(
            Action(a.name, a.unit, f"action {i} of {self.id} over {a.scale:g}", a.name,
                   limit=high[i] / a.scale)
            for i, a in enumerate(self.actions)
        )  # fmt: skip
        kind = re.sub(r"\W", "_", self.id)
        kind = kind if kind.isidentifier() else f"env_{kind}"
        return SystemDescription(kind, f"Gymnasium environment {self.id}.", states, actions, ())

    def parameter_values(self) -> dict[str, Any]:
        return {}


def description_of(system: Any, context: Mapping[str, Any] | None) -> SystemDescription | None:
    """The description of the raw ``system`` section of a task, or ``None`` if it names no
    system the tool can load (validation then says what is wrong)."""
    if not isinstance(system, Mapping):
        return None
    kind = system.get("kind")
    if isinstance(kind, str) and kind in SYSTEM_MODELS:
        return SYSTEM_MODELS[kind].catalog_entry
    if kind == "socket":
        return description_of(system.get("describes"), context)
    if kind == "gymnasium":
        try:
            return GymnasiumSystem.model_validate(system, context=context).description
        except (ValueError, PilcoUserError):
            return None
    entry, path = system.get("entry"), system.get("path")
    if kind != "python" or not isinstance(entry, str) or not isinstance(path, str | None):
        return None
    try:
        return load_plugin(entry, plugin_directory(system, context)).description
    except PilcoUserError:
        return None


SystemSpec = Annotated[
    Union[(*SYSTEM_MODELS.values(), PythonSystem, SocketSystem, GymnasiumSystem)],  # type: ignore[valid-type]
    Field(discriminator="kind"),
]
"""The ``system`` section of a task: every kind the tool knows, told apart by ``kind``."""
