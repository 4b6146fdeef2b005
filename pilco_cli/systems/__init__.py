"""Simulated systems (layer 2): equations of motion, energies, tip distances and cost geometry of
the cart-pole, Pendubot, cart-double pendulum and robotic unicycle, and their batched simulation.

``get_system(kind)`` returns the :class:`System` of a kind in
:data:`pilco_cli.catalog.SYSTEM_KINDS`; its facts (state, actuators, parameters) are its catalog
entry, ``System.catalog_entry``. :mod:`pilco_cli.systems.integrate` steps and simulates any of
them.
"""

from __future__ import annotations

from pilco_cli.catalog import SYSTEM_KINDS, describe
from pilco_cli.systems.base import CostGeometry, System
from pilco_cli.systems.cartdouble import CartDouble, CartDoubleParams
from pilco_cli.systems.cartpole import CartPole, CartPoleParams
from pilco_cli.systems.integrate import Rollouts, simulate, step
from pilco_cli.systems.pendubot import Pendubot, PendubotParams
from pilco_cli.systems.unicycle import Unicycle, UnicycleParams

_SYSTEMS: dict[str, System] = {
    system.kind: system for system in (CartPole(), Pendubot(), CartDouble(), Unicycle())
}
assert tuple(_SYSTEMS) == SYSTEM_KINDS


def get_system(kind: str) -> System:
    """The simulated system of ``kind`` (one of :data:`pilco_cli.catalog.SYSTEM_KINDS`); an
    unknown kind is a user error."""
    return _SYSTEMS[describe(kind).kind]


__all__ = [
    "CartDouble",
    "CartDoubleParams",
    "CartPole",
    "CartPoleParams",
    "CostGeometry",
    "Pendubot",
    "PendubotParams",
    "Rollouts",
    "System",
    "Unicycle",
    "UnicycleParams",
    "get_system",
    "simulate",
    "step",
]
