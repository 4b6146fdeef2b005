"""The options of the ``pilco`` commands, and the bounds on their values.

Every integer option is bounded as the same setting of a task file is, by the limits of
:mod:`pilco_cli.spec.limits` ("Limits" in docs/task-reference.md), so that no value reaches the
library that it cannot store or hold in memory. A value outside its bounds is a
:class:`~pilco_cli.errors.PilcoUserError` (one line: the option, the value, why it is bounded,
what to pass instead), raised by the option's callback before the command starts:

- seeds: 0..MAX_INTEGER = 2**63-1 (a seed is stored as a 64-bit integer in ``run.h5``);
- ``simulate --rollouts``: 1..MAX_TRIALS (as ``random_rollouts.count``);
- ``evaluate --rollouts``: checked by :func:`pilco_cli.evaluate.rollout_count`, which knows the
  evaluation's steps (1..MAX_TEST_ROLLOUTS and at most MAX_TEST_SAMPLES steps in all);
- ``evaluate --search``: an existing search, checked by :mod:`pilco_cli.evaluate` (not with
  ``--all-searches``, which tests every search).

The limits are read when an option is given, not when this module is imported: importing
``pilco_cli.spec`` loads pydantic, and ``pilco --help`` stays instant without it. The help texts
state the bounds in words (a test holds them to the limits).

Searches are numbered from 0, as their groups ``searches/NNN`` in ``run.h5``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilco_cli.errors import PilcoUserError


def bounded(low: int, limit: str, why: str):
    """A typer callback refusing an integer option outside ``low..spec.limits.<limit>``."""

    def check(ctx: typer.Context, param: typer.CallbackParam, value: int | None) -> int | None:
        from pilco_cli.spec import limits

        high = getattr(limits, limit)
        if value is not None and not low <= value <= high:
            raise PilcoUserError(
                f"{value} is outside {low}..{high} ({why})",
                where=param.opts[0],
                fix=f"pass {low}..{high}; {limits.LIMITS_DOC}",
            )
        return value

    return check


_seed = bounded(0, "MAX_INTEGER", "a seed is stored as a 64-bit integer")

RunDir = Annotated[
    Path | None,
    typer.Option("--run-dir", metavar="DIR", help="Run directory to create (default: runs/)."),
]
Seed = Annotated[
    int | None,
    typer.Option(
        "--seed", metavar="SEED", callback=_seed, help="Seed, 0..2**63-1 (default: the task's)."
    ),
]
RandomRollouts = Annotated[
    int | None,
    typer.Option(
        "--rollouts",
        metavar="K",
        callback=bounded(1, "MAX_TRIALS", "the limit of random_rollouts.count"),
        help="Number of random rollouts, 1..1000 (default: the task's J).",
    ),
]
Resume = Annotated[
    Path | None,
    typer.Option(
        "--resume", metavar="RUN_DIR", help="Continue this run from its last completed step."
    ),
]
TestRollouts = Annotated[
    int | None,
    typer.Option(
        "--rollouts",
        metavar="R",
        help="Test rollouts (default: the task's, 1000): 1..10000, and R times the steps of the "
        "evaluation duration at most 10,000,000.",
    ),
]
TestSeed = Annotated[
    int | None,
    typer.Option(
        "--seed",
        metavar="SEED",
        callback=_seed,
        help="Seed of the test rollouts, 0..2**63-1 (default: the run's).",
    ),
]
Search = Annotated[
    int | None,
    typer.Option(
        "--search",
        metavar="N",
        help="Policy search to test, numbered from 0 as searches/NNN (default: the last).",
    ),
]
Start = Annotated[
    str | None,
    typer.Option(
        "--start",
        metavar="NAME",
        help="Test from this start distribution of the task's continuation "
        "(initial_state.continuation) instead of p(x0); printed, not stored (the stored "
        "evaluation is from p(x0)).",
    ),
]
SystemChanges = Annotated[
    list[str] | None,
    typer.Option(
        "--system",
        metavar="NAME=VALUE",
        help="Test on the system with this physical parameter changed, e.g. m2=0.55 (model "
        "mismatch: a robustness test; repeatable); printed, not stored.",
    ),
]
AllSearches = Annotated[
    bool,
    typer.Option(
        "--all-searches",
        help="Test the policy of every search on the same rollouts (same seed) and store the "
        "learning curve with the last search's evaluation (not with --search).",
    ),
]
ReportDir = Annotated[
    Path | None,
    typer.Option(
        "--out",
        metavar="DIR",
        help="Output directory, created if need be (default: RUN_DIR/report).",
    ),
]
Seeds = Annotated[
    str,
    typer.Option(
        "--seeds",
        metavar="SEEDS",
        help="Seeds: ranges and lists such as 0-9 or 0,3,5-7 (default: 0).",
    ),
]
Settings = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY.PATH=VALUE",
        help="A setting of every variant, a dotted path of the resolved task (repeatable).",
    ),
]
Grid = Annotated[
    list[str] | None,
    typer.Option(
        "--grid",
        metavar="KEY.PATH=V1,V2",
        help="A setting swept over; the variants are the product of the grids (repeatable).",
    ),
]
SweepDir = Annotated[
    Path | None,
    typer.Option(
        "--out",
        metavar="SWEEP_DIR",
        help="Sweep directory, created if need be (default: sweeps/<task name>).",
    ),
]
RayAddress = Annotated[
    str | None,
    typer.Option(
        "--address",
        metavar="RAY_ADDRESS",
        help="Join this Ray cluster (default: start a local one on this machine).",
    ),
]
CpusPerRun = Annotated[
    int,
    typer.Option(
        "--cpus-per-run",
        metavar="N",
        callback=bounded(1, "MAX_CPUS_PER_RUN", "CPUs of one run"),
        help="CPUs each run gets, 1..1024: its XLA and BLAS threads are pinned to them.",
    ),
]
CurveRollouts = Annotated[
    int | None,
    typer.Option(
        "--curve-rollouts",
        metavar="R",
        callback=bounded(1, "MAX_TEST_ROLLOUTS", "the limit of an evaluation"),
        help="Test rollouts of each search's policy in the learning curve (default: the task's).",
    ),
]
