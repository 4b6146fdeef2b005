"""Diagnostic: when do the test rollouts of an evaluated run end early (a fall), and how fast
do the survivors turn?

    python benchmarks/fall_times.py RUN_DIR [--at 2 10 15 20 30] [--rates dpsi_w dpsi_t]

From the stored ``/evaluation/`` of ``pilco evaluate``: the fraction of test rollouts aborted
(fallen, for the unicycle) by each time in ``--at`` seconds, and the median absolute value of
each state in ``--rates`` over the rollouts still running at that time. A policy that balances
through its training horizon but drifts afterwards shows late falls here
(benchmarks/notes/unicycle-full-state.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--at", type=float, nargs="+", default=[2.0, 10.0, 15.0, 20.0, 30.0])
    parser.add_argument("--rates", nargs="*", default=["dpsi_w", "dpsi_t"])
    args = parser.parse_args()

    from pilco_cli.context import run_context
    from pilco_cli.store import RunDirectory

    run = RunDirectory.open(args.run_dir)
    try:
        context = run_context(run)
        evaluation = run.evaluation()
    finally:
        run.close()
    layout = context.system.layout
    distance = np.asarray(evaluation.distance)
    states = np.asarray(evaluation.states)
    running = np.isfinite(distance)  # the distance is NaN after a rollout ended
    last_step = distance.shape[1] - 1
    print(f"{distance.shape[0]} test rollouts of {last_step * context.dt:.1f} s ({args.run_dir})")
    header = ["t (s)", "ended by t"] + [f"median |{name}|" for name in args.rates]
    print(" | ".join(header))
    for seconds in args.at:
        step = min(round(seconds / context.dt), last_step)
        alive = running[:, step]
        values = [f"{100 * (1 - alive.mean()):.1f} %"]
        for name in args.rates:
            column = np.abs(states[alive, step, layout.index(name)])
            values.append(f"{np.median(column):.1f}" if column.size else "n/a")
        print(" | ".join([f"{step * context.dt:.1f}", *values]))


if __name__ == "__main__":
    main()
