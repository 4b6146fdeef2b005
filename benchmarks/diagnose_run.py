"""Diagnostic over every search of a run: is the model wrong, or is the optimiser stuck? (issue 32)

    python benchmarks/diagnose_run.py RUN_DIR [--rollouts 200] [--restarts 2] [--iterations N]
        [--rich-data 300] [--warm-exploration B] [--donor OTHER_RUN] [--searches 0 3 7] [--json]

For each stored policy search j (its policy, model and horizon T_j):

- **Model.** The moment-matched prediction the search optimised against ``--rollouts`` rollouts
  of the same policy on the system from p(x_0), over T_j: predicted and empirical V, the largest
  gap between the predicted and the empirical expected cost at one step, and KL(empirical ||
  predicted) of the learned state at T_j (the rollouts' states summarised by a Gaussian). A model
  that is right about its own policy predicts V and the final state distribution.
- **Optimiser.** With ``--restarts`` R > 0: the same search (``--iterations``, default the
  task's ``optimizer.policy_iterations``) from R fresh initial policies of the task's
  distribution, on the same model. A fresh start that ends with a lower objective than the
  stored search found a better optimum the search missed (the optimiser was stuck); its
  empirical V says whether the system agrees.
- **Data.** With ``--rich-data`` N > 0: a "near-true" model, the same GP (hyperparameters kept)
  on the run's data so far plus N transitions of the search's own policy on the system (the
  region the policy visits, observed as densely as the policy search could wish). The search
  repeated on it from the stored policy and the same fresh starts, the best judged on the
  system: if it gets much better than both the stored policy and the fresh starts on the stored
  model, the search was limited by what the data said about that region, not by the optimiser.
- **Exploration.** With ``--warm-exploration B``: the search j repeated from its warm start (the
  policy of search j - 1) on the same model, with the exploration weight b of eq. (3.25) set to
  B instead of the task's; its policy judged on the system. Says whether another b would have
  avoided a collapse (a search that moved from a good policy to one the model was wrong about).

- **A known better policy.** With ``--donor OTHER_RUN`` (a run of the same system and policy
  structure that learned, another seed say): every distinct policy stored in that run predicted
  on search j's model over T_j; the one with the lowest predicted V, and its empirical V. A donor
  policy that the model predicts far better than the search's own, and that the system agrees
  with, is an optimum the model admits and the search did not reach (no fresh start needed to
  find it); one the model predicts worse although it is better on the system says the model
  does not yet support it.

Verdict per search, from the model figures: ``model`` when the mean per-step cost gap
|V_pred - V_emp| / (T_j + 1) exceeds 0.05 or the largest gap at one step exceeds 0.2, else
``model ok``; with restarts, ``stuck`` when a fresh start's objective is lower by more than 5 % of
the stored one and its empirical V is lower too, and likewise with ``--donor`` when the donor's
best predicted V is lower by that share and its empirical V is lower too. The KL is reported
beside, not judged: a few rollouts that fail (a start in the tails of p(x_0)) make the empirical
covariance, and so the KL, large while V and the cost of every step agree (cart-pole: KL 7201
with V 14.6 against 14.8).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

COST_GAP = 0.05  # mean per-step |predicted - empirical| cost above which the model is wrong
STEP_GAP = 0.2  # largest |predicted - empirical| expected cost at one step: the model is wrong
BETTER = 0.05  # a fresh start's objective lower by this share of the stored one: stuck


def gaussian_kl(mean_p, cov_p, mean_q, cov_q, jitter: float = 1e-9) -> float:
    """KL(N(mean_p, cov_p) || N(mean_q, cov_q)) in nats."""
    d = len(mean_p)
    cov_p = cov_p + jitter * np.eye(d)
    cov_q = cov_q + jitter * np.eye(d)
    solved = np.linalg.solve(cov_q, cov_p)
    diff = mean_q - mean_p
    logdet_p = np.linalg.slogdet(cov_p)[1]
    logdet_q = np.linalg.slogdet(cov_q)[1]
    return 0.5 * float(
        np.trace(solved) + diff @ np.linalg.solve(cov_q, diff) - d + logdet_q - logdet_p
    )


def _donor_policies(donor_dir: str, context, parser) -> list[tuple[int, object]]:
    """The distinct policies stored in the run ``donor_dir`` as (search, policy), refused (one
    line) unless its task has the same system and policy structure as ``context``'s."""
    from jax.flatten_util import ravel_pytree

    from pilco_cli.context import run_context
    from pilco_cli.store import RunDirectory

    with RunDirectory.open(donor_dir) as donor:
        donor_context = run_context(donor)
        records = donor.searches()
    ours, theirs = context.task, donor_context.task
    if ours.system != theirs.system or ours.policy != theirs.policy:
        parser.error(f"--donor {donor_dir}: its task's system or policy differs from the run's")
    distinct: list[tuple[int, object]] = []
    seen: list[np.ndarray] = []
    for record in records:
        flat = np.asarray(ravel_pytree(record.policy)[0])
        if not any(flat.shape == other.shape and np.array_equal(flat, other) for other in seen):
            seen.append(flat)
            distinct.append((int(record.summary.search), record.policy))
    return distinct


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--rollouts", type=int, default=200)
    parser.add_argument("--restarts", type=int, default=0)
    parser.add_argument("--iterations", type=int, default=None)
    parser.add_argument("--rich-data", type=int, default=0, help="transitions added (0: none)")
    parser.add_argument("--warm-exploration", type=float, default=None, metavar="B")
    parser.add_argument("--donor", default=None, metavar="OTHER_RUN")
    parser.add_argument("--searches", type=int, nargs="*", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="one JSON object per search")
    args = parser.parse_args()
    if args.rollouts < 2:
        parser.error("--rollouts must be at least 2")
    if args.restarts < 0 or args.rich_data < 0:
        parser.error("--restarts and --rich-data must be at least 0")

    from pilco_cli import gp
    from pilco_cli.context import run_context
    from pilco_cli.interaction import incurred_distance_and_cost, interact, policy_controller
    from pilco_cli.learn.data import training_set
    from pilco_cli.learn.policy_search import search_policy
    from pilco_cli.store import RunDirectory

    with RunDirectory.open(args.run_dir) as run:
        context = run_context(run)
        records = run.searches()
        rollouts = run.rollouts()
    indices = [r.summary.search for r in records] if args.searches is None else args.searches
    unknown = sorted(set(indices) - {int(r.summary.search) for r in records})
    if unknown:
        parser.error(f"--searches: {unknown} are not stored searches of the run")
    iterations = args.iterations or context.task.optimizer.policy_iterations
    learned = list(context.learned_indices)
    exploration = float(context.task.cost.exploration)
    warm_b = args.warm_exploration
    policies = {int(r.summary.search): r.policy for r in records}
    donor_policies = [] if args.donor is None else _donor_policies(args.donor, context, parser)

    def on_system(policy, horizon: int, seed: int):
        result = interact(
            context,
            policy_controller(context, policy),
            horizon,
            np.random.default_rng(seed),
            args.rollouts,
        )
        _, cost = incurred_distance_and_cost(context, result)
        return result, cost

    def search(policy, horizon: int, dynamics, noise, spread: bool, exploration=exploration):
        start_means, start_covs = context.search_start_components(spread)
        return search_policy(
            context.setup,
            horizon,
            exploration,
            policy,
            context.policy_config,
            dynamics,
            start_means,
            start_covs,
            max_iterations=iterations,
            measurement_var=noise,
        )

    if not args.json:
        print(
            "search | n | T | V pred | V emp | max step gap | KL_T | verdict"
            + (" | best fresh objective (stored) | its V emp" if args.restarts else "")
            + (" | rich-data V emp" if args.rich_data else "")
            + (f" | warm b = {args.warm_exploration:g}: V emp" if warm_b is not None else "")
            + (" | donor's best V pred (its search) | its V emp" if donor_policies else "")
        )
    for record in (r for r in records if int(r.summary.search) in indices):
        j, began = int(record.summary.search), time.perf_counter()
        horizon = int(record.summary.horizon)
        spread = bool(record.summary.spread)
        model = record.model.build()
        dynamics, noise = context.propagation_model(model)
        prediction = context.predict(horizon, record.policy, dynamics, noise)
        predicted_cost = np.asarray(prediction.cost_mean)
        result, cost = on_system(record.policy, horizon, args.seed)
        final = np.asarray(result.states)[:, horizon, learned]
        final = final[np.all(np.isfinite(final), axis=1)]  # aborted rollouts have no final state
        dim = len(learned)
        kl = (
            math.nan
            if len(final) <= dim
            else gaussian_kl(
                final.mean(0),
                np.cov(final, rowvar=False),
                np.asarray(prediction.state_mean)[horizon, :dim],
                np.asarray(prediction.state_cov)[horizon, :dim, :dim],
            )
        )
        row = {
            "search": j,
            "n": int(record.summary.n),
            "horizon": horizon,
            "V_predicted": float(predicted_cost.sum()),
            "V_empirical": float(cost.sum(1).mean()),
            "max_step_gap": float(np.max(np.abs(predicted_cost - cost.mean(0)))),
            "final_kl": kl,
        }
        gap = abs(row["V_predicted"] - row["V_empirical"]) / (horizon + 1)
        wrong = gap > COST_GAP or row["max_step_gap"] > STEP_GAP
        verdict = "model" if wrong else "model ok"
        rng = np.random.default_rng([args.seed, j])  # the same fresh starts, whatever --searches
        starts = [context.initial_policy(rng) for _ in range(args.restarts)]
        if args.restarts:
            fresh = [search(start, horizon, dynamics, noise, spread) for start in starts]
            best = min(fresh, key=lambda r: r.objective)
            _, best_cost = on_system(best.policy, horizon, args.seed)
            stored = float(record.summary.objective)
            row.update(
                stored_objective=stored,
                best_fresh_objective=float(best.objective),
                best_fresh_V_empirical=float(best_cost.sum(1).mean()),
            )
            if best.objective < stored - BETTER * abs(stored) and (
                row["best_fresh_V_empirical"] < row["V_empirical"]
            ):
                verdict += ", stuck"
        if args.rich_data:
            before = [r for r in rollouts if r.kind == "random" or r.policy_search < j]
            extra_runs = -(-args.rich_data // horizon)
            extra, _ = on_system(record.policy, horizon, args.seed + 1)
            pairs = [(r.observed, r.actions) for r in before]
            for k in range(min(extra_runs, args.rollouts)):
                steps = int(extra.length[k])
                pairs.append((extra.observed[k, : steps + 1], extra.actions[k, :steps]))
            inputs, targets = training_set(
                pairs, context.learned_indices, context.angle_indices, context.first_order_hold
            )
            rich = gp.build_model(inputs, targets, record.model.hyperparameters)
            rich_model = context.propagation_model(rich)
            rich_result = min(
                (search(start, horizon, *rich_model, spread) for start in [record.policy, *starts]),
                key=lambda r: r.objective,
            )
            _, rich_cost = on_system(rich_result.policy, horizon, args.seed)
            row.update(rich_n=len(inputs), rich_V_empirical=float(rich_cost.sum(1).mean()))
        if donor_policies:
            donor_V = [
                float(np.sum(context.predict(horizon, policy, dynamics, noise).cost_mean))
                for _, policy in donor_policies
            ]
            best_index = int(np.argmin(donor_V))
            donor_search, donor_policy = donor_policies[best_index]
            _, donor_cost = on_system(donor_policy, horizon, args.seed)
            row.update(
                donor_search=donor_search,
                donor_V_predicted=donor_V[best_index],
                donor_V_empirical=float(donor_cost.sum(1).mean()),
            )
            own = row["V_predicted"]
            if row["donor_V_predicted"] < own - BETTER * abs(own) and (
                row["donor_V_empirical"] < row["V_empirical"]
            ):
                verdict += ", stuck (donor)"
        if warm_b is not None and j - 1 in policies:
            warm = search(policies[j - 1], horizon, dynamics, noise, spread, exploration=warm_b)
            _, warm_cost = on_system(warm.policy, horizon, args.seed)
            row.update(
                warm_exploration=warm_b,
                warm_objective=float(warm.objective),
                warm_V_empirical=float(warm_cost.sum(1).mean()),
            )
        row["verdict"], row["seconds"] = verdict, time.perf_counter() - began
        if args.json:
            print(json.dumps(row), flush=True)
            continue
        line = (
            f"{j} | {row['n']} | {horizon} | {row['V_predicted']:.2f} | "
            f"{row['V_empirical']:.2f} | {row['max_step_gap']:.3f} | {kl:.2f} | {verdict}"
        )
        if args.restarts:
            line += (
                f" | {row['best_fresh_objective']:.3f} ({row['stored_objective']:.3f}) | "
                f"{row['best_fresh_V_empirical']:.2f}"
            )
        if args.rich_data:
            line += f" | {row['rich_V_empirical']:.2f} (n {row['rich_n']})"
        if warm_b is not None:
            line += f" | {row.get('warm_V_empirical', math.nan):.2f}"
        if donor_policies:
            line += (
                f" | {row['donor_V_predicted']:.2f} (search {row['donor_search']}) | "
                f"{row['donor_V_empirical']:.2f}"
            )
        print(line, flush=True)


if __name__ == "__main__":
    main()
