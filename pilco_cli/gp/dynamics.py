"""The protocol of a dynamics model, full GP or FITC sparse GP alike, and its stored form.

Everything outside ``gp`` uses a dynamics model through :class:`DynamicsModel`: point prediction
(eqs. 2.11-2.12 or 2.30-2.31), the padded :class:`PredictiveGP` that the moment matching of the
propagation consumes (section 2.3.2), the hyperparameters that warm-start the next fit, the
inducing inputs (None for a full GP) and the stored form. :class:`~pilco_cli.gp.model.GPModel`
and :class:`~pilco_cli.gp.sparse.SparseGPModel` both satisfy it.

Stored form (``model/`` of ``/searches/NNN/``), written by ``model.to_group()`` and read by
:func:`model_from_group`: ``inputs`` (n, D), ``targets`` (n, E), ``log_lengthscales`` (E, D),
``log_signal_std`` (E,), ``log_noise_std`` (E,), ``jitter`` (E,) and, when fitted, the fit's
``nlml``, ``iterations`` and ``jitter_retries`` per output. A sparse model (above the task's
threshold, section 3.8.1) has its ``inducing_inputs`` (M, D) and ``sparse_nlml`` instead of the
fit's entries. The model is rebuilt exactly from data, hyperparameters (and inducing inputs).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from pilco_cli.gp.model import GPHyperparameters, PredictiveGP, build_model
from pilco_cli.gp.sparse import build_sparse_model


@runtime_checkable
class DynamicsModel(Protocol):
    """E GPs conditioned on n training pairs (inputs (n, D), targets (n, E)); read-only.

    ``predict(test_inputs (m, D))`` -> latent ``(mean (m, E), variance (m, E))``;
    ``predictive(pad_to=None)`` -> the :class:`PredictiveGP` padded to
    :func:`~pilco_cli.gp.model.bucket_size` of ``num_points`` (training inputs, or inducing
    inputs for a sparse model); ``to_group()`` -> the stored form of this module's docstring.
    """

    @property
    def inputs(self) -> np.ndarray: ...

    @property
    def targets(self) -> np.ndarray: ...

    @property
    def hyperparameters(self) -> GPHyperparameters: ...

    @property
    def jitter(self) -> np.ndarray: ...

    @property
    def inducing_inputs(self) -> np.ndarray | None: ...

    @property
    def is_sparse(self) -> bool: ...

    @property
    def num_points(self) -> int: ...

    @property
    def input_dim(self) -> int: ...

    @property
    def target_dim(self) -> int: ...

    def predict(self, test_inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def predictive(self, pad_to: int | None = None) -> PredictiveGP: ...

    def to_group(self) -> dict[str, Any]: ...


def hyperparameters_from_group(group: dict[str, Any]) -> GPHyperparameters:
    """The stored log-hyperparameters, e.g. to warm-start the next fit."""
    return GPHyperparameters(
        np.asarray(group["log_lengthscales"]),
        np.asarray(group["log_signal_std"]),
        np.asarray(group["log_noise_std"]),
    )


def model_from_group(group: dict[str, Any]) -> DynamicsModel:
    """The stored dynamics model (``model.to_group()``), rebuilt from its data and
    hyperparameters (and inducing inputs): the same arrays as the model that was stored."""
    if "inducing_inputs" in group:
        return build_sparse_model(
            np.asarray(group["inputs"]),
            np.asarray(group["targets"]),
            hyperparameters_from_group(group),
            np.asarray(group["inducing_inputs"]),
        )
    return build_model(
        np.asarray(group["inputs"]),
        np.asarray(group["targets"]),
        hyperparameters_from_group(group),
    )
