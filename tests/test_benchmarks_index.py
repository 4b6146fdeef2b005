"""benchmarks/README.md groups every experiment's task, note and results: nothing unlisted, nothing
listed that does not exist."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
INDEX = (BENCHMARKS / "README.md").read_text()
NAMED = set(re.findall(r"`([^`\s]+)`", INDEX))


def _resolve(name: str) -> Path | None:
    """The file a backticked name of the index stands for, or None where it is not a path."""
    if "NAME" in name:  # the naming scheme, not a path
        return None
    if name.startswith(("tasks/", "benchmarks/", "tests/")):
        return ROOT / name
    if name.startswith(("notes/", "results/", "checkpoints/")) or name.endswith(".py"):
        return BENCHMARKS / name
    return None


def test_every_named_path_exists() -> None:
    missing = [n for n in sorted(NAMED) if (p := _resolve(n)) is not None and not p.exists()]
    assert not missing, f"benchmarks/README.md names paths that do not exist: {missing}"


def test_every_overlay_note_and_script_is_listed() -> None:
    listed = {_resolve(n) for n in NAMED} - {None}
    files = [
        *sorted((BENCHMARKS / "tasks").glob("*.yaml")),
        *sorted((BENCHMARKS / "notes").glob("*.md")),
        *sorted(BENCHMARKS.glob("*.py")),
    ]
    unlisted = [str(f.relative_to(ROOT)) for f in files if f not in listed]
    assert not unlisted, f"not listed in benchmarks/README.md: {unlisted}"


def test_the_index_names_paths() -> None:
    assert len([n for n in NAMED if _resolve(n) is not None]) > 50
