"""Nested dicts as HDF5 groups, and the completeness marker of a group being written.

The run record (:mod:`pilco_cli.record`) stores every record as a group whose members are
datasets (arrays, numbers, strings) or further groups, mirrored by a nested ``dict``. A group
carries the attribute ``complete = False`` while it is written and ``complete = True`` once its
members and attributes are; it is then sealed with its checksum (:mod:`pilco_cli.integrity`), and
so are its ancestors, whose member lists changed. Readers skip incomplete groups. This module holds
the conversions and the tree walks; the file handling (copy-on-write commits, locking) is in
:mod:`pilco_cli.durable`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

from pilco_cli.integrity import (
    CHECKSUM,
    IntegrityError,
    describe,
    read_dataset,
    seal,
    seal_upwards,
    sized,
    value_bytes,
    verify_group,
)

COMPLETE = "complete"
ONE_CHUNK_BYTES = 1 << 30  # arrays up to this size are one chunk (one Fletcher-32 sum)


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
    variable-length UTF-8, anything else as the NumPy array it converts to; an array (not a
    scalar) with the Fletcher-32 filter, in one chunk up to :data:`ONE_CHUNK_BYTES`.

    Every dataset of the run record is created here (the one place to add a storage filter).
    """
    if isinstance(value, bytes):  # a string read back from a file, as h5py returns it
        value = value.decode()
    if isinstance(value, str):
        return group.create_dataset(name, data=value, dtype=h5py.string_dtype())
    array = np.asarray(value)
    if array.dtype == object:  # an array of strings read back from a file
        array = np.asarray([v.decode() if isinstance(v, bytes) else v for v in array.flat], str)
        array = array.reshape(np.shape(value))
    if array.dtype.kind == "U":
        return group.create_dataset(name, data=array.astype(object), dtype=h5py.string_dtype())
    if array.ndim == 0:
        return group.create_dataset(name, data=array)
    chunks = array.shape if 0 < array.nbytes <= ONE_CHUNK_BYTES else True
    return group.create_dataset(name, data=array, chunks=chunks, fletcher32=True)


def write_tree(group: h5py.Group, tree: Mapping[str, Any]) -> None:
    """Write ``tree`` into ``group``: mappings as (sealed) groups; arrays, numbers, strings as
    datasets."""
    for name, value in tree.items():
        if isinstance(value, Mapping):
            child = group.create_group(name)
            write_tree(child, value)
            seal(child)
        else:
            create_dataset(group, name, value)


def write_complete_group(
    parent: h5py.Group, key: str, tree: Mapping[str, Any], attrs: Mapping[str, Any]
) -> None:
    """Create the group ``key`` below ``parent`` holding ``tree`` with ``attrs`` on it, marked
    incomplete until its last member and attribute are written, then seal it and its ancestors
    (module docstring)."""
    group = parent.create_group(key)
    group.attrs[COMPLETE] = False
    write_tree(group, tree)
    for name, value in attrs.items():
        group.attrs[name] = attribute_value(value)
    group.attrs[COMPLETE] = True
    seal_upwards(group)


def read_tree(group: h5py.Group, verify: bool = True, skip: tuple[str, ...] = ()) -> dict:
    """The nested dict :func:`write_tree` wrote (0-d datasets as Python scalars, strings as str),
    without the members of ``group`` named in ``skip``.

    With ``verify``, every group read must match its checksum (:func:`verify_group`). A dataset
    that fails its Fletcher-32 sum or cannot be read raises IntegrityError naming it.
    """
    if verify:
        verify_group(group)
    tree: dict[str, Any] = {}
    for name, child in group.items():
        if name in skip:
            continue
        if isinstance(child, h5py.Group):
            tree[name] = read_tree(child, verify)
            continue
        try:
            if h5py.check_string_dtype(sized(child).dtype) is not None:
                values = child.asstr()[()]
                tree[name] = values if isinstance(values, str) else np.asarray(values, dtype=str)
            else:
                values = child[()]
                tree[name] = values.item() if child.ndim == 0 else values
        except IntegrityError:
            raise
        except Exception as error:  # h5py raises many types for damaged data
            raise IntegrityError(child.name, describe(error)[1]) from None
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
    """Copy ``source`` into ``target`` (attributes included) leaving out the path ``skip``; the
    groups on the way to ``skip`` lost a member, so they are resealed (after their copies)."""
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
    if CHECKSUM in target.attrs:
        seal(target)


def copy_verbatim(source: h5py.Group, target: h5py.Group) -> None:
    """Copy the members and attributes of ``source`` into ``target`` value for value, every
    dataset through :func:`create_dataset` (so with the filters of this layout), then seal each
    copied group (a new file only: see :func:`seal_tree`)."""
    for name, value in source.attrs.items():
        if name != CHECKSUM:
            target.attrs[name] = value
    for name, child in source.items():
        if isinstance(child, h5py.Group):
            copy_verbatim(child, target.create_group(name))
        else:
            create_dataset(target, name, read_dataset(child))
    seal(target)


def differences(source: h5py.Group, target: h5py.Group, ignore: tuple[str, ...]) -> list[str]:
    """The paths below two groups whose datasets or attributes differ in type, shape or value
    (bit for bit), or exist in one of them only; attributes named in ``ignore`` are skipped."""
    found = []
    names = (set(source.attrs) | set(target.attrs)) - set(ignore)
    for name in sorted(names):
        if name not in source.attrs or name not in target.attrs:
            found.append(f"{source.name}@{name}")
        elif value_bytes(source.attrs[name]) != value_bytes(target.attrs[name]):
            found.append(f"{source.name}@{name}")
    for name in sorted(set(source) | set(target)):
        mine, theirs = source.get(name), target.get(name)
        if isinstance(mine, h5py.Group) and isinstance(theirs, h5py.Group):
            found += differences(mine, theirs, ignore)
        elif not (isinstance(mine, h5py.Dataset) and isinstance(theirs, h5py.Dataset)):
            found.append(f"{source.name}/{name}")
        elif value_bytes(read_dataset(mine)) != value_bytes(theirs[()]):
            found.append(mine.name)
    return found
