"""An animated GIF of the test rollouts of an evaluated run (``pilco report RUN --animate``).

:func:`write_animation` draws the first few test rollouts of the run's evaluation
(``run.evaluation().states``, the true states), one panel per rollout, side by side, as the
report's sketches of the systems show them: the cart-pole (Fig. 3.13) and the cart-double
pendulum (Fig. 3.29) as a cart on its track with the links, the Pendubot (Fig. 3.24) as two links
from a fixed pivot, the unicycle (Fig. 3.33, ``docs/unicycle.md``) in two views, from the side and
from above. The tip is a dot; the green cross is where the tip would be at the task's cost target
(its entries "don't care" taken from the current state). Every length comes from the run's
parameters.

Each system has a geometry function, states (..., D) -> view -> part -> points (..., N, 2) in the
view's plane (a polyline, or one point), kept apart from the drawing so that it can be tested
without images; :data:`DRAWINGS` dispatches on the system's kind, and a plug-in system draws
itself with its own ``sketch`` (:func:`drawing_of`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from pilco_cli.errors import PilcoUserError
from pilco_cli.store import RunDirectory

if TYPE_CHECKING:
    from pilco_cli.context import LearningContext

Shapes = dict[str, dict[str, np.ndarray]]  # view -> part -> points (..., N, 2)

MAX_FRAMES = 300  # keeps a GIF of four rollouts within a few MB
SHORTEST_FRAME = 0.05  # s: GIF delays are in 1/100 s, and viewers slow down shorter ones
PANEL_INCHES = 2.4
DPI = 72
GRID_SPACING = 0.5  # m, of the grid under the unicycle seen from above
_RIM = np.linspace(0.0, 2.0 * math.pi, 33)  # the angles of a circle's polyline

_STYLES: dict[str, dict[str, Any]] = {
    "cart": {"color": "tab:blue", "lw": 1.5},
    "links": {"color": "0.15", "lw": 2.5, "marker": "o", "ms": 3, "solid_capstyle": "round"},
    "base": {"color": "black", "marker": "s", "ms": 5, "ls": "none"},
    "wheel": {"color": "0.3", "lw": 1.5},
    "spoke": {"color": "0.3", "lw": 1.0},
    "frame": {"color": "tab:blue", "lw": 3.0, "solid_capstyle": "round"},
    "turntable": {"color": "tab:orange", "lw": 1.5},
    "turntable_mark": {"color": "tab:orange", "lw": 1.0},
    "contact": {"color": "0.3", "marker": ".", "ls": "none"},
    "tip": {"color": "tab:red", "marker": "o", "ms": 5, "ls": "none", "zorder": 4},
    "target": {"color": "tab:green", "marker": "x", "ms": 8, "mew": 2, "ls": "none", "zorder": 3},
}


def _stack(*columns: np.ndarray) -> np.ndarray:
    """The arrays (...) stacked on a new last axis, broadcast to one shape."""
    return np.stack(np.broadcast_arrays(*columns), axis=-1)


def _segment(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """The line (..., 2, k) from points (..., k) ``start`` to ``end``."""
    return np.stack([start, end], axis=-2)


def _cart_box(x: np.ndarray, scale: float) -> np.ndarray:
    """The closed outline (..., 5, 2) of a cart centred at (x, 0), scale/2 wide, scale/4 high."""
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]]) * [scale / 4, scale / 8]
    return _stack(x, np.zeros_like(x))[..., None, :] + corners


def _two_links(pivot: np.ndarray, theta2, theta3, l2: float, l3: float) -> np.ndarray:
    """Pivot, joint and tip (..., 3, 2) of two links at angles anticlockwise from upright."""
    joint = pivot + l2 * _stack(-np.sin(theta2), np.cos(theta2))
    tip = joint + l3 * _stack(-np.sin(theta3), np.cos(theta3))
    return np.stack([pivot, joint, tip], axis=-2)


def cartpole_shapes(states: np.ndarray, params: Any) -> Shapes:
    """The cart-pole in its plane: the cart at x, the pendulum of length l from the cart's centre
    at the angle theta anticlockwise from hanging down, its tip."""
    x, theta = states[..., 0], states[..., 3]
    pivot = _stack(x, np.zeros_like(x))
    tip = pivot + params.l * _stack(np.sin(theta), -np.cos(theta))
    links = _segment(pivot, tip)
    return {"side": {"cart": _cart_box(x, params.l), "links": links, "tip": tip[..., None, :]}}


def pendubot_shapes(states: np.ndarray, params: Any) -> Shapes:
    """The Pendubot in its plane: links l2 and l3 from the fixed pivot at the origin, at the
    angles theta2 and theta3 anticlockwise from upright, the outer tip."""
    pivot = np.zeros((*states.shape[:-1], 2))
    links = _two_links(pivot, states[..., 2], states[..., 3], params.l2, params.l3)
    return {"side": {"base": pivot[..., None, :], "links": links, "tip": links[..., 2:, :]}}


def cartdouble_shapes(states: np.ndarray, params: Any) -> Shapes:
    """The cart-double pendulum in its plane: the cart at x and the links l2 and l3 from its
    centre, at the angles theta2 and theta3 anticlockwise from upright, the outer tip."""
    x = states[..., 0]
    pivot = _stack(x, np.zeros_like(x))
    links = _two_links(pivot, states[..., 4], states[..., 5], params.l2, params.l3)
    return {"side": {"cart": _cart_box(x, params.l2), "links": links, "tip": links[..., 2:, :]}}


def unicycle_points(states: np.ndarray, params: Any) -> dict[str, np.ndarray]:
    """World coordinates (..., 3) of the unicycle's points and axes (``docs/unicycle.md``).

    The heading h = (cos phi, sin phi, 0); the wheel's plane, rolled by -theta about h, holds h
    and the wheel's "up" u; the axle a = u x h points left. The frame turns by psi_f about the
    axle: its long axis is sin(psi_f) h + cos(psi_f) u. Points: the contact (x, y, 0), the wheel
    centre rw above it along u, the tip at rf and the turntable's centre at rf + rt along the
    frame; ``wheel_mark`` and ``turntable_mark`` are the directions of a spoke of the wheel
    (turned by psi_w) and of the turntable (turned by psi_t).
    """
    z = np.asarray(states, dtype=np.float64)
    theta, phi, psi_w, psi_f, psi_t = (z[..., i] for i in range(7, 12))
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    zero = np.zeros_like(phi)
    heading = _stack(cp, sp, zero)
    up = _stack(-sp * st, cp * st, ct)
    axle = _stack(-sp * ct, cp * ct, -st)
    frame_axis = np.sin(psi_f)[..., None] * heading + np.cos(psi_f)[..., None] * up
    frame_forward = np.cos(psi_f)[..., None] * heading - np.sin(psi_f)[..., None] * up
    contact = _stack(z[..., 5], z[..., 6], zero)
    centre = contact + params.rw * up
    return {
        "contact": contact,
        "centre": centre,
        "tip": centre + params.rf * frame_axis,
        "turntable": centre + (params.rf + params.rt) * frame_axis,
        "heading": heading,
        "up": up,
        "axle": axle,
        "frame_forward": frame_forward,
        "wheel_mark": np.cos(psi_w)[..., None] * heading - np.sin(psi_w)[..., None] * up,
        "turntable_mark": np.cos(psi_t)[..., None] * frame_forward
        + np.sin(psi_t)[..., None] * axle,
    }


def unicycle_shapes(states: np.ndarray, params: Any) -> Shapes:
    """The unicycle from the side (forward along its heading from the contact point, height)
    and from above (world x, y): the wheel with a spoke, the frame from the wheel centre to the
    turntable, the turntable (a disc of mass mt with moment Ct, radius sqrt(2 Ct / mt)) with a
    mark, the tip and the contact point."""
    points = unicycle_points(states, params)
    rim = np.stack([np.cos(_RIM), np.sin(_RIM)], axis=-1)  # (33, 2)

    def circle(centre, first, second, radius):
        return centre[..., None, :] + radius * (
            rim[:, :1] * first[..., None, :] + rim[:, 1:] * second[..., None, :]
        )

    disc = math.sqrt(2.0 * params.Ct / params.mt)
    world = {
        "wheel": circle(points["centre"], points["heading"], points["up"], params.rw),
        "spoke": _segment(points["centre"], points["centre"] + params.rw * points["wheel_mark"]),
        "frame": _segment(points["centre"], points["turntable"]),
        "turntable": circle(points["turntable"], points["frame_forward"], points["axle"], disc),
        "turntable_mark": _segment(
            points["turntable"], points["turntable"] + disc * points["turntable_mark"]
        ),
        "tip": points["tip"][..., None, :],
    }
    offsets = {part: xyz - points["contact"][..., None, :] for part, xyz in world.items()}
    forward = points["heading"][..., None, :]
    side = {part: _stack(np.sum(o * forward, -1), o[..., 2]) for part, o in offsets.items()}
    above = {part: xyz[..., :2] for part, xyz in world.items()}
    above["contact"] = points["contact"][..., None, :2]
    return {"side": side, "above": above}


def _track(ax: Any, context: LearningContext, scale: float) -> None:
    """The track under a cart of ``scale`` (:func:`_cart_box`) and, where the task aborts on x,
    its limits (dashed)."""
    ax.axhline(-scale / 8, color="0.5", lw=1.0, zorder=0)
    layout = context.system.layout
    for index, limit in context.task.evaluation.abort_limits(layout):
        if layout.state_names[index] == "x":
            for side in (-limit, limit):
                ax.axvline(side, color="tab:red", ls="--", lw=1.0, zorder=0)


def _stage_cartpole(ax: Any, view: str, context: LearningContext) -> None:
    """The track of the cart-pole's cart."""
    _track(ax, context, context.params.l)


