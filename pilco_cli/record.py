"""The run record: the layout of ``run.h5`` and the typed records stored in it.

This module is the one place that knows the groups, datasets and attributes of ``run.h5``; the run
directory (:mod:`pilco_cli.store`) reads and writes these records, and everybody else works with
the records. Layout (``layout_version`` 2):

- root attributes ``pilco_version`` (str), ``task`` (str), ``seed`` (int), ``created`` (UTC ISO
  8601, e.g. ``2025-01-31T12:00:00Z``), ``layout_version`` (int), ``software`` (str, the Python
  and numerical library versions the run was created with) and ``cpus`` (int, the CPUs the
  creating process could use: XLA and OpenBLAS size their thread pools by them, which changes the
  last digits of the policy search) and ``processor`` (str, the processor's model and vector
  extensions, :func:`pilco_cli.store.processor_description`: XLA's code, and so the last digits,
  follow them), the last three absent in runs made before they were recorded;
  ``task_fingerprint`` (str, :func:`task_fingerprint` of ``task.yaml``, checked whenever the run
  is opened);
- ``/rollouts/NNN/`` (NNN = 000, 001, ...), one group per interaction with the system, in order
  (:class:`RolloutRecord`): datasets ``states`` (steps+1, D) true noise-free states in the system's
  own coordinates (angles unwrapped), ``observed`` (steps+1, D) as measured, ``actions`` (steps, F)
  as applied; attributes ``kind`` ("random" | "policy"), ``policy_search`` (int, -1 for random),
  ``dt`` (float), ``aborted`` (bool);
- ``/searches/NNN/``, one group per policy search (:class:`SearchRecord`): ``summary/`` (0-d
  datasets, :class:`SearchSummary`), ``model/`` (the dynamics model, :class:`StoredModel`),
  ``policy/`` (``kind`` and the parameter arrays), ``prediction/`` (``state_mean`` (T+1, D),
  ``state_cov`` (T+1, D, D), ``cost_mean`` (T+1,), ``cost_var`` (T+1,)), ``optimizer/``
  (``objective`` trace, ``restart_objectives``, ``message``);
- ``/evaluation/`` (:class:`EvaluationRecord`): written by ``pilco evaluate``: datasets
  ``states`` (R, steps+1, D), ``actions`` (R, steps, F), ``distance`` and ``cost`` (R, steps+1),
  ``aborted`` (R,), ``predicted_cost_mean`` and ``predicted_cost_var`` (steps+1,), and
  ``summary_json`` (the table rows);
- ``/evaluation/curve/`` (:class:`LearningCurve`): only after ``pilco evaluate --all-searches``,
  written in the same commit as the evaluation it belongs to (whose tested search is its last):
  1-d datasets ``search`` (int), ``interaction_s``, ``success_rate`` (NaN where the task has no
  success rate), ``failure_rate``, ``V_empirical`` and ``V_predicted``, one entry per search;
  attributes ``rollouts`` (the test rollouts of every search) and ``test_seed``;
- ``/amendments/NNN/`` (:class:`Amendment`): present only where the task file was changed during
  the run by a change that leaves every stored result as it is: datasets ``reason``,
  ``previous_task_yaml`` and ``task_yaml``.

Every group carries ``complete = True`` once written (:mod:`pilco_cli.h5tree`) and a
``checksum`` (:mod:`pilco_cli.integrity`); arrays carry HDF5's Fletcher-32 filter. Strings are
variable-length UTF-8, numbers 0-d datasets, arrays as they are. Layout 1 is layout 2 without
checksums, filters or fingerprint (the HDF5 1.8 format): it is read as it is, unverified, and
rebuilt as layout 2 before it is written to.

Derived quantities of the record (the interaction time before a search, the total interaction,
the trials a search learned from) are computed here once, by :class:`Experience`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

LAYOUT_VERSION = 2
UNVERIFIED_LAYOUT = 1  # read as it is, rebuilt as LAYOUT_VERSION before it is written to
ROOT_ATTRIBUTES = ("pilco_version", "task", "seed", "created", "layout_version")
FINGERPRINT = "task_fingerprint"
ROLLOUTS = "rollouts"
SEARCHES = "searches"
EVALUATION = "evaluation"
CURVE = "curve"  # the learning curve, a member of /evaluation
EVALUATION_CURVE = f"{EVALUATION}/{CURVE}"
AMENDMENTS = "amendments"
ROLLOUT_KINDS = ("random", "policy")


def group_name(index: int) -> str:
    """The name of the ``index``-th rollout, search or amendment group: zero-padded to 3 digits."""
    return f"{index:03d}"


def member_path(container: str, index: int) -> str:
    """The path of the ``index``-th group of ``container`` (``rollouts``, ``searches``, ...)."""
    return f"{container}/{group_name(index)}"


def task_fingerprint(task_yaml: str) -> str:
    """The fingerprint of a task file's text as stored: the SHA-256 (hex) of its UTF-8 bytes."""
    return hashlib.sha256(task_yaml.encode("utf-8")).hexdigest()


