"""Fuzzing of task files through ``pilco validate``: every file gives exit 0, or exit 2 with
exactly one stderr line naming the file, and never a traceback, a hang or a MemoryError.

One test per class of bad input the fuzzer of issue 30 found (deep nesting, huge integers,
extreme floats, wrong types, unknown keys, non-regular files, zero-step durations, huge counts),
plus Unicode names, which must be accepted. Hypothesis runs derandomized without a database, so
every run tries the same examples.
"""

from __future__ import annotations

import copy
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_spec_mutations import get, locations  # key paths of a parsed task
from test_spec_mutations import scalars as mutation_scalars

from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.spec import load_task
from pilco_cli.spec.limits import (
    MAX_BASIS_FUNCTIONS,
    MAX_FILE_BYTES,
    MAX_GP_POINTS,
    MAX_ITERATIONS,
    MAX_NESTING,
    MAX_RESTARTS,
    MAX_STEPS,
    MAX_TEST_ROLLOUTS,
    MAX_TRIALS,
)
from pilco_cli.spec.system_params import SYSTEM_MODELS

ROOT = Path(__file__).resolve().parent.parent
BASE = yaml.safe_load((ROOT / "tasks" / "cartpole.yaml").read_text())  # dt 0.1, 63-step max
FUZZ = settings(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
DURATIONS = ["horizon.initial", "horizon.max", "random_rollouts.duration", "evaluation.duration"]
COUNTS = {
    "random_rollouts.count": MAX_TRIALS,
    "policy_searches": MAX_TRIALS,
    "optimizer.restart_patience": MAX_TRIALS,
    "policy.basis_functions": MAX_BASIS_FUNCTIONS,
    "model.sparse.inducing_points": MAX_GP_POINTS,
    "model.sparse.threshold": MAX_GP_POINTS,
    "evaluation.rollouts": MAX_TEST_ROLLOUTS,
    "optimizer.gp_iterations": MAX_ITERATIONS,
    "optimizer.policy_iterations": MAX_ITERATIONS,
    "optimizer.policy_restarts": MAX_RESTARTS,
    "seed": 2**63 - 1,
}
FLOATS = [
    "dt",
    *DURATIONS,
    "system.m1",
    "system.l",
    "control.u_max.0",
    "initial_state.mean.0",
    "initial_state.covariance.diagonal.0",
    "cost.width",
    "cost.exploration",
    "cost.target.0",
    "horizon.growth",
    "horizon.grow_below",
    "policy.noise_std",
    "model.noise_std_floor",
    "evaluation.distance_bins.0",
    "evaluation.success_distance",
]


def _known_keys() -> set[str]:
    keys: set[str] = {"diagonal", "full"}

    def collect(node: Any) -> None:
        if isinstance(node, dict):
            keys.update(map(str, node))
            for child in node.values():
                collect(child)

    for path in (ROOT / "tasks").glob("*.yaml"):
        collect(load_task(path).model_dump(mode="json"))
    for model in SYSTEM_MODELS.values():
        keys.update(model.model_fields)
    return keys


KNOWN_KEYS = _known_keys()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def validate(capsys: pytest.CaptureFixture[str], path: Path) -> tuple[int, str]:
    """Run ``pilco validate path`` in-process: the exit code and the one error line ("" on
    success), asserting that the output is clean either way."""
    capsys.readouterr()
    code = main(["validate", str(path)])
    _, err = capsys.readouterr()
    assert "Traceback" not in err
    if code == 0:
        assert err == ""
        return code, ""
    assert code == EXIT_BAD_INPUT, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"pilco: error: {path}"), lines[0]
    return code, lines[0]


def write_text(workdir: Path, text: str) -> Path:
    path = workdir / "task.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def write_task(workdir: Path, data: Any) -> Path:
    return write_text(workdir, yaml.safe_dump(data, allow_unicode=True, sort_keys=False))


