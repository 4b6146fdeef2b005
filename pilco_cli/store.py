"""The run directory: everything one learning run did, in a file that survives being killed.

A run directory ``runs/<task-name>-<UTC stamp>/`` (or a path the user gives) holds

- ``task.yaml``: the resolved task as run (text given by the caller, stored verbatim);
- ``run.h5``: the record of the run (layout below);
- ``run.lock``: the write lock (an ``flock``-ed file naming the writer's pid).

Layout of ``run.h5`` (``layout_version`` 1):

- root attributes ``pilco_version`` (str), ``task`` (str), ``seed`` (int), ``created`` (UTC ISO
  8601, e.g. ``2025-01-31T12:00:00Z``), ``layout_version`` (int), ``software`` (str, the
  Python and numerical library versions the run was created with, see :func:`software_versions`)
  and ``cpus`` (int, the CPUs the creating process could use: XLA and OpenBLAS size their thread
  pools by them, which changes the last digits of the policy search); the last two are absent in
  runs made before they were recorded;
- ``/rollouts/NNN/`` (NNN = 000, 001, ...), one group per interaction with the system, in order:
  datasets ``states`` (steps+1, D) true noise-free states in the system's own coordinates (angles
  unwrapped), ``observed`` (steps+1, D) as measured, ``actions`` (steps, F) as applied; attributes
  ``kind`` ("random" | "policy"), ``policy_search`` (int, -1 for random), ``dt`` (float),
  ``aborted`` (bool), ``complete`` (True);
- ``/searches/NNN/``, one group per policy search: nested groups and datasets written by the
  learning loop, attributes on the group, ``complete`` (True);
- ``/evaluation/``: written by ``pilco evaluate``, same conventions;
- ``/amendments/NNN/``: present only where the task file was changed during the run by a change
  that leaves every stored result as it is (:meth:`RunDirectory.amend_task`): datasets
  ``reason``, ``previous_task_yaml`` and ``task_yaml``.

Crash safety: ``run.h5`` is never modified in place. Every committed write builds a new file
``run.h5.tmp`` (a byte copy of ``run.h5`` plus the change, or a repacked copy when a group is
replaced or deleted so that the file does not grow), flushes, closes and fsyncs it, then
``os.replace``-s it over ``run.h5`` and fsyncs the directory. A process killed at any moment
leaves the previous or the new ``run.h5``, both valid; the stale ``run.h5.tmp`` is removed by the
next writer (or by ``open`` when nobody holds the lock). A new run is assembled in a hidden
sibling directory and renamed into place, so a run directory exists completely or not at all.
Every written group carries ``complete = False`` while it is being written and ``complete = True``
as its last step; readers ignore groups whose ``complete`` is False.

Locking: the first write of a :class:`RunDirectory` (or ``create``, or ``open(..., write=True)``)
takes an exclusive ``flock`` on ``run.lock`` and holds it until :meth:`RunDirectory.close`; the
kernel drops it when the holder dies, so a lock left by a killed process is stale and ignored.
Readers need no lock: each read opens the current ``run.h5`` and sees one committed state.
"""

from __future__ import annotations

import contextlib
import fcntl
import importlib.metadata
import os
import platform
import re
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import h5py
import numpy as np

from pilco_cli import __version__
from pilco_cli.errors import PilcoUserError
from pilco_cli.h5tree import (
    COMPLETE,
    attribute_value,
    attributes_of,
    check_tree,
    complete_children,
    copy_except,
    find_complete_group,
    normalise_path,
    read_tree,
    write_tree,
)

LAYOUT_VERSION = 1
RUN_FILE = "run.h5"
TASK_FILE = "task.yaml"
LOCK_FILE = "run.lock"
TEMP_SUFFIX = ".tmp"
ROOT_ATTRIBUTES = ("pilco_version", "task", "seed", "created", "layout_version")
LOCK_PATIENCE_S = 0.2
_STAGING = re.compile(r"^\..+\.creating-\d+$")


class StoredRollout(NamedTuple):
    """One interaction with the system as stored under ``/rollouts/NNN``."""

    index: int
    states: np.ndarray
    observed: np.ndarray
    actions: np.ndarray
    kind: str
    policy_search: int
    dt: float
    aborted: bool


