"""Policy search: it decreases the objective, and it recovers from numerical trouble."""

from __future__ import annotations

import numpy as np
import pytest
from problems import cartpole_setup, random_dynamics, random_rbf_policy

from pilco_cli.learn.policy_search import search_policy
from pilco_cli.propagate import objective_value_and_grad

M0 = np.array([0.0, 0.0, 0.0, 0.2])
S0 = 0.01 * np.eye(4)


def _search(policy, **options):
    setup = cartpole_setup()
    dynamics = random_dynamics(setup, 20, seed=5)
    _, config = random_rbf_policy(setup)
    return search_policy(
        setup,
        5,
        -0.2,
        policy,
        config,
        dynamics,
        M0,
        S0,
        max_iterations=options.pop("max_iterations", 8),
        **options,
    )


@pytest.mark.slow
def test_search_decreases_the_objective_and_restarts_keep_the_best() -> None:
    policy, _ = random_rbf_policy(cartpole_setup(), seed=2)
    fresh, _ = random_rbf_policy(cartpole_setup(), seed=9)
    result = _search(policy, restart_policies=(fresh,))
    assert result.objective < result.initial_objective
    assert result.recovered == ""
    assert len(result.restart_objectives) == 2
    assert result.objective == pytest.approx(np.min(result.restart_objectives))
    assert np.all(np.diff(result.trace) <= 1e-12)  # L-BFGS-B iterations never go uphill


@pytest.mark.slow
def test_a_non_finite_start_falls_back_to_a_fresh_initialisation() -> None:
    setup = cartpole_setup()
    fresh, config = random_rbf_policy(setup, seed=3)
    broken = fresh._replace(pseudo_targets=np.full_like(fresh.pseudo_targets, np.nan))
    value, _ = objective_value_and_grad(
        setup, 5, -0.2, broken, config, random_dynamics(setup, 20, seed=5), M0, S0
    )
    assert not np.isfinite(float(value))
    result = _search(broken, fallback_policy=fresh)
    assert result.recovered.startswith("fresh start")
    assert np.isfinite(result.objective)
    assert np.all(np.isfinite(np.asarray(result.policy.pseudo_targets)))

    without_fallback = _search(broken)  # no fresh initialisation: keep the start, never crash
    assert "kept start" in without_fallback.recovered


class _NoisyGradientObjective:
    """A bumpy quadratic whose reported gradient carries noise, so that L-BFGS-B's line searches
    need several evaluations per iteration; counts evaluations."""

    def __init__(self) -> None:
        self.evaluations = 0
        self.rng = np.random.default_rng(0)

    def __call__(self, flat: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        value = float(flat @ flat + 0.1 * np.sum(np.cos(20.0 * flat)))
        gradient = 2.0 * flat - 2.0 * np.sin(20.0 * flat)
        return value, gradient + 3.0 * self.rng.normal(size=flat.shape)


def test_a_search_whose_line_searches_keep_backtracking_stops_at_its_evaluation_budget() -> None:
    import scipy.optimize

    from pilco_cli.learn.policy_search import EVALUATIONS_PER_ITERATION, _single_search

    iterations, start = 10, np.full(5, 3.0)
    budget = EVALUATIONS_PER_ITERATION * iterations
    unbounded = _NoisyGradientObjective()
    scipy.optimize.minimize(
        unbounded, start, jac=True, method="L-BFGS-B", options={"maxiter": iterations}
    )
    assert unbounded.evaluations > budget + 10  # the case the budget is for
    objective = _NoisyGradientObjective()
    _single_search(objective, start, iterations, None)
    # + 1: the start value; the budget is checked between line searches
    assert objective.evaluations <= budget + 1 + 5


class _FlatQuadratic:
    """1e-8 ||x - 1||^2: a minimum whose gradient is far below SciPy's default tolerance."""

    def __call__(self, flat: np.ndarray) -> tuple[float, np.ndarray]:
        return 1e-8 * float(np.sum((flat - 1.0) ** 2)), 2e-8 * (flat - 1.0)


def test_a_search_on_a_nearly_flat_objective_still_descends() -> None:
    import scipy.optimize

    from pilco_cli.learn.policy_search import _single_search

    start = np.zeros(4)
    default = scipy.optimize.minimize(_FlatQuadratic(), start, jac=True, method="L-BFGS-B")
    assert default.nit == 0  # the case: SciPy's gradient tolerance stops it at the start
    result, start_value, _ = _single_search(_FlatQuadratic(), start, 50, None)
    assert start_value == pytest.approx(4e-8)
    np.testing.assert_allclose(result.x, 1.0, atol=1e-6)
