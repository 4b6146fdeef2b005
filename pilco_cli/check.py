"""Checking a run directory without changing it: which parts of ``run.h5`` are intact, whether
``task.yaml`` is the task the run was made with, and the intact steps a resume can continue from.

:func:`inspect` reads the whole file (so that HDF5 verifies every Fletcher-32 sum) and verifies
every group's checksum (:mod:`pilco_cli.integrity`); it takes no lock and removes nothing, so
``pilco check`` leaves the directory exactly as it was. A layout 1 file has no checksums: it is
read the same way, and whatever can be read counts as intact but unverified.

The steps of a run happen in this order (:mod:`pilco_cli.learn.loop`): the J random rollouts, then
for each search j the search (``/searches/j``) and its trial (``/rollouts/J+j``). A search learns
from every rollout before it, so the intact steps (:meth:`RunCheck.intact_steps`) end before the
first damaged or missing one: a damaged rollout drops the searches that learned from it, a damaged
search drops itself, the searches after it and their trials. J is read off an intact trial (its
index less its search); when no trial is intact, a damaged rollout may be a random one, and every
search is dropped. The evaluation's learning curve (``/evaluation/curve``) is checked as a part of
its own; a resume keeps the evaluation only with an intact curve (or none).
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import h5py

from pilco_cli.durable import DAMAGED_SUFFIX, RUN_FILE, TASK_FILE
from pilco_cli.errors import PilcoUserError
from pilco_cli.h5tree import attributes_of, is_incomplete, read_tree
from pilco_cli.integrity import CHECKSUM, check_storage, describe, verify_group
from pilco_cli.record import (
    AMENDMENTS,
    CURVE,
    EVALUATION,
    EVALUATION_CURVE,
    FINGERPRINT,
    LAYOUT_VERSION,
    ROLLOUTS,
    ROOT_ATTRIBUTES,
    SEARCHES,
    UNVERIFIED_LAYOUT,
    LearningCurve,
    group_name,
    member_path,
    task_fingerprint,
)

CONTAINERS = (ROLLOUTS, SEARCHES, AMENDMENTS)
NOT_A_RUN_FIX = "give the directory of a run made by `pilco train`"
RESTORE = f"restore {RUN_FILE} from a copy"
UNVERIFIED = (
    "no checksums: contents unverified (opening the run to write, e.g. with `pilco train "
    "--resume` or `pilco evaluate`, rebuilds it as layout_version 2)"
)
_TASK_FIX = (
    f"put back the {TASK_FILE} the run was made with, or start a new run from this task with "
    "`pilco train TASK.yaml`"
)


class Part(NamedTuple):
    """One record group (``rollouts/002``) and what is wrong with it (None: intact)."""

    path: str
    problem: str | None


class IntactSteps(NamedTuple):
    """What a resume keeps: the first ``rollouts`` rollouts and ``searches`` searches, the named
    amendments, the evaluation or not; ``dropped`` says what goes, in words."""

    rollouts: int
    searches: int
    amendments: tuple[str, ...]
    evaluation: bool
    dropped: str

    def paths(self) -> list[str]:
        """The record groups kept."""
        paths = [member_path(ROLLOUTS, index) for index in range(self.rollouts)]
        paths += [member_path(SEARCHES, index) for index in range(self.searches)]
        return paths + list(self.amendments) + [EVALUATION] * self.evaluation


@dataclass
class RunCheck:
    """What :func:`inspect` found in the run directory ``path``."""

    path: Path
    layout: int | None = None
    fatal: PilcoUserError | None = None  # nothing in run.h5 can be trusted (unreadable, ...)
    attributes: dict[str, Any] = field(default_factory=dict)
    fingerprint: str | None = None  # a problem with task.yaml; None: it matches (or layout 1)
    pending_task: str | None = None  # the text an interrupted amendment was writing to task.yaml
    lists: dict[str, str] = field(default_factory=dict)  # container -> its list's problem
    storage: list[Part] = field(default_factory=list)  # HDF5 bookkeeping damaged, values intact
    records: dict[str, list[Part]] = field(default_factory=dict)  # container -> its records
    evaluation: Part | None = None
    curve: Part | None = None  # the evaluation's learning curve, if it has one
    curve_searches: str = ""  # an intact curve's searches and test rollouts, in words
    rollouts: dict[int, int] = field(default_factory=dict)  # intact rollout -> its policy_search
    evaluated_search: int | None = None

    @property
    def verified(self) -> bool:
        return self.layout == LAYOUT_VERSION

    def parts(self) -> list[Part]:
        """Every record group found, in the order of :func:`inspect`."""
        parts = [part for name in CONTAINERS for part in self.records.get(name, [])]
        return parts + [part for part in (self.evaluation, self.curve) if part is not None]

    def damaged(self) -> list[Part]:
        """Every part with a problem: damaged lists of records, bookkeeping, then records."""
        lists = [Part(f"the list of {name}", problem) for name, problem in self.lists.items()]
        return lists + self.storage + [part for part in self.parts() if part.problem]

    def intact(self) -> str:
        """The intact parts in words: ``root attributes, rollouts 000-002, searches 000``."""
        words = ["root attributes"] + (["task fingerprint"] if self.verified else [])
        for name in CONTAINERS:
            good = _names(self.records.get(name, []), intact=True)
            words += [f"{name} {_ranges(good)}"] if good else []
        if self.evaluation is not None and not self.evaluation.problem:
            words.append(EVALUATION)
        if self.curve is not None and not self.curve.problem:
            words.append("learning curve")
        return ", ".join(words)

    def problems(self) -> list[PilcoUserError]:
        """One user error per problem (what, where, how to fix it)."""
        if self.fatal:
            return [self.fatal]
        where, fix = str(self.path), self._resume_fix()
        errors = [PilcoUserError(self.fingerprint, where, _TASK_FIX)] if self.fingerprint else []
        for part in self.damaged():
            what = f"{RUN_FILE}: {part.path} is damaged ({part.problem})"
            errors.append(PilcoUserError(what, where, fix))
        return errors

    def refusal(self) -> PilcoUserError:
        """The one line that refuses to open a run with these problems."""
        if self.fatal or not self.damaged():
            return self.problems()[0]
        shown = [f"{part.path} ({part.problem})" for part in self.damaged()]
        more = f" and {len(shown) - 3} more" if len(shown) > 3 else ""
        what = f"{RUN_FILE} is damaged: {', '.join(shown[:3])}{more}; intact: {self.intact()}"
        if self.fingerprint:
            return PilcoUserError(f"{what}; {self.fingerprint}", str(self.path), _TASK_FIX)
        return PilcoUserError(what, str(self.path), self._resume_fix())

    def lines(self) -> list[str]:
        """The report of ``pilco check``: one line per part of the run."""
        if self.fatal:
            return [f"{self.path}: {RUN_FILE} cannot be trusted", "  root attributes   damaged"]
        state = "checksums verified" if self.verified else UNVERIFIED
        fingerprint = "matches task.yaml" if self.verified else "not recorded (layout 1)"
        if self.pending_task is not None:
            fingerprint = "an amendment stopped before task.yaml was replaced (opening ends it)"
        problem = self.evaluation and self.evaluation.problem
        evaluation = f"damaged ({problem})" if problem else "intact" if self.evaluation else "none"
        problem = self.curve and self.curve.problem
        curve = f"intact ({self.curve_searches})" if self.curve else "none"
        curve = f"damaged ({problem})" if problem else curve
        rows = [
            f"{self.path}: layout_version {self.layout}, {state}",
            "  root attributes   intact",
            f"  task fingerprint  {'differs' if self.fingerprint else fingerprint}",
        ]
        for name in CONTAINERS:
            parts = self.records.get(name, [])
            good, bad = _names(parts, intact=True), _names(parts, intact=False)
            text = f"{len(good)} intact" + (f" ({_ranges(good)})" if good else "")
            text += f", damaged: {_ranges(bad)}" if bad else ""
            text += f", the list is damaged ({self.lists[name]})" if name in self.lists else ""
            rows.append(f"  {name:<17} {text if parts or name in self.lists else 'none'}")
            if name == SEARCHES:
                rows += [f"  {EVALUATION:<17} {evaluation}", f"  {'learning curve':<17} {curve}"]
        if self.storage:
            damaged = ", ".join(part.path for part in self.storage)
            rows.append(f"  HDF5 bookkeeping  damaged in {damaged} (values intact)")
        return rows

    def intact_steps(self) -> IntactSteps | None:
        """The steps a resume keeps (module docstring); None if nothing can be trusted."""
        if self.fatal or self.fingerprint:
            return None
        counts = {name: len(self.records.get(name, [])) for name in CONTAINERS}
        r, s = (_first_bad(self.records.get(name, [])) for name in (ROLLOUTS, SEARCHES))
        starts = {index - search for index, search in self.rollouts.items() if search >= 0}
        if len(starts) == 1:
            (random,) = starts
            rollouts, searches = min(r, random + s), min(s, r - random + 1)
        else:  # no intact trial tells J (or the trials disagree): the random rollouts only
            rollouts = min(r, min(starts, default=r))
            whole = not starts and ROLLOUTS not in self.lists and rollouts == counts[ROLLOUTS]
            searches = min(s, 1) if whole else 0
        amendments = tuple(p.path for p in self.records.get(AMENDMENTS, []) if not p.problem)
        evaluation = self.evaluation is not None and not self.evaluation.problem
        evaluation = evaluation and not (self.curve is not None and self.curve.problem)
        evaluation = evaluation and (self.evaluated_search or 0) < searches
        dropped = [
            f"{name} from {group_name(start)} on"
            for name, start in ((ROLLOUTS, rollouts), (SEARCHES, searches))
            if start < counts[name]
        ]
        dropped += ["the damaged amendments"] if len(amendments) < counts[AMENDMENTS] else []
        dropped += ["the evaluation"] if self.evaluation is not None and not evaluation else []
        text = ", ".join(dropped[:-1]) + " and " * (len(dropped) > 1) + "".join(dropped[-1:])
        return IntactSteps(rollouts, searches, amendments, evaluation, text)

    def _resume_fix(self) -> str:
        steps = self.intact_steps()
        if steps is None:
            return RESTORE
        return (
            f"`pilco train --resume {self.path}` goes on from the last intact step (dropping "
            f"{steps.dropped or 'nothing'}; the damaged file is kept as "
            f"{RUN_FILE}{DAMAGED_SUFFIX}<time>), or {RESTORE}"
        )


def _names(parts: list[Part], intact: bool) -> list[str]:
    return [part.path.rsplit("/", 1)[1] for part in parts if (part.problem is None) == intact]


def _first_bad(parts: list[Part]) -> int:
    """The index of the first damaged or missing record (``len`` if all are intact)."""
    for expected, part in enumerate(parts):
        if part.problem or part.path.rsplit("/", 1)[1] != group_name(expected):
            return expected
    return len(parts)


def _ranges(names: list[str]) -> str:
    """``000-002 004`` for the record names 000, 001, 002, 004."""
    runs: list[list[str]] = []
    for name in names:
        if runs and name.isdigit() and int(name) == int(runs[-1][-1]) + 1:
            runs[-1].append(name)
        else:
            runs.append([name])
    return " ".join(run[0] if len(run) == 1 else f"{run[0]}-{run[-1]}" for run in runs)


def require_run_files(path: Path) -> Path:
    """``path`` as an absolute path; PilcoUserError unless it is a directory with both files."""
    absolute = Path(path).absolute()
    if not absolute.is_dir():
        what = "no such directory" if not absolute.exists() else "not a directory"
        raise PilcoUserError(f"{what}; expected a run directory", str(path), NOT_A_RUN_FIX)
    for name in (RUN_FILE, TASK_FILE):
        if not (absolute / name).is_file():
            raise PilcoUserError(f"not a run directory (no {name})", str(path), NOT_A_RUN_FIX)
    return absolute


def inspect(path: Path) -> RunCheck:
    """Check everything in the run directory ``path`` (module docstring); changes nothing."""
    found = RunCheck(require_run_files(path))
    try:
        handle = h5py.File(found.path / RUN_FILE, "r")
    except Exception as error:
        what = f"{RUN_FILE} cannot be read as HDF5 ({describe(error)[1]})"
        found.fatal = PilcoUserError(what, str(found.path), RESTORE)
        return found
    with handle:
        _inspect_root(found, handle)
        if found.fatal:
            return found
        for name in CONTAINERS:
            _inspect_container(found, handle, name)
        if EVALUATION in handle:
            found.evaluation = _inspect_record(found, handle, EVALUATION, skip=(CURVE,))
            summary: dict[str, Any] = {}
            with contextlib.suppress(Exception):  # the search tested, if the summary says
                text = read_tree(handle[EVALUATION], verify=False, skip=(CURVE,))["summary_json"]
                parsed = json.loads(str(text))
                found.evaluated_search = int(parsed["search"])
                summary = dict(parsed)
            has_curve = False
            with contextlib.suppress(Exception):  # a damaged list of members: the evaluation's
                has_curve = CURVE in handle[EVALUATION]
            if has_curve:
                found.curve = _inspect_curve(found, handle, summary)
    _inspect_task(found)
    return found


def _inspect_root(found: RunCheck, handle: h5py.File) -> None:
    where = str(found.path)
    try:
        found.attributes = attributes_of(handle)
        checksum = CHECKSUM in found.attributes
        if checksum:
            verify_group(handle)
        _check_storage(found, handle, "the root group", recurse=False)
    except Exception as error:
        what = f"{RUN_FILE}: the root attributes are damaged ({_why(error)})"
        found.fatal = PilcoUserError(what, where, RESTORE)
        return
    missing = [name for name in ROOT_ATTRIBUTES if name not in found.attributes]
    found.layout = layout = found.attributes.get("layout_version")
    if missing:
        what = f"not a run directory ({RUN_FILE} lacks {', '.join(missing)})"
        found.fatal = PilcoUserError(what, where, NOT_A_RUN_FIX)
    elif (
        layout not in (LAYOUT_VERSION, UNVERIFIED_LAYOUT) or (layout == LAYOUT_VERSION) != checksum
    ):
        what = (
            f"{RUN_FILE} has layout_version {layout}{'' if checksum else ' without checksums'}, "
            f"this pilco reads layout_version {UNVERIFIED_LAYOUT} and {LAYOUT_VERSION} only"
        )
        found.fatal = PilcoUserError(what, where, "open it with the pilco version that wrote it")


def _inspect_container(found: RunCheck, handle: h5py.File, name: str) -> None:
    found.records[name] = parts = []
    try:
        container = handle.get(name)
        if container is None:
            return
        names = sorted(container, key=lambda n: (not n.isdigit(), int(n) if n.isdigit() else 0, n))
    except Exception as error:
        found.lists[name] = _why(error, name)
        return
    try:
        if found.verified:
            verify_group(container)
    except Exception as error:
        found.lists[name] = _why(error, name)
    _check_storage(found, container, name, recurse=False)
    for child in names:
        part = _inspect_record(found, handle, f"{name}/{child}") if child.isdigit() else None
        if not child.isdigit():
            found.lists[name] = f"holds {child!r}"
        elif part is not None:
            parts.append(part)


def _inspect_record(
    found: RunCheck, handle: h5py.File, path: str, skip: tuple[str, ...] = ()
) -> Part | None:
    """The state of one record group without its members named in ``skip`` (for an intact
    rollout, its kind and search are noted); None for an incomplete group of a layout 1 file,
    which its readers ignore."""
    try:
        group = handle[path]
        if not isinstance(group, h5py.Group):
            return Part(path, "is not a group")
        if is_incomplete(group):
            if not found.verified:
                return None
            return Part(path, "is marked incomplete, which no committed file holds")
        read_tree(group, verify=found.verified, skip=skip)
        _check_storage(found, group, path)
        container, _, index = path.partition("/")
        if container == ROLLOUTS:
            str(group.attrs["kind"])  # readable, or the rollout is damaged
            found.rollouts[int(index)] = int(group.attrs["policy_search"])
    except Exception as error:
        return Part(path, _why(error, path))
    return Part(path, None)


def _inspect_curve(found: RunCheck, handle: h5py.File, summary: dict[str, Any]) -> Part | None:
    """The state of the evaluation's learning curve: intact, readable as a
    :class:`~pilco_cli.record.LearningCurve` and belonging to the evaluation (whose table rows
    are ``summary``, empty if unreadable); an intact curve's searches are noted in words."""
    part = _inspect_record(found, handle, EVALUATION_CURVE)
    if part is None or part.problem:
        return part
    group = handle[EVALUATION_CURVE]
    try:
        curve = LearningCurve.from_stored(read_tree(group, verify=False), attributes_of(group))
    except ValueError as error:
        return Part(EVALUATION_CURVE, str(error))
    mismatch = curve.mismatch(summary) if summary else None
    if mismatch:
        return Part(EVALUATION_CURVE, f"belongs to another evaluation: it {mismatch}")
    searches = _ranges([group_name(int(index)) for index in curve.search])
    found.curve_searches = f"searches {searches}, {curve.rollouts} test rollouts each"
    return part


