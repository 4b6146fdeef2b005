"""The package's layers (docs/architecture.md): no module imports a module of a layer above its own.

Every module of ``pilco_cli/`` is parsed with ``ast``, and every import it makes counts, at the top
of the module or inside a function or class (lazy imports) alike; only imports under
``if TYPE_CHECKING:`` are exempt (they are never executed). Importing ``a.b.c`` also runs the
package files ``a/__init__.py`` and ``a/b/__init__.py``, so those count as imported too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "pilco_cli"

# Bottom to top; a module may import its own layer and the layers below it. An entry names a module
# (``pilco_cli.record``, or ``pilco_cli.learn.__init__`` for a package's own file) or a package
# (``pilco_cli.gp``: every module in it that no more specific entry names).
LAYERS: tuple[tuple[str, ...], ...] = (
    # the foundations: the version, user errors, JAX's configuration, the catalog of systems,
    # finding plug-in systems and Gymnasium environments
    (
        "pilco_cli.__init__",
        "pilco_cli.errors",
        "pilco_cli._jax",
        "pilco_cli.optimize",
        "pilco_cli.catalog",
        "pilco_cli.plugins",
        "pilco_cli.environments",
    ),
    ("pilco_cli.spec",),  # task files
    ("pilco_cli.systems",),  # the simulators
    ("pilco_cli.gp",),  # the dynamics models
    # policies, costs, the sine-cosine features; the policy and GP inputs of recorded states
    # (``learn.data``, and so the learn package's own file, which imports nothing)
    (
        "pilco_cli.policies",
        "pilco_cli.costs",
        "pilco_cli.trig",
        "pilco_cli.learn.data",
        "pilco_cli.learn.__init__",
    ),
    # long-term prediction and the objective; PEGASUS, its sampled alternative
    ("pilco_cli.propagate", "pilco_cli.pegasus"),
    # nested dicts as HDF5 groups, the checksums of groups, assembling a new run directory
    ("pilco_cli.integrity", "pilco_cli.staging", "pilco_cli.h5tree"),
    # durable files; the layout of run.h5; checking a run
    ("pilco_cli.durable", "pilco_cli.record", "pilco_cli.check"),
    ("pilco_cli.store",),  # the run directory: typed records in durable files
    ("pilco_cli.context",),  # what a task (or a stored run) derives to
    ("pilco_cli.interaction",),  # controllers applied to the system, the incurred cost
    ("pilco_cli.learn",),  # Algorithm 2 and the policy search
    ("pilco_cli.evaluate",),  # Algorithm 3
    ("pilco_cli.report", "pilco_cli.animate", "pilco_cli.prediction_figure"),  # figures, summary
    ("pilco_cli.progress",),  # live display and tables
    ("pilco_cli.sweep",),  # many runs as Ray tasks, and their statistics
    ("pilco_cli.cli", "pilco_cli.options"),  # the command line and its options
)


def module_name(path: Path) -> str:
    """``pilco_cli/learn/loop.py``: ``pilco_cli.learn.loop``; ``a/__init__.py`` -> ``a.__init__``"""
    return ".".join(path.relative_to(ROOT).with_suffix("").parts)


def package_modules() -> list[str]:
    return sorted(module_name(path) for path in PACKAGE.rglob("*.py"))


def entry_of(module: str) -> str:
    """The most specific entry of LAYERS that names ``module``; KeyError if none does."""
    named = [
        entry
        for layer in LAYERS
        for entry in layer
        if module == entry
        or ((ROOT / Path(*entry.split("."))).is_dir() and module.startswith(entry + "."))
    ]
    if not named:
        raise KeyError(f"{module} is in no layer")
    return max(named, key=len)


def layer_of(module: str) -> int:
    """The index in LAYERS (0 at the bottom) of the layer of ``module``."""
    entry = entry_of(module)
    return next(level for level, layer in enumerate(LAYERS) if entry in layer)


def _is_module(dotted: str) -> bool:
    path = ROOT / Path(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _as_file_module(dotted: str) -> str:
    """A dotted import target as the module whose file runs: a package as its ``__init__``."""
    return f"{dotted}.__init__" if (ROOT / Path(*dotted.split("."))).is_dir() else dotted


def imported_modules(module: str, source: str) -> set[str]:
    """The ``pilco_cli`` modules (files) that running ``source``, the text of ``module``, imports,
    package files included; imports under ``if TYPE_CHECKING:`` are left out."""
    package = module.rsplit(".", 1)[0]
    targets: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            targets.add(base)
            targets.update(f"{base}.{alias.name}" for alias in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(source))
    found: set[str] = set()
    for target in targets:
        parts = target.split(".")
        if parts[0] != "pilco_cli":
            continue
        for end in range(1, len(parts) + 1):  # the packages on the way run their __init__
            dotted = ".".join(parts[:end])
            if _is_module(dotted):
                found.add(_as_file_module(dotted))
    found.discard(module)
    return found


def upward_imports(module: str, source: str) -> list[str]:
    """``"a imports b (layer i above j)"`` for every import of a module of a higher layer."""
    level = layer_of(module)
    return [
        f"{module} imports {target} (layer {layer_of(target)} above its layer {level})"
        for target in sorted(imported_modules(module, source))
        if layer_of(target) > level
    ]


def test_every_module_is_in_a_layer_and_every_entry_names_a_module() -> None:
    modules = package_modules()
    assert "pilco_cli.store" in modules and "pilco_cli.learn.loop" in modules
    entries = [entry for layer in LAYERS for entry in layer]
    assert len(entries) == len(set(entries))
    assert {entry_of(module) for module in modules} == set(entries)  # KeyError: a module left out


@pytest.mark.parametrize("module", package_modules())
def test_no_module_imports_a_layer_above_its_own(module: str) -> None:
    path = ROOT / Path(*module.split("."))
    source = path.with_suffix(".py").read_text(encoding="utf-8")
    assert upward_imports(module, source) == []


def test_the_check_sees_upward_imports_lazy_ones_included() -> None:
    def upward(module: str, target: str) -> str:
        return (
            f"{module} imports {target} (layer {layer_of(target)} above its layer "
            f"{layer_of(module)})"
        )

    lazy = "def f():\n    from pilco_cli.cli import main\n    return main\n"
    assert upward_imports("pilco_cli.spec.fake", lazy) == [
        upward("pilco_cli.spec.fake", "pilco_cli.cli")
    ]
    # A submodule import runs its packages' files too; the learning loop is above the store.
    nested = "import numpy\nfrom pilco_cli.learn import loop\n"
    assert upward_imports("pilco_cli.store", nested) == [
        upward("pilco_cli.store", "pilco_cli.learn.loop")
    ]
    relative = "class A:\n    from ..evaluate import evaluate_run\n"
    assert upward_imports("pilco_cli.learn.loop", relative) == [
        upward("pilco_cli.learn.loop", "pilco_cli.evaluate")
    ]
    annotations_only = (
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pilco_cli.cli import app\n"
    )
    assert upward_imports("pilco_cli.spec.fake", annotations_only) == []
    downward = (
        "from pilco_cli import __version__, gp\nfrom pilco_cli.errors import PilcoUserError\n"
    )
    assert imported_modules("pilco_cli.learn.loop", downward) == {
        "pilco_cli.__init__",
        "pilco_cli.errors",
        "pilco_cli.gp.__init__",
    }
    assert upward_imports("pilco_cli.learn.loop", downward) == []
    with pytest.raises(KeyError, match="in no layer"):
        layer_of("elsewhere.module")
