"""Learning curves of one run: ``pilco evaluate --all-searches`` tests the policy of every search on
the same test rollouts and stores the curve with the last search's evaluation, in one commit.

The curve's entries are checked against independent evaluations of single searches
(``evaluate_run``, and a plain ``pilco evaluate`` of the last search, bit for bit); ``pilco check``
reports the curve and finds damage in it; a resume drops an evaluation whose curve is damaged and
keeps an intact one; ``pilco report`` draws it. One cheap trained run serves the module (a copy of
the session's run of the cheap cart-pole task of test_learn, conftest.py).
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_integrity import flip, storage_of
from test_record import make_run

from pilco_cli.check import inspect
from pilco_cli.cli import main
from pilco_cli.evaluate import JSON_KEYS, evaluate_run, json_curve, learning_curve
from pilco_cli.record import CURVE_ARRAYS, EvaluationRecord, LearningCurve
from pilco_cli.report import plot_learning_curve
from pilco_cli.store import RunDirectory

ROLLOUTS = 12
TEST_SEED = 7
CURVE_FIGURES = {  # the curve's arrays and the summary keys they come from
    "interaction_s": "interaction_time_s",
    "success_rate": "success_rate",
    "failure_rate": "failure_rate",
    "V_empirical": "V_empirical",
    "V_predicted": "V_predicted",
}


@pytest.fixture(scope="module")
def evaluated(cheap_trained_run, tmp_path_factory) -> tuple[Path, dict, str]:
    """(run directory, the --json output, stderr) of ``evaluate --all-searches`` on a copy of the
    session's cheap run of two searches (conftest.py)."""
    base = tmp_path_factory.mktemp("curve")
    shutil.copytree(cheap_trained_run[1], base / "run")
    out, err = io.StringIO(), io.StringIO()
    arguments = ["--all-searches", "--rollouts", str(ROLLOUTS), "--seed", str(TEST_SEED), "--json"]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        assert main(["evaluate", str(base / "run"), *arguments]) == 0
    (base / "run" / "run.lock").unlink()
    return base / "run", json.loads(out.getvalue()), err.getvalue()


def copy_run(source: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(source, tmp_path / "run"))


def entry(curve: LearningCurve, position: int) -> dict[str, float]:
    return {name: float(getattr(curve, name)[position]) for name in CURVE_FIGURES}


def figures(summary: dict) -> dict[str, float]:
    return {name: float(summary[key]) for name, key in CURVE_FIGURES.items()}


@pytest.mark.slow
def test_the_curve_has_every_search_and_its_last_entry_is_the_stored_evaluation(evaluated):
    run_path, printed, err = evaluated
    with RunDirectory.open(run_path) as run:
        curve, evaluation, experience = run.evaluation_curve(), run.evaluation(), run.experience()
    assert curve.search.tolist() == [0, 1] and curve.search.dtype == np.int64
    assert (curve.rollouts, curve.test_seed) == (ROLLOUTS, TEST_SEED)
    assert curve.interaction_s.tolist() == [experience.before(0), experience.before(1)]
    assert evaluation.summary["search"] == 1 and evaluation.summary["rollouts"] == ROLLOUTS
    assert evaluation.states.shape[0] == ROLLOUTS
    assert entry(curve, -1) == figures(evaluation.summary)  # the same numbers, every digit
    # --json: the summary as today, and the curve as lists
    assert set(printed) == {*JSON_KEYS, "curve"} and printed["search"] == 1
    assert printed["curve"] == json_curve(curve)
    assert set(printed["curve"]) == {*CURVE_ARRAYS, "rollouts", "test_seed"}
    assert printed["curve"]["search"] == [0, 1] and printed["curve"]["rollouts"] == ROLLOUTS
    # one progress line per search on stderr
    lines = err.splitlines()
    assert [line.split(":")[0] for line in lines] == ["search 0 (1 of 2)", "search 1 (2 of 2)"]
    assert all("success" in line and "failure" in line for line in lines)


