"""Saturating (report eqs. 3.18-3.24) and quadratic (3.29-3.31) costs.

Evidence: Monte Carlo of the cost (mean and variance) with 200,000 samples from a fixed seed,
the report's closed-form distances (eqs. 3.35, 3.47), and central finite differences.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from problems import cartpole_setup

from pilco_cli._jax import jax, jnp
from pilco_cli.catalog import STATE_LAYOUTS
from pilco_cli.costs import (
    CostModel,
    cost_model,
    cost_moments,
    immediate_cost,
    quadratic_cost_moments,
    saturating_cost_moments,
)
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import task_from_data
from pilco_cli.systems import get_system
from pilco_cli.trig import angle_matrix, augment_moments

ROOT = Path(__file__).resolve().parent.parent

SAMPLES = 200_000
MC_STANDARD_ERRORS = 4.0
POLE_LENGTH = 0.6

# Cart-pole (eqs. 3.36-3.38): j = [x, sin theta, cos theta], j_target = [0, 0, -1].
CARTPOLE = {
    "angle_map": angle_matrix(4, STATE_LAYOUTS["cartpole"].angle_indices),
    "j_indices": (0, 4, 5),
    "weights": np.array([[1.0, POLE_LENGTH, 0.0], [0.0, 0.0, POLE_LENGTH]]),
    "j_target": np.array([0.0, 0.0, -1.0]),
}

# Unicycle (eq. 3.47): j = [cos theta, cos(theta - psi_f), cos(theta + psi_f)], j_target = 1.
WHEEL_RADIUS, FRAME_LENGTH = 0.225, 0.45
_unicycle = STATE_LAYOUTS["unicycle"]
_theta, _psi_f = _unicycle.index("theta"), _unicycle.index("psi_f")
_unicycle_angles = np.zeros((3, _unicycle.state_dim))
_unicycle_angles[:, _theta] = 1.0
_unicycle_angles[1, _psi_f], _unicycle_angles[2, _psi_f] = -1.0, 1.0
UNICYCLE = {
    "angle_map": _unicycle_angles,
    "j_indices": tuple(_unicycle.state_dim + 3 + np.arange(3)),
    "weights": np.array([[WHEEL_RADIUS, FRAME_LENGTH / 2, FRAME_LENGTH / 2]]),
    "j_target": np.ones(3),
}

IDENTITY_GEOMETRY = {
    "angle_map": np.zeros((0, 3)),
    "j_indices": (0, 1, 2),
    "weights": np.array([[1.0, POLE_LENGTH, 0.0], [0.0, 0.0, POLE_LENGTH]]),
    "j_target": np.array([0.0, 0.0, -1.0]),
}

MOMENTS = {
    "saturating": jax.jit(saturating_cost_moments),
    "quadratic": jax.jit(quadratic_cost_moments),
}


def mc_cost_scores(exact_mean, exact_variance, costs):
    """Distances, in MC standard errors, of the exact mean and variance from the samples'."""
    count = len(costs)
    centred = costs - costs.mean()
    mean_score = abs(exact_mean - costs.mean()) / (costs.std() / np.sqrt(count))
    variance_score = abs(exact_variance - np.mean(centred**2)) / (
        np.std(centred**2) / np.sqrt(count)
    )
    return float(mean_score), float(variance_score)


def correlated_cov(rng, dim, scale, correlation):
    signs = rng.choice([-1.0, 1.0], size=dim)
    corr = correlation * np.outer(signs, signs) + (1 - correlation) * np.eye(dim)
    scales = scale * rng.uniform(0.6, 1.4, size=dim)
    return scales[:, None] * corr * scales[None, :]


JSPACE_CASES = {
    # (offset of the mean from the target, scale of the std, correlation, width)
    "near-correlated": (np.array([0.1, 0.1, 0.1]), 0.3, 0.9, 0.5),
    "far-broad": (np.array([0.8, -0.4, 0.3]), 0.6, 0.5, 0.25),
    "near-peaked": (np.array([0.02, -0.03, 0.01]), 0.05, 0.95, 0.25),
}


