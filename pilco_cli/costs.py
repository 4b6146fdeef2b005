"""Immediate costs of a state: saturating (report eqs. 3.18-3.24) and quadratic (eqs. 3.29-3.31).

Both depend on the state through cost coordinates ``j`` (eqs. 3.36, 3.41, 3.45): the state
augmented with sines and cosines of angle combinations ``A x`` (:mod:`pilco_cli.trig`) and then
sliced, ``j = [x, sin(A x), cos(A x)][j_indices]``. With ``W = a C`` (``a = 1 / width``) and
``T^{-1} = W^T W`` (eq. 3.38) the squared scaled distance is ``|W (j - j_target)|^2``.

Every formula is written with the small (rows x rows) matrix ``B = I + W S W^T`` instead of the
report's ``(I + S T^{-1})``; the two agree by Sylvester's determinant identity and the
push-through identity ``T^{-1} (I + S T^{-1})^{-1} = W^T B^{-1} W``, and B is symmetric positive
definite even where ``T^{-1}`` is singular.

A task's cost is one :class:`CostModel`, built once by :func:`cost_model` from the task and the
system's cost geometry (:meth:`pilco_cli.systems.System.cost_geometry`) and expressed over the
learned state; it gives the cost moments of predicted states (JAX, :meth:`CostModel.moments`) and
the cost of real states (NumPy, :meth:`CostModel.of_states`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from pilco_cli._jax import jax, jnp
from pilco_cli.errors import PilcoUserError
from pilco_cli.trig import augment, augment_moments

if TYPE_CHECKING:
    from pilco_cli.catalog import StateLayout
    from pilco_cli.spec import Task
    from pilco_cli.systems import CostGeometry, System

__all__ = [
    "COST_KINDS",
    "CostKind",
    "CostModel",
    "cost_model",
    "cost_moments",
    "immediate_cost",
    "quadratic_cost_moments",
    "saturating_cost_moments",
]

CostKind = Literal["saturating", "quadratic"]
COST_KINDS: tuple[str, ...] = ("saturating", "quadratic")


def _gaussian_exp_moment(
    scaled_offset: jnp.ndarray, scaled_cov: jnp.ndarray, factor: float
) -> jnp.ndarray:
    """``E[exp(-factor/2 |r|^2)]`` for ``r ~ N(scaled_offset, scaled_cov)`` (eqs. 3.20, 3.23).

    ``= |I + factor R|^{-1/2} exp(-factor/2 r0^T (I + factor R)^{-1} r0)``.
    """
    identity = jnp.eye(scaled_offset.shape[0], dtype=scaled_offset.dtype)
    chol = jnp.linalg.cholesky(identity + factor * scaled_cov)
    whitened = jax.scipy.linalg.solve_triangular(chol, scaled_offset, lower=True)
    log_det = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol)))
    return jnp.exp(-0.5 * log_det - 0.5 * factor * jnp.sum(whitened**2))


def _scaled(
    mean: jnp.ndarray, cov: jnp.ndarray, weights: jnp.ndarray, target: jnp.ndarray, width: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    scale = jnp.asarray(weights, dtype=mean.dtype) / width
    scaled_offset = scale @ (mean - jnp.asarray(target, dtype=mean.dtype))
    return scaled_offset, scale @ cov @ scale.T


def saturating_cost_moments(
    mean: jnp.ndarray, cov: jnp.ndarray, weights: jnp.ndarray, target: jnp.ndarray, width: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean and variance of ``c(j) = 1 - exp(-1/2 (j - t)^T T^{-1} (j - t))`` for
    ``j ~ N(mean, cov)``, ``T^{-1} = a^2 C^T C``, ``a = 1 / width`` (eqs. 3.18-3.24).

    ``weights`` is C (rows, n), ``target`` is t (n,). Writing ``e = 1 - c``: ``E[c] = 1 - E[e]``
    (eq. 3.20) and ``var[c] = var[e] = E[e^2] - E[e]^2``, where ``E[e^2]`` is the expression of
    eq. 3.23 (the report labels it ``E[c^2]``, but it is the second moment of ``e``, not of c).
    """
    scaled_offset, scaled_cov = _scaled(mean, cov, weights, target, width)
    first = _gaussian_exp_moment(scaled_offset, scaled_cov, 1.0)
    second = _gaussian_exp_moment(scaled_offset, scaled_cov, 2.0)
    return 1.0 - first, jnp.maximum(second - first**2, 0.0)


