"""Everything the learning loop derives from a task, computed once: the one place where the task
file's fields meet the simulators, the propagation and the policy.

Random streams: every random draw of a run comes from ``numpy.random.default_rng([seed, stream,
index])`` with the run's seed (recorded in ``run.h5``), a fixed stream number per purpose
(:class:`Stream`) and the index of the rollout or policy search it belongs to. A resumed run
therefore draws exactly what an uninterrupted run draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pilco_cli.costs import cost_model
from pilco_cli.policies import PolicyConfig, init_linear_policy, init_rbf_policy
from pilco_cli.propagate import PropagationSetup
from pilco_cli.spec import Task, parse_task
from pilco_cli.systems import System, system_of

if TYPE_CHECKING:
    from pilco_cli.store import RunDirectory


class Stream(IntEnum):
    """Fixed stream numbers of the run's random draws (see the module docstring)."""

    RANDOM_ROLLOUT = 0
    POLICY_ROLLOUT = 1
    POLICY_INIT = 2
    POLICY_RESTARTS = 3
    GP_FIT = 4
    EVALUATION = 5
    SPARSE_FIT = 6
    PEGASUS_SCENARIOS = 7


def stream_rng(seed: int, stream: Stream, index: int = 0) -> np.random.Generator:
    """The generator of one random stream of a run (module docstring)."""
    return np.random.default_rng([int(seed), int(stream), int(index)])


