"""Nested dicts as HDF5 groups, and the completeness marker of a group being written.

The run record (:mod:`pilco_cli.record`) stores every record as a group whose members are
datasets (arrays, numbers, strings) or further groups, mirrored by a nested ``dict``. A group
carries the attribute ``complete = False`` while it is written and ``complete = True`` as its last
step; readers skip incomplete groups. This module holds the conversions and the tree walks; the
file handling (copy-on-write commits, locking) is in :mod:`pilco_cli.durable`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

COMPLETE = "complete"


def normalise_path(path: str) -> str:
    """``path`` without empty parts (``"/a//b/"`` -> ``"a/b"``); ``.`` or ``..`` is an error."""
    parts = [part for part in str(path).split("/") if part]
    for part in parts:
        if part in (".", ".."):
            raise ValueError(f"invalid group path {path!r}")
    return "/".join(parts)


def is_incomplete(group: h5py.Group) -> bool:
    """Whether ``group`` is still being written (its ``complete`` attribute is False)."""
    return COMPLETE in group.attrs and not bool(group.attrs[COMPLETE])


def find_complete_group(handle: h5py.File, key: str) -> h5py.Group | None:
    """The group at the normalised path ``key``; None if it or a parent is missing or incomplete."""
    group: h5py.Group = handle
    for part in key.split("/") if key else []:
        child = group.get(part)
        if not isinstance(child, h5py.Group) or is_incomplete(child):
            return None
        group = child
    return group


def _sort_key(name: str) -> tuple[int, int, str]:
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def complete_children(group: h5py.Group) -> list[str]:
    """Names of the complete child groups of ``group``, numeric names first in numeric order."""
    names = [
        name
        for name, child in group.items()
        if isinstance(child, h5py.Group) and not is_incomplete(child)
    ]
    return sorted(names, key=_sort_key)


def check_tree(tree: Mapping[str, Any]) -> None:
    """Raise ValueError if ``tree`` holds a name or value that :func:`write_tree` cannot store."""
    for name, value in tree.items():
        if not isinstance(name, str) or not name or "/" in name or "\x00" in name or name == ".":
            raise ValueError(f"invalid group member name {name!r}")
        if isinstance(value, Mapping):
            check_tree(value)
        elif isinstance(value, str) and "\x00" in value:
            raise ValueError(f"cannot store {name!r}: HDF5 strings end at a NUL character")
        elif value is None or np.asarray(value).dtype == object:
            raise ValueError(f"cannot store {name!r} = {value!r} (not an array, number or string)")


def create_dataset(group: h5py.Group, name: str, value: Any) -> h5py.Dataset:
    """Store one value as the dataset ``name`` of ``group``: a string (or an array of strings) as
    variable-length UTF-8, anything else as the NumPy array it converts to.

    Every dataset of the run record is created here (the one place to add a storage filter).
    """
    if isinstance(value, str):
        return group.create_dataset(name, data=value, dtype=h5py.string_dtype())
    array = np.asarray(value)
    if array.dtype.kind == "U":
        return group.create_dataset(name, data=array.astype(object), dtype=h5py.string_dtype())
    return group.create_dataset(name, data=array)


def write_tree(group: h5py.Group, tree: Mapping[str, Any]) -> None:
    """Write ``tree`` into ``group``: mappings as groups; arrays, numbers, strings as datasets."""
    for name, value in tree.items():
        if isinstance(value, Mapping):
            write_tree(group.create_group(name), value)
        else:
            create_dataset(group, name, value)


def write_complete_group(
    parent: h5py.Group, key: str, tree: Mapping[str, Any], attrs: Mapping[str, Any]
) -> None:
    """Create the group ``key`` below ``parent`` holding ``tree`` with ``attrs`` on it, marked
    incomplete until its last member and attribute are written (module docstring)."""
    group = parent.create_group(key)
    group.attrs[COMPLETE] = False
    write_tree(group, tree)
    for name, value in attrs.items():
        group.attrs[name] = attribute_value(value)
    group.attrs[COMPLETE] = True


def read_tree(group: h5py.Group) -> dict:
    """The nested dict :func:`write_tree` wrote (0-d datasets as Python scalars, strings as str)."""
    tree: dict[str, Any] = {}
    for name, child in group.items():
        if isinstance(child, h5py.Group):
            tree[name] = read_tree(child)
        elif h5py.check_string_dtype(child.dtype) is not None:
            values = child.asstr()[()]
            tree[name] = values if isinstance(values, str) else np.asarray(values, dtype=str)
        else:
            values = child[()]
            tree[name] = values.item() if child.ndim == 0 else values
    return tree


def attribute_value(value: Any) -> Any:
    """``value`` as h5py stores it in an attribute (unicode arrays as variable-length strings)."""
    if isinstance(value, str | bool | int | float | np.generic):
        return value
    array = np.asarray(value)
    if array.dtype.kind == "U":
        return array.astype(object)
    if array.dtype == object:
        raise ValueError(f"cannot store attribute value {value!r}")
    return array


def attributes_of(group: h5py.Group) -> dict:
    """The attributes of ``group`` as Python values (bytes decoded, NumPy scalars unwrapped)."""
    attributes: dict[str, Any] = {}
    for name, value in group.attrs.items():
        if isinstance(value, bytes):
            value = value.decode()
        elif isinstance(value, np.generic):
            value = value.item()
        elif isinstance(value, np.ndarray) and value.dtype == object:
            value = np.asarray([v.decode() if isinstance(v, bytes) else v for v in value], str)
        attributes[name] = value
    return attributes


def copy_except(source: h5py.Group, target: h5py.Group, skip: str) -> None:
    """Copy ``source`` into ``target`` (attributes included) leaving out the path ``skip``."""
    for name, value in source.attrs.items():
        target.attrs[name] = value
    head, _, rest = skip.partition("/")
    for name in source:
        if name == head and not rest:
            continue
        if name == head and isinstance(source[name], h5py.Group):
            copy_except(source[name], target.create_group(name), rest)
        else:
            source.copy(source[name], target, name=name)
