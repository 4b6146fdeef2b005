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
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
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

RUN_FILE = "run.h5"
TASK_FILE = "task.yaml"
LOCK_FILE = "run.lock"
TEMP_SUFFIX = ".tmp"
LOCK_PATIENCE_S = 0.2
_STAGING = re.compile(r"^\..+\.creating-\d+$")


class RunFiles:
    """The files of one run directory at ``path``; see the module docstring for the guarantees."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock_file: Any = None
        self._snapshot: h5py.File | None = None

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
            _remove_stale_staging(final.parent)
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
            with h5py.File(staging / RUN_FILE, "w") as handle:
                populate(handle)
            fsync_path(staging / RUN_FILE)
            fsync_path(staging)
            final = _rename_into_place(staging, final, auto)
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
        """
        with h5py.File(self.path / RUN_FILE, "r") as handle:
            self._snapshot = handle
            try:
                yield self
            finally:
                self._snapshot = None

    def read_text(self) -> str:
        """``task.yaml`` exactly as written."""
        with open(self.path / TASK_FILE, encoding="utf-8", newline="") as handle:
            return handle.read()

    def attributes(self) -> dict:
        """The root attributes of ``run.h5`` as Python values."""
        with self._read() as handle:
            return attributes_of(handle)

    def read_group(self, path: str) -> dict:
        """The nested dict of datasets below the complete group ``path`` (arrays as NumPy).

        Every group of the record is read here (the one place where stored data is read).
        """
        with self._read() as handle:
            return read_tree(self._complete_group(handle, path))

    def group_attributes(self, path: str) -> dict:
        """The attributes given to :meth:`write_group` for the complete group ``path``."""
        with self._read() as handle:
            return _given_attributes(self._complete_group(handle, path))

    def read_children(self, path: str) -> list[tuple[str, dict, dict]]:
        """``(name, datasets, attributes)`` of every complete child group of ``path``, in the
        order of :func:`~pilco_cli.h5tree.complete_children`; empty if ``path`` is missing."""
        with self._read() as handle:
            container = find_complete_group(handle, normalise_path(path))
            if container is None:
                return []
            return [
                (name, read_tree(container[name]), _given_attributes(container[name]))
                for name in complete_children(container)
            ]

    def has_group(self, path: str) -> bool:
        """Whether ``path`` is a group that is not (inside) a partly written one."""
        with self._read() as handle:
            return find_complete_group(handle, normalise_path(path)) is not None

    def group_names(self, path: str) -> list[str]:
        """Sorted names of the complete child groups of ``path`` ("" is the root); KeyError if
        ``path`` is not a complete group."""
        with self._read() as handle:
            group = handle if normalise_path(path) == "" else self._complete_group(handle, path)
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
        if COMPLETE in attrs:
            raise ValueError(f"attribute name {COMPLETE!r} is reserved")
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
        then rewrite; otherwise the copy is a plain byte copy.
        """
        self.acquire_lock()
        current = self.path / RUN_FILE
        temporary = self.path / (RUN_FILE + TEMP_SUFFIX)
        try:
            if replacing is None:
                shutil.copyfile(current, temporary)
                with h5py.File(temporary, "r+") as handle:
                    edit(handle)
            else:
                with h5py.File(current, "r") as source, h5py.File(temporary, "w") as target:
                    copy_except(source, target, replacing)
                    edit(target)
            fsync_path(temporary)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
        os.replace(temporary, current)
        fsync_path(self.path)

    # ---- internals ------------------------------------------------------------------------------

    def _read(self) -> contextlib.AbstractContextManager[h5py.File]:
        if self._snapshot is not None:
            return contextlib.nullcontext(self._snapshot)
        return h5py.File(self.path / RUN_FILE, "r")

    def _complete_group(self, handle: h5py.File, path: str) -> h5py.Group:
        group = find_complete_group(handle, normalise_path(path))
        if group is None:
            raise KeyError(f"no complete group {path!r} in {self.path / RUN_FILE}")
        return group


def _given_attributes(group: h5py.Group) -> dict:
    attributes = attributes_of(group)
    attributes.pop(COMPLETE, None)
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


def _rename_into_place(staging: Path, final: Path, auto: bool) -> Path:
    """Rename the assembled run to ``final`` (or ``final-2``, ... for automatic names)."""
    candidate, attempt = final, 1
    while True:
        if candidate.is_dir() and not any(candidate.iterdir()):
            with contextlib.suppress(OSError):  # taking over an empty directory
                os.rename(staging, candidate)
                return candidate
        elif not candidate.exists() and not candidate.is_symlink():
            try:
                os.rename(staging, candidate)
                return candidate
            except OSError:
                pass  # created by someone else in the meantime
        if not auto:
            raise PilcoUserError(
                "already exists; refusing to overwrite it",
                str(final),
                "choose another run directory, or delete that one if it is not needed",
            )
        attempt += 1
        candidate = final.with_name(f"{final.name}-{attempt}")


def _process_exists(pid: int) -> bool:
    """Whether a process with this id exists on this machine (signal 0 probes without sending)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_staging(parent: Path) -> None:
    """Remove half-created runs of killed processes (``.<name>.creating-<pid>``).

    A staging directory whose lock is free is stale. One without a lock file was left by a process
    killed between making the directory and locking it: it is stale once its pid is gone (a live
    pid may be a creator inside that window, so it is left alone).
    """
    for entry in parent.iterdir():
        if not _STAGING.match(entry.name):
            continue
        if not (entry / LOCK_FILE).is_file():
            if entry.is_dir() and not _process_exists(int(entry.name.rsplit("-", 1)[1])):
                shutil.rmtree(entry, ignore_errors=True)
            continue
        with open(entry / LOCK_FILE, "a+", encoding="utf-8") as lock_file:
            try:
                fcntl.flock(lock_file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue
            shutil.rmtree(entry, ignore_errors=True)
