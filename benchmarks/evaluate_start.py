"""Test every complete run of a sweep from another start distribution (issue 34, item 2).

    python benchmarks/evaluate_start.py SWEEP_DIR --start narrow [--rollouts R] [--out FILE]

For each complete run in the sweep's manifest, ``pilco evaluate RUN --start NAME --json`` (the
final policy, R test rollouts from the stage NAME of the task's ``initial_state.continuation``;
printed, not stored, so the run's own evaluation stays). Prints, and writes to ``--out`` as
markdown, one row per run and the median and worst seed of success and failure. The
position-independent cart-pole learns on the wide p(x_0) through a narrow first stage; Table 3.4
reports its failures on the narrow start distribution too.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np


def evaluate_from(run_dir: Path, start: str, rollouts: int | None) -> dict:
    """``pilco evaluate RUN_DIR --start START --json`` of one run, as a dict."""
    command = [sys.executable, "-m", "pilco_cli.cli", "evaluate", str(run_dir), "--start", start]
    if rollouts is not None:
        command += ["--rollouts", str(rollouts)]
    done = subprocess.run([*command, "--json"], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(command)}: exit {done.returncode}\n{done.stderr.strip()}")
    return json.loads(done.stdout)


def sweep_rows(sweep_dir: Path, start: str, rollouts: int | None) -> list[dict]:
    """One row per complete run of the sweep: variant, seed and the evaluation from ``start``."""
    manifest = json.loads((sweep_dir / "sweep.json").read_text())
    rows = []
    for run in manifest["runs"]:
        if run["state"] == "complete":
            summary = evaluate_from(sweep_dir / run["directory"], start, rollouts)
            rows.append({"variant": run["variant"], "seed": run["seed"], **summary})
    return rows


def markdown(rows: list[dict], start: str) -> str:
    """The rows as a table, and per variant the median and worst seed."""
    lines = [
        f"Final policies tested from the start distribution '{start}':",
        "",
        "| variant | seed | rollouts | success | failure |",
        "| --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        success = "n/a" if row["success_rate"] is None else f"{100 * row['success_rate']:.1f} %"
        lines.append(
            f"| {row['variant']} | {row['seed']} | {row['rollouts']} | {success} | "
            f"{100 * row['failure_rate']:.1f} % |"
        )
    lines.append("")
    for variant in dict.fromkeys(row["variant"] for row in rows):
        chosen = [row for row in rows if row["variant"] == variant]
        if any(row["success_rate"] is None for row in chosen):  # no notion of success
            continue
        success = np.array([row["success_rate"] for row in chosen])
        failure = np.array([row["failure_rate"] for row in chosen])
        lines.append(
            f"- {variant}, {len(chosen)} seeds: success median {100 * np.median(success):.1f} % "
            f"(worst {100 * success.min():.1f} %), failure median "
            f"{100 * np.median(failure):.1f} % (worst {100 * failure.max():.1f} %)."
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path)
    parser.add_argument("--start", required=True, help="a stage of initial_state.continuation")
    parser.add_argument("--rollouts", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    text = markdown(sweep_rows(args.sweep, args.start, args.rollouts), args.start)
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
