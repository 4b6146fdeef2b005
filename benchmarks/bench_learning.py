"""Learning benchmark: a sweep of a task over seeds, its report committed under benchmarks/results/.

    python benchmarks/bench_learning.py tasks/cartpole.yaml --seeds 0-9
    python benchmarks/bench_learning.py tasks/pendubot.yaml --seeds 0-4 --name pendubot-m500 \
        --set model.sparse.inducing_points=500

A thin layer over the command line, so that a benchmark is exactly what a user's sweep is:

1. `pilco sweep TASK --seeds ... [--set ...] [--grid ...] --out benchmarks/scratch/sweeps/NAME`
   (git-ignored run directories; the same command again resumes an unfinished sweep, in a later
   working session too);
2. `pilco report` of the sweep into `benchmarks/results/NAME/`: `summary.md`, `summary.json`
   (median, interquartile range, minimum and maximum over seeds, the report's row beside ours)
   and `learning_curves.png`, and the sweep's manifest as `benchmarks/results/NAME/sweep/sweep.json`
   (every run's numbers and stage times);
3. `pilco report --animate` of the first complete seed's run into `benchmarks/results/NAME/seed-S/`
   (the figures of Figures 3.14-3.16, the run's learning curve and an animation, for a system
   the tool can draw).

What is committed stays small (the README, "What a benchmark commits"): run directories are
never committed after a search. With `--keep-runs` a finished sweep's run directories (no run
pending or running) are copied once into `benchmarks/results/NAME/sweep/`, without their locks
and status files; an unfinished sweep copies nothing and says so.

A sweep longer than a working session, on a machine that may not be the next session's:
`--save-progress` (after the sweep was stopped, `pkill -INT -f "cli sweep"`) copies its state as
it is, every run directory with its last complete step, into `benchmarks/results/NAME/sweep/`,
to be committed once at the session's end (a run not yet evaluated is a few hundred kB). The
same benchmark command on a fresh checkout, whose scratch directory is absent, copies that state
back and resumes it; while the sweep is unfinished the saved state stays as committed, and once
it has finished the saved state is replaced by the manifest alone (with `--keep-runs`, by the
final run directories).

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
        "--save-progress",
        action="store_true",
        help="copy a stopped sweep's state (every run directory) into "
        "benchmarks/results/NAME/sweep/ to be committed, for a later session to resume from",
    )
    parser.add_argument(
        "--keep-runs",
        action="store_true",
        help="once the sweep has finished, copy its run directories into "
        "benchmarks/results/NAME/sweep/ to be committed (about 3 MB per evaluated cart-pole "
        "run, its 1000 test rollouts included); an unfinished sweep copies nothing",
    )
    args = parser.parse_args()
    from pilco_cli.spec import load_task

    name = args.name or load_task(args.task).name
    sweep_dir = SWEEPS / name
    kept = RESULTS / name / "sweep"
    if args.save_progress:
        save_progress(sweep_dir, kept)
        return
    saved = not sweep_dir.exists() and holds_runs(kept)
    if args.report_only and not sweep_dir.exists() and (kept / "sweep.json").exists():
        sweep_dir = kept  # a sweep whose runs were committed
    elif saved:
        print(f"resuming from the state saved in {kept}")
        shutil.copytree(kept, sweep_dir)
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
    sweep_dir = settle_kept(sweep_dir, kept, args.keep_runs)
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


KEPT_IGNORED = ("status", ".stop", "*.lock")  # a sweep's live files, never committed


def holds_runs(kept: Path) -> bool:
    """Whether ``kept`` holds run directories besides the manifest (a saved or kept sweep)."""
    if not (kept / "sweep.json").exists():
        return False
    manifest = json.loads((kept / "sweep.json").read_text())
    return any((kept / run["directory"]).is_dir() for run in manifest["runs"])


def unfinished_runs(sweep_dir: Path) -> list[str]:
    """The runs of the sweep's manifest that are pending, running or interrupted."""
    manifest = json.loads((sweep_dir / "sweep.json").read_text())
    return [
        f"{run['variant']}/seed-{run['seed']}"
        for run in manifest["runs"]
        if run["state"] in ("pending", "running", "interrupted")
    ]


def _copy_sweep(sweep_dir: Path, kept: Path) -> None:
    shutil.rmtree(kept, ignore_errors=True)
    shutil.copytree(sweep_dir, kept, ignore=shutil.ignore_patterns(*KEPT_IGNORED))


def settle_kept(sweep_dir: Path, kept: Path, keep: bool) -> Path:
    """Bring ``kept`` (``benchmarks/results/NAME/sweep/``, committed) up to date after a sweep
    command, and return the directory to report from:

    - a finished sweep: with ``keep`` (``--keep-runs``) a copy of it, run directories and all;
      otherwise its manifest alone, which replaces a state saved by ``--save-progress``;
    - an unfinished one: a saved state stays as it was committed (``--save-progress`` replaces
      it once the sweep is stopped), else the manifest alone; ``keep`` copies nothing.
    """
    if sweep_dir == kept:
        return kept
    unfinished = unfinished_runs(sweep_dir)
    if not unfinished and keep:
        _copy_sweep(sweep_dir, kept)
        return kept
    if unfinished and holds_runs(kept):
        print(
            f"{len(unfinished)} run(s) unfinished; the state saved in {kept} is left as it "
            "was (stop the sweep and run --save-progress to replace it)"
        )
        return sweep_dir
    if unfinished and keep:
        print(
            f"--keep-runs: {len(unfinished)} run(s) unfinished; nothing copied (run "
            "directories are committed once, when their sweep has finished)"
        )
    shutil.rmtree(kept, ignore_errors=True)
    kept.mkdir(parents=True)
    shutil.copy2(sweep_dir / "sweep.json", kept / "sweep.json")
    return sweep_dir


def busy(sweep_dir: Path) -> list[str]:
    """What is still writing to the sweep: a live ``pilco sweep`` driver of it, and the runs
    whose write lock (``run.lock``, an flock) is held."""
    import fcntl

    found = []
    driver = subprocess.run(
        ["pgrep", "-f", f"cli sweep .*--out {sweep_dir}"], capture_output=True, text=True
    )
    if driver.stdout.strip():
        found.append(f"the sweep's driver (pid {driver.stdout.split()[0]})")
    for lock in sorted(sweep_dir.glob("*/seed-*/run.lock")):
        with open(lock, "a+") as handle:
            try:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                found.append(str(lock.parent.relative_to(sweep_dir)))
            else:
                fcntl.flock(handle.fileno(), fcntl.LOCK_UN)
    return found


def save_progress(sweep_dir: Path, kept: Path) -> None:
    """Copy the stopped sweep ``sweep_dir`` as it is into ``kept`` (module docstring); a sweep
    that is still being written (:func:`busy`) is refused, its files would be copied mid-write."""
    if not (sweep_dir / "sweep.json").exists():
        sys.exit(f"--save-progress: no sweep in {sweep_dir}")
    writing = busy(sweep_dir)
    if writing:
        sys.exit(
            f"--save-progress: {', '.join(writing)} still running; stop the sweep first "
            '(pkill -INT -f "cli sweep"), then save'
        )
    _copy_sweep(sweep_dir, kept)
    size = sum(path.stat().st_size for path in kept.rglob("*") if path.is_file())
    manifest = json.loads((kept / "sweep.json").read_text())
    states = [run["state"] for run in manifest["runs"]]
    counts = ", ".join(f"{states.count(state)} {state}" for state in sorted(set(states)))
    print(f"saved {kept} ({size / 1e6:.1f} MB; runs: {counts}); commit it")


if __name__ == "__main__":
    main()
