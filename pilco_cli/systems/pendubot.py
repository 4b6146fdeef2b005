"""Pendubot (two-link arm): report appendix B.2, table C.2, cost eqs. 3.40-3.42.

State ``[dtheta2, dtheta3, theta2, theta3]``: angular velocities and absolute angles of the inner
and outer link, measured anticlockwise from upright. The links are thin rods (moment of inertia
m l^2 / 12 about their midpoints).

Inputs: u2 ("torque_inner") is the torque at the inner joint (ground to link 2). With
``actuated="both"`` (section 3.7.2, second experiment) u3 ("torque_outer") is the torque at the
outer joint, exerted by link 2 on link 3; its reaction acts on link 2, so the generalised forces
of the absolute angles are (u2 - u3, u3). The report only writes the single-actuator case
(Q = (u, 0)), which this reproduces.

The equations of motion were re-derived from the Lagrangian (sympy, outside the repository); they
agree with the report's linear system (B.2 end).
"""

from __future__ import annotations

import numpy as np

from pilco_cli.catalog import CATALOG
from pilco_cli.systems.base import (
    CostGeometry,
    System,
    check_action,
    columns,
    params_type,
    solve_2x2,
)

PendubotParams = params_type(CATALOG["pendubot"], "PendubotParams", __name__)


class Pendubot(System):
    """The Pendubot of section 3.7.2, with one or two actuated joints."""

    catalog_entry = CATALOG["pendubot"]
    params_type = PendubotParams
    max_substep = 0.0015

    def dxdt(self, state: np.ndarray, action: np.ndarray, params: PendubotParams) -> np.ndarray:
        """d/dt [dtheta2, dtheta3, theta2, theta3] from the 2x2 system at the end of B.2."""
        dtheta2, dtheta3, theta2, theta3 = columns(state)
        torques = check_action(action, len(self.action_names(params)), self.kind)
        u2 = torques[0]
        u3 = torques[1] if len(torques) == 2 else 0.0
        m2, m3, l2, l3, g = params.m2, params.m3, params.l2, params.l3, params.g
        sin_diff, cos_diff = np.sin(theta2 - theta3), np.cos(theta2 - theta3)
        inertia2 = l2**2 * (m2 / 3 + m3)  # l2^2 (m2/4 + m3) + I2
        inertia3 = m3 * l3**2 / 3  # m3 l3^2 / 4 + I3
        coupling = 0.5 * m3 * l2 * l3 * cos_diff
        rhs2 = (
            g * l2 * np.sin(theta2) * (0.5 * m2 + m3)
            - 0.5 * m3 * l2 * l3 * sin_diff * dtheta3**2
            + u2
            - u3
        )
        rhs3 = 0.5 * m3 * l3 * (g * np.sin(theta3) + l2 * sin_diff * dtheta2**2) + u3
        ddtheta2, ddtheta3 = solve_2x2(inertia2, coupling, coupling, inertia3, rhs2, rhs3)
        return np.stack(np.broadcast_arrays(ddtheta2, ddtheta3, dtheta2, dtheta3), axis=-1)

    def tip_distance(self, state: np.ndarray, params: PendubotParams) -> np.ndarray:
        """Distance (m) from the outer tip to its upright position (0, l2 + l3) (eq. 3.40)."""
        _, _, theta2, theta3 = columns(state)
        l2, l3 = params.l2, params.l3
        tip_x = -l2 * np.sin(theta2) - l3 * np.sin(theta3)
        tip_y = l2 * np.cos(theta2) + l3 * np.cos(theta3)
        return np.hypot(tip_x, l2 + l3 - tip_y)

    def energy(self, state: np.ndarray, params: PendubotParams) -> np.ndarray:
        """Kinetic plus potential energy (J), from the link midpoints' velocities and heights."""
        dtheta2, dtheta3, theta2, theta3 = columns(state)
        m2, m3, l2, l3, g = params.m2, params.m3, params.l2, params.l3, params.g
        # Midpoint of link 3: (-l2 sin th2 - l3/2 sin th3, l2 cos th2 + l3/2 cos th3).
        v3x = -l2 * np.cos(theta2) * dtheta2 - 0.5 * l3 * np.cos(theta3) * dtheta3
        v3y = -l2 * np.sin(theta2) * dtheta2 - 0.5 * l3 * np.sin(theta3) * dtheta3
        kinetic = (
            0.5 * m2 * (0.5 * l2 * dtheta2) ** 2
            + 0.5 * (m2 * l2**2 / 12) * dtheta2**2
            + 0.5 * m3 * (v3x**2 + v3y**2)
            + 0.5 * (m3 * l3**2 / 12) * dtheta3**2
        )
        height2 = 0.5 * l2 * np.cos(theta2)
        height3 = l2 * np.cos(theta2) + 0.5 * l3 * np.cos(theta3)
        return kinetic + g * (m2 * height2 + m3 * height3)

    def cost_geometry(self, params: PendubotParams) -> CostGeometry:
        """j = [sin th2, cos th2, sin th3, cos th3], C = [[l2, 0, l3, 0], [0, l2, 0, l3]] (3.42)."""
        l2, l3 = params.l2, params.l3
        return CostGeometry(
            angle_combinations=np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),
            j_indices=(4, 6, 5, 7),
            C=np.array([[l2, 0.0, l3, 0.0], [0.0, l2, 0.0, l3]]),
        )