def quadratic_cost_moments(
    mean: jnp.ndarray, cov: jnp.ndarray, weights: jnp.ndarray, target: jnp.ndarray, width: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean and variance of ``c(j) = (j - t)^T T^{-1} (j - t)`` for ``j ~ N(mean, cov)``,
    ``T^{-1} = a^2 C^T C``, ``a = 1 / width`` (eqs. 3.29-3.31)."""
    scaled_offset, scaled_cov = _scaled(mean, cov, weights, target, width)
    expected = jnp.trace(scaled_cov) + jnp.sum(scaled_offset**2)
    variance = 2.0 * jnp.sum(scaled_cov * scaled_cov.T) + 4.0 * (
        scaled_offset @ scaled_cov @ scaled_offset
    )
    return expected, variance


def _check_kind(kind: str) -> None:
    if kind not in COST_KINDS:
        raise PilcoUserError(
            f"unknown cost kind {kind!r}", fix=f"use one of {', '.join(COST_KINDS)}"
        )


@partial(jax.jit, static_argnames=("kind", "j_indices"))
def cost_moments(
    kind: CostKind,
    state_mean: jnp.ndarray,
    state_cov: jnp.ndarray,
    angle_map: jnp.ndarray,
    j_indices: tuple[int, ...],
    weights: jnp.ndarray,
    j_target: jnp.ndarray,
    width: float,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Mean and variance of the immediate cost of a Gaussian state ``x ~ N(state_mean, state_cov)``.

    The state is augmented with ``sin/cos(A x)`` (appendix A.1), ``j`` is sliced out with
    ``j_indices`` and treated as Gaussian (eqs. 3.36-3.37), and the cost moments follow from
    eqs. 3.20-3.24 (``kind="saturating"``) or 3.30-3.31 (``kind="quadratic"``). ``kind`` and
    ``j_indices`` (a tuple) are static arguments of the compiled function.
    """
    _check_kind(kind)
    z_mean, z_cov, _ = augment_moments(state_mean, state_cov, angle_map)
    indices = np.asarray(j_indices)
    j_mean = z_mean[indices]
    j_cov = z_cov[indices][:, indices]
    moments = saturating_cost_moments if kind == "saturating" else quadratic_cost_moments
    return moments(j_mean, j_cov, weights, j_target, width)


def immediate_cost(
    kind: CostKind,
    states: np.ndarray,
    angle_map: np.ndarray,
    j_indices: tuple[int, ...],
    weights: np.ndarray,
    j_target: np.ndarray,
    width: float,
) -> np.ndarray:
    """Cost of real states (B, D) -> (B,), in NumPy: eq. 3.18 (saturating) or 3.29 (quadratic)
    with ``d^2 = |a C (j(x) - j_target)|^2`` (eqs. 3.35-3.38)."""
    _check_kind(kind)
    augmented = augment(np.asarray(states, dtype=float), angle_map, xp=np)
    offsets = augmented[..., list(j_indices)] - np.asarray(j_target, dtype=float)
    scaled = offsets @ (np.asarray(weights, dtype=float) / width).T
    squared_distance = np.sum(scaled**2, axis=-1)
    if kind == "saturating":
        return -np.expm1(-0.5 * squared_distance)
    return squared_distance


def _read_entries(angle_map: np.ndarray, j_indices: tuple[int, ...]) -> list[int]:
    """The state entries that ``j = [x, sin(A x), cos(A x)][j_indices]`` depends on."""
    plain = {index for index in j_indices if index < angle_map.shape[1]}
    return sorted(plain | set(np.flatnonzero(np.any(angle_map != 0, axis=0)).tolist()))


def _coordinates(angle_map: np.ndarray, j_indices: tuple[int, ...], states: np.ndarray):
    """j(x) of states (..., D) in NumPy; the entries j does not read are never used (may be NaN)."""
    states = np.asarray(states, dtype=np.float64)
    read = _read_entries(angle_map, j_indices)
    clean = np.zeros_like(states)
    clean[..., read] = states[..., read]
    return augment(clean, angle_map, xp=np)[..., list(j_indices)]


@dataclass(frozen=True)
class CostModel:
    """The immediate cost of a task over its learned state x (D,): saturating (eq. 3.18) or
    quadratic (eq. 3.29) in the squared distance ``d^2 = |a C (j(x) - j_target)|^2`` (eqs.
    3.35-3.47), ``j = [x, sin(A x), cos(A x)][j_indices]``, ``a = 1 / width``.

    Fields (tuples, so that the model is hashable and may be part of a static jit argument):
    ``kind`` ("saturating" or "quadratic"), ``width`` (1/a, m), ``state_dim`` D, ``angle_map`` A
    (k rows of D; row i defines the angle (A x)_i), ``j_indices`` (into ``[x, sin, cos]``), ``C``
    (rows x len(j)) and ``j_target`` (len(j),), the coordinates of the target. Build it with
    :func:`cost_model` from a task, or with :meth:`from_geometry`.
    """

    kind: str
    width: float
    state_dim: int
    angle_map: tuple[tuple[float, ...], ...]
    j_indices: tuple[int, ...]
    C: tuple[tuple[float, ...], ...]
    j_target: tuple[float, ...]

    def __post_init__(self) -> None:
        _check_kind(self.kind)
        augmented = self.state_dim + 2 * len(self.angle_map)
        if any(len(row) != self.state_dim for row in self.angle_map):
            raise ValueError(f"angle_map rows must have {self.state_dim} entries")
        if not all(0 <= index < augmented for index in self.j_indices):
            raise ValueError(f"j_indices must index the {augmented} entries of [x, sin, cos]")
        width = len(self.j_indices)
        if len(self.j_target) != width or any(len(row) != width for row in self.C):
            raise ValueError(f"j_target and the rows of C must have {width} entries, as j")

    @classmethod
    def from_geometry(
        cls,
        geometry: CostGeometry,
        layout: StateLayout,
        target: Sequence[float | None],
        kind: str = "saturating",
        width: float = 1.0,
        learned_indices: Sequence[int] | None = None,
    ) -> CostModel:
        """The cost of a system's geometry (its state ``layout``) remapped onto the learned
        entries ``learned_indices`` (default: all) of its state, with ``target`` given per system
        state (``None`` or NaN: "don't care"). A cost that reads an entry the learned state leaves
        out, or one whose target is "don't care", is a :class:`PilcoUserError`."""
        learned = list(range(layout.state_dim) if learned_indices is None else learned_indices)
        combos = np.asarray(geometry.angle_combinations, dtype=np.float64)
        read = [layout.state_names[i] for i in _read_entries(combos, geometry.j_indices)]
        missing = [name for name in read if layout.index(name) not in learned]
        if missing:
            raise PilcoUserError(
                f"the cost depends on {', '.join(missing)}, which the learned state leaves out",
                "model.learned_state",
                f"add {', '.join(missing)}",
            )
        k = len(learned)
        j_indices = tuple(
            learned.index(index) if index < layout.state_dim else k + index - layout.state_dim
            for index in geometry.j_indices
        )
        angle_map = combos[:, learned]
        values = np.array([np.nan if value is None else float(value) for value in target])
        j_target = _coordinates(angle_map, j_indices, values[learned])
        if not np.all(np.isfinite(j_target)):
            undefined = [name for name in read if np.isnan(values[layout.index(name)])]
            raise PilcoUserError(
                f"is null for {', '.join(undefined)}, which the cost depends on",
                "cost.target",
                "give a target for each",
            )
        return cls(
            kind=kind,
            width=float(width),
            state_dim=k,
            angle_map=tuple(map(tuple, angle_map.tolist())),
            j_indices=j_indices,
            C=tuple(map(tuple, np.asarray(geometry.C, dtype=np.float64).tolist())),
            j_target=tuple(np.asarray(j_target, dtype=float).tolist()),
        )

    def moments(self, mean: jnp.ndarray, cov: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        """Mean and variance of the cost of a predicted state x ~ N(mean (D,), cov (D, D)), in
        JAX (:func:`cost_moments`: appendix A.1, then eqs. 3.20-3.24 or 3.30-3.31)."""
        return cost_moments(
            self.kind,
            mean,
            cov,
            jnp.asarray(self.angle_map, dtype=jnp.float64).reshape(-1, self.state_dim),
            self.j_indices,
            jnp.asarray(self.C, dtype=jnp.float64),
            jnp.asarray(self.j_target, dtype=jnp.float64),
            self.width,
        )

    def of_states(self, states: np.ndarray) -> np.ndarray:
        """The cost of real learned states (..., D) -> (...,), in NumPy (:func:`immediate_cost`)."""
        return np.asarray(
            immediate_cost(
                self.kind,
                states,
                np.asarray(self.angle_map).reshape(-1, self.state_dim),
                self.j_indices,
                np.asarray(self.C),
                np.asarray(self.j_target),
                self.width,
            )
        )

    def coordinates(self, states: np.ndarray) -> np.ndarray:
        """j(x) of learned states (..., D) -> (..., len(j)), in NumPy; the entries j does not
        read may be NaN (eqs. 3.36, 3.41, 3.45, 3.47)."""
        angle_map = np.asarray(self.angle_map, dtype=np.float64).reshape(-1, self.state_dim)
        return _coordinates(angle_map, self.j_indices, states)


def cost_model(
    task: Task, system: System, params: Any, learned_indices: Sequence[int]
) -> CostModel:
    """The immediate cost of ``task`` over its learned state (system-state entries
    ``learned_indices``): ``system``'s cost geometry with ``params`` (section 3.6), remapped
    onto the learned state, with the task's cost kind, width and target."""
    return CostModel.from_geometry(
        system.cost_geometry(params),
        system.layout,
        task.cost.target_values(system.layout),
        task.cost.kind,
        float(task.cost.width),
        learned_indices,
    )
