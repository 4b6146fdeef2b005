"""Figures and a markdown summary of a run, as in section 3.7 of the report (PNG files).

- ``distance_histogram.png`` (Fig. 3.14): per time step, the share of test rollouts whose tip
  distance d(x_t) falls in each of the task's distance bins (stacked bars);
- ``cost_quantiles.png`` (Fig. 3.15): median and alpha / 1-alpha quantiles (alpha = 0.1) of the
  predicted immediate cost (a Gaussian with the predicted mean and variance, clipped to [0, 1],
  footnote 23) against those of the empirical immediate cost;
- ``learning_progress.png`` (Fig. 3.16): for every policy search, the predicted cost (mean and
  95 % error bars) and the cost incurred by the trial that applied the policy;
- ``learning_curve.png``, only for a run evaluated with ``--all-searches`` (it has a learning
  curve): the success and failure rates (percent) of every search's policy against the
  interaction time it learned from, one marker per search, with the "learned after" point marked;
- ``summary.md``: the table of Table 3.2, the per-search figures and the learning curve's table.

The learning curve is drawn from arrays by :func:`draw_rate_curves` on axes styled by
:func:`style_rate_axes`, with :func:`mark_learned_after`; a figure over several runs can draw its
own curves (a median and a band) with the same axes and marker.

Searches and rollouts are numbered as their groups in ``run.h5``: from 0, search 0 being the
first policy search (``searches/000``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pilco_cli.errors import PilcoUserError
from pilco_cli.store import RunDirectory

if TYPE_CHECKING:
    from pilco_cli.record import LearningCurve

ALPHA = 0.1
_BIN_COLOURS = ("black", "tab:red", "gold", "0.6", "0.8", "0.9")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def distance_shares(distance: np.ndarray, bins: tuple[float, ...]) -> np.ndarray:
    """(len(bins)+1, steps+1) shares of rollouts with d in (b_{k-1}, b_k]; aborted (NaN) -> last."""
    edges = np.asarray(bins, dtype=np.float64)
    category = np.where(np.isnan(distance), len(edges), np.searchsorted(edges, distance))
    return np.stack([np.mean(category == k, axis=0) for k in range(len(edges) + 1)])


def _bin_labels(bins: tuple[float, ...]) -> list[str]:
    cm = [f"{100 * b:g} cm" for b in bins]
    labels = [f"d ≤ {cm[0]}"]
    labels += [f"{cm[k - 1]} < d ≤ {cm[k]}" for k in range(1, len(bins))]
    labels.append(f"d > {cm[-1]}")
    return labels


def plot_distance_histogram(distance, bins, dt: float, path: Path, until: float | None = None):
    """Fig. 3.14: stacked bars of the distance categories over time."""
    plt = _pyplot()
    shares = distance_shares(distance, bins)
    times = np.arange(distance.shape[1]) * dt
    if until is not None:
        keep = times <= until + 1e-9
        times, shares = times[keep], shares[:, keep]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    bottom = np.zeros_like(times)
    # Gaps between the bars of single time steps, as in the report's figure, alias into stripes
    # once there are more bars than about a hundred: then the bars touch.
    width = 0.8 * dt if len(times) <= 100 else dt
    for k, label in enumerate(_bin_labels(bins)):
        ax.bar(
            times,
            100 * shares[k],
            width=width,
            bottom=100 * bottom,
            label=label,
            color=_BIN_COLOURS[k % len(_BIN_COLOURS)],
            edgecolor="none",
        )
        bottom = bottom + shares[k]
    ax.set_xlabel("time (s)")
    ax.set_ylabel("rollouts (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"Distance of the tip to the target, {distance.shape[0]} rollouts")
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def gaussian_cost_quantiles(mean: np.ndarray, var: np.ndarray, alpha: float = ALPHA):
    """(lower, median, upper) of N(mean, var) clipped to [0, 1] (footnote 23)."""
    from scipy.stats import norm

    std = np.sqrt(np.maximum(var, 0.0))
    z = norm.ppf(1 - alpha)
    return tuple(np.clip(mean + s * z * std, 0.0, 1.0) for s in (-1.0, 0.0, 1.0))


def plot_cost_quantiles(pred_mean, pred_var, empirical, dt: float, path: Path) -> None:
    """Fig. 3.15: predicted versus empirical immediate-cost median and quantiles."""
    plt = _pyplot()
    times = np.arange(len(pred_mean)) * dt
    low, mid, high = gaussian_cost_quantiles(pred_mean, pred_var)
    e_low, e_mid, e_high = np.quantile(empirical, [ALPHA, 0.5, 1 - ALPHA], axis=0)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.fill_between(
        times,
        e_low,
        e_high,
        color="tab:red",
        alpha=0.25,
        label=f"empirical {ALPHA:g}-{1 - ALPHA:g} quantiles",
    )
    ax.plot(times, e_mid, color="tab:red", lw=2, label="empirical median")
    ax.plot(times, mid, color="tab:blue", lw=2, label="predicted median")
    ax.plot(
        times, low, color="tab:blue", ls="--", label=f"predicted {ALPHA:g}-{1 - ALPHA:g} quantiles"
    )
    ax.plot(times, high, color="tab:blue", ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("immediate cost")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"Predicted and empirical immediate cost, {empirical.shape[0]} rollouts")
    ax.legend(loc="upper right", frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_learning_progress(searches: list[dict[str, Any]], dt: float, path: Path) -> None:
    """Fig. 3.16: predicted cost (mean, 95 % error bars) and the next trial's incurred cost."""
    plt = _pyplot()
    count = len(searches)
    columns = min(4, count)
    rows = math.ceil(count / columns)
    fig, axes = plt.subplots(
        rows, columns, figsize=(3.4 * columns, 2.6 * rows), squeeze=False, sharey=True
    )
    for ax in axes.ravel()[count:]:
        ax.axis("off")
    for ax, search in zip(axes.ravel(), searches, strict=False):
        mean, var = search["cost_mean"], search["cost_var"]
        times = np.arange(len(mean)) * dt
        error = 2 * np.sqrt(np.maximum(var, 0.0))
        ax.errorbar(
            times,
            mean,
            yerr=error,
            color="tab:blue",
            lw=1.2,
            elinewidth=0.6,
            label="predicted (±2σ)",
        )
        incurred = search.get("incurred")
        if incurred is not None:
            ax.plot(np.arange(len(incurred)) * dt, incurred, color="c", lw=1.5, label="incurred")
        ax.axhline(0.0, color="k", ls="--", lw=0.6)
        ax.set_title(
            f"search {search['index']}: {search['experience']:.1f} s experience", fontsize=9
        )
        ax.set_ylim(-0.1, 1.2)
        ax.set_xlabel("time (s)", fontsize=8)
        ax.set_ylabel("immediate cost", fontsize=8)
        ax.tick_params(labelsize=7)
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.suptitle("Predicted cost and cost of the next trial, per policy search")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.legend(handles, labels, loc="upper right", fontsize=8, frameon=False, ncol=2)
    fig.savefig(path, dpi=110)
    plt.close(fig)


