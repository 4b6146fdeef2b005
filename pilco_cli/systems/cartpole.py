"""Cart-pole (inverted pendulum): report appendix B.1, table C.1, cost eqs. 3.35-3.38.

State ``[x, dx, dtheta, theta]``: cart position, its velocity, the pendulum's angular velocity and
angle, measured anticlockwise from hanging down. The pendulum is a thin rod of length l and mass
m2 (moment of inertia m2 l^2 / 12 about its midpoint); the force u ("force") pushes the cart, and
the friction force -b dx acts on it.

The equations of motion were re-derived from the Lagrangian (B.1) (sympy, outside the repository);
they agree with the report's final ODE, which has no typos.
"""

from __future__ import annotations

import numpy as np

from pilco_cli.catalog import CATALOG
from pilco_cli.systems.base import CostGeometry, System, check_action, columns, params_type

CartPoleParams = params_type(CATALOG["cartpole"], "CartPoleParams", __name__)


class CartPole(System):
    """The cart-pole system of section 3.7.1."""

    catalog_entry = CATALOG["cartpole"]
    params_type = CartPoleParams
    max_substep = 0.0025

    def dxdt(self, state: np.ndarray, action: np.ndarray, params: CartPoleParams) -> np.ndarray:
        """d/dt [x, dx, dtheta, theta] (appendix B.1, final ODE)."""
        _, dx, dtheta, theta = columns(state)
        (u,) = check_action(action, 1, self.kind)
        m1, m2, l, b, g = params.m1, params.m2, params.l, params.b, params.g
        sin, cos = np.sin(theta), np.cos(theta)
        force = u - b * dx
        denominator = 4 * (m1 + m2) - 3 * m2 * cos**2
        ddx = (2 * m2 * l * dtheta**2 * sin + 3 * m2 * g * sin * cos + 4 * force) / denominator
        ddtheta = (
            -3 * m2 * l * dtheta**2 * sin * cos - 6 * (m1 + m2) * g * sin - 6 * force * cos
        ) / (l * denominator)
        return np.stack(np.broadcast_arrays(dx, ddx, ddtheta, dtheta), axis=-1)

    def tip_distance(self, state: np.ndarray, params: CartPoleParams) -> np.ndarray:
        """Distance (m) from the pendulum tip to the upright target above x = 0 (eq. 3.35)."""
        x, _, _, theta = columns(state)
        l = params.l
        return np.hypot(x + l * np.sin(theta), l + l * np.cos(theta))

    def energy(self, state: np.ndarray, params: CartPoleParams) -> np.ndarray:
        """Kinetic plus potential energy (J) of cart and rod, from the rod midpoint's velocity."""
        _, dx, dtheta, theta = columns(state)
        m1, m2, l, g = params.m1, params.m2, params.l, params.g
        mid_vx = dx + 0.5 * l * np.cos(theta) * dtheta
        mid_vy = 0.5 * l * np.sin(theta) * dtheta
        kinetic = 0.5 * m1 * dx**2 + 0.5 * m2 * (mid_vx**2 + mid_vy**2)
        kinetic = kinetic + 0.5 * (m2 * l**2 / 12) * dtheta**2
        return kinetic - m2 * g * 0.5 * l * np.cos(theta)

    def cost_geometry(self, params: CartPoleParams) -> CostGeometry:
        """j = [x, sin theta, cos theta], C = [[1, l, 0], [0, 0, l]] (eqs. 3.36, 3.38)."""
        l = params.l
        return CostGeometry(
            angle_combinations=np.array([[0.0, 0.0, 0.0, 1.0]]),
            j_indices=(0, 4, 5),
            C=np.array([[1.0, l, 0.0], [0.0, 0.0, l]]),
        )
