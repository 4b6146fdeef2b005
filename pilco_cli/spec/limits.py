"""Limits on what a task file may hold, so that validating it and running it stay within time
and memory on an ordinary machine.

Each limit is enforced where the value is read (the loader, the field types, ``Task``), stated in
the one-line error that refuses it, and listed with its reason in the "Limits" section of
``docs/task-reference.md``, generated from :data:`LIMITS` by :mod:`pilco_cli.spec.reference`.
The bounds are far above the shipped tasks (the largest is 5.6 KB, 600 steps per rollout,
1000 test rollouts, 500 inducing inputs, at most 5,564 training points).
"""

from __future__ import annotations

from typing import NamedTuple

LIMITS_DOC = "see 'Limits' in docs/task-reference.md"

MAX_FILE_BYTES = 64 * 1024
MAX_NESTING = 32
MAX_VALUES = 10_000
MIN_INTEGER, MAX_INTEGER = -(2**63), 2**63 - 1
MAX_INTEGER_LITERAL = 100  # characters of an integer literal read before its range is checked
MAX_NAME_CHARACTERS = 100
MAX_NAME_BYTES = 200
MAX_STEPS = 10_000
MAX_TRAINING_POINTS = 20_000
MAX_GP_POINTS = 2_000
MAX_BASIS_FUNCTIONS = 1_000
MAX_TRIALS = 1_000  # random rollouts, policy searches
MAX_TEST_ROLLOUTS = 10_000
MAX_TEST_SAMPLES = 10_000_000
MAX_ITERATIONS = 100_000
MAX_RESTARTS = 100
MAX_START_COMPONENTS = 64  # optimizer.start_split: components in all (K^k)
MAX_CPUS_PER_RUN = 1_024  # pilco sweep --cpus-per-run
MAX_GROWTH = 10.0


class Limit(NamedTuple):
    """One row of the limits table: what is limited, the bound, and why."""

    what: str
    bound: str
    reason: str


LIMITS = (
    Limit(
        "task file type",
        "regular files only",
        "a FIFO would block the read and a device such as /dev/zero never ends; they, "
        "directories and sockets are refused before they are opened.",
    ),
    Limit(
        "task file size",
        f"{MAX_FILE_BYTES:,} bytes (64 KiB)",
        "ten times the largest shipped task; the YAML parser reads roughly 100 KB per second.",
    ),
    Limit(
        "nesting depth",
        f"{MAX_NESTING} levels of mappings and lists",
        "the deepest field (`initial_state.covariance.full`) is 5 levels deep; deeper input "
        "(or a recursive alias) would exhaust the parser's stack.",
    ),
    Limit(
        "values in the file",
        f"{MAX_VALUES:,}, each use of an alias counted as a copy",
        "a task holds a few hundred; the bound stops an alias that repeats a large list from "
        "expanding into millions of values.",
    ),
    Limit(
        "integers",
        "-2**63 .. 2**63-1 (64 bits), anywhere in the file",
        "the range of the HDF5 integers a run is stored with (`seed` is one); an integer "
        "literal of over 4,300 digits cannot even be converted by Python.",
    ),
    Limit(
        "`name`",
        f"{MAX_NAME_CHARACTERS} characters and {MAX_NAME_BYTES} bytes in UTF-8",
        "the run directory is named after it plus a 17-byte time stamp, and file names are "
        "limited to 255 bytes.",
    ),
    Limit(
        "`seed`",
        "0 .. 2**63-1",
        "stored as a 64-bit integer in `run.h5`.",
    ),
    Limit(
        "every duration (`horizon.initial`, `horizon.max`, `random_rollouts.duration`, "
        "`evaluation.duration`)",
        f"1 .. {MAX_STEPS:,} time steps of `dt`",
        "zero steps is no rollout or horizon at all. A rollout's record and a horizon's "
        "propagation grow with the steps (a 10,000-step unicycle rollout is 2 MB, and a "
        "policy search evaluates the whole horizon per iteration); 16 times the longest shipped "
        "rollout (600 steps). This also bounds `dt`: `dt: 1e-9` makes 2.5e9 steps (74.5 GiB "
        "for one cart-pole rollout), `dt: 1e100` zero.",
    ),
    Limit(
        "`horizon.growth`",
        f"{MAX_GROWTH:g}",
        "a larger factor jumps from any horizon to `horizon.max` at once.",
    ),
    Limit(
        "training points: `random_rollouts.count` x its steps + `policy_searches` x the steps "
        "of `horizon.max`",
        f"{MAX_TRAINING_POINTS:,}",
        "every GP fit holds n x n matrices per output: 3.2 GB each at 20,000 points (the "
        "shipped tasks reach at most 5,564).",
    ),
    Limit(
        "`random_rollouts.count`, `policy_searches` (and `optimizer.restart_patience`, "
        "which counts searches)",
        f"{MAX_TRIALS:,}",
        "each rollout and search is a group of the run file; the shipped tasks use at most 40.",
    ),
    Limit(
        "`model.sparse.inducing_points`, `model.sparse.threshold`",
        f"{MAX_GP_POINTS:,}",
        "the propagation holds an m x m matrix per pair of GP outputs and time step: 1.8 GB "
        "for the unicycle's 10 outputs at m = 2,000.",
    ),
    Limit(
        "`policy.basis_functions`",
        f"{MAX_BASIS_FUNCTIONS:,}",
        "the report uses at most 200; the policy's moment matching is quadratic in them.",
    ),
    Limit(
        "`evaluation.rollouts`",
        f"{MAX_TEST_ROLLOUTS:,}, and rollouts x steps at most {MAX_TEST_SAMPLES:,}",
        "an evaluation simulates all its rollouts at once: about 2 GB of states, actions and costs "
        "for 10,000,000 unicycle steps.",
    ),
    Limit(
        "`optimizer.gp_iterations`, `optimizer.policy_iterations`",
        f"{MAX_ITERATIONS:,}",
        "an iteration budget is time (100,000 policy iterations of a shipped task take days); "
        "the policy search's trace is stored per iteration.",
    ),
    Limit(
        "`optimizer.policy_restarts`",
        f"{MAX_RESTARTS:,}",
        "the restart policies of a search are drawn and held at once.",
    ),
    Limit(
        "`optimizer.start_split_components` to the power of the entries of `optimizer.start_split`",
        f"{MAX_START_COMPONENTS:,}",
        "every objective evaluation propagates each component: 64 components cost 64 "
        "evaluations' time.",
    ),
)


def most_test_rollouts(steps: int) -> int:
    """The most test rollouts of ``steps`` steps one evaluation may simulate: at most
    MAX_TEST_ROLLOUTS, and MAX_TEST_SAMPLES steps in all (all rollouts are held at once)."""
    return min(MAX_TEST_ROLLOUTS, MAX_TEST_SAMPLES // max(steps, 1))


def limits_markdown() -> str:
    """The limits as a Markdown table: what, bound, reason."""
    rows = ["| what | limit | why |", "| --- | --- | --- |"]
    rows += [f"| {what} | {bound} | {reason} |" for what, bound, reason in LIMITS]
    return "\n".join(rows) + "\n"


def integer_out_of_range(digits: int, literal: str) -> str:
    """The reason refusing an integer of ``digits`` digits, written ``literal`` (shown when
    short), that lies outside the 64-bit range."""
    shown = literal if digits <= 30 else f"an integer of {digits:,} digits"
    return f"{shown} is outside the range of integers in a task file, -2**63 .. 2**63-1"
