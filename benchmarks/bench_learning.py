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

A task that differs from another only in its name and a larger `policy_searches` (PS bounds the
loop of Algorithm 2 and nothing else) can go on from that task's runs instead of repeating them:
`--continue-from OTHER_TASK.yaml` copies each seed's run of OTHER_TASK (scratch, else its
checkpoint; finished or not, its evaluation dropped) under the new task and resumes it, and the
results row records `continued_from`.

A resumed run (from scratch, a checkpoint or `--continue-from`) whose stored task differs from the
task file is refused, unless the difference is in `AMENDABLE` settings (the restart patience) and
would have changed none of the stored searches: then the run's task is amended and the change
recorded in the run's `/amendments/` (see `amend_to_task`).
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
    task_path: Path,
    seed: int,
    figures_seed: int = 0,
    rerun: bool = False,
    continue_from: Path | None = None,
) -> dict:
    from pilco_cli.context import run_context
    from pilco_cli.durable import RUN_FILE
    from pilco_cli.evaluate import evaluate_run
    from pilco_cli.learn.loop import train
    from pilco_cli.report import write_report
    from pilco_cli.spec import dump_task, load_task, updated_task
    from pilco_cli.store import RunDirectory

    task = load_task(task_path)
    run_path = SCRATCH / run_name(task.name, seed)
    restore_checkpoint(run_path)
    continued_from = (
        None if continue_from is None else continue_run(run_path, task, continue_from, seed)
    )
    resumed = (run_path / RUN_FILE).exists()
    if resumed and rerun:
        # A finished (evaluated) run in scratch is the one being replaced, not one to resume.
        with RunDirectory.open(run_path) as previous:
            resumed = not previous.has_evaluation()
    if resumed:
        amend_to_task(run_path, updated_task(task, {"seed": seed}))
        run = RunDirectory.open(run_path, write=True)
    else:
        shutil.rmtree(run_path, ignore_errors=True)
        task = updated_task(task, {"seed": seed})
        run = RunDirectory.create(
            run_path, runs_root=SCRATCH, task_name=task.name, task_yaml=dump_task(task), seed=seed
        )
    with run:
        stored = run.attributes()  # already Python values (pilco_cli.h5tree.attributes_of)
        created_with = {name: stored[name] for name in ("software", "cpus") if name in stored}
        context = run_context(run)
        began = time.perf_counter()

        def progress(kind: str, data: dict) -> None:
            if kind == "search_done":
                print(
                    f"  seed {seed} search {data['search']}: n={data['n']} T={data['horizon']}"
                    f" A_T={data['final_cost_mean']:.3f}±{data['final_cost_std']:.3f} "
                    f"GP {data['gp_fit_seconds']:.0f}s policy {data['policy_search_seconds']:.0f}s"
                    f" ({time.perf_counter() - began:.0f}s)",
                    flush=True,
                )

        summaries = train(context, run, on_event=progress)
        train_seconds = time.perf_counter() - began
        began = time.perf_counter()
        result = evaluate_run(run)
        run.write_evaluation(result)
        evaluate_seconds = time.perf_counter() - began
        if seed == figures_seed:
            figures = RESULTS / task.name
            write_report(run, figures)
    stages = {
        "gp_fit_s": sum(float(s.gp_fit_seconds) for s in summaries),
        "policy_search_s": sum(float(s.policy_search_seconds) for s in summaries),
        "prediction_s": sum(float(s.prediction_seconds) for s in summaries),
    }
    return {
        "seed": seed,
        **result.summary,
        # A resumed run's own clock measures only its remainder: its wall time is then the sum
        # of the stages stored in the run (the rollouts' few seconds are not among them).
        "train_wall_s": sum(stages.values()) if resumed else train_seconds,
        "resumed": resumed,
        **({"continued_from": continued_from} if continued_from else {}),
        "evaluate_wall_s": evaluate_seconds,
        **stages,
        # Versions and CPUs the run was created with (absent in runs older than the record).
        **created_with,
    }


