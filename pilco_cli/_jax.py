"""Import JAX configured for this package: float64 everywhere (float32 breaks the gradients), and
compiled programs kept on disk between processes.

Modules that differentiate (gp, policies, costs, propagate) import ``jax`` and ``jnp`` from here.

Every process of this tool (a training run, its resume, an evaluation, each run of a sweep)
compiles the same few programs, 4-6 s each on a 2-core machine; from JAX's persistent
compilation cache a fresh process loads one in about a second. The cache lives in
``$PILCO_JAX_CACHE`` if set (``off`` disables it), else ``$XDG_CACHE_HOME/pilco/jax`` or
``~/.cache/pilco/jax``. A loaded program is the program the compiler would build, so results do
not depend on the cache. Once the cache exceeds :data:`CACHE_LIMIT_BYTES`, the files used least
recently are removed when a process starts (docs/architecture.md, "Compilation cache").
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import jax

CACHE_LIMIT_BYTES = 2 * 1024**3
CACHE_KEPT_FRACTION = 0.5  # what a pruning leaves, of the limit


def compilation_cache_dir() -> Path | None:
    """The persistent compilation cache's directory (module docstring), or None if it is off."""
    setting = os.environ.get("PILCO_JAX_CACHE", "").strip()
    if setting.lower() in ("off", "0", "no", "false"):
        return None
    if setting:
        return Path(setting).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "pilco" / "jax"


def prune_cache(directory: Path, limit_bytes: int = CACHE_LIMIT_BYTES) -> None:
    """Remove the least recently used files of ``directory`` while it holds more than the limit
    (down to :data:`CACHE_KEPT_FRACTION` of it). Files another process removes meanwhile are
    skipped: for JAX a missing entry is a cache miss."""
    entries = []
    for path in directory.iterdir():
        try:
            info = path.stat()
        except OSError:
            continue
        if stat.S_ISREG(info.st_mode):
            entries.append((max(info.st_atime, info.st_mtime), info.st_size, path))
    total = sum(size for _, size, _ in entries)
    if total <= limit_bytes:
        return
    for _, size, path in sorted(entries, key=lambda entry: entry[0]):
        if total <= CACHE_KEPT_FRACTION * limit_bytes:
            break
        path.unlink(missing_ok=True)
        total -= size


def _configure() -> None:
    jax.config.update("jax_enable_x64", True)
    if jax.config.jax_compilation_cache_dir is not None:  # JAX_COMPILATION_CACHE_DIR decides
        return
    directory = compilation_cache_dir()
    if directory is None:
        return
    try:
        directory.mkdir(parents=True, exist_ok=True)
        prune_cache(directory)
    except OSError:  # an unwritable cache only costs compilation time
        return
    jax.config.update("jax_compilation_cache_dir", str(directory))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


_configure()

import jax.numpy as jnp  # noqa: E402


def device_description() -> str:
    """The device JAX computes on by default, e.g. ``cpu`` or ``gpu (NVIDIA H100 80GB HBM3)``:
    what a benchmark prints beside its figures (the ``[cuda]`` extra makes a GPU the default)."""
    device = jax.devices()[0]
    kind = getattr(device, "device_kind", "") or ""
    if device.platform == "cpu" or not kind:
        return device.platform
    return f"{device.platform} ({kind})"


__all__ = ["compilation_cache_dir", "device_description", "jax", "jnp", "prune_cache"]
