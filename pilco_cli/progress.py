"""What ``pilco`` prints while it works: the progress of ``pilco train`` and the result tables.

The learning loop reports events (``learn.loop.train``'s ``on_event``). On a terminal,
:class:`TrainDisplay` turns them into a live view: the search number, interaction time so far,
training-set size, GP fit time, the policy optimiser's iterations and objective, predicted V,
the incurred cost of the new trial and the horizon, and a row per completed search. Elsewhere (a
log file, a pipe, a cluster job) :class:`TrainLog` prints one plain line per event as it happens,
flushed at once, and the same table at the end; :func:`train_progress` chooses between them.
``pilco evaluate --all-searches`` prints one line per search tested
(:func:`search_evaluation_line`) and the learning curve (:func:`curve_table`).

Searches and rollouts are numbered as their groups in ``run.h5`` are: from 0, search 0 being the
first policy search (``searches/000``) and rollout 0 the first random rollout (``rollouts/000``).
Every table here fits 80 columns without breaking a name or a number.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from rich import box
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from pilco_cli.record import CURVE_ARRAYS

if TYPE_CHECKING:
    from pilco_cli.record import LearningCurve
    from pilco_cli.spec import Task
    from pilco_cli.store import RunDirectory

# The optimiser's progress is logged at its first iteration and every LOG_EVERY-th.
LOG_EVERY = 10

SEARCH_COLUMNS = (
    ("search", "search"),
    ("n", "n"),
    ("horizon", "T"),
    ("interaction", "time"),
    ("gp", "GP"),
    ("policy", "opt"),
    ("iterations", "iter"),
    ("V", "V"),
    ("final", "A_T ± σ"),
    ("incurred", "cost"),
)
SEARCH_CAPTION = (
    "n: training points, T: horizon (steps), time: interaction so far (s), GP: GP fit (s), "
    "opt: policy search (s), iter: its iterations, V: predicted V, A_T ± σ: predicted cost at "
    "the horizon, cost: incurred cost of the search's trial"
)


def search_table(rows: list[dict[str, Any]], title: str = "Policy searches") -> Table:
    """One row per policy search with the figures of the live view (fits 80 columns)."""
    table = Table(
        title=title,
        caption=SEARCH_CAPTION,
        caption_justify="left",
        box=box.SIMPLE_HEAD,
        show_edge=False,
        pad_edge=False,
        collapse_padding=True,
    )
    for _, header in SEARCH_COLUMNS:
        table.add_column(header, justify="right", no_wrap=True)
    for row in rows:
        table.add_row(*(str(row.get(key, "")) for key, _ in SEARCH_COLUMNS))
    return table


def key_value_table(title: str, rows: list[tuple[str, str]]) -> Table:
    """A two-column table (the evaluation rows of Table 3.2, the rollouts of ``simulate``).

    Names are never broken; a value too wide for the rest of the line (a long path) is folded.
    """
    table = Table(title=title)
    table.add_column("quantity", no_wrap=True)
    table.add_column("value", justify="right", overflow="fold")
    for name, value in rows:
        table.add_row(name, value)
    return table


def search_evaluation_line(done: int, total: int, summary: dict[str, Any]) -> str:
    """One line on the test of one search's policy (``pilco evaluate --all-searches``): which
    search, how many of all, its success and failure rates, V empirical and the interaction time
    the policy learned from."""
    success = summary["success_rate"]
    return (
        f"search {summary['search']} ({done} of {total}): success "
        f"{'n/a' if success is None else f'{100 * success:.1f} %'}, failure "
        f"{100 * summary['failure_rate']:.1f} %, V empirical {summary['V_empirical']:.3f}, "
        f"learned from {summary['interaction_time_s']:.1f} s of interaction"
    )


ROLLOUT_PROGRESS_S = 5.0  # at most one line per this many seconds, and the last one


def rollout_progress(echo: Callable[[str], None]) -> Callable[[int, int], None]:
    """``on_rollouts(done, total)`` for an evaluation on a system that runs its test rollouts a
    group at a time (a Gymnasium environment, a rig): a line ``test rollouts: D of T`` through
    ``echo``, at most every :data:`ROLLOUT_PROGRESS_S` seconds and when the last one is done."""
    shown = [time.monotonic()]

    def on_rollouts(done: int, total: int) -> None:
        now = time.monotonic()
        if done == total or now - shown[0] >= ROLLOUT_PROGRESS_S:
            shown[0] = now
            echo(f"test rollouts: {done} of {total}")

    return on_rollouts


CURVE_COLUMNS = ("search", "interaction (s)", "success", "failure", "V empirical", "V predicted")


def curve_table(curve: LearningCurve) -> Table:
    """The learning curve, one row per search: the interaction time its policy learned from, the
    success and failure rates (percent) and V, empirical and predicted (fits 80 columns)."""

    def percent(rate: float) -> str:
        return "n/a" if math.isnan(rate) else f"{100 * rate:.1f} %"

    table = Table(title=f"Learning curve: every search on {curve.rollouts} test rollouts")
    for header in CURVE_COLUMNS:
        table.add_column(header, justify="right", no_wrap=True)
    for row in zip(*(getattr(curve, name).tolist() for name in CURVE_ARRAYS), strict=True):
        search, interaction, success, failure, v_empirical, v_predicted = row
        table.add_row(
            str(search),
            f"{interaction:.1f}",
            percent(success),
            percent(failure),
            f"{v_empirical:.3f}",
            f"{v_predicted:.3f}",
        )
    return table


def task_table(task: Task) -> Table:
    """Every resolved setting of ``task``: key, value and unit (``pilco validate``).

    Keys are never broken. The unit column is at most UNIT_WIDTH wide (units wrap between their
    words), which leaves the values 27 columns at 80: a value wraps between its list items, and
    only a single item wider than that (a long task name) is folded.
    """
    from pilco_cli.spec.reference import task_rows

    table = Table()
    table.add_column("key", no_wrap=True)
    table.add_column("value", overflow="fold")
    table.add_column("unit", max_width=UNIT_WIDTH, overflow="fold")
    for key, value, unit in task_rows(task):
        table.add_row(Text(key), Text(value), Text(unit))
    return table


UNIT_WIDTH = 12


def train_progress(task_name: str, total_searches: int, console: Console) -> _TrainProgress:
    """The live display on a terminal, plain log lines otherwise."""
    if console.is_terminal:
        return TrainDisplay(task_name, total_searches, console)
    return TrainLog(task_name, total_searches, console)


class _TrainProgress:
    """The rows of the search table, kept up to date from the learning loop's events."""

    def __init__(self, task_name: str, total_searches: int, console: Console) -> None:
        self.task_name = task_name
        self.total = total_searches
        self.console = console
        self.rows: list[dict[str, Any]] = []
        self.current: dict[str, Any] = {}
        self.interaction = 0.0
        self.stopped = False
        self.started = time.perf_counter()

    def preload(self, run: RunDirectory) -> None:
        """Take in what a resumed run has done already (its rollouts and completed searches)."""
        experience = run.experience()
        tried = {r.policy_search for r in run.rollouts() if r.kind == "policy"}
        for summary in run.search_summaries():
            if summary.search not in tried:
                continue
            self.rows.append(
                {
                    "search": summary.search,
                    "n": summary.n,
                    "horizon": summary.horizon,
                    "interaction": f"{experience.before(summary.search + 1):.1f}",
                    "gp": f"{summary.gp_fit_seconds:.1f}",
                    "policy": f"{summary.policy_search_seconds:.1f}",
                    "iterations": summary.iterations,
                    "V": f"{summary.predicted_V:.3f}",
                    "final": f"{summary.final_cost_mean:.3f} ± {summary.final_cost_std:.3f}",
                    "incurred": "stored",
                }
            )
        self.interaction = experience.total

    def record(self, kind: str, data: dict[str, Any]) -> None:
        """Update the rows from one event."""
        if kind in ("random_rollout", "policy_rollout"):
            self.interaction = data["interaction_s"]
        if kind == "stopped":
            self.stopped = True
        if kind == "search_start":
            self.current = {"search": data["search"], "n": data["n"], "horizon": data["horizon"]}
        elif kind == "gp_fit":
            self.current["gp"] = f"{data['seconds']:.1f}"
        elif kind == "search_done":
            self.current.update(
                policy=f"{data['policy_search_seconds']:.1f}",
                iterations=data["iterations"],
                V=f"{data['predicted_V']:.3f}",
                final=f"{data['final_cost_mean']:.3f} ± {data['final_cost_std']:.3f}",
            )
        elif kind == "policy_rollout":
            self.current.setdefault("search", data["search"])  # a resumed run's pending trial
            self.current.update(
                incurred=f"{data['incurred_cost']:.2f}", interaction=f"{self.interaction:.1f}"
            )
            self.rows.append(self.current)
            self.current = {}

    def header(self) -> str:
        elapsed = time.perf_counter() - self.started
        learned = " (stopped: learned)" if self.stopped else ""
        return (
            f"{self.task_name}: {len(self.rows)}/{self.total} policy searches{learned}, "
            f"interaction {self.interaction:.1f} s, wall time {elapsed:.0f} s"
        )


