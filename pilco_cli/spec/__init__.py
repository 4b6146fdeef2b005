"""Layer 1: the task specification. Pydantic models of a task, loaded from YAML.

``load_task(path)`` reads and validates a task file; every bad input raises
:class:`pilco_cli.errors.PilcoUserError` with one line naming the file and the field.
``dump_task(task)`` writes the resolved task back. Durations are given in seconds and converted
to time steps only by :mod:`pilco_cli.spec.units` (``Task.steps``).
"""

from pilco_cli.spec.loading import (
    dump_task,
    load_task,
    parse_task,
    task_from_data,
    task_on_changed_system,
    updated_task,
)
from pilco_cli.spec.sections import (
    ControlSpec,
    CovarianceSpec,
    EvaluationSpec,
    HorizonSpec,
    InitialStateSpec,
    LinearPolicy,
    ModelSpec,
    OptimizerSpec,
    QuadraticCost,
    RandomRolloutsSpec,
    RbfPolicy,
    SaturatingCost,
    SparseSpec,
    StoppingSpec,
)
from pilco_cli.spec.system_params import (
    CartdoubleSystem,
    CartpoleSystem,
    PendubotSystem,
    UnicycleSystem,
)
from pilco_cli.spec.task import Task
from pilco_cli.spec.units import duration_to_steps

__all__ = [
    "CartdoubleSystem",
    "CartpoleSystem",
    "ControlSpec",
    "CovarianceSpec",
    "EvaluationSpec",
    "HorizonSpec",
    "InitialStateSpec",
    "LinearPolicy",
    "ModelSpec",
    "OptimizerSpec",
    "PendubotSystem",
    "QuadraticCost",
    "RandomRolloutsSpec",
    "RbfPolicy",
    "SaturatingCost",
    "SparseSpec",
    "StoppingSpec",
    "Task",
    "UnicycleSystem",
    "dump_task",
    "duration_to_steps",
    "load_task",
    "parse_task",
    "task_from_data",
    "task_on_changed_system",
    "updated_task",
]
