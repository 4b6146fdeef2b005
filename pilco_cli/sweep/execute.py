"""The sweep driver: the runs of a sweep as Ray tasks, the manifest kept up to date, a clean stop.

``pilco sweep`` calls :func:`run_sweep`. It

1. resolves the variants and seeds (:mod:`pilco_cli.sweep.plan`) and reads or writes the manifest
   (:mod:`pilco_cli.sweep.manifest`): the same command run again finds its sweep and goes on;
2. starts Ray: ``ray.init()`` on a local cluster of this machine's usable CPUs, or joins the
   cluster at ``--address`` (then every node must see the sweep directory at the same path);
3. submits every run that is not complete, seed by seed (every variant of the first seed, then of
   the next: a sweep stopped early has compared its variants on the same seeds), as a task with
   ``num_cpus = cpus_per_run``, in a fresh
   worker process each (``max_calls=1``) whose thread variables are set for its share
   (:mod:`pilco_cli.sweep.worker` pins it to that many CPUs), never retried by Ray (a failure is
   reported, the others go on);
4. records each result as it arrives and shows the runs' progress (:mod:`pilco_cli.sweep.display`);
5. on Ctrl-C or SIGTERM asks the running runs to stop (the stop file ``SWEEP_DIR/.stop``), cancels
   the ones not yet started, waits for the others to store what is complete, and says how to
   resume.

A run that fails (its error: one line in the manifest, the traceback in its log file) does not
stop the others. Exit code: 0 when every run is complete, 1 when a run failed, 130 on a stop.
"""

from __future__ import annotations

import logging
import os
import shlex
import signal
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rich.console import Console

from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import Task, dump_task
from pilco_cli.sweep.display import SweepDisplay
from pilco_cli.sweep.manifest import (
    COMPLETE,
    FAILED,
    INTERRUPTED,
    PENDING,
    RUNNING,
    Manifest,
    RunEntry,
    is_sweep,
    read_manifest,
    write_manifest,
)
from pilco_cli.sweep.plan import Variant, resolve_variants, run_directory
from pilco_cli.sweep.worker import RunOrder, execute_run, read_status

STOP_FILE = ".stop"
LOGS = "logs"
STATUS = "status"
POLL_S = 0.5
STOP_PATIENCE_S = 300.0  # the longest a stop waits for running runs to store their step
MANIFEST_REFRESH_S = 60.0  # the longest the manifest's wall time lags behind the clock
EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130


def plan_manifest(
    task_file: Path,
    task: Task,
    variants: list[Variant],
    seeds: list[int],
    settings: dict[str, Any],
    grid: dict[str, list[Any]],
    cpus_per_run: int,
    curve_rollouts: int | None,
    sweep_dir: Path,
) -> Manifest:
    """The manifest of this sweep: the stored one with any new runs, or a new one. A stored
    manifest of another sweep is a PilcoUserError."""
    planned = Manifest(
        task_name=task.name,
        task_file=str(task_file),
        task_yaml=dump_task(task),
        set=settings,
        grid=grid,
        cpus_per_run=cpus_per_run,
        curve_rollouts=curve_rollouts,
        variants=[{"name": v.name, "settings": v.settings, "error": v.error} for v in variants],
    )
    if is_sweep(sweep_dir):
        stored = read_manifest(sweep_dir)
        differing = stored.same_sweep_as(planned)
        if differing:
            raise PilcoUserError(
                f"the directory holds another sweep (it differs in {', '.join(differing)})",
                where=str(sweep_dir),
                fix="pass the same task and settings to go on with it, or a new --out",
            )
        planned = stored
    for variant in variants:
        for seed in seeds:
            if planned.run(variant.name, seed) is None:
                directory = run_directory(Path("."), variant.name, seed)
                entry = RunEntry(variant.name, seed, str(directory))
                if variant.error is not None:
                    entry.state, entry.error = FAILED, variant.error
                planned.runs.append(entry)
    return planned