SUCCESS_COLOUR = "tab:green"
FAILURE_COLOUR = "tab:red"


def style_rate_axes(ax: Any, title: str) -> None:
    """Axes for rates of test rollouts: interaction time (s) against percent, 0-100 %."""
    ax.set_xlabel("interaction time the policy learned from (s)")
    ax.set_ylabel("test rollouts (%)")
    ax.set_ylim(-3, 103)
    ax.set_title(title)
    ax.grid(True, color="0.9", lw=0.6)


def draw_rate_curves(
    ax: Any,
    interaction_s: np.ndarray,
    success_rate: np.ndarray,
    failure_rate: np.ndarray,
    label_suffix: str = "",
) -> None:
    """Success and failure rates (fractions; a success rate of NaN everywhere is not drawn) in
    percent against the interaction time, one marker per search joined by lines."""
    x = np.asarray(interaction_s, dtype=float)
    success = np.asarray(success_rate, dtype=float)
    if not np.all(np.isnan(success)):
        ax.plot(
            x,
            100 * success,
            marker="o",
            color=SUCCESS_COLOUR,
            label=f"success rate{label_suffix}",
        )
    ax.plot(
        x,
        100 * np.asarray(failure_rate, dtype=float),
        marker="s",
        color=FAILURE_COLOUR,
        label=f"failure rate{label_suffix}",
    )


