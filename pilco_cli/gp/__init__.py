"""Gaussian-process dynamics models: SE-ARD GPs, ML-II fit, FITC sparse GPs and exact moment
matching (chapter 2, section 3.8.1).

Public API (NumPy in, NumPy out; variances are *latent*, without observation noise)::

    from pilco_cli import gp
    model = gp.fit(X, Y, seed=0, init=None, noise_floor=1e-4)   # X (n, D), Y (n, E) -> GPModel
    mean, var = model.predict(Xs)                                # (m, E), (m, E)
    M, S, C = gp.moment_match(model, mu, Sigma)                  # (E,), (E, E), (D, E)
    next_model = gp.fit(X2, Y2, init=model.hyperparameters)      # warm start
    sparse = gp.fit_sparse(model, 300, rng=rng)                  # FITC, M = 300 -> SparseGPModel
    group = sparse.to_group()                                    # the stored form (dict)
    same = gp.model_from_group(group)                            # rebuilt exactly

Both :class:`GPModel` and :class:`SparseGPModel` satisfy the :class:`DynamicsModel` protocol
(``predict``, ``predictive()``, ``hyperparameters``, ``inducing_inputs`` (None for a full GP),
``is_sparse``, ``to_group()``); callers outside ``gp`` use only the protocol. The differentiable
core for jitted objectives is :func:`moment_match_core` on the fixed-shape pytree
:class:`PredictiveGP` made by ``model.predictive()`` (padded to :func:`bucket_size`).
"""

from pilco_cli.gp.dynamics import DynamicsModel, hyperparameters_from_group, model_from_group
from pilco_cli.gp.kernel import gram_matrix, se_ard, se_ard_gram, se_ard_gram_per_target
from pilco_cli.gp.model import (
    FitInfo,
    GPHyperparameters,
    GPModel,
    PredictiveGP,
    bucket_size,
    build_model,
    predict_core,
)
from pilco_cli.gp.moments import moment_match, moment_match_core
from pilco_cli.gp.sparse import SparseGPModel, build_sparse_model, sparse_nlml
from pilco_cli.gp.sparse_fit import fit_sparse
from pilco_cli.gp.swap import swap_inducing_inputs
from pilco_cli.gp.training import barrier_penalty, fit, negative_log_marginal_likelihood

__all__ = [
    "DynamicsModel",
    "FitInfo",
    "GPHyperparameters",
    "GPModel",
    "PredictiveGP",
    "SparseGPModel",
    "barrier_penalty",
    "bucket_size",
    "build_model",
    "build_sparse_model",
    "fit",
    "fit_sparse",
    "gram_matrix",
    "hyperparameters_from_group",
    "model_from_group",
    "moment_match",
    "moment_match_core",
    "negative_log_marginal_likelihood",
    "predict_core",
    "se_ard",
    "se_ard_gram",
    "se_ard_gram_per_target",
    "sparse_nlml",
    "swap_inducing_inputs",
]
