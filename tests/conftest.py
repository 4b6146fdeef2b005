"""Test configuration: one BLAS thread per process, as the CLI sets it (see pilco_cli/cli.py), and
a compilation cache of the test runs' own (inherited by subprocesses and Ray workers), not the
user's. And one cheap trained run for the whole session (``cheap_trained_run``)."""

import os
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault(
    "PILCO_JAX_CACHE", os.path.join(tempfile.gettempdir(), "pilco-tests-jax-cache")
)


@pytest.fixture(scope="session")
def cheap_trained_run(tmp_path_factory) -> tuple[Path, Path]:
    """(task file, run directory) of the cheap cart-pole of test_learn (``_cheap_task()``, two
    searches) trained once for the whole session, not evaluated, without its lock file.

    Read-only: test_learn, test_integrity, test_curve, test_animate and test_cli_arguments each
    work on a copy of it (``shutil.copytree``), evaluated as each needs. Training is
    deterministic, so the copy is the run each of them used to train for itself."""
    from test_learn import _cheap_task

    from pilco_cli.cli import main

    base = tmp_path_factory.mktemp("cheap-trained")
    task = _cheap_task(base / "task.yaml")
    assert main(["train", str(task), "--run-dir", str(base / "run")]) == 0
    (base / "run" / "run.lock").unlink(missing_ok=True)
    return task, base / "run"
