"""Diagnostic: is a stored policy search short of iterations, or stuck in a local optimum?

    python benchmarks/diagnose_search.py RUN_DIR SEARCH [--iterations 300] [--restarts 2]
        [--target-scale 1] [--warm-lengthscales L1 ... LD] [--no-warm]

Under the model of one stored policy search (0-based index, as in ``searches/NNN``) it runs the
policy search again, ``--iterations`` L-BFGS-B iterations each,

- from the search's own result (the warm start the next search would get): does the objective
  keep falling, or has it settled?
- from ``--restarts`` fresh initialisations (the task's initial-policy distribution, drawn from
  ``--seed``): do they find another optimum, lower or not?

For each resulting policy it prints the objective, the predicted V and A_T (expected cost at the
horizon) and the simulator's V and lowest mean cost over ``--rollouts`` rollouts from p(x0), so a
better optimum of the model can be told from one that only the model believes in.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("search", type=int, help="0-based index of the policy search")
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--restarts", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="seed of the fresh initialisations")
    parser.add_argument("--rollouts", type=int, default=300)
    parser.add_argument(
        "--target-scale",
        type=float,
        default=1.0,
        help="multiply the fresh starts' pseudo-targets (RBF) or weights (linear) by this: more "
        "varied initial policies than footnote 20's N(0, 0.01)",
    )
    parser.add_argument(
        "--warm-lengthscales",
        type=float,
        nargs="*",
        default=None,
        help="also search from the stored policy with its length-scales replaced by these (one "
        "per policy input; 0 keeps the stored one): can a warm start that has learned to ignore "
        "an input (length-scale >> its range) use it again?",
    )
    parser.add_argument(
        "--no-warm", action="store_true", help="skip the search from the stored policy as it is"
    )
    args = parser.parse_args()
    if args.no_warm and not args.warm_lengthscales and args.restarts == 0:
        parser.error("--no-warm leaves nothing to search: add --warm-lengthscales or --restarts")

    from pilco_cli.context import run_context
    from pilco_cli.interaction import incurred_distance_and_cost, interact, policy_controller
    from pilco_cli.learn.policy_search import search_policy
    from pilco_cli.store import RunDirectory

    run = RunDirectory.open(args.run_dir)
    context = run_context(run)
    record = run.search(args.search)
    horizon = int(record.summary.horizon)
    model = record.model.build()
    dynamics, noise = context.propagation_model(model)
    start_means, start_covs = context.search_start_components(bool(record.summary.spread))
    exploration = float(context.task.cost.exploration)
    stored = float(record.summary.objective)
    print(
        f"search {args.search}: n = {len(model.inputs)}, T = {horizon}, "
        f"stored objective {stored:.3f}"
    )

    def describe(name: str, policy, objective: float, seconds: float) -> None:
        prediction = context.predict(horizon, policy, dynamics, noise)
        cost = np.asarray(prediction.cost_mean)
        result = interact(
            context,
            policy_controller(context, policy),
            horizon,
            np.random.default_rng(0),
            args.rollouts,
        )
        _, incurred = incurred_distance_and_cost(context, result)
        mean_cost = incurred.mean(0)
        print(
            f"{name}: objective {objective:.3f} ({seconds:.0f} s); predicted V {cost.sum():.2f}, "
            f"A_T {cost[-1]:.3f}, lowest {cost.min():.3f} at step {int(cost.argmin())}; "
            f"simulator V {incurred.sum(1).mean():.2f}, A_T {mean_cost[-1]:.3f}, "
            f"lowest {mean_cost.min():.3f} at step {int(mean_cost.argmin())}",
            flush=True,
        )

    starts = {"warm start": record.policy}
    if args.warm_lengthscales:
        warm = starts["warm start"]
        if not hasattr(warm, "log_lengthscales"):
            parser.error(f"--warm-lengthscales: a {type(warm).__name__} has no length-scales")
        stored_log = np.asarray(warm.log_lengthscales)
        wanted = np.asarray(args.warm_lengthscales, dtype=float)
        if wanted.shape != stored_log.shape[-1:]:
            parser.error(f"--warm-lengthscales: expected {stored_log.shape[-1]} values")
        reset = np.where(wanted > 0, np.log(np.where(wanted > 0, wanted, 1.0)), stored_log)
        starts["warm start, length-scales reset"] = warm._replace(log_lengthscales=reset)
        print(f"reset length-scales: {np.round(np.exp(reset), 2)}")
    if args.no_warm:
        del starts["warm start"]
    rng = np.random.default_rng(args.seed)
    for index in range(args.restarts):
        fresh = context.initial_policy(rng)
        if args.target_scale != 1.0:
            field = "pseudo_targets" if hasattr(fresh, "pseudo_targets") else "weights"
            fresh = fresh._replace(**{field: getattr(fresh, field) * args.target_scale})
        starts[f"fresh start {index}"] = fresh
    for name, start in starts.items():
        began = time.perf_counter()
        result = search_policy(
            context.setup,
            horizon,
            exploration,
            start,
            context.policy_config,
            dynamics,
            start_means,
            start_covs,
            max_iterations=args.iterations,
            measurement_var=noise,
        )
        trace = result.trace
        marks = [trace[min(k, len(trace) - 1)] for k in (0, 49, 149, len(trace) - 1) if len(trace)]
        print(f"{name}: from {result.initial_objective:.3f}, trace {np.round(marks, 3)}")
        describe(name, result.policy, result.objective, time.perf_counter() - began)


if __name__ == "__main__":
    main()
