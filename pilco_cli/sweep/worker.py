"""One run of a sweep, as a worker process executes it: train (or resume), then evaluate.

:func:`execute_run` does what ``pilco train --seed S`` and ``pilco evaluate --all-searches`` do in
a fresh process pinned to ``cpus`` CPUs, so that its run directory is the one those commands give
on that CPU count:

- the process first claims ``cpus`` of the CPUs it may use, each held by an ``flock`` on
  ``<tmp>/pilco-cpu-slots/cpuK`` (``cpuK.1``, ... where other runs hold a CPU already: the runs
  share the CPUs evenly) until the process ends, and restricts itself to them
  (``sched_setaffinity``) before JAX is imported, so that XLA sizes its thread pool by them and
  two runs at once on a 2-core machine get a core each. OpenBLAS keeps one thread, as the CLI
  sets it (``pilco_cli/cli.py``); the driver passes the thread variables to the worker;
- a run directory with a ``run.h5`` is resumed as ``pilco train --resume`` does (a damaged file
  rebuilt from its intact steps); it must hold the variant's task;
- every learning-loop event is written to the run's log file (the plain lines of ``pilco train``
  off a terminal) and, at most once a second, to its status file (JSON: search, interaction,
  predicted cost at the horizon) that the driver's display reads;
- the driver asks the run to stop by creating the stop file: the next event raises
  ``KeyboardInterrupt`` from Python code, after what is complete is stored, and the run returns
  with state ``interrupted``.

This module imports nothing heavy at its top (a worker pickles :func:`execute_run` by reference).
"""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

CPU_SLOTS = Path(tempfile.gettempdir()) / "pilco-cpu-slots"
MAX_SHARING = 64  # slots per CPU: beyond this many runs on one CPU, the last ones pick freely
STATUS_EVERY_S = 1.0
_claimed: list[TextIO] = []  # the slot files this process holds until it ends


@dataclass(frozen=True)
class RunOrder:
    """What a worker needs to execute one sweep run."""

    run_dir: str
    task_yaml: str
    seed: int
    cpus: int
    curve_rollouts: int | None
    status_file: str
    log_file: str
    stop_file: str


def claim_cpus(count: int, slots: Path = CPU_SLOTS) -> list[int]:
    """Restrict this process to ``count`` CPUs that as few other sweep runs on this machine hold
    as possible (module docstring). Returns the CPUs.

    Each CPU has a ladder of slots ``cpuK``, ``cpuK.1``, ``cpuK.2``, ...; a process takes the
    lowest free slot of a CPU, and the CPUs whose free slot is lowest first. With more runs than
    CPUs (two sweeps at once, say) the runs share the CPUs evenly instead of piling onto one.
    """
    available = sorted(os.sched_getaffinity(0))
    count = max(1, min(count, len(available)))
    slots.mkdir(parents=True, exist_ok=True)
    chosen: list[int] = []
    for level in range(MAX_SHARING):
        for cpu in available:
            if len(chosen) == count:
                break
            if cpu in chosen:
                continue
            name = f"cpu{cpu}" if level == 0 else f"cpu{cpu}.{level}"
            handle = open(slots / name, "a+", encoding="utf-8")  # held until the process ends
            try:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            _claimed.append(handle)
            chosen.append(cpu)
    chosen += [cpu for cpu in available if cpu not in chosen][: count - len(chosen)]
    os.sched_setaffinity(0, chosen)
    return sorted(chosen)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(json.dumps(data), encoding="utf-8")
    os.replace(temporary, path)


def read_status(path: Path) -> dict[str, Any] | None:
    """A run's status file (module docstring), or None if there is none (yet) or it is torn."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


class RunStatus:
    """The learning loop's event handler of a sweep run: log line, status file, stop request."""

    def __init__(self, order: RunOrder, log: Any, total_searches: int) -> None:
        self.status_path = Path(order.status_file)
        self.stop_path = Path(order.stop_file)
        self.log = log
        self.state: dict[str, Any] = {
            "stage": "starting",
            "search": None,
            "searches": total_searches,
            "done": 0,
            "interaction_s": 0.0,
            "final_cost_mean": None,
            "final_cost_std": None,
            "started": time.time(),
            "pid": os.getpid(),
        }
        self.written = 0.0
        self.training_since: float | None = None

    def training(self, running: bool) -> None:
        """Start or stop the training clock, which the status file carries as ``training_s``."""
        self.write(force=True)
        self.training_since = time.time() if running else None

    def preload(self, run: Any) -> None:
        summaries = run.search_summaries()
        self.state.update(done=len(summaries), interaction_s=run.experience().total)
        if summaries:
            last = summaries[-1]
            self.state.update(
                final_cost_mean=float(last.final_cost_mean),
                final_cost_std=float(last.final_cost_std),
            )
        self.write(force=True)

    def write(self, force: bool = False) -> None:
        now = time.time()
        if force or now - self.written >= STATUS_EVERY_S:
            self.state["updated"] = now
            if self.training_since is not None:
                self.state["training_s"] = now - self.training_since
            _write_json(self.status_path, self.state)
            self.written = now

    def stage(self, stage: str) -> None:
        self.state["stage"] = stage
        self.write(force=True)

    def __call__(self, kind: str, data: dict[str, Any]) -> None:
        if self.stop_path.exists():
            raise KeyboardInterrupt
        self.log(kind, data)
        important = kind != "policy_iteration"
        if "interaction_s" in data:
            self.state["interaction_s"] = float(data["interaction_s"])
        if kind == "search_start":
            self.state.update(search=data["search"], stage="GP fit")
        elif kind == "gp_fit":
            self.state["stage"] = "policy search"
        elif kind == "policy_iteration":
            self.state["iteration"] = data["iteration"]
        elif kind == "search_done":
            self.state.update(
                stage="trial",
                done=data["search"] + 1,
                final_cost_mean=float(data["final_cost_mean"]),
                final_cost_std=float(data["final_cost_std"]),
            )
        elif kind == "random_rollout":
            self.state["stage"] = "random rollouts"
        self.write(force=important)