@pytest.mark.parametrize("kind", ["saturating", "quadratic"])
@pytest.mark.parametrize("case", list(JSPACE_CASES))
def test_cost_of_gaussian_j_matches_monte_carlo(kind, case):
    offset, scale, correlation, width = JSPACE_CASES[case]
    rng = np.random.default_rng(29)
    geometry = IDENTITY_GEOMETRY
    mean = geometry["j_target"] + offset
    cov = correlated_cov(rng, 3, scale, correlation)
    exact_mean, exact_variance = MOMENTS[kind](
        jnp.asarray(mean), jnp.asarray(cov), geometry["weights"], geometry["j_target"], width
    )
    samples = rng.multivariate_normal(mean, cov, size=SAMPLES)
    costs = immediate_cost(kind, samples, width=width, **geometry)
    scores = mc_cost_scores(float(exact_mean), float(exact_variance), costs)
    assert max(scores) < MC_STANDARD_ERRORS, f"mean, variance off by {scores} standard errors"
    assert float(exact_variance) > 1e-6


def test_report_eq_3_23_is_the_second_moment_of_exp_not_of_the_cost():
    """Using eq. 3.23 as E[c^2] (var = E[e^2] - E[c]^2) is rejected by Monte Carlo."""
    offset, scale, correlation, width = JSPACE_CASES["near-correlated"]
    rng = np.random.default_rng(29)
    geometry = IDENTITY_GEOMETRY
    mean = geometry["j_target"] + offset
    cov = correlated_cov(rng, 3, scale, correlation)
    expected_cost, variance = saturating_cost_moments(
        jnp.asarray(mean), jnp.asarray(cov), geometry["weights"], geometry["j_target"], width
    )
    second_moment_of_exp = float(variance) + (1.0 - float(expected_cost)) ** 2
    misread_variance = second_moment_of_exp - float(expected_cost) ** 2
    samples = rng.multivariate_normal(mean, cov, size=SAMPLES)
    costs = immediate_cost("saturating", samples, width=width, **geometry)
    assert mc_cost_scores(float(expected_cost), misread_variance, costs)[1] > 100


@pytest.mark.parametrize("kind", ["saturating", "quadratic"])
def test_cost_of_gaussian_state_is_exact_when_j_is_linear(kind):
    """Full pipeline (augment, select j, cost) where j has no angles, so j is exactly Gaussian."""
    rng = np.random.default_rng(31)
    geometry = dict(CARTPOLE, j_indices=(0, 1), weights=np.array([[1.0, 0.5]]))
    geometry["j_target"] = np.array([0.2, 0.0])
    mean = np.array([0.4, -0.3, 1.0, 2.5])
    cov = correlated_cov(rng, 4, 0.4, 0.8)
    exact = cost_moments(kind, jnp.asarray(mean), jnp.asarray(cov), width=0.5, **geometry)
    states = rng.multivariate_normal(mean, cov, size=SAMPLES)
    costs = immediate_cost(kind, states, width=0.5, **geometry)
    scores = mc_cost_scores(float(exact[0]), float(exact[1]), costs)
    assert max(scores) < MC_STANDARD_ERRORS, f"mean, variance off by {scores} standard errors"


@pytest.mark.parametrize("kind", ["saturating", "quadratic"])
def test_cost_of_gaussian_state_layer_by_layer(kind):
    """With angles, cost_moments is the cost of the moment-matched Gaussian j of appendix A.1."""
    rng = np.random.default_rng(37)
    geometry = CARTPOLE
    mean = np.array([0.1, 0.3, -0.5, np.pi - 0.3])
    cov = correlated_cov(rng, 4, 0.3, 0.9)
    exact = cost_moments(kind, jnp.asarray(mean), jnp.asarray(cov), width=0.25, **geometry)
    z_mean, z_cov, _ = augment_moments(jnp.asarray(mean), jnp.asarray(cov), geometry["angle_map"])
    selected = np.asarray(geometry["j_indices"])
    j_samples = rng.multivariate_normal(
        np.asarray(z_mean)[selected], np.asarray(z_cov)[np.ix_(selected, selected)], size=SAMPLES
    )
    identity = dict(geometry, angle_map=np.zeros((0, 3)), j_indices=(0, 1, 2))
    costs = immediate_cost(kind, j_samples, width=0.25, **identity)
    scores = mc_cost_scores(float(exact[0]), float(exact[1]), costs)
    assert max(scores) < MC_STANDARD_ERRORS, f"mean, variance off by {scores} standard errors"


