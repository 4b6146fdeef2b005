"""Benchmark of the GP layer: moment matching value-and-gradient and the ML-II fit.

Run ``python benchmarks/bench_gp.py [n] [D] [E]`` (default the cart-pole case: n = 300, D = 6,
E = 4). Check ``/proc/loadavg`` first and set ``OPENBLAS_NUM_THREADS=1`` on the 2-core machines:
JAX's CPU Cholesky goes through OpenBLAS, whose threads slow it down many times under load.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from pilco_cli import gp
from pilco_cli._jax import jax, jnp


def _best_time(function, *args, repeats: int = 30) -> float:
    jax.block_until_ready(function(*args))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function(*args))
        best = min(best, time.perf_counter() - start)
    return best


def main(num_points: int = 300, dim: int = 6, num_targets: int = 4) -> None:
    """Print timings of ``moment_match_core`` (forward, value-and-gradient) and of ``gp.fit``."""
    rng = np.random.default_rng(0)
    inputs = rng.normal(size=(num_points, dim))
    mixing = rng.normal(size=(dim, num_targets))
    targets = np.sin(inputs @ mixing) + 0.05 * rng.normal(size=(num_points, num_targets))
    start = time.perf_counter()
    model = gp.fit(inputs, targets, seed=0)
    print(
        f"fit n={num_points} D={dim} E={num_targets}: {time.perf_counter() - start:.2f} s "
        f"(incl. compilation), iterations {model.fit_info.iterations.tolist()}"
    )
    start = time.perf_counter()
    gp.fit(inputs, targets, seed=0)
    print(f"fit again (compiled): {time.perf_counter() - start:.2f} s")

    pred = gp.predictive(model, pad_to=num_points)
    mu = jnp.asarray(0.3 * rng.normal(size=dim))
    factor = rng.normal(size=(dim, dim))
    sigma = jnp.asarray(0.1 * factor @ factor.T)

    def scalar(pred, mu, sigma):
        mean, covariance, input_output = gp.moment_match_core(pred, mu, sigma)
        return jnp.sum(mean) + jnp.sum(covariance) + jnp.sum(input_output)

    forward = jax.jit(gp.moment_match_core)
    value_and_grad = jax.jit(jax.value_and_grad(scalar, argnums=(0, 1, 2)))
    print(f"moment_match_core forward: {1e3 * _best_time(forward, pred, mu, sigma):.2f} ms")
    print(
        "moment_match_core value-and-grad (w.r.t. mu, Sigma and all PredictiveGP fields): "
        f"{1e3 * _best_time(value_and_grad, pred, mu, sigma):.2f} ms"
    )


if __name__ == "__main__":
    main(*(int(argument) for argument in sys.argv[1:]))