def root_attributes(
    pilco_version: str,
    task: str,
    seed: int,
    created: str,
    software: str,
    cpus: int,
    processor: str,
    task_yaml: str,
) -> dict[str, Any]:
    """The root attributes of a new run (module docstring), in the order they are written."""
    return {
        "pilco_version": pilco_version,
        "task": task,
        "seed": int(seed),
        "created": created,
        "layout_version": LAYOUT_VERSION,
        "software": software,
        "cpus": cpus,
        "processor": processor,
        FINGERPRINT: task_fingerprint(task_yaml),
    }


# ---- rollouts -------------------------------------------------------------------------------


class RolloutRecord(NamedTuple):
    """One interaction with the system, ``/rollouts/NNN`` (``index`` NNN once stored)."""

    states: np.ndarray  # (steps+1, D) true states
    observed: np.ndarray  # (steps+1, D) measured states
    actions: np.ndarray  # (steps, F)
    kind: str  # "random" | "policy"
    policy_search: int  # the search whose policy acted; -1 for random
    dt: float
    aborted: bool
    index: int | None = None

    @property
    def duration(self) -> float:
        """The interaction time of this rollout in seconds (steps times dt)."""
        return len(self.actions) * self.dt

    def checked(self) -> RolloutRecord:
        """This record with float64 arrays; ValueError if its parts do not fit together."""
        states = np.asarray(self.states, dtype=np.float64)
        observed = np.asarray(self.observed, dtype=np.float64)
        actions = np.asarray(self.actions, dtype=np.float64)
        if states.ndim != 2 or actions.ndim != 2 or states.shape[0] != actions.shape[0] + 1:
            raise ValueError(
                f"need states (steps+1, D) and actions (steps, F); got {states.shape}, "
                f"{actions.shape}"
            )
        if observed.shape != states.shape:
            raise ValueError(f"observed {observed.shape} differs from states {states.shape}")
        if self.kind not in ROLLOUT_KINDS:
            raise ValueError(f"rollout kind must be 'random' or 'policy', not {self.kind!r}")
        search = self.policy_search
        if (self.kind == "random") != (search == -1) or search < -1:
            raise ValueError(f"policy_search {search} does not fit a {self.kind} rollout")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be positive, not {self.dt}")
        return self._replace(states=states, observed=observed, actions=actions)

    def datasets(self) -> dict[str, np.ndarray]:
        return {"states": self.states, "observed": self.observed, "actions": self.actions}

    def attributes(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "policy_search": int(self.policy_search),
            "dt": float(self.dt),
            "aborted": bool(self.aborted),
        }

    @classmethod
    def from_stored(cls, name: str, datasets: dict, attributes: dict) -> RolloutRecord:
        return cls(
            states=datasets["states"],
            observed=datasets["observed"],
            actions=datasets["actions"],
            kind=str(attributes["kind"]),
            policy_search=int(attributes["policy_search"]),
            dt=float(attributes["dt"]),
            aborted=bool(attributes["aborted"]),
            index=int(name),
        )


