"""State and action layouts of the shipped systems, shared by the task spec and the simulators.

The order of every state vector is the order of the report's tables (C.1-C.4; the unicycle as in
``shared/notes/unicycle.md``), and every file and array of the tool uses it. This module has no
dependencies so that the lowest layer (``spec``) can validate vector lengths and state names.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StateLayout:
    """Names of the state entries of a system, and which of them are angles (radians)."""

    state_names: tuple[str, ...]
    angle_names: tuple[str, ...]

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def angle_indices(self) -> tuple[int, ...]:
        return tuple(self.state_names.index(name) for name in self.angle_names)

    def index(self, name: str) -> int:
        return self.state_names.index(name)


STATE_LAYOUTS: dict[str, StateLayout] = {
    # Table C.1: theta measured anticlockwise from hanging down.
    "cartpole": StateLayout(("x", "dx", "dtheta", "theta"), ("theta",)),
    # Table C.2: angles measured anticlockwise from upright.
    "pendubot": StateLayout(("dtheta2", "dtheta3", "theta2", "theta3"), ("theta2", "theta3")),
    # Table C.3: angles measured anticlockwise from upright.
    "cartdouble": StateLayout(
        ("x", "dx", "dtheta2", "dtheta3", "theta2", "theta3"), ("theta2", "theta3")
    ),
    # shared/notes/unicycle.md: z = [rates of (theta, phi, psi_w, psi_f, psi_t), x, y, angles].
    "unicycle": StateLayout(
        (
            "dtheta",
            "dphi",
            "dpsi_w",
            "dpsi_f",
            "dpsi_t",
            "x",
            "y",
            "theta",
            "phi",
            "psi_w",
            "psi_f",
            "psi_t",
        ),
        ("theta", "phi", "psi_w", "psi_f", "psi_t"),
    ),
}

SYSTEM_KINDS: tuple[str, ...] = tuple(STATE_LAYOUTS)