def _check_storage(found: RunCheck, group: h5py.Group, path: str, recurse: bool = True) -> None:
    """Note damage to the HDF5 bookkeeping of ``group`` (and below, with ``recurse``), whose
    values are intact (:func:`~pilco_cli.integrity.check_storage`)."""
    try:
        check_storage(group) if recurse else h5py.h5o.get_info(group.id)
    except Exception as error:
        detail = f"{_why(error, group.name)}; its values are intact and a rebuild restores it"
        found.storage.append(Part(path, detail))


def _inspect_task(found: RunCheck) -> None:
    """Compare ``task.yaml`` with the fingerprint; notice an amendment stopped half-way."""
    try:
        text = (found.path / TASK_FILE).read_bytes().decode("utf-8")
    except (OSError, UnicodeError) as error:
        found.fingerprint = f"{TASK_FILE} cannot be read ({error})"
        return
    recorded = found.attributes.get(FINGERPRINT)
    if not found.verified:  # layout 1 records no fingerprint: compare the task names only
        names = _task_names(text, found)
        if names.startswith(TASK_FILE):
            found.fingerprint = f"{TASK_FILE} is not the task this run was made with ({names})"
        return
    if task_fingerprint(text) == recorded:
        return
    amendments = [p for p in found.records.get(AMENDMENTS, []) if not p.problem]
    if amendments:
        with h5py.File(found.path / RUN_FILE, "r") as handle:
            last = read_tree(handle[amendments[-1].path])
        if last["previous_task_yaml"] == text and task_fingerprint(last["task_yaml"]) == recorded:
            found.pending_task = last["task_yaml"]
            return
    found.fingerprint = (
        f"{TASK_FILE} is not the task this run was made with ({_task_names(text, found)}; the "
        f"SHA-256 of {TASK_FILE} differs from the {FINGERPRINT} in {RUN_FILE})"
    )


def _task_names(text: str, found: RunCheck) -> str:
    import yaml

    try:
        name = yaml.safe_load(text)["name"]
    except Exception:
        name = None
    made = found.attributes.get("task")
    if name is None or name == made:
        return f"it was changed after the run of task {made!r} was made"
    return f"{TASK_FILE} holds task {name!r}, {RUN_FILE} a run of task {made!r}"


def _why(error: BaseException, record: str = "") -> str:
    """``describe(error)`` with the path made relative to ``record``."""
    part, detail = describe(error)
    part = part.removeprefix(record).strip("/")
    return f"{part} {detail}" if part else detail
