"""The ``pilco`` command line: a thin typer app over the library.

Each command parses its arguments, calls library code and prints the result; heavy modules (the
spec models, JAX, h5py, matplotlib) are imported inside the command bodies so that
``pilco --help`` and ``pilco --version`` answer at once. Errors are translated in one place,
:func:`main`: a :class:`~pilco_cli.errors.PilcoUserError` (or several, in an ``ExceptionGroup``)
or a command-line usage error becomes one line per problem on stderr and exit code 2, with no
traceback.

To add a command, decorate a function with ``@app.command()``; raise ``PilcoUserError`` for bad
input and let :func:`main` report it. The options and the bounds on their values are declared in
:mod:`pilco_cli.options`.

The help is click's plain formatter (``rich_markup_mode=None``): typer's rich panels show a type
on every option, ``<bool>`` on a flag, and keep the line breaks of a docstring's paragraphs after
the first; the plain formatter shows no type on a flag and refills every paragraph to the width
of the terminal. A command's first sentence is its line in ``pilco --help``: keep it short.
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

# One BLAS thread per process: JAX's CPU linear algebra (Cholesky) goes through OpenBLAS, and
# OpenBLAS threads fighting for the two cores made one Cholesky gradient 60 times slower under load.
# Parallelism comes from running independent JAX calls in Python threads instead.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import typer

from pilco_cli import __version__
from pilco_cli import options as opt
from pilco_cli.errors import PilcoUserError

if TYPE_CHECKING:
    from pilco_cli.spec import Task

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
PROGRAM = "pilco"

app = typer.Typer(
    name=PROGRAM,
    help="Learn controllers for unknown dynamic systems from little experience (PILCO).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"{PROGRAM} {__version__}")
        raise typer.Exit(EXIT_OK)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_show_version, is_eager=True, help="Show the version and exit."
        ),
    ] = False,
) -> None:
    """Learn controllers for unknown dynamic systems from little experience (PILCO)."""


@app.command()
def validate(
    task_files: Annotated[
        list[Path],
        typer.Argument(metavar="TASK.yaml", help="Task files to check.", show_default=False),
    ],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the resolved tasks as one JSON object.")
    ] = False,
) -> None:
    """Check task files and print each resolved task.

    Every default is filled in. Exit code 0 when every file is valid, 2 otherwise (one line on
    stderr per bad file).
    """
    tasks: dict[str, Task] = {}
    problems: list[PilcoUserError] = []
    for path in task_files:
        try:
            tasks[str(path)] = _load_task(path)
        except PilcoUserError as problem:
            problems.append(problem)
    if as_json:
        resolved = {path: task.model_dump(mode="json") for path, task in tasks.items()}
        typer.echo(json.dumps(resolved, indent=2))
    else:
        from rich.console import Console
        from rich.text import Text

        from pilco_cli.progress import task_table

        console = Console()
        for path, task in tasks.items():
            console.print(Text(f"{path}: valid task '{task.name}'"), soft_wrap=True)
            console.print(task_table(task))
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise ExceptionGroup("invalid task files", problems)


RUNS_ROOT = Path("runs")
EXIT_INTERRUPTED = 130


def _load_task(path: Path) -> Task:
    """The task file at ``path``, validated, and its system checked (a plug-in's methods are
    called once: docs/plugins.md), so that nothing is written for a system that cannot run."""
    from pilco_cli.spec import load_task
    from pilco_cli.systems import system_of

    task = load_task(path)
    try:
        system_of(task.system, task.control.hold, task.control.delay)
    except PilcoUserError as error:
        where = f"{path}: {error.where}" if error.where else str(path)
        raise PilcoUserError(error.what, where, error.fix) from None
    return task


def _create_run(task: Task, run_dir: Path | None, seed: int | None):
    from pilco_cli.context import create_run

    return create_run(task, run_dir, seed=seed, runs_root=RUNS_ROOT)


def _open_run(path: Path, write: bool = False, drop_damaged: bool = False):
    from pilco_cli.store import RunDirectory

    return RunDirectory.open(path, write=write, drop_damaged=drop_damaged)


@app.command()
def simulate(
    task_file: Annotated[Path, typer.Argument(metavar="TASK.yaml", help="Task file.")],
    run_dir: opt.RunDir = None,
    seed: opt.Seed = None,
    rollouts: opt.RandomRollouts = None,
) -> None:
    """Run the task's random rollouts into a new run directory.

    The actions are uniform in [-u_max, u_max] (Algorithm 2, line 3).
    """
    from rich.console import Console

    from pilco_cli.context import run_context
    from pilco_cli.learn.loop import collect_random_rollouts
    from pilco_cli.progress import key_value_table

    task = _load_task(task_file)
    run = _create_run(task, run_dir, seed)
    with run:
        context = run_context(run)
        stored = collect_random_rollouts(context, run, count=rollouts)
    rows = [("run directory", str(run.path))]
    rows += [
        (f"rollout {r.index:03d}", f"{len(r.actions)} steps{' (aborted)' if r.aborted else ''}")
        for r in stored
    ]
    Console().print(key_value_table(f"{context.task.name}: random rollouts", rows))


@app.command()
def train(
    task_file: Annotated[
        Path | None, typer.Argument(metavar="TASK.yaml", help="Task file (not with --resume).")
    ] = None,
    run_dir: opt.RunDir = None,
    seed: opt.Seed = None,
    resume: opt.Resume = None,
) -> int:
    """Learn a policy with Algorithm 2.

    Random rollouts, then policy searches, each followed by a trial of its policy. Every completed
    step is stored at once; Ctrl-C or SIGTERM stops after what is complete is
    written (exit 130), and `pilco train --resume RUN_DIR` continues with the same results. On a
    terminal the progress is a live display; otherwise (a log file, a pipe) it is one plain line
    per event, as it happens, and the table of searches at the end.
    """
    import signal

    from rich.console import Console

    from pilco_cli.context import run_context
    from pilco_cli.learn.loop import train as train_loop
    from pilco_cli.progress import train_progress

    if resume is not None:
        if task_file is not None or run_dir is not None or seed is not None:
            raise PilcoUserError(
                "--resume takes the task and seed of the run",
                fix="pass only --resume RUN_DIR",
            )
    elif task_file is None:
        raise PilcoUserError("no task file given", fix="pass TASK.yaml or --resume RUN_DIR")
    console, errors = Console(), Console(stderr=True)
    stop_requested: list[int] = []

    # The handler only notes the signal; training stops at its next event (a progress event, or
    # the policy optimiser's next iteration) by raising KeyboardInterrupt there, from Python code.
    # Raised from the handler itself, the exception could surface inside a native call (XLA, h5py)
    # that calls back into Python, and end the process with "terminate called ..." (exit 134).
    def interrupt(signum: int, frame: object) -> None:
        stop_requested.append(signum)

    def show_or_stop(kind: str, data: dict) -> None:
        if stop_requested:
            raise KeyboardInterrupt
        display(kind, data)

    # Installed before the run is opened or created, so that a signal during the open (or the
    # rebuild of a damaged run) also stops at the first event, with exit 130.
    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    run = None
    try:
        if resume is not None:
            run = _open_run(resume, write=True, drop_damaged=True)
            if run.recovered:
                typer.echo(f"{PROGRAM}: {run.recovered}", err=True)
        else:
            run = _create_run(_load_task(task_file), run_dir, seed)
        with run:
            context = run_context(run)
            display = train_progress(context.task.name, context.task.policy_searches, console)
            display.preload(run)
            with display:
                train_loop(context, run, on_event=show_or_stop)
            if stop_requested:
                raise KeyboardInterrupt
    except BaseException:
        # The stop may surface as another exception from inside a library call (an optimiser
        # calling back); what is complete is stored either way.
        if not stop_requested or run is None:
            raise
        errors.print(
            f"interrupted: everything completed is stored in {run.path}; "
            f"continue with `pilco train --resume {run.path}`",
            soft_wrap=True,
        )
        return EXIT_INTERRUPTED
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    console.print(f"run directory: {run.path}", soft_wrap=True)
    return EXIT_OK


@app.command()
def evaluate(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN_DIR", help="A trained run directory.")],
    rollouts: opt.TestRollouts = None,
    seed: opt.TestSeed = None,
    search: opt.Search = None,
    all_searches: opt.AllSearches = False,
    start: opt.Start = None,
    system: opt.SystemChanges = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Test a learned policy on many rollouts (Algorithm 3).

    Stores the test rollouts in the run and prints the rows of the report's tables. With
    --all-searches, the policy of every search is tested on the same rollouts, one line per search
    on stderr; the last search's evaluation is stored with the learning curve (evaluation/curve:
    interaction time, success and failure rates and V per search), and --json adds the key
    "curve". An evaluation without --all-searches replaces the stored one and drops its curve.
    With --start NAME the rollouts start from that stage of the task's continuation, with
    --system NAME=VALUE they run on a system whose physical parameter differs from the one the
    policy learned on (robustness); such an evaluation is printed and not stored.
    """
    from rich.console import Console

    from pilco_cli.evaluate import (
        evaluate_all_searches,
        evaluate_run,
        json_curve,
        json_summary,
        parse_system_changes,
    )
    from pilco_cli.progress import (
        curve_table,
        key_value_table,
        rollout_progress,
        search_evaluation_line,
    )
    from pilco_cli.report import summary_rows

    if all_searches and search is not None:
        raise PilcoUserError(
            "--all-searches tests every search, --search one",
            fix="pass one of --all-searches and --search",
        )
    if all_searches and start is not None:
        raise PilcoUserError(
            "--all-searches stores a learning curve from p(x0), --start tests from a stage",
            fix="pass one of --all-searches and --start",
        )

    changes = parse_system_changes(system or [])
    if all_searches and changes:
        raise PilcoUserError(
            "--all-searches stores a learning curve on the run's system, --system tests another",
            fix="pass one of --all-searches and --system",
        )
    stored = start is None and not changes

    def show_search(done: int, total: int, summary: dict) -> None:
        typer.echo(search_evaluation_line(done, total, summary), err=True)

    show_rollouts = rollout_progress(lambda line: typer.echo(line, err=True))
    curve = None
    run = _open_run(run_dir, write=True)
    with run:
        if all_searches:
            result, curve = evaluate_all_searches(
                run, rollouts, seed, on_search=show_search, on_rollouts=show_rollouts
            )
        else:
            result = evaluate_run(
                run,
                rollouts=rollouts,
                seed=seed,
                search=search,
                on_rollouts=show_rollouts,
                start=start,
                system_changes=changes,
            )
        if stored:
            run.write_evaluation(result, curve)
    if as_json:
        shown = json_summary(result.summary)
        if start is not None:
            shown["start"] = start
        if changes:
            shown["system_changes"] = changes
        typer.echo(json.dumps(shown if curve is None else {**shown, "curve": json_curve(curve)}))
        return
    console = Console()
    title = f"{run.path.name}: policy of search {result.summary['search']}"
    if start is not None:
        title += f", from the start distribution '{start}'"
    if changes:
        title += ", on the system with " + ", ".join(f"{k}={v:g}" for k, v in changes.items())
    if not stored:
        title += " (not stored)"
    console.print(key_value_table(title, summary_rows(result.summary)))
    if curve is not None:
        console.print(curve_table(curve))


