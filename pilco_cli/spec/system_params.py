"""Physical parameters of the shipped systems (report appendices B and C, unicycle notes).

The field names are the symbols the simulators use. Each model also knows how many actuators the
system has and the upright target of the report's tables (``None`` = "don't care"), in the
system's own state coordinates (order of :data:`pilco_cli.layouts.STATE_LAYOUTS`).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

from pydantic import Field

from pilco_cli.spec._base import PositiveNumber, SpecModel, spec_field

GRAVITY = 9.82  # m/s^2, as everywhere in the report


def _gravity() -> PositiveNumber:
    return spec_field(GRAVITY, description="Acceleration of gravity.", unit="m/s^2")


class SystemModel(SpecModel):
    """Common interface of the system models: the names (and so the number) of the actuators."""

    action_names: ClassVar[tuple[str, ...]] = ()

    @property
    def action_dim(self) -> int:
        """Number of control inputs, the length of ``control.u_max``."""
        return len(self.action_names)


class CartpoleSystem(SystemModel):
    """Cart with a freely swinging pendulum (report appendix B.1, table C.1)."""

    kind: Literal["cartpole"] = spec_field(description="System kind.")
    m1: PositiveNumber = spec_field(0.5, description="Mass of the cart.", unit="kg")
    m2: PositiveNumber = spec_field(0.5, description="Mass of the pendulum.", unit="kg")
    l: PositiveNumber = spec_field(0.6, description="Length of the pendulum.", unit="m")
    b: PositiveNumber = spec_field(
        0.1, description="Friction coefficient between cart and ground.", unit="N s/m"
    )
    g: PositiveNumber = _gravity()

    action_names: ClassVar[tuple[str, ...]] = ("force",)
    # Table C.1: x = [0, *, *, pi + 2k pi].
    default_cost_target: ClassVar[tuple[float | None, ...]] = (0.0, None, None, math.pi)


class PendubotSystem(SystemModel):
    """Two-link arm, torque at the inner joint, optionally also at the outer one (B.2, C.2)."""

    kind: Literal["pendubot"] = spec_field(description="System kind.")
    m2: PositiveNumber = spec_field(0.5, description="Mass of the inner link.", unit="kg")
    m3: PositiveNumber = spec_field(0.5, description="Mass of the outer link.", unit="kg")
    l2: PositiveNumber = spec_field(0.6, description="Length of the inner link.", unit="m")
    l3: PositiveNumber = spec_field(0.6, description="Length of the outer link.", unit="m")
    g: PositiveNumber = _gravity()
    actuated: Literal["inner", "both"] = spec_field(
        "inner",
        description="Actuated joints: 'inner' (the Pendubot) or 'both' (section 3.7.2, second "
        "experiment); sets the number of entries of control.u_max.",
    )

    # Table C.2: x = [*, *, 2 k2 pi, 2 k3 pi].
    default_cost_target: ClassVar[tuple[float | None, ...]] = (None, None, 0.0, 0.0)

    @property
    def action_names(self) -> tuple[str, ...]:  # type: ignore[override]
        if self.actuated == "both":
            return ("torque_inner", "torque_outer")
        return ("torque_inner",)


class CartdoubleSystem(SystemModel):
    """Cart with an attached double pendulum (report appendix B.3, table C.3)."""

    kind: Literal["cartdouble"] = spec_field(description="System kind.")
    m1: PositiveNumber = spec_field(0.5, description="Mass of the cart.", unit="kg")
    m2: PositiveNumber = spec_field(0.5, description="Mass of the inner pendulum.", unit="kg")
    m3: PositiveNumber = spec_field(0.5, description="Mass of the outer pendulum.", unit="kg")
    l2: PositiveNumber = spec_field(0.6, description="Length of the inner pendulum.", unit="m")
    l3: PositiveNumber = spec_field(0.6, description="Length of the outer pendulum.", unit="m")
    b: PositiveNumber = spec_field(
        0.1, description="Friction coefficient between cart and ground.", unit="N s/m"
    )
    g: PositiveNumber = _gravity()

    action_names: ClassVar[tuple[str, ...]] = ("force",)
    # Table C.3: x = [0, *, *, *, 2 k2 pi, 2 k3 pi].
    default_cost_target: ClassVar[tuple[float | None, ...]] = (0.0, None, None, None, 0.0, 0.0)


class UnicycleSystem(SystemModel):
    """Robotic unicycle: wheel, frame and turntable (table C.4, ``shared/notes/unicycle.md``)."""

    kind: Literal["unicycle"] = spec_field(description="System kind.")
    mt: PositiveNumber = spec_field(10.0, description="Mass of the turntable.", unit="kg")
    mw: PositiveNumber = spec_field(1.0, description="Mass of the wheel.", unit="kg")
    mf: PositiveNumber = spec_field(23.5, description="Mass of the frame.", unit="kg")
    rw: PositiveNumber = spec_field(
        0.225, description="Radius of the wheel (table C.4 rounds it to 0.22).", unit="m"
    )
    rf: PositiveNumber = spec_field(
        0.54, description="Frame length, wheel axle to frame centre of mass.", unit="m"
    )
    rt: PositiveNumber = spec_field(0.27, description="Turntable offset above the frame.", unit="m")
    Cw: PositiveNumber = spec_field(
        0.0484, description="Wheel moment of inertia about its spin axis.", unit="kg m^2"
    )
    Aw: PositiveNumber = spec_field(
        0.0242, description="Wheel moment of inertia about a diameter.", unit="kg m^2"
    )
    Cf: PositiveNumber = spec_field(0.8292, description="Frame moment of inertia C.", unit="kg m^2")
    Bf: PositiveNumber = spec_field(0.4608, description="Frame moment of inertia B.", unit="kg m^2")
    Af: PositiveNumber = spec_field(0.4248, description="Frame moment of inertia A.", unit="kg m^2")
    Ct: PositiveNumber = spec_field(
        0.2, description="Turntable moment of inertia about its spin axis.", unit="kg m^2"
    )
    At: PositiveNumber = spec_field(
        1.3, description="Turntable moment of inertia about a diameter.", unit="kg m^2"
    )
    g: PositiveNumber = _gravity()

    action_names: ClassVar[tuple[str, ...]] = ("turntable_torque", "wheel_torque")
    # Table C.4: theta = 2 k1 pi and psi_f = 2 k2 pi; x and y (simulator only) are "don't care".
    default_cost_target: ClassVar[tuple[float | None, ...]] = (
        (None,) * 7 + (0.0,) + (None,) * 2 + (0.0,) + (None,)
    )


SystemSpec = Annotated[
    CartpoleSystem | PendubotSystem | CartdoubleSystem | UnicycleSystem,
    Field(discriminator="kind"),
]

SYSTEM_MODELS: dict[str, type[SystemModel]] = {
    "cartpole": CartpoleSystem,
    "pendubot": PendubotSystem,
    "cartdouble": CartdoubleSystem,
    "unicycle": UnicycleSystem,
}
