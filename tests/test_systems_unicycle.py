"""The unicycle against an independent rigid-body derivation (nonholonomic Lagrange equations).

Model: the heading h = Rz(phi) e_x; the roll frame Rz(phi) Rx(-theta), whose y axis is the axle
and whose z axis points from the contact point to the wheel centre; the wheel Ry(psi_w) and the
frame Ry(psi_f) in the roll frame; the turntable Rz(psi_t) in the frame. The frame's centre of
mass is at rf and the turntable's at rf + rt along the frame's z axis from the wheel centre.
Inertias: wheel diag(Aw, Cw, Aw), frame diag(Bf, Cf, Af), turntable diag(At, At, Ct), in body
axes. The wheel rolls without slipping. The generalised forces are V on psi_t and U, -U on
psi_w, psi_f. The accelerations follow from S^T (M s'' + ...) = S^T Q with s' = S(q) q'.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from pilco_cli._jax import jax, jnp
from pilco_cli.systems import get_system


def _rotation(axis: int, angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    matrix = jnp.eye(3)
    return matrix.at[i, i].set(c).at[j, j].set(c).at[i, j].set(-s).at[j, i].set(s)


def _frames(angles):
    theta, phi, psi_w, psi_f, psi_t = angles
    roll = _rotation(2, phi) @ _rotation(0, -theta)
    frame = roll @ _rotation(1, psi_f)
    return roll, roll @ _rotation(1, psi_w), frame, frame @ _rotation(2, psi_t)


def _points(p, coordinates):
    """Contact point, wheel centre, frame and turntable centres of mass."""
    roll, _, frame, _ = _frames(coordinates[:5])
    contact = jnp.array([coordinates[5], coordinates[6], 0.0])
    centre = contact + p.rw * roll[:, 2]
    return contact, centre, centre + p.rf * frame[:, 2], centre + (p.rf + p.rt) * frame[:, 2]


def _lagrangian(p, coordinates, velocities):
    (_, centre, frame_point, turntable_point), (_, v_centre, v_frame, v_turntable) = jax.jvp(
        lambda c: _points(p, c), (coordinates,), (velocities,)
    )
    rotations, rates = jax.jvp(_frames, (coordinates[:5],), (velocities[:5],))
    inertias = [
        jnp.array([p.Aw, p.Cw, p.Aw]),
        jnp.array([p.Bf, p.Cf, p.Af]),
        jnp.array([p.At, p.At, p.Ct]),
    ]
    kinetic = 0.5 * (
        p.mw * v_centre @ v_centre + p.mf * v_frame @ v_frame + p.mt * v_turntable @ v_turntable
    )
    for rotation, rate, inertia in zip(rotations[1:], rates[1:], inertias, strict=True):
        spin = rotation.T @ rate  # skew matrix of the body angular velocity
        omega = jnp.array([spin[2, 1], spin[0, 2], spin[1, 0]])
        kinetic = kinetic + 0.5 * omega @ (inertia * omega)
    potential = p.g * (p.mw * centre[2] + p.mf * frame_point[2] + p.mt * turntable_point[2])
    return kinetic - potential


def _rolling(p, angles):
    """s' = S q': the contact point moves at rw psi_w' along the heading."""
    matrix = jnp.zeros((7, 5)).at[:5, :5].set(jnp.eye(5))
    return matrix.at[5, 2].set(p.rw * jnp.cos(angles[1])).at[6, 2].set(p.rw * jnp.sin(angles[1]))


def rigid_body_accelerations(p, state, action):
    """q'' = (theta'', phi'', psi_w'', psi_f'', psi_t'') of the rigid-body model."""
    q = jnp.concatenate([state[7:12], state[5:7]])
    rates = state[:5]
    S = _rolling(p, q[:5])
    dq = S @ rates
    mass = jax.jacfwd(jax.grad(_lagrangian, argnums=2), argnums=2)(p, q, dq)
    force = jax.grad(_lagrangian, argnums=1)(p, q, dq)
    mixed = jax.jacfwd(jax.grad(_lagrangian, argnums=2), argnums=1)(p, q, dq)
    dS = jax.jvp(lambda a: _rolling(p, a), (q[:5],), (rates,))[1]
    V, U = action
    generalised = jnp.array([0.0, 0.0, U, -U, V, 0.0, 0.0])
    rhs = S.T @ (generalised + force - mixed @ dq - mass @ (dS @ rates))
    return jnp.linalg.solve(S.T @ mass @ S, rhs)


