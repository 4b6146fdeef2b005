"""Benchmark of the FITC sparse GP: fit_sparse time, model quality and moment-matching speed.

Run ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_sparse.py [n] [M]`` (default n = 500,
M = 250: the report's threshold and basis-function count). The data are cart-pole transitions
(D = 6 GP inputs: x, dx, dtheta, sin, cos of theta, force; E = 4 state differences) from rollouts
under smooth random forces. Check ``/proc/loadavg`` first: the figures are wall-clock times.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from pilco_cli import gp
from pilco_cli._jax import device_description, jax, jnp
from pilco_cli.gp.sparse_fit import fit_sparse
from pilco_cli.learn.data import training_set
from pilco_cli.systems import get_system, simulate

STEPS, DT = 25, 0.1


def cartpole_transitions(
    rollouts: int, seed: int, force: tuple[float, float] = (3.0, 10.0)
) -> tuple[np.ndarray, np.ndarray]:
    """GP inputs (rollouts * STEPS, 6) and targets (.., 4) of rollouts under random forces."""
    rng = np.random.default_rng(seed)
    system = get_system("cartpole")
    params = system.default_params()
    frequency = rng.uniform(0.5, 3.0, size=(rollouts, 1))
    phase = rng.uniform(0, 2 * np.pi, size=(rollouts, 1))
    amplitude = rng.uniform(*force, size=(rollouts, 1))

    def controller(observed: np.ndarray, t: int) -> np.ndarray:
        return amplitude * np.sin(frequency * t * DT + phase)

    x0 = 0.1 * rng.standard_normal((rollouts, 4))
    result = simulate(system, params, x0, controller, STEPS, DT, "zero_order", 0.01, rng)
    pairs = [(result.observed[b], result.actions[b]) for b in range(rollouts)]
    return training_set(pairs, learned_indices=range(4), angle_indices=[3], first_order_hold=False)


def best_time(function, *args, repeats: int = 10) -> float:
    jax.block_until_ready(function(*args))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function(*args))
        best = min(best, time.perf_counter() - start)
    return best


def summary(model) -> str:
    info = model.fit_info
    return (
        f"{info['seconds']:.1f} s (swaps {info['seconds_swaps']:.1f} s, L-BFGS-B "
        f"{info['seconds_optimization']:.1f} s); NLML {info['nlml_initial']:.1f} -> "
        f"{info['nlml_after_swaps']:.1f} ({info['swaps']} swaps) -> {info['nlml']:.1f} "
        f"({info['iterations']} iterations)"
    )


def main(num_points: int = 500, inducing_points: int = 250) -> None:
    """Print fit times, NLMLs, test errors and moment-matching timings, full vs sparse."""
    print(f"JAX device: {device_description()}; load average {os.getloadavg()[0]:.2f}")
    inputs, targets = cartpole_transitions(-(-num_points // STEPS), seed=0)
    test_inputs, test_targets = cartpole_transitions(8, seed=1)
    first = slice(0, num_points)

    start = time.perf_counter()
    full = gp.fit(inputs[first], targets[first], seed=0)
    print(f"full GP fit n={num_points}: {time.perf_counter() - start:.1f} s")
    model = fit_sparse(full, inducing_points, rng=np.random.default_rng(0))
    print(f"fit_sparse M={inducing_points} (with compilation): {summary(model)}")
    model = fit_sparse(full, inducing_points, rng=np.random.default_rng(0))
    print(f"fit_sparse again (compiled): {summary(model)}")
    plain = fit_sparse(full, inducing_points, rng=np.random.default_rng(0), max_swaps=0)
    print(f"fit_sparse without swaps: {summary(plain)}")

    scale = test_targets.std(0)
    for name, candidate in (("full", full), ("sparse", model), ("sparse, no swaps", plain)):
        mean, _ = candidate.predict(test_inputs)
        error = np.sqrt(np.mean((mean - test_targets) ** 2, axis=0)) / scale
        print(f"test RMSE / target std, {name}: {np.round(error, 4).tolist()}")

    mu = jnp.asarray(test_inputs[3])
    sigma = jnp.asarray(0.01 * np.diag(test_inputs.std(0) ** 2))

    def scalar(pred, mu, sigma):
        mean, covariance, input_output = gp.moment_match_core(pred, mu, sigma)
        return jnp.sum(mean) + jnp.sum(covariance) + jnp.sum(input_output)

    grad = jax.jit(jax.value_and_grad(scalar, argnums=(1, 2)))
    full_time = best_time(grad, full.predictive(), mu, sigma)
    sparse_time = best_time(grad, model.predictive(), mu, sigma)
    print(
        f"moment matching value-and-grad: full (n={num_points}) {1e3 * full_time:.1f} ms, "
        f"sparse (M={inducing_points}) {1e3 * sparse_time:.1f} ms"
    )

    # Algorithm 5's case: new experience in a region the inducing inputs do not cover yet.
    new_inputs, new_targets = cartpole_transitions(2, seed=2, force=(15.0, 25.0))
    grown_inputs = np.vstack([inputs[first], new_inputs])
    grown_targets = np.vstack([targets[first], new_targets])
    start = time.perf_counter()
    grown = gp.fit(grown_inputs, grown_targets, init=full.hyperparameters)
    print(
        f"full GP refit n={len(grown_inputs)} with strong-force data: "
        f"{time.perf_counter() - start:.1f} s"
    )
    for swaps in (20, 0):
        warm = fit_sparse(
            grown,
            inducing_points,
            rng=np.random.default_rng(1),
            init_inducing=model.inducing_inputs,
            max_swaps=swaps,
        )
        print(f"fit_sparse warm start, max_swaps={swaps}: {summary(warm)}")
        mean, _ = warm.predict(new_inputs)
        error = np.sqrt(np.mean((mean - grown.predict(new_inputs)[0]) ** 2, axis=0)) / scale
        print(f"  RMSE / target std to the full GP on the new data: {np.round(error, 4).tolist()}")


if __name__ == "__main__":
    main(*(int(argument) for argument in sys.argv[1:]))
