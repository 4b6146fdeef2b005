"""Checksums that let a group of ``run.h5`` prove its integrity (layout version 2).

Every array with at least one element is stored chunked with HDF5's Fletcher-32 filter
(:func:`pilco_cli.h5tree.create_dataset`), which HDF5 verifies whenever the data is read (a
mismatch is an ``OSError``: "filter returned failure"). Scalars (0-d datasets) cannot be
filtered, strings live in HDF5's global heap (which no filter covers), and attributes are not
data; so every group carries a ``checksum`` attribute, the SHA-256 (hex) of its own attributes
(``complete`` included), the names and kinds of its members, each dataset's type, shape and filter
flag, and the value of every dataset without the filter (:func:`group_digest`). A group is sealed
(:func:`seal`) once written and resealed, with its ancestors, whenever its members change: the
root's checksum covers the root attributes and the list of top-level groups, a container's the
list of its records, each record its own contents. Files are written in the HDF5 1.10 format
(:data:`LIBVER`), whose metadata (object headers, B-trees, the heaps of link names) carries HDF5's
own checksums; the checksum attribute is a fixed-length string, so it sits in the (checksummed)
object header.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from typing import Any

import h5py
import numpy as np

CHECKSUM = "checksum"
LIBVER = ("v110", "latest")  # the HDF5 file format: checksummed metadata, readable by HDF5 >= 1.10


class IntegrityError(Exception):
    """A group or dataset that fails its checksum or cannot be read: ``path`` in the file."""

    def __init__(self, path: str, detail: str) -> None:
        self.path = path.strip("/")
        self.detail = detail
        super().__init__(f"{self.path or 'root'}: {detail}")


def sized(dataset: h5py.Dataset) -> h5py.Dataset:
    """``dataset``, or IntegrityError if its header claims more data than the file holds (a
    damaged shape in a file without metadata checksums), before anything is allocated."""
    if dataset.size * dataset.dtype.itemsize > dataset.file.id.get_filesize():
        raise IntegrityError(dataset.name, f"claims a shape {dataset.shape} larger than the file")
    return dataset


def read_dataset(dataset: h5py.Dataset) -> Any:
    """The value of ``dataset`` as h5py returns it (strings as bytes), its size checked first."""
    return sized(dataset)[()]


# ---- checksums ------------------------------------------------------------------------------


def value_bytes(value: Any) -> bytes:
    """Unambiguous bytes of an attribute or dataset value as h5py returns it."""
    if isinstance(value, bytes | str):
        return (b"b" if isinstance(value, bytes) else b"s") + _encoded(value)
    array = np.asarray(value)
    head = f"{array.dtype.str}{array.shape}".encode()
    if array.dtype == object:
        return b"o" + head + b"".join(_framed(_encoded(item)) for item in array.flat)
    return b"n" + head + np.ascontiguousarray(array).tobytes()


def _encoded(item: Any) -> bytes:
    return item if isinstance(item, bytes) else str(item).encode("utf-8", "surrogatepass")


def _framed(part: bytes) -> bytes:
    return len(part).to_bytes(8, "little") + part


def _digest_parts(group: h5py.Group) -> Iterator[bytes]:
    for name in sorted(group.attrs):
        if name != CHECKSUM:
            yield b"attribute" + _framed(name.encode()) + _framed(value_bytes(group.attrs[name]))
    for name in sorted(group):
        child = group[name]
        if isinstance(child, h5py.Group):
            yield b"group" + _framed(name.encode())
        elif isinstance(child, h5py.Dataset):
            value = b"" if child.fletcher32 else value_bytes(_read_named(child))
            meta = f"{child.dtype.str}{child.shape}{child.fletcher32}".encode()
            yield b"dataset" + _framed(name.encode()) + _framed(meta) + _framed(value)
        else:
            raise IntegrityError(child.name, "is neither a group nor a dataset")


def _read_named(dataset: h5py.Dataset) -> Any:
    """:func:`read_dataset`, a failure raised as IntegrityError naming the dataset."""
    try:
        return read_dataset(dataset)
    except IntegrityError:
        raise
    except Exception as error:  # h5py raises many types for damaged data
        raise IntegrityError(dataset.name, describe(error)[1]) from None


def group_digest(group: h5py.Group) -> str:
    """The SHA-256 (hex) of what Fletcher-32 does not cover in ``group`` (module docstring): its
    attributes but ``checksum``, its members' names and kinds, its datasets' types, shapes and
    filter flags, and the values of its unfiltered datasets. Subgroups carry their own."""
    digest = hashlib.sha256()
    for part in _digest_parts(group):
        digest.update(_framed(part))
    return digest.hexdigest()


def seal(group: h5py.Group) -> None:
    """Store the checksum of ``group`` as its ``checksum`` attribute."""
    group.attrs[CHECKSUM] = np.bytes_(group_digest(group))  # fixed length: in the object header


def seal_upwards(group: h5py.Group) -> None:
    """Seal ``group`` and each of its ancestors up to the root (their member lists changed)."""
    while True:
        seal(group)
        if group.name == "/":
            return
        group = group.parent


def seal_tree(group: h5py.Group) -> None:
    """Seal every group below ``group`` and ``group`` itself, deepest first (a new file only: a
    group sealed without being verified vouches for whatever it holds)."""
    for child in group.values():
        if isinstance(child, h5py.Group):
            seal_tree(child)
    seal(group)


def verify_group(group: h5py.Group) -> None:
    """IntegrityError unless ``group`` carries a checksum that matches its contents."""
    stored = group.attrs.get(CHECKSUM)
    if stored is None:
        raise IntegrityError(group.name, "has no checksum")
    if isinstance(stored, bytes):
        stored = stored.decode("ascii", "replace")
    if str(stored) != group_digest(group):
        raise IntegrityError(group.name, "does not match its checksum")


def check_storage(group: h5py.Group) -> None:
    """Read HDF5's bookkeeping of ``group`` and of every object below it (object headers, the
    sizes of link and attribute indexes and heaps, their free-space managers), which reading the
    values does not touch but a later write or an HDF5 tool would; h5py's exception if damaged."""
    h5py.h5o.get_info(group.id)
    for child in group.values():
        if isinstance(child, h5py.Group):
            check_storage(child)
        else:
            h5py.h5o.get_info(child.id)


def describe(error: BaseException) -> tuple[str, str]:
    """``(part, detail)``: the path in the file an exception from reading a damaged file names
    (``""`` if it names none) and what the exception means, in words."""
    if isinstance(error, IntegrityError):
        return error.path, error.detail
    text = " ".join(str(error).split())
    if "filter returned failure" in text:
        return "", "fails its Fletcher-32 checksum"
    if "metadata checksum" in text:
        return "", "HDF5 metadata fails its checksum"
    return "", f"cannot be read ({type(error).__name__}: {text[:120]})"
