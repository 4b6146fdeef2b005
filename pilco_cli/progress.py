"""Rich displays of long work: the live view of ``pilco train`` and the result tables.

The learning loop reports events (``learn.loop.train``'s ``on_event``); :class:`TrainDisplay`
turns them into a live view: the search number, interaction time so far, training-set size, GP
fit time, the policy optimiser's iterations and objective, predicted V, the incurred cost of the
new trial and the horizon, and a row per completed search.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

if TYPE_CHECKING:
    from pilco_cli.store import RunDirectory

SEARCH_COLUMNS = (
    ("search", "#"),
    ("n", "n"),
    ("horizon", "T"),
    ("interaction", "time (s)"),
    ("gp", "GP (s)"),
    ("policy", "search (s)"),
    ("iterations", "iter"),
    ("V", "V pred"),
    ("final", "A_T ± σ"),
    ("incurred", "incurred"),
)


def search_table(rows: list[dict[str, Any]], title: str = "Policy searches") -> Table:
    """One row per policy search with the figures of the live view."""
    table = Table(
        title=title,
        caption="n: training points, T: horizon (steps), time: interaction so far, "
        "A_T: predicted cost at the horizon, incurred: cost of the trial",
    )
    for _, header in SEARCH_COLUMNS:
        table.add_column(header, justify="right")
    for row in rows:
        table.add_row(*(str(row.get(key, "")) for key, _ in SEARCH_COLUMNS))
    return table


def key_value_table(title: str, rows: list[tuple[str, str]]) -> Table:
    """A two-column table (used for the evaluation rows of Table 3.2)."""
    table = Table(title=title)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for name, value in rows:
        table.add_row(name, value)
    return table


class TrainDisplay:
    """A live view of Algorithm 2 driven by the learning loop's events."""

    def __init__(self, task_name: str, total_searches: int, console: Console) -> None:
        self.task_name = task_name
        self.total = total_searches
        self.console = console
        self.rows: list[dict[str, Any]] = []
        self.current: dict[str, Any] = {}
        self.interaction = 0.0
        self.status = "starting"
        self.started = time.perf_counter()
        self.live = Live(self._render(), console=console, refresh_per_second=4, transient=False)

    def preload(self, run: RunDirectory) -> None:
        """Show what a resumed run has done already (its rollouts and completed searches)."""
        experience = run.experience()
        tried = {r.policy_search for r in run.rollouts() if r.kind == "policy"}
        for summary in run.search_summaries():
            if summary.search not in tried:
                continue
            self.rows.append(
                {
                    "search": summary.search + 1,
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

    def __enter__(self) -> TrainDisplay:
        self.live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.live.update(self._render(final=True))
        self.live.__exit__(*exc)

    def _render(self, final: bool = False):
        elapsed = time.perf_counter() - self.started
        header = Text(
            f"{self.task_name}: {len(self.rows)}/{self.total} policy searches, "
            f"interaction {self.interaction:.1f} s, wall time {elapsed:.0f} s",
            style="bold",
        )
        parts = [header, search_table(self.rows)]
        if not final:
            parts.append(Text(self.status))
        return Group(*parts)

    def __call__(self, kind: str, data: dict[str, Any]) -> None:
        if kind == "random_rollout":
            self.interaction = data["interaction_s"]
            self.status = f"random rollout {data['index'] + 1}: {data['steps']} steps"
        elif kind == "search_start":
            self.current = {
                "search": data["search"] + 1,
                "n": data["n"],
                "horizon": data["horizon"],
            }
            self.status = (
                f"search {data['search'] + 1}: fitting the dynamics GP on {data['n']} points"
            )
        elif kind == "gp_fit":
            self.current["gp"] = f"{data['seconds']:.1f}"
            self.status = f"search {data['search'] + 1}: policy search (compiling)"
        elif kind == "policy_iteration":
            self.status = (
                f"search {data['search'] + 1}: policy search iteration {data['iteration']}, "
                f"objective {data['objective']:.4f}"
            )
        elif kind == "search_done":
            self.current.update(
                policy=f"{data['policy_search_seconds']:.1f}",
                iterations=data["iterations"],
                V=f"{data['predicted_V']:.3f}",
                final=f"{data['final_cost_mean']:.3f} ± {data['final_cost_std']:.3f}",
            )
            self.status = f"search {data['search'] + 1}: applying the policy"
        elif kind == "policy_rollout":
            self.interaction = data["interaction_s"]
            self.current.update(
                incurred=f"{data['incurred_cost']:.2f}",
                interaction=f"{self.interaction:.1f}",
            )
            if data.get("horizon") is not None:
                self.current["horizon"] = data["horizon"]
            self.rows.append(self.current)
            self.current = {}
        self.live.update(self._render())