def with_value(dotted: str, value: Any, data: Any = None) -> Any:
    """A copy of ``data`` (default: the cart-pole task) with ``value`` at the dotted path."""
    data = copy.deepcopy(BASE if data is None else data)
    *parents, last = dotted.split(".")
    node = data
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    node[int(last) if isinstance(node, list) else last] = value
    return data


ALL_LOCATIONS = [loc for loc in locations(BASE) if loc]


MAPPINGS = [
    loc for loc in locations(BASE) if isinstance(get(BASE, loc), dict) and loc[-1:] != ("abort",)
]


# --- Arbitrary bytes -------------------------------------------------------------------------


SHIPPED_BYTES = (ROOT / "tasks" / "cartpole.yaml").read_bytes()


@settings(FUZZ, max_examples=60)
@given(
    inserted=st.binary(max_size=40)
    | st.text(max_size=40).map(lambda text: text.encode("utf-8", "surrogatepass")),
    position=st.integers(0, len(SHIPPED_BYTES)),
    alone=st.booleans(),
)
def test_arbitrary_bytes(
    capsys, workdir: Path, inserted: bytes, position: int, alone: bool
) -> None:
    path = workdir / "task.yaml"
    path.write_bytes(
        inserted if alone else SHIPPED_BYTES[:position] + inserted + SHIPPED_BYTES[position:]
    )
    validate(capsys, path)


# --- Deep nesting ----------------------------------------------------------------------------


def nested(depth: int, style: str) -> str:
    if style == "list":
        return "[" * depth + "]" * depth
    return "{a: " * depth + "1" + "}" * depth


@settings(FUZZ, max_examples=25)
@given(
    depth=st.integers(1, 1500) | st.sampled_from([MAX_NESTING - 1, MAX_NESTING, MAX_NESTING + 1]),
    style=st.sampled_from(["list", "map"]),
    where=st.sampled_from(["document", "dt", "unknown key"]),
)
def test_deep_nesting(capsys, workdir: Path, depth: int, style: str, where: str) -> None:
    value = nested(depth, style)
    if where == "document":
        text, levels = value, depth
    else:
        key = "dt" if where == "dt" else "extra"
        data = {name: entry for name, entry in BASE.items() if name != key}
        text, levels = yaml.safe_dump(data, sort_keys=False) + f"{key}: {value}\n", depth + 1
    code, line = validate(capsys, write_text(workdir, text))
    assert code == EXIT_BAD_INPUT
    if levels > MAX_NESTING:
        assert f"nests deeper than {MAX_NESTING} levels" in line


@settings(FUZZ, max_examples=10)
@given(depth=st.integers(MAX_NESTING - 2, 200))
def test_deep_block_nesting(capsys, workdir: Path, depth: int) -> None:
    text = "".join(f"{' ' * level}k{level}:\n" for level in range(depth)) + " " * depth + "1\n"
    code, line = validate(capsys, write_text(workdir, text))
    assert code == EXIT_BAD_INPUT
    assert ("nests deeper" in line) == (depth > MAX_NESTING)


def test_recursive_alias_and_alias_bomb(capsys, workdir: Path) -> None:
    base = yaml.safe_dump(BASE, sort_keys=False)
    _, line = validate(capsys, write_text(workdir, base + "extra: &a [*a]\n"))
    assert "nests deeper than" in line and "recursive alias" in line
    bomb = "a: &a [" + ", ".join(["1"] * 10) + "]\n"
    for level in "bcdef":
        previous = chr(ord(level) - 1)
        bomb += f"{level}: &{level} [" + ", ".join([f"*{previous}"] * 10) + "]\n"
    _, line = validate(capsys, write_text(workdir, base + bomb))
    assert "holds more than 10,000 values" in line


# --- Huge integers ---------------------------------------------------------------------------


