"""Small propagation problems shared by the tests: a cart-pole setup, a random GP, an RBF policy."""

from __future__ import annotations

import numpy as np

from pilco_cli import gp
from pilco_cli.costs import CostModel
from pilco_cli.policies import PolicyConfig, init_rbf_policy
from pilco_cli.propagate import PropagationSetup


def cartpole_setup(first_order_hold: bool = False) -> PropagationSetup:
    """The cart-pole propagation setup: state [x, dx, dtheta, theta], cost on the tip (3.38)."""
    return PropagationSetup(
        state_dim=4,
        action_dim=1,
        angle_indices=(3,),
        first_order_hold=first_order_hold,
        cost=CostModel(
            kind="saturating",
            width=0.25,
            state_dim=4,
            angle_map=((0.0, 0.0, 0.0, 1.0),),
            j_indices=(0, 4, 5),
            C=((1.0, 0.6, 0.0), (0.0, 0.0, 0.6)),
            j_target=(0.0, 0.0, -1.0),
        ),
    )


def random_dynamics(setup: PropagationSetup, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    dim = len(setup.gp_inputs)
    inputs = rng.normal(size=(n, dim))
    targets = 0.3 * np.stack(
        [
            np.sin(inputs[:, 0] + inputs[:, -1]),
            np.cos(inputs[:, 1]) * inputs[:, 2],
            0.5 * np.tanh(inputs[:, 3] - inputs[:, -1]),
            np.sin(inputs[:, 4]),
        ],
        axis=1,
    )
    hyper = gp.GPHyperparameters(
        np.log(np.full((4, dim), 1.2)), np.log(np.full(4, 0.4)), np.log(np.full(4, 0.05))
    )
    return gp.build_model(inputs, targets, hyper).predictive()


def random_rbf_policy(setup: PropagationSetup, seed: int = 1):
    rng = np.random.default_rng(seed)
    dp = len(setup.policy_inputs)
    policy = init_rbf_policy(rng, 12, np.zeros(dp), np.eye(dp), setup.action_dim)
    # Larger pseudo-targets than the initialisation's so that the policy is far from linear.
    policy = policy._replace(pseudo_targets=rng.normal(size=policy.pseudo_targets.shape))
    return policy, PolicyConfig(u_max=(3.0,) * setup.action_dim)
