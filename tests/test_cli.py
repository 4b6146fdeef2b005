"""The ``pilco`` command line: validate, errors as one stderr line with exit code 2, fast help."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from pilco_cli import __version__
from pilco_cli.cli import EXIT_BAD_INPUT, main
from pilco_cli.spec import dump_task, load_task

ROOT = Path(__file__).resolve().parent.parent
TASK_FILES = sorted(str(path) for path in (ROOT / "tasks").glob("*.yaml"))
ENTRY_POINT = "import sys; from pilco_cli.cli import main; sys.exit(main())"  # as the script


def run_cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_validate_all_shipped_tasks(capsys) -> None:
    code, out, err = run_cli(capsys, "validate", *TASK_FILES)
    assert (code, err) == (0, "")
    for path in TASK_FILES:
        assert f"valid task '{Path(path).stem}'" in out
    assert "(63 steps)" in out and "kg m^2" in out


def test_validate_json_is_the_resolved_task(capsys) -> None:
    code, out, err = run_cli(capsys, "validate", "--json", *TASK_FILES)
    assert (code, err) == (0, "")
    resolved = json.loads(out)
    assert sorted(resolved) == TASK_FILES
    for path, data in resolved.items():
        assert data == yaml.safe_load(dump_task(load_task(path)))


def write(tmp_path: Path, name: str, change) -> str:
    data = yaml.safe_load((ROOT / "tasks" / "cartpole.yaml").read_text())
    change(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


BAD_CASES = [
    ("negative-width", lambda d: d["cost"].update(width=-1.0), "cost.width"),
    ("zero-dt", lambda d: d.update(dt=0.0), "dt"),
    ("typo", lambda d: d["horizon"].update(intial=2.5), "horizon.intial"),
    ("wrong-type", lambda d: d.update(policy_searches="twelve"), "policy_searches"),
    ("short-mean", lambda d: d["initial_state"].update(mean=[0.0]), "initial_state.mean"),
    (
        "bad-sigma",
        lambda d: d["initial_state"].update(covariance={"full": [[1, 2], [2, 1]]}),
        "initial_state.covariance.full",
    ),
    ("noise-length", lambda d: d.update(measurement_noise=[0.0]), "measurement_noise"),
    ("horizon", lambda d: d["horizon"].update(max=1.0), "horizon.max"),
    ("kind", lambda d: d["system"].update(kind="segway"), "system.kind"),
]


@pytest.mark.parametrize(
    ("change", "field"), [case[1:] for case in BAD_CASES], ids=[case[0] for case in BAD_CASES]
)
def test_bad_task_is_one_line_exit_2(capsys, tmp_path: Path, change, field: str) -> None:
    path = write(tmp_path, "bad.yaml", change)
    code, out, err = run_cli(capsys, "validate", path)
    assert code == EXIT_BAD_INPUT
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"pilco: error: {path}: {field}"), lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("text", "where"),
    [("name: [\n", ":2:1: YAML syntax error"), ("", ": the task file is empty")],
)
def test_bad_yaml_is_one_line_exit_2(capsys, tmp_path: Path, text: str, where: str) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    code, _, err = run_cli(capsys, "validate", str(path))
    assert code == EXIT_BAD_INPUT
    assert err.splitlines() == [err.strip()] and f"{path}{where}" in err


def test_each_bad_file_is_reported_and_good_ones_still_printed(capsys, tmp_path: Path) -> None:
    bad = write(tmp_path, "bad.yaml", lambda d: d.update(dt=-1.0))
    missing = str(tmp_path / "missing.yaml")
    code, out, err = run_cli(capsys, "validate", TASK_FILES[0], bad, missing)
    assert code == EXIT_BAD_INPUT
    assert f"valid task '{Path(TASK_FILES[0]).stem}'" in out
    lines = err.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"pilco: error: {bad}: dt:")
    assert lines[1] == f"pilco: error: {missing}: task file not found; check the path"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["validate"], "Missing argument"),
        (["validate", "--jsn", "x.yaml"], "No such option: --jsn"),
        (["frobnicate"], "No such command 'frobnicate'"),
    ],
)
def test_usage_errors_are_one_line_exit_2(capsys, args: list[str], message: str) -> None:
    code, out, err = run_cli(capsys, *args)
    assert code == EXIT_BAD_INPUT and out == ""
    assert len(err.splitlines()) == 1 and message in err and "--help" in err


def test_help_and_version(capsys) -> None:
    code, out, _ = run_cli(capsys, "--version")
    assert (code, out) == (0, f"pilco {__version__}\n")
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0 and "validate" in out
    code, out, _ = run_cli(capsys)  # no arguments: the help
    assert code == 0 and "validate" in out


def test_entry_point_is_fast_and_imports_nothing_heavy() -> None:
    probe = (
        "import sys, io, contextlib; from pilco_cli.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()): code = main(['--help'])\n"
        "heavy = [m for m in ('jax', 'h5py', 'matplotlib', 'scipy', 'pydantic_core', "
        "'pilco_cli.spec') if m in sys.modules]\n"
        "print(code, heavy)"
    )
    started = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    elapsed = time.perf_counter() - started
    assert result.stdout.strip() == "0 []", result.stderr
    assert elapsed < 5.0  # about 0.1 s on an idle machine; heavy imports are checked above


def test_real_process_bad_input_has_no_traceback(tmp_path: Path) -> None:
    path = write(tmp_path, "bad.yaml", lambda d: d["cost"].update(width="narrow"))
    result = subprocess.run(
        [sys.executable, "-c", ENTRY_POINT, "validate", path],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert result.returncode == EXIT_BAD_INPUT
    assert result.stdout == ""
    assert result.stderr.splitlines() == [
        f"pilco: error: {path}: cost.width: must be a number, got 'narrow'"
    ]