@dataclass(frozen=True, eq=False)
class Experience:
    """The interaction time a run's rollouts add up to (the report's accounting).

    The policy of search j learned from the rollouts before it: the random ones and the trials of
    searches 0..j-1 (Fig. 3.16(f): "a policy based on 46.1 s experience" after 12 searches is
    Table 3.2's interaction time of 46.1 s).
    """

    durations: np.ndarray  # (rollouts,) seconds
    random: np.ndarray  # (rollouts,) bool
    policy_searches: np.ndarray  # (rollouts,) int, -1 for random

    @classmethod
    def of(cls, rollouts: list[RolloutRecord]) -> Experience:
        return cls(
            durations=np.array([r.duration for r in rollouts]),
            random=np.array([r.kind == "random" for r in rollouts], dtype=bool),
            policy_searches=np.array([r.policy_search for r in rollouts], dtype=np.int64),
        )

    def _before(self, search: int) -> np.ndarray:
        return self.random | (self.policy_searches < search)

    def before(self, search: int) -> float:
        """Seconds of interaction that the policy of search ``search`` learned from."""
        return float(self.durations[self._before(search)].sum())

    def trials_before(self, search: int) -> int:
        """How many rollouts (random ones included, as footnote 29 counts them) came before it."""
        return int(np.count_nonzero(self._before(search)))

    @property
    def total(self) -> float:
        """Seconds of interaction of all stored rollouts."""
        return float(self.durations.sum())


# ---- policy searches ------------------------------------------------------------------------


class SearchSummary(NamedTuple):
    """``/searches/NNN/summary``: the figures of one policy search (Algorithm 2, lines 5-9)."""

    search: int  # index NNN
    n: int  # training points of the dynamics GP
    sparse: bool  # whether the model is a FITC sparse GP (section 3.8.1)
    horizon: int  # prediction horizon T of the search (steps)
    next_horizon: int  # T of the next search (grown when the predicted final cost is low)
    objective: float  # the optimised V (3.25)
    initial_objective: float
    predicted_V: float  # sum_t E[c(x_t)] of the prediction
    final_cost_mean: float  # E[c(x_T)]
    final_cost_std: float
    gp_fit_seconds: float
    policy_search_seconds: float
    prediction_seconds: float
    iterations: int
    evaluations: int
    recovered: str  # "" when nothing needed recovering
    restarts: int  # fresh restarts besides the warm start
    winner: int  # which start won (0: the warm start)
    # The start distribution of the search and of the next one, as indices into the task's
    # stages (``initial_state.stages()``: its continuation, then p(x_0)); a run written before
    # continuations existed has none: 0, p(x_0) itself.
    stage: int = 0
    next_stage: int = 0
    # The search kept the previous policy without optimising (``stopping.hold_policy``); a run
    # written before holds existed has none.
    held: bool = False
    # The search's policy was last optimised on p(x_0) widened by optimizer.start_spread (False:
    # before optimizer.start_spread_from: predicted_success was met); a run written before this
    # field has the spread in every search.
    spread: bool = True
    # E[c(x_T)] and its standard deviation at the end of the prediction over evaluation.duration
    # (stopping.predicted_through_test); +inf (never a success) where the task does not ask for it.
    test_cost_mean: float = float("inf")
    test_cost_std: float = float("inf")

    @classmethod
    def from_tree(cls, tree: dict) -> SearchSummary:
        return _members(cls, tree)


class Prediction(NamedTuple):
    """``/searches/NNN/prediction`` (or any long-term prediction as NumPy arrays)."""

    state_mean: np.ndarray  # (T+1, D)
    state_cov: np.ndarray  # (T+1, D, D)
    cost_mean: np.ndarray  # (T+1,)
    cost_var: np.ndarray  # (T+1,)

    @classmethod
    def of(cls, prediction: Any) -> Prediction:
        """From :class:`pilco_cli.propagate.Prediction` (JAX arrays)."""
        return cls(*(np.asarray(getattr(prediction, name)) for name in cls._fields))