class TrainDisplay(_TrainProgress):
    """A live view of Algorithm 2 on a terminal, driven by the learning loop's events."""

    def __init__(self, task_name: str, total_searches: int, console: Console) -> None:
        super().__init__(task_name, total_searches, console)
        self.status = "starting"
        self.live = Live(self._render(), console=console, refresh_per_second=4, transient=False)

    def __enter__(self) -> TrainDisplay:
        self.live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.live.update(self._render(final=True))
        self.live.__exit__(*exc)

    def _render(self, final: bool = False):
        parts = [Text(self.header(), style="bold"), search_table(self.rows)]
        if not final:
            parts.append(Text(self.status))
        return Group(*parts)

    def __call__(self, kind: str, data: dict[str, Any]) -> None:
        self.record(kind, data)
        status = event_line(kind, data)
        if status is not None:
            self.status = status
        self.live.update(self._render())


class TrainLog(_TrainProgress):
    """Algorithm 2's events as plain lines, one per event, each flushed as it happens; the
    table of searches at the end."""

    def __enter__(self) -> TrainLog:
        if self.rows or self.interaction:
            self._line(
                f"{self.task_name}: resuming after {len(self.rows)} of {self.total} policy "
                f"searches, interaction {self.interaction:.1f} s"
            )
        else:
            self._line(f"{self.task_name}: training, {self.total} policy searches")
        return self

    def __exit__(self, *exc: object) -> None:
        self._line(self.header())
        self.console.print(search_table(self.rows))
        self.console.file.flush()

    def __call__(self, kind: str, data: dict[str, Any]) -> None:
        self.record(kind, data)
        if kind == "policy_iteration" and data["iteration"] != 1:
            if data["iteration"] % LOG_EVERY:
                return
        line = event_line(kind, data)
        if line is not None:
            self._line(line)
        if kind == "search_done" and data["next_horizon"] != data["horizon"]:
            self._line(
                f"search {data['search']}: horizon {data['horizon']} -> {data['next_horizon']} "
                "steps (its trial and the next search)"
            )
        if kind == "search_done" and data.get("next_stage", 0) != data.get("stage", 0):
            self._line(
                f"search {data['search']}: success predicted; the next search starts from the "
                f"next start distribution (stage {data['stage']} -> {data['next_stage']})"
            )

    def _line(self, text: str) -> None:
        stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        print(f"{stamp} {text}", file=self.console.file, flush=True)


