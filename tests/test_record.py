"""The typed run record: search and evaluation records round trip, the interaction time derived
from the rollouts, and runs of another layout version refused."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from pilco_cli.errors import PilcoUserError
from pilco_cli.integrity import seal
from pilco_cli.policies import LinearPolicy
from pilco_cli.record import (
    EvaluationRecord,
    Experience,
    OptimizerTrace,
    Prediction,
    RolloutRecord,
    SearchRecord,
    SearchSummary,
    StoredModel,
)
from pilco_cli.store import RunDirectory


def make_run(tmp_path: Path) -> RunDirectory:
    return RunDirectory.create(
        tmp_path / "run", runs_root=tmp_path, task_name="t", task_yaml="name: t\n", seed=3
    )


def rollout(steps: int, search: int, dt: float = 0.1) -> RolloutRecord:
    states = np.arange((steps + 1) * 2, dtype=float).reshape(steps + 1, 2)
    kind = "random" if search == -1 else "policy"
    return RolloutRecord(states, states + 1.0, np.zeros((steps, 1)), kind, search, dt, False)


def search_record(index: int) -> SearchRecord:
    rng = np.random.default_rng(index)
    values = dict(
        search=index,
        n=40,
        sparse=False,
        horizon=8,
        next_horizon=10,
        objective=1.5,
        initial_objective=2.5,
        predicted_V=3.25,
        final_cost_mean=0.5,
        final_cost_std=0.125,
        gp_fit_seconds=1.0,
        policy_search_seconds=2.0,
        prediction_seconds=0.5,
        iterations=6,
        evaluations=9,
        recovered="",
        restarts=1,
        winner=0,
    )
    model = {
        "inputs": rng.normal(size=(40, 3)),
        "targets": rng.normal(size=(40, 2)),
        "log_lengthscales": rng.normal(size=(2, 3)),
        "log_signal_std": rng.normal(size=2),
        "log_noise_std": rng.normal(size=2),
        "jitter": np.zeros(2),
    }
    return SearchRecord(
        summary=SearchSummary(**values),
        model=StoredModel(model),
        policy=LinearPolicy(weights=rng.normal(size=(1, 3)), offset=np.zeros(1)),
        prediction=Prediction(
            rng.normal(size=(9, 2)), rng.normal(size=(9, 2, 2)), rng.uniform(size=9), np.ones(9)
        ),
        optimizer=OptimizerTrace(rng.normal(size=6), np.array([1.5, 1.75]), "CONVERGENCE"),
    )


def test_a_search_record_round_trips_with_the_documented_layout(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    written = [search_record(index) for index in range(2)]
    for record in written:
        run.write_search(record)
    assert run.search_indices() == [0, 1]
    with h5py.File(run.path / "run.h5", "r") as handle:
        group = handle["searches/001"]
        assert sorted(group) == ["model", "optimizer", "policy", "prediction", "summary"]
        assert sorted(group["summary"]) == sorted(SearchSummary._fields)
        assert group["summary/n"].shape == () and group["summary/n"].dtype == np.int64
        assert group["policy/kind"].asstr()[()] == "linear"
        assert set(group.attrs) == {"complete", "checksum"} and group.attrs["complete"]
    for stored, record in zip(run.searches(), written, strict=True):
        assert stored.summary == record.summary
        assert stored.index == record.index
        for name in Prediction._fields:
            expected = getattr(record.prediction, name)
            np.testing.assert_array_equal(getattr(stored.prediction, name), expected)
        np.testing.assert_array_equal(stored.optimizer.objective, record.optimizer.objective)
        assert stored.optimizer.message == "CONVERGENCE"
        np.testing.assert_array_equal(stored.policy.weights, record.policy.weights)
        assert type(stored.policy) is LinearPolicy
        assert stored.model.inducing_inputs is None
        np.testing.assert_array_equal(
            stored.model.hyperparameters.log_lengthscales, record.model.group["log_lengthscales"]
        )
    assert run.search_summaries() == [record.summary for record in written]
    with pytest.raises(KeyError):
        run.search(2)


def test_an_evaluation_record_round_trips(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    assert not run.has_evaluation()
    rng = np.random.default_rng(0)
    distance = rng.uniform(size=(5, 4))
    distance[2, 3] = np.nan
    record = EvaluationRecord(
        states=rng.normal(size=(5, 4, 2)),
        actions=rng.normal(size=(5, 3, 1)),
        distance=distance,
        cost=rng.uniform(size=(5, 4)),
        aborted=np.array([False, False, True, False, False]),
        predicted_cost_mean=rng.uniform(size=4),
        predicted_cost_var=rng.uniform(size=4),
        summary={"rollouts": 5, "search": 0, "success_rate": None, "V_empirical": 1.25},
    )
    run.write_evaluation(record)
    stored = run.evaluation()
    assert stored.summary == record.summary
    for name in EvaluationRecord._fields[:-1]:
        np.testing.assert_array_equal(getattr(stored, name), getattr(record, name))
    with h5py.File(run.path / "run.h5", "r") as handle:
        assert "summary_json" in handle["evaluation"] and "summary" not in handle["evaluation"]


def test_the_interaction_time_is_that_of_the_rollouts_before_a_search(tmp_path: Path) -> None:
    run = make_run(tmp_path)
    for record in (rollout(10, -1), rollout(5, -1), rollout(8, 0), rollout(3, 1, dt=0.05)):
        run.append_rollout(record)
    experience = run.experience()
    assert experience.before(0) == pytest.approx(1.5)  # the random rollouts
    assert experience.before(1) == pytest.approx(2.3)  # and the trial of search 0
    assert experience.before(2) == experience.total == pytest.approx(2.45)
    assert [experience.trials_before(j) for j in range(3)] == [2, 3, 4]
    empty = Experience.of([])
    assert empty.total == 0.0 and empty.before(0) == 0.0 and empty.trials_before(3) == 0


@pytest.mark.parametrize("sealed", [True, False])
def test_a_run_of_another_layout_version_is_refused_in_one_line(tmp_path: Path, sealed) -> None:
    """As a later pilco would write it (its root checksum valid), or any file without checksums."""
    run = make_run(tmp_path)
    run.close()
    with h5py.File(run.path / "run.h5", "r+") as handle:
        handle.attrs["layout_version"] = 3
        if sealed:
            seal(handle)
        else:
            del handle.attrs["checksum"]
    with pytest.raises(PilcoUserError, match="layout_version 3") as raised:
        RunDirectory.open(run.path)
    assert "\n" not in str(raised.value) and "layout_version 1 and 2" in str(raised.value)
