"""Benchmark of the GP layer: moment matching value-and-gradient and the ML-II fit.

Run ``python benchmarks/bench_gp.py [n] [D] [E]`` (default the cart-pole case: n = 300, D = 6,
E = 4). Check ``/proc/loadavg`` first and set ``OPENBLAS_NUM_THREADS=1`` on the 2-core machines:
JAX's CPU Cholesky goes through OpenBLAS, whose threads slow it down many times under load.
Each figure is printed twice: the best wall-clock time of many calls, and the process CPU time
per call (what one call costs in core time, which a loaded machine disturbs less).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from pilco_cli import gp
from pilco_cli._jax import device_description, jax, jnp


def _timings(function, *args, repeats: int = 100) -> tuple[float, float]:
    """Best wall-clock seconds of one call, and mean process CPU seconds per call."""
    jax.block_until_ready(function(*args))
    best = np.inf
    cpu_start = time.process_time()
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function(*args))
        best = min(best, time.perf_counter() - start)
    return best, (time.process_time() - cpu_start) / repeats


def main(num_points: int = 300, dim: int = 6, num_targets: int = 4) -> None:
    """Print timings of ``moment_match_core`` (forward, value-and-gradient) and of ``gp.fit``."""
    print(f"JAX device: {device_description()}; load average {os.getloadavg()[0]:.2f}")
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

    pred = model.predictive(pad_to=num_points)
    mu = jnp.asarray(0.3 * rng.normal(size=dim))
    factor = rng.normal(size=(dim, dim))
    sigma = jnp.asarray(0.1 * factor @ factor.T)

    def scalar(pred, mu, sigma):
        mean, covariance, input_output = gp.moment_match_core(pred, mu, sigma)
        return jnp.sum(mean) + jnp.sum(covariance) + jnp.sum(input_output)

    forward = jax.jit(gp.moment_match_core)
    grad_inputs = jax.jit(jax.value_and_grad(scalar, argnums=(1, 2)))
    grad_all = jax.jit(jax.value_and_grad(scalar, argnums=(0, 1, 2)))
    for label, function in (
        ("forward", forward),
        ("value-and-grad w.r.t. mu, Sigma", grad_inputs),
        ("value-and-grad w.r.t. mu, Sigma and all PredictiveGP fields", grad_all),
    ):
        wall, cpu = _timings(function, pred, mu, sigma)
        print(f"moment_match_core {label}: {1e3 * wall:.2f} ms wall, {1e3 * cpu:.2f} ms CPU")


if __name__ == "__main__":
    main(*(int(argument) for argument in sys.argv[1:]))
