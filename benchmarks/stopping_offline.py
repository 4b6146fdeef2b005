"""What the stopping rule would have saved and cost on finished runs (issue 32, item 3).

    python benchmarks/stopping_offline.py RUN_DIR [RUN_DIR ...] [--trials 1 2 3] [--json]

A run with ``stopping.successful_trials: k`` is, up to the search where the rule fires, the same
run as one without the rule: the rule reads only what the run stores, and every random draw comes
from a stream of its own step. So a finished run without the rule that was evaluated with
``--all-searches`` (every sweep run is) tells exactly what the rule would have given: the search
after whose trial it stops (:func:`pilco_cli.learn.stopping.stopping_search` on the stored
records), the interaction up to and including that trial, and the tested success of that search's
policy from the learning curve, against the same figures of the whole run.

For each run and each k it prints one line; ``--json`` prints one object per run and k.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path


def stop_figures(run_dir: Path, trials: list[int]) -> list[dict]:
    """Per k in ``trials``: where the rule with k successful trials stops the run, its total
    interaction there, and the tested success of that search and of the run's last search."""
    from pilco_cli.context import run_context
    from pilco_cli.learn.stopping import stopping_search
    from pilco_cli.spec import updated_task
    from pilco_cli.store import RunDirectory

    with RunDirectory.open(run_dir) as run:
        context = run_context(run)
        summaries, rollouts = run.search_summaries(), run.rollouts()
        experience = run.experience()
        curve = run.evaluation_curve()
    success = {}
    if curve is not None:
        success = {int(s): float(r) for s, r in zip(curve.search, curve.success_rate, strict=True)}
    last = len(summaries) - 1
    figures = []
    for k in trials:
        task = updated_task(context.task, {"stopping.successful_trials": k})
        stop = stopping_search(dataclasses.replace(context, task=task), summaries, rollouts)
        at = last if stop is None else stop
        figures.append(
            {
                "run": str(run_dir),
                "successful_trials": k,
                "stops_after_search": stop,
                "searches": len(summaries),
                "interaction_s": experience.before(at + 1),
                "total_interaction_s": experience.total,
                "success": success.get(at, math.nan),
                "final_success": success.get(last, math.nan),
            }
        )
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--trials", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if any(k < 1 for k in args.trials):
        parser.error("--trials: each k must be at least 1")
    for run_dir in args.runs:
        if not (run_dir / "run.h5").is_file():
            parser.error(f"{run_dir}: no run.h5 (pass run directories)")
    rows = [row for run_dir in args.runs for row in stop_figures(run_dir, args.trials)]
    if args.json:
        for row in rows:
            print(json.dumps(row))
        return
    print("run | k | stops after search | interaction (s) | success there | of the whole run")
    for row in rows:
        stop = "never" if row["stops_after_search"] is None else row["stops_after_search"]
        print(
            f"{row['run']} | {row['successful_trials']} | {stop} of {row['searches']} | "
            f"{row['interaction_s']:.1f} of {row['total_interaction_s']:.1f} | "
            f"{100 * row['success']:.1f} % | {100 * row['final_success']:.1f} %"
        )


if __name__ == "__main__":
    main()
