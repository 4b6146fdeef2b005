"""A long-term prediction from a chosen start beside the system's own trajectories (Fig. 3.20).

``pilco report RUN --predict-from X0`` passes N(X0, Sigma) to the model of a policy search with
its policy, as the report's Figure 3.20 does for the position-independent controller from
x0 = [-4, 0, 0, 0]: the model predicts the states over the evaluation duration "without any
evidence from measurements", by moment matching (section 3.4). Sigma is the covariance learning
started from: the task's first continuation stage's, or Sigma_0 when it has none. Rollouts
of the same policy on the system from x0 ~ N(X0, Sigma) are drawn over the predicted mean and its
95 % bounds (mean +- 1.96 standard deviations), one panel per learned state entry, and the share
of their states inside the bounds is reported: a model that is "fairly accurate and not
overconfident" keeps the true trajectories inside.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pilco_cli.errors import PilcoUserError

if TYPE_CHECKING:
    from pilco_cli.context import LearningContext
    from pilco_cli.store import RunDirectory

BOUND = 1.96  # half-width of the 95 % interval of a Gaussian, in standard deviations
TRUE_ROLLOUTS = 10


def parse_start(text: str, dim: int, names: tuple[str, ...]) -> np.ndarray:
    """The start state given as ``"v1,v2,..."`` (one number per state entry, in the system's
    order ``names``); anything else is a PilcoUserError."""
    try:
        values = np.array([float(part) for part in text.split(",")], dtype=np.float64)
    except ValueError:
        values = np.array([])
    if values.shape != (dim,) or not np.all(np.isfinite(values)):
        raise PilcoUserError(
            f"--predict-from {text!r} is not {dim} finite numbers",
            fix=f"give the start state as comma-separated numbers for {', '.join(names)}",
        )
    return values


def prediction_from(
    context: LearningContext, run: RunDirectory, search: int, start: np.ndarray, rng_seed: int
) -> dict[str, Any]:
    """The prediction of search ``search``'s model and policy from N(``start``, Sigma) (module
    docstring) over the evaluation duration, and the system's rollouts from the same
    distribution: times, predicted means and standard deviations of the learned state, the true
    learned states (R, steps+1, D) and the share of them inside the 95 % bounds per entry."""
    from pilco_cli.interaction import interact, policy_controller
    from pilco_cli.propagate import predict_trajectory_jit

    record = run.search(search)
    dynamics, noise = context.propagation_model(record.model.build())
    cov = context.task.initial_state.stages()[0][2]
    s_mean, s_cov = context.propagated_start(start, cov)
    steps = context.steps(context.task.evaluation.duration)
    predicted = predict_trajectory_jit(
        context.setup, steps, record.policy, context.policy_config, dynamics, s_mean, s_cov, noise
    )
    rng = np.random.default_rng([int(rng_seed), search])
    rollouts = interact(
        context,
        policy_controller(context, record.policy),
        steps,
        rng,
        count=TRUE_ROLLOUTS,
        start=(start, cov),
    )
    d = len(context.learned_indices)
    mean = np.asarray(predicted.state_mean)[:, :d]
    std = np.sqrt(np.maximum(np.diagonal(np.asarray(predicted.state_cov), axis1=1, axis2=2), 0))
    std = std[:, :d]
    true = np.asarray(rollouts.states)[:, :, list(context.learned_indices)]
    valid = ~np.isnan(true)
    inside = (np.abs(true - mean[None]) <= BOUND * std[None]) & valid
    return {
        "time": np.arange(steps + 1) * context.dt,
        "mean": mean,
        "std": std,
        "true": true,
        "inside": inside.sum(axis=(0, 1)) / np.maximum(valid.sum(axis=(0, 1)), 1),
        "search": search,
        "covariance": cov,
    }


def plot_prediction_from(result: dict[str, Any], names: tuple[str, ...], path: Path) -> None:
    """One panel per learned state entry: the predicted mean with its 95 % band (blue) and the
    system's trajectories (cyan), as Figure 3.20."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dim = len(names)
    columns = 2 if dim > 1 else 1
    rows = -(-dim // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5.5 * columns, 2.8 * rows), squeeze=False)
    time, mean, std = result["time"], result["mean"], result["std"]
    for index, name in enumerate(names):
        ax = axes[index // columns][index % columns]
        ax.fill_between(
            time, mean[:, index] - BOUND * std[:, index], mean[:, index] + BOUND * std[:, index],
            color="tab:blue", alpha=0.25, label="predicted 95 %",
        )  # fmt: skip
        ax.plot(time, mean[:, index], color="tab:blue", label="predicted mean")
        for k, trajectory in enumerate(result["true"][:, :, index]):
            ax.plot(time, trajectory, color="c", lw=0.8, label="system" if k == 0 else None)
        share = 100 * result["inside"][index]
        ax.set_title(f"{name}: {share:.0f} % of the system's states inside", fontsize=9)
        ax.set_xlabel("time (s)")
    for index in range(dim, rows * columns):
        axes[index // columns][index % columns].axis("off")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def checked_start(run: RunDirectory, start_text: str) -> tuple[LearningContext, np.ndarray]:
    """The run's context and the start state ``start_text`` of ``--predict-from``, or a
    PilcoUserError: a system that draws its own starts, a run without a search, a bad start."""
    from pilco_cli.context import run_context

    context = run_context(run)
    if not context.task.starts_can_be_set:
        raise PilcoUserError(
            "the environment draws its own start states (system.start: environment), so the "
            "system's rollouts cannot start from X0",
            where="--predict-from",
            fix="leave --predict-from out for this run",
        )
    if not run.search_indices():
        raise PilcoUserError(
            "the run has no policy search to predict with", where=str(run.path), fix="train it"
        )
    layout = context.system.layout
    return context, parse_start(start_text, layout.state_dim, layout.state_names)


def write_prediction_from(
    run: RunDirectory, context: LearningContext, start: np.ndarray, start_text: str, out: Path
) -> tuple[Path, str]:
    """``prediction_from_start.png`` in ``out`` for the last search of ``run`` from ``start``
    (:func:`checked_start`); returns the path and a markdown paragraph for the summary."""
    layout = context.system.layout
    search = run.search_indices()[-1]
    result = prediction_from(context, run, search, start, context.seed)
    names = tuple(layout.state_names[i] for i in context.learned_indices)
    path = out / "prediction_from_start.png"
    plot_prediction_from(result, names, path)
    shares = ", ".join(f"{n} {100 * s:.0f} %" for n, s in zip(names, result["inside"], strict=True))
    text = (
        f"## Prediction from x0 = [{start_text}]\n\n"
        f"The model and policy of search {search}, from N(x0, Sigma) with Sigma the covariance "
        f"learning started from (diagonal {np.diag(result['covariance']).tolist()}), beside "
        f"{TRUE_ROLLOUTS} rollouts on the system from the same distribution (Figure 3.20). "
        f"States inside the predicted 95 % bounds: {shares}.\n\n"
        "![prediction from start](prediction_from_start.png)\n"
    )
    return path, text
