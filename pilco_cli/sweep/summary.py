"""The report of a sweep: statistics over seeds per variant, and learning curves.

``pilco report SWEEP_DIR`` reads every complete run of the sweep from its run files (the evaluation
summary and the learning curve of ``/evaluation/curve/``) and its training wall time from the
manifest (the worker's clock, summed over the attempts of a resumed run), and writes to
``SWEEP_DIR/report/`` (or ``--out``):

- ``summary.md`` and ``summary.json``: per variant, over its complete seeds, the median,
  interquartile range (25th-75th percentile), minimum and maximum of the success and failure
  rates, the interaction time (before the tested policy, and in all), "learned after", "95 %
  success after" (the interaction the first policy whose tested success on the learning curve
  reached 95 % learned from) and "95 % success after training" (the training time spent up to
  that policy, below), the predicted and empirical V and the training wall time; a seed
  that never learned or never reached 95 % counts as "never" (+inf) there. Where the task
  names the report's table it reproduces (``reproduces``), the table's row stands beside ours.
  The runs that are not complete are listed with their state;
- ``learning_curves.png``: success rate (and failure rate) against interaction time, the median
  and interquartile band over seeds per variant. A seed's curve is a step function: at
  interaction t it is the rate of the policy learned from the most experience up to t, and after
  its last search it keeps its last value. A second row draws the same rates against training
  time: the computation of the searches up to the policy's (GP fits, policy searches and their
  predictions, summed from the run's search records), so that variants of different cost (a
  sampled propagation against moment matching, say) compare at equal computation. "95 %
  success after training" is that time for the first policy that reached 95 %. Variants of one
  sweep run side by side (every variant of a seed before the next seed), under the same load;
  training times of different sweeps compare only where their machines' loads did.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from pilco_cli.spec import parse_task
from pilco_cli.spec.report_tables import REPORT_TABLES
from pilco_cli.sweep.manifest import COMPLETE, Manifest, read_manifest

METRICS = (
    ("success_rate", "success", "percent"),
    ("failure_rate", "failure", "percent"),
    ("interaction_time_s", "interaction (s)", "seconds"),
    ("total_interaction_s", "total interaction (s)", "seconds"),
    ("learned_after_s", "learned after (s)", "seconds"),
    ("success_mark_after_s", "95 % success after (s)", "seconds"),
    ("success_mark_training_s", "95 % success after training (s)", "seconds"),
    ("V_predicted", "V predicted", "number"),
    ("V_empirical", "V empirical", "number"),
    ("train_wall_s", "training wall time (s)", "seconds"),
)
SUCCESS_MARK = 0.95  # "95 % success after": the first search whose tested success reaches it
REFERENCE_KEYS = {
    "success_rate": "success_rate",
    "failure_rate": "failure_rate",
    "interaction_time_s": "interaction_time_s",
    "learned_after_s": "learned_after_s",
    "V_empirical": "V",
}


def statistics(values: list[float | None]) -> dict[str, Any]:
    """Median, quartiles, minimum and maximum of ``values`` (None counts as +inf: never)."""
    numbers = np.array([math.inf if v is None else float(v) for v in values], dtype=np.float64)
    numbers = numbers[~np.isnan(numbers)]
    if numbers.size == 0:
        return {"n": 0, "median": None, "q25": None, "q75": None, "min": None, "max": None}
    with np.errstate(invalid="ignore"):  # interpolating between two infs gives nan: never
        quantiles = np.quantile(numbers, [0.25, 0.5, 0.75], method="linear")
    q25, median, q75 = np.where(np.isnan(quantiles), math.inf, quantiles)
    return {
        "n": int(numbers.size),
        "median": _finite(median),
        "q25": _finite(q25),
        "q75": _finite(q75),
        "min": _finite(numbers.min()),
        "max": _finite(numbers.max()),
    }


def _finite(value: float) -> float | str:
    return float(value) if math.isfinite(value) else "never"


def collect_runs(sweep_dir: Path, manifest: Manifest) -> list[dict[str, Any]]:
    """Every complete run of the sweep: variant, seed, evaluation summary (from its run file),
    training wall time (from the manifest), learning curve (None if it has none) and
    ``training_s``, the training time up to each curve entry's search (None without a curve)."""
    from pilco_cli.store import RunDirectory

    runs = []
    for entry in manifest.runs:
        if entry.state != COMPLETE:
            continue
        with RunDirectory.open(sweep_dir / entry.directory) as run:
            summary = dict(run.evaluation().summary)
            curve = run.evaluation_curve()
            training = training_seconds(run.search_summaries())
        training_s = None
        if curve is not None:
            training_s = np.array([training[int(k)] for k in curve.search])
        summary["train_wall_s"] = (entry.result or {}).get("train_wall_s")
        summary["success_mark_after_s"] = success_mark_after(curve)
        summary["success_mark_training_s"] = success_mark_after(curve, along=training_s)
        runs.append(
            {
                "variant": entry.variant,
                "seed": entry.seed,
                "summary": summary,
                "curve": curve,
                "training_s": training_s,
            }
        )
    return runs