@app.command()
def report(
    run_dir: Annotated[
        Path,
        typer.Argument(metavar="RUN_DIR|SWEEP_DIR", help="A run or a sweep directory."),
    ],
    out: opt.ReportDir = None,
    animate: Annotated[
        bool,
        typer.Option("--animate", help="Also write animation.gif of a few test rollouts."),
    ] = False,
    predict_from: Annotated[
        str | None,
        typer.Option(
            "--predict-from",
            metavar="X0",
            help="Also write prediction_from_start.png: the last search's prediction from this "
            "start state (comma-separated, the system's state order; e.g. -4,0,0,0) beside "
            "rollouts on the system from it (Figure 3.20).",
        ),
    ] = None,
) -> None:
    """Draw the figures and a summary of an evaluated run or of a sweep.

    Of a run: PNG figures of the distance histogram, the predicted and empirical cost quantiles
    and the learning progress (Figures 3.14-3.16), the learning curve where `pilco evaluate
    --all-searches` stored one, and summary.md with the rows of Table 3.2, in RUN_DIR/report/ or
    --out; --animate adds an animated GIF of test rollouts, --predict-from X0 the prediction
    from X0 beside the system's trajectories (Figure 3.20). Of a sweep: per variant the median,
    interquartile range, minimum and maximum over seeds, the learning curves over seeds
    (learning_curves.png), summary.md and summary.json, in SWEEP_DIR/report/ or --out.
    """
    from pilco_cli.report import prepare_report_directory, report_write_error
    from pilco_cli.sweep.manifest import is_sweep

    target = out if out is not None else run_dir / "report"
    if is_sweep(run_dir):
        from pilco_cli.sweep.summary import write_sweep_report

        if animate or predict_from is not None:
            option = "--animate" if animate else "--predict-from"
            raise PilcoUserError(
                f"{option} draws the rollouts of one run",
                where=str(run_dir),
                fix="pass one run directory of the sweep, SWEEP_DIR/VARIANT/seed-S",
            )
        prepare_report_directory(target)
        written = write_sweep_report(run_dir, target)
    else:
        from pilco_cli.report import write_report

        run = _open_run(run_dir)
        with run:
            if predict_from is not None:  # a bad start is refused before anything is drawn
                from pilco_cli.prediction_figure import checked_start, write_prediction_from

                context, start = checked_start(run, predict_from)
            written = write_report(run, target)
            if animate:
                from pilco_cli.animate import write_animation

                written.append(write_animation(run, target / "animation.gif"))
            if predict_from is not None:
                try:
                    path, text = write_prediction_from(run, context, start, predict_from, target)
                    summary = target / "summary.md"
                    summary.write_text(summary.read_text() + "\n" + text)
                except OSError as error:
                    raise report_write_error("the prediction figure", error, target) from error
                written.append(path)
    for path in written:
        typer.echo(str(path))


