"""The jitter ladder: diagonal jitter added, step by step, until a Cholesky factorization works.

The full GP's Gram matrices (eq. 2.11), its ML-II objective (eq. 2.9) and the FITC matrices
``K_MM`` and ``A`` (eq. 2.29) are positive definite in exact arithmetic, but rounding can make a
factorization fail. Each failure is retried with the next rung of :data:`JITTER_LADDER` (relative
jitters, times a scale of the matrix: its mean diagonal, alpha^2 + sigma_eps^2 or alpha^2); the
jitter that worked is recorded by the caller.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

JITTER_LADDER = (0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2, 1.0)


def jitter_rungs(jitter_floor: float = 0.0) -> tuple[float, ...]:
    """Relative jitters to try in order: the floor, then the ladder's larger rungs (the whole
    ladder for a floor of 0)."""
    return (float(jitter_floor), *(rung for rung in JITTER_LADDER if rung > jitter_floor))


def with_stable_jitter(
    evaluate: Callable[[np.ndarray], tuple[Any, Any]],
    scale: Sequence[float] | np.ndarray,
    jitter_floor: float = 0.0,
    failure: str = "matrices do not factorize even with the largest jitter",
) -> tuple[np.ndarray, Any]:
    """Call ``evaluate(jitters)`` with the smallest ladder jitters that make each target succeed.

    ``scale`` (E,): the scale of each target's matrix; ``evaluate`` maps the absolute jitters
    (E,) (ladder rung times scale) to ``(ok, result)`` with ``ok`` (E,) telling which targets
    factorized. Targets that failed move one rung up (from :func:`jitter_rungs` of
    ``jitter_floor``) and the call is repeated. Returns ``(jitters, result)`` of the first call
    in which every target succeeded; raises ``LinAlgError(failure)`` when a target fails on the
    top rung.
    """
    rungs = jitter_rungs(jitter_floor)
    scale = np.asarray(scale)
    level = np.zeros(len(scale), dtype=int)
    while True:
        jitters = np.array([rungs[i] for i in level]) * scale
        ok, result = evaluate(jitters)
        failed = ~np.asarray(ok, dtype=bool).reshape(level.shape)
        if not failed.any():
            return jitters, result
        if np.any(level[failed] == len(rungs) - 1):
            raise np.linalg.LinAlgError(failure)
        level[failed] += 1
