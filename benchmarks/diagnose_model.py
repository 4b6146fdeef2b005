"""Diagnostic: how well does a stored search's model predict its own policy?

    python benchmarks/diagnose_model.py RUN_DIR SEARCH [--inducing 250 500] [--rollouts 500]

For the policy and the data of one policy search (0-based index, as in ``searches/NNN``), it
compares the moment-matched long-term prediction (the one the policy search optimised) under

- the stored model (full or FITC sparse, as trained in the run),
- the full GP with the same hyperparameters on all the training data,
- FITC models with other numbers of inducing inputs (``--inducing``; fitted afresh by Algorithm 5
  and L-BFGS-B, the hyperparameters kept),

with the simulator: ``--rollouts`` rollouts of the same policy from p(x0). It prints V (the
summed expected cost), the expected cost every few steps and the state standard deviations at a
few steps. A model whose spread is far wider than the simulator's hides good policies from the
search (benchmarks/notes/pendubot-random1.md).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("search", type=int, help="0-based index of the policy search")
    parser.add_argument("--inducing", type=int, nargs="*", default=[], help="FITC sizes to fit")
    parser.add_argument("--rollouts", type=int, default=500)
    parser.add_argument("--every", type=int, default=3, help="print every k-th step")
    args = parser.parse_args()

    from pilco_cli import gp
    from pilco_cli.evaluate import incurred_distance_and_cost, run_context
    from pilco_cli.learn.data import measurement_variance
    from pilco_cli.learn.loop import interact, make_controller
    from pilco_cli.policies import policy_from_group
    from pilco_cli.store import RunDirectory

    np.set_printoptions(precision=3, suppress=True, linewidth=160)
    run = RunDirectory.open(args.run_dir)
    context = run_context(run)
    group = run.read_group(f"searches/{args.search:03d}")
    policy = policy_from_group(group["policy"])
    horizon = int(group["summary"]["horizon"])
    stored = gp.model_from_group(group["model"])
    inputs = np.asarray(group["model"]["inputs"])
    targets = np.asarray(group["model"]["targets"])
    hyperparameters = gp.hyperparameters_from_group(group["model"])
    models = {f"stored ({type(stored).__name__})": stored}
    models["full GP"] = gp.build_model(inputs, targets, hyperparameters)
    for size in args.inducing:
        began = time.perf_counter()
        models[f"FITC {size}"] = gp.fit_sparse(
            models["full GP"], size, rng=np.random.default_rng(0)
        )
        print(f"FITC {size}: fitted in {time.perf_counter() - began:.0f} s")
    steps = [t for t in (horizon // 4, horizon // 3, horizon // 2, 2 * horizon // 3) if t > 0]
    print(f"search {args.search}: n = {len(inputs)}, T = {horizon}; state std at steps {steps}")
    for name, model in models.items():
        prediction = context.predict(
            horizon,
            policy,
            model.predictive(),
            measurement_variance(model, context.setup.propagated_dim),
        )
        cost = np.asarray(prediction.cost_mean)
        std = np.sqrt(np.diagonal(np.asarray(prediction.state_cov), axis1=1, axis2=2))
        print(f"{name}: V = {cost.sum():.2f}, cost {cost[:: args.every]}")
        for t in steps:
            print(f"    std at step {t}: {std[t][: context.setup.state_dim]}")
    rng = np.random.default_rng(0)
    result = interact(context, make_controller(context, policy), horizon, rng, args.rollouts)
    learned = result.states[:, :, list(context.learned_indices)]  # NaN after an abort
    _, costs = incurred_distance_and_cost(context, result)
    print(
        f"simulator ({args.rollouts} rollouts): V = {costs.sum(1).mean():.2f}, "
        f"cost {costs.mean(0)[:: args.every]}"
    )
    for t in steps:
        print(f"    std at step {t}: {np.nanstd(learned[:, t], axis=0)}")


if __name__ == "__main__":
    main()