def _stage_cartdouble(ax: Any, view: str, context: LearningContext) -> None:
    """The track of the cart-double pendulum's cart."""
    _track(ax, context, context.params.l2)


def _stage_pendubot(ax: Any, view: str, context: LearningContext) -> None:
    """Nothing beyond the links: the pivot is a part of the shapes."""


def _stage_unicycle(ax: Any, view: str, context: LearningContext) -> None:
    """The ground in the side view, a grid in the view from above (it moves with the robot)."""
    if view == "side":
        ax.axhline(0.0, color="0.5", lw=1.0, zorder=0)
    else:
        from matplotlib.ticker import MultipleLocator

        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MultipleLocator(GRID_SPACING))
        ax.tick_params(length=0, labelbottom=False, labelleft=False)
        ax.grid(True, color="0.85", lw=0.5)


@dataclass(frozen=True)
class SystemDrawing:
    """How one kind of system is drawn: its geometry function, its views (one panel per view
    and rollout), the static parts of a panel, the reach of its links (``reach(params)``: every
    panel spans that far around the pivot, the first point of the ``links`` part) and the view
    (if any) whose window follows the ``contact`` point and traces its path."""

    shapes: Callable[[np.ndarray, Any], Shapes]
    views: tuple[str, ...]
    stage: Callable[[Any, str, Any], None]
    reach: Callable[[Any], float] | None = None
    following: str | None = None