class OptimizerTrace(NamedTuple):
    """``/searches/NNN/optimizer``: the policy optimiser's objective per iteration and outcome."""

    objective: np.ndarray
    restart_objectives: np.ndarray
    message: str


class StoredModel(NamedTuple):
    """``/searches/NNN/model``: the dynamics model as stored (``inputs``, ``targets``, the
    log-hyperparameters, ``jitter``, fit information, ``inducing_inputs`` if sparse, and
    ``cold_refits``), rebuilt exactly from it on demand (``model.to_group()`` and
    :func:`pilco_cli.gp.model_from_group`, called from here only)."""

    group: dict[str, Any]

    @classmethod
    def of(cls, model: Any, cold_refits: np.ndarray) -> StoredModel:
        return cls({**model.to_group(), "cold_refits": cold_refits})

    def build(self) -> Any:
        """The dynamics model (full or sparse GP) rebuilt from its data and hyperparameters."""
        from pilco_cli.gp import model_from_group

        return model_from_group(self.group)

    @property
    def hyperparameters(self) -> Any:
        """The stored log-hyperparameters (a warm start for the next fit)."""
        from pilco_cli.gp import hyperparameters_from_group

        return hyperparameters_from_group(self.group)

    @property
    def inducing_inputs(self) -> np.ndarray | None:
        """The sparse model's inducing inputs (M, D_in); None for a full GP."""
        inducing = self.group.get("inducing_inputs")
        return None if inducing is None else np.asarray(inducing)


class SearchRecord(NamedTuple):
    """``/searches/NNN``: everything one policy search produced."""

    summary: SearchSummary
    model: StoredModel
    policy: Any  # RBFPolicy | LinearPolicy
    prediction: Prediction
    optimizer: OptimizerTrace

    @property
    def index(self) -> int:
        return int(self.summary.search)

    def tree(self) -> dict[str, Any]:
        from pilco_cli.policies import policy_to_group

        return {
            "summary": self.summary._asdict(),
            "model": self.model.group,
            "policy": policy_to_group(self.policy),
            "prediction": self.prediction._asdict(),
            "optimizer": self.optimizer._asdict(),
        }

    @classmethod
    def from_tree(cls, tree: dict) -> SearchRecord:
        from pilco_cli.policies import policy_from_group

        return cls(
            summary=SearchSummary.from_tree(tree["summary"]),
            model=StoredModel(tree["model"]),
            policy=policy_from_group(tree["policy"]),
            prediction=_members(Prediction, tree["prediction"]),
            optimizer=_members(OptimizerTrace, tree["optimizer"]),
        )


# ---- evaluation, its learning curve, and amendments -----------------------------------------


class EvaluationRecord(NamedTuple):
    """``/evaluation``: the test rollouts of Algorithm 3 and the table rows (``summary_json``)."""

    states: np.ndarray  # (R, steps+1, D)
    actions: np.ndarray  # (R, steps, F)
    distance: np.ndarray  # (R, steps+1), NaN after an abort
    cost: np.ndarray  # (R, steps+1)
    aborted: np.ndarray  # (R,)
    predicted_cost_mean: np.ndarray  # (steps+1,)
    predicted_cost_var: np.ndarray  # (steps+1,)
    summary: dict[str, Any]

    def tree(self) -> dict[str, Any]:
        tree: dict[str, Any] = self._asdict()
        tree["summary_json"] = json.dumps(tree.pop("summary"))
        return tree

    @classmethod
    def from_tree(cls, tree: dict) -> EvaluationRecord:
        arrays = {name: tree[name] for name in cls._fields if name != "summary"}
        return cls(**arrays, summary=json.loads(str(tree["summary_json"])))


CURVE_ARRAYS = (
    "search",
    "interaction_s",
    "success_rate",
    "failure_rate",
    "V_empirical",
    "V_predicted",
)


