"""Why PEGASUS learns slowly: its policy search and moment matching's on the same model and from
the same start (issue 34, item 6).

    python benchmarks/pegasus_landscape.py RUN_DIR [--searches 1 3 5] [--scenarios 10 100]
        [--rollouts 200] [--iterations N] [--json]

RUN_DIR is a run that learned with moment matching (its models know the swing-up region). For
each stored search j >= 1 (its model, horizon T_j and p(x_0)), from its warm start (the policy of
search j - 1):

- **Landscape.** At the warm start, the value and the norm of the gradient of the moment-matched
  objective (3.25) and of PEGASUS's V_S (Algorithm 4, S scenarios drawn as the run's search j
  would draw them); and V_S at 9 points along the straight line from the warm start to the
  stored policy of search j (the moment-matched search's result), with its largest jump between
  neighbours: a smooth objective changes little between neighbours, a rough one jumps.
- **Search.** One L-BFGS-B search of each objective from the warm start, no restarts, the task's
  ``optimizer.policy_iterations`` (or ``--iterations``): its objective, evaluations, and the
  found policy's empirical V over T_j (``--rollouts`` rollouts on the system, the same seed for
  every policy) beside the moment-matched prediction of it.

A PEGASUS search that ends higher on the system than the moment-matched one from the same start
on the same model says the slowness lies in the objective (how it sees the policy), not in the
data the run collected. No random draw beyond the run's recorded streams and the fixed seed of
the test rollouts.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

LINE_POINTS = 9


def compare_at_search(context, record, warm, *, counts, iterations: int, empirical_v) -> dict:
    """Both objectives at the warm start ``warm`` of the stored search ``record``, the PEGASUS
    line to its policy, and one search of each from ``warm`` (module docstring)."""
    from jax.flatten_util import ravel_pytree

    from pilco_cli._jax import jnp
    from pilco_cli.learn.loop import search_scenarios
    from pilco_cli.learn.policy_search import search_policy
    from pilco_cli.pegasus import Scenarios, pegasus_value_and_grad, target_noise_variance
    from pilco_cli.propagate import objective_value_and_grad

    j = int(record.summary.search)
    exploration = float(context.task.cost.exploration)
    began = time.perf_counter()
    horizon, spread = int(record.summary.horizon), bool(record.summary.spread)
    model = record.model.build()
    dynamics, noise = context.propagation_model(model)
    noise_j = None if noise is None else jnp.asarray(noise, dtype=jnp.float64)
    means, covs = context.search_start_components(spread)
    warm_flat, unravel = ravel_pytree(warm)
    target_flat = ravel_pytree(record.policy)[0]

    def moment_matched(flat):
        results = [
            objective_value_and_grad(
                context.setup,
                horizon,
                exploration,
                unravel(flat),
                context.policy_config,
                dynamics,
                jnp.asarray(mean),
                jnp.asarray(cov),
                noise_j,
            )
            for mean, cov in zip(means, covs, strict=True)
        ]
        grad = np.mean([np.asarray(ravel_pytree(g)[0]) for _, g in results], axis=0)
        return float(np.mean([float(v) for v, _ in results])), float(np.linalg.norm(grad))

    def predicted_v(policy):
        prediction = context.predict(horizon, policy, dynamics, noise)
        return float(np.sum(prediction.cost_mean))

    def searched(scenarios=None, noise_variance=None):
        result = search_policy(
            context.setup,
            horizon,
            exploration,
            warm,
            context.policy_config,
            dynamics,
            means,
            covs,
            max_iterations=iterations,
            measurement_var=noise,
            scenarios=scenarios,
            noise_variance=noise_variance,
        )
        return {
            "objective": float(result.objective),
            "evaluations": int(result.evaluations),
            "V_predicted": predicted_v(result.policy),
            "V_empirical": empirical_v(result.policy, horizon),
        }

    value, grad_norm = moment_matched(warm_flat)
    rows = [{"objective": "moment matching", "warm_value": value, "warm_grad_norm": grad_norm}]
    rows[0]["search"] = searched()
    for count in counts:
        scenarios = search_scenarios(context, j, horizon, spread, count)
        fixed = Scenarios(*(jnp.asarray(d, dtype=jnp.float64) for d in scenarios))
        target_noise = target_noise_variance(model)

        def pegasus(flat, fixed=fixed, target_noise=target_noise):
            v, g = pegasus_value_and_grad(
                context.setup,
                unravel(flat),
                context.policy_config,
                dynamics,
                jnp.asarray(target_noise),
                fixed,
                noise_j,
            )
            return float(v), float(np.linalg.norm(np.asarray(ravel_pytree(g)[0])))

        value, grad_norm = pegasus(warm_flat)
        line = [value] + [
            pegasus(warm_flat + alpha * (target_flat - warm_flat))[0]
            for alpha in np.linspace(0.0, 1.0, LINE_POINTS)[1:]
        ]
        rows.append(
            {
                "objective": f"PEGASUS S={count}",
                "warm_value": value,
                "warm_grad_norm": grad_norm,
                "line": line,
                "largest_jump": float(np.max(np.abs(np.diff(line)))),
                "search": searched(scenarios, target_noise),
            }
        )
    report = {
        "search": j,
        "horizon": horizon,
        "n": int(record.summary.n),
        "rows": rows,
        "seconds": time.perf_counter() - began,
    }
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--searches", type=int, nargs="*", default=None)
    parser.add_argument("--scenarios", type=int, nargs="+", default=[10, 100])
    parser.add_argument("--rollouts", type=int, default=200)
    parser.add_argument("--iterations", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0, help="seed of the test rollouts")
    parser.add_argument("--json", action="store_true", help="one JSON object per search")
    args = parser.parse_args()
    if args.rollouts < 1 or min(args.scenarios) < 1:
        parser.error("--rollouts and --scenarios must be at least 1")

    from pilco_cli.context import run_context
    from pilco_cli.interaction import incurred_distance_and_cost, interact, policy_controller
    from pilco_cli.store import RunDirectory

    with RunDirectory.open(args.run_dir) as run:
        context = run_context(run)
        records = run.searches()
    task = context.task
    stored = {int(r.summary.search): r for r in records}
    indices = [j for j in stored if j >= 1] if args.searches is None else args.searches
    unknown = sorted(j for j in indices if j not in stored or j - 1 not in stored)
    if unknown:
        parser.error(f"--searches: {unknown} are not stored searches with a stored predecessor")
    iterations = args.iterations or task.optimizer.policy_iterations

    def empirical_v(policy, horizon: int) -> float:
        result = interact(
            context,
            policy_controller(context, policy),
            horizon,
            np.random.default_rng(args.seed),
            args.rollouts,
        )
        return float(incurred_distance_and_cost(context, result)[1].sum(1).mean())

    if not args.json:
        print(
            "search | T | objective | at warm start: value, |grad| | V_S along the line: "
            "largest jump | search: objective (evaluations) | V pred (MM) | V emp"
        )
    for j in indices:
        report = compare_at_search(
            context,
            stored[j],
            stored[j - 1].policy,
            counts=args.scenarios,
            iterations=iterations,
            empirical_v=empirical_v,
        )
        rows = report["rows"]
        if args.json:
            print(json.dumps(report), flush=True)
            continue
        for row in rows:
            s = row["search"]
            jump = f"{row['largest_jump']:.2f}" if "largest_jump" in row else "-"
            print(
                f"{j} | {report['horizon']} | {row['objective']} | {row['warm_value']:.2f}, "
                f"{row['warm_grad_norm']:.2e} | {jump} | {s['objective']:.2f} "
                f"({s['evaluations']}) | {s['V_predicted']:.2f} | {s['V_empirical']:.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
