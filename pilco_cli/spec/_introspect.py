"""Walking the task models by location: which model, field or union member a path refers to.

A location is a tuple of keys as pydantic reports it: field names, list indices, and the ``kind``
tags of discriminated unions (``("system", "cartpole", "m1")``).
"""

from __future__ import annotations

import types
import typing
from typing import Any

from pydantic import BaseModel
from pydantic.fields import FieldInfo


def unwrap(annotation: Any) -> Any:
    """Strip ``Annotated`` and ``X | None`` down to the model, union or container type."""
    while True:
        if typing.get_origin(annotation) is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
            continue
        if typing.get_origin(annotation) in (typing.Union, types.UnionType):
            members = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
            if len(members) == 1:
                annotation = members[0]
                continue
        return annotation


def is_model(annotation: Any) -> bool:
    """Whether ``annotation`` is a pydantic model class."""
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def union_members(annotation: Any) -> dict[Any, type[BaseModel]]:
    """The models of a union discriminated on ``kind``, keyed by their kind ({} otherwise)."""
    annotation = unwrap(annotation)
    if typing.get_origin(annotation) not in (typing.Union, types.UnionType):
        return {}
    members = {}
    for member in typing.get_args(annotation):
        if is_model(member):
            kind = member.model_fields.get("kind")
            for tag in typing.get_args(kind.annotation) if kind is not None else ():
                members[tag] = member
    return members


def union_member(annotation: Any, tag: Any) -> type[BaseModel] | None:
    """The member of a discriminated union with kind ``tag``, or ``None``."""
    try:
        return union_members(annotation).get(tag)
    except TypeError:  # an unhashable key
        return None


def annotation_at(root: type[BaseModel], loc: tuple[Any, ...]) -> Any:
    """The type that location ``loc`` under ``root`` validates against (``None`` if unknown)."""
    current: Any = root
    for key in loc:
        current = _step_into(current, key)
        if current is None:
            return None
    return current


def model_at(root: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The model class at ``loc``, or ``None`` where ``loc`` is not a model."""
    model = unwrap(annotation_at(root, loc))
    return model if is_model(model) else None


def field_at(root: type[BaseModel], loc: tuple[Any, ...]) -> FieldInfo | None:
    """The pydantic field that ``loc`` (ending in a field name) refers to, or ``None``."""
    if not loc:
        return None
    model = model_at(root, loc[:-1])
    return model.model_fields.get(loc[-1]) if model and isinstance(loc[-1], str) else None


def field_unit(field: FieldInfo) -> str | None:
    """The unit a field was declared with (``spec_field(unit=...)``)."""
    extra = field.json_schema_extra
    return extra.get("unit") if isinstance(extra, dict) else None  # type: ignore[return-value]


def _step_into(annotation: Any, key: Any) -> Any:
    annotation = unwrap(annotation)
    member = union_member(annotation, key)
    if member is not None:
        return member
    if is_model(annotation):
        field = annotation.model_fields.get(key) if isinstance(key, str) else None
        return field.annotation if field else None
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (tuple, list) and args:
        return args[0]
    if origin is dict and len(args) == 2:
        return args[1]
    return None