SWEEPS_ROOT = Path("sweeps")
_ARGUMENTS: list[str] = []  # the command line main() runs, for the resume hint


@app.command()
def sweep(
    task_file: Annotated[Path, typer.Argument(metavar="TASK.yaml", help="Task file.")],
    seeds: opt.Seeds = "0",
    settings: opt.Settings = None,
    grid: opt.Grid = None,
    out: opt.SweepDir = None,
    address: opt.RayAddress = None,
    cpus_per_run: opt.CpusPerRun = 1,
    curve_rollouts: opt.CurveRollouts = None,
) -> int:
    """Train and evaluate many seeds and variants of a task, as Ray tasks.

    Each (variant, seed) pair is an ordinary run directory under SWEEP_DIR/VARIANT/seed-S: what
    `pilco train --seed S` and `pilco evaluate --all-searches` give on --cpus-per-run CPUs.
    SWEEP_DIR/sweep.json is the manifest (variants, and each run's state and result). Without
    --address, a local Ray cluster of this machine's CPUs runs the sweep; with it, the sweep joins
    that cluster, and SWEEP_DIR must be on a file system every node sees at the same path. The same
    command run again skips complete runs and resumes the others; Ctrl-C stops every run after its
    last complete step (exit 130). A failed run is reported and the others go on (exit 1).
    `pilco report SWEEP_DIR` gives the statistics over seeds and the learning curves.
    """
    from rich.console import Console

    from pilco_cli.sweep.execute import install_stop_handler, plan_manifest, run_sweep
    from pilco_cli.sweep.plan import (
        parse_grid,
        parse_seeds,
        parse_settings,
        refuse_one_rig_for_many_runs,
        resolve_variants,
    )

    if importlib.util.find_spec("ray") is None:
        raise PilcoUserError(
            "pilco sweep runs its runs as Ray tasks, and Ray is not installed",
            fix="install the sweep extra: pip install -e '.[sweep]' in the repository, or "
            "pip install 'ray>=2.40'",
        )
    seed_list = parse_seeds(seeds)
    fixed = parse_settings(settings or [])
    swept = parse_grid(grid or [])
    task = _load_task(task_file)
    variants = resolve_variants(task, fixed, swept, str(task_file))
    refuse_one_rig_for_many_runs(variants, str(task_file))
    if all(v.error is not None for v in variants):
        raise PilcoUserError(variants[0].error or "no valid variant")
    sweep_dir = out if out is not None else SWEEPS_ROOT / task.name
    try:
        sweep_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise PilcoUserError(
            f"cannot create the sweep directory: {error.strerror or error}",
            where=str(sweep_dir),
            fix="pass --out a directory you may write to",
        ) from error
    manifest = plan_manifest(
        task_file, task, variants, seed_list, fixed, swept, cpus_per_run, curve_rollouts, sweep_dir
    )
    asked, restore = install_stop_handler()
    try:
        return run_sweep(
            manifest,
            variants,
            sweep_dir,
            address=address,
            command=[PROGRAM, *_ARGUMENTS],
            console=Console(),
            errors=Console(stderr=True),
            stop_requested=asked,
        )
    finally:
        restore()