def mark_learned_after(ax: Any, learned_after_s: float | None, label: str | None = None) -> None:
    """A labelled vertical line at the interaction time the task was learned after (the report's
    "learned after": negligible error bars from then on); nothing if it was not learned."""
    if learned_after_s is None:
        return
    text = label if label is not None else f"learned after {learned_after_s:.1f} s"
    ax.axvline(learned_after_s, color="0.3", ls="--", lw=1.0, label=text)


def plot_learning_curve(curve: LearningCurve, learned_after_s: float | None, path: Path) -> None:
    """The learning curve of one run: each search's policy's success and failure rates on the
    curve's test rollouts against the interaction time it learned from, "learned after" marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    draw_rate_curves(ax, curve.interaction_s, curve.success_rate, curve.failure_rate)
    mark_learned_after(ax, learned_after_s)
    style_rate_axes(ax, f"Learning curve: every search's policy on {curve.rollouts} test rollouts")
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def curve_rows(curve: LearningCurve) -> list[str]:
    """The learning curve as a markdown table, one row per search."""
    rows = [
        "| search | interaction (s) | success rate | failure rate | V empirical | V predicted |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for search, seconds, success, failure, empirical, predicted in zip(
        curve.search.tolist(),
        curve.interaction_s.tolist(),
        curve.success_rate.tolist(),
        curve.failure_rate.tolist(),
        curve.V_empirical.tolist(),
        curve.V_predicted.tolist(),
        strict=True,
    ):
        success_text = "n/a" if math.isnan(success) else _format(success, percent=True)
        rows.append(
            f"| {search} | {seconds:.1f} | {success_text} | {_format(failure, percent=True)} "
            f"| {empirical:.3f} | {predicted:.3f} |"
        )
    return rows


def _format(value: Any, unit: str = "", percent: bool = False) -> str:
    if value is None or value == "":
        return "n/a"
    if percent:
        return f"{100 * float(value):.1f} %"
    return f"{float(value):.4g}{unit}"


def _index(value: Any) -> str:
    return "n/a" if value is None else str(int(value))


def summary_rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """The rows of Table 3.2 from an evaluation summary."""
    learned = "n/a"
    if summary.get("learned_after_s") is not None:
        learned = (
            f"after {summary['learned_after_s']:.1f} s ({summary['learned_after_trials']} trials)"
        )
    return [
        (
            "interaction time (before the tested policy)",
            _format(summary["interaction_time_s"], " s"),
        ),
        ("interaction time (with its trial)", _format(summary.get("total_interaction_s"), " s")),
        ("task learned (negligible error bars)", learned),
        (
            "every later trial succeeds from rollout",
            _index(summary.get("all_trials_successful_from")),
        ),
        ("run stopped by its rule after search", _index(summary.get("stopped_after_search"))),
        ("failure rate", _format(summary["failure_rate"], percent=True)),
        ("success rate", _format(summary["success_rate"], percent=True)),
        ("V(x0) predicted", _format(summary["V_predicted"])),
        ("V(x0) empirical", _format(summary["V_empirical"])),
        ("test rollouts", str(summary["rollouts"])),
    ]


def write_report(run: RunDirectory, out: Path) -> list[Path]:
    """Write the figures and ``summary.md`` of an evaluated run into ``out``; returns the paths.

    ``out`` is created if need be; one that cannot be (a file, a place without write access) or
    a file that cannot be written is a PilcoUserError.
    """
    if not run.has_evaluation():
        raise PilcoUserError(
            "the run has not been evaluated",
            where=str(run.path),
            fix="run `pilco evaluate` on it first",
        )
    prepare_report_directory(out)
    try:
        return _write_report(run, out)
    except OSError as error:
        raise report_write_error("the report", error, out) from error


def report_write_error(what: str, error: OSError, out: Path) -> PilcoUserError:
    """The one-line error of a report file that could not be written into ``out``."""
    return PilcoUserError(
        f"cannot write {what}: {error.strerror or error}",
        where=str(error.filename or out),
        fix=REPORT_DIRECTORY_FIX,
    )


REPORT_DIRECTORY_FIX = "pass --out a new directory, or an existing one you may write to"


def prepare_report_directory(out: Path) -> None:
    """Create the report directory ``out`` (and its parents), or refuse it in one line."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError as error:
        raise PilcoUserError("is not a directory", str(out), REPORT_DIRECTORY_FIX) from error
    except (OSError, ValueError) as error:
        reason = getattr(error, "strerror", None) or error
        raise PilcoUserError(
            f"cannot create the report directory: {reason}", str(out), REPORT_DIRECTORY_FIX
        ) from error
    if not os.access(out, os.W_OK | os.X_OK):
        raise PilcoUserError("the report directory is not writable", str(out), REPORT_DIRECTORY_FIX)