SOFTWARE_PACKAGES = ("numpy", "scipy", "jax", "jaxlib", "h5py")


def software_versions() -> str:
    """Python's and the numerical libraries' versions, e.g. ``python 3.11.9, numpy 2.4.6, ...``.

    Runs are reproducible bit for bit only with the same versions: a different BLAS or XLA
    changes the last digits of a fit, and the policy search amplifies them over the searches.
    """
    parts = [f"python {platform.python_version()}"]
    for package in SOFTWARE_PACKAGES:
        try:
            parts.append(f"{package} {importlib.metadata.version(package)}")
        except importlib.metadata.PackageNotFoundError:
            parts.append(f"{package} absent")
    return ", ".join(parts)


def usable_cpus() -> int:
    """The number of CPUs this process may run on (its affinity mask, else the machine's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def group_name(index: int) -> str:
    """The name of the ``index``-th rollout or search group: zero-padded to 3 digits."""
    return f"{index:03d}"


class RunDirectory:
    """A run directory on disk; see the module docstring for its layout and guarantees."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock_file: Any = None
        self._snapshot: h5py.File | None = None

    # ---- creating and opening -------------------------------------------------------------

    @classmethod
    def create(
        cls, path: Path | None, *, runs_root: Path, task_name: str, task_yaml: str, seed: int
    ) -> RunDirectory:
        """Create a new run (``runs_root/<task>-<UTC stamp>`` if ``path`` is None), write-locked.

        Refuses to overwrite: an existing non-empty directory or a file at ``path`` is a
        PilcoUserError. An empty directory is taken over.
        """
        now = datetime.now(UTC)
        auto = path is None
        if auto:
            safe_name = re.sub(r"[^A-Za-z0-9._-]+", "-", task_name).strip("-.") or "run"
            final = Path(runs_root) / f"{safe_name}-{now.strftime('%Y%m%dT%H%M%SZ')}"
        else:
            final = Path(path)
        final = final.absolute()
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
        run = cls(staging)
        try:
            run._acquire_lock()
            _write_text_durably(staging / TASK_FILE, task_yaml)
            with h5py.File(staging / RUN_FILE, "w") as handle:
                handle.attrs["pilco_version"] = __version__
                handle.attrs["task"] = task_name
                handle.attrs["seed"] = int(seed)
                handle.attrs["created"] = now.strftime("%Y-%m-%dT%H:%M:%SZ")
                handle.attrs["layout_version"] = LAYOUT_VERSION
                handle.attrs["software"] = software_versions()
                handle.attrs["cpus"] = usable_cpus()
                handle.create_group("rollouts")
                handle.create_group("searches")
            _fsync_path(staging / RUN_FILE)
            _fsync_path(staging)
            final = _rename_into_place(staging, final, auto)
        except BaseException:
            run.close()
            shutil.rmtree(staging, ignore_errors=True)
            raise
        _fsync_path(final.parent)
        run.path = final
        return run

    @classmethod
    def open(cls, path: Path, *, write: bool = False) -> RunDirectory:
        """Open an existing run; with ``write`` take the write lock now instead of at first write.

        Raises PilcoUserError if ``path`` is missing, not a run directory, or unreadable.
        """
        run = cls(Path(path).absolute())
        fix = "give the directory of a run made by `pilco train`"
        if not run.path.is_dir():
            what = "no such directory" if not run.path.exists() else "not a directory"
            raise PilcoUserError(f"{what}; expected a run directory", str(path), fix)
        for name in (RUN_FILE, TASK_FILE):
            if not (run.path / name).is_file():
                raise PilcoUserError(f"not a run directory (no {name})", str(path), fix)
        if write:
            run._acquire_lock()
        elif run._try_lock():  # nobody is writing: clean up after a killed writer
            run.close()
        try:
            attributes = run.attributes()
        except OSError as error:
            run.close()
            raise PilcoUserError(
                f"{RUN_FILE} cannot be read as HDF5 ({error})", str(path), fix
            ) from None
        missing = [name for name in ROOT_ATTRIBUTES if name not in attributes]
        if missing:
            run.close()
            raise PilcoUserError(
                f"not a run directory ({RUN_FILE} lacks {', '.join(missing)})", str(path), fix
            )
        return run

    def close(self) -> None:
        """Release the write lock if this object holds it (reading stays possible)."""
        if self._lock_file is not None:
            with contextlib.suppress(OSError):
                self._lock_file.truncate(0)
            self._lock_file.close()
            self._lock_file = None

    def __enter__(self) -> RunDirectory:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RunDirectory({str(self.path)!r})"

    # ---- reading ----------------------------------------------------------------------------

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[RunDirectory]:
        """Within ``with run.snapshot():`` all reads see the same committed state of the file.

        (Outside, each read opens the file anew and may see a newer state than the read before.)
        """
        with h5py.File(self.path / RUN_FILE, "r") as handle:
            self._snapshot = handle
            try:
                yield self
            finally:
                self._snapshot = None

    def task_yaml(self) -> str:
        """The task file text exactly as given to ``create``."""
        with open(self.path / TASK_FILE, encoding="utf-8", newline="") as handle:
            return handle.read()

    def attributes(self) -> dict:
        """The root attributes (``pilco_version``, ``task``, ``seed``, ``created``, ...)."""
        with self._read() as handle:
            return attributes_of(handle)

    def rollouts(self) -> list[StoredRollout]:
        """All complete rollouts, in order of their index."""
        with self._read() as handle:
            container = handle.get("rollouts")
            if container is None:
                return []
            return [
                _stored_rollout(int(name), container[name]) for name in complete_children(container)
            ]

    def read_group(self, path: str) -> dict:
        """The nested dict of datasets below the complete group ``path`` (arrays as NumPy)."""
        with self._read() as handle:
            return read_tree(self._complete_group(handle, path))

    def group_attributes(self, path: str) -> dict:
        """The attributes given to ``write_group`` for the complete group ``path``."""
        with self._read() as handle:
            attributes = attributes_of(self._complete_group(handle, path))
        attributes.pop(COMPLETE, None)
        return attributes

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

    # ---- writing ----------------------------------------------------------------------------

    def append_rollout(
        self,
        *,
        states: np.ndarray,
        observed: np.ndarray,
        actions: np.ndarray,
        kind: str,
        policy_search: int,
        dt: float,
        aborted: bool,
    ) -> int:
        """Store one interaction with the system as the next ``/rollouts/NNN``; return NNN."""
        states = np.asarray(states, dtype=np.float64)
        observed = np.asarray(observed, dtype=np.float64)
        actions = np.asarray(actions, dtype=np.float64)
        _check_rollout(states, observed, actions, kind, policy_search, dt)
        result: list[int] = []

        def add(handle: h5py.File) -> None:
            container = handle.require_group("rollouts")
            names = complete_children(container)
            if names:
                previous = container[names[-1]]
                if (previous["states"].shape[1], previous["actions"].shape[1]) != (
                    states.shape[1],
                    actions.shape[1],
                ):
                    raise ValueError(
                        f"rollout dimensions (D={states.shape[1]}, F={actions.shape[1]}) differ "
                        f"from the stored ones (D={previous['states'].shape[1]}, "
                        f"F={previous['actions'].shape[1]})"
                    )
            index = max((int(name) for name in container if name.isdigit()), default=-1) + 1
            group = container.create_group(group_name(index))
            group.attrs[COMPLETE] = False
            for name, values in (("states", states), ("observed", observed), ("actions", actions)):
                group.create_dataset(name, data=values)
            group.attrs["kind"] = kind
            group.attrs["policy_search"] = int(policy_search)
            group.attrs["dt"] = float(dt)
            group.attrs["aborted"] = bool(aborted)
            group.attrs[COMPLETE] = True
            result.append(index)

        self._commit(add, replacing=None)
        return result[0]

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
        self._acquire_lock()

        def write(handle: h5py.File) -> None:
            group = handle.create_group(key)
            group.attrs[COMPLETE] = False
            write_tree(group, tree)
            for name, value in attrs.items():
                group.attrs[name] = attribute_value(value)
            group.attrs[COMPLETE] = True

        with h5py.File(self.path / RUN_FILE, "r") as handle:  # the current file, not a snapshot
            exists = key in handle
        self._commit(write, replacing=key if exists else None)

    def amend_task(self, task_yaml: str, reason: str) -> None:
        """Replace the run's task file by ``task_yaml`` and record ``reason`` as the next
        ``/amendments/NNN`` (with the replaced text), for a change of task that leaves every
        stored result as it is; the caller is responsible for checking that.

        The task file is swapped in atomically after the record is committed, so a stop in
        between leaves the old task with a record saying what was about to change.
        """
        previous = self.task_yaml()
        index = len(self.group_names("amendments")) if self.has_group("amendments") else 0
        self.write_group(
            f"amendments/{group_name(index)}",
            {"reason": reason, "previous_task_yaml": previous, "task_yaml": task_yaml},
        )
        temporary = self.path / (TASK_FILE + TEMP_SUFFIX)
        _write_text_durably(temporary, task_yaml)
        os.replace(temporary, self.path / TASK_FILE)
        _fsync_path(self.path)

    def delete_group(self, path: str) -> None:
        """Atomically remove the group ``path`` (and everything below it) if it exists."""
        key = normalise_path(path)
        if key == "":
            raise ValueError("cannot delete the root group")
        self._acquire_lock()
        with h5py.File(self.path / RUN_FILE, "r") as handle:  # the current file, not a snapshot
            if key not in handle:
                return
        self._commit(lambda handle: None, replacing=key)

    # ---- internals --------------------------------------------------------------------------

    def _read(self) -> contextlib.AbstractContextManager[h5py.File]:
        if self._snapshot is not None:
            return contextlib.nullcontext(self._snapshot)
        return h5py.File(self.path / RUN_FILE, "r")

    def _complete_group(self, handle: h5py.File, path: str) -> h5py.Group:
        group = find_complete_group(handle, normalise_path(path))
        if group is None:
            raise KeyError(f"no complete group {path!r} in {self.path / RUN_FILE}")
        return group

    def _commit(self, edit: Callable[[h5py.File], None], *, replacing: str | None) -> None:
        """Build ``run.h5.tmp`` = ``run.h5`` with ``edit`` applied and swap it in atomically.

        ``replacing`` names a path left out of the copy (repacking the file), which ``edit`` may
        then rewrite; otherwise the copy is a plain byte copy.
        """
        self._acquire_lock()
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
            _fsync_path(temporary)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
        os.replace(temporary, current)
        _fsync_path(self.path)

    def _try_lock(self) -> bool:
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

    def _acquire_lock(self) -> None:
        # A reader's clean-up in `open` holds the lock for milliseconds: wait that out.
        deadline = time.monotonic() + LOCK_PATIENCE_S
        while not self._try_lock():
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