DRAWINGS: dict[str, SystemDrawing] = {
    "cartpole": SystemDrawing(cartpole_shapes, ("side",), _stage_cartpole, lambda p: p.l),
    "pendubot": SystemDrawing(pendubot_shapes, ("side",), _stage_pendubot, lambda p: p.l2 + p.l3),
    "cartdouble": SystemDrawing(
        cartdouble_shapes, ("side",), _stage_cartdouble, lambda p: p.l2 + p.l3
    ),
    "unicycle": SystemDrawing(
        unicycle_shapes, ("side", "above"), _stage_unicycle, following="above"
    ),
}


def drawing_of(system: Any) -> SystemDrawing:
    """The drawing of a shipped system, or of a plug-in from its ``sketch(states, params)``:
    part name -> points (..., N, 2) in one plane (``docs/plugins.md``). An external system is
    drawn as the system it describes."""
    system = getattr(system, "described", system)
    if system.kind in DRAWINGS:
        return DRAWINGS[system.kind]
    sketch = getattr(system, "sketch", None)
    if not callable(sketch):
        raise PilcoUserError(
            f"the {system.kind} cannot be drawn: it has no sketch(states, params)",
            fix="report without --animate (a plug-in can implement sketch: docs/plugins.md)",
        )

    def shapes(states: np.ndarray, params: Any) -> Shapes:
        parts = sketch(states, params)
        if not isinstance(parts, dict) or "tip" not in parts:
            raise PilcoUserError(
                f"the {system.kind}'s sketch has no 'tip' part",
                fix="return a dict of parts with a 'tip' (points (..., 1, 2)): docs/plugins.md",
            )
        return {
            "side": {name: np.asarray(points, dtype=np.float64) for name, points in parts.items()}
        }

    return SystemDrawing(shapes, ("side",), _bare)


def _bare(ax: Any, view: str, context: Any) -> None:
    """The stage of a plug-in's drawing: nothing but the axes."""


def frame_stride(state_count: int, dt: float, fps: float | None = None) -> int:
    """The number k of time steps between frames: the smallest that keeps the frames within
    :data:`MAX_FRAMES` and, in real time (``fps`` None), at least :data:`SHORTEST_FRAME` apart."""
    stride = math.ceil(state_count / MAX_FRAMES)
    if fps is None:
        stride = max(stride, math.ceil(SHORTEST_FRAME / dt - 1e-9))
    return max(stride, 1)


