"""What the L-BFGS-B objectives (GP fits, inducing inputs, policy search) tell SciPy at a trial
point where the objective or its gradient is not finite.

A non-finite value would end the optimisation (or poison its line search); instead such a point
is reported as a very large value, :data:`NON_FINITE_PENALTY` above a reference, with a zero
gradient, so that the line search backs off. This module imports nothing from the package: the
``gp`` and ``learn`` layers both use it.
"""

from __future__ import annotations

import numpy as np

NON_FINITE_PENALTY = 1e10


def all_finite(value: float, grad: np.ndarray) -> bool:
    """Whether an objective value and every entry of its gradient are finite."""
    return bool(np.isfinite(value) and np.all(np.isfinite(grad)))


def non_finite_step(like: np.ndarray, above: float = 0.0) -> tuple[float, np.ndarray]:
    """The value and gradient reported for a non-finite trial point: ``above +``
    :data:`NON_FINITE_PENALTY` (``above``: e.g. the best value seen so far) and zeros shaped like
    ``like`` (the parameters or the gradient)."""
    return float(above + NON_FINITE_PENALTY), np.zeros_like(like)
