"""The task: everything one experiment needs, validated as a whole (report Algorithm 2, inputs).

Defaults that depend on the system (measurement noise, cost target, learned state, control
limits) are filled in before validation, so a validated :class:`Task` is fully resolved. Checks
that need the state dimension use the system's description (:mod:`pilco_cli.catalog`, or a
plug-in's own); the spec layer does not import the simulators.
"""

from __future__ import annotations

import dataclasses
import unicodedata
from collections.abc import Mapping
from typing import Annotated, Any, TypeVar

from pydantic import AfterValidator, Field, ValidationInfo, model_validator

from pilco_cli.catalog import StateLayout
from pilco_cli.environments import environment_facts
from pilco_cli.spec._base import (
    FieldError,
    NonNegativeNumber,
    PositiveNumber,
    Seed,
    SpecModel,
    TrialCount,
    spec_field,
)
from pilco_cli.spec.external_systems import SystemSpec, description_of
from pilco_cli.spec.limits import (
    LIMITS_DOC,
    MAX_NAME_BYTES,
    MAX_NAME_CHARACTERS,
    MAX_START_COMPONENTS,
    MAX_TEST_SAMPLES,
    MAX_TRAINING_POINTS,
    most_test_rollouts,
)
from pilco_cli.spec.propagation import PropagationSpec
from pilco_cli.spec.report_tables import ReportTable
from pilco_cli.spec.sections import (
    ControlSpec,
    CostSpec,
    EvaluationSpec,
    HorizonSpec,
    InitialStateSpec,
    ModelSpec,
    OptimizerSpec,
    PolicySpec,
    RandomRolloutsSpec,
    StoppingSpec,
)
from pilco_cli.spec.units import duration_to_steps

ParamsT = TypeVar("ParamsT")

DEFAULT_MEASUREMENT_NOISE_STD = 0.01
NAME_RULE = (
    "must start with a letter or digit and hold only letters (of any script), digits, "
    "'_', '-' and '.'"
)


def _check_name(name: str) -> str:
    """``name`` if it follows :data:`NAME_RULE` and fits a file name, else ``ValueError``."""
    if not name or not all(_name_character(c, first=i == 0) for i, c in enumerate(name)):
        raise ValueError(NAME_RULE)
    size = len(name.encode("utf-8"))
    if size > MAX_NAME_BYTES:
        raise ValueError(f"is {size} bytes in UTF-8, over the limit of {MAX_NAME_BYTES}")
    return name


def _name_character(character: str, first: bool) -> bool:
    category = unicodedata.category(character)
    if category[0] == "L" or category == "Nd":
        return True
    return not first and (category[0] == "M" or character in "_-.")  # M: combining accents