def training_seconds(summaries) -> dict[int, float]:
    """Per search index: the computation spent up to and including that search (its GP fit,
    policy search and prediction, and those of every earlier search), in seconds."""
    total, spent = 0.0, {}
    for summary in sorted(summaries, key=lambda s: s.search):
        total += summary.gp_fit_seconds + summary.policy_search_seconds
        total += summary.prediction_seconds
        spent[int(summary.search)] = total
    return spent


def success_mark_after(curve, mark: float = SUCCESS_MARK, along=None) -> float | None:
    """The interaction time the first policy with a tested success rate of at least ``mark``
    learned from (the learning curve's entry), or None: no search reached it, or the run has no
    curve or no success rate. ``along``: another axis per curve entry to read it from (the
    training time)."""
    if curve is None:
        return None
    axis = np.asarray(curve.interaction_s if along is None else along, dtype=float)
    reached = np.flatnonzero(np.asarray(curve.success_rate, dtype=float) >= mark)
    return float(axis[reached[0]]) if reached.size else None


def variant_statistics(runs: list[dict[str, Any]], variant: str) -> dict[str, Any]:
    """The statistics of every metric over the complete seeds of ``variant``."""
    chosen = [r for r in runs if r["variant"] == variant]
    return {
        "seeds": [r["seed"] for r in chosen],
        **{key: statistics([r["summary"].get(key) for r in chosen]) for key, _, _ in METRICS},
    }


def step_curves(curves: list[tuple[np.ndarray, np.ndarray]], grid: np.ndarray) -> np.ndarray:
    """(seeds, len(grid)) values of each seed's step curve on ``grid`` (module docstring); NaN
    before a seed's first search."""
    table = np.full((len(curves), len(grid)), np.nan)
    for row, (interaction, rate) in enumerate(curves):
        order = np.argsort(interaction, kind="stable")
        interaction, rate = np.asarray(interaction)[order], np.asarray(rate)[order]
        index = np.searchsorted(interaction, grid, side="right") - 1
        known = index >= 0
        table[row, known] = rate[index[known]]
    return table


def _format(stats: dict[str, Any], kind: str) -> str:
    if stats["n"] == 0:
        return "n/a"

    def show(value: Any) -> str:
        if value == "never" or value is None:
            return "never"
        if kind == "percent":
            return f"{100 * value:.1f} %"
        return f"{value:.1f}" if kind == "seconds" else f"{value:.3g}"

    return (
        f"{show(stats['median'])} [{show(stats['q25'])}, {show(stats['q75'])}] "
        f"min {show(stats['min'])} max {show(stats['max'])}"
    )


def _reference_cell(table: dict[str, Any], key: str, kind: str) -> str:
    name = REFERENCE_KEYS.get(key)
    value = None if name is None else table.get(name)
    if value is None:
        return ""
    if kind == "percent":
        return f"{100 * value:.1f} %"
    if key == "learned_after_s" and table.get("learned_after_trials"):
        return f"{value:g} ({table['learned_after_trials']} trials)"
    return f"{value:g}"


def plot_learning_curves(by_variant: dict[str, list[dict[str, Any]]], path: Path) -> None:
    """Median and interquartile band over seeds of success and failure rate against
    interaction time (top) and training time (bottom), one colour per variant (module
    docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.2), sharex="row")
    for colour, (variant, runs) in zip(plt.cm.tab10.colors, by_variant.items(), strict=False):
        with_curve = [r for r in runs if r["curve"] is not None]
        if not with_curve:
            continue
        label = f"{variant} (median of {len(with_curve)} seeds, IQR band)"
        for row, axis_of in enumerate(
            (lambda r: r["curve"].interaction_s, lambda r: r["training_s"])
        ):
            axes_values = [np.asarray(axis_of(r), dtype=float) for r in with_curve]
            grid = np.unique(np.concatenate(axes_values))
            for ax, field in zip(axes[row], ("success_rate", "failure_rate"), strict=True):
                table = step_curves(
                    [
                        (values, np.asarray(getattr(r["curve"], field)))
                        for values, r in zip(axes_values, with_curve, strict=True)
                    ],
                    grid,
                )
                keep = np.sum(~np.isnan(table), axis=0) > 0
                with np.errstate(all="ignore"):
                    low, mid, high = np.nanquantile(table[:, keep], [0.25, 0.5, 0.75], axis=0)
                ax.step(grid[keep], 100 * mid, where="post", color=colour, lw=2, label=label)
                ax.fill_between(
                    grid[keep], 100 * low, 100 * high, step="post", color=colour, alpha=0.2, lw=0
                )
    for row, axis_name in enumerate(("interaction time (s)", "training time (s)")):
        for ax, what in zip(axes[row], ("success", "failure"), strict=True):
            ax.set_xlabel(axis_name)
            if row == 1:  # variants may differ in cost by orders of magnitude
                ax.set_xscale("log")
            ax.set_ylabel(f"{what} rate (%)")
            ax.set_ylim(-2, 102)
            ax.grid(alpha=0.3)
    axes[0, 0].set_title("Success of each search's policy over seeds")
    axes[0, 1].set_title("Failure of each search's policy over seeds")
    axes[1, 0].set_title("The same against the computation spent (log scale)")
    axes[0, 0].legend(loc="lower right", fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def machine_line(manifest: Manifest) -> str:
    """Where the numbers come from: the CPUs, the load when written, the sweep's wall time."""
    import os
    import platform

    from pilco_cli._jax import device_description
    from pilco_cli.store import processor_description, usable_cpus

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    hours = manifest.wall_s / 3600
    return (
        f"Machine: {usable_cpus()} CPUs ({platform.machine()}; {processor_description()}), "
        f"JAX device {device_description()}, load average {load:.2f} when "
        f"written; {manifest.cpus_per_run} CPU(s) per run; the sweep's wall time "
        f"{hours:.2f} h (summed over its drivers). Training wall times are each run's own clock."
    )


