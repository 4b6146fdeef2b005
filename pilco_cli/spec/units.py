"""Conversion of the durations of a task file (seconds) into numbers of time steps.

This is the one place where seconds become steps. A duration must be a whole number of time
steps: ``steps = round(duration / dt)``, and a duration farther than ``STEP_TOLERANCE`` steps from
a multiple of ``dt`` is rejected rather than rounded, because the rounding of a value such as
2.55 s at dt = 0.1 s (25.5 steps) would silently decide what the experiment simulates.
"""

from __future__ import annotations

import math

STEP_TOLERANCE = 1e-6  # in steps; float division of decimal durations is off by ~1e-14


def duration_to_steps(duration: float, dt: float) -> int:
    """Number of time steps of length ``dt`` in ``duration`` seconds (report eq. 3.34 sampling).

    Raises ``ValueError`` naming the two nearest valid durations when ``duration`` is not a whole
    number of steps.
    """
    ratio = duration / dt
    steps = round(ratio)
    if abs(ratio - steps) > STEP_TOLERANCE:
        below, above = math.floor(ratio), math.ceil(ratio)
        raise ValueError(
            f"{duration:g} s is {ratio:.4g} time steps of {dt:g} s, not a whole number; "
            f"use {below * dt:.10g} s ({below} steps) or {above * dt:.10g} s ({above} steps)"
        )
    return steps