class Task(SpecModel):
    """A learning task: system, control, start state, cost, horizon, policy and budgets."""

    name: Annotated[str, Field(max_length=MAX_NAME_CHARACTERS), AfterValidator(_check_name)] = (
        spec_field(
            description="Name of the task: letters (of any script), digits, '_', '-' and '.', "
            f"starting with a letter or digit, at most {MAX_NAME_CHARACTERS} characters and "
            f"{MAX_NAME_BYTES} bytes in UTF-8; names its run directory."
        )
    )
    seed: Seed = spec_field(
        0,
        description="Seed of every random draw of a run (random rollouts, policy "
        "initialisation, measurement noise, evaluation start states); stored as a 64-bit "
        "integer.",
    )
    system: SystemSpec = spec_field(description="The dynamic system and its parameters.")
    dt: PositiveNumber = spec_field(
        description="Time discretisation Delta_t: control decisions and measurements every dt "
        "(eq. 3.34). Default for a Gymnasium environment: its own (and no other is allowed).",
        unit="s",
    )
    control: ControlSpec = spec_field(description="Control signal settings.")
    initial_state: InitialStateSpec = spec_field(description="Start state distribution p(x_0).")
    measurement_noise: tuple[NonNegativeNumber, ...] = spec_field(
        description="Standard deviation of the Gaussian noise on each measured state entry, in "
        f"the system's order; zero allowed. Default: {DEFAULT_MEASUREMENT_NOISE_STD} each; 0 "
        "for a system over a socket, whose measurements are what they are (the tool adds this "
        "noise to them).",
        unit="state units",
    )
    cost: CostSpec = spec_field(description="Immediate cost (section 3.6).")
    horizon: HorizonSpec = spec_field(description="Prediction horizon (Algorithm 2).")
    policy: PolicySpec = spec_field(description="Policy representation (section 3.5.1).")
    random_rollouts: RandomRolloutsSpec = spec_field(
        description="Initial random experience (Algorithm 2 line 3)."
    )
    policy_searches: TrialCount = spec_field(
        description="Number PS of policy searches, each followed by one rollout (Algorithm 2); "
        "with a stopping rule, the most the run makes."
    )
    model: ModelSpec = spec_field(description="GP dynamics model settings.")
    optimizer: OptimizerSpec = spec_field(OptimizerSpec(), description="Optimiser budgets.")
    propagation: PropagationSpec = spec_field(
        PropagationSpec(), description="Policy evaluation of the policy search (section 3.7.1)."
    )
    stopping: StoppingSpec = spec_field(
        StoppingSpec(), description="Stopping rule: end the run once the task is learned."
    )
    evaluation: EvaluationSpec = spec_field(description="Evaluation settings (Algorithm 3).")
    reproduces: ReportTable | None = spec_field(
        None,
        description="The report's results table this task reproduces (3.2, 3.3, 3.9, 3.10, 3.11, "
        "3.12): `pilco report` of a sweep shows its row beside the statistics over seeds.",
    )

    @model_validator(mode="before")
    @classmethod
    def _fill_system_defaults(cls, data: Any, info: ValidationInfo) -> Any:
        if not isinstance(data, Mapping):
            return data
        description = description_of(data.get("system"), info.context)
        if description is None:
            return data
        layout = description.layout
        filled = dict(data)
        system = filled["system"]
        if system.get("kind") == "gymnasium" and "dt" not in filled:
            filled["dt"] = environment_facts(system["id"], system.get("make", {})).dt
        # A system over a socket measures its own states: the tool adds no noise of its own.
        noise = 0.0 if system.get("kind") == "socket" else DEFAULT_MEASUREMENT_NOISE_STD
        filled.setdefault("measurement_noise", [noise] * layout.state_dim)
        cost = filled.get("cost")
        if isinstance(cost, Mapping) and "target" not in cost:
            filled["cost"] = {**cost, "target": list(description.default_cost_target)}
        model = filled.get("model", {})
        if isinstance(model, Mapping) and "learned_state" not in model:
            filled["model"] = {**model, "learned_state": list(layout.state_names)}
        control = filled.get("control")
        if system.get("kind") == "socket" and isinstance(system.get("describes"), Mapping):
            system = system["describes"]
        settings = system.get("params") if system.get("kind") == "python" else system
        settings = settings if isinstance(settings, Mapping) else {}
        limits = [action.limit for action in description.actions_with(settings)]
        if isinstance(control, Mapping) and "u_max" not in control and None not in limits:
            filled["control"] = {**control, "u_max": limits}
        return filled

    @model_validator(mode="after")
    def _consistent_with_system(self) -> Task:
        layout, kind = self.state_layout, self.system_kind
        names = ", ".join(layout.state_names)
        state = f"the {kind} state has {layout.state_dim} entries ({names})"
        vectors = {
            "initial_state.mean": self.initial_state.mean,
            "measurement_noise": self.measurement_noise,
            "cost.target": self.cost.target,
        }
        for field, vector in vectors.items():
            if len(vector) != layout.state_dim:
                raise FieldError(field, f"has {len(vector)} entries, {state}")
        if self.initial_state.covariance.dim != layout.state_dim:
            raise FieldError(
                "initial_state.covariance",
                f"has {self.initial_state.covariance.dim} rows, {state}",
            )
        names = [stage.name for stage in self.initial_state.continuation]
        if names and not self.starts_can_be_set:
            raise FieldError(
                "initial_state.continuation",
                "the environment draws its own start states (system.start: environment), so no "
                "stage can set them",
                "use system.start: task, or leave the continuation out",
            )
        for index, stage in enumerate(self.initial_state.continuation):
            where = f"initial_state.continuation.{index}"
            if stage.mean is not None and len(stage.mean) != layout.state_dim:
                raise FieldError(f"{where}.mean", f"has {len(stage.mean)} entries, {state}")
            if stage.covariance.dim != layout.state_dim:
                raise FieldError(f"{where}.covariance", f"has {stage.covariance.dim} rows, {state}")
            if stage.name == "task" or names.count(stage.name) > 1:
                raise FieldError(
                    f"{where}.name",
                    f"'{stage.name}' is {'reserved' if stage.name == 'task' else 'used twice'}",
                    "give each stage a name of its own ('task' names p(x_0) itself)",
                )
        if self.system.kind == "gymnasium" and self.dt != self.system.facts.dt:
            raise FieldError(
                "dt",
                f"{self.dt:g} s is not the environment's {self.system.facts.dt:g} s per step",
                "leave dt out: it comes from the environment",
            )
        actuators = self.system.actuators
        if len(self.control.u_max) != len(actuators):
            names = ", ".join(action.name for action in actuators)
            raise FieldError(
                "control.u_max",
                f"has {len(self.control.u_max)} entries, the {kind} has "
                f"{len(actuators)} actuator(s) ({names})",
            )
        for index, (u_max, action) in enumerate(zip(self.control.u_max, actuators, strict=True)):
            if action.limit is not None and u_max > action.limit:
                raise FieldError(
                    f"control.u_max.{index}",
                    f"{u_max:g} {action.unit} is over the {kind}'s {action.name} limit of "
                    f"{action.limit:g} {action.unit}",
                    f"use at most {action.limit:g}",
                )
        delay = self.control.delay
        if delay >= self.dt:
            raise FieldError(
                "control.delay",
                f"{delay:g} s is not shorter than dt ({self.dt:g} s)",
                f"use a delay below {self.dt:g} s",
            )
        if delay > 0 and self.control.hold != "zero_order":
            raise FieldError(
                "control.delay",
                "delays a held action, and control.hold is first_order",
                "use control.hold: zero_order, or control.delay: 0",
            )
        if self.stopping.hold_policy and self.stopping.successful_trials is None:
            raise FieldError(
                "stopping.hold_policy",
                "holds a policy while the stopping rule counts its trials, and the rule is off",
                "set stopping.successful_trials, or stopping.hold_policy: false",
            )
        if self.stopping.predicted_through_test and self.stopping.successful_trials is None:
            raise FieldError(
                "stopping.predicted_through_test",
                "is a condition of the stopping rule, and the rule is off",
                "set stopping.successful_trials, or stopping.predicted_through_test: false",
            )
        optimizer = self.optimizer
        if optimizer.start_spread_from != "first_search" and optimizer.start_spread == 1.0:
            raise FieldError(
                "optimizer.start_spread_from",
                "switches the start spread on once success is predicted, and "
                "optimizer.start_spread is 1 (no spread)",
                "set optimizer.start_spread, or leave start_spread_from out",
            )
        if self.stopping.successful_trials is not None and not self.evaluation.defines_success:
            raise FieldError(
                "stopping.successful_trials",
                "needs a notion of a successful trial, and the task has neither "
                "evaluation.success_distance nor evaluation.abort",
                "set evaluation.success_distance, or stopping.successful_trials: null",
            )
        self._check_state_names(layout)
        self._check_durations()
        return self

    @property
    def starts_can_be_set(self) -> bool:
        """Whether rollouts can start from a chosen distribution (a continuation stage, a
        start of ``pilco report --predict-from``): all systems but a Gymnasium environment that
        keeps its own reset (``system.start: environment``)."""
        return not (self.system.kind == "gymnasium" and self.system.start == "environment")

    def _check_state_names(self, layout: StateLayout) -> None:
        learned = self.model.learned_state
        for name in learned:
            if name not in layout.state_names:
                raise FieldError(
                    "model.learned_state",
                    f"unknown state '{name}'",
                    f"use names of the {self.system_kind} state: {', '.join(layout.state_names)}",
                )
        indices = [layout.index(name) for name in learned]
        if indices != sorted(set(indices)):
            raise FieldError(
                "model.learned_state",
                "lists a state twice or out of the system's order",
                f"list them in the order {', '.join(layout.state_names)}",
            )
        for name, target in zip(layout.state_names, self.cost.target, strict=True):
            if target is not None and name not in learned:
                raise FieldError(
                    "cost.target",
                    f"sets a target for '{name}', which is not in model.learned_state",
                    f"add '{name}' to model.learned_state or set its target to null",
                )
        split = self.optimizer.start_split
        for name in split:
            if name not in learned:
                raise FieldError(
                    "optimizer.start_split",
                    f"'{name}' is not in model.learned_state",
                    f"use names of the learned state: {', '.join(learned)}",
                )
        if len(set(split)) != len(split):
            raise FieldError("optimizer.start_split", "lists a state twice", "list each once")
        components = self.optimizer.start_split_components
        if components ** len(split) > MAX_START_COMPONENTS:
            raise FieldError(
                "optimizer.start_split_components",
                f"{components} per entry of {len(split)} entries make {components ** len(split)} "
                f"components, more than {MAX_START_COMPONENTS}",
                "split fewer entries or use fewer components",
            )
        added = self.model.added_variance
        if added is not None and len(added) != len(learned):
            raise FieldError(
                "model.added_variance",
                f"has {len(added)} entries, model.learned_state has {len(learned)}",
                f"give one variance for each of {', '.join(learned)}",
            )
        for name in self.evaluation.abort:
            if name not in layout.state_names:
                raise FieldError(
                    f"evaluation.abort.{name}",
                    "is not a state name",
                    f"use names of the {self.system_kind} state: {', '.join(layout.state_names)}",
                )

    def _check_durations(self) -> None:
        durations = {
            "horizon.initial": self.horizon.initial,
            "horizon.max": self.horizon.max,
            "random_rollouts.duration": self.random_rollouts.duration,
            "evaluation.duration": self.evaluation.duration,
        }
        steps = {}
        for field, seconds in durations.items():
            try:
                steps[field] = duration_to_steps(seconds, self.dt)
            except ValueError as error:
                raise FieldError(field, str(error)) from None
        self._check_sizes(steps)
        if self.horizon.max < self.horizon.initial:
            raise FieldError(
                "horizon.max",
                f"{self.horizon.max:g} s is shorter than horizon.initial "
                f"({self.horizon.initial:g} s)",
                "make max >= initial",
            )

    def _check_sizes(self, steps: Mapping[str, int]) -> None:
        """The training set and the evaluation within the limits of memory (limits module)."""
        random = self.random_rollouts.count * steps["random_rollouts.duration"]
        searched = self.policy_searches * steps["horizon.max"]
        if random + searched > MAX_TRAINING_POINTS:
            raise FieldError(
                "random_rollouts.count" if random > searched else "policy_searches",
                f"the run can collect {random + searched:,} training points ({random:,} random, "
                f"{searched:,} from policy searches of horizon.max), over the limit of "
                f"{MAX_TRAINING_POINTS:,}",
                f"use fewer or shorter rollouts or searches; {LIMITS_DOC}",
            )
        rollouts, duration = self.evaluation.rollouts, steps["evaluation.duration"]
        if rollouts > most_test_rollouts(duration):
            raise FieldError(
                "evaluation.rollouts",
                f"{rollouts:,} rollouts of {duration:,} steps are {rollouts * duration:,} steps, "
                f"over the limit of {MAX_TEST_SAMPLES:,} for one evaluation",
                f"use at most {most_test_rollouts(duration):,} rollouts or a shorter "
                f"evaluation.duration; {LIMITS_DOC}",
            )

    # --- What the other layers read ------------------------------------------------------

    @property
    def state_layout(self) -> StateLayout:
        """State names (and angles) of the simulated system, in the order of every vector."""
        return self.system.description.layout

    @property
    def system_kind(self) -> str:
        """The system's own kind: ``system.kind``, or a plug-in's name for itself."""
        return self.system.description.kind

    def steps(self, seconds: float) -> int:
        """Number of time steps of ``dt`` in ``seconds``; see :mod:`pilco_cli.spec.units`."""
        return duration_to_steps(seconds, self.dt)

    def system_params(self, params_type: type[ParamsT]) -> ParamsT:
        """The system's physical parameters as ``params_type`` (a dataclass or NamedTuple whose
        field names are parameter names of the task's system model)."""
        values = self.system.parameter_values()
        names = _field_names(params_type)
        missing = [name for name in names if name not in values]
        if missing:
            raise ValueError(f"{params_type.__name__} fields {missing} are not task parameters")
        return params_type(**{name: values[name] for name in names})

    def learned_state_names(self, layout: StateLayout) -> tuple[str, ...]:
        """Names of the state entries the GP models (``model.learned_state``), in layout order."""
        self._check_layout(layout)
        return self.model.learned_state

    def measurement_noise_std(self, layout: StateLayout) -> tuple[float, ...]:
        """Measurement noise standard deviation per entry of ``layout``."""
        self._check_layout(layout)
        return self.measurement_noise

    def _check_layout(self, layout: StateLayout) -> None:
        if layout.state_names != self.state_layout.state_names:
            raise ValueError(f"layout {layout.state_names} is not the {self.system_kind} layout")


def _field_names(params_type: type) -> tuple[str, ...]:
    if dataclasses.is_dataclass(params_type):
        return tuple(field.name for field in dataclasses.fields(params_type))
    if hasattr(params_type, "_fields"):
        return tuple(params_type._fields)
    if hasattr(params_type, "model_fields"):
        return tuple(params_type.model_fields)
    raise TypeError(f"{params_type!r} is not a dataclass, NamedTuple or pydantic model")
