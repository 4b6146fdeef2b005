"""Learning benchmark: a sweep of a task over seeds, its report committed under benchmarks/results/.

    python benchmarks/bench_learning.py tasks/cartpole.yaml --seeds 0-9
    python benchmarks/bench_learning.py tasks/pendubot.yaml --seeds 0-4 --name pendubot-m500 \
        --set model.sparse.inducing_points=500

A thin layer over the command line, so that a benchmark is exactly what a user's sweep is:

1. `pilco sweep TASK --seeds ... [--set ...] [--grid ...] --out benchmarks/scratch/sweeps/NAME`
   (git-ignored run directories; the same command again resumes an unfinished sweep). With
   `--keep-runs` the sweep lives in `benchmarks/results/NAME/sweep/` instead, to be committed
   with the results (its status files, stop file and locks are git-ignored): a sweep that
   outlasts a working session is resumed from a fresh clone by the same command;
2. `pilco report` of the sweep into `benchmarks/results/NAME/`: `summary.md`, `summary.json`
   (median, interquartile range, minimum and maximum over seeds, the report's row beside ours)
   and `learning_curves.png`;
3. `pilco report --animate` of the first complete seed's run into `benchmarks/results/NAME/seed-S/`
   (the figures of Figures 3.14-3.16, the run's learning curve and an animation, for a system
   the tool can draw).

`benchmarks/notes/NAME.md`, where it exists, is appended to `summary.md`: how the settings were
chosen and what the seeds showed. NAME defaults to the task's name. Benchmarks committed before
sweeps existed (`benchmarks/results/*.md` with per-seed rows) were written by an earlier version
of this script and count searches from 1.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
SWEEPS = HERE / "scratch" / "sweeps"
NOTES = HERE / "notes"


def pilco(*arguments: str) -> int:
    """Run the command line in this interpreter, printing its output as it comes."""
    return subprocess.call([sys.executable, "-m", "pilco_cli.cli", *arguments])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", type=Path)
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--name", help="name of the sweep and of its results (default: the task's)")
    parser.add_argument("--set", action="append", default=[], dest="settings")
    parser.add_argument("--grid", action="append", default=[])
    parser.add_argument("--cpus-per-run", default="1")
    parser.add_argument(
        "--report-only", action="store_true", help="only write the report of the sweep as it is"
    )
    parser.add_argument(
        "--keep-runs",
        action="store_true",
        help="keep the sweep's run directories under benchmarks/results/NAME/sweep/ (committed: "
        "a sweep longer than a working session goes on in the next one; about 3 MB per "
        "evaluated cart-pole run, its 1000 test rollouts included) instead of the git-ignored "
        "benchmarks/scratch/sweeps/NAME/",
    )
    args = parser.parse_args()
    from pilco_cli.spec import load_task

    name = args.name or load_task(args.task).name
    sweep_dir = RESULTS / name / "sweep" if args.keep_runs else SWEEPS / name
    if not args.report_only:
        command = [
            "sweep",
            str(args.task),
            "--seeds",
            args.seeds,
            "--out",
            str(sweep_dir),
            "--cpus-per-run",
            args.cpus_per_run,
        ]
        for setting in args.settings:
            command += ["--set", setting]
        for grid in args.grid:
            command += ["--grid", grid]
        code = pilco(*command)
        if code not in (0, 1):  # 1: a run failed, reported in the manifest and the report
            sys.exit(code)
    results = RESULTS / name
    if pilco("report", str(sweep_dir), "--out", str(results)) != 0:
        sys.exit(1)
    manifest = json.loads((sweep_dir / "sweep.json").read_text())
    complete = [run for run in manifest["runs"] if run["state"] == "complete"]
    if complete:
        first = min(complete, key=lambda run: (run["variant"], run["seed"]))
        figures = results / f"{first['variant']}-seed-{first['seed']}"
        shutil.rmtree(figures, ignore_errors=True)
        run_dir = str(sweep_dir / first["directory"])
        if pilco("report", run_dir, "--animate", "--out", str(figures)) != 0:
            pilco("report", run_dir, "--out", str(figures))  # a system it cannot draw
    notes = NOTES / f"{name}.md"
    if notes.exists():
        summary = results / "summary.md"
        text = summary.read_text().rstrip() + "\n\n" + notes.read_text().rstrip() + "\n"
        summary.write_text(text)


if __name__ == "__main__":
    main()
