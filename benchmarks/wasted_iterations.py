"""How many policy-search iterations come after the objective stopped improving (issue 33, item 3).

    python benchmarks/wasted_iterations.py RUN_DIR [RUN_DIR ...] [--tolerance 1e-3]

For every stored policy search of each run it reads the optimiser's trace (the objective after
each accepted L-BFGS-B iteration of the winning start, ``searches/NNN/optimizer/objective``) and
prints: the iterations and objective evaluations the search spent, the objective at its start and
end, and the first iteration from which the objective stayed within ``--tolerance`` (relative to
the whole decrease of the search, ``start - end``) of its final value. The iterations after that
point changed the objective by less than that share of what the search achieved: they are the
candidates for an earlier stop. The last lines sum them over all searches.
"""

from __future__ import annotations

import argparse

import numpy as np


def settled_iteration(trace: np.ndarray, start: float, tolerance: float) -> int:
    """The number of iterations after which every later objective lies within ``tolerance``
    times the search's whole decrease of the final one (0: settled from the start)."""
    final = float(trace[-1]) if len(trace) else start
    decrease = max(start - final, 0.0)
    if len(trace) == 0 or decrease == 0.0:
        return 0
    away = np.abs(np.asarray(trace, dtype=float) - final) > tolerance * decrease
    later_ones_close = np.flatnonzero(away)
    return int(later_ones_close[-1]) + 1 if later_ones_close.size else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--tolerance", type=float, default=1e-3)
    args = parser.parse_args()

    from pilco_cli.store import RunDirectory

    spent = after = evaluations = 0
    print("run | search | iterations | evaluations | objective start -> end | settled after")
    for path in args.runs:
        with RunDirectory.open(path) as run:
            for index in run.search_indices():
                record = run.search(index)
                trace = np.asarray(record.optimizer.objective, dtype=float)
                summary = record.summary
                settled = settled_iteration(trace, float(summary.initial_objective), args.tolerance)
                iterations = int(summary.iterations)
                spent += iterations
                after += max(iterations - settled, 0)
                evaluations += int(summary.evaluations)
                print(
                    f"{path} | {index} | {iterations} | {int(summary.evaluations)} | "
                    f"{float(summary.initial_objective):.4f} -> {float(summary.objective):.4f} | "
                    f"{settled}"
                )
    share = after / spent if spent else 0.0
    print(f"iterations: {spent}, after the objective settled: {after} ({100 * share:.0f} %)")
    print(f"objective evaluations: {evaluations}")


if __name__ == "__main__":
    main()
