"""The persistent compilation cache (pilco_cli/_jax.py): where it lives, how it is pruned, and
that a program loaded from it computes exactly what a freshly compiled one does."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from pilco_cli._jax import compilation_cache_dir, prune_cache

ROOT = Path(__file__).resolve().parents[1]

# A moment-matching objective and its gradient, compiled (or loaded) in a fresh process.
PROGRAM = """
import numpy as np
from pilco_cli._jax import jax, jnp
from pilco_cli.gp.moments import moment_match_core
from pilco_cli.gp.model import PredictiveGP
rng = np.random.default_rng(0)
m, d, e = 40, 3, 2
pred = PredictiveGP(
    inputs=jnp.asarray(rng.normal(size=(m, d))), beta=jnp.asarray(rng.normal(size=(e, m))),
    inv_gram=jnp.asarray(np.stack([np.eye(m) * 0.1] * e)),
    log_lengthscales=jnp.zeros((e, d)), log_signal_std=jnp.zeros(e),
)
def value(mu):
    mean, cov, _ = moment_match_core(pred, mu, 0.1 * jnp.eye(d))
    return jnp.sum(mean) + jnp.sum(cov)
v, g = jax.jit(jax.value_and_grad(value))(jnp.full(d, 0.2))
hexed = [np.asarray(a).tobytes().hex() for a in (v, g)]
print(*hexed, jax.config.jax_compilation_cache_dir)
"""


def _run(cache: str) -> tuple[str, str, str]:
    environment = {**os.environ, "PYTHONPATH": str(ROOT), "PILCO_JAX_CACHE": cache}
    environment["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"  # however fast the compiler
    environment.pop("JAX_COMPILATION_CACHE_DIR", None)
    out = subprocess.run(
        [sys.executable, "-c", PROGRAM], env=environment, capture_output=True, text=True, check=True
    ).stdout.split()
    return out[0], out[1], out[2]


def test_the_cache_directory_follows_the_environment(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setenv("PILCO_JAX_CACHE", str(tmp_path / "c"))
    assert compilation_cache_dir() == tmp_path / "c"
    monkeypatch.setenv("PILCO_JAX_CACHE", "off")
    assert compilation_cache_dir() is None
    monkeypatch.delenv("PILCO_JAX_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compilation_cache_dir() == tmp_path / "xdg" / "pilco" / "jax"


def test_pruning_removes_the_least_recently_used_files_down_to_half(tmp_path: Path) -> None:
    for age in range(10):
        path = tmp_path / f"entry-{age}"
        path.write_bytes(b"x" * 100)
        os.utime(path, (1_000_000 - age, 1_000_000 - age))  # entry-9 is the oldest
    prune_cache(tmp_path, limit_bytes=1000)
    assert len(list(tmp_path.iterdir())) == 10  # at the limit: nothing to do
    prune_cache(tmp_path, limit_bytes=900)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"entry-{i}" for i in range(4)]


def test_a_program_from_the_cache_computes_what_a_compiled_one_does(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    compiled = _run("off")
    assert compiled[2] == "None"
    stored = _run(str(cache))
    assert any(cache.iterdir()) and stored[2] == str(cache)
    loaded = _run(str(cache))
    assert compiled[:2] == stored[:2] == loaded[:2]