def event_line(kind: str, data: dict[str, Any]) -> str | None:
    """One line saying what a learning-loop event means (None for an unknown event)."""
    search = f"search {data.get('search')}"
    if kind == "random_rollout":
        return (
            f"random rollout {data['index']}: {data['steps']} steps, "
            f"interaction {data['interaction_s']:.1f} s"
        )
    if kind == "search_start":
        return (
            f"{search}: fitting the dynamics GP on {data['n']} points, "
            f"horizon {data['horizon']} steps"
        )
    if kind == "gp_fit":
        return f"{search}: GP fitted in {data['seconds']:.1f} s; policy search (compiling)"
    if kind == "policy_iteration":
        return (
            f"{search}: policy search iteration {data['iteration']}, "
            f"objective {data['objective']:.4f}"
        )
    if kind == "start_spread":
        return (
            f"{search}: success predicted at the maximum horizon on p(x_0) (A_T "
            f"{data['final_cost_mean']:.3f}); continuing from this policy with the start spread "
            f"{data['start_spread']:g}"
        )
    if kind == "start_spread_done":
        verdict = (
            "kept: every later search uses the spread"
            if data["kept"]
            else "dropped: the search keeps its policy on p(x_0), the next search tries again"
        )
        return (
            f"{search}: the widened-start policy predicts A_T {data['final_cost_mean']:.3f} on "
            f"p(x_0); {verdict}"
        )
    if kind == "search_done" and data.get("held"):
        return (
            f"{search}: policy held for the stopping rule's count (no optimisation), predicted "
            f"V {data['predicted_V']:.3f}, A_T {data['final_cost_mean']:.3f} ± "
            f"{data['final_cost_std']:.3f}; applying the policy"
        )
    if kind == "search_done":
        return (
            f"{search}: policy search done in {data['policy_search_seconds']:.1f} s, "
            f"{data['iterations']} iterations, predicted V {data['predicted_V']:.3f}, "
            f"A_T {data['final_cost_mean']:.3f} ± {data['final_cost_std']:.3f}; "
            "applying the policy"
        )
    if kind == "stopped":
        return (
            f"learned: the last {data['successful_trials']} searches, up to search "
            f"{data['search']}, predicted success at the maximum horizon and their trials "
            f"succeeded; the run stops (interaction {data['interaction_s']:.1f} s)"
        )
    if kind == "policy_rollout":
        aborted = " (aborted)" if data["aborted"] else ""
        return (
            f"{search}: trial done (rollout {data['index']}), {data['steps']} steps{aborted}, "
            f"incurred cost {data['incurred_cost']:.2f}, interaction {data['interaction_s']:.1f} s"
        )
    return None
