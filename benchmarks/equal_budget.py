"""Variants of a sweep compared at equal training time: each run's success after a given budget of
computation (issue 34, item 6: PEGASUS against moment matching).

    python benchmarks/equal_budget.py SWEEP_DIR [--budget 400 2250] [--json]

Without ``--budget`` the budgets are each variant's median total training time. For every
complete run with a learning curve (``pilco evaluate --all-searches``, as ``pilco sweep`` stores
it) and every budget B: the success rate of the policy of its last search whose cumulative
training time (GP fits, policy searches and predictions, as the run recorded them: the measure of
the sweep report's "95 % success after training") is at most B; "-" where its first search alone
took longer. Training times are each run's own clock, so they carry the load of the machine the
run ran on; the note that cites this table states that load.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def success_within(curve, training_s: np.ndarray, budget: float) -> float | None:
    """Success rate of the last curve entry whose training time is at most ``budget``."""
    within = np.flatnonzero(np.asarray(training_s) <= budget)
    return None if within.size == 0 else float(curve.success_rate[within[-1]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path)
    parser.add_argument("--budget", type=float, nargs="+", default=None, metavar="SECONDS")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    from pilco_cli.sweep.manifest import read_manifest
    from pilco_cli.sweep.summary import collect_runs

    runs = [r for r in collect_runs(args.sweep_dir, read_manifest(args.sweep_dir)) if r["curve"]]
    if not runs:
        parser.error(f"{args.sweep_dir}: no complete run with a learning curve")
    variants = sorted({r["variant"] for r in runs})
    budgets = args.budget
    if budgets is None:
        budgets = [
            float(np.median([r["training_s"][-1] for r in runs if r["variant"] == v]))
            for v in variants
        ]
    rows = [
        {
            "variant": r["variant"],
            "seed": r["seed"],
            "total_training_s": float(r["training_s"][-1]),
            "success_within": [success_within(r["curve"], r["training_s"], b) for b in budgets],
        }
        for r in sorted(runs, key=lambda r: (r["variant"], r["seed"]))
    ]
    if args.json:
        print(json.dumps({"budgets_s": budgets, "runs": rows}))
        return
    print(
        "| variant | seed | total training (s) | "
        + " | ".join(f"success within {b:.0f} s" for b in budgets)
        + " |"
    )
    print("| --- | --- | --- | " + " | ".join("---" for _ in budgets) + " |")
    for row in rows:
        cells = ["-" if s is None else f"{100 * s:.1f} %" for s in row["success_within"]]
        print(
            f"| {row['variant']} | {row['seed']} | {row['total_training_s']:.0f} | "
            + " | ".join(cells)
            + " |"
        )


if __name__ == "__main__":
    main()
