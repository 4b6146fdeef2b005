"""Reading and writing task files: YAML in, a validated :class:`Task` out, one-line errors.

Every bad input (missing file, YAML syntax, unknown key, wrong type, bad value, inconsistent
fields) raises :class:`pilco_cli.errors.PilcoUserError` whose single line names the file, the
dotted path of the field (``cost.width``) or the line and column, the reason and the fix.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn

import yaml
from pydantic import ValidationError

from pilco_cli.errors import PilcoUserError
from pilco_cli.spec._base import FieldError
from pilco_cli.spec._introspect import (
    annotation_at,
    field_at,
    field_unit,
    model_at,
    union_member,
    union_members,
)
from pilco_cli.spec.limits import (
    LIMITS_DOC,
    MAX_INTEGER,
    MAX_NESTING,
    MAX_VALUES,
    MIN_INTEGER,
    integer_out_of_range,
)
from pilco_cli.spec.system_params import TASK_DIRECTORY
from pilco_cli.spec.task import Task
from pilco_cli.spec.task_files import resolve_extends, task_file_data, yaml_data


def load_task(path: str | Path) -> Task:
    """Read, parse and validate the task file at ``path`` (``spec/task_files.py``: a regular
    file of UTF-8 text within the size limit, which may extend another task file)."""
    return task_from_data(task_file_data(path), str(path), Path(path).absolute().parent)


def parse_task(text: str, source: str = "<text>", directory: Path | None = None) -> Task:
    """Parse YAML ``text`` (named ``source`` in errors) and validate it as a task; relative
    paths in it (a plug-in's ``system.path``, the file it ``extends``) are relative to
    ``directory``, by default the working directory."""
    data = resolve_extends(yaml_data(text, source), source, directory)
    return task_from_data(data, source, directory)


def task_from_data(data: Any, source: str = "<data>", directory: Path | None = None) -> Task:
    """Validate already-parsed task data (nested dicts and lists) into a :class:`Task`, with
    relative paths relative to ``directory`` (by default the working directory)."""
    _check_structure(data, source)
    try:
        return Task.model_validate(data, context={TASK_DIRECTORY: directory})
    except ValidationError as error:
        raise _user_error(error, source) from None
    except RecursionError:
        raise PilcoUserError("the task nests too deeply (a recursive alias?)", source) from None


def updated_task(task: Task, changes: Mapping[str, Any], source: str = "<updated task>") -> Task:
    """A validated copy of ``task`` with ``changes`` applied, keyed by dotted paths
    (``"cost.width"``, ``"cost.target.0"``).

    Raises :class:`pilco_cli.errors.PilcoUserError` naming ``source`` for an invalid result.
    """
    data = task.model_dump(mode="json")
    for path, value in changes.items():
        _set_dotted(data, path.split("."), value)
    return task_from_data(data, source)


def task_on_changed_system(task: Task, changes: Mapping[str, float], where: str) -> Task:
    """A validated copy of ``task`` whose simulated system has the physical parameters
    ``changes`` (name -> value) instead of its own: a test of a policy under model mismatch.

    Raises :class:`pilco_cli.errors.PilcoUserError` (at ``where``) for a system that runs outside
    pilco (a socket, a Gymnasium environment), a name that is not one of the system's numeric
    parameters, or a value outside its bounds.
    """
    kind = task.system.kind
    if kind in ("socket", "gymnasium"):
        raise PilcoUserError(
            f"a {kind} system runs outside pilco, its parameters cannot be changed here",
            where=where,
            fix="change the system itself, or test a simulated task",
        )
    values = task.system.parameter_values()
    numeric = [
        name
        for name, value in values.items()
        if isinstance(value, int | float) and not isinstance(value, bool)
    ]
    prefix = "system.params." if kind == "python" else "system."
    for name in changes:
        if name not in numeric:
            raise PilcoUserError(
                f"'{name}' is not a physical parameter of the {kind}",
                where=where,
                fix=f"change one of {', '.join(numeric) or 'none'}",
            )
    changed = {prefix + name: float(value) for name, value in changes.items()}
    return updated_task(task, changed, source=where)


def _set_dotted(data: Any, keys: Sequence[str], value: Any) -> None:
    node = data
    for key in keys[:-1]:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def _check_structure(data: Any, source: str) -> None:
    """Refuse data nested deeper than :data:`~pilco_cli.spec.limits.MAX_NESTING` levels (also
    a recursive alias), with more than :data:`~pilco_cli.spec.limits.MAX_VALUES` values, or
    with an integer outside 64 bits, before pydantic (or an error message) walks it."""

    def refuse(path: tuple[Any, ...], what: str) -> NoReturn:
        raise PilcoUserError(what, f"{source}: {_dotted(path) or '(top level)'}", LIMITS_DOC)

    def check_integer(value: Any, path: tuple[Any, ...]) -> None:
        if isinstance(value, int) and not isinstance(value, bool):
            if not MIN_INTEGER <= value <= MAX_INTEGER:
                digits = math.floor(math.log10(abs(value))) + 1  # str() refuses 4,300+
                refuse(path, integer_out_of_range(digits, str(value) if digits <= 30 else ""))

    stack: list[tuple[Any, tuple[Any, ...], int]] = [(data, (), 0)]
    count = 0
    while stack:
        value, path, depth = stack.pop()
        count += 1
        if count > MAX_VALUES:
            refuse((), f"holds more than {MAX_VALUES:,} values (each use of an alias counts)")
        check_integer(value, path)
        if not isinstance(value, dict | list | tuple | set | frozenset):
            continue
        if depth >= MAX_NESTING:
            nests = f"nests deeper than {MAX_NESTING} levels of mappings and lists"
            refuse(path, f"{nests} (a recursive alias?)")
        if isinstance(value, dict):
            for key, child in value.items():
                check_integer(key, path)
                stack.append((child, (*path, key), depth + 1))
        else:
            stack.extend((child, (*path, index), depth + 1) for index, child in enumerate(value))


def dump_task(task: Task) -> str:
    """The resolved task (every default filled in) as YAML that :func:`parse_task` reads back."""
    header = f"# Task '{task.name}', resolved: every default is written out.\n"
    body = yaml.safe_dump(
        task.model_dump(mode="json"), sort_keys=False, default_flow_style=None, width=100
    )
    return header + body


# --- Translation of pydantic errors into one line ----------------------------------------

_TYPE_NAMES = {
    "float_type": "a number",
    "int_type": "an integer",
    "int_from_float": "an integer",
    "string_type": "a string",
    "tuple_type": "a list",
    "list_type": "a list",
    "dict_type": "a mapping of keys to values",
    "model_type": "a mapping of keys to values",
    "model_attributes_type": "a mapping of keys to values",
}


# Filled in from the system kind before validation: missing only when the system is invalid.
_SYSTEM_DEFAULTED = {"measurement_noise", "cost.target", "model", "model.learned_state"}


def _user_error(error: ValidationError, source: str) -> PilcoUserError:
    described = [(detail["type"], *_describe(detail)) for detail in error.errors()]
    problems = [
        problem
        for problem in described
        if not (problem[0] == "missing" and problem[1] in _SYSTEM_DEFAULTED)
    ] or described[:1]
    # A misspelt key also makes its correct spelling "missing": report the unknown key first.
    problems.sort(key=lambda problem: problem[0] != "extra_forbidden")
    _, field, reason, fix = problems[0]
    if len(problems) > 1:
        more = len(problems) - 1
        fix = f"{fix}; " if fix else ""
        fix += f"{more} more problem{'s' if more > 1 else ''} after this one"
    return PilcoUserError(reason, f"{source}: {field or '(top level)'}", fix)


def _describe(detail: Mapping[str, Any]) -> tuple[str, str, str | None]:
    """Dotted field path, reason and fix of one pydantic error."""
    loc = tuple(detail["loc"])
    kind, value = detail["type"], detail.get("input")
    path = _file_path(loc)
    context = detail.get("ctx") or {}
    cross_field = context.get("error")
    if isinstance(cross_field, FieldError):
        field = ".".join(part for part in (path, cross_field.field) if part)
        return field, cross_field.reason, cross_field.fix
    if kind == "missing":
        description = _field_description(loc)
        fix = f"add it ({description})" if description else "add it"
        return path, "required key is missing", fix
    if kind == "extra_forbidden":
        allowed = _allowed_keys(loc[:-1])
        key = _short_key(loc[-1])
        close = difflib.get_close_matches(key, allowed, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        return path, f"unknown key '{key}'", f"{hint}allowed keys: {', '.join(allowed)}"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        tags = ", ".join(map(str, union_members(annotation_at(Task, loc))))
        got = f"unknown kind {_short(context['tag'])}" if "tag" in context else "kind is missing"
        return f"{path}.kind" if path else "kind", got, f"set kind to one of: {tags}"
    if kind == "less_than_equal":
        limit = context["le"]
        return (
            path,
            f"{_short(value)} is over the limit of {limit}",
            f"use at most {limit}; {LIMITS_DOC}",
        )
    if kind in _TYPE_NAMES:
        return path, f"must be {_TYPE_NAMES[kind]}, got {_short(value)}", None
    message = str(detail["msg"]).replace("Input should be", "must be")
    message = message.replace("Value error, ", "")
    return path, f"{message[:1].lower()}{message[1:]}, got {_short(value)}", None


def _file_path(loc: tuple[Any, ...]) -> str:
    """Dotted path of ``loc`` in the file: pydantic's location without the union tags it
    inserts after each discriminated union (``system.cartpole.m1`` is ``system.m1``)."""
    return _dotted(
        tuple(key for position, key in enumerate(loc) if not _is_union_tag(loc[:position], key))
    )


def _is_union_tag(parent: tuple[Any, ...], key: Any) -> bool:
    return union_member(annotation_at(Task, parent), key) is not None


def _allowed_keys(loc: tuple[Any, ...]) -> list[str]:
    model = model_at(Task, loc)
    return list(model.model_fields) if model else []


def _field_description(loc: tuple[Any, ...]) -> str | None:
    field = field_at(Task, loc)
    if field is None or not field.description:
        return None
    text = re.split(r"[.;] (?=[A-Z])|; ", field.description)[0].rstrip(".")
    text = text[:1].lower() + text[1:]
    unit = field_unit(field)
    return f"{text}, in {unit}" if unit else text


def _dotted(path: tuple[Any, ...]) -> str:
    keys = [_short_key(key) for key in path]
    return ".".join(keys if len(keys) <= 8 else [*keys[:8], "..."])


def _short_key(key: Any) -> str:
    text = str(key)
    return text if len(text) <= 40 else text[:37] + "..."


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
