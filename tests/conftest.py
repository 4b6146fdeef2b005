"""Test configuration: one BLAS thread per process, as the CLI sets it (see pilco_cli/cli.py), and
a compilation cache of the test runs' own (inherited by subprocesses and Ray workers), not the
user's."""

import os
import tempfile

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault(
    "PILCO_JAX_CACHE", os.path.join(tempfile.gettempdir(), "pilco-tests-jax-cache")
)