@app.command("serve-system")
def serve_system(
    task_file: Annotated[Path, typer.Argument(metavar="TASK.yaml", help="Task file.")],
    port: Annotated[
        int,
        typer.Option(min=0, max=65535, help="TCP port to listen on; 0 picks a free one."),
    ] = 0,
    host: Annotated[str, typer.Option(help="Address to listen on.")] = "127.0.0.1",
    stdio: Annotated[
        bool, typer.Option("--stdio", help="Serve one session on stdin and stdout instead.")
    ] = False,
    delay: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            help="Actuation delay (s), shorter than the task's dt [default: the task's "
            "control.delay].",
        ),
    ] = None,
    realtime: Annotated[
        bool, typer.Option("--realtime", help="Take dt of wall time per interval, as a rig.")
    ] = False,
    seed: opt.Seed = None,
) -> None:
    """Serve the task's simulated system over the socket protocol, as a rig would.

    The reference server of docs/socket-systems.md: the task's system and parameters, its
    measurement noise as sensor noise, control.u_max as the motor's limit, and each action
    applied --delay seconds late (default: the task's control.delay). On TCP it prints
    "listening on HOST:PORT" and serves one connection at a time until stopped (Ctrl-C).
    """
    from pilco_cli.systems.serve import serve

    task = _load_task(task_file)
    serve(task, host=host, port=port, stdio=stdio, delay=delay, realtime=realtime, seed=seed)


