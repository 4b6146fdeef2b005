"""p(x_0) as a Gaussian mixture in the policy search (optimizer.start_split)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from problems import cartpole_setup, random_dynamics, random_rbf_policy

from pilco_cli._jax import jax, jnp
from pilco_cli.context import build_context
from pilco_cli.learn.policy_search import search_policy
from pilco_cli.propagate import (
    _state_cost,
    objective_value_and_grad,
    predict_mixture,
    predict_trajectory_jit,
    split_gaussian,
)
from pilco_cli.spec import load_task, task_from_data

M0 = np.array([0.1, 0.0, -0.2, 0.3])
ROOT = Path(__file__).resolve().parents[1]


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    split=st.lists(st.integers(0, 3), min_size=1, max_size=3, unique=True),
)
def test_mixture_has_the_mean_and_covariance_of_the_gaussian(seed: int, split: list[int]) -> None:
    rng = np.random.default_rng(seed)
    factor = rng.normal(size=(4, 4))
    cov = factor @ factor.T + 0.1 * np.eye(4)
    try:
        means, covs = split_gaussian(M0, cov, tuple(split))
    except ValueError:
        # Strongly correlated split entries cannot be split independently: the shrunk
        # covariance must then really be indefinite.
        offsets = [cov[:, i] / np.sqrt(2 * cov[i, i]) for i in split]
        shrunk = cov - sum(np.outer(a, a) for a in offsets)
        assert np.linalg.eigvalsh(shrunk).min() < 0
        return
    assert means.shape == (2 ** len(split), 4) and covs.shape == (2 ** len(split), 4, 4)
    np.testing.assert_allclose(means.mean(axis=0), M0, atol=1e-12)
    mixture_cov = covs.mean(axis=0) + (means - M0).T @ (means - M0) / len(means)
    np.testing.assert_allclose(mixture_cov, cov, atol=1e-12)
    for component in covs:
        assert np.linalg.eigvalsh(component).min() > -1e-12


def test_mixture_matches_monte_carlo_of_the_gaussian() -> None:
    """Samples of the mixture and of N(m, S) agree in their first two moments."""
    cov = np.diag([0.01, 0.04, 0.02, 0.01])
    means, covs = split_gaussian(M0, cov, (3, 1))
    rng = np.random.default_rng(0)
    component = rng.integers(0, len(means), 400_000)
    noise = rng.standard_normal((400_000, 4))
    chol = np.linalg.cholesky(covs[0] + 1e-300 * np.eye(4))
    samples = means[component] + noise @ chol.T
    np.testing.assert_allclose(samples.mean(axis=0), M0, atol=4 * 0.2 / np.sqrt(4e5))
    np.testing.assert_allclose(np.cov(samples.T), cov, atol=0.01 * cov.max())
    # Along a split entry the components sit at +- sigma / sqrt(2) with half the variance.
    np.testing.assert_allclose(np.unique(means[:, 3]), M0[3] + np.array([-1, 1]) * 0.1 / np.sqrt(2))
    np.testing.assert_allclose(covs[0][3, 3], 0.005)


def test_no_split_is_the_single_gaussian() -> None:
    means, covs = split_gaussian(M0, 0.01 * np.eye(4), ())
    np.testing.assert_array_equal(means, M0[None])
    np.testing.assert_array_equal(covs, 0.01 * np.eye(4)[None])


def test_search_with_components_minimises_their_mean_objective() -> None:
    setup = cartpole_setup()
    dynamics = random_dynamics(setup, 20, seed=5)
    policy, config = random_rbf_policy(setup)
    means, covs = split_gaussian(M0, 0.01 * np.eye(4), (3,))
    result = search_policy(setup, 5, -0.2, policy, config, dynamics, means, covs, max_iterations=6)

    def mixture_objective(candidate) -> float:
        values = [
            float(objective_value_and_grad(setup, 5, -0.2, candidate, config, dynamics, m, s)[0])
            for m, s in zip(means, covs, strict=True)
        ]
        return float(np.mean(values))

    np.testing.assert_allclose(result.initial_objective, mixture_objective(policy), rtol=1e-12)
    np.testing.assert_allclose(result.objective, mixture_objective(result.policy), rtol=1e-10)
    assert result.objective < result.initial_objective


def test_context_components_follow_the_task() -> None:
    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    data = task.model_dump(mode="json")
    data["optimizer"]["start_split"] = ["theta"]
    means, covs = build_context(task_from_data(data)).start_components()
    assert means.shape == (2, 4)
    np.testing.assert_allclose(means[:, 3], [-0.1 / np.sqrt(2), 0.1 / np.sqrt(2)])
    np.testing.assert_allclose(covs[0].diagonal(), [0.01, 0.01, 0.01, 0.005])
    data["optimizer"]["start_split"] = ["phi"]
    with pytest.raises(Exception, match=r"optimizer\.start_split"):
        task_from_data(data)


def test_the_start_spread_widens_the_search_start_and_nothing_else(tmp_path: Path, monkeypatch):
    """optimizer.start_spread s: the policy search's p(x_0) has s times the standard deviations
    (split after widening), the predictions keep p(x_0); and the learning loop hands the widened
    components to the search."""
    from test_learn import _cheap_task

    import pilco_cli.learn.loop as loop
    from pilco_cli.cli import main

    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    data = task.model_dump(mode="json")
    data["optimizer"]["start_spread"] = 1.5
    context = build_context(task_from_data(data))
    means, covs = context.search_start_components()
    wide_means, wide_covs = split_gaussian(context.initial_mean, 2.25 * context.initial_cov, (3,))
    np.testing.assert_array_equal(means, wide_means)
    np.testing.assert_array_equal(covs, wide_covs)
    np.testing.assert_allclose(means[:, 3], [-0.15 / np.sqrt(2), 0.15 / np.sqrt(2)])
    plain_means, plain_covs = build_context(task).start_components()
    np.testing.assert_array_equal(context.start_components()[1], plain_covs)
    np.testing.assert_array_equal(context.start_components()[0], plain_means)

    seen = []

    def recording(*args, **kwargs):
        seen.append((np.asarray(args[6]), np.asarray(args[7])))
        return search_policy(*args, **kwargs)

    monkeypatch.setattr(loop, "search_policy", recording)
    small = _cheap_task(
        tmp_path / "task.yaml",
        searches=1,
        optimizer={"policy_iterations": 1, "policy_restarts": 0, "start_spread": 2.0},
        horizon={"initial": 0.2, "max": 0.2},
    )
    assert main(["train", str(small), "--run-dir", str(tmp_path / "run")]) == 0
    expected = build_context(load_task(small)).search_start_components()
    assert len(seen) == 1
    np.testing.assert_array_equal(seen[0][0], expected[0])
    np.testing.assert_array_equal(seen[0][1], expected[1])
    # Sigma_0 = 0.01 I widened to 0.04 I (this optimizer section splits nothing).
    np.testing.assert_allclose(expected[1][0].diagonal(), [0.04, 0.04, 0.04, 0.04])


def test_mixture_prediction_combines_the_components_by_their_moments() -> None:
    setup = cartpole_setup()
    dynamics = random_dynamics(setup, 20, seed=5)
    policy, config = random_rbf_policy(setup)
    cov = 0.01 * np.eye(4)
    single = predict_mixture(setup, 4, policy, config, dynamics, M0[None], cov[None])
    direct = predict_trajectory_jit(setup, 4, policy, config, dynamics, M0, cov)
    np.testing.assert_array_equal(np.asarray(single.cost_mean), np.asarray(direct.cost_mean))
    means, covs = split_gaussian(M0, cov, (3, 0))
    mixture = predict_mixture(setup, 4, policy, config, dynamics, means, covs)
    # At t = 0 the mixture is p(s_0) itself.
    np.testing.assert_allclose(np.asarray(mixture.state_mean[0]), M0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(mixture.state_cov[0]), cov, atol=1e-12)
    parts = [
        predict_trajectory_jit(setup, 4, policy, config, dynamics, m, s)
        for m, s in zip(means, covs, strict=True)
    ]
    part_means = np.stack([np.asarray(p.cost_mean) for p in parts])
    np.testing.assert_allclose(np.asarray(mixture.cost_mean), part_means.mean(axis=0))
    # The cost moments of the mixture at t = 0 agree with Monte Carlo samples of the mixture.
    rng = np.random.default_rng(1)
    which = rng.integers(0, len(means), 300_000)
    samples = means[which] + rng.standard_normal((300_000, 4)) @ np.linalg.cholesky(covs[0]).T
    point_cost = jax.jit(jax.vmap(lambda x: _state_cost(setup, x, jnp.zeros((4, 4)))[0]))
    costs = np.asarray(point_cost(jnp.asarray(samples)))
    np.testing.assert_allclose(float(mixture.cost_mean[0]), costs.mean(), rtol=0.01)
    np.testing.assert_allclose(float(mixture.cost_var[0]), costs.var(), rtol=0.03)


def _spread_from_success_task(base: Path, **changes) -> Path:
    """tests/test_stopping.py's balance task with the start spread 2 once success is predicted
    and the rule counting three trials."""
    from test_stopping import _balance_task

    optimizer = {"gp_iterations": 30, "policy_iterations": 20, "policy_restarts": 0}
    return _balance_task(
        base / "task.yaml",
        optimizer={**optimizer, "start_spread": 2.0, "start_spread_from": "predicted_success"},
        stopping={"successful_trials": 3},
        **changes,
    )


def test_the_spread_from_predicted_success_first_finds_then_widens(tmp_path: Path, monkeypatch):
    """optimizer.start_spread_from: predicted_success. The searches optimise on p(x_0) itself
    until a policy predicts success at the maximum horizon; that search then continues from that
    policy on the widened start, and every later search optimises on the widened start only."""
    from test_stopping import _trained

    import pilco_cli.learn.loop as loop
    from pilco_cli.context import run_context
    from pilco_cli.store import RunDirectory

    calls = []

    def recording(*args, **kwargs):
        result = search_policy(*args, **kwargs)
        calls.append((np.asarray(args[7]), args[3], result))
        return result

    monkeypatch.setattr(loop, "search_policy", recording)
    task = _spread_from_success_task(tmp_path, horizon={"initial": 0.8, "max": 1.5})
    run_dir, log = _trained(tmp_path, task)
    run = RunDirectory.open(run_dir)
    context, records = run_context(run), run.searches()
    plain = context.search_start_components(widened=False)[1]
    wide = context.search_start_components()[1]
    np.testing.assert_allclose(wide, 4.0 * plain)
    # Search 0 runs at 0.8 s, below the maximum horizon: p(x_0) only, whatever it predicts.
    assert records[0].summary.horizon < context.max_horizon
    assert not records[0].summary.spread and not loop.WarmStart.after(records[0]).spread
    switched = next(j for j, r in enumerate(records) if r.summary.spread)
    assert records[switched].summary.horizon == context.max_horizon
    assert all(not r.summary.spread for r in records[:switched])
    assert all(r.summary.spread for r in records[switched:])
    assert len(calls) == len(records) + 1  # one search optimised twice
    for seen, _, _ in calls[:switched]:
        np.testing.assert_array_equal(seen, plain)
    # The switching search: p(x_0), then the widened start from the policy the first
    # optimisation found; its stored trace and counts cover both.
    first, second = calls[switched], calls[switched + 1]
    np.testing.assert_array_equal(first[0], plain)
    np.testing.assert_array_equal(second[0], wide)
    assert second[1] is first[2].policy
    summary = records[switched].summary
    assert summary.iterations == first[2].iterations + second[2].iterations
    assert len(records[switched].optimizer.objective) == len(first[2].trace) + len(second[2].trace)
    assert summary.objective == second[2].objective
    # Every later search: one optimisation, on the widened start.
    for seen, _, _ in calls[switched + 2 :]:
        np.testing.assert_array_equal(seen, wide)
    assert f"search {switched}: success predicted at the maximum horizon on p(x_0)" in log
    assert "continuing from this policy with the start spread 2" in log
    run.close()


def test_the_spread_from_predicted_success_needs_a_spread(tmp_path: Path) -> None:
    task = load_task(ROOT / "tasks" / "cartpole.yaml")
    data = task.model_dump(mode="json")
    data["optimizer"]["start_spread_from"] = "predicted_success"
    data["optimizer"]["start_spread"] = 1.0
    with pytest.raises(Exception, match=r"optimizer\.start_spread_from"):
        task_from_data(data)
    data["optimizer"]["start_spread"] = 1.5
    assert task_from_data(data).optimizer.start_spread_from == "predicted_success"


def test_a_widened_policy_that_loses_the_success_is_dropped(tmp_path: Path, monkeypatch):
    """When the continuation on the widened start ends with a policy that no longer predicts
    success on p(x_0), the search keeps its policy from p(x_0), the spread stays off, and the
    next search at the maximum horizon tries again."""
    from test_stopping import _trained

    import pilco_cli.learn.loop as loop
    from pilco_cli.store import RunDirectory

    calls = []

    def sabotaging(*args, **kwargs):
        result = search_policy(*args, **kwargs)
        widened = not np.array_equal(np.asarray(args[7]), calls[0][0]) if calls else False
        if widened and not any(seen for _, seen, _ in calls):
            # The first continuation on the widened start: a policy that applies no force.
            result = result._replace(policy=jax.tree.map(jnp.zeros_like, result.policy))
        calls.append((np.asarray(args[7]), widened, result))
        return result

    monkeypatch.setattr(loop, "search_policy", sabotaging)
    task = _spread_from_success_task(tmp_path)
    run_dir, log = _trained(tmp_path, task)
    run = RunDirectory.open(run_dir)
    records = run.searches()
    assert [seen for _, seen, _ in calls[:4]] == [False, True, False, True]
    first, dropped, again, kept = (result for _, _, result in calls[:4])
    # Search 0 kept its policy from p(x_0), the spread stayed off; its costs count both.
    assert not records[0].summary.spread and records[1].summary.spread
    for stored, found in zip(
        jax.tree.leaves(records[0].policy), jax.tree.leaves(first.policy), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(stored), np.asarray(found))
    assert records[0].summary.objective == first.objective
    assert records[0].summary.iterations == first.iterations + dropped.iterations
    assert len(records[0].optimizer.objective) == len(first.trace)
    assert "was dropped" in records[0].optimizer.message
    # Search 1 tried again from its own policy on p(x_0), and kept the continuation.
    assert records[1].summary.objective == kept.objective
    assert len(records[1].optimizer.objective) == len(again.trace) + len(kept.trace)
    # Search 0's policy, never trained on the widened start, does not count toward the rule
    # although it predicted success at the maximum horizon (and, here, its trial succeeded).
    from pilco_cli.context import run_context
    from pilco_cli.learn.stopping import _streaks, predicts_success, trial_succeeded

    context, rollouts = run_context(run), run.rollouts()
    trial_0 = next(r for r in rollouts if r.kind == "policy" and r.policy_search == 0)
    assert predicts_success(context.task, records[0].summary) and trial_succeeded(context, trial_0)
    streaks = _streaks(context, [r.summary for r in records], rollouts)
    assert streaks[0] == 0 and streaks[1] == 1
    assert "search 0: the widened-start policy predicts A_T" in log and "dropped" in log
    assert "search 1: the widened-start policy predicts A_T" in log and "kept" in log
    run.close()


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    components=st.integers(2, 9),
    split=st.lists(st.integers(0, 3), min_size=1, max_size=2, unique=True),
)
def test_k_components_keep_the_mean_and_covariance(seed: int, components: int, split) -> None:
    """optimizer.start_split_components: K evenly spaced components per entry, each with 1/K of
    its variance along a lone split entry, the mixture's first two moments those of N(m, S)."""
    rng = np.random.default_rng(seed)
    factor = rng.normal(size=(4, 4))
    cov = factor @ factor.T + 0.1 * np.eye(4)
    try:
        means, covs = split_gaussian(M0, cov, tuple(split), components)
    except ValueError:
        return  # entries too strongly correlated (checked for K = 2 above)
    assert means.shape == (components ** len(split), 4)
    np.testing.assert_allclose(means.mean(axis=0), M0, atol=1e-12)
    mixture_cov = covs.mean(axis=0) + (means - M0).T @ (means - M0) / len(means)
    np.testing.assert_allclose(mixture_cov, cov, atol=1e-11)
    if len(split) == 1:
        i = split[0]
        np.testing.assert_allclose(covs[0][i, i], cov[i, i] / components, rtol=1e-12)
        steps = np.diff(np.sort(means[:, i]))
        np.testing.assert_allclose(steps, steps[0], rtol=1e-9)  # evenly spaced


