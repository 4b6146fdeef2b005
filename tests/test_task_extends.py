"""Task files that extend others: the resolved task is the base with the overlay's changes, paths
stay relative to the file that wrote them, and every broken chain is one PilcoUserError line."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import dump_task, load_task, parse_task, updated_task
from pilco_cli.spec.task_files import MAX_EXTENDS, overlay

ROOT = Path(__file__).resolve().parent.parent
CARTPOLE = ROOT / "tasks" / "cartpole.yaml"
PLUGIN_TASK = ROOT / "examples" / "plugin-pendulum" / "task.yaml"


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_an_overlay_is_the_base_with_its_changes(tmp_path: Path) -> None:
    overlay_file = write(
        tmp_path / "variants" / "wide.yaml",
        f"extends: {CARTPOLE}\nname: wide\ncost: {{width: 0.5}}\n"
        "initial_state: {mean: [0.0, 0.0, 0.0, 0.1]}\n",
    )
    expected = updated_task(
        load_task(CARTPOLE),
        {
            "name": "wide",
            "cost.width": 0.5,
            "initial_state.mean": [0.0, 0.0, 0.0, 0.1],
            "reproduces": None,  # not inherited: a variant is another experiment
        },
    )
    assert load_task(overlay_file) == expected


def test_a_chain_of_overlays_resolves_each_path_from_its_own_file(tmp_path: Path) -> None:
    relative = Path("..") / Path(*[".."] * len(tmp_path.parts[1:])) / CARTPOLE.relative_to("/")
    write(tmp_path / "a" / "first.yaml", f"extends: {relative}\ncost: {{width: 0.3}}\n")
    last = write(tmp_path / "b" / "c" / "second.yaml", "extends: ../../a/first.yaml\nseed: 7\n")
    task = load_task(last)
    assert (task.cost.width, task.seed) == (0.3, 7)
    assert task.horizon == load_task(CARTPOLE).horizon


def test_a_mapping_of_another_kind_replaces_the_base_mapping(tmp_path: Path) -> None:
    task = load_task(
        write(tmp_path / "linear.yaml", f"extends: {CARTPOLE}\npolicy: {{kind: linear}}\n")
    )
    assert task.policy.kind == "linear"
    assert not hasattr(task.policy, "basis_functions")


def test_the_stored_task_is_the_resolved_one(tmp_path: Path) -> None:
    task = load_task(write(tmp_path / "t.yaml", f"extends: {CARTPOLE}\nseed: 3\n"))
    text = dump_task(task)
    assert "extends" not in yaml.safe_load(text)
    assert parse_task(text) == task


def test_a_plugin_base_keeps_its_own_directory(tmp_path: Path) -> None:
    variant = write(
        tmp_path / "elsewhere" / "heavy.yaml",
        f"extends: {PLUGIN_TASK}\nsystem: {{params: {{m: 1.2}}}}\n",
    )
    task = load_task(variant)
    assert Path(task.system.path) == PLUGIN_TASK.parent
    assert task.system.params["m"] == 1.2
    assert task.system.params["l"] == load_task(PLUGIN_TASK).system.params["l"]


@pytest.mark.parametrize(
    "files, message",
    [
        ({"t.yaml": "extends: 3\n"}, "t.yaml: extends: must be the path of a task file, got 3"),
        ({"t.yaml": "extends: ''\n"}, "must be the path of a task file"),
        ({"t.yaml": "extends: gone.yaml\n"}, "extends: task file not found:"),
        ({"t.yaml": "extends: t.yaml\n"}, "extend each other in a cycle"),
        ({"t.yaml": "extends: u.yaml\n", "u.yaml": "extends: t.yaml\n"}, "in a cycle"),
        ({"t.yaml": "extends: u.yaml\n", "u.yaml": "- a list\n"}, "u.yaml: the task it extends"),
        ({"t.yaml": "extends: u.yaml\n", "u.yaml": "name: [\n"}, "u.yaml:2:1: YAML syntax"),
        ({"t.yaml": "extends: u.yaml\n", "u.yaml": ""}, "u.yaml: the task file is empty"),
        ({"t.yaml": f"extends: {CARTPOLE}\ncost: {{widht: 1}}\n"}, "t.yaml: cost.widht: unknown"),
    ],
)
def test_a_broken_chain_is_one_line(tmp_path: Path, files: dict[str, str], message: str) -> None:
    for name, text in files.items():
        write(tmp_path / name, text)
    with pytest.raises(PilcoUserError) as caught:
        load_task(tmp_path / "t.yaml")
    line = str(caught.value)
    assert "\n" not in line
    assert message in line


def test_a_chain_longer_than_the_limit_is_refused(tmp_path: Path) -> None:
    write(tmp_path / "f0.yaml", CARTPOLE.read_text())
    for index in range(1, MAX_EXTENDS + 1):
        write(tmp_path / f"f{index}.yaml", f"extends: f{index - 1}.yaml\n")
    assert load_task(tmp_path / f"f{MAX_EXTENDS - 1}.yaml").name == load_task(CARTPOLE).name
    with pytest.raises(PilcoUserError, match=f"more than {MAX_EXTENDS} task files"):
        load_task(tmp_path / f"f{MAX_EXTENDS}.yaml")


leaves = st.one_of(st.none(), st.integers(), st.floats(allow_nan=False), st.text(max_size=3))
trees = st.recursive(
    leaves,
    lambda children: st.one_of(
        st.lists(children, max_size=3),
        st.dictionaries(st.sampled_from(["a", "b", "kind"]), children, max_size=4),
    ),
    max_leaves=12,
)


@given(trees, trees)
def test_overlay_keeps_what_it_does_not_change_and_takes_what_it_does(base, changes) -> None:
    merged = overlay(base, changes)
    if not (isinstance(base, dict) and isinstance(changes, dict)):
        assert merged == changes
    elif "kind" in base and "kind" in changes and base["kind"] != changes["kind"]:
        assert merged == changes
    else:
        assert set(merged) == set(base) | set(changes)
        for key in base.keys() - changes.keys():
            assert merged[key] == base[key]
        for key in changes:
            assert merged[key] == (
                overlay(base[key], changes[key]) if key in base else changes[key]
            )
    assert overlay(changes, {}) == ({} if not isinstance(changes, dict) else changes)


def test_a_socket_base_keeps_the_directory_of_the_plugin_it_describes(tmp_path: Path) -> None:
    write(
        tmp_path / "base" / "rig.yaml",
        PLUGIN_TASK.read_text()
        .replace(
            "system:\n  kind: python\n",
            "system:\n  kind: socket\n  address: 127.0.0.1:50007\n  describes:\n    kind: python\n",
        )
        .replace("  entry:", "    entry:")
        .replace("  path: .", f"    path: {PLUGIN_TASK.parent}")
        .replace("  params:", "    params:"),
    )
    task = load_task(write(tmp_path / "other" / "variant.yaml", "extends: ../base/rig.yaml\n"))
    assert Path(task.system.describes.path) == PLUGIN_TASK.parent


def test_a_variant_reproduces_a_table_only_where_it_says_so(tmp_path: Path) -> None:
    assert load_task(CARTPOLE).reproduces == "3.2"
    variant = load_task(write(tmp_path / "v.yaml", f"extends: {CARTPOLE}\nseed: 1\n"))
    assert variant.reproduces is None
    again = write(tmp_path / "w.yaml", f"extends: {CARTPOLE}\nreproduces: '3.2'\n")
    assert load_task(again).reproduces == "3.2"


def test_an_unresolvable_base_path_is_one_line(tmp_path: Path) -> None:
    write(tmp_path / "t.yaml", 'extends: "a\\0b.yaml"\n')
    with pytest.raises(PilcoUserError, match="extends"):
        load_task(tmp_path / "t.yaml")