def save_checkpoint(run_path: Path) -> Path:
    """Copy an unfinished scratch run's ``task.yaml`` and ``run.h5`` to ``benchmarks/checkpoints/``
    (through a temporary name, so an interrupted copy never looks like a checkpoint)."""
    from pilco_cli.durable import RUN_FILE, TASK_FILE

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
    from pilco_cli.durable import RUN_FILE

    source = CHECKPOINTS / run_path.name
    if (run_path / RUN_FILE).exists() or not (source / RUN_FILE).exists():
        return False
    shutil.rmtree(run_path, ignore_errors=True)
    shutil.copytree(source, run_path)
    print(f"  resuming {run_path.name} from {source}", flush=True)
    return True


def continue_run(run_path: Path, task, source_task_path: Path, seed: int) -> str | None:
    """Start the missing scratch run ``run_path`` of ``task`` from a copy of seed ``seed``'s run
    of the task at ``source_task_path``, which must differ from ``task`` only in its name and a
    smaller or equal ``policy_searches`` (and in ``AMENDABLE`` settings, which the copy takes from
    the source for ``amend_to_task`` to change). Returns the source run's name, or None when
    ``run_path`` already exists or the source has no run of that seed."""
    from pilco_cli.durable import LOCK_FILE, RUN_FILE, TASK_FILE
    from pilco_cli.spec import dump_task, load_task, updated_task
    from pilco_cli.store import RunDirectory

    if (run_path / RUN_FILE).exists():
        return None
    source_task = load_task(source_task_path)
    source_name = run_name(source_task.name, seed)
    source = SCRATCH / source_name
    if not (source / RUN_FILE).exists():
        source = CHECKPOINTS / source_name
    if not (source / RUN_FILE).exists():
        return None
    differing = task_differences(task, source_task) - {"name", "policy_searches", "seed"}
    if differing - AMENDABLE:
        raise SystemExit(f"--continue-from: the tasks differ in {', '.join(sorted(differing))}")
    if task.policy_searches < source_task.policy_searches:
        raise SystemExit("--continue-from: the new task has fewer policy searches")
    # The copy takes the source's amendable settings; `amend_to_task` then changes them, checked
    # against the stored searches and recorded in the run.
    source_settings = settings(source_task)
    renamed = updated_task(
        task, {"seed": seed, **{path: source_settings[path] for path in differing & AMENDABLE}}
    )
    staging = SCRATCH / f".{run_path.name}.continuing"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for name in (RUN_FILE, TASK_FILE):
        shutil.copy2(source / name, staging / name)
    with RunDirectory.open(staging, write=True) as run:  # a layout 1 source is rebuilt here
        run.replace_task(dump_task(renamed), task=task.name, continued_from=source_name)
        drop_evaluation(run)
    (staging / LOCK_FILE).unlink(missing_ok=True)
    shutil.rmtree(run_path, ignore_errors=True)
    staging.rename(run_path)
    print(f"  {run_path.name} continues {source}", flush=True)
    return source_name


# Settings whose change during a run leaves its stored searches as they are, when the check in
# `amend_to_task` passes: the restart patience only decides whether fresh restarts run, and a
# search whose warm start won would have found the same policy without them (the restarts draw
# from their own random stream, and nothing else reads their results).
AMENDABLE = {"optimizer.restart_patience"}


def settings(task) -> dict:
    """Every setting of a resolved task by its dotted path (``"optimizer.restart_patience"``)."""

    def flat(tree: dict, prefix: str) -> dict:
        leaves = {}
        for key, value in tree.items():
            if isinstance(value, dict):
                leaves.update(flat(value, f"{prefix}{key}."))
            else:
                leaves[f"{prefix}{key}"] = value
        return leaves

    return flat(task.model_dump(mode="json"), "")