def write_sweep_report(sweep_dir: Path, out: Path) -> list[Path]:
    """Write ``summary.md``, ``summary.json`` and ``learning_curves.png`` of the sweep in
    ``sweep_dir`` into the existing directory ``out``; returns the paths written."""
    manifest = read_manifest(sweep_dir)
    runs = collect_runs(sweep_dir, manifest)
    task = parse_task(manifest.task_yaml, f"{sweep_dir}/sweep.json")
    table = REPORT_TABLES.get(task.reproduces) if task.reproduces else None
    variants = [v["name"] for v in manifest.variants]
    result: dict[str, Any] = {
        "task": manifest.task_name,
        "set": manifest.set,
        "grid": manifest.grid,
        "machine": machine_line(manifest),
        "sweep_wall_s": manifest.wall_s,
        "reproduces": task.reproduces,
        "report_row": table,
        "variants": {},
        "incomplete": [
            {"run": e.key, "state": e.state, "error": e.error}
            for e in manifest.runs
            if e.state != COMPLETE
        ],
    }
    lines = [f"# Sweep of {manifest.task_name}", "", machine_line(manifest), ""]
    settings = ", ".join(f"`{k}={json.dumps(v)}`" for k, v in manifest.set.items()) or "none"
    lines += [f"Task file `{manifest.task_file}`; settings of every variant: {settings}.", ""]
    lines += [
        "Per variant, over its complete seeds: median [25th, 75th percentile], minimum and "
        "maximum. A seed that never learned counts as 'never' in 'learned after'.",
        "",
    ]
    for variant in variants:
        stats = variant_statistics(runs, variant)
        entry = next(v for v in manifest.variants if v["name"] == variant)
        result["variants"][variant] = {"settings": entry["settings"], **stats}
        lines += [f"## {variant}", ""]
        if entry["error"]:
            lines += [f"Not a valid task: {entry['error']}", ""]
            continue
        seeds = ", ".join(str(s) for s in stats["seeds"]) or "none"
        lines += [f"Complete seeds: {seeds}.", ""]
        header = "| quantity | ours over seeds |"
        rule = "| --- | --- |"
        if table is not None:
            header += f" report (Table {task.reproduces}) |"
            rule += " --- |"
        lines += [header, rule]
        for key, name, kind in METRICS:
            row = f"| {name} | {_format(stats[key], kind)} |"
            if table is not None:
                row += f" {_reference_cell(table, key, kind)} |"
            lines.append(row)
        lines += [
            "",
            "| seed | success | failure | interaction (s) | learned after (s) | V pred | V emp "
            "| train wall (s) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for run in (r for r in runs if r["variant"] == variant):
            s = run["summary"]
            rate = "n/a" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f} %"
            learned = "never" if s["learned_after_s"] is None else f"{s['learned_after_s']:.1f}"
            wall = "n/a" if s["train_wall_s"] is None else f"{s['train_wall_s']:.0f}"
            lines.append(
                f"| {run['seed']} | {rate} | {100 * s['failure_rate']:.1f} % | "
                f"{s['interaction_time_s']:.1f} | {learned} | {s['V_predicted']:.2f} | "
                f"{s['V_empirical']:.2f} | {wall} |"
            )
        lines.append("")
    if result["incomplete"]:
        lines += ["## Runs not complete", ""]
        lines += [
            f"- {r['run']}: {r['state']}" + (f" ({r['error']})" if r["error"] else "")
            for r in result["incomplete"]
        ]
        lines.append("")
    lines += ["![learning curves](learning_curves.png)", ""]
    written = []
    path = out / "learning_curves.png"
    by_variant = {v: [r for r in runs if r["variant"] == v] for v in variants}
    plot_learning_curves(by_variant, path)
    written.append(path)
    path = out / "summary.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    written.append(path)
    path = out / "summary.json"
    path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    written.append(path)
    return written
