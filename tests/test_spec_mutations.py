"""Random mutations of the shipped tasks: loading either gives a valid, round-tripping Task or a
one-line PilcoUserError naming the file, never any other exception."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import Task, dump_task, parse_task

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = {path.stem: yaml.safe_load(path.read_text()) for path in (ROOT / "tasks").glob("*.yaml")}
SOURCE = "mutated.yaml"

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)


def locations(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path in ``node``, the root included."""
    found = [prefix]
    if isinstance(node, dict):
        for key, child in node.items():
            found += locations(child, (*prefix, key))
    elif isinstance(node, list):
        for index, child in enumerate(node):
            found += locations(child, (*prefix, index))
    return found


def parent_and_key(data: Any, loc: tuple[Any, ...]) -> tuple[Any, Any]:
    node = data
    for key in loc[:-1]:
        node = node[key]
    return node, loc[-1]


def get(data: Any, loc: tuple[Any, ...]) -> Any:
    for key in loc:
        data = data[key]
    return data


def mutate_once(data: Any, draw) -> Any:
    """Apply one random mutation to ``data`` in place (returns the possibly new root)."""
    loc = draw(st.sampled_from(locations(data)))
    node = get(data, loc)
    kind = draw(
        st.sampled_from(["drop", "rename", "retype", "negate", "resize", "covariance", "scale"])
    )
    if not loc:
        return draw(values) if kind == "retype" else data
    parent, key = parent_and_key(data, loc)
    if kind == "drop":
        del parent[key]
    elif kind == "rename" and isinstance(parent, dict):
        parent[draw(st.text(min_size=1, max_size=10))] = parent.pop(key)
    elif kind == "retype":
        parent[key] = draw(values)
    elif kind == "negate" and isinstance(node, int | float) and not isinstance(node, bool):
        parent[key] = -node
    elif kind == "scale" and isinstance(node, int | float) and not isinstance(node, bool):
        parent[key] = node * draw(st.sampled_from([0, 0.5, 1.0001, 3, 1e9]))
    elif kind == "resize" and isinstance(node, list):
        if node and draw(st.booleans()):
            node.pop(draw(st.integers(0, len(node) - 1)))
        else:
            node.append(copy.deepcopy(node[-1]) if node else 0.1)
    elif kind == "covariance":
        state = data.get("initial_state") if isinstance(data, dict) else None
        if isinstance(state, dict):
            dim = draw(st.integers(1, 13))
            seed = draw(st.integers(0, 2**32 - 1))
            matrix = np.random.default_rng(seed).standard_normal((dim, dim))
            if draw(st.booleans()):
                matrix = matrix @ matrix.T  # symmetric, usually positive definite
            state["covariance"] = {"full": matrix.tolist()}
    return data


@st.composite
def mutated_tasks(draw) -> tuple[str, Any]:
    name = draw(st.sampled_from(sorted(SHIPPED)))
    data = copy.deepcopy(SHIPPED[name])
    for _ in range(draw(st.integers(1, 3))):
        data = mutate_once(data, draw)
    return name, data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_tasks())
def test_mutated_task_loads_or_fails_with_one_line(case: tuple[str, Any]) -> None:
    _, data = case
    text = yaml.safe_dump(data, allow_unicode=True)
    try:
        task = parse_task(text, SOURCE)
    except PilcoUserError as error:
        event("rejected")
        message = error.one_line()
        assert message == str(error)
        assert "\n" not in message and "\r" not in message
        assert message.startswith(f"{SOURCE}:"), message
        assert len(message) < 1000
    else:
        event("accepted")
        assert isinstance(task, Task)
        assert parse_task(dump_task(task), SOURCE) == task


@settings(max_examples=100, deadline=None)
@given(
    text=st.text(
        alphabet=st.sampled_from(list("abc:- []{}#&*!|>'\"\n\t 0123456789.,")), max_size=60
    )
)
def test_arbitrary_text_never_crashes(text: str) -> None:
    try:
        parse_task(text, SOURCE)
    except PilcoUserError as error:
        assert "\n" not in str(error) and str(error).startswith(SOURCE)