def task_differences(task, other) -> set[str]:
    """The dotted paths of the settings in which two tasks differ."""
    mine, theirs = settings(task), settings(other)
    return {path for path in mine.keys() | theirs.keys() if mine.get(path) != theirs.get(path)}


def amend_to_task(run_path: Path, task) -> str | None:
    """Bring a resumed run's stored task to ``task`` (its seed set) when they differ only in
    ``AMENDABLE`` settings and the new settings would have made the same choices for every stored
    search: each search ran the restarts the new rule asks for, or its warm start won. Records the
    amendment in the run (``/amendments/``) and returns its reason; refuses any other change."""
    from pilco_cli.durable import TASK_FILE
    from pilco_cli.learn.loop import restarts_for_next_search
    from pilco_cli.spec import dump_task, load_task
    from pilco_cli.store import RunDirectory

    stored_task = load_task(run_path / TASK_FILE)
    differing = task_differences(task, stored_task)
    if not differing:
        return None
    if differing - AMENDABLE:
        raise SystemExit(
            f"{run_path.name}: the task file differs from the run's task in "
            f"{', '.join(sorted(differing - AMENDABLE))}; resume it with the task it was made with"
        )
    with RunDirectory.open(run_path, write=True) as run:
        summaries = run.search_summaries()
        for index, summary in enumerate(summaries):
            wanted = restarts_for_next_search(summaries[:index], task)
            ran, winner = int(summary.restarts), int(summary.winner)
            if wanted != ran and not (wanted == 0 and winner == 0):
                raise SystemExit(
                    f"{run_path.name}: search {index} ran {ran} restarts and kept start "
                    f"{winner}; the new task would have run {wanted}, so it cannot be amended"
                )
        before, after = settings(stored_task), settings(task)
        changes = ", ".join(f"{path} {before[path]} -> {after[path]}" for path in sorted(differing))
        reason = (
            f"after search {len(summaries)}: {changes}; every stored search ran the restarts the "
            "new setting asks for or was won by its warm start, so none would have changed"
        )
        amend_task(run, dump_task(task), reason)
    print(f"  {run_path.name}: task amended ({reason})", flush=True)
    return reason


def amend_task(run, task_yaml: str, reason: str) -> None:
    """Replace the run's task file by ``task_yaml`` and record ``reason`` as the run's next
    amendment (with the replaced text), for a change of task that leaves every stored result as
    it is; the caller is responsible for checking that.

    The task file is swapped in atomically after the record (with the new task's fingerprint) is
    committed; after a stop in between, opening the run finishes the swap.
    """
    from pilco_cli.durable import TEMP_SUFFIX, fsync_path, write_text_durably
    from pilco_cli.record import Amendment

    run.append_amendment(Amendment(reason, run.task_yaml(), task_yaml))
    temporary = run.task_file.with_name(run.task_file.name + TEMP_SUFFIX)
    write_text_durably(temporary, task_yaml)
    os.replace(temporary, run.task_file)
    fsync_path(run.path)


def drop_evaluation(run) -> None:
    """Remove the run's evaluation, if any, in one atomic step (the file repacked without it)."""
    from pilco_cli.record import EVALUATION

    if run.has_evaluation():
        run.files.commit(lambda handle: None, replacing=EVALUATION)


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
    parser.add_argument(
        "--continue-from",
        type=Path,
        help="a task that differs from TASK only in its name and fewer policy searches: each "
        "seed whose run is missing starts from a copy of that task's run of the seed",
    )
    args = parser.parse_args()
    from pilco_cli.spec import load_task

    name = load_task(args.task).name
    if args.rewrite:
        write_results(name, [], report_values(name))
        return
    if args.checkpoint:
        from pilco_cli.durable import RUN_FILE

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
        row = train_and_evaluate(args.task, seed, args.figures_seed, args.rerun, args.continue_from)
        write_results(name, [row], report_values(name))
        shutil.rmtree(CHECKPOINTS / run_name(name, seed), ignore_errors=True)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