@jax.jit
def _compiled_accelerations(values, state, action):
    return rigid_body_accelerations(SimpleNamespace(**values), state, action)


def rigid_body(params, states, actions) -> np.ndarray:
    """Rigid-body accelerations (B, 5) of states (B, 12) under actions (B, 2) (compiled once)."""
    values = {name: jnp.float64(value) for name, value in dataclasses.asdict(params).items()}
    return np.array(
        [
            _compiled_accelerations(values, jnp.asarray(state), jnp.asarray(action))
            for state, action in zip(states, actions, strict=True)
        ]
    )


def _states(count: int, seed: int):
    rng = np.random.default_rng(seed)
    states = rng.normal(0.0, 0.7, (count, 12))
    states[:, 7] = rng.uniform(-1.2, 1.2, count)  # |theta| < pi/2: the notes' chart
    return states, rng.normal(0.0, 5.0, (count, 2))


def test_rolling_constraint_is_no_slip():
    """With s' = S q', the wheel's material point at the contact has zero velocity."""
    p = get_system("unicycle").default_params()

    @jax.jit
    def slip(state):
        q = jnp.concatenate([state[7:12], state[5:7]])
        dq = _rolling(p, q[:5]) @ state[:5]
        (contact, centre, _, _), (_, v_centre, _, _) = jax.jvp(lambda c: _points(p, c), (q,), (dq,))
        rotations, rates = jax.jvp(_frames, (q[:5],), (dq[:5],))
        spin = rates[1] @ rotations[1].T  # skew matrix of the wheel's angular velocity, world axes
        omega = jnp.array([spin[2, 1], spin[0, 2], spin[1, 0]])
        return v_centre + jnp.cross(omega, contact - centre)

    np.testing.assert_allclose(jax.vmap(slip)(jnp.asarray(_states(5, 0)[0])), 0, atol=1e-13)


@pytest.mark.slow  # compiles the rigid-body model (about 5 s), shared with the next test
def test_notes_are_the_rigid_body_equations_when_the_wheel_and_frame_moments_agree():
    """With Cw = Cf the notes' equations are exactly the rigid-body ones: every term checked."""
    system = get_system("unicycle")
    params = dataclasses.replace(system.default_params(), Cw=0.3, Cf=0.3)
    states, actions = _states(20, 1)
    ours = system.dxdt(states, actions, params)[:, :5]
    np.testing.assert_allclose(ours, rigid_body(params, states, actions), rtol=1e-10, atol=1e-10)


@pytest.mark.slow
def test_notes_use_the_wheel_moment_for_the_frame_pitch_in_rows_2_and_5():
    """With the table's inertias, theta'', phi'' and psi_t'' (rows 1, 3, 4) are the rigid-body
    ones, but psi_w'' and psi_f'' are not: the notes' rows 2 and 5 have Cw where the frame's
    moment about the axle, Cf, belongs (documented in pilco_cli/systems/unicycle.py)."""
    system = get_system("unicycle")
    params = system.default_params()
    states, actions = _states(10, 2)
    ours = system.dxdt(states, actions, params)[:, :5]
    theirs = rigid_body(params, states, actions)
    np.testing.assert_allclose(ours[:, [0, 1, 4]], theirs[:, [0, 1, 4]], rtol=1e-10, atol=1e-10)
    assert np.all(np.max(np.abs(ours[:, [2, 3]] - theirs[:, [2, 3]]), axis=1) > 1e-3)
    # At rest, where Cf's gyroscopic terms vanish, the notes are the rigid-body model with the
    # frame's axle moment equal to Cw (their reference value psi_f'' = 7.568203 at psi_f = 0.1).
    state = np.zeros((1, 12))
    state[0, 10] = 0.1
    expected = rigid_body(dataclasses.replace(params, Cf=params.Cw), state, np.zeros((1, 2)))
    np.testing.assert_allclose(system.dxdt(state, np.zeros((1, 2)), params)[:, :5], expected,
                               atol=1e-12)  # fmt: skip
    assert abs(expected[0, 3] - 7.568203) < 1e-6