def test_two_components_are_the_split_of_before() -> None:
    """K = 2 reproduces the original two-component split bit for bit (runs stay identical)."""
    cov = np.array(
        [[0.5, 0.1, 0.0, 0.0], [0.1, 0.2, 0.0, 0.0], [0, 0, 0.3, 0.05], [0, 0, 0.05, 0.1]]
    )
    means, covs = split_gaussian(M0, cov, (0, 3))
    offsets = [cov[:, i] / np.sqrt(2.0 * cov[i, i]) for i in (0, 3)]
    signs = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])
    np.testing.assert_array_equal(means, M0[None] + signs @ np.asarray(offsets))
    np.testing.assert_array_equal(covs[0], cov - sum(np.outer(a, a) for a in offsets))


def test_too_many_components_is_one_line(tmp_path: Path) -> None:
    from pilco_cli.errors import PilcoUserError

    data = yaml_task_with_split(["x", "theta"], 9)
    with pytest.raises(PilcoUserError, match="81 components, more than 64"):
        task_from_data(data, "task.yaml")


def yaml_task_with_split(split: list[str], components: int) -> dict:
    import yaml

    data = yaml.safe_load((ROOT / "tasks" / "cartpole.yaml").read_text())
    data["optimizer"] = {**data["optimizer"], "start_split": split}
    data["optimizer"]["start_split_components"] = components
    return data
