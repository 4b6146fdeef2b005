"""Robotic unicycle: ``docs/unicycle.md`` (section 3.7.4, table C.4, cost eq. 3.47). "The
notes" below are the equations, constants and reference values written down there.

State ``[dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, x, y, theta, phi, psi_w, psi_f, psi_t]``: roll,
yaw, wheel, frame-pitch and turntable rates, the contact point, and the five angles. Inputs
V ("turntable_torque") and U ("wheel_torque"), in N m. Friction T is zero, as in the notes, and
is left out.

:meth:`Unicycle.dxdt` transcribes the notes' equations ``A q'' + b = 0``. A rigid-body check
(a nonholonomic Lagrange derivation, done numerically outside the repository) shows what they
model. Axes: the heading is h = (cos phi, sin phi, 0); the roll theta turns the wheel plane about
-h; the wheel and the frame turn by psi_w and psi_f about the axle; the turntable turns by psi_t
about the frame's long axis. The frame's angular velocity has the components (w1, w3, w2) of the
notes. With the inertias of the table, masses at rf and r = rf + rt along the frame, rolling
without slip, and generalised forces V on psi_t and (U, -U) on (psi_w, psi_f), the derivation
reproduces rows 1, 3 and 4 of the notes to rounding error. Rows 2 and 5 (the psi_f equation and
the psi_w + psi_f equation) match only if the frame's moment of inertia about the axle is Cw,
not Cf, in the six places A22, A24, A52, A54, b2 and b5. Elsewhere (F1, F2) Cf plays that role.
The notes' reference values follow the notes as written, and so does this module. The dynamics
stay conservative: Cf enters rows 1, 3 and 4 only through gyroscopic terms, which do no work. So
:meth:`Unicycle.energy` is the rigid-body energy with the frame's axle moment equal to Cw. With
Cf it would not be conserved.

Cost (eq. 3.47 and the notes): d = rw + rf - rw cos(theta) - rf cos(theta) cos(psi_f) is the
height deficit of the point at distance rf from the axle along the frame (the notes' frame centre
of mass, the report's "tip"). It is a vertical distance, not a 3-D one: the contact point and
the heading are free. With j = [cos theta, cos(theta - psi_f), cos(theta + psi_f)],
C = [rw, rf/2, rf/2] and j_target = [1, 1, 1], C (j - j_target) = -d, so |C (j - j_target)| = d.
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
    solve_3x3,
)

UnicycleParams = params_type(CATALOG["unicycle"], "UnicycleParams", __name__)


def _rates(dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, st, ct, sf, cf):
    """The notes' rate terms: w1, w2, wt, w3, ww."""
    w1 = dphi * sf * ct + cf * dtheta
    w2 = dphi * cf * ct - sf * dtheta
    w3 = dpsi_f - dphi * st
    ww = dpsi_w - dphi * st
    return w1, w2, w2 + dpsi_t, w3, ww


