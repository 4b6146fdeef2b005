"""The catalog of system facts: the task specification and the simulators read every name,
default, unit and bound from it, and a malformed description is a one-line user error."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from pilco_cli.catalog import (
    CATALOG,
    STATE_LAYOUTS,
    SYSTEM_KINDS,
    Action,
    Option,
    Parameter,
    State,
    SystemDescription,
    describe,
)
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import task_from_data
from pilco_cli.spec._introspect import field_unit
from pilco_cli.spec.system_params import SYSTEM_MODELS, system_model
from pilco_cli.systems import get_system

ROOT = Path(__file__).resolve().parent.parent


def option_settings(entry: SystemDescription) -> list[dict[str, str]]:
    """Every combination of the entry's option choices (one option at most here)."""
    if not entry.options:
        return [{}]
    (option,) = entry.options
    return [{option.name: choice} for choice in option.choices]


@pytest.mark.parametrize("kind", SYSTEM_KINDS)
def test_the_spec_model_is_the_catalog_entry(kind):
    entry, model = describe(kind), SYSTEM_MODELS[kind]
    names = [p.name for p in entry.parameters] + [o.name for o in entry.options]
    assert list(model.model_fields) == ["kind", *names]
    assert model.__doc__ == entry.description
    for parameter in entry.parameters:
        field = model.model_fields[parameter.name]
        assert field.default == parameter.default
        assert field.description == parameter.description
        assert field_unit(field) == parameter.unit
    for option in entry.options:
        assert model.model_fields[option.name].default == option.default
    assert model(kind=kind).description.default_cost_target == tuple(s.target for s in entry.states)


@pytest.mark.parametrize("kind", SYSTEM_KINDS)
def test_the_parameter_type_and_the_layout_are_the_catalog_entry(kind):
    entry, system = describe(kind), get_system(kind)
    assert system.catalog_entry is entry and system.kind == kind
    defaults = {field.name: field.default for field in dataclasses.fields(system.params_type)}
    assert defaults == entry.defaults()
    assert system.layout == entry.layout == STATE_LAYOUTS[kind]
    assert system.layout.state_names == tuple(state.name for state in entry.states)
    assert system.layout.angle_names == tuple(state.name for state in entry.states if state.angle)
    for settings in option_settings(entry):
        spec = SYSTEM_MODELS[kind](kind=kind, **settings)
        params = system.params_from_mapping(settings)
        assert spec.action_names == system.action_names(params) == entry.action_names(settings)
        assert spec.action_dim == len(entry.action_names(settings))
        values = {name: getattr(spec, name) for name in entry.defaults()}
        assert system.params_type(**values) == params


def test_action_names_are_the_descriptive_ones_with_the_reports_symbols():
    symbols = {
        kind: {action.name: action.symbol for action in entry.actions}
        for kind, entry in CATALOG.items()
    }
    assert symbols == {
        "cartpole": {"force": "u"},
        "pendubot": {"torque_inner": "u2", "torque_outer": "u3"},
        "cartdouble": {"force": "u"},
        "unicycle": {"turntable_torque": "V", "wheel_torque": "U"},
    }
    pendubot = describe("pendubot")
    assert pendubot.action_names() == ("torque_inner",)
    assert pendubot.action_names({"actuated": "both"}) == ("torque_inner", "torque_outer")


def test_default_cost_targets_are_the_reports_tables():
    assert describe("cartpole").default_cost_target == (0.0, None, None, math.pi)  # C.1
    assert describe("pendubot").default_cost_target == (None, None, 0.0, 0.0)  # C.2
    assert describe("cartdouble").default_cost_target == (0.0, None, None, None, 0.0, 0.0)  # C.3
    unicycle = dict(
        zip(
            STATE_LAYOUTS["unicycle"].state_names,
            describe("unicycle").default_cost_target,
            strict=True,
        )
    )
    assert {name for name, target in unicycle.items() if target is not None} == {"theta", "psi_f"}


@pytest.mark.parametrize("kind", ["cartpole", "cartdouble"])
def test_the_cart_friction_may_be_zero_but_not_negative(kind):
    data = yaml.safe_load((ROOT / "tasks" / f"{kind}.yaml").read_text())
    data["system"]["b"] = 0.0
    assert task_from_data(data, "zero.yaml").system.b == 0.0
    assert get_system(kind).params_from_mapping({"b": 0.0}).b == 0.0
    data["system"]["b"] = -0.1
    with pytest.raises(PilcoUserError, match=r"zero.yaml: system.b: .*greater than or equal to 0"):
        task_from_data(data, "zero.yaml")
    bound = next(p for p in describe(kind).parameters if p.name == "b")
    assert bound.bound_text == "at least 0" and bound.admits(0.0) and not bound.admits(-0.1)


def test_parameter_bounds_in_words():
    assert Parameter("m", 1.0, "kg", "Mass.").bound_text == "positive"
    assert Parameter("n", 2.0, "", "N.", lower_bound=1.0).bound_text == "greater than 1"
    assert not Parameter("m", 1.0, "kg", "Mass.").admits(True)
    assert not Parameter("m", 1.0, "kg", "Mass.").admits(math.inf)


def _pendulum(**changes) -> SystemDescription:
    fields = {
        "kind": "pendulum",
        "description": "A pendulum.",
        "states": (State("dtheta", "rad/s", "Rate."), State("theta", "rad", "Angle.", True, 0.0)),
        "actions": (Action("torque", "N m", "Torque.", "u"),),
        "parameters": (Parameter("l", 1.0, "m", "Length."),),
        "options": (Option("mode", ("a", "b"), "a", "Mode."),),
    }
    return SystemDescription(**{**fields, **changes})


def test_an_outside_description_gives_its_layout_and_actions():
    pendulum = _pendulum()
    assert pendulum.layout.state_names == ("dtheta", "theta")
    assert pendulum.layout.angle_indices == (1,)
    assert pendulum.action_names() == ("torque",)
    assert pendulum.defaults() == {"l": 1.0, "mode": "a"}
    model = system_model(pendulum)
    spec = model(kind="pendulum", l=2.0)
    assert (spec.l, spec.mode, spec.action_names) == (2.0, "a", ("torque",))
    with pytest.raises(ValueError, match="greater than 0"):
        model(kind="pendulum", l=0.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"kind": "my pendulum"}, "kind is not a name"),
        ({"states": ()}, "state names"),
        ({"states": (State("x", "m", "X."), State("x", "m", "X."))}, "state names"),
        ({"parameters": (Parameter("l", -1.0, "m", "Length."),)}, "default -1.0 is not positive"),
        ({"options": (Option("mode", ("a", "b"), "c", "Mode."),)}, "default is not a choice"),
        ({"actions": (Action("u", "N", "U.", "u", when=("mode", "c")),)}, "depends on no option"),
        ({"parameters": (Parameter("mode", 1.0, "", "Clash."),)}, "parameter or option names"),
    ],
)
def test_a_malformed_description_is_a_one_line_user_error(changes, message):
    with pytest.raises(PilcoUserError, match=message) as raised:
        _pendulum(**changes)
    assert "\n" not in str(raised.value) and str(raised.value).startswith("system ")


def test_an_unknown_kind_is_a_user_error():
    with pytest.raises(PilcoUserError, match="unknown system kind 'segway'; use one of cartpole"):
        describe("segway")
