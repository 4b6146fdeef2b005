"""The package's layers (DEVELOPERS.md, Architecture): each is importable without the ones above."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Bottom to top; a module may import its own layer and the layers below it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("pilco_cli.spec",),
    ("pilco_cli.systems",),
    ("pilco_cli.gp",),
    ("pilco_cli.policies", "pilco_cli.costs"),
    ("pilco_cli.propagate",),
    ("pilco_cli.learn",),
    (
        "pilco_cli.evaluate",
        "pilco_cli.report",
        "pilco_cli.store",
        "pilco_cli.h5tree",
        "pilco_cli.cli",
    ),
)
PROBED = {
    "pilco_cli.spec": "pilco_cli.spec",
    "pilco_cli.systems": "pilco_cli.systems",
    "pilco_cli.gp": "pilco_cli.gp.sparse_fit",
    "pilco_cli.policies": "pilco_cli.policies.rbf",
    "pilco_cli.costs": "pilco_cli.costs",
    "pilco_cli.propagate": "pilco_cli.propagate",
    "pilco_cli.learn": "pilco_cli.learn.loop",
}


def loaded_package_modules(module: str) -> set[str]:
    """The ``pilco_cli`` modules a fresh interpreter has loaded after importing ``module``."""
    probe = (
        f"import importlib, sys; importlib.import_module({module!r}); "
        "print(' '.join(m for m in sys.modules if m.startswith('pilco_cli')))"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr
    return set(result.stdout.split())


def in_package(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


@pytest.mark.parametrize("level", range(len(LAYERS) - 1))
def test_a_layer_does_not_import_the_layers_above_it(level: int) -> None:
    above = [package for layer in LAYERS[level + 1 :] for package in layer]
    for package in LAYERS[level]:
        loaded = loaded_package_modules(PROBED[package])
        offending = sorted(m for m in loaded for p in above if in_package(m, p))
        assert not offending, f"{PROBED[package]} imports {offending}"


def test_the_layer_probe_sees_an_upward_import() -> None:
    # The check can fail: evaluate (top layer) does load the learning loop and the store.
    loaded = loaded_package_modules("pilco_cli.evaluate")
    assert any(in_package(m, "pilco_cli.learn") for m in loaded)
    assert any(in_package(m, "pilco_cli.store") for m in loaded)
