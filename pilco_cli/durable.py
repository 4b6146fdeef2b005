"""The durable files of a run directory: how they survive being killed and how one writer at a time
is enforced. What the files contain is the run record's business (:mod:`pilco_cli.record`).

A run directory holds ``run.h5`` (the HDF5 record), ``task.yaml`` (text, stored verbatim) and
``run.lock`` (the write lock, naming the writer's pid).

Crash safety: ``run.h5`` is never modified in place. Every committed write (:meth:`RunFiles.commit`)
builds a new file ``run.h5.tmp`` (a byte copy of ``run.h5`` plus the change, or a repacked copy when
a group is replaced so that the file does not grow), flushes, closes and fsyncs it, then
``os.replace``-s it over ``run.h5`` and fsyncs the directory. A process killed at any moment leaves
the previous or the new ``run.h5``, both valid; the stale ``run.h5.tmp`` is removed by the next
writer (or by a reader that finds the lock free). A new run is assembled in a hidden sibling
directory ``.<name>.creating-<pid>`` and renamed into place, so a run directory exists completely or
not at all. Every group written by :meth:`RunFiles.write_group` carries ``complete = False`` while
it is written and ``complete = True`` as its last step; readers ignore incomplete groups.

Locking: the first write (or :meth:`RunFiles.acquire_lock`) takes an exclusive ``flock`` on
``run.lock`` and holds it until :meth:`RunFiles.close`; the kernel drops it when the holder dies,
so a lock left by a killed process is stale and ignored. Readers need no lock: each read opens the
current ``run.h5`` and sees one committed state (or, inside :meth:`RunFiles.snapshot`, one state
for all reads).

Integrity: files are written in :data:`~pilco_cli.h5tree.LIBVER`'s format with every group sealed
(:mod:`pilco_cli.h5tree`); reads verify what they read (``checksums``) and turn anything that fails
(a checksum, or an h5py error from a damaged file) into :class:`DamagedRun`, one line for the
user. A damaged file is never modified: :meth:`RunFiles.rebuild` writes a new one from the parts
that are intact, after :meth:`RunFiles.keep_damaged_copy`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py

from pilco_cli.errors import PilcoUserError
from pilco_cli.h5tree import (
    COMPLETE,
    attributes_of,
    check_tree,
    complete_children,
    copy_except,
    find_complete_group,
    normalise_path,
    read_tree,
    write_complete_group,
)
from pilco_cli.integrity import CHECKSUM, LIBVER, describe, verify_group
from pilco_cli.staging import remove_stale_staging, rename_into_place

RUN_FILE = "run.h5"
TASK_FILE = "task.yaml"
LOCK_FILE = "run.lock"
TEMP_SUFFIX = ".tmp"
DAMAGED_SUFFIX = ".damaged-"
LOCK_PATIENCE_S = 0.2


class DamagedRun(PilcoUserError):
    """A part of ``run.h5`` that fails its checksum or cannot be read (``part``: its path)."""

    def __init__(self, path: Path, part: str, detail: str) -> None:
        self.part = part
        super().__init__(
            f"{RUN_FILE} is damaged: {part or 'the file'} {detail}",
            str(path),
            f"`pilco check {path}` lists what is intact; `pilco train --resume {path}` continues "
            f"from the last intact step, or restore {RUN_FILE} from a copy",
        )


class MissingGroup(KeyError):
    """No complete group at the path asked for (not damage: the run does not have it)."""


class RunFiles:
    """The files of one run directory at ``path``; see the module docstring for the guarantees."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock_file: Any = None
        self._snapshot: h5py.File | None = None
        self.checksums = True  # whether reads verify checksums (False: a layout 1 file)

    # ---- creating -------------------------------------------------------------------------------

    @classmethod
    def create(
        cls, final: Path, *, auto: bool, text: str, populate: Callable[[h5py.File], None]
    ) -> RunFiles:
        """Assemble a new, write-locked run directory and rename it to ``final``.

        ``text`` becomes ``task.yaml``; ``populate`` fills the new ``run.h5``. With ``auto`` an
        existing ``final`` makes the name ``final-2``, ``final-3``, ...; otherwise an existing
        non-empty directory or a file at ``final`` is a PilcoUserError (an empty one is taken over).
        """
        final = Path(final).absolute()
        staging = final.parent / f".{final.name}.creating-{os.getpid()}"
        try:
            final.parent.mkdir(parents=True, exist_ok=True)
            remove_stale_staging(final.parent, LOCK_FILE)
            shutil.rmtree(staging, ignore_errors=True)  # ours by pid, so left by a dead process
            staging.mkdir()
        except OSError as error:
            raise PilcoUserError(
                f"cannot create a run directory here ({error.strerror})",
                str(final),
                "choose a writable location for the run",
            ) from None
        files = cls(staging)
        try:
            files.acquire_lock()
            write_text_durably(staging / TASK_FILE, text)
            with h5py.File(staging / RUN_FILE, "w", libver=LIBVER) as handle:
                populate(handle)
            fsync_path(staging / RUN_FILE)
            fsync_path(staging)
            final = rename_into_place(staging, final, auto)
        except BaseException:
            files.close()
            shutil.rmtree(staging, ignore_errors=True)
            raise
        fsync_path(final.parent)
        files.path = final
        return files

    # ---- locking --------------------------------------------------------------------------------

    def try_lock(self) -> bool:
        """Take the write lock if it is free (removing a killed writer's temporary files)."""
        if self._lock_file is not None:
            return True
        lock_file = open(self.path / LOCK_FILE, "a+", encoding="utf-8")
        try:
            fcntl.flock(lock_file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock_file.close()
            return False
        lock_file.truncate(0)
        lock_file.write(f"{os.getpid()}\n")
        lock_file.flush()
        self._lock_file = lock_file
        for name in (RUN_FILE, TASK_FILE):
            (self.path / (name + TEMP_SUFFIX)).unlink(missing_ok=True)
        return True

    def acquire_lock(self) -> None:
        """Take the write lock, or raise PilcoUserError naming the process that holds it."""
        # A reader's clean-up in `open` holds the lock for milliseconds: wait that out.
        deadline = time.monotonic() + LOCK_PATIENCE_S
        while not self.try_lock():
            if time.monotonic() < deadline:
                time.sleep(0.01)
                continue
            holder = (self.path / LOCK_FILE).read_text(encoding="utf-8").strip()
            who = f"process {holder}" if holder.isdigit() else "another process"
            raise PilcoUserError(
                f"run is being written by {who}",
                str(self.path),
                "wait for that process to finish or stop it, or use another run directory",
            )

    def close(self) -> None:
        """Release the write lock if this object holds it (reading stays possible)."""
        if self._lock_file is not None:
            with contextlib.suppress(OSError):
                self._lock_file.truncate(0)
            self._lock_file.close()
            self._lock_file = None

    # ---- reading --------------------------------------------------------------------------------

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[RunFiles]:
        """Within ``with files.snapshot():`` all reads see the same committed state of the file.

        (Outside, each read opens the file anew and may see a newer state than the read before.)
        A snapshot inside a snapshot is the outer one.
        """
        if self._snapshot is not None:
            yield self
            return
        try:
            handle = h5py.File(self.path / RUN_FILE, "r")
        except Exception as error:
            raise self._damaged(error, "") from None
        self._snapshot = handle
        try:
            yield self
        finally:
            self._snapshot = None
            handle.close()

    def read_text(self) -> str:
        """``task.yaml`` exactly as written."""
        with open(self.path / TASK_FILE, encoding="utf-8", newline="") as handle:
            return handle.read()

    def attributes(self) -> dict:
        """The root attributes of ``run.h5`` as Python values (without its checksum)."""
        with self._read() as handle:
            return _given_attributes(handle)

    def read_group(self, path: str) -> dict:
        """The nested dict of datasets below the complete group ``path`` (arrays as NumPy).

        Every group of the record is read here (the one place where stored data is read).
        """
        with self._read(path) as handle:
            return read_tree(self._complete_group(handle, path), self.checksums)

    def group_attributes(self, path: str) -> dict:
        """The attributes given to :meth:`write_group` for the complete group ``path``."""
        with self._read(path) as handle:
            return _given_attributes(self._complete_group(handle, path))

    def read_children(self, path: str) -> list[tuple[str, dict, dict]]:
        """``(name, datasets, attributes)`` of every complete child group of ``path``, in the
        order of :func:`~pilco_cli.h5tree.complete_children`; empty if ``path`` is missing."""
        with self._read(path) as handle:
            container = find_complete_group(handle, normalise_path(path))
            if container is None:
                return []
            if self.checksums:
                verify_group(container)
            return [
                (
                    name,
                    read_tree(container[name], self.checksums),
                    _given_attributes(container[name]),
                )
                for name in complete_children(container)
            ]

    def has_group(self, path: str) -> bool:
        """Whether ``path`` is a group that is not (inside) a partly written one."""
        with self._read() as handle:
            return find_complete_group(handle, normalise_path(path)) is not None

    def group_names(self, path: str) -> list[str]:
        """Sorted names of the complete child groups of ``path`` ("" is the root); KeyError if
        ``path`` is not a complete group."""
        with self._read(path) as handle:
            group = handle if normalise_path(path) == "" else self._complete_group(handle, path)
            if self.checksums:
                verify_group(group)
            return complete_children(group)

    # ---- writing --------------------------------------------------------------------------------

    def write_group(self, path: str, tree: Mapping[str, Any], attrs: Mapping | None = None) -> None:
        """Atomically (re)write the group ``path`` from a nested dict, with ``attrs`` on it.

        Values: NumPy arrays, lists, numbers, bools, strings (datasets) or dicts (sub-groups).
        """
        key = normalise_path(path)
        if key == "":
            raise ValueError("cannot write the root group")
        attrs = dict(attrs or {})
        for reserved in (COMPLETE, CHECKSUM):
            if reserved in attrs:
                raise ValueError(f"attribute name {reserved!r} is reserved")
        check_tree(tree)
        self.acquire_lock()
        with h5py.File(self.path / RUN_FILE, "r") as handle:  # the current file, not a snapshot
            exists = key in handle
        self.commit(
            lambda handle: write_complete_group(handle, key, tree, attrs),
            replacing=key if exists else None,
        )

    def commit(self, edit: Callable[[h5py.File], None], *, replacing: str | None = None) -> None:
        """Build ``run.h5.tmp`` = ``run.h5`` with ``edit`` applied and swap it in atomically.

        ``replacing`` names a path left out of the copy (repacking the file), which ``edit`` may
        then rewrite; otherwise the copy is a plain byte copy. Refused for a file without
        checksums (a layout 1 file is rebuilt first: :meth:`rebuild`).
        """
        if not self.checksums:
            raise ValueError(f"{self.path / RUN_FILE} has no checksums: rebuild it first")
        current = self.path / RUN_FILE

        def build(temporary: Path) -> None:
            if replacing is None:
                shutil.copyfile(current, temporary)
                with h5py.File(temporary, "r+", libver=LIBVER) as handle:
                    edit(handle)
            else:
                with (
                    h5py.File(current, "r") as source,
                    h5py.File(temporary, "w", libver=LIBVER) as target,
                ):
                    copy_except(source, target, replacing)
                    edit(target)

        self._swap_in(build)

    def rebuild(self, build: Callable[[h5py.File, h5py.File], None]) -> None:
        """Write a new ``run.h5`` by ``build(current, new)`` (the current file open for reading, a
        new empty one for writing) and swap it in atomically; the current file is not modified."""
        current = self.path / RUN_FILE

        def write(temporary: Path) -> None:
            with (
                h5py.File(current, "r") as source,
                h5py.File(temporary, "w", libver=LIBVER) as target,
            ):
                build(source, target)

        self._swap_in(write)
        self.checksums = True

    def keep_damaged_copy(self) -> Path:
        """Keep the current ``run.h5`` as ``run.h5.damaged-<UTC stamp>`` (a hard link where the file
        system allows it, else a copy) before a rebuild replaces it; returns its path."""
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
        kept = self.path / f"{RUN_FILE}{DAMAGED_SUFFIX}{stamp}"
        try:
            os.link(self.path / RUN_FILE, kept)
        except OSError:
            shutil.copy2(self.path / RUN_FILE, kept)
        fsync_path(self.path)
        return kept

    def _swap_in(self, write: Callable[[Path], None]) -> None:
        """``write`` the temporary file, fsync it, rename it over ``run.h5``, fsync the folder."""
        self.acquire_lock()
        temporary = self.path / (RUN_FILE + TEMP_SUFFIX)
        try:
            write(temporary)
            fsync_path(temporary)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
        os.replace(temporary, self.path / RUN_FILE)
        fsync_path(self.path)

    # ---- internals ------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _read(self, part: str = "") -> Iterator[h5py.File]:
        """The snapshot's handle or the current file, opened for reading; whatever a damaged file
        raises while it is read becomes :class:`DamagedRun` (a missing group stays KeyError)."""
        try:
            if self._snapshot is not None:
                yield self._snapshot
            else:
                with h5py.File(self.path / RUN_FILE, "r") as handle:
                    yield handle
        except MissingGroup:
            raise
        except Exception as error:  # h5py raises many types for a damaged file
            raise self._damaged(error, part) from None

    def _damaged(self, error: Exception, part: str) -> DamagedRun:
        where, detail = describe(error)
        return DamagedRun(self.path, where or normalise_path(part), detail)

    def _complete_group(self, handle: h5py.File, path: str) -> h5py.Group:
        group = find_complete_group(handle, normalise_path(path))
        if group is None:
            raise MissingGroup(f"no complete group {path!r} in {self.path / RUN_FILE}")
        return group


def _given_attributes(group: h5py.Group) -> dict:
    attributes = attributes_of(group)
    attributes.pop(COMPLETE, None)
    attributes.pop(CHECKSUM, None)
    return attributes


def fsync_path(path: Path) -> None:
    """Flush a file or a directory entry to the disk."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    except OSError:  # some file systems cannot fsync a directory; the rename is still atomic
        pass
    finally:
        os.close(descriptor)


def write_text_durably(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` byte for byte (no newline translation) and fsync it."""
    with open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