def test_immediate_cost_matches_the_report_distances():
    rng = np.random.default_rng(41)
    width = 0.25
    cart_states = rng.normal(size=(50, 4)) * [1.0, 1.0, 1.0, 3.0]
    position, theta = cart_states[:, 0], cart_states[:, 3]
    squared = (
        position**2
        + 2 * position * POLE_LENGTH * np.sin(theta)
        + 2 * POLE_LENGTH**2
        + 2 * POLE_LENGTH**2 * np.cos(theta)
    )  # eq. 3.35
    np.testing.assert_allclose(
        immediate_cost("saturating", cart_states, width=width, **CARTPOLE),
        1 - np.exp(-0.5 * squared / width**2),
        rtol=1e-12,
        atol=1e-15,
    )
    np.testing.assert_allclose(
        immediate_cost("quadratic", cart_states, width=width, **CARTPOLE),
        squared / width**2,
        rtol=1e-10,
        atol=1e-12,
    )
    unicycle_states = rng.normal(0.0, 0.5, size=(50, 12))
    theta, psi_f = unicycle_states[:, _theta], unicycle_states[:, _psi_f]
    height_deficit = (
        WHEEL_RADIUS
        + FRAME_LENGTH
        - WHEEL_RADIUS * np.cos(theta)
        - FRAME_LENGTH * np.cos(theta) * np.cos(psi_f)
    )  # eq. 3.47, first line
    np.testing.assert_allclose(
        immediate_cost("saturating", unicycle_states, width=0.1, **UNICYCLE),
        1 - np.exp(-0.5 * height_deficit**2 / 0.1**2),
        rtol=1e-10,
        atol=1e-14,
    )
    upright = np.zeros((1, 12))
    assert immediate_cost("saturating", upright, width=0.1, **UNICYCLE)[0] == 0.0


@pytest.mark.parametrize("kind", ["saturating", "quadratic"])
@pytest.mark.parametrize("geometry_name", ["cartpole", "unicycle"])
def test_point_state_cost_equals_immediate_cost(kind, geometry_name):
    geometry = CARTPOLE if geometry_name == "cartpole" else UNICYCLE
    state_dim = geometry["angle_map"].shape[1]
    state = np.random.default_rng(43).normal(0.0, 0.3, size=state_dim)
    expected, variance = cost_moments(
        kind, jnp.asarray(state), jnp.zeros((state_dim, state_dim)), width=0.3, **geometry
    )
    direct = immediate_cost(kind, state[None], width=0.3, **geometry)[0]
    np.testing.assert_allclose(float(expected), direct, rtol=1e-12, atol=1e-15)
    assert float(variance) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("kind", ["saturating", "quadratic"])
@pytest.mark.parametrize("geometry_name", ["cartpole", "unicycle"])
def test_cost_moment_gradients_match_central_differences(kind, geometry_name):
    rng = np.random.default_rng(47)
    geometry = CARTPOLE if geometry_name == "cartpole" else UNICYCLE
    state_dim = geometry["angle_map"].shape[1]
    mean = rng.normal(0.0, 0.4, size=state_dim)
    cov = correlated_cov(rng, state_dim, 0.3, 0.7)
    width = 0.5

    @jax.jit
    def moments(state_mean, state_cov):
        return jnp.stack(cost_moments(kind, state_mean, state_cov, width=width, **geometry))

    jacobian_mean, jacobian_cov = jax.jit(jax.jacrev(moments, argnums=(0, 1)))(
        jnp.asarray(mean), jnp.asarray(cov)
    )
    step = 1e-5
    numeric_mean = np.zeros((2, state_dim))
    for index in range(state_dim):
        shift = np.zeros(state_dim)
        shift[index] = step
        numeric_mean[:, index] = (
            moments(jnp.asarray(mean + shift), jnp.asarray(cov))
            - moments(jnp.asarray(mean - shift), jnp.asarray(cov))
        ) / (2 * step)
    # Along symmetric perturbations of Sigma, the directions a propagation step moves in.
    directions = rng.normal(size=(6, state_dim, state_dim))
    directions = directions + directions.transpose(0, 2, 1)
    numeric_cov = np.stack(
        [
            (
                moments(jnp.asarray(mean), jnp.asarray(cov + step * direction))
                - moments(jnp.asarray(mean), jnp.asarray(cov - step * direction))
            )
            / (2 * step)
            for direction in directions
        ],
        axis=1,
    )
    analytic_cov = np.einsum("kij,dij->kd", np.asarray(jacobian_cov), directions)
    for analytic, numeric in (
        (np.asarray(jacobian_mean), numeric_mean),
        (analytic_cov, numeric_cov),
    ):
        for row_analytic, row_numeric in zip(analytic, numeric, strict=True):  # mean, variance
            scale = np.abs(row_analytic).max()
            assert scale > 1e-4
            np.testing.assert_allclose(row_analytic, row_numeric, rtol=1e-6, atol=1e-6 * scale)


