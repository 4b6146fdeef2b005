"""The dynamics-model protocol, the stored form, and the jitter ladder shared by full and FITC GPs.

Evidence: exact (bitwise) equality of a model rebuilt from its stored form, and a jitter ladder
driven by an evaluation whose failures are scripted.
"""

from __future__ import annotations

import numpy as np
import pytest

from pilco_cli import gp
from pilco_cli.gp.jitter import JITTER_LADDER, jitter_rungs, with_stable_jitter

COMMON = ["inputs", "targets", "log_lengthscales", "log_signal_std", "log_noise_std", "jitter"]


def data(seed: int = 0, count: int = 40):
    rng = np.random.default_rng(seed)
    inputs = rng.normal(size=(count, 2))
    targets = np.c_[np.sin(inputs[:, 0]), inputs[:, 0] * inputs[:, 1]]
    targets = targets + 0.01 * rng.normal(size=targets.shape)
    return inputs, targets


def identical(first, second) -> bool:
    first, second = np.asarray(first), np.asarray(second)
    return first.shape == second.shape and first.tobytes() == second.tobytes()


def test_full_and_sparse_models_are_dynamics_models_rebuilt_exactly_from_their_stored_form():
    inputs, targets = data()
    full = gp.fit(inputs, targets, seed=0, max_iterations=30)
    sparse = gp.build_sparse_model(inputs, targets, full.hyperparameters, inputs[:7] + 0.05)
    expected_keys = {
        False: [*COMMON, "nlml", "iterations", "jitter_retries"],
        True: [*COMMON, "inducing_inputs", "sparse_nlml"],
    }
    for model in (full, sparse):
        assert isinstance(model, gp.DynamicsModel)
        group = model.to_group()
        assert list(group) == expected_keys[model.is_sparse]
        rebuilt = gp.model_from_group(group)
        assert rebuilt.is_sparse == model.is_sparse
        assert (rebuilt.inducing_inputs is None) == (not model.is_sparse)
        for got, want in zip(rebuilt.predictive(), model.predictive(), strict=True):
            assert identical(got, want)
        # The rebuilt full GP was not fitted: its stored form lacks only the fit's entries.
        for key, value in rebuilt.to_group().items():
            assert identical(value, group[key])
        assert rebuilt.predictive().inputs.shape[0] == gp.bucket_size(model.num_points)
        assert identical(rebuilt.predict(inputs[:5])[0], model.predict(inputs[:5])[0])
    assert sparse.to_group()["sparse_nlml"] == sparse.nlml
    assert identical(sparse.inducing_inputs, inputs[:7] + 0.05)
    warm = gp.hyperparameters_from_group(full.to_group())
    for got, want in zip(warm, full.hyperparameters, strict=True):
        assert identical(got, want)


def test_a_full_gp_built_from_given_hyperparameters_stores_no_fit_entries():
    inputs, targets = data(1)
    hyper = gp.GPHyperparameters(np.zeros((2, 2)), np.zeros(2), np.full(2, -2.0))
    assert list(gp.build_model(inputs, targets, hyper).to_group()) == COMMON


def test_the_jitter_ladder_raises_each_failing_target_alone():
    assert jitter_rungs() == JITTER_LADDER
    assert jitter_rungs(1e-8) == (1e-8, 1e-6, 1e-4, 1e-2, 1.0)
    calls = []

    def evaluate(jitters):
        calls.append(jitters.copy())
        # Target 0 needs a relative jitter of 1e-6, target 1 none.
        return np.array([jitters[0] >= 1e-6 * 2.0, True]), "result"

    jitters, result = with_stable_jitter(evaluate, np.array([2.0, 3.0]))
    assert result == "result" and len(calls) == 5  # rungs 0, 1e-12, 1e-10, 1e-8, 1e-6
    assert jitters.tolist() == [1e-6 * 2.0, 0.0]
    with pytest.raises(np.linalg.LinAlgError, match="never"):
        with_stable_jitter(lambda jitters: ([False], None), [1.0], failure="never")


def test_swaps_climb_the_jitter_ladder_for_coincident_inducing_inputs():
    # Without a jitter floor, coincident inducing inputs make K_MM singular: the statistics of
    # the swap heuristic need the ladder too (per target).
    inputs, targets = data(2)
    hyper = gp.GPHyperparameters(np.zeros((2, 2)), np.zeros(2), np.full(2, np.log(0.01)))
    start = np.vstack([inputs[:4], inputs[:4]])
    result = gp.swap_inducing_inputs(hyper, start, inputs, targets, max_swaps=2, jitter_floor=0.0)
    assert np.isfinite(result.nlml) and result.nlml <= result.nlml_start
