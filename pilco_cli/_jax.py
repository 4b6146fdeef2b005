"""Import JAX configured for this package: float64 everywhere (float32 breaks the gradients).

Modules that differentiate (gp, policies, costs, propagate) import ``jax`` and ``jnp`` from here.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

__all__ = ["jax", "jnp"]