def test_unknown_cost_kind_is_a_user_error():
    with pytest.raises(PilcoUserError, match="unknown cost kind"):
        immediate_cost("absolute", np.zeros((1, 4)), width=0.25, **CARTPOLE)


def _cartpole_task(**cost):
    data = yaml.safe_load((ROOT / "tasks" / "cartpole.yaml").read_text())
    data["cost"].update(cost)
    return task_from_data(data, "cartpole.yaml")


def test_the_cost_model_of_a_task_is_the_reports_and_agrees_with_the_functions():
    task = _cartpole_task()
    system = get_system("cartpole")
    model = cost_model(task, system, system.default_params(), (0, 1, 2, 3))
    # The shared cart-pole problem's cost, but for j_target = j([0, *, *, pi]), sin(pi) included.
    assert model == dataclasses.replace(cartpole_setup().cost, j_target=(0.0, np.sin(np.pi), -1.0))
    assert hash(model) == hash(dataclasses.replace(model))
    states = np.random.default_rng(53).normal(size=(7, 4))
    geometry = dict(CARTPOLE, j_target=np.asarray(model.j_target))
    np.testing.assert_array_equal(
        model.of_states(states), immediate_cost("saturating", states, width=0.25, **geometry)
    )
    mean, cov = (
        jnp.asarray(states[0]),
        jnp.asarray(correlated_cov(np.random.default_rng(1), 4, 0.3, 0.5)),
    )
    np.testing.assert_array_equal(
        np.asarray(model.moments(mean, cov)),
        np.asarray(cost_moments("saturating", mean, cov, width=0.25, **geometry)),
    )


def test_the_cost_model_remaps_onto_the_learned_state():
    """The unicycle without its contact point (x, y): 10 learned entries, theta and psi_f move."""
    system = get_system("unicycle")
    target = dict.fromkeys(_unicycle.state_names) | {"theta": 0.0, "psi_f": 0.0}
    learned = tuple(i for i, name in enumerate(_unicycle.state_names) if name not in ("x", "y"))
    full = CostModel.from_geometry(
        system.cost_geometry(system.default_params()), _unicycle, list(target.values())
    )
    model = CostModel.from_geometry(
        system.cost_geometry(system.default_params()),
        _unicycle,
        list(target.values()),
        learned_indices=learned,
    )
    assert (
        model.state_dim == 10 and model.j_indices == (13, 14, 15) and model.j_target == (1.0,) * 3
    )
    states = np.random.default_rng(59).normal(size=(5, 12))
    np.testing.assert_array_equal(model.of_states(states[:, list(learned)]), full.of_states(states))


def test_a_cost_reading_an_unlearned_or_untargeted_entry_is_a_user_error():
    system = get_system("cartpole")
    geometry = system.cost_geometry(system.default_params())
    layout = STATE_LAYOUTS["cartpole"]
    with pytest.raises(PilcoUserError, match=r"model\.learned_state: the cost depends on theta"):
        CostModel.from_geometry(geometry, layout, [0.0, None, None, None], learned_indices=(0, 1))
    with pytest.raises(PilcoUserError, match=r"cost\.target: is null for x, which the cost"):
        CostModel.from_geometry(geometry, layout, [None, None, None, np.pi])
    with pytest.raises(PilcoUserError, match="unknown cost kind"):
        CostModel.from_geometry(geometry, layout, [0.0, None, None, np.pi], kind="absolute")
