"""The animation of test rollouts (``pilco_cli.animate``): the drawn geometry against the systems'
own computations, and the GIF of an evaluated run.

The geometry is checked without images against independent facts of each system: its tip
distance and cost distance (where the tip is), its potential energy at rest (which way is up), its
dynamics (which way the angles turn) and, for the unicycle, the rigid-body model of
``tests/test_systems_unicycle.py`` (every point and axis in three dimensions).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image, ImageChops
from test_systems_unicycle import _frames, _points

from pilco_cli._jax import jnp
from pilco_cli.animate import (
    DRAWINGS,
    MAX_FRAMES,
    animate_rollouts,
    frame_indices,
    target_states,
    unicycle_points,
)
from pilco_cli.catalog import SYSTEM_KINDS, describe
from pilco_cli.cli import main
from pilco_cli.context import build_context
from pilco_cli.costs import CostModel
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import load_task, parse_task
from pilco_cli.spec.task_files import task_file_data
from pilco_cli.store import RunDirectory
from pilco_cli.systems import get_system, step, system_of

ROOT = Path(__file__).resolve().parents[1]


def _system_kind(path: Path) -> str:
    """The system kind of a task file, read with the files it extends (no validation)."""
    return task_file_data(path)["system"]["kind"]


TASKS = [
    path
    for path in sorted((ROOT / "tasks").glob("*.yaml"))
    if _system_kind(path) in (*SYSTEM_KINDS, "socket")
]
TASK_OF_KIND = {kind: ROOT / "tasks" / f"{kind}.yaml" for kind in SYSTEM_KINDS}


def _system_of(task_path: Path):
    task = load_task(task_path)
    system = system_of(task.system)
    system = getattr(system, "described", system)  # a system over a socket: what it describes
    return task, system, task.system_params(system.params_type)


def _random_states(system, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(count, system.layout.state_dim))
    angles = list(system.layout.angle_indices)
    states[:, angles] = rng.uniform(-np.pi, np.pi, (count, len(angles)))
    return states


def _tip(shapes: dict, view: str = "side") -> np.ndarray:
    return shapes[view]["tip"][..., 0, :]


def _drawn_distance(kind: str, tip: np.ndarray, target_tip: np.ndarray) -> np.ndarray:
    """The distance the system measures between the drawn tip and the drawn target tip: in the
    plane, or (the unicycle's height deficit) vertically."""
    if kind == "unicycle":
        return target_tip[..., 1] - tip[..., 1]
    return np.hypot(*(target_tip - tip).T)


@pytest.mark.parametrize("task_path", TASKS, ids=[path.stem for path in TASKS])
def test_drawn_tip_is_where_the_system_and_its_cost_put_it(task_path: Path) -> None:
    task, system, params = _system_of(task_path)
    drawing = DRAWINGS[system.kind]
    states = _random_states(system, 40, 0)
    tip = _tip(drawing.shapes(states, params))
    # The system's tip distance is to its default (the report's) target ...
    default = target_states(states, describe(system.kind).default_cost_target)
    distance = _drawn_distance(system.kind, tip, _tip(drawing.shapes(default, params)))
    np.testing.assert_allclose(distance, system.tip_distance(states, params), atol=1e-12)
    # ... and the cost's distance, |C (j(x) - j_target)|, to the task's target.
    target = task.cost.target_values(system.layout)
    cost = CostModel.from_geometry(system.cost_geometry(params), system.layout, target,
                                   "quadratic", 1.0)  # fmt: skip
    target_tip = _tip(drawing.shapes(target_states(states, target), params))
    distance = _drawn_distance(system.kind, tip, target_tip)
    np.testing.assert_allclose(distance, np.sqrt(cost.of_states(states)), atol=1e-12)


def _drawn_potential_energy(kind: str, shapes: dict, params) -> np.ndarray:
    """g times the masses times the heights of their drawn centres (the carts at height 0)."""
    side = shapes["side"]
    if kind == "unicycle":
        centre, turntable = side["frame"][..., 0, 1], side["frame"][..., 1, 1]
        heights = params.mw * centre + params.mf * side["tip"][..., 0, 1] + params.mt * turntable
        return params.g * heights
    links = side["links"][..., 1]
    midpoints = (links[..., :-1] + links[..., 1:]) / 2
    masses = [params.m2] if kind == "cartpole" else [params.m2, params.m3]
    return params.g * midpoints @ np.array(masses)


@pytest.mark.parametrize("kind", SYSTEM_KINDS)
def test_drawn_masses_have_the_systems_potential_energy_at_rest(kind: str) -> None:
    """Up in the drawing is up for the system: its energy at rest is the potential energy of
    the drawn centres of mass."""
    system = get_system(kind)
    params = system.default_params()
    states = _random_states(system, 30, 1)
    rates = [i for i, state in enumerate(describe(kind).states) if state.unit.endswith("/s")]
    states[:, rates] = 0.0
    drawn = _drawn_potential_energy(kind, DRAWINGS[kind].shapes(states, params), params)
    np.testing.assert_allclose(drawn, system.energy(states, params), atol=1e-12)


def test_unicycle_points_and_axes_are_the_rigid_body_models() -> None:
    """Every point and axis of the drawn unicycle is the one of the independent rigid-body model
    that reproduces the notes' equations (tests/test_systems_unicycle.py)."""
    system = get_system("unicycle")
    params = system.default_params()
    states = _random_states(system, 6, 2)
    ours = unicycle_points(states, params)
    shapes = DRAWINGS["unicycle"].shapes(states, params)
    for index, state in enumerate(states):
        coordinates = jnp.asarray(np.concatenate([state[7:12], state[5:7]]))
        contact, centre, tip, turntable = (np.asarray(p) for p in _points(params, coordinates))
        roll, wheel, frame, table = (np.asarray(f) for f in _frames(coordinates[:5]))
        expected = {
            "contact": contact,
            "centre": centre,
            "tip": tip,
            "turntable": turntable,
            "heading": roll[:, 0],
            "axle": roll[:, 1],
            "up": roll[:, 2],
            "frame_forward": frame[:, 0],
            "wheel_mark": wheel[:, 0],
            "turntable_mark": table[:, 0],
        }
        for name, value in expected.items():
            np.testing.assert_allclose(ours[name][index], value, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(shapes["above"]["tip"][index, 0], tip[:2], atol=1e-12)
        forward = (tip - contact) @ roll[:, 0]
        np.testing.assert_allclose(shapes["side"]["tip"][index, 0], [forward, tip[2]], atol=1e-12)


def _turn(first: np.ndarray, second: np.ndarray) -> float:
    """The z component of first x second (plane vectors): positive if second is anticlockwise
    of first."""
    return float(first[0] * second[1] - first[1] * second[0])


def test_drawn_angles_turn_as_the_dynamics_turn_them() -> None:
    """Pushing a cart to the right leaves its hanging links behind (to the left); a positive
    inner torque turns the Pendubot's inner link anticlockwise as drawn; the unicycle rolls
    forward towards where its frame is drawn leaning, and turns (anticlockwise from above) to
    the side its top is drawn leaning to (left of the heading) while it rolls forward."""
    for kind, hanging in (("cartpole", [0, 0, 0, 0]), ("cartdouble", [0, 0, 0, 0, np.pi, np.pi])):
        system = get_system(kind)
        params = system.default_params()
        start = np.array([hanging], dtype=float)
        after = step(system, params, start, np.array([[5.0]]), 0.1)
        before_tip, after_tip = (_tip(DRAWINGS[kind].shapes(s, params))[0] for s in (start, after))
        assert after[0, 0] > start[0, 0]  # the cart moved right ...
        assert after_tip[0] - after[0, 0] < before_tip[0] - start[0, 0]  # ... its tip lagged

    system = get_system("pendubot")
    params = system.default_params()
    start = np.zeros((1, 4))
    after = step(system, params, start, np.array([[1.0]]), 0.05)
    inner = [DRAWINGS["pendubot"].shapes(s, params)["side"]["links"][0, 1] for s in (start, after)]
    assert _turn(inner[0], inner[1]) > 0  # anticlockwise

    system = get_system("unicycle")
    params = system.default_params()
    state = np.zeros((1, 12))
    state[0, [2, 8, 10]] = 5.0, 0.7, 0.2  # rolling forward, heading 0.7, frame leaning forward
    after = step(system, params, state, np.zeros((1, 2)), 0.01)
    lean = DRAWINGS["unicycle"].shapes(state, params)["above"]["tip"][0, 0] - state[0, 5:7]
    assert lean @ (after[0, 5:7] - state[0, 5:7]) > 0
    state[0, [7, 10]] = 0.1, 0.0  # the top leaning to one side
    after = step(system, params, state, np.zeros((1, 2)), 0.05)
    lean = DRAWINGS["unicycle"].shapes(state, params)["above"]["tip"][0, 0] - state[0, 5:7]
    heading = np.array([np.cos(0.7), np.sin(0.7)])
    assert _turn(heading, lean) > 0 and after[0, 1] > 0  # leaning left, turning left


def test_frames_are_real_time_steps_within_the_limits() -> None:
    np.testing.assert_array_equal(frame_indices(64, 0.1), np.arange(64))
    np.testing.assert_array_equal(frame_indices(11, 0.02), [0, 3, 6, 9, 10])  # 0.06 s apart
    np.testing.assert_array_equal(frame_indices(11, 0.02, fps=50), np.arange(11))
    long = frame_indices(601, 0.05)
    assert len(long) <= MAX_FRAMES + 1 and long[-1] == 600 and np.all(np.diff(long) == 3)


def _gif_frames(path: Path) -> tuple[int, int, list[int]]:
    """The number of frames of the GIF, how many of them differ from the first, their delays."""
    with Image.open(path) as image:
        first, distinct, delays = image.convert("RGB"), 0, []
        for index in range(image.n_frames):
            image.seek(index)
            delays.append(image.info["duration"])
            distinct += ImageChops.difference(image.convert("RGB"), first).getbbox() is not None
        return image.n_frames, distinct, delays


@pytest.mark.parametrize("kind", SYSTEM_KINDS)
def test_every_system_is_animated_with_an_aborted_rollout_held(kind: str, tmp_path: Path) -> None:
    data = yaml.safe_load(TASK_OF_KIND[kind].read_text())
    if kind == "cartpole":
        data["evaluation"]["abort"] = {"x": 1.0}  # the track limits are drawn
    context = build_context(parse_task(yaml.safe_dump(data)))
    states = np.repeat(_random_states(context.system, 2, 3)[:, None], 4, axis=1)
    states[:, :, context.system.layout.angle_indices[-1]] += np.linspace(0.0, 1.0, 4)
    states[1, 2:] = np.nan  # rollout 1 aborted after one step
    path = animate_rollouts(context, states, np.array([False, True]), tmp_path / "a.gif")
    count, distinct, _ = _gif_frames(path)
    assert count == len(frame_indices(4, context.dt)) and distinct == count - 1


@pytest.fixture(scope="module")
def evaluated(cheap_trained_run, tmp_path_factory) -> tuple[Path, Path]:
    """(an evaluated run on the cheap cart-pole, a copy of it before its evaluation): copies of
    the session's cheap run (conftest.py), whose evaluation rollouts last 1.2 s."""
    base = tmp_path_factory.mktemp("animate")
    shutil.copytree(cheap_trained_run[1], base / "run")
    shutil.copytree(base / "run", base / "unevaluated")
    assert main(["evaluate", str(base / "run"), "--rollouts", "3"]) == 0
    return base / "run", base / "unevaluated"


def test_gif_of_an_evaluated_run(evaluated: tuple[Path, Path], tmp_path: Path) -> None:
    from pilco_cli.animate import write_animation

    with RunDirectory.open(evaluated[0]) as run:
        path = write_animation(run, tmp_path / "animation.gif", rollouts=2)
        steps = run.evaluation().states.shape[1]
    count, distinct, delays = _gif_frames(path)
    assert count == len(frame_indices(steps, 0.1)) == 13  # 1.2 s of dt = 0.1 s
    assert distinct > 0 and set(delays) == {100}  # real time
    assert path.stat().st_size < 1_000_000
    with RunDirectory.open(evaluated[0]) as run, pytest.raises(PilcoUserError) as error:
        write_animation(run, tmp_path / "missing" / "animation.gif", rollouts=1)
    assert "cannot write the animation" in str(error.value) and "\n" not in str(error.value)


def test_unevaluated_run_is_one_line_user_error(evaluated: tuple[Path, Path], tmp_path) -> None:
    from pilco_cli.animate import write_animation

    with RunDirectory.open(evaluated[1]) as run, pytest.raises(PilcoUserError) as error:
        write_animation(run, tmp_path / "animation.gif")
    assert "\n" not in str(error.value) and "has not been evaluated" in str(error.value)
    assert "pilco evaluate" in str(error.value) and not (tmp_path / "animation.gif").exists()


def test_report_animate_writes_the_gif_beside_the_figures(evaluated, tmp_path, capsys) -> None:
    out = tmp_path / "report"
    assert main(["report", str(evaluated[0]), "--out", str(out), "--animate"]) == 0
    printed = capsys.readouterr().out.split()
    assert str(out / "animation.gif") in printed and str(out / "summary.md") in printed
    count, distinct, _ = _gif_frames(out / "animation.gif")
    assert count == 13 and distinct > 0