# ---- helpers --------------------------------------------------------------------------------


def _check_rollout(
    states: np.ndarray,
    observed: np.ndarray,
    actions: np.ndarray,
    kind: str,
    policy_search: int,
    dt: float,
) -> None:
    if states.ndim != 2 or actions.ndim != 2 or states.shape[0] != actions.shape[0] + 1:
        raise ValueError(
            f"need states (steps+1, D) and actions (steps, F); got {states.shape}, {actions.shape}"
        )
    if observed.shape != states.shape:
        raise ValueError(f"observed {observed.shape} differs from states {states.shape}")
    if kind not in ("random", "policy"):
        raise ValueError(f"rollout kind must be 'random' or 'policy', not {kind!r}")
    if (kind == "random") != (policy_search == -1) or policy_search < -1:
        raise ValueError(f"policy_search {policy_search} does not fit a {kind} rollout")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive, not {dt}")


def _stored_rollout(index: int, group: h5py.Group) -> StoredRollout:
    return StoredRollout(
        index=index,
        states=group["states"][()],
        observed=group["observed"][()],
        actions=group["actions"][()],
        kind=str(group.attrs["kind"]),
        policy_search=int(group.attrs["policy_search"]),
        dt=float(group.attrs["dt"]),
        aborted=bool(group.attrs["aborted"]),
    )


def _fsync_path(path: Path) -> None:
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    except OSError:  # some file systems cannot fsync a directory; the rename is still atomic
        pass
    finally:
        os.close(descriptor)


def _write_text_durably(path: Path, text: str) -> None:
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
