"""The ``system`` section of a task: one pydantic model per system kind, built from the catalog.

Each model has the field ``kind``, then one field per physical parameter and per option of the
system's :class:`pilco_cli.catalog.SystemDescription`, with its default, unit, meaning and bound
(a finite number greater than the parameter's lower bound, or equal to it where the catalog
allows that; an option one of its choices). Names, defaults and texts are the catalog's, so the
task reference and the simulators cannot disagree with the loader. A system described outside
the package is :class:`PythonSystem` (``kind: python``): a plug-in that brings its own
description, whose parameters are checked by the same :func:`system_model` of that description.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import (
    Field,
    PrivateAttr,
    Strict,
    ValidationError,
    ValidationInfo,
    create_model,
    model_validator,
)

from pilco_cli.catalog import CATALOG, Action, Parameter, SystemDescription
from pilco_cli.errors import PilcoUserError
from pilco_cli.plugins import ENTRY_PATTERN, LoadedPlugin, load_plugin
from pilco_cli.spec._base import FieldError, Number, SpecModel, spec_field

TASK_DIRECTORY = "task_directory"
"""Key of the validation context that holds the directory of the task file being read."""


class SystemModel(SpecModel):
    """Common interface of the system models: the description, parameter values, actuators."""

    catalog_entry: ClassVar[SystemDescription]

    @property
    def description(self) -> SystemDescription:
        """The facts of the system (its catalog entry, or the plug-in's own)."""
        return self.catalog_entry

    def parameter_values(self) -> dict[str, Any]:
        """Every parameter and option of the system by name, defaults filled in."""
        return {name: value for name, value in self.model_dump().items() if name != "kind"}

    @property
    def actuators(self) -> tuple[Action, ...]:
        """The actuators with this model's options, in the order of ``control.u_max``."""
        return self.description.actions_with(self.parameter_values())

    @property
    def action_names(self) -> tuple[str, ...]:
        """Names of the actuators with this model's options (from its description)."""
        return tuple(action.name for action in self.actuators)

    @property
    def action_dim(self) -> int:
        """Number of control inputs, the length of ``control.u_max``."""
        return len(self.action_names)


def _parameter_field(parameter: Parameter) -> tuple[Any, Any]:
    bound = {"ge" if parameter.bound_allowed else "gt": parameter.lower_bound}
    field = spec_field(parameter.default, description=parameter.description, unit=parameter.unit)
    return Annotated[Number, Field(**bound)], field


def system_model(entry: SystemDescription) -> type[SystemModel]:
    """The pydantic model of the ``system`` section for the catalog entry ``entry``."""
    fields: dict[str, Any] = {
        "kind": (Literal[entry.kind], spec_field(description="System kind.")),  # type: ignore[valid-type]
    }
    for parameter in entry.parameters:
        fields[parameter.name] = _parameter_field(parameter)
    for option in entry.options:
        choices = Literal[option.choices]  # type: ignore[valid-type]
        fields[option.name] = (choices, spec_field(option.default, description=option.description))
    model = create_model(
        f"{entry.kind.capitalize()}System",
        __base__=SystemModel,
        __doc__=entry.description,
        __module__=__name__,
        **fields,
    )
    model.catalog_entry = entry
    return model


SYSTEM_MODELS: dict[str, type[SystemModel]] = {
    kind: system_model(entry) for kind, entry in CATALOG.items()
}
"""The system model of each kind of :data:`pilco_cli.catalog.CATALOG`."""

CartpoleSystem = SYSTEM_MODELS["cartpole"]
PendubotSystem = SYSTEM_MODELS["pendubot"]
CartdoubleSystem = SYSTEM_MODELS["cartdouble"]
UnicycleSystem = SYSTEM_MODELS["unicycle"]


class PythonSystem(SystemModel):
    """A system implemented outside the package: a Python plug-in (``docs/plugins.md``)."""

    kind: Literal["python"] = spec_field(description="System kind.")
    entry: Annotated[str, Strict(), Field(pattern=ENTRY_PATTERN)] = spec_field(
        description="The plug-in, 'module:Name' or 'package.module:Name': a subclass of "
        "pilco_cli.systems.System (made without arguments) or an instance of one."
    )
    path: Annotated[str, Strict()] | None = spec_field(
        None,
        description="Directory searched first for the plug-in's module, relative to the task "
        "file; the resolved task holds it as an absolute path. Default: the directory of the "
        "task file.",
    )
    params: dict[str, Number | Annotated[str, Strict()]] = spec_field(
        {},
        description="The plug-in's parameters and options by name; the others take the "
        "plug-in's defaults. The resolved task lists them all.",
    )
    _plugin: LoadedPlugin | None = PrivateAttr(None)

    @model_validator(mode="before")
    @classmethod
    def _absolute_path(cls, data: Any, info: ValidationInfo) -> Any:
        if isinstance(data, Mapping) and data.get("kind") == "python":
            return anchored_system(data, info.context)
        return data

    @model_validator(mode="after")
    def _load(self) -> PythonSystem:
        try:
            loaded = load_plugin(self.entry, Path(self.path) if self.path else None)
        except PilcoUserError as error:
            raise FieldError("entry", error.what, error.fix) from None
        model = system_model(loaded.description)
        try:
            checked = model.model_validate({**self.params, "kind": loaded.description.kind})
        except ValidationError as error:
            detail = error.errors()[0]
            name = ".".join(str(key) for key in detail["loc"])
            message = str(detail["msg"]).replace("Value error, ", "")
            if detail["type"] == "extra_forbidden":
                known = ", ".join(loaded.description.defaults()) or "none"
                message = f"is not a parameter of the {loaded.description.kind} (its own: {known})"
            raise FieldError(f"params.{name}", message) from None
        self.__dict__["params"] = checked.parameter_values()  # resolved: every default filled
        self._plugin = loaded
        return self

    @property
    def plugin(self) -> LoadedPlugin:
        """The loaded plug-in (its system object and description)."""
        assert self._plugin is not None, "validated PythonSystem models hold their plug-in"
        return self._plugin

    @property
    def description(self) -> SystemDescription:
        return self.plugin.description

    def parameter_values(self) -> dict[str, Any]:
        return dict(self.params)


def plugin_directory(data: Mapping[str, Any], context: Mapping[str, Any] | None) -> Path:
    """The absolute directory ``data["path"]`` (a plug-in's module, a server command's working
    directory) relative to the task file's directory (the validation context's), or that
    directory itself; the working directory for a task that is not read from a file."""
    base = Path((context or {}).get(TASK_DIRECTORY) or ".")
    path = data.get("path")
    return (base / path if isinstance(path, str) else base).resolve()


def anchored_system(data: Mapping[str, Any], context: Mapping[str, Any] | None) -> dict[str, Any]:
    """The system section ``data`` with its directory (:func:`plugin_directory`) made absolute
    where it has one: a plug-in's (where its module is found) and a socket system's with a
    server ``command`` (where the command runs); other sections as they are. Validation
    anchors it to the task file's directory, and a task that extends another keeps the base's
    (``spec/task_files.py``)."""
    kind = data.get("kind")
    anchored = dict(data)
    if isinstance(data.get("describes"), Mapping):  # a socket system's described plug-in
        anchored["describes"] = anchored_system(data["describes"], context)
    if kind == "python" or (kind == "socket" and data.get("command")):
        anchored["path"] = str(plugin_directory(data, context))
    return anchored


DescribedSystemSpec = Annotated[
    Union[(*SYSTEM_MODELS.values(), PythonSystem)],  # type: ignore[valid-type]
    Field(discriminator="kind"),
]
"""A system the tool can describe (and simulate): a shipped kind or a plug-in."""