@dataclass(frozen=True)
class LearningContext:
    """The static, derived description of a task used by train, evaluate and report."""

    task: Task
    seed: int
    system: System
    params: Any
    learned_indices: tuple[int, ...]  # system-state entries that form the learned state x
    angle_indices: tuple[int, ...]  # positions of the angles within x
    setup: PropagationSetup
    policy_config: PolicyConfig
    initial_mean: np.ndarray  # of the propagated state s_0 (x_0, then u_{-1} = 0 under FOH)
    initial_cov: np.ndarray
    system_initial_mean: np.ndarray  # p(x_0) in the system's own coordinates
    system_initial_cov: np.ndarray

    @property
    def dt(self) -> float:
        return float(self.task.dt)

    @property
    def first_order_hold(self) -> bool:
        return self.task.control.hold == "first_order"

    @property
    def u_max(self) -> np.ndarray:
        return np.asarray(self.task.control.u_max, dtype=np.float64)

    def steps(self, seconds: float) -> int:
        return self.task.steps(seconds)

    @property
    def initial_horizon(self) -> int:
        return self.steps(self.task.horizon.initial)

    @property
    def max_horizon(self) -> int:
        return self.steps(self.task.horizon.max)

    def grown_horizon(self, horizon: int) -> int:
        """T := min(growth * T, T_max) in whole steps, rounded up (Algorithm 2, line 9).

        Rounding up reproduces the report's cart-pole horizons 2.5 s -> 3.2 s -> 4 s.
        """
        grown = math.ceil(self.task.horizon.growth * horizon - 1e-9)
        return min(max(grown, horizon + 1), self.max_horizon)

    def propagated_start(self, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """p(s_0) of the start N(``mean``, ``cov``) over the system's state: its learned entries,
        followed under first-order hold by the previous action u_{-1} = 0 (no variance)."""
        return _propagated_start(
            mean, cov, self.learned_indices, len(self.task.control.u_max), self.first_order_hold
        )

    @property
    def stage_names(self) -> tuple[str, ...]:
        """The names of the start distributions learning goes through (``initial_state``'s
        continuation, then "task"), in order."""
        return tuple(name for name, _, _ in self.task.initial_state.stages())

    def stage_index(self, name: str) -> int:
        """The index of the stage called ``name``; an unknown name is a PilcoUserError."""
        from pilco_cli.errors import PilcoUserError

        if name not in self.stage_names:
            raise PilcoUserError(
                f"the task has no start distribution '{name}'",
                where="--start",
                fix=f"use one of {', '.join(self.stage_names)}",
            )
        return self.stage_names.index(name)

    def at_stage(self, index: int) -> LearningContext:
        """This context with stage ``index``'s start distribution as p(x_0) (section 3.7.1,
        continuation); the last stage is the task's own p(x_0), this context itself."""
        name, mean, cov = self.task.initial_state.stages()[index]
        if name == "task":
            return self
        s_mean, s_cov = self.propagated_start(mean, cov)
        return replace(
            self,
            initial_mean=s_mean,
            initial_cov=s_cov,
            system_initial_mean=mean,
            system_initial_cov=cov,
        )

    def start_components(self) -> tuple[np.ndarray, np.ndarray]:
        """p(s_0) as the predictions see it: one Gaussian, or the equal-weight mixture of
        ``optimizer.start_split`` (:func:`pilco_cli.propagate.split_gaussian`); (K, d), (K, d, d).
        """
        return self._split_start(self.initial_cov)

    def search_initial_cov(self, widened: bool = True) -> np.ndarray:
        """The covariance of p(s_0) as the policy search's objective sees it: its standard
        deviations scaled by ``optimizer.start_spread`` (``widened``; False: p(s_0) itself,
        before ``optimizer.start_spread_from: predicted_success`` is met)."""
        factor = float(self.task.optimizer.start_spread) if widened else 1.0
        return factor**2 * self.initial_cov

    def search_start_components(self, widened: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`start_components` of the policy search's p(s_0) (:meth:`search_initial_cov`)."""
        return self._split_start(self.search_initial_cov(widened))

    def _split_start(self, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from pilco_cli.propagate import split_gaussian

        learned = self.task.model.learned_state
        indices = tuple(learned.index(name) for name in self.task.optimizer.start_split)
        components = self.task.optimizer.start_split_components
        return split_gaussian(self.initial_mean, cov, indices, components)

    def predict(self, horizon: int, policy, dynamics, measurement_var: np.ndarray):
        """The long-term prediction of ``policy`` under ``dynamics`` (a PredictiveGP) from p(s_0)
        as the policy search sees it (:meth:`start_components`), over ``horizon`` steps
        (:func:`pilco_cli.propagate.predict_mixture`)."""
        from pilco_cli.propagate import predict_mixture

        return predict_mixture(
            self.setup,
            horizon,
            policy,
            self.policy_config,
            dynamics,
            *self.start_components(),
            measurement_var,
        )

    def propagation_model(self, model) -> tuple[Any, np.ndarray]:
        """The dynamics model (full or sparse GP) as the propagation uses it: its padded
        predictive representation and the measurement noise variance the policy sees
        (:func:`pilco_cli.learn.data.measurement_variance`)."""
        from pilco_cli.learn.data import measurement_variance

        return model.predictive(), measurement_variance(model, self.setup.propagated_dim)

    def initial_policy(
        self, rng: np.random.Generator | None = None, centres_from: np.ndarray | None = None
    ):
        """Footnote 20 of section 3.7: linear weights ~ N(0, 0.01); RBF centres from the
        trig-augmented initial distribution, or from N(its mean, v I) with the task's
        ``policy.centre_variance`` v (the footnote's v = 0.1), pseudo-targets ~ N(0, 0.01). Drawn
        from the run's policy-initialisation stream unless another generator is given (restarts).
        With ``centres_from`` (N, D_sys), measured system states, an RBF policy's centres are
        instead the policy inputs of basis_functions of them drawn uniformly (without
        replacement where there are enough; non-finite rows skipped), its pseudo-targets and
        length-scales as the footnote's (``optimizer.restart_centres: visited``).
        """
        from pilco_cli.trig import augment_moments, replace_angles_indices

        if rng is None:
            rng = stream_rng(self.seed, Stream.POLICY_INIT)
        d = len(self.learned_indices)
        keep = list(replace_angles_indices(d, self.angle_indices))
        f = self.policy_config.action_dim
        if self.task.policy.kind == "linear":
            return init_linear_policy(rng, len(keep), f)
        mean, cov, _ = augment_moments(
            np.asarray(self.initial_mean[:d]),
            np.asarray(self.initial_cov[:d, :d]),
            self.setup.angle_selector[:, :d],
        )
        input_mean = np.asarray(mean)[keep]
        if self.task.policy.centre_variance is None:
            input_cov = np.asarray(cov)[np.ix_(keep, keep)]
        else:
            input_cov = self.task.policy.centre_variance * np.eye(len(keep))
        policy = init_rbf_policy(rng, self.task.policy.basis_functions, input_mean, input_cov, f)
        if centres_from is None:
            return policy
        from pilco_cli._jax import jnp
        from pilco_cli.learn.data import policy_features

        states = np.asarray(centres_from, dtype=np.float64)[:, list(self.learned_indices)]
        features = policy_features(states[np.all(np.isfinite(states), axis=1)], self.angle_indices)
        count = self.task.policy.basis_functions
        chosen = rng.choice(len(features), size=count, replace=len(features) < count)
        return policy._replace(centres=jnp.asarray(features[chosen]))


def build_context(task: Task, seed: int | None = None) -> LearningContext:
    """Derive the learning context of ``task`` (optionally with another seed)."""
    system = system_of(task.system, task.control.hold, task.control.delay)
    params = task.system_params(system.params_type)
    layout = system.layout
    learned_names = task.model.learned_state
    learned_indices = tuple(layout.index(name) for name in learned_names)
    angle_indices = tuple(
        position for position, name in enumerate(learned_names) if name in layout.angle_names
    )
    first_order_hold = task.control.hold == "first_order"
    u_max = tuple(float(u) for u in task.control.u_max)

    k = len(learned_indices)
    setup = PropagationSetup(
        state_dim=k,
        action_dim=len(u_max),
        angle_indices=angle_indices,
        first_order_hold=first_order_hold,
        cost=cost_model(task, system, params, learned_indices),
        model_variance=task.model.predictive_variance == "gp",
        added_variance=tuple(task.model.added_variance or ()),
    )
    policy_config = PolicyConfig(u_max=u_max, **task.policy.fixed_settings())

    mean = np.asarray(task.initial_state.mean, dtype=np.float64)
    cov = task.initial_state.covariance_matrix()
    s_mean, s_cov = _propagated_start(mean, cov, learned_indices, len(u_max), first_order_hold)
    return LearningContext(
        task=task,
        seed=int(task.seed if seed is None else seed),
        system=system,
        params=params,
        learned_indices=learned_indices,
        angle_indices=angle_indices,
        setup=setup,
        policy_config=policy_config,
        initial_mean=s_mean,
        initial_cov=s_cov,
        system_initial_mean=mean,
        system_initial_cov=cov,
    )


def _propagated_start(
    mean: np.ndarray,
    cov: np.ndarray,
    learned_indices: tuple[int, ...],
    action_dim: int,
    first_order_hold: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`LearningContext.propagated_start` from its parts."""
    mean, cov = np.asarray(mean, dtype=np.float64), np.asarray(cov, dtype=np.float64)
    x_mean = mean[list(learned_indices)]
    x_cov = cov[np.ix_(learned_indices, learned_indices)]
    if not first_order_hold:
        return x_mean, x_cov
    k = len(learned_indices)
    s_mean = np.concatenate([x_mean, np.zeros(action_dim)])
    s_cov = np.zeros((k + action_dim, k + action_dim))
    s_cov[:k, :k] = x_cov
    return s_mean, s_cov


def run_context(run: RunDirectory, seed: int | None = None) -> LearningContext:
    """The learning context of a stored run, from its task file and seed (or another seed)."""
    task = parse_task(run.task_yaml(), source=str(run.task_file))
    stored_seed = int(run.attributes()["seed"])
    return build_context(task, seed=stored_seed if seed is None else seed)


def create_run(
    task: Task, path: Path | None, *, seed: int | None = None, runs_root: Path = Path("runs")
) -> RunDirectory:
    """A new run directory of ``task`` (with ``seed`` instead of the task's, if given), as
    ``pilco train`` and ``pilco sweep`` create it: the resolved task with its seed as
    ``task.yaml``, at ``path`` or ``runs_root/<task>-<UTC stamp>``, write-locked."""
    from pilco_cli.spec import dump_task, updated_task
    from pilco_cli.store import RunDirectory

    if seed is not None:
        task = updated_task(task, {"seed": seed})
    return RunDirectory.create(
        path, runs_root=runs_root, task_name=task.name, task_yaml=dump_task(task), seed=task.seed
    )
