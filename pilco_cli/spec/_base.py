"""Building blocks of the task models: the frozen base model, strict scalar types (bounded ones
for counts), field helper.

Numbers are strict (a YAML string or boolean is not a number), finite (no ``.nan``/``.inf``) and
integers are never silently truncated; sequences are stored as tuples so a task cannot be edited
after validation.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, Strict

from pilco_cli.spec import limits

Number = Annotated[float, Strict()]
Text = Annotated[str, Strict()]
PositiveNumber = Annotated[float, Strict(), Field(gt=0)]
NonNegativeNumber = Annotated[float, Strict(), Field(ge=0)]
PositiveInteger = Annotated[int, Strict(), Field(ge=1)]
NonNegativeInteger = Annotated[int, Strict(), Field(ge=0)]

# Bounded numbers (pilco_cli.spec.limits says why; the task reference shows each bound).
Seed = Annotated[int, Strict(), Field(ge=0, le=limits.MAX_INTEGER)]
TrialCount = Annotated[int, Strict(), Field(ge=1, le=limits.MAX_TRIALS)]
BasisCount = Annotated[int, Strict(), Field(ge=1, le=limits.MAX_BASIS_FUNCTIONS)]
GPPointCount = Annotated[int, Strict(), Field(ge=1, le=limits.MAX_GP_POINTS)]
TestRolloutCount = Annotated[int, Strict(), Field(ge=1, le=limits.MAX_TEST_ROLLOUTS)]
IterationCount = Annotated[int, Strict(), Field(ge=1, le=limits.MAX_ITERATIONS)]
OptionalIterationCount = Annotated[int, Strict(), Field(ge=0, le=limits.MAX_ITERATIONS)]
RestartCount = Annotated[int, Strict(), Field(ge=0, le=limits.MAX_RESTARTS)]
GrowthFactor = Annotated[float, Strict(), Field(ge=1.0, le=limits.MAX_GROWTH)]
SplitComponentCount = Annotated[int, Strict(), Field(ge=2, le=limits.MAX_START_COMPONENTS)]


class SpecModel(BaseModel):
    """Base of every task model: immutable, unknown keys rejected, finite numbers only."""

    model_config = ConfigDict(
        frozen=True, extra="forbid", allow_inf_nan=False, validate_default=True
    )


class FieldError(ValueError):
    """A check across fields failed; ``field`` is the dotted path of the offending entry,
    relative to the model that raised it ("" for that model itself)."""

    def __init__(self, field: str, reason: str, fix: str | None = None) -> None:
        self.field = field
        self.reason = reason
        self.fix = fix
        text = f"{field}: {reason}" if field else reason
        super().__init__(f"{text}; {fix}" if fix else text)


def spec_field(default: Any = ..., *, description: str, unit: str | None = None, **kw: Any) -> Any:
    """A pydantic ``Field`` whose description and unit are also read by the task reference."""
    return Field(default, description=description, json_schema_extra={"unit": unit}, **kw)