def _error_line(error: BaseException) -> str:
    cause = getattr(error, "cause", None) or error
    if isinstance(cause, PilcoUserError):
        return cause.one_line()
    name = type(cause).__name__
    text = " ".join(str(cause).split()) or "no message"
    return f"{name}: {text}"[:500]


def _init_ray(address: str | None) -> Any:
    import ray

    from pilco_cli.store import usable_cpus

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if ray.is_initialized():
        return ray
    options: dict[str, Any] = {"logging_level": logging.ERROR, "log_to_driver": False}
    try:
        if address is not None:
            ray.init(address=address, **options)
        else:
            ray.init(num_cpus=usable_cpus(), include_dashboard=False, **options)
    except (ConnectionError, RuntimeError, ValueError) as error:
        raise PilcoUserError(
            f"cannot start or join the Ray cluster: {_error_line(error)}",
            where=address or "ray.init()",
            fix="pass the address of a running cluster (`ray start --head` prints it), "
            "or leave --address out for a local cluster",
        ) from error
    return ray


def _thread_variables(cpus: int) -> dict[str, str]:
    return {
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1"),
        "OMP_NUM_THREADS": str(cpus),
        "MKL_NUM_THREADS": str(cpus),
        "RAY_USAGE_STATS_ENABLED": "0",
    }


def run_sweep(
    manifest: Manifest,
    variants: list[Variant],
    sweep_dir: Path,
    *,
    address: str | None,
    command: list[str],
    console: Console,
    errors: Console,
    stop_requested: Callable[[], bool],
) -> int:
    """Execute the sweep's runs that are not complete (module docstring); returns the exit code."""
    tasks = {v.name: v.task_yaml for v in variants if v.task is not None}
    for folder in (LOGS, STATUS):
        (sweep_dir / folder).mkdir(parents=True, exist_ok=True)
    stop_path = sweep_dir / STOP_FILE
    stop_path.unlink(missing_ok=True)
    todo = submission_order(
        [e for e in manifest.runs if e.state != COMPLETE and e.variant in tasks]
    )
    status_file = {e.key: sweep_dir / STATUS / f"{e.variant}--seed-{e.seed}.json" for e in todo}
    for entry in todo:
        if entry.state == RUNNING:  # its driver was killed: keep the training clock it reached
            _keep_lost_training_time(entry, read_status(status_file[entry.key]))
        entry.state, entry.error = PENDING, None
    write_manifest(sweep_dir, manifest)
    if not todo:
        _print_outcome(manifest, console, errors, command)
        return _exit_code(manifest)

    began, wall_before = time.time(), manifest.wall_s
    ray = _init_ray(address)
    cpus = manifest.cpus_per_run
    concurrency = max(1, int(ray.cluster_resources().get("CPU", 1)) // cpus)
    remote = ray.remote(max_calls=1)(execute_run).options(
        num_cpus=cpus,
        max_retries=0,
        runtime_env={"env_vars": _thread_variables(cpus)},
    )
    for path in status_file.values():
        path.unlink(missing_ok=True)
    refs: dict[Any, RunEntry] = {}
    for entry in todo:
        order = RunOrder(
            run_dir=str(sweep_dir / entry.directory),
            task_yaml=tasks[entry.variant],
            seed=entry.seed,
            cpus=cpus,
            curve_rollouts=manifest.curve_rollouts,
            status_file=str(status_file[entry.key]),
            log_file=str(sweep_dir / LOGS / f"{entry.variant}--seed-{entry.seed}.log"),
            stop_file=str(stop_path),
        )
        refs[remote.remote(order)] = entry
    stopping_since: float | None = None
    last_written = time.time()
    display = SweepDisplay(manifest, console, concurrency)
    with display:
        while refs:
            if stop_requested() and stopping_since is None:
                stopping_since = time.time()
                stop_path.touch()
                for ref, entry in refs.items():
                    if not status_file[entry.key].exists():
                        ray.cancel(ref)
            if stopping_since is not None and time.time() - stopping_since > STOP_PATIENCE_S:
                for ref in refs:
                    ray.cancel(ref, force=True)
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=POLL_S)
            changed = False
            for ref in ready:
                entry = refs.pop(ref)
                _record(ray, ref, entry, sweep_dir)
                changed = True
            statuses = {key: read_status(path) for key, path in status_file.items()}
            for entry in refs.values():
                if entry.state == PENDING and statuses.get(entry.key) is not None:
                    entry.state = RUNNING
                    entry.attempts += 1
                    changed = True
            # The wall time is kept current: a driver killed outright loses at most a minute.
            if changed or time.time() - last_written > MANIFEST_REFRESH_S:
                manifest.wall_s = wall_before + time.time() - began
                write_manifest(sweep_dir, manifest)
                last_written = time.time()
            display.update(statuses)
        display.final({key: read_status(path) for key, path in status_file.items()})
    stop_path.unlink(missing_ok=True)
    manifest.wall_s = wall_before + time.time() - began
    write_manifest(sweep_dir, manifest)
    if stopping_since is not None:
        errors.print(
            f"interrupted: every completed step is stored in {sweep_dir}; continue with the same "
            f"command: {shlex.join(command)}",
            soft_wrap=True,
        )
        return EXIT_INTERRUPTED
    _print_outcome(manifest, console, errors, command)
    return _exit_code(manifest)


