"""A pendulum on a frictional joint, as a pilco plug-in system (``docs/plugins.md``).

A thin rod of mass m and length l swings about a fixed joint; a motor at the joint applies the
torque u. The joint has viscous friction (coefficient b) and Coulomb friction of magnitude c,
smoothed over the angular speed ``w_c`` so that the dynamics stay smooth for the integrator:
tau_friction = -b dtheta - c tanh(dtheta / w_c). The angle theta is measured anticlockwise from
hanging down; the task is to swing the rod up and balance it (theta = pi).

From the Lagrangian L = 1/2 J dtheta^2 + m g (l/2) cos theta, with J = m l^2 / 3 about the
joint, the equation of motion is

    J ddtheta = u - b dtheta - c tanh(dtheta / w_c) - m g (l/2) sin theta.

The state is [dtheta, theta]. The tip is at (l sin theta, -l cos theta); its distance from the
upright target (0, l) is l |(sin theta, cos theta) - (0, -1)|, which is also the cost's distance:
j = [sin theta, cos theta], C = l I (the report's eqs. 3.36-3.38 for a single link).
"""

from __future__ import annotations

import math

import numpy as np

from pilco_cli.catalog import Action, Parameter, State, SystemDescription
from pilco_cli.systems import CostGeometry, System

DESCRIPTION = SystemDescription(
    kind="frictional_pendulum",
    description="Thin rod on a motorised joint with viscous and Coulomb friction.",
    states=(
        State("dtheta", "rad/s", "Angular velocity of the rod."),
        State(
            "theta",
            "rad",
            "Angle of the rod, anticlockwise from hanging down.",
            angle=True,
            target=math.pi,
        ),
    ),
    actions=(Action("torque", "N m", "Motor torque at the joint.", "u", limit=2.5),),
    parameters=(
        Parameter("m", 1.0, "kg", "Mass of the rod."),
        Parameter("l", 1.0, "m", "Length of the rod."),
        Parameter("b", 0.01, "N m s/rad", "Viscous friction of the joint.", bound_allowed=True),
        Parameter("c", 0.05, "N m", "Coulomb friction of the joint.", bound_allowed=True),
        Parameter("w_c", 0.05, "rad/s", "Speed over which the Coulomb friction builds up."),
        Parameter("g", 9.82, "m/s^2", "Acceleration of gravity."),
    ),
)


class FrictionalPendulum(System):
    """The pendulum swing-up on a frictional joint."""

    catalog_entry = DESCRIPTION
    max_substep = 0.01  # s; the Runge-Kutta substep (RK6) of the tool's integrator

    def dxdt(self, state: np.ndarray, action: np.ndarray, params) -> np.ndarray:
        """d/dt [dtheta, theta] (the equation of motion in the module docstring)."""
        dtheta, theta = state[..., 0], state[..., 1]
        u = action[..., 0]
        inertia = params.m * params.l**2 / 3
        friction = params.b * dtheta + params.c * np.tanh(dtheta / params.w_c)
        gravity = params.m * params.g * 0.5 * params.l * np.sin(theta)
        ddtheta = (u - friction - gravity) / inertia
        return np.stack(np.broadcast_arrays(ddtheta, dtheta), axis=-1)

    def tip_distance(self, state: np.ndarray, params) -> np.ndarray:
        """Distance (m) from the rod's tip to the upright target (0, l)."""
        theta = state[..., 1]
        return params.l * np.hypot(np.sin(theta), np.cos(theta) + 1.0)

    def energy(self, state: np.ndarray, params) -> np.ndarray:
        """Kinetic plus potential energy (J); friction only ever takes energy away."""
        dtheta, theta = state[..., 0], state[..., 1]
        inertia = params.m * params.l**2 / 3
        return 0.5 * inertia * dtheta**2 - params.m * params.g * 0.5 * params.l * np.cos(theta)

    def cost_geometry(self, params) -> CostGeometry:
        """j = [sin theta, cos theta] (entries 2 and 3 of [x, sin A x, cos A x]), C = l I."""
        return CostGeometry(
            angle_combinations=np.array([[0.0, 1.0]]),
            j_indices=(2, 3),
            C=params.l * np.eye(2),
        )

    def sketch(self, states: np.ndarray, params) -> dict[str, np.ndarray]:
        """The rod in its plane for ``pilco report --animate``: part -> points (..., N, 2)."""
        theta = states[..., 1]
        pivot = np.zeros((*theta.shape, 2))
        tip = np.stack([params.l * np.sin(theta), -params.l * np.cos(theta)], axis=-1)
        return {
            "base": pivot[..., None, :],
            "links": np.stack([pivot, tip], axis=-2),
            "tip": tip[..., None, :],
        }
