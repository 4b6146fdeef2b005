"""What a sweep runs: its seeds, its variants of a task, and the run directory of each pair.

``pilco sweep TASK.yaml --seeds 0-9 --set key.path=value --grid key.path=v1,v2`` names

- seeds as a list of ranges, ``0-9`` or ``0,3,5-7`` (each 0..2**63-1, at most
  :data:`MAX_SWEEP_RUNS` runs in all);
- settings applied to every variant (``--set``) and settings swept over (``--grid``): a dotted
  path into the resolved task (as ``pilco validate --json`` prints it; ``cost.target.0`` indexes a
  list) and values read as YAML scalars or flow lists (``0.1``, ``true``, ``[1, 2]``). A grid's
  values are separated by commas outside brackets. The variants are the Cartesian product of the
  grids, in the order given; without a grid there is one variant, ``base``.

Each variant is the task with its settings applied and validated as a task file is. A variant that
is not a valid task (an impossible value) is kept, with its one-line error: its runs are reported
as failed and the others go on. A path that names no setting is an error of the whole command.

The run of variant ``v`` and seed ``s`` lives in ``SWEEP_DIR/v/seed-s/``: an ordinary run
directory, the one ``pilco train --seed s`` of the variant's task would make.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import Task, dump_task, updated_task
from pilco_cli.spec.limits import MAX_INTEGER

MAX_SWEEP_RUNS = 10_000
BASE_VARIANT = "base"
MAX_DIRECTORY_NAME = 120
_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")
_SWEPT_ELSEWHERE = {"seed": "pass the seeds with --seeds", "name": "the runs keep the task's name"}


@dataclass(frozen=True)
class Variant:
    """One variant of the task: its name (its directory), its settings, its task or its error."""

    name: str
    settings: dict[str, Any]
    task: Task | None
    error: str | None

    @property
    def task_yaml(self) -> str | None:
        return None if self.task is None else dump_task(self.task)


def parse_seeds(text: str) -> list[int]:
    """The seeds of ``--seeds``: comma-separated seeds and inclusive ranges ``a-b``, in order,
    each once."""
    seeds: list[int] = []
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if match is None:
            raise PilcoUserError(
                f"'{part.strip()}' is not a seed or a range of seeds",
                where="--seeds",
                fix="pass seeds and ranges such as 0-9 or 0,3,5-7",
            )
        low = int(match.group(1))
        high = int(match.group(2)) if match.group(2) is not None else low
        if high < low or high > MAX_INTEGER:
            raise PilcoUserError(
                f"'{part.strip()}' is not a range within 0..{MAX_INTEGER}",
                where="--seeds",
                fix="pass low-high with low <= high, seeds 0..2**63-1",
            )
        if high - low + 1 > MAX_SWEEP_RUNS:
            raise _too_many(high - low + 1)
        seeds.extend(seed for seed in range(low, high + 1) if seed not in seeds)
    if len(seeds) > MAX_SWEEP_RUNS:
        raise _too_many(len(seeds))
    return seeds


def _too_many(count: int) -> PilcoUserError:
    return PilcoUserError(
        f"{count:,} runs are more than a sweep holds ({MAX_SWEEP_RUNS:,})",
        where="--seeds",
        fix=f"sweep at most {MAX_SWEEP_RUNS:,} runs, or split the study into several sweeps",
    )


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    key, equals, value = text.partition("=")
    key = key.strip()
    if not equals or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*", key):
        raise PilcoUserError(
            f"'{text}' is not key.path=value",
            where=option,
            fix="pass a dotted path of the task and a value, e.g. policy.basis_functions=50",
        )
    if key.split(".")[0] in _SWEPT_ELSEWHERE:
        raise PilcoUserError(
            f"'{key}' cannot be set in a sweep",
            where=option,
            fix=_SWEPT_ELSEWHERE[key.split(".")[0]],
        )
    return key, value


def _yaml_value(text: str, option: str) -> Any:
    try:
        return yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError as error:
        raise PilcoUserError(
            f"'{text}' is not a YAML value ({type(error).__name__})",
            where=option,
            fix="pass a number, true/false, a string or a flow list such as [1, 2]",
        ) from error


def _split_values(text: str) -> list[str]:
    """``v1,v2,[a, b]``: the values separated by commas outside brackets and braces."""
    values, depth, current = [], 0, ""
    for character in text:
        if character in "[{":
            depth += 1
        elif character in "]}":
            depth -= 1
        if character == "," and depth == 0:
            values.append(current)
            current = ""
        else:
            current += character
    values.append(current)
    return values


def parse_settings(assignments: Sequence[str]) -> dict[str, Any]:
    """``--set key.path=value`` options as {path: value}."""
    settings: dict[str, Any] = {}
    for text in assignments:
        key, value = _split_assignment(text, "--set")
        settings[key] = _yaml_value(value, "--set")
    return settings


def parse_grid(assignments: Sequence[str]) -> dict[str, list[Any]]:
    """``--grid key.path=v1,v2`` options as {path: [values]}, in the order given."""
    grid: dict[str, list[Any]] = {}
    for text in assignments:
        key, values = _split_assignment(text, "--grid")
        if key in grid:
            raise PilcoUserError(
                f"'{key}' is swept twice", where="--grid", fix="name each path once"
            )
        grid[key] = [_yaml_value(value, "--grid") for value in _split_values(values)]
    return grid


def _value_text(value: Any) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    return text.removesuffix("...").strip()


def variant_name(settings: dict[str, Any]) -> str:
    """A variant's directory name: ``path=value`` joined by ``+`` (characters other than letters,
    digits and ``._=+-`` replaced by ``_``)."""
    if not settings:
        return BASE_VARIANT
    text = "+".join(f"{key}={_value_text(value)}" for key, value in settings.items())
    return _UNSAFE.sub("_", text).strip("._") or BASE_VARIANT


def _known_path(task: Task, path: str) -> bool:
    node: Any = task.model_dump(mode="json")
    for key in path.split("."):
        if isinstance(node, list) and key.isdigit() and int(key) < len(node):
            node = node[int(key)]
        elif isinstance(node, dict) and key in node:
            node = node[key]
        else:
            return False
    return True


def resolve_variants(
    task: Task, settings: dict[str, Any], grid: dict[str, list[Any]], source: str
) -> list[Variant]:
    """The variants of ``task`` (module docstring); raises PilcoUserError for a path that names
    no setting of the task."""
    for option, paths in (("--set", settings), ("--grid", grid)):
        for path in paths:
            if not _known_path(task, path):
                raise PilcoUserError(
                    f"'{path}' names no setting of the task",
                    where=option,
                    fix="use a path of the resolved task, as `pilco validate --json` prints it",
                )
    variants: list[Variant] = []
    names: set[str] = set()
    for values in itertools.product(*grid.values()):
        swept = dict(zip(grid, values, strict=True))
        name = variant_name(swept)
        if len(name) > MAX_DIRECTORY_NAME or name in names:
            name = f"variant-{len(variants):03d}"
        names.add(name)
        changes = {**settings, **swept}
        try:
            variant_task = updated_task(task, changes, source=f"{source} with {name}")
            variants.append(Variant(name, swept, variant_task, None))
        except PilcoUserError as error:
            variants.append(Variant(name, swept, None, error.one_line()))
    return variants


def refuse_one_rig_for_many_runs(variants: list[Variant], source: str) -> None:
    """A :class:`PilcoUserError` if a variant's system is a rig at a socket address: the runs of
    a sweep run at once, and a rig serves one connection at a time."""
    for variant in variants:
        system = variant.task.system if variant.task is not None else None
        if system is not None and system.kind == "socket" and system.address is not None:
            raise PilcoUserError(
                f"a sweep runs several runs at once, and the system at {system.address} serves "
                "one connection at a time",
                f"{source}: system.address",
                "give the system as a command, a server of its own per session "
                "(docs/socket-systems.md)",
            )


def run_directory(sweep_dir: Path, variant: str, seed: int) -> Path:
    """The run directory of a variant and a seed (module docstring)."""
    return sweep_dir / variant / f"seed-{seed}"
