"""Fork a run after one of its policy searches, with changed settings, to continue it (issue 32).

    python benchmarks/fork_run.py RUN_DIR --after-search K OUT_DIR [--set key.path=value ...]
    pilco train --resume OUT_DIR

OUT_DIR is a new run of RUN_DIR's task with the ``--set`` changes (the dotted paths of ``pilco
sweep --set``) and the same seed, holding RUN_DIR's random rollouts, its policy searches 0..K and
their trials. Resumed, it goes on from search K + 1 with the changed settings, on the very data
and models the original run had then: a setting's effect on a run that went wrong (a search
stuck from search K on, say) is tested without waiting for a seed to go wrong again, which on
another machine it may not (benchmarks/notes/reproducibility.md). The evaluation is not copied.

The horizon of search K + 1 is the one search K chose (Algorithm 2, line 9) clamped into the
changed task's horizon, from ``horizon.initial`` to ``horizon.max``: a fork with ``--set
horizon.initial=6.3 --set horizon.max=6.3`` goes on at 6.3 s.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def fork_run(run_dir: Path, after_search: int, out_dir: Path, settings: dict) -> Path:
    """Create ``out_dir`` (module docstring); returns it."""
    from pilco_cli.context import create_run, run_context
    from pilco_cli.errors import PilcoUserError
    from pilco_cli.spec import parse_task, updated_task
    from pilco_cli.store import RunDirectory

    with RunDirectory.open(run_dir) as source:
        task = parse_task(source.task_yaml(), str(run_dir / "task.yaml"))
        seed = int(source.attributes()["seed"])
        indices = source.search_indices()
        if after_search not in indices:
            raise PilcoUserError(
                f"--after-search {after_search}: the run stores searches {indices}",
                where=str(run_dir),
                fix="name one of its stored searches",
            )
        searches = [source.search(index) for index in indices if index <= after_search]
        rollouts = [
            r for r in source.rollouts() if r.kind == "random" or r.policy_search <= after_search
        ]
    forked = create_run(updated_task(task, settings, "--set"), out_dir, seed=seed)
    try:
        context = run_context(forked)
        last = searches[-1].summary
        horizon = min(max(int(last.next_horizon), context.initial_horizon), context.max_horizon)
        searches[-1] = searches[-1]._replace(summary=last._replace(next_horizon=horizon))
        for rollout in rollouts:
            forked.append_rollout(rollout)
        for search in searches:
            forked.write_search(search)
    finally:
        forked.close()
    return out_dir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--after-search", type=int, required=True)
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--set", dest="settings", action="append", default=[])
    args = parser.parse_args()

    from pilco_cli.errors import PilcoUserError
    from pilco_cli.sweep.plan import parse_settings

    try:
        out = fork_run(args.run_dir, args.after_search, args.out_dir, parse_settings(args.settings))
    except PilcoUserError as error:
        parser.exit(2, f"fork_run.py: {error.one_line()}\n")
    print(f"forked {args.run_dir} after search {args.after_search} into {out}")
    print(f"continue: pilco train --resume {out}")


if __name__ == "__main__":
    main()
