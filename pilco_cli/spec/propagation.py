"""The ``propagation`` section of a task: how the policy search evaluates a policy (section 3.7.1).

``moment_matching`` is PILCO's long-term prediction (sections 3.4.3-3.4.4,
:mod:`pilco_cli.propagate`); ``pegasus`` replaces it by the sampling scheme of the report's
Algorithm 4 (Ng & Jordan 2000, :mod:`pilco_cli.pegasus`) with a fixed number of scenarios.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, Strict

from pilco_cli.spec._base import SpecModel, spec_field

MAX_SCENARIOS = 10_000
"""Each scenario is one sampled trajectory per objective evaluation; S = 100 costs about as much
as 1.4 moment-matched evaluations of the cart-pole (docs/pegasus.md), so 10,000 about 140."""

ScenarioCount = Annotated[int, Strict(), Field(ge=1, le=MAX_SCENARIOS)]


class PropagationSpec(SpecModel):
    """The policy evaluation of the policy search: moment matching or PEGASUS (section 3.7.1)."""

    method: Literal["moment_matching", "pegasus"] = spec_field(
        "moment_matching",
        description="How the policy search evaluates V (3.2): `moment_matching`, the Gaussian "
        "long-term prediction of sections 3.4.3-3.4.4; `pegasus`, the report's Algorithm 4 (Ng "
        "and Jordan 2000): the mean cost of `scenarios` sampled trajectories, each from a start "
        "state drawn from the search's p(x_0) and with random numbers fixed for the whole search "
        "(docs/pegasus.md). The stored prediction of each search is the moment-matched one "
        "either way.",
    )
    scenarios: ScenarioCount = spec_field(
        10,
        description="Number S of PEGASUS scenarios (start states and their fixed random "
        "numbers) per policy search; used by `method: pegasus` only.",
    )
