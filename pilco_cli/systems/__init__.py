"""Simulated systems (layer 2): equations of motion, energies, tip distances and cost geometry of
the cart-pole, Pendubot, cart-double pendulum and robotic unicycle, and their batched simulation.

``get_system(kind)`` returns the :class:`System` of a kind in
:data:`pilco_cli.catalog.SYSTEM_KINDS`; its facts (state, actuators, parameters) are its catalog
entry, ``System.catalog_entry``. ``system_of(task.system)`` returns the system a task names: a
shipped one, a checked plug-in (:mod:`pilco_cli.systems.plugin`), a system over a socket
(:mod:`pilco_cli.systems.remote`) or a Gymnasium environment (:mod:`pilco_cli.systems.gym`).
:mod:`pilco_cli.systems.integrate` steps and simulates any of them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pilco_cli.catalog import SYSTEM_KINDS, describe
from pilco_cli.errors import PilcoUserError
from pilco_cli.systems.base import CostGeometry, System
from pilco_cli.systems.cartdouble import CartDouble, CartDoubleParams
from pilco_cli.systems.cartpole import CartPole, CartPoleParams
from pilco_cli.systems.external import ExternalSystem
from pilco_cli.systems.integrate import Rollouts, simulate, step
from pilco_cli.systems.pendubot import Pendubot, PendubotParams
from pilco_cli.systems.plugin import plugin_system
from pilco_cli.systems.remote import RemoteSystem
from pilco_cli.systems.unicycle import Unicycle, UnicycleParams

_SYSTEMS: dict[str, System] = {
    system.kind: system for system in (CartPole(), Pendubot(), CartDouble(), Unicycle())
}
assert tuple(_SYSTEMS) == SYSTEM_KINDS


def get_system(kind: str) -> System:
    """The simulated system of ``kind`` (one of :data:`pilco_cli.catalog.SYSTEM_KINDS`); an
    unknown kind is a user error."""
    return _SYSTEMS[describe(kind).kind]


def system_of(spec: Any, hold: str = "zero_order", delay: float = 0.0) -> System:
    """The system of a task's validated ``system`` section, to be driven under ``hold``
    (``control.hold``) with actions ``delay`` seconds late (``control.delay``): the shipped
    system of its kind, the plug-in it names (``kind: python``, checked with the task's
    parameters), a system over a socket or a Gymnasium environment (read once, to check the
    task's state locations). A discrete or external system takes zero-order hold only, on time."""
    if spec.kind == "socket":
        system: System = _remote_system(spec)
    elif spec.kind == "gymnasium":
        from pilco_cli.systems.gym import GymSystem  # imports nothing of Gymnasium itself

        system = GymSystem(spec)
        system.check()
    elif spec.kind == "python":
        system = plugin_system(spec.plugin, spec.parameter_values(), "system")
    else:
        return get_system(spec.kind)
    if system.discrete or isinstance(system, ExternalSystem):
        how = "steps discretely" if system.discrete else "holds each action itself"
        if hold != "zero_order":
            raise PilcoUserError(
                f"the {system.kind} {how}, one action per interval",
                "control.hold",
                "use control.hold: zero_order",
            )
        if delay > 0:
            raise PilcoUserError(
                f"the {system.kind} {how}, so the tool cannot delay its actions",
                "control.delay",
                "use control.delay: 0 (a real system's delay is in its measurements already)",
            )
    return system


def _remote_system(spec: Any) -> RemoteSystem:
    described = system_of(spec.describes)
    address = None
    if spec.address is not None:
        host, port = spec.address.rsplit(":", 1)
        address = (host.strip("[]"), int(port))
    directory = Path(spec.path) if spec.path else None
    return RemoteSystem(
        described,
        address=address,
        command=spec.command,
        directory=directory,
        timeout=spec.timeout,
    )


__all__ = [
    "CartDouble",
    "CartDoubleParams",
    "CartPole",
    "CartPoleParams",
    "CostGeometry",
    "Pendubot",
    "PendubotParams",
    "RemoteSystem",
    "Rollouts",
    "System",
    "Unicycle",
    "UnicycleParams",
    "get_system",
    "simulate",
    "step",
    "system_of",
]
