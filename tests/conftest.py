"""Test configuration: one BLAS thread per process, as the CLI sets it (see pilco_cli/cli.py)."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