@settings(FUZZ, max_examples=30)
@given(
    digits=st.integers(20, 6000),
    sign=st.sampled_from(["", "-", "+"]),
    where=st.sampled_from(["seed", "random_rollouts.count", "system.m1", "extra", "key", "list"]),
)
def test_huge_integers(capsys, workdir: Path, digits: int, sign: str, where: str) -> None:
    literal = sign + "7" + ("0123456789" * (digits // 10 + 1))[: digits - 1]
    if where == "key":
        text = yaml.safe_dump(BASE, sort_keys=False) + f"? {literal}\n: 1\n"  # any length
    else:
        placed = f"[1, {literal}]" if where == "list" else literal
        data = with_value("extra" if where == "list" else where, "PLACEHOLDER")
        text = yaml.safe_dump(data, sort_keys=False).replace("PLACEHOLDER", placed)
    code, line = validate(capsys, write_text(workdir, text))
    assert code == EXIT_BAD_INPUT
    assert "outside the range of integers in a task file, -2**63 .. 2**63-1" in line


def test_seed_range(capsys, workdir: Path) -> None:
    assert validate(capsys, write_task(workdir, with_value("seed", 2**63 - 1)))[0] == 0
    _, line = validate(capsys, write_task(workdir, with_value("seed", 2**63)))
    assert line.endswith(
        "seed: 9223372036854775808 is outside the range of integers in a task file, "
        "-2**63 .. 2**63-1; see 'Limits' in docs/task-reference.md"
    )
    _, line = validate(capsys, write_task(workdir, with_value("seed", -1)))
    assert "seed: must be greater than or equal to 0" in line


# --- Extreme floats and wrong types ---------------------------------------------------------


EXTREME = st.sampled_from(
    [1e308, -1e308, 1.7976931348623157e308, 1e-320, 5e-324, 1e-12, 1e100, 0.0, -0.0, 1e16]
)


@pytest.mark.filterwarnings("error::RuntimeWarning")
@settings(FUZZ, max_examples=60)
@given(
    field=st.sampled_from(FLOATS),
    value=EXTREME | st.floats(allow_nan=True, allow_infinity=True),
)
def test_extreme_floats(capsys, workdir: Path, field: str, value: float) -> None:
    validate(capsys, write_task(workdir, with_value(field, value)))


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("value", [1e308, -1e308, 1e-320, 1e154])
def test_extreme_full_covariance(capsys, workdir: Path, value: float) -> None:
    matrix = [[value if i == j or i + j == 3 else 0.0 for j in range(4)] for i in range(4)]
    matrix[0][1] = -value
    validate(capsys, write_task(workdir, with_value("initial_state.covariance", {"full": matrix})))


values = st.recursive(
    mutation_scalars | st.integers(-(2**70), 2**70) | st.dates(),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner),
    max_leaves=12,
)


@pytest.mark.filterwarnings("error::RuntimeWarning")
@settings(FUZZ, max_examples=80)
@given(loc=st.sampled_from(ALL_LOCATIONS), value=values)
def test_wrong_types(capsys, workdir: Path, loc: tuple[Any, ...], value: Any) -> None:
    validate(capsys, write_task(workdir, with_value(".".join(map(str, loc)), value)))


TAGGED = st.sampled_from(
    [
        "!!float abc",
        "!!int 1.5",
        "!!timestamp 2001-02-30",
        "2001-02-30",
        "!!binary x",
        "!!set 3",
        "!!python/object:os.system x",
        "!!omap [1]",
        "!!str [1]",
        "*undefined",
        "0x" + "f" * 200,
    ]
)


@settings(FUZZ, max_examples=30)
@given(field=st.sampled_from(FLOATS + list(COUNTS)), literal=TAGGED)
def test_unreadable_values(capsys, workdir: Path, field: str, literal: str) -> None:
    text = yaml.safe_dump(with_value(field, "PLACEHOLDER"), sort_keys=False)
    code, _ = validate(capsys, write_text(workdir, text.replace("PLACEHOLDER", literal)))
    assert code == EXIT_BAD_INPUT


# --- Unknown keys ----------------------------------------------------------------------------


keys = (
    st.text(st.characters(exclude_categories=("Cs",)), min_size=1, max_size=80)
    | st.integers(-1000, 1000)
    | st.booleans()
    | st.floats(allow_nan=False)
)


@settings(FUZZ, max_examples=50)
@given(loc=st.sampled_from(MAPPINGS), key=keys, value=values)
def test_unknown_keys(capsys, workdir: Path, loc: tuple[Any, ...], key: Any, value: Any) -> None:
    assume(str(key) not in KNOWN_KEYS and key not in get(BASE, loc) and key != "<<")
    data = copy.deepcopy(BASE)
    node = data
    for part in loc:
        node = node[part]
    node[key] = value
    code, line = validate(capsys, write_task(workdir, data))
    assert code == EXIT_BAD_INPUT
    expected = ("unknown key", "keys should be strings", "outside the range", "nests deeper")
    assert any(text in line for text in expected), line


def test_control_characters_are_escaped(capsys, workdir: Path) -> None:
    data = copy.deepcopy(BASE)
    data["\x1b[2J\u200b"] = 1
    _, line = validate(capsys, write_task(workdir, data))
    assert "unknown key '\\x1b[2J\\u200b'" in line and "\x1b" not in line


# --- Zero-step durations and huge counts -----------------------------------------------------


@settings(FUZZ, max_examples=40)
@given(
    field=st.sampled_from(DURATIONS),
    fraction=st.floats(min_value=1e-300, max_value=0.49) | st.sampled_from([1e-11, 1e-307]),
)
def test_zero_step_durations(capsys, workdir: Path, field: str, fraction: float) -> None:
    _, line = validate(capsys, write_task(workdir, with_value(field, fraction * BASE["dt"])))
    assert "is less than one time step of 0.1 s" in line


@settings(FUZZ, max_examples=20)
@given(dt=st.floats(min_value=20.0, max_value=1e308) | st.just(1e100))
def test_dt_larger_than_every_duration(capsys, workdir: Path, dt: float) -> None:
    _, line = validate(capsys, write_task(workdir, with_value("dt", dt)))
    assert "horizon.initial: 4 s is less than one time step" in line


@settings(FUZZ, max_examples=30)
@given(
    dt=st.floats(min_value=5e-324, max_value=2.5 / MAX_STEPS * 0.99) | st.sampled_from([1e-9]),
    field=st.sampled_from(DURATIONS),
)
def test_too_many_steps(capsys, workdir: Path, dt: float, field: str) -> None:
    data = with_value("dt", dt)
    _, line = validate(capsys, write_task(workdir, data))
    assert f"is more than the limit of {MAX_STEPS:,} time steps" in line
    _, line = validate(capsys, write_task(workdir, with_value(field, 1e308)))
    assert f"{field}: 1e+308 s is more than the limit of {MAX_STEPS:,} time steps" in line


@settings(FUZZ, max_examples=60)
@given(field=st.sampled_from(sorted(COUNTS)), excess=st.integers(1, 2**62))
def test_huge_counts(capsys, workdir: Path, field: str, excess: int) -> None:
    value = min(COUNTS[field] + excess, 2**63 - 1) if field != "seed" else 2**63 - 1 + excess
    code, line = validate(capsys, write_task(workdir, with_value(field, value)))
    assert code == EXIT_BAD_INPUT
    limit = COUNTS[field]
    assert f"is over the limit of {limit}" in line or "outside the range of integers" in line


def test_run_sizes(capsys, workdir: Path) -> None:
    data = with_value("policy_searches", 700)  # 25 random steps + 700 x 40 steps
    _, line = validate(capsys, write_task(workdir, data))
    assert "policy_searches: the run can collect 28,025 training points" in line
    data = with_value("random_rollouts.duration", 1000.0, with_value("random_rollouts.count", 30))
    _, line = validate(capsys, write_task(workdir, data))
    assert "random_rollouts.count: the run can collect 300,480 training points" in line
    data = with_value("evaluation.duration", 1000.0, with_value("evaluation.rollouts", 1001))
    _, line = validate(capsys, write_task(workdir, data))
    assert "evaluation.rollouts: 1,001 rollouts of 10,000 steps are 10,010,000 steps" in line
    assert "use at most 1,000 rollouts" in line


# --- Names -----------------------------------------------------------------------------------


letters_and_digits = st.characters(categories=("L", "Nd"))


@settings(FUZZ, max_examples=25)
@given(
    first=letters_and_digits,
    rest=st.text(letters_and_digits | st.sampled_from("_-."), max_size=40),
)
def test_unicode_names_are_accepted(capsys, workdir: Path, first: str, rest: str) -> None:
    name = first + rest
    code, line = validate(capsys, write_task(workdir, with_value("name", name)))
    if len(name.encode()) <= 200:
        assert code == 0, line
    else:
        assert "bytes in UTF-8, over the limit of 200" in line


@pytest.mark.parametrize("name", ["Wagen-Pendel-ä", "カートポール", "Маятник_2", "e\u0301te"])
def test_names_of_any_script(capsys, workdir: Path, name: str) -> None:
    assert validate(capsys, write_task(workdir, with_value("name", name))) == (0, "")


@pytest.mark.parametrize("name", ["-x", "a b", "a/b", "", ".hidden", "x" * 101, "\u0301e"])
def test_names_refused_say_the_rule(capsys, workdir: Path, name: str) -> None:
    _, line = validate(capsys, write_task(workdir, with_value("name", name)))
    assert "name: must start with a letter or digit" in line or "at most 100 characters" in line


def test_name_byte_limit(capsys, workdir: Path) -> None:
    _, line = validate(capsys, write_task(workdir, with_value("name", "\U0001d538" * 51)))
    assert "name: is 204 bytes in UTF-8, over the limit of 200, got '" in line


# --- Files that are not regular, or too large ------------------------------------------------


def test_file_size_limit(capsys, workdir: Path) -> None:
    text = yaml.safe_dump(BASE, sort_keys=False)
    path = write_text(workdir, text + "#" * (MAX_FILE_BYTES - len(text.encode()) - 1) + "\n")
    assert validate(capsys, path) == (0, "")
    with path.open("a") as handle:
        handle.write("#")
    _, line = validate(capsys, path)
    assert line.endswith(
        "is larger than the limit of 65,536 bytes for a task file; "
        "see 'Limits' in docs/task-reference.md"
    )


def test_directory_device_and_socket_are_refused(capsys, workdir: Path) -> None:
    _, line = validate(capsys, workdir)
    assert line.endswith("is a directory, not a task file")
    _, line = validate(capsys, Path("/dev/null"))
    assert line == (
        "pilco: error: /dev/null: is a character device, not a regular file; "
        "give the path of a YAML task file"
    )
    with tempfile.TemporaryDirectory() as short:  # AF_UNIX paths are limited to ~100 bytes
        path = Path(short) / "sock"
        server = socket.socket(socket.AF_UNIX)
        try:
            server.bind(str(path))
            _, line = validate(capsys, path)
        finally:
            server.close()
        assert "is a socket, not a regular file" in line


def test_fifo_and_dev_zero_do_not_hang(tmp_path: Path) -> None:
    fifo = tmp_path / "task.yaml"
    os.mkfifo(fifo)
    link = tmp_path / "link.yaml"
    link.symlink_to(fifo)
    probe = "import sys; from pilco_cli.cli import main; sys.exit(main())"
    result = subprocess.run(
        [sys.executable, "-c", probe, "validate", str(fifo), "/dev/zero", str(link)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert result.returncode == EXIT_BAD_INPUT
    assert result.stderr.splitlines() == [
        f"pilco: error: {fifo}: is a FIFO (named pipe), not a regular file; give the path of "
        "a YAML task file",
        "pilco: error: /dev/zero: is a character device, not a regular file; give the path of "
        "a YAML task file",
        f"pilco: error: {link}: is a FIFO (named pipe), not a regular file; give the path of "
        "a YAML task file",
    ]
