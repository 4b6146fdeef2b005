"""Learning benchmark: train and evaluate a task for several seeds and record the report's rows.

    python benchmarks/bench_learning.py tasks/cartpole.yaml --seeds 0 1 2 3 4

For each seed: `pilco train` (Algorithm 2), `pilco evaluate` with the task's 1,000 rollouts
(Algorithm 3), and the figures of seed 0 or of `--figures-seed S` (`pilco report`). Results go to
`benchmarks/results/<task>.json` and `<task>.md` after every seed (so a long benchmark can be
stopped and restarted: completed seeds are read back, an interrupted run is resumed). Run
directories live in `benchmarks/scratch/` (git-ignored).

A run that outlasts a working session can be carried to the next one in git:
`--checkpoint --seeds S` copies the unfinished scratch runs of those seeds (their `task.yaml` and
a committed state of `run.h5`, whose writes are atomic replacements, so a copy taken while the run
is training is consistent) to `benchmarks/checkpoints/<task>-seed<S>/`. A later benchmark of the
same seed whose scratch run is missing resumes from there, and a seed that finishes deletes its
checkpoint.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
SCRATCH = HERE / "scratch"
CHECKPOINTS = HERE / "checkpoints"
NOTES = HERE / "notes"  # <task>.md: remarks appended to the results table (how seeds were run)


def run_name(task_name: str, seed: int) -> str:
    """The name of a seed's run directory in scratch and in checkpoints."""
    return f"{task_name}-seed{seed}"


def train_and_evaluate(
    task_path: Path, seed: int, figures_seed: int = 0, rerun: bool = False
) -> dict:
    from pilco_cli.evaluate import evaluate_run, run_context, store_evaluation
    from pilco_cli.learn.loop import train
    from pilco_cli.report import write_report
    from pilco_cli.spec import dump_task, load_task
    from pilco_cli.store import RUN_FILE, RunDirectory

    task = load_task(task_path)
    run_path = SCRATCH / run_name(task.name, seed)
    restore_checkpoint(run_path)
    resumed = (run_path / RUN_FILE).exists()
    if resumed and rerun:
        # A finished (evaluated) run in scratch is the one being replaced, not one to resume.
        with RunDirectory.open(run_path) as previous:
            resumed = not previous.has_group("evaluation")
    if resumed:
        run = RunDirectory.open(run_path, write=True)
    else:
        shutil.rmtree(run_path, ignore_errors=True)
        task = task.updated({"seed": seed})
        run = RunDirectory.create(
            run_path, runs_root=SCRATCH, task_name=task.name, task_yaml=dump_task(task), seed=seed
        )
    with run:
        context = run_context(run)
        began = time.perf_counter()

        def progress(kind: str, data: dict) -> None:
            if kind == "search_done":
                print(
                    f"  seed {seed} search {data['search'] + 1}: n={data['n']} T={data['horizon']}"
                    f" A_T={data['final_cost_mean']:.3f}±{data['final_cost_std']:.3f} "
                    f"GP {data['gp_fit_seconds']:.0f}s policy {data['policy_search_seconds']:.0f}s"
                    f" ({time.perf_counter() - began:.0f}s)",
                    flush=True,
                )

        summaries = train(context, run, on_event=progress)
        train_seconds = time.perf_counter() - began
        began = time.perf_counter()
        result = evaluate_run(run)
        store_evaluation(run, result)
        evaluate_seconds = time.perf_counter() - began
        if seed == figures_seed:
            figures = RESULTS / task.name
            write_report(run, figures)
    stages = {
        "gp_fit_s": sum(float(s["gp_fit_seconds"]) for s in summaries),
        "policy_search_s": sum(float(s["policy_search_seconds"]) for s in summaries),
        "prediction_s": sum(float(s["prediction_seconds"]) for s in summaries),
    }
    return {
        "seed": seed,
        **result.summary,
        # A resumed run's own clock measures only its remainder: its wall time is then the sum
        # of the stages stored in the run (the rollouts' few seconds are not among them).
        "train_wall_s": sum(stages.values()) if resumed else train_seconds,
        "resumed": resumed,
        "evaluate_wall_s": evaluate_seconds,
        **stages,
    }


def save_checkpoint(run_path: Path) -> Path:
    """Copy an unfinished scratch run's ``task.yaml`` and ``run.h5`` to ``benchmarks/checkpoints/``
    (through a temporary name, so an interrupted copy never looks like a checkpoint)."""
    from pilco_cli.store import RUN_FILE, TASK_FILE

    target = CHECKPOINTS / run_path.name
    staging = CHECKPOINTS / f".{run_path.name}.partial"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for name in (TASK_FILE, RUN_FILE):
        shutil.copy2(run_path / name, staging / name)
    shutil.rmtree(target, ignore_errors=True)
    staging.rename(target)
    return target


def restore_checkpoint(run_path: Path) -> bool:
    """Put a checkpointed run back into scratch when scratch has no run of that name."""
    from pilco_cli.store import RUN_FILE

    source = CHECKPOINTS / run_path.name
    if (run_path / RUN_FILE).exists() or not (source / RUN_FILE).exists():
        return False
    shutil.rmtree(run_path, ignore_errors=True)
    shutil.copytree(source, run_path)
    print(f"  resuming {run_path.name} from {source}", flush=True)
    return True