def submission_order(entries: list[RunEntry]) -> list[RunEntry]:
    """``entries`` seed-major: by the seed's first appearance, variants in their order within a
    seed (module docstring, item 3)."""
    rank = {seed: index for index, seed in enumerate(dict.fromkeys(e.seed for e in entries))}
    return sorted(entries, key=lambda entry: rank[entry.seed])


def _keep_lost_training_time(entry: RunEntry, status: dict[str, Any] | None) -> None:
    """Add the training time of an attempt whose driver died to the entry's training wall time."""
    lost = (status or {}).get("training_s")
    if lost:
        earlier = float((entry.result or {}).get("train_wall_s", 0.0))
        entry.result = {**(entry.result or {}), "train_wall_s": earlier + float(lost)}


def _record(ray: Any, ref: Any, entry: RunEntry, sweep_dir: Path) -> None:
    """Store a finished task's outcome in its manifest entry."""
    previous = (entry.result or {}).get("train_wall_s", 0.0) if entry.state != COMPLETE else 0.0
    try:
        outcome = ray.get(ref)
    except ray.exceptions.TaskCancelledError:
        entry.state = INTERRUPTED
        return
    except Exception as error:  # the run's own error, or its worker's death
        entry.state, entry.error = FAILED, _error_line(error)
        log = sweep_dir / LOGS / f"{entry.variant}--seed-{entry.seed}.log"
        with open(log, "a", encoding="utf-8") as handle:
            handle.write("".join(traceback.format_exception(error)))
        return
    outcome["train_wall_s"] = float(outcome.get("train_wall_s", 0.0)) + float(previous or 0.0)
    state = outcome.pop("state")
    entry.state = COMPLETE if state == "complete" else INTERRUPTED
    entry.result = outcome


def _exit_code(manifest: Manifest) -> int:
    return EXIT_FAILED if any(e.state == FAILED for e in manifest.runs) else EXIT_OK


def _print_outcome(manifest: Manifest, console: Console, errors: Console, command: list[str]):
    complete = sum(1 for e in manifest.runs if e.state == COMPLETE)
    console.print(
        f"{complete} of {len(manifest.runs)} runs complete; `pilco report` on the sweep "
        "directory gives their statistics",
        soft_wrap=True,
    )
    for entry in manifest.runs:
        if entry.state == FAILED:
            errors.print(f"run {entry.key} failed: {entry.error}", soft_wrap=True, markup=False)


def install_stop_handler() -> tuple[Callable[[], bool], Callable[[], None]]:
    """A SIGINT/SIGTERM handler that only notes the signal; returns (asked, restore)."""
    asked: list[int] = []

    def note(signum: int, frame: object) -> None:
        asked.append(signum)

    previous = {sig: signal.signal(sig, note) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    return (lambda: bool(asked)), restore


__all__ = ["install_stop_handler", "plan_manifest", "resolve_variants", "run_sweep"]
