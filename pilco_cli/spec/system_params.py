"""The ``system`` section of a task: one pydantic model per system kind, built from the catalog.

Each model has the field ``kind``, then one field per physical parameter and per option of the
system's :class:`pilco_cli.catalog.SystemDescription`, with its default, unit, meaning and bound
(a finite number greater than the parameter's lower bound, or equal to it where the catalog
allows that; an option one of its choices). Names, defaults and texts are the catalog's, so the
task reference and the simulators cannot disagree with the loader. A system described outside
the package gets its model from the same :func:`system_model`.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import Field, create_model

from pilco_cli.catalog import CATALOG, Parameter, SystemDescription
from pilco_cli.spec._base import Number, SpecModel, spec_field


class SystemModel(SpecModel):
    """Common interface of the system models: the catalog entry and the actuators it implies."""

    catalog_entry: ClassVar[SystemDescription]
    default_cost_target: ClassVar[tuple[float | None, ...]]  # the catalog entry's

    @property
    def action_names(self) -> tuple[str, ...]:
        """Names of the actuators with this model's options (from its catalog entry)."""
        options = {option.name: getattr(self, option.name) for option in self.catalog_entry.options}
        return self.catalog_entry.action_names(options)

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
    model.default_cost_target = entry.default_cost_target
    return model


SYSTEM_MODELS: dict[str, type[SystemModel]] = {
    kind: system_model(entry) for kind, entry in CATALOG.items()
}
"""The system model of each kind of :data:`pilco_cli.catalog.CATALOG`."""

CartpoleSystem = SYSTEM_MODELS["cartpole"]
PendubotSystem = SYSTEM_MODELS["pendubot"]
CartdoubleSystem = SYSTEM_MODELS["cartdouble"]
UnicycleSystem = SYSTEM_MODELS["unicycle"]

SystemSpec = Annotated[
    Union[tuple(SYSTEM_MODELS.values())],  # type: ignore[valid-type]  # noqa: UP007
    Field(discriminator="kind"),
]
