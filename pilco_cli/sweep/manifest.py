"""The sweep manifest ``SWEEP_DIR/sweep.json``: what the sweep is, and where each run stands.

Written only by the driver (``pilco sweep``), each time by an atomic replacement (a temporary file,
fsync, rename), so that a killed driver leaves the last complete manifest. It holds

- ``format``, ``task_name``, ``task_file`` (as given), ``task_yaml`` (the resolved task before the
  sweep's settings), ``set`` and ``grid`` (the settings, see :mod:`pilco_cli.sweep.plan`),
  ``cpus_per_run`` and ``curve_rollouts`` (test rollouts per search of the learning curve, null
  for the task's);
- ``variants``: ``name``, ``settings`` (the grid's values for it) and ``error`` (null, or why the
  variant is not a valid task);
- ``runs``: ``variant``, ``seed``, ``directory`` (relative to the sweep directory), ``state``
  (:data:`STATES`), ``error`` (null or one line), ``result`` (the evaluation summary and the wall
  times once complete, else null) and ``attempts`` (how many times a driver started it).

The same command run again finds the manifest, checks that it describes the same sweep (task and
settings; new seeds are added) and goes on from it.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from pilco_cli.durable import fsync_path
from pilco_cli.errors import PilcoUserError

MANIFEST_FILE = "sweep.json"
FORMAT = 1
PENDING, RUNNING, COMPLETE, FAILED, INTERRUPTED = (
    "pending",
    "running",
    "complete",
    "failed",
    "interrupted",
)
STATES = (PENDING, RUNNING, COMPLETE, FAILED, INTERRUPTED)


@dataclass
class RunEntry:
    """One (variant, seed) run of the sweep."""

    variant: str
    seed: int
    directory: str
    state: str = PENDING
    error: str | None = None
    result: dict[str, Any] | None = None
    attempts: int = 0

    @property
    def key(self) -> str:
        return f"{self.variant}/seed-{self.seed}"


@dataclass
class Manifest:
    """The content of ``sweep.json`` (module docstring)."""

    task_name: str
    task_file: str
    task_yaml: str
    set: dict[str, Any]
    grid: dict[str, list[Any]]
    cpus_per_run: int
    curve_rollouts: int | None
    variants: list[dict[str, Any]]
    runs: list[RunEntry] = field(default_factory=list)
    wall_s: float = 0.0
    format: int = FORMAT
    updated: str = ""

    def run(self, variant: str, seed: int) -> RunEntry | None:
        for entry in self.runs:
            if entry.variant == variant and entry.seed == seed:
                return entry
        return None

    def same_sweep_as(self, other: Manifest) -> list[str]:
        """The parts in which ``other`` describes another sweep than this one (empty if none).
        The tasks are compared as tasks, not as text: one written by an earlier version, without
        the settings added since (which take their defaults), is the same task."""
        differing = [
            name
            for name in ("set", "grid", "cpus_per_run", "curve_rollouts")
            if getattr(self, name) != getattr(other, name)
        ]
        if not _same_task(self.task_yaml, other.task_yaml):
            differing.insert(0, "task_yaml")
        return differing

    def to_json(self) -> str:
        data = asdict(self)
        return json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n"


def _same_task(first: str, second: str) -> bool:
    if first == second:
        return True
    from pilco_cli.spec import parse_task

    try:
        return parse_task(first).model_dump() == parse_task(second).model_dump()
    except PilcoUserError:
        return False


def manifest_path(sweep_dir: Path) -> Path:
    return Path(sweep_dir) / MANIFEST_FILE


def is_sweep(path: Path) -> bool:
    """Whether ``path`` is a sweep directory (it holds a manifest)."""
    return manifest_path(path).is_file()


def read_manifest(sweep_dir: Path) -> Manifest:
    """The manifest of ``sweep_dir``; a missing or unreadable one is a PilcoUserError."""
    path = manifest_path(sweep_dir)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        runs = [RunEntry(**entry) for entry in data.pop("runs")]
        manifest = Manifest(**data, runs=runs)
    except FileNotFoundError as error:
        raise PilcoUserError(
            "is not a sweep directory (no sweep.json)",
            where=str(sweep_dir),
            fix="pass a directory made by `pilco sweep`",
        ) from error
    except (OSError, ValueError, TypeError, KeyError, AttributeError) as error:
        raise PilcoUserError(
            f"the sweep manifest cannot be read ({type(error).__name__})",
            where=str(path),
            fix="rerun the `pilco sweep` command into a new --out directory",
        ) from error
    if manifest.format != FORMAT:
        raise PilcoUserError(
            f"manifest format {manifest.format} is not {FORMAT}, the one this version reads",
            where=str(path),
            fix="use the pilco version that made the sweep",
        )
    return manifest


def write_manifest(sweep_dir: Path, manifest: Manifest) -> None:
    """Replace ``sweep.json`` atomically with ``manifest`` (stamped with the time)."""
    manifest.updated = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    path = manifest_path(sweep_dir)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(temporary, "w", encoding="utf-8") as handle:
        handle.write(manifest.to_json())
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
    fsync_path(path.parent)