def _write_report(run: RunDirectory, out: Path) -> list[Path]:
    """The figures and ``summary.md`` of :func:`write_report`, into the existing ``out``."""
    from pilco_cli.context import run_context
    from pilco_cli.interaction import rollout_cost

    context = run_context(run)
    task = context.task
    with run.snapshot():  # the curve that belongs to this evaluation
        evaluation = run.evaluation()
        curve = run.evaluation_curve()
    summary = evaluation.summary
    written = []

    path = out / "distance_histogram.png"
    plot_distance_histogram(
        evaluation.distance, tuple(task.evaluation.distance_bins), context.dt, path
    )
    written.append(path)

    path = out / "cost_quantiles.png"
    plot_cost_quantiles(
        evaluation.predicted_cost_mean,
        evaluation.predicted_cost_var,
        evaluation.cost,
        context.dt,
        path,
    )
    written.append(path)

    rollouts = run.rollouts()
    experience = run.experience()
    trials = {r.policy_search: r for r in rollouts if r.kind == "policy"}
    searches = []
    for record in run.searches():
        trial = trials.get(record.index)
        searches.append(
            {
                "index": record.index,
                "experience": experience.before(record.index),
                "cost_mean": record.prediction.cost_mean,
                "cost_var": record.prediction.cost_var,
                "incurred": None if trial is None else rollout_cost(context, trial.states),
                "summary": record.summary,
            }
        )
    path = out / "learning_progress.png"
    plot_learning_progress(searches, context.dt, path)
    written.append(path)

    lines = [
        f"# {task.name}: evaluation of run `{run.path.name}`",
        "",
        f"Policy of search {summary['search']}, tested on {summary['rollouts']} rollouts "
        f"of {summary['evaluation_duration_s']:g} s from p(x0).",
        "",
        "| quantity | value |",
        "| --- | --- |",
    ]
    lines += [f"| {name} | {value} |" for name, value in summary_rows(summary)]
    lines += [
        "",
        "## Policy searches",
        "",
        "| search | training points | horizon (steps) | predicted V | final cost mean ± std "
        "| GP fit (s) | policy search (s) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in searches:
        row = s["summary"]
        lines.append(
            f"| {s['index']} | {row.n} | {row.horizon} | {row.predicted_V:.3f} | "
            f"{row.final_cost_mean:.3f} ± {row.final_cost_std:.3f} | "
            f"{row.gp_fit_seconds:.1f} | {row.policy_search_seconds:.1f} |"
        )
    lines += [
        "",
        "![distance histogram](distance_histogram.png)",
        "",
        "![cost quantiles](cost_quantiles.png)",
        "",
        "![learning progress](learning_progress.png)",
        "",
    ]
    if curve is not None:
        path = out / "learning_curve.png"
        plot_learning_curve(curve, summary.get("learned_after_s"), path)
        written.append(path)
        lines += [
            "## Learning curve",
            "",
            f"The policy of every search, tested on the same {curve.rollouts} rollouts "
            f"(test seed {curve.test_seed}); interaction: the time its policy learned from.",
            "",
            *curve_rows(curve),
            "",
            "![learning curve](learning_curve.png)",
            "",
        ]
    path = out / "summary.md"
    path.write_text("\n".join(lines))
    written.append(path)
    return written
