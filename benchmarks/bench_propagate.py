"""Speed of the policy-search objective (issue 3): value and gradient of (3.25) in the cart-pole
setting (5 augmented state inputs + 1 action, 4 targets, RBF policy with 100 basis functions,
horizon 63 steps), for several training-set sizes; compilation time; recompilation per bucket.

Run:  python benchmarks/bench_propagate.py   (writes benchmarks/results/propagate.md)
Targets: <= 0.5 s at n = 300, <= 2 s at n = 600, compilation <= 60 s.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

from pilco_cli import gp
from pilco_cli.context import build_context
from pilco_cli.policies import PolicyConfig, init_rbf_policy
from pilco_cli.propagate import objective_value_and_grad
from pilco_cli.spec import load_task

SIZES = (100, 200, 300, 400, 500, 600)
REPEATS = 5
RESULTS = Path(__file__).parent / "results" / "propagate.md"

TASK = Path(__file__).resolve().parents[1] / "tasks" / "cartpole.yaml"


def dynamics(n: int, rng: np.random.Generator):
    inputs = rng.normal(size=(n, 6))
    targets = 0.3 * np.stack(
        [
            np.sin(inputs[:, 0] + inputs[:, 5]),
            np.cos(inputs[:, 1]),
            0.1 * inputs[:, 2],
            np.sin(inputs[:, 3]),
        ],
        axis=1,
    )
    hyper = gp.GPHyperparameters(
        np.zeros((4, 6)), np.full(4, np.log(0.3)), np.full(4, np.log(0.01))
    )
    return gp.build_model(inputs, targets, hyper).predictive()


def main() -> None:
    setup = build_context(load_task(TASK)).setup
    rng = np.random.default_rng(0)
    config = PolicyConfig(u_max=(10.0,))
    policy = init_rbf_policy(rng, 100, np.array([0, 0, 0, 0, 1.0]), 0.1 * np.eye(5), 1)
    m0, S0 = np.zeros(4), 0.01 * np.eye(4)
    lines = []
    compile_seconds = {}
    for n in SIZES:
        model = dynamics(n, rng)
        began = time.perf_counter()
        value, _ = objective_value_and_grad(setup, 63, -0.2, policy, config, model, m0, S0)
        value.block_until_ready()
        compile_seconds[n] = time.perf_counter() - began
        times = []
        for _ in range(REPEATS):
            began = time.perf_counter()
            value, _ = objective_value_and_grad(setup, 63, -0.2, policy, config, model, m0, S0)
            value.block_until_ready()
            times.append(time.perf_counter() - began)
        lines.append((n, model.inputs.shape[0], np.median(times), min(times), compile_seconds[n]))
        print(f"n={n}: median {np.median(times):.3f} s, first call {compile_seconds[n]:.1f} s")

    # Recompilation: every size inside one bucket reuses one compiled objective.
    bucket_sizes = (301, 320, 349)
    cache_before = objective_value_and_grad._cache_size()
    for n in bucket_sizes:
        model = dynamics(n, rng)
        value, _ = objective_value_and_grad(setup, 63, -0.2, policy, config, model, m0, S0)
        value.block_until_ready()
    new_compilations = objective_value_and_grad._cache_size() - cache_before

    load = os.getloadavg()
    text = [
        "# Objective value-and-gradient speed (cart-pole setting)",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"load average at the end {load[0]:.2f}. 4 GP targets on 6 inputs, RBF policy with 100 "
        "basis functions, horizon 63 steps, float64, `jax.jit(jax.value_and_grad(...))`; median of "
        f"{REPEATS} calls after the first (compiling) call.",
        "",
        "| n | padded | value and gradient (s, median) | fastest (s) | first call (s) |",
        "| --- | --- | --- | --- | --- |",
    ]
    text += [
        f"| {n} | {m} | {med:.3f} | {low:.3f} | {first:.1f} |" for n, m, med, low, first in lines
    ]
    text += [
        "",
        f"Training-set sizes {bucket_sizes} (all padded to {gp.bucket_size(bucket_sizes[0])}) "
        f"compiled the objective {new_compilations} time(s) in all.",
        "",
        "Targets (issue 3): <= 0.5 s at n = 300, <= 2 s at n = 600, compilation <= 60 s.",
    ]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(text) + "\n")
    print(RESULTS.read_text())


if __name__ == "__main__":
    main()
