"""Robustness of learned policies to model mismatch (issue 32: the cart-pole's pendulum mass and
length changed by +-10 %).

    python benchmarks/robustness.py RUN_DIR [RUN_DIR ...] [--change m2=0.9,1.1 --change l=0.9,1.1]
        [--rollouts 1000] [--stopping K] [--markdown OUT.md] [--json OUT.json]

Each run's final policy (with ``--stopping K``: the policy of the search after which the stopping
rule with K successful trials stops the run, ``benchmarks/stopping_offline.py``) is tested as
``pilco evaluate RUN_DIR --system NAME=VALUE`` tests it: the run's test rollouts (same seed, same
start states) on the system with one physical parameter scaled by each factor, the others the
run's own. Nothing is stored in the runs. One line per run and change; the table ends with the
median and the worst run of each column.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def parse_change(text: str) -> tuple[str, list[float]]:
    """``m2=0.9,1.1`` as (name, factors)."""
    name, _, factors = text.partition("=")
    return name.strip(), [float(factor) for factor in factors.split(",")]


def tested_search(run_dir: Path, stopping: int | None) -> int | None:
    """The search whose policy is tested: the last one (None), or the stopping rule's."""
    if stopping is None:
        return None
    from stopping_offline import stop_figures

    figures = stop_figures(run_dir, [stopping])[0]
    stop = figures["stops_after_search"]
    return figures["searches"] - 1 if stop is None else stop


def robustness(
    run_dir: Path, changes: list[tuple[str, list[float]]], rollouts: int, stopping: int | None
) -> dict:
    """Success and failure of one run's tested policy on its own system and on each change."""
    from pilco_cli.context import run_context
    from pilco_cli.evaluate import evaluate_run
    from pilco_cli.store import RunDirectory

    search = tested_search(run_dir, stopping)
    with RunDirectory.open(run_dir) as run:
        own = run_context(run).task.system.parameter_values()
        variants = {"own": {}}
        for name, factors in changes:
            for factor in factors:
                variants[f"{name} x{factor:g}"] = {name: float(own[name]) * factor}
        results = {}
        for label, change in variants.items():
            record = evaluate_run(run, rollouts=rollouts, search=search, system_changes=change)
            summary = record.summary
            results[label] = {
                "system_changes": change,
                "success_rate": summary["success_rate"],
                "failure_rate": summary["failure_rate"],
                "V_empirical": summary["V_empirical"],
            }
            print(
                f"{run_dir}  search {summary['search']}  {label:>9}: success "
                f"{100 * summary['success_rate']:5.1f} %  failure "
                f"{100 * summary['failure_rate']:5.1f} %",
                flush=True,
            )
    return {"run": str(run_dir), "search": summary["search"], "variants": results}


def markdown(rows: list[dict], rollouts: int, stopping: int | None) -> str:
    """The table of success rates (%), one row per run, one column per variant, then median
    and worst."""
    labels = list(rows[0]["variants"])
    tested = "final policy" if stopping is None else f"policy where the rule k = {stopping} stops"
    lines = [
        f"Success (%) of each run's {tested} on {rollouts} test rollouts, on its own system and "
        "with one physical parameter scaled (`benchmarks/robustness.py`).",
        "",
        "| run | search | " + " | ".join(labels) + " |",
        "| --- | --- | " + " | ".join("---" for _ in labels) + " |",
    ]
    columns = {label: [] for label in labels}
    for row in rows:
        cells = []
        for label in labels:
            success = 100 * row["variants"][label]["success_rate"]
            columns[label].append(success)
            cells.append(f"{success:.1f}")
        lines.append(f"| {Path(row['run']).name} | {row['search']} | " + " | ".join(cells) + " |")
    for what, pick in (("median", statistics.median), ("worst", min)):
        cells = [f"{pick(columns[label]):.1f}" for label in labels]
        lines.append(f"| {what} | | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--change", action="append", type=parse_change)
    parser.add_argument("--rollouts", type=int, default=1000)
    parser.add_argument("--stopping", type=int, default=None)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    changes = args.change or [("m2", [0.9, 1.1]), ("l", [0.9, 1.1])]
    rows = [robustness(run, changes, args.rollouts, args.stopping) for run in args.runs]
    table = markdown(rows, args.rollouts, args.stopping)
    print(table)
    if args.markdown:
        args.markdown.write_text(table)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
