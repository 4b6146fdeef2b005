"""What ``pilco sweep`` shows while it works: one line per run, and the sweep's ETA.

Each run's line gives its state, the search it is at (k of PS, counted from 0 as ``searches/NNN``),
its interaction time so far and the predicted cost at the horizon of its last search (mean ± std),
read from the status file its worker writes (:mod:`pilco_cli.sweep.worker`). On a terminal the
lines are a live table; elsewhere (a log file, a pipe) each change of a run (started, a search
done, finished) is one plain line, flushed at once.

The ETA assumes that every run takes as long as the median completed run, or, before one has
completed, as long as the running runs' elapsed time divided by the share of their policy searches
done; runs execute ``concurrency`` at a time.
"""

from __future__ import annotations

import statistics
import time
from datetime import UTC, datetime
from typing import Any

from rich import box
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from pilco_cli.sweep.manifest import COMPLETE, FAILED, RUNNING, Manifest, RunEntry


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "unknown"
    seconds = int(seconds)
    hours, rest = divmod(seconds, 3600)
    return f"{hours}h{rest // 60:02d}m" if hours else f"{rest // 60}m{rest % 60:02d}s"


def run_line(entry: RunEntry, status: dict[str, Any] | None) -> dict[str, str]:
    """The cells of a run's line: run, state, search, interaction, predicted cost at the horizon."""
    cells = {"run": entry.key, "state": entry.state, "search": "", "time": "", "A_T": ""}
    if entry.state == COMPLETE and entry.result:
        summary = entry.result.get("summary", {})
        rate = summary.get("success_rate")
        cells.update(
            search=f"{summary.get('search', 0) + 1} done",
            time=f"{summary.get('total_interaction_s', 0.0):.1f} s",
            A_T="success " + ("n/a" if rate is None else f"{100 * rate:.1f} %"),
        )
    elif entry.state == FAILED:
        cells["A_T"] = (entry.error or "")[:60]
    elif status is not None:
        search = status.get("search")
        if search is not None:
            cells["search"] = f"{search} of {status['searches']}"
        cells["state"] = f"{entry.state}: {status.get('stage', '')}"
        cells["time"] = f"{status.get('interaction_s', 0.0):.1f} s"
        if status.get("final_cost_mean") is not None:
            cells["A_T"] = f"{status['final_cost_mean']:.3f} ± {status['final_cost_std']:.3f}"
    return cells


def estimated_remaining(
    manifest: Manifest, statuses: dict[str, dict[str, Any] | None], concurrency: int
) -> float | None:
    """Seconds until the sweep ends, by the rule of the module docstring (None: no estimate)."""
    now = time.time()
    walls = [
        float(e.result["train_wall_s"]) + float(e.result.get("evaluate_wall_s", 0.0))
        for e in manifest.runs
        if e.state == COMPLETE and e.result
    ]
    running = [(e, statuses.get(e.key)) for e in manifest.runs if e.state == RUNNING]
    elapsed = {e.key: now - s["started"] for e, s in running if s and s.get("started")}
    if walls:
        per_run = statistics.median(walls)
    else:
        rates = []
        for entry, status in running:
            if status and status.get("done") and entry.key in elapsed:
                rates.append(elapsed[entry.key] / (status["done"] / status["searches"]))
        if not rates:
            return None
        per_run = statistics.median(rates)
    waiting = sum(1 for e in manifest.runs if e.state == "pending")
    left = waiting * per_run + sum(max(per_run - elapsed.get(e.key, 0.0), 0.0) for e, _ in running)
    return left / max(concurrency, 1)


def _counts(manifest: Manifest) -> str:
    counts: dict[str, int] = {}
    for entry in manifest.runs:
        counts[entry.state] = counts.get(entry.state, 0) + 1
    return ", ".join(f"{count} {state}" for state, count in counts.items())


class SweepDisplay:
    """The live table of a sweep on a terminal; plain lines per change elsewhere."""

    def __init__(self, manifest: Manifest, console: Console, concurrency: int) -> None:
        self.manifest = manifest
        self.console = console
        self.concurrency = concurrency
        self.started = time.time()
        self.live: Live | None = None
        self.last: dict[str, tuple[str, ...]] = {}

    def __enter__(self) -> SweepDisplay:
        if self.console.is_terminal:
            self.live = Live(console=self.console, refresh_per_second=2, transient=False)
            self.live.__enter__()
        else:
            self._line(f"sweep of {self.manifest.task_name}: {_counts(self.manifest)}")
        return self

    def __exit__(self, *exc: object) -> None:
        if self.live is not None:
            self.live.__exit__(*exc)

    def header(self, statuses: dict[str, dict[str, Any] | None]) -> str:
        remaining = estimated_remaining(self.manifest, statuses, self.concurrency)
        return (
            f"sweep of {self.manifest.task_name}: {_counts(self.manifest)}; "
            f"wall time {_duration(time.time() - self.started)}, ETA {_duration(remaining)}"
        )

    def update(self, statuses: dict[str, dict[str, Any] | None]) -> None:
        """Show the manifest's runs with their workers' statuses."""
        lines = [(e, run_line(e, statuses.get(e.key))) for e in self.manifest.runs]
        if self.live is not None:
            table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False)
            for column in ("run", "state", "search", "time", "A_T"):
                justify = "left" if column == "run" else "right"
                table.add_column(column, no_wrap=True, justify=justify)
            for _, cells in lines:
                table.add_row(*cells.values())
            self.live.update(Group(Text(self.header(statuses), style="bold"), table))
            return
        for entry, cells in lines:
            status = statuses.get(entry.key) or {}
            signature = (entry.state, str(status.get("done")), str(status.get("stage")))
            if self.last.get(entry.key) != signature:
                if entry.key in self.last or entry.state != "pending":
                    self._line("  ".join(value for value in cells.values() if value))
                self.last[entry.key] = signature

    def _line(self, text: str) -> None:
        stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        print(f"{stamp} {text}", file=self.console.file, flush=True)

    def final(self, statuses: dict[str, dict[str, Any] | None]) -> None:
        if self.live is None:
            self._line(self.header(statuses))
