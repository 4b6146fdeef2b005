"""Policies and dynamics models to and from the nested dicts stored in ``/searches/NNN/``.

``policy/``: attribute-like entry ``kind`` ("rbf" | "linear") and one dataset per parameter
(``centres``, ``pseudo_targets``, ``log_lengthscales`` or ``weights``, ``offset``).
``model/``: ``inputs`` (n, D), ``targets`` (n, E), ``log_lengthscales`` (E, D),
``log_signal_std`` (E,), ``log_noise_std`` (E,), ``jitter`` (E,) and, when fitted, the fit's
``nlml`` and ``iterations`` per output. A sparse model (above the task's threshold, section 3.8.1)
adds its ``inducing_inputs`` (M, D_in) and ``sparse_nlml``. The model is rebuilt exactly from data,
hyperparameters (and inducing inputs).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pilco_cli import gp
from pilco_cli.policies import LinearPolicy, RBFPolicy

_POLICY_TYPES = {"rbf": RBFPolicy, "linear": LinearPolicy}


def policy_group(policy) -> dict[str, Any]:
    """The stored form of a policy: its kind and its parameter arrays."""
    kind = "rbf" if isinstance(policy, RBFPolicy) else "linear"
    group: dict[str, Any] = {"kind": kind}
    for name, value in policy._asdict().items():
        group[name] = np.asarray(value, dtype=np.float64)
    return group


def policy_from_group(group: dict[str, Any]):
    """Inverse of :func:`policy_group`."""
    kind = group["kind"]
    kind = kind.decode() if isinstance(kind, bytes) else str(kind)
    cls = _POLICY_TYPES[kind]
    return cls(**{name: np.asarray(group[name], dtype=np.float64) for name in cls._fields})


def model_group(model: gp.GPModel | gp.SparseGPModel) -> dict[str, Any]:
    """The stored form of a dynamics model: training data, hyperparameters, jitter, fit info."""
    hyper = model.hyperparameters
    group: dict[str, Any] = {
        "inputs": np.asarray(model.inputs),
        "targets": np.asarray(model.targets),
        "log_lengthscales": np.asarray(hyper.log_lengthscales),
        "log_signal_std": np.asarray(hyper.log_signal_std),
        "log_noise_std": np.asarray(hyper.log_noise_std),
        "jitter": np.asarray(model.jitter),
    }
    if isinstance(model, gp.SparseGPModel):
        group["inducing_inputs"] = np.asarray(model.inducing_inputs)
        group["sparse_nlml"] = float(model.nlml)
        return group
    if model.fit_info is not None:
        group["nlml"] = np.asarray(model.fit_info.nlml)
        group["iterations"] = np.asarray(model.fit_info.iterations)
        group["jitter_retries"] = np.asarray(model.fit_info.jitter_retries)
    return group


def hyperparameters_from_group(group: dict[str, Any]) -> gp.GPHyperparameters:
    """The stored log-hyperparameters, for a warm start."""
    return gp.GPHyperparameters(
        np.asarray(group["log_lengthscales"]),
        np.asarray(group["log_signal_std"]),
        np.asarray(group["log_noise_std"]),
    )


def dynamics_from_group(group: dict[str, Any]) -> gp.GPModel | gp.SparseGPModel:
    """The stored dynamics model, rebuilt from its data and hyperparameters."""
    if "inducing_inputs" in group:
        return gp.build_sparse_model(
            np.asarray(group["inputs"]),
            np.asarray(group["targets"]),
            hyperparameters_from_group(group),
            np.asarray(group["inducing_inputs"]),
        )
    return gp.build_model(
        np.asarray(group["inputs"]),
        np.asarray(group["targets"]),
        hyperparameters_from_group(group),
    )


def dynamics_predictive(model: gp.GPModel | gp.SparseGPModel) -> gp.PredictiveGP:
    """The padded predictive representation the propagation uses, full or sparse alike."""
    if isinstance(model, gp.SparseGPModel):
        return gp.sparse_predictive(model)
    return gp.predictive(model)


def measurement_variance(model: gp.GPModel | gp.SparseGPModel, propagated_dim: int) -> np.ndarray:
    """The measurement noise the policy sees in the propagation, per propagated-state entry.

    The GP's targets are differences of two measured states, so its learned noise variance is
    about twice the measurement noise variance: half of it (as PILCO's implementation does), and
    0 for the previous action under first-order hold (it is known exactly).
    """
    variance = 0.5 * np.exp(2.0 * np.asarray(model.hyperparameters.log_noise_std))
    return np.concatenate([variance, np.zeros(propagated_dim - variance.size)])