class LearningCurve(NamedTuple):
    """``/evaluation/curve``: the policy of every search tested on the same test rollouts.

    Entry i is search ``search[i]``'s policy, learned from ``interaction_s[i]`` seconds of
    interaction (:meth:`Experience.before`), tested on ``rollouts`` rollouts drawn with
    ``test_seed`` (the same start states and noise for every search: common random numbers).
    The rates are fractions (NaN where the task has no success rate), the V's sums of costs.
    """

    search: np.ndarray  # (K,) int64
    interaction_s: np.ndarray  # (K,) seconds
    success_rate: np.ndarray  # (K,) NaN where the task has no success rate
    failure_rate: np.ndarray  # (K,)
    V_empirical: np.ndarray  # (K,)
    V_predicted: np.ndarray  # (K,)
    rollouts: int
    test_seed: int

    def checked(self) -> LearningCurve:
        """This curve with int64 searches and float64 figures; ValueError unless its arrays are
        1-d of one length (at least one entry) and its searches increase from 0 on."""
        arrays = {name: np.asarray(getattr(self, name)) for name in CURVE_ARRAYS}
        shapes = {array.shape for array in arrays.values()}
        if len(shapes) != 1 or len(shape := next(iter(shapes))) != 1 or shape[0] == 0:
            listed = ", ".join(f"{name} {array.shape}" for name, array in arrays.items())
            raise ValueError(f"a learning curve needs 1-d arrays of one length; got {listed}")
        search = arrays.pop("search")
        if search.dtype.kind not in "iu" or np.any(np.diff(search) <= 0) or np.any(search < 0):
            raise ValueError(f"the searches of a learning curve must increase from 0: {search}")
        figures = {name: array.astype(np.float64) for name, array in arrays.items()}
        return self._replace(
            search=search.astype(np.int64),
            rollouts=int(self.rollouts),
            test_seed=int(self.test_seed),
            **figures,
        )

    def mismatch(self, summary: dict[str, Any]) -> str | None:
        """Why this curve does not belong to the evaluation whose table rows are ``summary`` (its
        last search must be the tested one, tested on as many rollouts); None if it does."""
        last = int(self.search[-1]) if len(self.search) else None
        if last != summary.get("search"):
            return f"ends at search {last}, the evaluation tested search {summary.get('search')}"
        if self.rollouts != summary.get("rollouts"):
            return (
                f"has {self.rollouts} test rollouts per search, the evaluation "
                f"{summary.get('rollouts')}"
            )
        return None

    def datasets(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in CURVE_ARRAYS}

    def attributes(self) -> dict[str, Any]:
        return {"rollouts": int(self.rollouts), "test_seed": int(self.test_seed)}

    @classmethod
    def from_stored(cls, datasets: dict, attributes: dict) -> LearningCurve:
        """The curve from the members and attributes of its group; ValueError if one is missing
        or they do not fit together (:meth:`checked`)."""
        missing = [name for name in CURVE_ARRAYS if name not in datasets]
        missing += [name for name in ("rollouts", "test_seed") if name not in attributes]
        if missing:
            raise ValueError(f"lacks {', '.join(missing)}")
        return cls(
            **{name: np.asarray(datasets[name]) for name in CURVE_ARRAYS},
            rollouts=int(attributes["rollouts"]),
            test_seed=int(attributes["test_seed"]),
        ).checked()


class Amendment(NamedTuple):
    """``/amendments/NNN``: a change of the task file that left every stored result as it is."""

    reason: str
    previous_task_yaml: str
    task_yaml: str

    @classmethod
    def from_tree(cls, tree: dict) -> Amendment:
        return _members(cls, tree)


def _members(record_type: Any, tree: dict) -> Any:
    """The record of type ``record_type`` (a NamedTuple) from the members of a stored group; a
    member with a default may be missing (a group written before the member existed)."""
    defaults = record_type._field_defaults
    return record_type(
        **{name: tree[name] for name in record_type._fields if name in tree or name not in defaults}
    )
