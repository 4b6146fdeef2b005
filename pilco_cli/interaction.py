"""Interaction with the (simulated) system: controllers applied from x_0 ~ p(x_0), the task's abort
test, and the cost the system incurred.

Used alike by the learning loop (Algorithm 2: random rollouts, line 3; trials, line 11) and by the
evaluation (Algorithm 3: many test rollouts in one vectorised batch). A controller maps measured
system states (B, D_sys) and the step t to actions (B, F).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pilco_cli.context import LearningContext
from pilco_cli.errors import PilcoUserError
from pilco_cli.learn.data import policy_features
from pilco_cli.policies import policy_actions
from pilco_cli.record import RolloutRecord
from pilco_cli.spec import EvaluationSpec
from pilco_cli.systems.integrate import Rollouts, simulate

Controller = Callable[[np.ndarray, int], np.ndarray]


def policy_controller(context: LearningContext, policy) -> Controller:
    """The deterministic policy pi(x) (3.7) on measured system states (B, D_sys) -> (B, F)."""
    learned = list(context.learned_indices)

    def controller(observed: np.ndarray, t: int) -> np.ndarray:
        features = policy_features(np.asarray(observed)[:, learned], context.angle_indices)
        return np.asarray(policy_actions(policy, context.policy_config, features))

    return controller


def random_controller(context: LearningContext, rng: np.random.Generator) -> Controller:
    """Actions drawn uniformly from [-u_max, u_max] at every step (Algorithm 2, line 3)."""
    u_max = context.u_max

    def controller(observed: np.ndarray, t: int) -> np.ndarray:
        return rng.uniform(-u_max, u_max, size=(observed.shape[0], u_max.size))

    return controller


def abort_condition(context: LearningContext):
    """The task's abort test on true states (B, D_sys) -> (B,) bool, or None."""
    limits = context.task.evaluation.abort_limits(context.system.layout)
    if not limits:
        return None
    indices = np.array([index for index, _ in limits])
    bounds = np.array([bound for _, bound in limits])

    def abort(states: np.ndarray) -> np.ndarray:
        return np.any(np.abs(states[:, indices]) > bounds, axis=1)

    return abort


def interact(
    context: LearningContext,
    controller: Controller,
    steps: int,
    rng: np.random.Generator,
    count: int = 1,
    on_rollouts: Callable[[int, int], None] | None = None,
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> Rollouts:
    """Apply a controller to the system from x_0 ~ p(x_0) (Algorithm 2, line 11), or from
    x_0 ~ N(``start``) (mean, covariance over the system's state: a stage of a continuation);
    ``on_rollouts(done, count)`` follows a system that runs the rollouts a group at a time
    (:mod:`pilco_cli.systems.external`)."""
    mean, cov = start or (context.system_initial_mean, context.system_initial_cov)
    x0 = rng.multivariate_normal(mean, cov, count)
    with np.errstate(over="ignore", invalid="ignore"):  # a divergence is refused below
        rollouts = simulate(
            context.system,
            context.params,
            x0,
            controller,
            steps,
            context.dt,
            context.task.control.hold,
            np.asarray(context.task.measurement_noise, dtype=np.float64),
            rng,
            abort=abort_condition(context),
            on_rollouts=on_rollouts,
            delay=context.task.control.delay,
        )
    _refuse_divergence(context, rollouts)
    return rollouts


def _refuse_divergence(context: LearningContext, rollouts: Rollouts) -> None:
    """A rollout whose true state is not finite before its end: the integration diverged (the
    system's parameters, or a time step too long for them), and nothing learned from it or
    measured on it would mean anything."""
    steps = np.arange(rollouts.states.shape[1])
    valid = steps[None, :] <= np.asarray(rollouts.length)[:, None]
    diverged = valid & ~np.isfinite(rollouts.states).all(axis=2)
    if diverged.any():
        rollout, step = np.argwhere(diverged)[0]
        raise PilcoUserError(
            f"the simulation diverged: the state of rollout {rollout} is not finite after "
            f"{step} steps of {context.dt:g} s",
            where=f"system ({context.task.system.kind})",
            fix="check the system's parameters (and any --system change), or take a shorter dt",
        )


def rollout_record(context: LearningContext, rollouts: Rollouts, search: int) -> RolloutRecord:
    """The first rollout of a batch as the run records it, cut at its length (after an abort);
    ``search`` is the policy search whose policy acted, -1 for random actions."""
    length = int(rollouts.length[0])
    return RolloutRecord(
        states=rollouts.states[0, : length + 1],
        observed=rollouts.observed[0, : length + 1],
        actions=rollouts.actions[0, :length],
        kind="random" if search == -1 else "policy",
        policy_search=search,
        dt=context.dt,
        aborted=bool(rollouts.aborted[0]),
    )


def rollout_cost(context: LearningContext, states: np.ndarray) -> np.ndarray:
    """The incurred immediate cost c(x) (3.18 or 3.29) of system states (..., D_sys)."""
    return context.setup.cost.of_states(states[:, list(context.learned_indices)])


def incurred_distance_and_cost(
    context: LearningContext, rollouts: Rollouts
) -> tuple[np.ndarray, np.ndarray]:
    """Tip distance (R, T+1) and immediate cost (R, T+1) of simulated rollouts: after an abort the
    distance is NaN and the cost is 1, the saturating cost's maximum (a fallen system keeps paying
    the full cost for the rest of the horizon)."""
    states = np.asarray(rollouts.states)
    count, length = states.shape[:2]
    valid = np.arange(length)[None, :] <= np.asarray(rollouts.length)[:, None]
    distance = np.full((count, length), np.nan)
    cost = np.ones((count, length))
    flat_states = np.where(valid[..., None], states, 0.0).reshape(-1, states.shape[-1])
    distance_all = context.system.tip_distance(flat_states, context.params).reshape(count, -1)
    cost_all = rollout_cost(context, flat_states).reshape(count, -1)
    distance[valid] = distance_all[valid]
    cost[valid] = cost_all[valid]
    return distance, cost


def success_and_failure(
    evaluation: EvaluationSpec, aborted: np.ndarray, final_distance: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray]:
    """Per rollout: success and failure by its end (the definition of :mod:`pilco_cli.evaluate`).

    With a success distance, success is "not aborted and d(x_T) <= success distance"; without
    one, a task whose rollouts can be aborted counts the rollouts that were not as successes
    (Table 3.12: the unicycle "stabilised for 30 s" against "fall-over"), and any other task has
    no success rate (None; :attr:`EvaluationSpec.defines_success`). Failure is "aborted or
    d(x_T) > failure distance".
    """
    aborted = np.asarray(aborted, dtype=bool)
    final_distance = np.asarray(final_distance, dtype=float)
    if not evaluation.defines_success:
        success = None
    elif evaluation.success_distance is not None:
        success = (~aborted) & (final_distance <= evaluation.success_distance)
    else:
        success = ~aborted
    failure_distance = evaluation.failure_distance
    failure = aborted | (final_distance > failure_distance) if failure_distance else aborted
    return success, failure


def rollouts_succeeded(
    context: LearningContext, final_states: np.ndarray, aborted: np.ndarray
) -> np.ndarray | None:
    """Per rollout, whether it ended successful (:func:`success_and_failure`), judged on its
    final system states (B, D_sys): the true ones of a test rollout or the measured ones of a
    trial; None for a task without a notion of success."""
    distance = context.system.tip_distance(np.asarray(final_states), context.params)
    success, _ = success_and_failure(context.task.evaluation, aborted, np.atleast_1d(distance))
    return success