def _open_or_create(order: RunOrder, task: Any) -> Any:
    from pilco_cli.context import create_run
    from pilco_cli.durable import RUN_FILE
    from pilco_cli.errors import PilcoUserError
    from pilco_cli.spec import parse_task
    from pilco_cli.store import RunDirectory

    path = Path(order.run_dir)
    if not (path / RUN_FILE).exists():
        if path.exists() and not any(path.iterdir()):
            path.rmdir()
        return create_run(task, path, seed=order.seed)
    run = RunDirectory.open(path, write=True, drop_damaged=True)
    stored = parse_task(run.task_file.read_text(encoding="utf-8"), str(run.task_file))
    if stored.model_dump() != task.model_dump():
        run.close()
        raise PilcoUserError(
            "the run directory holds another task than this sweep's variant",
            where=str(path),
            fix="rerun the sweep into a new --out directory, or move this run away",
        )
    return run


def execute_run(order: RunOrder) -> dict[str, Any]:
    """Train (or resume) and evaluate one sweep run (module docstring); returns its result:
    ``state`` ("complete" or "interrupted"), the evaluation summary and the wall times."""
    cpus = claim_cpus(order.cpus)
    from rich.console import Console

    from pilco_cli.context import run_context
    from pilco_cli.evaluate import evaluate_all_searches
    from pilco_cli.learn.loop import train
    from pilco_cli.progress import TrainLog
    from pilco_cli.spec import parse_task, updated_task

    task = updated_task(parse_task(order.task_yaml, "sweep variant"), {"seed": order.seed})
    with open(order.log_file, "a", encoding="utf-8") as log_file:
        console = Console(file=log_file, width=100, force_terminal=False)
        print(f"run {order.run_dir} on CPUs {cpus} (pid {os.getpid()})", file=log_file, flush=True)
        with _open_or_create(order, task) as run:
            context = run_context(run)
            log = TrainLog(context.task.name, context.task.policy_searches, console)
            log.preload(run)
            status = RunStatus(order, log, context.task.policy_searches)
            status.preload(run)
            began = time.perf_counter()
            status.training(True)
            try:
                with log:
                    train(context, run, on_event=status)
            except KeyboardInterrupt:
                status.stage("interrupted")
                return {"state": "interrupted", "train_wall_s": time.perf_counter() - began}
            finally:
                status.training(False)
            train_seconds = time.perf_counter() - began
            began = time.perf_counter()
            if run.evaluation_curve() is None:
                status.stage("evaluating")

                def evaluated(done: int, total: int, summary: dict[str, Any]) -> None:
                    if Path(order.stop_file).exists():
                        raise KeyboardInterrupt
                    print(
                        f"evaluated the policy of search {summary['search']} ({done} of {total})",
                        file=log_file,
                        flush=True,
                    )

                def rolled_out(done: int, total: int) -> None:
                    # A system that runs its test rollouts a group at a time (a rig over a
                    # socket, a Gymnasium environment) can take minutes per search: stop between
                    # groups, not only between searches.
                    if Path(order.stop_file).exists():
                        raise KeyboardInterrupt

                try:
                    result, curve = evaluate_all_searches(
                        run,
                        rollouts=order.curve_rollouts,
                        on_search=evaluated,
                        on_rollouts=rolled_out,
                    )
                except KeyboardInterrupt:
                    status.stage("interrupted")
                    return {"state": "interrupted", "train_wall_s": train_seconds}
                run.write_evaluation(result, curve=curve)
            summary = run.evaluation().summary
            stages = run.search_summaries()
        status.stage("complete")
    return {
        "state": "complete",
        "summary": _plain(summary),
        "train_wall_s": train_seconds,
        "evaluate_wall_s": time.perf_counter() - began,
        "gp_fit_s": sum(float(s.gp_fit_seconds) for s in stages),
        "policy_search_s": sum(float(s.policy_search_seconds) for s in stages),
        "cpus": len(cpus),
    }


def _plain(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary with NumPy scalars as Python numbers (for JSON)."""
    plain = {}
    for key, value in summary.items():
        plain[key] = value.item() if hasattr(value, "item") else value
    return plain
