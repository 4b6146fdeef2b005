"""Conversion of the durations of a task file (seconds) into numbers of time steps.

This is the one place where seconds become steps. A duration must be a whole number of time
steps: ``steps = round(duration / dt)``, and a duration farther than ``STEP_TOLERANCE`` steps from
a multiple of ``dt`` is rejected rather than rounded, because the rounding of a value such as
2.55 s at dt = 0.1 s (25.5 steps) would silently decide what the experiment simulates. It must
also come to at least one step and at most :data:`~pilco_cli.spec.limits.MAX_STEPS`.
"""

from __future__ import annotations

import math

from pilco_cli.spec.limits import LIMITS_DOC, MAX_STEPS

STEP_TOLERANCE = 1e-6  # in steps; float division of decimal durations is off by ~1e-14


def duration_to_steps(duration: float, dt: float) -> int:
    """Number of time steps of length ``dt`` in ``duration`` seconds (report eq. 3.34 sampling).

    Raises ``ValueError`` naming the two nearest valid durations when ``duration`` is not a whole
    number of steps, and naming the limit when it comes to no step or to more than
    :data:`~pilco_cli.spec.limits.MAX_STEPS` (also when the ratio overflows, as for
    ``dt: 1e-320``).
    """
    ratio = duration / dt if dt > 0 else math.inf
    if not ratio <= MAX_STEPS + STEP_TOLERANCE:  # also inf and nan
        raise ValueError(
            f"{duration:g} s is more than the limit of {MAX_STEPS:,} time steps of {dt:g} s; "
            f"use dt >= {duration / MAX_STEPS:.6g} s or a shorter duration ({LIMITS_DOC})"
        )
    steps = round(ratio)
    if steps == 0:
        raise ValueError(
            f"{duration:g} s is less than one time step of {dt:g} s; "
            f"use at least {dt:.10g} s (1 step) or a smaller dt"
        )
    if abs(ratio - steps) > STEP_TOLERANCE:
        below, above = math.floor(ratio), math.ceil(ratio)
        counts = [count for count in (below, above) if count >= 1]  # above <= MAX_STEPS
        nearest = [f"{count * dt:.10g} s ({count} step{'s' * (count > 1)})" for count in counts]
        raise ValueError(
            f"{duration:g} s is {ratio:.4g} time steps of {dt:g} s, not a whole number; "
            f"use {' or '.join(nearest)}"
        )
    return steps