@app.command()
def check(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN_DIR", help="A run directory.")],
) -> None:
    """Check a run's files without changing anything in its directory.

    Prints the state of each part of the run (root attributes, task fingerprint, rollouts,
    searches, evaluation, amendments). Exit code 0 when the run is intact, 2 otherwise (one line
    on stderr per problem).
    """
    from pilco_cli.check import inspect

    found = inspect(run_dir)
    for line in found.lines():
        typer.echo(line)
    problems = found.problems()
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise ExceptionGroup("damaged run", problems)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default ``sys.argv[1:]``) and return the exit code.

    The one place where errors become what the user sees: one line each on stderr, exit 2.
    """
    command = typer.main.get_command(app)
    arguments = list(sys.argv[1:] if argv is None else argv)
    _ARGUMENTS[:] = arguments
    try:
        result = command.main(args=arguments, prog_name=PROGRAM, standalone_mode=False)
    except PilcoUserError as error:
        return _report([error])
    except ExceptionGroup as group:
        matched, unexpected = group.split(PilcoUserError)
        if unexpected is not None or matched is None:
            raise
        return _report(list(_leaves(matched)))
    except typer.Abort:
        typer.echo(f"{PROGRAM}: aborted", err=True)
        return EXIT_FAILURE
    except typer.TyperException as error:  # usage errors: bad option, missing argument
        if type(error).__name__ == "NoArgsIsHelpError":  # bare `pilco`: help (already shown)
            if error.format_message():
                typer.echo(error.format_message())
            return EXIT_OK
        return _report([_usage_error(error)])
    return result if isinstance(result, int) else EXIT_OK


def _usage_error(error: typer.TyperException) -> PilcoUserError:
    context = getattr(error, "ctx", None)
    command_path = context.command_path if context is not None else PROGRAM
    return PilcoUserError(error.format_message().rstrip("."), fix=f"see '{command_path} --help'")


def _leaves(group: BaseExceptionGroup) -> list[PilcoUserError]:
    leaves: list[PilcoUserError] = []
    for error in group.exceptions:
        if isinstance(error, BaseExceptionGroup):
            leaves.extend(_leaves(error))
        else:
            leaves.append(error)  # type: ignore[arg-type]
    return leaves


def _report(errors: list[PilcoUserError]) -> int:
    for error in errors:
        typer.echo(f"{PROGRAM}: error: {error.one_line()}", err=True)
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
