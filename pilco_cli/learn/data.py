"""From recorded experience to GP training data, and the features the policy and the GP see.

Conventions (report sections 3.3 and 3.7.1):

- The *learned state* x is the system's state restricted to the task's learned entries (all of
  them except where the task drops some, as the unicycle drops its contact point x, y).
- Policy inputs are x with every angle replaced by its sine and cosine
  (:func:`pilco_cli.trig.replace_angles_indices`).
- Dynamics GP inputs are the policy inputs, then the previous action under first-order hold (the
  augmented state of section 3.7.1, u_{-1} = 0), then the action; targets are the state
  differences Delta_t = x_{t+1} - x_t (3.3) of the measured states, angles unwrapped.
- So the GP's noise is that of a difference of two measurements: the propagation's measurement
  noise is half of it (:func:`measurement_variance`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pilco_cli._jax import jnp
from pilco_cli.gp import DynamicsModel
from pilco_cli.trig import angle_matrix, augment, replace_angles_indices


def policy_features(states: np.ndarray, angle_indices: Sequence[int]) -> np.ndarray:
    """x (..., D) -> policy inputs (..., Dp): angles replaced by [sin..., cos...] (3.7.1)."""
    states = np.asarray(states, dtype=np.float64)
    d = states.shape[-1]
    augmented = np.asarray(augment(jnp.asarray(states), angle_matrix(d, angle_indices)))
    return augmented[..., list(replace_angles_indices(d, angle_indices))]


def transitions(
    observed: np.ndarray,
    actions: np.ndarray,
    angle_indices: Sequence[int],
    first_order_hold: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """GP inputs and targets of one rollout: observed (L+1, D) learned states, actions (L, F).

    Returns ``(inputs (L, Dp [+F] + F), targets (L, D))`` as described in the module docstring.
    """
    observed = np.asarray(observed, dtype=np.float64)
    actions = np.asarray(actions, dtype=np.float64).reshape(len(observed) - 1, -1)
    features = policy_features(observed[:-1], angle_indices)
    parts = [features]
    if first_order_hold:
        previous = np.vstack([np.zeros((1, actions.shape[1])), actions[:-1]])
        parts.append(previous)
    parts.append(actions)
    return np.hstack(parts), observed[1:] - observed[:-1]


def training_set(
    rollouts: Sequence[tuple[np.ndarray, np.ndarray]],
    learned_indices: Sequence[int],
    angle_indices: Sequence[int],
    first_order_hold: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Stack the transitions of every (observed (L+1, D_sys), actions (L, F)) rollout.

    ``learned_indices`` select the learned state from the system state; ``angle_indices`` are
    positions within the learned state.
    """
    inputs, targets = [], []
    for observed, actions in rollouts:
        if len(actions) == 0:
            continue
        x, y = transitions(
            np.asarray(observed)[:, list(learned_indices)], actions, angle_indices, first_order_hold
        )
        inputs.append(x)
        targets.append(y)
    return np.vstack(inputs), np.vstack(targets)


def measurement_variance(model: DynamicsModel, propagated_dim: int) -> np.ndarray:
    """The measurement noise the policy sees in the propagation, per propagated-state entry.

    The GP's targets are differences of two measured states, so its learned noise variance is
    about twice the measurement noise variance: half of it (as PILCO's implementation does), and
    0 for the previous action under first-order hold (it is known exactly).
    """
    variance = 0.5 * np.exp(2.0 * np.asarray(model.hyperparameters.log_noise_std))
    return np.concatenate([variance, np.zeros(propagated_dim - variance.size)])
