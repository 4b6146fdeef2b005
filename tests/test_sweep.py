"""``pilco sweep`` and the sweep report, on a cheap cart-pole task and a local 2-CPU Ray cluster.

The sweep of the module fixture has 2 seeds x 3 variants, one of which is not a valid task: its
runs are reported as failed while the other four complete. The tests check the manifest and the
statistics against the run files, that a sweep run is bit for bit the run ``pilco train --seed S``
and ``pilco evaluate --all-searches`` give on one CPU, that Ctrl-C stops with exit 130 and that a
sweep whose driver was killed resumes, with the same command, to the same result.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from benchmark_script import benchmark_script
from hypothesis import given
from hypothesis import strategies as st

from pilco_cli.cli import main
from pilco_cli.errors import PilcoUserError
from pilco_cli.spec import dump_task, load_task
from pilco_cli.store import RunDirectory
from pilco_cli.sweep.manifest import COMPLETE, FAILED, Manifest, read_manifest
from pilco_cli.sweep.plan import parse_grid, parse_seeds, resolve_variants, variant_name
from pilco_cli.sweep.summary import (
    statistics,
    step_curves,
    success_mark_after,
    training_seconds,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_learn import _cheap_task, _learning_content  # noqa: E402

GRID = "optimizer.policy_iterations=2,3,-1"
GOOD = ("optimizer.policy_iterations=2", "optimizer.policy_iterations=3")
BAD = "optimizer.policy_iterations=-1"


def _cheapest_task(path: Path) -> Path:
    """Two policy searches of a linear policy over 3 steps: each run costs mostly compilation."""
    return _cheap_task(
        path,
        searches=2,
        horizon={"initial": 0.3, "max": 0.3},
        policy={"kind": "linear"},
        random_rollouts={"count": 1, "duration": 0.3},
        optimizer={"gp_iterations": 5, "policy_iterations": 2, "policy_restarts": 0},
    )


# ---- plans: seeds, settings, variants (no Ray) -------------------------------------------------


def test_seed_lists_and_ranges() -> None:
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("5, 0-2,1") == [5, 0, 1, 2]
    assert parse_seeds("7") == [7]


@pytest.mark.parametrize("text", ["", "a", "3-1", "1-", "-1", "0-99999", "1.5"])
def test_bad_seeds_are_one_line(text: str) -> None:
    with pytest.raises(PilcoUserError) as error:
        parse_seeds(text)
    assert error.value.where == "--seeds"
    assert "\n" not in error.value.one_line()


@given(st.lists(st.integers(0, 10**6), min_size=1, max_size=20))
def test_seed_lists_round_trip(seeds: list[int]) -> None:
    unique = list(dict.fromkeys(seeds))
    assert parse_seeds(",".join(map(str, seeds))) == unique


def test_grid_values_split_outside_brackets_and_name_variants() -> None:
    grid = parse_grid(["cost.target=[0, 0, 0, 3.14],[1, 0, 0, 3.14]", "policy.basis_functions=5"])
    assert grid == {
        "cost.target": [[0, 0, 0, 3.14], [1, 0, 0, 3.14]],
        "policy.basis_functions": [5],
    }
    assert variant_name({"optimizer.policy_iterations": 4}) == "optimizer.policy_iterations=4"
    assert "/" not in variant_name({"name": "a/b"})


def test_invalid_variant_is_kept_with_its_error_and_unknown_paths_refused(tmp_path: Path) -> None:
    task = load_task(_cheap_task(tmp_path / "task.yaml"))
    variants = resolve_variants(task, {}, parse_grid([GRID]), "task.yaml")
    assert [v.name for v in variants] == [*GOOD, BAD]
    assert [v.error is None for v in variants] == [True, True, False]
    assert "policy_iterations" in variants[2].error
    with pytest.raises(PilcoUserError, match="names no setting"):
        resolve_variants(task, {"optimizer.no_such_setting": 1}, {}, "task.yaml")
    with pytest.raises(PilcoUserError, match="--seeds"):
        resolve_variants(task, {}, parse_grid(["seed=1,2"]), "task.yaml")


def test_statistics_and_step_curves() -> None:
    values = [0.2, 0.9, 0.5, None]
    stats = statistics(values)
    assert stats["median"] == pytest.approx(np.median([0.2, 0.9, 0.5, np.inf]))
    assert stats["min"] == 0.2 and stats["max"] == "never" and stats["n"] == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        never = statistics([None, None, 3.0])
    assert never["median"] == never["q75"] == never["max"] == "never" and never["min"] == 3.0
    table = step_curves(
        [(np.array([1.0, 3.0]), np.array([0.1, 0.7])), (np.array([2.0]), np.array([0.5]))],
        np.array([0.5, 1.0, 2.0, 3.0, 9.0]),
    )
    np.testing.assert_array_equal(table[0], [np.nan, 0.1, 0.1, 0.7, 0.7])
    np.testing.assert_array_equal(table[1], [np.nan, np.nan, 0.5, 0.5, 0.5])


def test_without_ray_the_sweep_is_one_line_exit_2(tmp_path: Path, capsys, monkeypatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a)
    )
    task = _cheap_task(tmp_path / "task.yaml")
    assert main(["sweep", str(task), "--seeds", "0", "--out", str(tmp_path / "x")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "pip install -e '.[sweep]'" in error
    assert not (tmp_path / "x").exists()


def test_every_variant_invalid_is_bad_input(tmp_path: Path, capsys) -> None:
    task = _cheap_task(tmp_path / "task.yaml")
    code = main(["sweep", str(task), "--grid", "policy.basis_functions=-1,0", "--out", "x"])
    assert code == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "x").exists()


CLAIMS = """
import json, os, sys
from pathlib import Path
from pilco_cli.sweep.worker import claim_cpus
available = sorted(os.sched_getaffinity(0))
claims = []
for _ in range(2 * len(available) + 1):
    claims.append(claim_cpus(1, Path(sys.argv[1])))
    os.sched_setaffinity(0, available)
