"""Speed of the policy-search objective: value and gradient of (3.25) in the cart-pole setting
(5 augmented state inputs + 1 action, 4 GP targets, RBF policy, saturating cost), for several
training-set sizes n, on one CPU or several.

    python benchmarks/bench_propagate.py --basis-functions 10 --horizon 40 --n 100 250 400
    python benchmarks/bench_propagate.py --basis-functions 100 --horizon 63 --cpus 2 --json

The settings of the side-by-side comparison with the reference implementation (issue 33):
10 basis functions with H = 40, and 100 basis functions with H = 63. Each size is compiled once
(the first call, reported apart) and then timed over ``--repeats`` calls; the median is the
figure. ``--cpus N`` pins the process to N CPUs before JAX starts (XLA sizes its thread pool by
them), with one BLAS thread. ``--json`` prints one JSON object per size (keys ``n``,
``basis_functions``, ``horizon``, ``median_s``, and more) instead of the table. The machine's
load average is printed with the results: compare figures only from one run. ``cpu_median_s``
is the median CPU time of the process per call (all its threads), less sensitive to other
processes on a shared core than the wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--basis-functions", type=int, default=100)
    parser.add_argument("--horizon", type=int, default=63, help="prediction steps")
    parser.add_argument("--n", type=int, nargs="+", default=[100, 250, 400], help="GP sizes")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--cpus", type=int, default=None, help="pin to this many CPUs")
    parser.add_argument("--json", action="store_true", help="one JSON object per size")
    return parser.parse_args(argv)


def pin(cpus: int | None) -> list[int]:
    """Restrict this process to the first ``cpus`` CPUs it may use (all if None)."""
    available = sorted(os.sched_getaffinity(0))
    chosen = available if cpus is None else available[: max(1, cpus)]
    os.sched_setaffinity(0, chosen)
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    return chosen


def dynamics_model(n: int, rng):
    """A full GP of n points on the cart-pole's 6 inputs and 4 targets, smooth targets."""
    import numpy as np

    from pilco_cli import gp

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


def measure(basis_functions: int, horizon: int, sizes: list[int], repeats: int) -> list[dict]:
    """Median seconds of one value-and-gradient call per size (module docstring)."""

    import jax
    import numpy as np

    from pilco_cli.context import build_context
    from pilco_cli.policies import PolicyConfig, init_rbf_policy
    from pilco_cli.propagate import objective_value_and_grad
    from pilco_cli.spec import load_task

    task = Path(__file__).resolve().parents[1] / "tasks" / "cartpole.yaml"
    setup = build_context(load_task(task)).setup
    rng = np.random.default_rng(0)
    config = PolicyConfig(u_max=(10.0,))
    policy = init_rbf_policy(rng, basis_functions, np.array([0, 0, 0, 0, 1.0]), 0.1 * np.eye(5), 1)
    m0, s0 = np.zeros(4), 0.01 * np.eye(4)
    rows = []
    for n in sizes:
        model = dynamics_model(n, rng)
        began = time.perf_counter()
        value, _ = objective_value_and_grad(setup, horizon, -0.2, policy, config, model, m0, s0)
        value.block_until_ready()
        first = time.perf_counter() - began
        times, cpu_times = [], []
        for _ in range(repeats):
            began, began_cpu = time.perf_counter(), time.process_time()
            value, grad = objective_value_and_grad(
                setup, horizon, -0.2, policy, config, model, m0, s0
            )
            jax.block_until_ready((value, grad))
            times.append(time.perf_counter() - began)
            cpu_times.append(time.process_time() - began_cpu)
        rows.append(
            {
                "n": n,
                "padded": int(model.inputs.shape[0]),
                "basis_functions": basis_functions,
                "horizon": horizon,
                "median_s": float(np.median(times)),
                "min_s": float(min(times)),
                "cpu_median_s": float(np.median(cpu_times)),
                "first_call_s": first,
                "value": float(value),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> None:
    args = parse_arguments(argv)
    cpus = pin(args.cpus)
    from pilco_cli._jax import device_description

    rows = measure(args.basis_functions, args.horizon, args.n, args.repeats)
    machine = {
        "cpus": len(cpus),
        "load_average": os.getloadavg()[0],
        "device": device_description(),
        "processor": platform.processor() or platform.machine(),
    }
    if args.json:
        for row in rows:
            print(json.dumps({**row, **machine}))
        return
    print(
        f"# objective value and gradient: {args.basis_functions} basis functions, H = "
        f"{args.horizon}; {machine['cpus']} CPU(s) of {os.cpu_count()}, device "
        f"{machine['device']}, load average {machine['load_average']:.2f}; median of "
        f"{args.repeats} calls after the compiling one"
    )
    print("| n | padded | median (s) | fastest (s) | first call (s) |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['n']} | {r['padded']} | {r['median_s']:.3f} | {r['min_s']:.3f} | "
            f"{r['first_call_s']:.1f} |"
        )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
