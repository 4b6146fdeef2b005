"""Cart with a double pendulum: report appendix B.3, table C.3, cost eqs. 3.44-3.46.

State ``[x, dx, dtheta2, dtheta3, theta2, theta3]``: cart position and velocity, angular
velocities and absolute angles of the inner and outer link, measured anticlockwise from upright.
The links are thin rods (moment of inertia m_j l_j^2 / 12 about their midpoints); the force u
("force") pushes the cart and the friction force -b dx acts on it.

The equations of motion were re-derived from the Lagrangian (sympy, outside the repository).
Departures from the text of B.3, where the text has typos:

- the (3, 3) entry of the mass matrix is m3 l3^2 / 4 + I3 = m3 l3^2 / 3; the report prints
  ``(1/4) m_2 l_3^2 + I_3`` (the outer link's mass is m3), and I_j = m_j l_j^2 / 12 (not m);
- in the third equation of motion the term ``theta_2^2 sin(theta_2 - theta_3)`` is the squared
  rate dtheta2^2 (as the report's right-hand side c3 has it);
- the first equation misses an opening parenthesis: (m2/2 + m3) l2 (...);
- table C.3 gives the force bound in "Nm"; it is a force, in N.

The report's right-hand side (c1, c2, c3) is correct and is what :meth:`CartDouble.dxdt` uses.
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
    solve_3x3,
)

CartDoubleParams = params_type(CATALOG["cartdouble"], "CartDoubleParams", __name__)


class CartDouble(System):
    """The cart-double pendulum of section 3.7.3."""

    catalog_entry = CATALOG["cartdouble"]
    params_type = CartDoubleParams
    max_substep = 0.0015

    def dxdt(self, state: np.ndarray, action: np.ndarray, params: CartDoubleParams) -> np.ndarray:
        """d/dt [x, dx, dtheta2, dtheta3, theta2, theta3] from the 3x3 system of B.3."""
        _, dx, dtheta2, dtheta3, theta2, theta3 = columns(state)
        (u,) = check_action(action, 1, self.kind)
        m1, m2, m3, l2, l3, b, g = (
            params.m1, params.m2, params.m3, params.l2, params.l3, params.b, params.g,
        )  # fmt: skip
        sin2, cos2 = np.sin(theta2), np.cos(theta2)
        sin3, cos3 = np.sin(theta3), np.cos(theta3)
        sin_diff, cos_diff = np.sin(theta2 - theta3), np.cos(theta2 - theta3)
        inner = (0.5 * m2 + m3) * l2
        outer = 0.5 * m3 * l3
        m12, m13 = -inner * cos2, -outer * cos3
        m23 = outer * l2 * cos_diff
        ddx, ddtheta2, ddtheta3 = solve_3x3(
            m1 + m2 + m3, m12, m13,
            m12, l2**2 * (m2 / 3 + m3), m23,
            m13, m23, m3 * l3**2 / 3,
            u - b * dx - inner * dtheta2**2 * sin2 - outer * dtheta3**2 * sin3,
            inner * g * sin2 - outer * l2 * sin_diff * dtheta3**2,
            outer * (g * sin3 + l2 * sin_diff * dtheta2**2),
        )  # fmt: skip
        return np.stack(np.broadcast_arrays(dx, ddx, ddtheta2, ddtheta3, dtheta2, dtheta3), -1)

    def tip_distance(self, state: np.ndarray, params: CartDoubleParams) -> np.ndarray:
        """Distance (m) from the outer tip to the upright target above x = 0 (eq. 3.44)."""
        x, _, _, _, theta2, theta3 = columns(state)
        l2, l3 = params.l2, params.l3
        tip_x = x - l2 * np.sin(theta2) - l3 * np.sin(theta3)
        tip_y = l2 * np.cos(theta2) + l3 * np.cos(theta3)
        return np.hypot(tip_x, l2 + l3 - tip_y)

    def energy(self, state: np.ndarray, params: CartDoubleParams) -> np.ndarray:
        """Kinetic plus potential energy (J), from the cart's and link midpoints' velocities."""
        _, dx, dtheta2, dtheta3, theta2, theta3 = columns(state)
        m1, m2, m3, l2, l3, g = params.m1, params.m2, params.m3, params.l2, params.l3, params.g
        # Midpoints: (x - l2/2 sin th2, l2/2 cos th2), (x - l2 sin th2 - l3/2 sin th3, ...).
        v2x = dx - 0.5 * l2 * np.cos(theta2) * dtheta2
        v2y = -0.5 * l2 * np.sin(theta2) * dtheta2
        v3x = dx - l2 * np.cos(theta2) * dtheta2 - 0.5 * l3 * np.cos(theta3) * dtheta3
        v3y = -l2 * np.sin(theta2) * dtheta2 - 0.5 * l3 * np.sin(theta3) * dtheta3
        kinetic = (
            0.5 * m1 * dx**2
            + 0.5 * m2 * (v2x**2 + v2y**2)
            + 0.5 * m3 * (v3x**2 + v3y**2)
            + 0.5 * (m2 * l2**2 / 12) * dtheta2**2
            + 0.5 * (m3 * l3**2 / 12) * dtheta3**2
        )
        height2 = 0.5 * l2 * np.cos(theta2)
        height3 = l2 * np.cos(theta2) + 0.5 * l3 * np.cos(theta3)
        return kinetic + g * (m2 * height2 + m3 * height3)

    def cost_geometry(self, params: CartDoubleParams) -> CostGeometry:
        """j = [x, sin th2, cos th2, sin th3, cos th3], C = [[1, -l2, 0, -l3, 0],
        [0, 0, l2, 0, l3]] (eqs. 3.45-3.46)."""
        l2, l3 = params.l2, params.l3
        combos = np.zeros((2, 6))
        combos[0, 4] = combos[1, 5] = 1.0
        return CostGeometry(
            angle_combinations=combos,
            j_indices=(0, 6, 8, 7, 9),
            C=np.array([[1.0, -l2, 0.0, -l3, 0.0], [0.0, 0.0, l2, 0.0, l3]]),
        )