def write_results(task_name: str, new_rows: list[dict], report_text: str) -> list[dict]:
    """Merge ``new_rows`` into the results file by seed (several benchmark processes may share
    it, one per seed) and rewrite the markdown table; returns all rows."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{task_name}.json"
    rows = {row["seed"]: row for row in (json.loads(path.read_text()) if path.exists() else [])}
    rows.update({row["seed"]: row for row in new_rows})
    rows = [rows[seed] for seed in sorted(rows)]
    temporary = path.with_suffix(f".{os.getpid()}.tmp")
    temporary.write_text(json.dumps(rows, indent=2))
    temporary.replace(path)
    load = os.getloadavg()[0]
    lines = [
        f"# Learning benchmark: {task_name}",
        "",
        f"{len(rows)} seed(s), each trained with Algorithm 2 and evaluated on its task's test "
        f"rollouts. Machine: {os.cpu_count()} cores ({platform.machine()}), load average "
        f"{load:.2f} when written. The report's values: {report_text}.",
        "",
        "Interaction: the experience the final policy was learned from (the report's accounting), "
        "and in brackets the total with the final policy's own trial.",
        "",
        "| seed | interaction (s) | learned after (s / trials) | success | failure | V pred | "
        "V emp | train wall (s) | GP fit (s) | policy search (s) | evaluate (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        learned = (
            "n/a"
            if r["learned_after_s"] is None
            else f"{r['learned_after_s']:.1f} / {r['learned_after_trials']}"
        )
        success = "n/a" if r["success_rate"] is None else f"{100 * r['success_rate']:.1f} %"
        lines.append(
            f"| {r['seed']} | {r['interaction_time_s']:.1f} ({r['total_interaction_s']:.1f}) | "
            f"{learned} | {success} | "
            f"{100 * r['failure_rate']:.1f} % | {r['V_predicted']:.2f} | {r['V_empirical']:.2f} | "
            f"{r['train_wall_s']:.0f} | {r['gp_fit_s']:.0f} | {r['policy_search_s']:.0f} | "
            f"{r['evaluate_wall_s']:.0f} |"
        )
    notes = NOTES / f"{task_name}.md"
    if notes.exists():
        lines += ["", notes.read_text().rstrip()]
    (RESULTS / f"{task_name}.md").write_text("\n".join(lines) + "\n")
    return rows


REPORT_VALUES = {
    "cartpole": "interaction 46.1 s, learned after 22.2 s (8 trials), success 98.3 %, "
    "failure 1.5 %, V = 8.0 (Table 3.2)",
    "cartpole-first-order-hold": "interaction 57.8 s, learned after 17.2 s (5 trials), "
    "success 91.8 %, failure 7.6 %, V = 10.5 (Table 3.3)",
    "pendubot-two-actuators": "interaction 192.9 s, learned after 40 s (10 trials), success "
    "98.5 %, failure 1.5 % (Table 3.10)",
    "pendubot": "interaction 136 s, learned after 85.8 s, success 94 %, failure 5.4 % (Table 3.9)",
    "cartdouble": "interaction 98.85 s, learned after 84 s, success 99.1 %, failure 0.9 % "
    "(Table 3.11)",
    "unicycle": "interaction 32.85 s, learned after 17.75 s (23 trials), success 93.2 %, "
    "falls 6.8 %, V = 6.02 (Table 3.12)",
}


def report_values(task_name: str) -> str:
    """The report's values for a task or for a variant named after it (``unicycle-full-state``)."""
    matches = [key for key in REPORT_VALUES if task_name == key or task_name.startswith(key + "-")]
    return REPORT_VALUES[max(matches, key=len)] if matches else "see the report"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", type=Path)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument(
        "--rewrite", action="store_true", help="only rewrite <task>.md from <task>.json and notes"
    )
    parser.add_argument(
        "--rerun",
        action="store_true",
        help="train the given seeds again even if <task>.json has them (their rows are replaced "
        "when the new runs finish; an unfinished run in benchmarks/scratch/ is resumed, a "
        "finished one is trained afresh)",
    )
    parser.add_argument(
        "--checkpoint",
        action="store_true",
        help="only copy the unfinished scratch runs of the given seeds to benchmarks/checkpoints/ "
        "(committed, so that the next working session can resume them)",
    )
    parser.add_argument(
        "--figures-seed",
        type=int,
        default=0,
        help="the seed whose run draws benchmarks/results/<task>/ (default 0); set it to a seed "
        "not being run to keep the committed figures",
    )
    args = parser.parse_args()
    from pilco_cli.spec import load_task

    name = load_task(args.task).name
    if args.rewrite:
        write_results(name, [], report_values(name))
        return
    if args.checkpoint:
        from pilco_cli.store import RUN_FILE

        for seed in args.seeds:
            run_path = SCRATCH / run_name(name, seed)
            if (run_path / RUN_FILE).exists():
                print(f"{run_path.name} -> {save_checkpoint(run_path)}")
        return
    previous = RESULTS / f"{name}.json"
    done = {row["seed"] for row in json.loads(previous.read_text())} if previous.exists() else set()
    if args.rerun:
        done = set()
    for seed in args.seeds:
        if seed in done:
            continue
        print(f"{name}: seed {seed}", flush=True)
        row = train_and_evaluate(args.task, seed, args.figures_seed, args.rerun)
        write_results(name, [row], report_values(name))
        shutil.rmtree(CHECKPOINTS / run_name(name, seed), ignore_errors=True)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