print(json.dumps([available, claims]))
"""


def test_runs_beyond_the_cpus_share_them_evenly(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-c", CLAIMS, str(tmp_path)],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    available, claims = json.loads(out)
    expected = [[cpu] for cpu in available] * 2 + [[available[0]]]
    assert claims == expected


# ---- a real sweep on a local Ray cluster -------------------------------------------------------


def _sweep_arguments(task: Path, out: Path, seeds: str = "0-1", grid: str = GRID) -> list[str]:
    return ["sweep", str(task), "--seeds", seeds, "--grid", grid, "--out", str(out)]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    import ray

    base = tmp_path_factory.mktemp("sweep")
    task = _cheapest_task(base / "task.yaml")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        code = main(_sweep_arguments(task, base / "sweep"))
        yield base, task, code
    finally:
        ray.shutdown()


@pytest.mark.slow
def test_sweep_completes_the_valid_runs_and_reports_the_failed_variant(swept) -> None:
    base, _, code = swept
    assert code == 1  # a run failed
    manifest = read_manifest(base / "sweep")
    states = {(e.variant, e.seed): e.state for e in manifest.runs}
    assert states == {
        **{(v, s): COMPLETE for v in GOOD for s in (0, 1)},
        **{(BAD, s): FAILED for s in (0, 1)},
    }
    for entry in manifest.runs:
        if entry.state == FAILED:
            assert "policy_iterations" in entry.error
            continue
        with RunDirectory.open(base / "sweep" / entry.directory) as run:
            assert run.attributes()["seed"] == entry.seed
            assert run.attributes()["cpus"] == 1
            assert entry.result["summary"] == pytest.approx(run.evaluation().summary)
            assert len(run.evaluation_curve().search) == 2


@pytest.mark.slow
def test_equal_budget_reads_each_runs_curve_at_its_training_times(
    swept, capsys, monkeypatch
) -> None:
    """benchmarks/equal_budget.py: with an ample budget a run's success is its last search's on
    its curve; with none, no search fits; in between, the last search whose recorded training
    time fits."""
    from pilco_cli.sweep.summary import training_seconds

    base, _, _ = swept
    equal_budget = benchmark_script("equal_budget")

    monkeypatch.setattr(
        sys, "argv", ["equal_budget.py", str(base / "sweep"), "--budget", "1e9", "0", "--json"]
    )
    equal_budget.main()
    report = json.loads(capsys.readouterr().out)
    assert report["budgets_s"] == [1e9, 0.0]
    assert len(report["runs"]) == 2 * len(GOOD)
    for row in report["runs"]:
        with RunDirectory.open(base / "sweep" / row["variant"] / f"seed-{row['seed']}") as run:
            curve = run.evaluation_curve()
            training = training_seconds(run.search_summaries())
        assert row["success_within"] == [float(curve.success_rate[-1]), None]
        first = training[int(curve.search[0])]
        assert equal_budget.success_within(curve, [first, first + 1], first) == float(
            curve.success_rate[0]
        )
        assert row["total_training_s"] == pytest.approx(training[int(curve.search[-1])])


@pytest.mark.slow
def test_sweep_report_statistics_are_those_of_the_run_files(swept, capsys) -> None:
    base, _, _ = swept
    assert main(["report", str(base / "sweep")]) == 0
    report = base / "sweep" / "report"
    assert {p.name for p in report.iterdir()} >= {
        "summary.md",
        "summary.json",
        "learning_curves.png",
    }
    data = json.loads((report / "summary.json").read_text())
    for variant in GOOD:
        summaries = []
        for seed in (0, 1):
            with RunDirectory.open(base / "sweep" / variant / f"seed-{seed}") as run:
                summaries.append(run.evaluation().summary)
        for key in ("success_rate", "failure_rate", "interaction_time_s", "V_empirical"):
            values = [s[key] for s in summaries]
            stats = data["variants"][variant][key]
            assert stats["median"] == pytest.approx(np.median(values))
            assert stats["q25"] == pytest.approx(np.quantile(values, 0.25))
            assert stats["min"] == pytest.approx(min(values))
        marks, training_marks = [], []
        for seed in (0, 1):
            with RunDirectory.open(base / "sweep" / variant / f"seed-{seed}") as run:
                curve = run.evaluation_curve()
                marks.append(success_mark_after(curve))
                # independently: the stage times of the searches up to the first 95 % policy
                reached = [
                    k
                    for k, rate in zip(curve.search, curve.success_rate, strict=True)
                    if rate >= 0.95
                ]
                training_marks.append(
                    None
                    if not reached
                    else sum(
                        s.gp_fit_seconds + s.policy_search_seconds + s.prediction_seconds
                        for s in run.search_summaries()
                        if s.search <= reached[0]
                    )
                )
        for key, values in (
            ("success_mark_after_s", marks),
            ("success_mark_training_s", training_marks),
        ):
            stats = data["variants"][variant][key]
            assert stats["n"] == 2 and stats["max"] == (
                "never" if None in values else pytest.approx(max(values))
            )
    assert data["reproduces"] == "3.2"
    assert "Table 3.2" in (report / "summary.md").read_text()
    assert [r["state"] for r in data["incomplete"]] == [FAILED, FAILED]


def test_95_percent_success_after_is_the_first_curve_entry_that_reaches_it() -> None:
    from pilco_cli.record import LearningCurve

    def curve(rates: list[float]) -> LearningCurve:
        k = len(rates)
        interaction = np.arange(1.0, k + 1.0) * 2.5
        figures = np.zeros(k)
        return LearningCurve(
            np.arange(k), interaction, np.array(rates), figures, figures, figures, 10, 0
        )

    assert success_mark_after(curve([0.1, 0.96, 0.9, 0.99])) == 5.0  # the first, not the last
    assert success_mark_after(curve([0.1, 0.949, 0.95])) == 7.5  # at least 95 %
    assert success_mark_after(curve([0.5, 0.9])) is None
    assert success_mark_after(curve([np.nan, np.nan])) is None  # a task without success rate
    assert success_mark_after(None) is None
    # read off another axis per entry (the training time): the same entry's value
    training = np.array([10.0, 30.0, 35.0, 80.0])
    assert success_mark_after(curve([0.1, 0.96, 0.9, 0.99]), along=training) == 30.0
    assert success_mark_after(curve([0.1, 0.5, 0.9, 0.99]), along=training) == 80.0
    assert success_mark_after(curve([0.1, 0.5, 0.9, 0.9]), along=training) is None


def test_training_seconds_sum_the_stages_of_every_search_up_to_each() -> None:
    from types import SimpleNamespace

    def summary(search: int, fit: float, policy: float, prediction: float):
        return SimpleNamespace(
            search=search,
            gp_fit_seconds=fit,
            policy_search_seconds=policy,
            prediction_seconds=prediction,
        )

    spent = training_seconds([summary(1, 2.0, 10.0, 0.5), summary(0, 1.0, 5.0, 0.25)])
    assert spent == {0: 6.25, 1: 18.75}  # in search order, whatever the order given
    assert training_seconds([]) == {}


def test_a_manifest_of_an_earlier_version_describes_the_same_sweep() -> None:
    """A task dumped before a setting existed (here: without model.predictive_variance,
    model.added_variance, optimizer.start_spread_from and stopping, which take their defaults) is
    the same task; another value is not."""
    tasks = Path(__file__).resolve().parent.parent / "tasks"
    task = load_task(tasks / "cartpole-report-settings.yaml")
    text = dump_task(task)
    older = yaml.safe_load(text)
    for key in ("predictive_variance", "added_variance"):
        del older["model"][key]
    del older["optimizer"]["start_spread_from"]
    del older["stopping"]

    def manifest(task_yaml: str) -> Manifest:
        return Manifest("cartpole", "tasks/cartpole.yaml", task_yaml, {}, {}, 1, None, [])

    assert manifest(text).same_sweep_as(manifest(yaml.safe_dump(older))) == []
    older["cost"]["width"] = 0.3
    assert manifest(text).same_sweep_as(manifest(yaml.safe_dump(older))) == ["task_yaml"]
    assert manifest(text).same_sweep_as(manifest("name: [")) == ["task_yaml"]


@pytest.mark.slow
def test_complete_sweep_rerun_skips_its_runs(swept, capsys) -> None:
    base, task, _ = swept
    began = time.perf_counter()
    assert main(_sweep_arguments(task, base / "sweep")) == 1
    assert time.perf_counter() - began < 10
    assert "4 of 6 runs complete" in capsys.readouterr().out
    other = _sweep_arguments(task, base / "sweep", grid="optimizer.policy_iterations=4")
    assert main(other) == 2
    assert "another sweep" in capsys.readouterr().err


# Pins itself to one CPU, then becomes the command line (no preexec_fn: this process runs JAX).
ON_ONE_CPU = (
    "import os, sys; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}); "
    "os.execv(sys.executable, [sys.executable, '-m', 'pilco_cli.cli', *sys.argv[1:]])"
)


@pytest.mark.slow
def test_sweep_run_is_the_run_of_pilco_train_and_evaluate(swept) -> None:
    base, task, _ = swept
    data = yaml.safe_load(task.read_text())
    data["optimizer"]["policy_iterations"] = 3
    variant_task = base / "variant.yaml"
    variant_task.write_text(yaml.safe_dump(data, sort_keys=False))
    alone = base / "alone"
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    for arguments in (
        ["train", str(variant_task), "--seed", "1", "--run-dir", str(alone)],
        ["evaluate", str(alone), "--all-searches"],
    ):
        subprocess.run(
            [sys.executable, "-c", ON_ONE_CPU, *arguments],
            check=True,
            env=environment,
            capture_output=True,
        )
    swept_run = base / "sweep" / GOOD[1] / "seed-1"
    ours, theirs = _learning_content(swept_run), _learning_content(alone)
    assert ours.keys() == theirs.keys()
    for key in ours:
        np.testing.assert_array_equal(ours[key], theirs[key], err_msg=key)
    with RunDirectory.open(swept_run) as a, RunDirectory.open(alone) as b:
        assert a.evaluation().summary == b.evaluation().summary
        np.testing.assert_array_equal(
            a.evaluation_curve().V_empirical, b.evaluation_curve().V_empirical
        )
        assert a.task_yaml() == b.task_yaml()


def _start_driver(arguments: list[str], log: Path) -> subprocess.Popen:
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    handle = open(log, "w")
    return subprocess.Popen(
        [sys.executable, "-m", "pilco_cli.cli", *arguments],
        env=environment,
        stdout=handle,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _wait_for_search(sweep: Path, done: int, limit_s: float = 240.0) -> None:
    began = time.time()
    while time.time() - began < limit_s:
        for path in (sweep / "status").glob("*.json"):
            try:
                if json.loads(path.read_text()).get("done", 0) >= done:
                    return
            except ValueError:
                pass
        time.sleep(0.5)
    raise AssertionError("the sweep made no progress")


@pytest.mark.slow
def test_ctrl_c_then_sigkill_of_the_driver_then_the_same_command_resumes(swept, tmp_path) -> None:
    base, task, _ = swept
    out = tmp_path / "again"
    arguments = _sweep_arguments(task, out, seeds="0", grid="optimizer.policy_iterations=2")
    driver = _start_driver(arguments, tmp_path / "first.log")
    _wait_for_search(out, 0)
    time.sleep(2)
    os.killpg(driver.pid, signal.SIGINT)  # Ctrl-C reaches the whole foreground group
    assert driver.wait(timeout=240) == 130
    log = (tmp_path / "first.log").read_text()
    assert "continue with the same command" in log and "Traceback" not in log
    assert read_manifest(out).runs[0].state == "interrupted"

    shutil.rmtree(out / "status")
    driver = _start_driver(arguments, tmp_path / "second.log")
    _wait_for_search(out, 1)
    os.killpg(driver.pid, signal.SIGKILL)
    driver.wait(timeout=60)
    time.sleep(1)
    killed = json.loads(next((out / "status").glob("*.json")).read_text())
    wall_before = read_manifest(out).wall_s

    assert main(arguments) == 0
    manifest = read_manifest(out)
    assert manifest.runs[0].result["train_wall_s"] >= killed["training_s"] > 0
    assert manifest.wall_s > wall_before > 0
    resumed = out / GOOD[0] / "seed-0"
    uninterrupted = base / "sweep" / GOOD[0] / "seed-0"
    ours, theirs = _learning_content(resumed), _learning_content(uninterrupted)
    assert ours.keys() == theirs.keys()
    for key in ours:
        np.testing.assert_array_equal(ours[key], theirs[key], err_msg=key)
    with RunDirectory.open(resumed) as a, RunDirectory.open(uninterrupted) as b:
        assert a.evaluation().summary == b.evaluation().summary


def test_runs_are_submitted_seed_by_seed() -> None:
    """A sweep stopped early has run every variant on its first seeds, not one variant on all."""
    from pilco_cli.sweep.execute import submission_order
    from pilco_cli.sweep.manifest import RunEntry

    planned = [RunEntry(v, s, f"{v}/seed-{s}") for v in ("a", "b") for s in (3, 0, 7)]
    order = [(e.variant, e.seed) for e in submission_order(planned)]
    assert order == [("a", 3), ("b", 3), ("a", 0), ("b", 0), ("a", 7), ("b", 7)]