def frame_indices(state_count: int, dt: float, fps: float | None = None) -> np.ndarray:
    """The time steps drawn as frames: every k-th (:func:`frame_stride`), and the last one."""
    indices = np.arange(0, state_count, frame_stride(state_count, dt, fps))
    return indices if indices[-1] == state_count - 1 else np.append(indices, state_count - 1)


def target_states(states: np.ndarray, target: tuple[float | None, ...]) -> np.ndarray:
    """``states`` (..., D) with every entry the cost target cares about set to its target."""
    result = np.array(states, dtype=np.float64)
    for index, value in enumerate(target):
        if value is not None:
            result[..., index] = value
    return result


def _held(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rollouts (R, T+1, D) with each one's NaN tail (after an abort) holding its last valid
    state, and the index (R,) of that state."""
    valid = np.all(np.isfinite(states), axis=-1)
    last = valid.shape[1] - 1 - np.argmax(valid[:, ::-1], axis=1)
    steps = np.minimum(np.arange(states.shape[1])[None, :], last[:, None])
    return np.take_along_axis(states, steps[..., None], axis=1), last


def _limits(drawing: SystemDrawing, params: Any, *shapes: dict[str, np.ndarray]):
    """The corners (low, high) of a view's box: around every point of its parts, the reach of
    the links around their pivot, and a margin."""
    points = np.concatenate([p.reshape(-1, 2) for parts in shapes for p in parts.values()])
    low, high = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    if drawing.reach is not None and "links" in shapes[0]:
        pivots = shapes[0]["links"][..., 0, :].reshape(-1, 2)
        low = np.minimum(low, np.nanmin(pivots, axis=0) - drawing.reach(params))
        high = np.maximum(high, np.nanmax(pivots, axis=0) + drawing.reach(params))
    margin = 0.08 * np.max(high - low)
    return low - margin, high + margin


def write_animation(
    run: RunDirectory, path: Path, rollouts: int = 4, fps: int | None = None
) -> Path:
    """Write an animated GIF of the first ``rollouts`` test rollouts of the evaluated ``run``
    to ``path`` and return ``path``.

    One panel per rollout (two for the unicycle: from the side and from above), titled with the
    rollout's index and the time; once a rollout has aborted, its title turns red with the time
    of the abort and it holds its last state. By default the GIF plays in real time, one frame
    per time step dt, or per k steps where dt is shorter than :data:`SHORTEST_FRAME` or the
    rollouts are longer than :data:`MAX_FRAMES` frames (:func:`frame_stride`): this keeps it
    within a few MB. ``fps`` sets the frames per second instead (the frames then are k steps
    apart only to stay within :data:`MAX_FRAMES`). A run without an evaluation, or a file that
    cannot be written, is a PilcoUserError.
    """
    if not run.has_evaluation():
        raise PilcoUserError(
            "the run has not been evaluated", str(run.path), "run `pilco evaluate` on it first"
        )
    from pilco_cli.context import run_context

    context = run_context(run)
    evaluation = run.evaluation()
    try:
        return animate_rollouts(
            context, evaluation.states[:rollouts], evaluation.aborted[:rollouts], Path(path), fps
        )
    except OSError as error:
        raise PilcoUserError(
            f"cannot write the animation: {error.strerror or error}",
            str(error.filename or path),
            "pass a directory you may write to",
        ) from error


def animate_rollouts(
    context: LearningContext,
    states: np.ndarray,
    aborted: np.ndarray,
    path: Path,
    fps: float | None = None,
) -> Path:
    """Write the GIF of :func:`write_animation` of the rollouts ``states`` (R, T+1, D) of the
    system of ``context``, NaN after an abort; ``aborted`` (R,) says which rollouts aborted."""
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 3 or not 1 <= states.shape[0] or (fps is not None and not fps > 0):
        raise ValueError(f"need states (R >= 1, T+1, D) and fps > 0 or None, got {states.shape}")
    states, last = _held(states)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import PillowWriter

    frames = frame_indices(states.shape[1], context.dt, fps)
    scene = _Scene.of(context, states, frames)
    figure, panels = _panels(scene, context)
    abort_steps = np.where(np.asarray(aborted, dtype=bool), last, -1)
    playback = float(fps) if fps else 1.0 / (context.dt * frame_stride(states.shape[1], context.dt))
    writer = PillowWriter(fps=playback)
    try:
        with writer.saving(figure, str(path), DPI):
            for frame in range(len(frames)):
                _draw_frame(scene, panels, frame, abort_steps, context.dt)
                if frame == 0:
                    figure.tight_layout()
                writer.grab_frame()
    finally:
        plt.close(figure)
    return path


class _Scene(NamedTuple):
    """What the frames show: the drawing of the system, the time step of each frame, the shapes
    of the rollouts' states at those steps and of their target states, and (in the view that
    follows the robot) the path (R, T+1, 2) of every step."""

    drawing: SystemDrawing
    frames: np.ndarray
    shapes: Shapes
    targets: Shapes
    paths: np.ndarray | None

    @classmethod
    def of(cls, context: LearningContext, states: np.ndarray, frames: np.ndarray) -> _Scene:
        drawing = drawing_of(context.system)
        target = context.task.cost.target_values(context.system.layout)
        shown = states[:, frames]
        paths = None
        if drawing.following:
            every_step = drawing.shapes(states, context.params)[drawing.following]
            paths = every_step["contact"][..., 0, :]
        return cls(
            drawing,
            frames,
            drawing.shapes(shown, context.params),
            drawing.shapes(target_states(shown, target), context.params),
            paths,
        )


class _Panel(NamedTuple):
    """One view of one rollout: its axes, a line per part, the target's marker and, in the view
    that follows the robot, its path and the half width of its window."""

    rollout: int
    view: str
    ax: Any
    lines: dict[str, Any]
    target: Any
    trace: Any = None
    half_width: float = 0.0


def _panels(scene: _Scene, context: LearningContext) -> tuple[Any, list[_Panel]]:
    """The figure, with a grid of panels (four rollouts a row, a row per view), and its panels:
    the static parts drawn, one empty line per part, the limits of the views that stay put."""
    import matplotlib.pyplot as plt

    views = scene.drawing.views
    count = len(scene.shapes[views[0]]["tip"])  # rollouts
    columns = min(count, 4)
    rows = math.ceil(count / columns) * len(views)
    size = (PANEL_INCHES * columns, PANEL_INCHES * rows)
    figure, grid = plt.subplots(rows, columns, figsize=size, squeeze=False)
    figure.suptitle(f"{context.task.name}: test rollouts", fontsize=9)
    for ax in grid.flat:
        ax.set_visible(False)
    panels = []
    for view in views:
        shapes = scene.shapes[view]
        low, high = _limits(scene.drawing, context.params, shapes, scene.targets[view])
        following = view == scene.drawing.following
        if following:
            contact = shapes["contact"][..., None, 0, :]
            half = 1.15 * max(float(np.nanmax(np.abs(p - contact))) for p in shapes.values())
        for rollout in range(count):
            ax = grid[(rollout // columns) * len(views) + views.index(view), rollout % columns]
            ax.set(visible=True, aspect="equal", xticks=[], yticks=[])
            scene.drawing.stage(ax, view, context)
            if len(views) > 1:
                label = "from the side" if view == "side" else f"from {view}"
                ax.text(0.03, 0.97, label, transform=ax.transAxes, va="top", fontsize=7)
            lines = {part: ax.plot([], [], **_STYLES.get(part, {}))[0] for part in shapes}
            marker = ax.plot([], [], **_STYLES["target"])[0]
            if following:
                trace = ax.plot([], [], color="0.6", lw=0.8, zorder=0)[0]
                panels.append(_Panel(rollout, view, ax, lines, marker, trace, half))
            else:
                ax.set(xlim=(low[0], high[0]), ylim=(low[1], high[1]))
                panels.append(_Panel(rollout, view, ax, lines, marker))
    return figure, panels


def _draw_frame(
    scene: _Scene, panels: list[_Panel], frame: int, abort_steps: np.ndarray, dt: float
) -> None:
    """Set every panel to the states of ``frame``: the parts, the target, the path and window
    of a view that follows the robot, and the title of a rollout's first view."""
    step = scene.frames[frame]
    for panel in panels:
        for part, line in panel.lines.items():
            line.set_data(*scene.shapes[panel.view][part][panel.rollout, frame].T)
        panel.target.set_data(*scene.targets[panel.view]["tip"][panel.rollout, frame].T)
        if panel.trace is not None:
            panel.trace.set_data(*scene.paths[panel.rollout, : step + 1].T)
            x, y = scene.paths[panel.rollout, step]
            panel.ax.set(
                xlim=(x - panel.half_width, x + panel.half_width),
                ylim=(y - panel.half_width, y + panel.half_width),
            )
        if panel.view == scene.drawing.views[0]:
            title, colour = f"rollout {panel.rollout}, t = {step * dt:.2f} s", "black"
            abort = abort_steps[panel.rollout]
            if 0 <= abort <= step:
                title, colour = f"{title}\naborted at {abort * dt:.2f} s", "tab:red"
            panel.ax.set_title(title, fontsize=8, color=colour)