@pytest.mark.slow
def test_each_entry_is_the_evaluation_of_its_search_and_plain_evaluate_drops_the_curve(
    evaluated, tmp_path, capsys
):
    run_path, _, _ = evaluated
    with RunDirectory.open(run_path) as run:
        curve, stored = run.evaluation_curve(), run.evaluation()
        for position, search in enumerate(curve.search.tolist()):
            alone = evaluate_run(run, rollouts=ROLLOUTS, seed=TEST_SEED, search=search)
            assert entry(curve, position) == figures(alone.summary), search
    # /evaluation/ is what a plain evaluation of the last search stores, bit for bit ...
    copy = copy_run(run_path, tmp_path)
    arguments = ["--rollouts", str(ROLLOUTS), "--seed", str(TEST_SEED), "--search", "1"]
    assert main(["evaluate", str(copy), *arguments]) == 0
    with RunDirectory.open(copy) as run:
        plain = run.evaluation()
        # ... and that plain evaluation dropped the curve, which belonged to the one it replaced
        assert run.evaluation_curve() is None and run.has_evaluation()
    assert plain.summary == stored.summary
    for name in EvaluationRecord._fields[:-1]:
        a, b = getattr(plain, name), getattr(stored, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    capsys.readouterr()
    assert main(["check", str(copy)]) == 0
    assert "  learning curve    none" in capsys.readouterr().out.splitlines()


@pytest.mark.slow
def test_check_reports_the_curve_and_finds_damage_in_it(evaluated, tmp_path, capsys):
    run_path, _, _ = evaluated
    assert main(["check", str(run_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "  evaluation        intact" in lines
    assert f"  learning curve    intact (searches 000-001, {ROLLOUTS} test rollouts each)" in lines

    copy = copy_run(run_path, tmp_path)
    offset, size = storage_of(copy, "evaluation/curve/success_rate")
    flip(copy, offset + size // 2)
    assert main(["check", str(copy)]) == 2
    out, err = capsys.readouterr()
    assert "  evaluation        intact" in out.splitlines()
    damaged = "  learning curve    damaged (success_rate fails its Fletcher-32 checksum)"
    assert damaged in out.splitlines()
    (line,) = err.splitlines()
    assert "run.h5: evaluation/curve is damaged" in line and "dropping the evaluation" in line
    assert main(["report", str(copy), "--out", str(tmp_path / "report")]) == 2
    assert "evaluation/curve (success_rate" in capsys.readouterr().err

    # an attribute changed without its checksum; a resume drops the evaluation with its curve
    shutil.copyfile(run_path / "run.h5", copy / "run.h5")
    with h5py.File(copy / "run.h5", "r+") as handle:
        handle["evaluation/curve"].attrs["test_seed"] = TEST_SEED + 1
    found = inspect(copy)
    assert [(part.path, part.problem) for part in found.damaged()] == [
        ("evaluation/curve", "does not match its checksum")
    ]
    assert not found.intact_steps().evaluation
    with RunDirectory.open(copy, write=True, drop_damaged=True) as run:
        assert not run.has_evaluation() and run.search_indices() == [0, 1]
    assert main(["check", str(copy)]) == 0


@pytest.mark.slow
def test_a_rebuild_keeps_an_intact_curve(evaluated, tmp_path):
    copy = copy_run(evaluated[0], tmp_path)
    with RunDirectory.open(copy) as run:
        before = run.evaluation_curve()
    with RunDirectory.open(copy, write=True) as run:
        run._rebuild(inspect(copy).intact_steps().paths())
        after = run.evaluation_curve()
    assert after is not None and all(
        np.array_equal(getattr(after, name), getattr(before, name), equal_nan=True)
        for name in LearningCurve._fields
    )


@pytest.mark.slow
def test_report_draws_the_learning_curve(evaluated, tmp_path):
    run_path, _, _ = evaluated
    out = tmp_path / "report"
    assert main(["report", str(run_path), "--out", str(out)]) == 0
    assert (out / "learning_curve.png").stat().st_size > 10_000
    summary = (out / "summary.md").read_text()
    assert "## Learning curve" in summary and "![learning curve](learning_curve.png)" in summary
    table = summary.split("## Learning curve")[1]
    assert table.count("\n| 0 | ") == 1 and table.count("\n| 1 | ") == 1


def test_all_searches_with_search_is_one_line_exit_2(tmp_path, capsys):
    code = main(["evaluate", str(tmp_path / "nothing"), "--all-searches", "--search", "0"])
    err = capsys.readouterr().err.splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("pilco: error: ") and "--all-searches" in err[0]


# ---- the record, without a trained run --------------------------------------------------------


def evaluation_record(search: int, rollouts: int = 3) -> EvaluationRecord:
    rng = np.random.default_rng(search)
    return EvaluationRecord(
        states=rng.normal(size=(rollouts, 4, 2)),
        actions=rng.normal(size=(rollouts, 3, 1)),
        distance=rng.uniform(size=(rollouts, 4)),
        cost=rng.uniform(size=(rollouts, 4)),
        aborted=np.zeros(rollouts, dtype=bool),
        predicted_cost_mean=rng.uniform(size=4),
        predicted_cost_var=rng.uniform(size=4),
        summary={"rollouts": rollouts, "search": search},
    )


def summaries_without_success_rate(count: int, rollouts: int = 3) -> list[dict]:
    return [
        {
            "search": search,
            "rollouts": rollouts,
            "interaction_time_s": 1.0 + 0.5 * search,
            "success_rate": None,  # a task without a success rate
            "failure_rate": 1.0 / (search + 1),
            "V_empirical": 10.0 - search,
            "V_predicted": 9.5 - search,
        }
        for search in range(count)
    ]


def test_a_curve_round_trips_with_the_documented_layout_and_one_commit(tmp_path):
    run = make_run(tmp_path)
    curve = learning_curve(summaries_without_success_rate(3), test_seed=5)
    assert np.all(np.isnan(curve.success_rate))
    run.write_evaluation(evaluation_record(2), curve)
    with h5py.File(run.path / "run.h5", "r") as handle:
        group = handle["evaluation/curve"]
        assert sorted(group) == sorted(CURVE_ARRAYS)
        assert all(group[name].shape == (3,) and group[name].fletcher32 for name in group)
        assert group["search"].dtype == np.int64 and group["failure_rate"].dtype == np.float64
        assert dict(group.attrs) | {"checksum": None} == {
            "rollouts": 3,
            "test_seed": 5,
            "complete": True,
            "checksum": None,
        }
    stored = run.evaluation_curve()
    for name in LearningCurve._fields:
        assert np.array_equal(getattr(stored, name), getattr(curve, name), equal_nan=True), name
    assert run.evaluation().summary == {"rollouts": 3, "search": 2}
    assert json_curve(stored)["success_rate"] == [None, None, None]
    assert json_curve(stored)["V_predicted"] == [9.5, 8.5, 7.5]
    # a curve that belongs to another evaluation is refused, and nothing is written
    before = (run.path / "run.h5").read_bytes()
    with pytest.raises(ValueError, match="ends at search 2, the evaluation tested search 1"):
        run.write_evaluation(evaluation_record(1), curve)
    with pytest.raises(ValueError, match="3 test rollouts per search, the evaluation 4"):
        run.write_evaluation(evaluation_record(2, rollouts=4), curve)
    assert (run.path / "run.h5").read_bytes() == before
    # an evaluation written without a curve replaces the evaluation and drops the curve
    run.write_evaluation(evaluation_record(2))
    assert run.evaluation_curve() is None and run.has_evaluation()
    assert inspect(run.path).curve is None and not inspect(run.path).damaged()
    run.close()


def test_a_curve_whose_parts_do_not_fit_is_refused() -> None:
    curve = learning_curve(summaries_without_success_rate(2), test_seed=0)
    with pytest.raises(ValueError, match="1-d arrays of one length"):
        curve._replace(V_empirical=np.zeros(3)).checked()
    with pytest.raises(ValueError, match="must increase from 0"):
        curve._replace(search=np.array([1, 0])).checked()
    with pytest.raises(ValueError, match="lacks V_predicted, test_seed"):
        datasets = curve.datasets()
        del datasets["V_predicted"]
        LearningCurve.from_stored(datasets, {"rollouts": 3})


def test_the_learning_curve_figure_is_drawn_without_a_success_rate(tmp_path):
    curve = learning_curve(summaries_without_success_rate(4), test_seed=0)
    plot_learning_curve(curve, learned_after_s=2.0, path=tmp_path / "curve.png")
    plot_learning_curve(curve, learned_after_s=None, path=tmp_path / "unlearned.png")
    assert (tmp_path / "curve.png").stat().st_size > 10_000
    assert (tmp_path / "unlearned.png").stat().st_size > 10_000


def test_the_curve_table_fits_80_columns_unbroken() -> None:
    from rich.console import Console

    from pilco_cli.progress import curve_table

    summaries = summaries_without_success_rate(40)
    for summary in summaries:
        summary.update(interaction_time_s=192.2, V_empirical=123.456, success_rate=0.977)
    console = Console(file=io.StringIO(), width=80, color_system=None)
    console.print(curve_table(learning_curve(summaries, test_seed=0)))
    text = console.file.getvalue()
    assert max(len(line) for line in text.splitlines()) <= 80 and "…" not in text
    row = next(line for line in text.splitlines() if "│     39 │" in line)
    assert row.replace("│", " ").split() == "39 192.2 97.7 % 2.5 % 123.456 -29.500".split()
