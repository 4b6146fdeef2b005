"""Assembling a new run directory so that it exists completely or not at all.

A new run is built in a hidden sibling directory ``.<name>.creating-<pid>`` (locked by its
creator) and renamed into place; a killed creator leaves only such hidden directories, which the
next creation next to them removes (:func:`remove_stale_staging`). Used by
:meth:`pilco_cli.durable.RunFiles.create`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
from pathlib import Path

from pilco_cli.errors import PilcoUserError

STAGING = re.compile(r"^\..+\.creating-\d+$")


def rename_into_place(staging: Path, final: Path, auto: bool) -> Path:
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


def remove_stale_staging(parent: Path, lock_name: str) -> None:
    """Remove half-created runs of killed processes (``.<name>.creating-<pid>``).

    A staging directory whose lock is free is stale. One without a lock file was left by a process
    killed between making the directory and locking it: it is stale once its pid is gone (a live
    pid may be a creator inside that window, so it is left alone).
    """
    for entry in parent.iterdir():
        if not STAGING.match(entry.name):
            continue
        if not (entry / lock_name).is_file():
            if entry.is_dir() and not _process_exists(int(entry.name.rsplit("-", 1)[1])):
                shutil.rmtree(entry, ignore_errors=True)
            continue
        with open(entry / lock_name, "a+", encoding="utf-8") as lock_file:
            try:
                fcntl.flock(lock_file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue
            shutil.rmtree(entry, ignore_errors=True)
