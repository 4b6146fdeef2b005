"""Speed of the policy-search objective with the sparse dynamics GP (issue 5).

The cart-double-pendulum setting of Table C.3: 8 augmented state inputs (x, dx, dtheta2,
dtheta3, sin and cos of both angles) + 1 action, 6 targets, an FITC sparse GP with 250 or 300
inducing inputs (Tables C.2 and C.3) or 500 (the shipped task's), an RBF policy with 200 basis
functions, horizon 99 steps (T_max = 7.425 s).
The training data are transitions of the simulated cart-double pendulum under random forces, for
several training-set sizes beyond the threshold: the objective sees only the inducing inputs, so
its cost must not depend on n.

Run:  OPENBLAS_NUM_THREADS=1 python benchmarks/bench_objective_sparse.py
      (writes benchmarks/results/objective-sparse.md and .png; check the load average first)
Target: value and gradient <= 4 s on the 2-core machine with 250-300 inducing inputs,
independent of n.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

from pilco_cli import gp
from pilco_cli._jax import device_description
from pilco_cli.context import build_context
from pilco_cli.interaction import interact
from pilco_cli.learn.data import measurement_variance, training_set
from pilco_cli.propagate import objective_value_and_grad
from pilco_cli.spec import load_task

TASK = Path(__file__).resolve().parents[1] / "tasks" / "cartdouble.yaml"
RESULTS = Path(__file__).parent / "results" / "objective-sparse.md"
FIGURE = RESULTS.with_suffix(".png")
SIZES = (600, 1200, 2400)
INDUCING = (250, 300, 500)
TARGET_SECONDS = 4.0
HORIZON = 99
REPEATS = 3


def random_transitions(context, n: int, rng: np.random.Generator):
    """GP inputs and targets of rollouts of the task's system under uniform random actions."""
    task = context.task
    steps = context.steps(task.horizon.max)
    count = -(-n // steps)
    u_max = context.u_max
    actions = rng.uniform(-u_max, u_max, size=(count, steps, u_max.size))
    result = interact(context, lambda observed, t: actions[:, t], steps, rng, count)
    rollouts = [(np.asarray(result.observed[i]), actions[i]) for i in range(count)]
    inputs, targets = training_set(
        rollouts,
        context.learned_indices,
        context.angle_indices,
        context.first_order_hold,
    )
    return inputs[:n], targets[:n]


def plot_seconds(rows: list[tuple]) -> None:
    """Value-and-gradient time against n, one line per inducing-set size, with the target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    figure, axes = plt.subplots(figsize=(7.2, 4.0))
    for m in INDUCING:
        mine = [row for row in rows if row[1] == m]
        axes.plot([row[0] for row in mine], [row[4] for row in mine], "o-", label=f"M = {m}")
    axes.axhline(
        TARGET_SECONDS, color="black", linestyle="--", label="target, M = 250-300 (issue 5)"
    )
    axes.set_xscale("log")
    axes.set_xticks(SIZES, [str(n) for n in SIZES])
    axes.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    axes.set_ylim(0.0, 1.15 * max(TARGET_SECONDS, max(row[4] for row in rows)))
    axes.set_xlabel("training points n")
    axes.set_ylabel("value and gradient (s, median)")
    axes.set_title(f"Cart-double objective, FITC sparse GP, horizon {HORIZON} steps")
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.tight_layout()
    figure.savefig(FIGURE, dpi=120)
    plt.close(figure)


def main() -> None:
    context = build_context(load_task(TASK))
    setup = context.setup
    rng = np.random.default_rng(0)
    task = context.task
    policy = context.initial_policy(rng)
    rows = []
    for n in SIZES:
        inputs, targets = random_transitions(context, n, rng)
        d, e = inputs.shape[1], targets.shape[1]
        hyper = gp.GPHyperparameters(
            np.log(np.tile(inputs.std(axis=0), (e, 1))),
            np.log(targets.std(axis=0)),
            np.full(e, np.log(0.01)),
        )
        for m in INDUCING:
            inducing = inputs[rng.choice(n, m, replace=False)]
            model = gp.build_sparse_model(inputs, targets, hyper, inducing)
            dynamics = model.predictive()
            noise = measurement_variance(model, setup.propagated_dim)
            arguments = (
                setup,
                HORIZON,
                task.cost.exploration,
                policy,
                context.policy_config,
                dynamics,
                context.initial_mean,
                context.initial_cov,
                noise,
            )
            began = time.perf_counter()
            value, _ = objective_value_and_grad(*arguments)
            value.block_until_ready()
            first = time.perf_counter() - began
            times = []
            for _ in range(REPEATS):
                began = time.perf_counter()
                value, _ = objective_value_and_grad(*arguments)
                value.block_until_ready()
                times.append(time.perf_counter() - began)
            assert np.isfinite(float(value)), "objective not finite"
            rows.append((n, m, d, e, np.median(times), min(times), first))
            print(f"n={n} M={m}: median {np.median(times):.2f} s, first call {first:.1f} s")

    load = os.getloadavg()
    text = [
        "# Objective value-and-gradient speed with the sparse GP (cart-double setting)",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, JAX "
        f"device {device_description()}; load "
        f"average at the end {load[0]:.2f} (1 min), {load[1]:.2f} (5 min). FITC sparse GP on "
        f"{rows[0][2]} inputs (8 augmented state entries + 1 action) with {rows[0][3]} targets, "
        f"RBF policy with {task.policy.basis_functions} basis functions, horizon {HORIZON} steps, "
        "policy on measured states, float64, `jax.jit(jax.value_and_grad(...))`; median of "
        f"{REPEATS} calls after the first (compiling) call. Data: transitions of the simulated "
        "cart-double pendulum under uniform random forces.",
        "",
        "| n (training points) | M (inducing) | value and gradient (s, median) | fastest (s) | "
        "first call (s) |",
        "| --- | --- | --- | --- | --- |",
    ]
    text += [
        f"| {n} | {m} | {med:.2f} | {low:.2f} | {first:.1f} |"
        for n, m, _, _, med, low, first in rows
    ]
    text += [
        "",
        f"Target (issue 5): <= {TARGET_SECONDS:g} s, independent of the training-set size n, "
        "for the tables' 250-300 inducing inputs. M = 500 is the shipped task's departure (its "
        "reason is in `tasks/cartdouble.yaml`); its cost grows about as M^2 and is not bound by "
        f"the target. Figure: `{FIGURE.name}`.",
    ]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(text) + "\n")
    plot_seconds(rows)
    print(RESULTS.read_text())


if __name__ == "__main__":
    main()