class Unicycle(System):
    """The robotic unicycle of section 3.7.4."""

    catalog_entry = CATALOG["unicycle"]
    params_type = UnicycleParams
    max_substep = 0.005

    def dxdt(self, state: np.ndarray, action: np.ndarray, params: UnicycleParams) -> np.ndarray:
        """dz/dt from the notes: q'' = -A^{-1} b, x' = rw cos(phi) psi_w', y' = rw sin(phi) psi_w'.

        (No equation numbers: the report defers these equations to another thesis.)
        """
        z = columns(state)
        dtheta, dphi, dpsi_w, dpsi_f, dpsi_t = z[:5]
        theta, phi, psi_f = z[7], z[8], z[10]
        V, U = check_action(action, 2, self.kind)
        p = params
        r = p.rf + p.rt
        st, ct, sf, cf = np.sin(theta), np.cos(theta), np.sin(psi_f), np.cos(psi_f)
        Mr = p.mf * p.rf + p.mt * r
        Ir = p.mf * p.rf**2 + p.mt * r**2
        m_sum = p.mw + p.mf + p.mt
        Q = p.Af - p.At - p.Bf + p.Ct - Ir
        # The notes' mass matrix (1-based names); the entries it does not list are zero.
        A11, A12, A15 = -p.Ct * sf, p.Ct * cf * ct, p.Ct
        A22 = st * (p.At + p.Cw + Ir + cf * p.rw * Mr)
        A23 = -cf * p.rw * Mr
        A24 = -(p.At + p.Cw + Ir)
        A31 = sf * (p.rw * Mr - cf * Q)
        A32 = ct * (p.Aw + (p.Af + p.Ct) * cf**2 + (p.At + p.Bf + Ir) * sf**2)
        A35 = p.Ct * cf
        A41 = -(
            p.Aw
            + (p.Af + p.Ct) * sf**2
            + (p.At + p.Bf + Ir) * cf**2
            + 2 * cf * p.rw * Mr
            + m_sum * p.rw**2
        )
        A42 = ct * sf * (cf * Q - p.rw * Mr)
        A45 = p.Ct * sf
        A52 = st * (p.At + 2 * p.Cw + Ir + 2 * cf * p.rw * Mr + m_sum * p.rw**2)
        A53 = -(p.Cw + m_sum * p.rw**2 + cf * p.rw * Mr)
        A54 = -(p.At + p.Cw + Ir + cf * p.rw * Mr)

        w1, w2, wt, w3, ww = _rates(dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, st, ct, sf, cf)
        k1 = dphi * dpsi_f * sf * ct + dphi * dtheta * cf * st + dpsi_f * dtheta * cf
        k2 = dphi * dpsi_f * cf * ct - dphi * dtheta * sf * st - dpsi_f * dtheta * sf

        def X(rho):
            return (
                p.rw * dphi * st * sf * ww
                + p.rw * dphi * dtheta * cf * ct
                + rho * dphi * dtheta * ct
                + w2 * (p.rw * dtheta + rho * w1)
            )

        def Y(rho):
            return p.rw * sf * w1 * ww + rho * k2 + w2 * (p.rw * cf * ww + rho * w3)

        def Z(rho):
            return (
                p.rw * sf * dphi * dtheta * ct
                - p.rw * cf * dpsi_f * ww
                + w1 * (p.rw * dtheta + rho * w1)
                + w3 * (p.rw * cf * ww + rho * w3)
            )

        F1 = -(p.Af + p.Ct) * k1 + (p.Bf - p.Cf) * w1 * w3
        F2 = (
            -(p.At + p.Bf) * k2
            + (p.Af - p.At - p.Cf) * w2 * w3
            + p.Ct * w3 * wt
            + p.mf * p.rf * (p.g * st - Y(p.rf))
            + p.mt * r * (p.g * st - Y(r))
        )
        G = p.mf * p.rf * (p.g * sf * ct + X(p.rf)) + p.mt * r * (p.g * sf * ct + X(r))
        shared = (p.At + p.Bf - p.Af) * w1 * w2 - p.Ct * w1 * wt + G
        b1 = -V - p.Ct * k1
        b2 = -U + (p.Cw + p.At) * dphi * dtheta * ct + shared
        b3 = -2 * p.Aw * dphi * dtheta * st - p.Cw * dtheta * ww + cf * F1 - sf * F2
        b4 = (
            -p.Aw * dphi**2 * st * ct
            - p.Cw * dphi * ct * ww
            - p.rw
            * (p.mw * p.rw * dphi * ct * ww - m_sum * p.g * st + p.mf * Y(p.rf) + p.mt * Y(r))
            + sf * F1
            + cf * F2
        )
        b5 = (
            (2 * p.Cw + p.At) * dphi * dtheta * ct
            + shared
            + p.rw
            * (
                2 * p.mw * p.rw * dphi * dtheta * ct
                + sf * (p.mf * Z(p.rf) + p.mt * Z(r))
                + cf * (p.mf * X(p.rf) + p.mt * X(r))
            )
        )
        # A q'' = -b is block triangular: rows 1, 3, 4 involve only (theta'', phi'', psi_t''),
        # and rows 2, 5 then give (psi_w'', psi_f'').
        ddtheta, ddphi, ddpsi_t = solve_3x3(
            A11, A12, A15, A31, A32, A35, A41, A42, A45, -b1, -b3, -b4
        )
        ddpsi_w, ddpsi_f = solve_2x2(A23, A24, A53, A54, -b2 - A22 * ddphi, -b5 - A52 * ddphi)
        dx = p.rw * np.cos(phi) * dpsi_w
        dy = p.rw * np.sin(phi) * dpsi_w
        derivative = (ddtheta, ddphi, ddpsi_w, ddpsi_f, ddpsi_t, dx, dy)
        derivative += (dtheta, dphi, dpsi_w, dpsi_f, dpsi_t)
        return np.stack(np.broadcast_arrays(*derivative), axis=-1)

    def tip_distance(self, state: np.ndarray, params: UnicycleParams) -> np.ndarray:
        """Height deficit (m) of the frame's top, rw + rf - (rw + rf cos psi_f) cos th (3.47)."""
        z = columns(state)
        theta, psi_f = z[7], z[10]
        ct = np.cos(theta)
        return params.rw + params.rf - params.rw * ct - params.rf * ct * np.cos(psi_f)

    def energy(self, state: np.ndarray, params: UnicycleParams) -> np.ndarray:
        """The energy (J) the notes' equations conserve: the rigid-body energy of wheel, frame and
        turntable, with the frame's moment about the axle equal to Cw (see the module docstring)."""
        z = columns(state)
        dtheta, dphi, dpsi_w, dpsi_f, dpsi_t = z[:5]
        theta, psi_f = z[7], z[10]
        p = params
        r = p.rf + p.rt
        st, ct, sf, cf = np.sin(theta), np.cos(theta), np.sin(psi_f), np.cos(psi_f)
        w1, w2, wt, w3, ww = _rates(dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, st, ct, sf, cf)
        frame_axle_moment = p.Cw  # the notes' rows 2 and 5; a rigid frame would have Cf
        rotational = (
            p.Aw * (w1**2 + w2**2)
            + p.Cw * ww**2
            + p.Bf * w1**2
            + frame_axle_moment * w3**2
            + p.Af * w2**2
            + p.At * (w1**2 + w3**2)
            + p.Ct * wt**2
        )

        def speed_squared(rho):
            # Velocity of the point rho along the frame, in the (heading, axle, wheel-up) basis.
            return (
                (p.rw * ww + rho * w3 * cf) ** 2
                + (p.rw * dtheta + rho * w1) ** 2
                + (rho * w3 * sf) ** 2
            )

        translational = (
            p.mw * speed_squared(0.0) + p.mf * speed_squared(p.rf) + p.mt * speed_squared(r)
        )
        m_sum = p.mw + p.mf + p.mt
        potential = p.g * ct * (m_sum * p.rw + (p.mf * p.rf + p.mt * r) * cf)
        return 0.5 * (rotational + translational) + potential

    def cost_geometry(self, params: UnicycleParams) -> CostGeometry:
        """j = [cos th, cos(th - psi_f), cos(th + psi_f)], C = [[rw, rf/2, rf/2]] (eq. 3.47)."""
        theta = self.layout.index("theta")
        psi_f = self.layout.index("psi_f")
        dim = self.layout.state_dim
        combos = np.zeros((3, dim))
        combos[:, theta] = 1.0
        combos[1, psi_f] = -1.0
        combos[2, psi_f] = 1.0
        cosines = dim + 3
        return CostGeometry(
            angle_combinations=combos,
            j_indices=(cosines, cosines + 1, cosines + 2),
            C=np.array([[params.rw, params.rf / 2, params.rf / 2]]),
        )
