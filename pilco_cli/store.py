"""The run directory: everything one learning run did, in files that survive being killed.

A run directory ``runs/<task-name>-<UTC stamp>/`` (or a path the user gives) holds

- ``task.yaml``: the resolved task as run (text given by the caller, stored verbatim);
- ``run.h5``: the run record, whose layout and record types are :mod:`pilco_cli.record`'s;
- ``run.lock``: the write lock (an ``flock``-ed file naming the writer's pid).

:class:`RunDirectory` reads and writes the typed records (rollouts, policy searches, the
evaluation and its learning curve, amendments) and nothing else; how its files stay valid when a
process is killed at any moment, and how one writer at a time is enforced, is
:mod:`pilco_cli.durable`'s (every write is an atomic replacement of ``run.h5``; readers need no
lock).

Opening a run checks all of it (:func:`pilco_cli.check.inspect`): a damaged ``run.h5`` or a
``task.yaml`` that is not the run's task is refused with one line, except that a resume
(``drop_damaged``) first rebuilds the file from its intact steps, keeping the damaged one beside
it. A layout 1 file is rebuilt as layout 2 before anything is written to it.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import platform
import re
import unicodedata
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

import h5py

from pilco_cli import __version__
from pilco_cli.check import RunCheck, inspect, require_run_files
from pilco_cli.durable import TASK_FILE, TEMP_SUFFIX, RunFiles, fsync_path, write_text_durably
from pilco_cli.h5tree import (
    check_tree,
    complete_children,
    copy_verbatim,
    differences,
    write_complete_group,
)
from pilco_cli.integrity import CHECKSUM, seal, seal_tree
from pilco_cli.record import (
    AMENDMENTS,
    CURVE,
    EVALUATION,
    EVALUATION_CURVE,
    FINGERPRINT,
    LAYOUT_VERSION,
    ROLLOUTS,
    SEARCHES,
    Amendment,
    EvaluationRecord,
    Experience,
    LearningCurve,
    RolloutRecord,
    SearchRecord,
    SearchSummary,
    member_path,
    root_attributes,
    task_fingerprint,
)

SOFTWARE_PACKAGES = ("numpy", "scipy", "jax", "jaxlib", "h5py")


def software_versions() -> str:
    """Python's and the numerical libraries' versions, e.g. ``python 3.11.9, numpy 2.4.6, ...``.

    Runs are reproducible bit for bit only with the same versions: a different BLAS or XLA
    changes the last digits of a fit, and the policy search amplifies them over the searches.
    """
    parts = [f"python {platform.python_version()}"]
    for package in SOFTWARE_PACKAGES:
        try:
            parts.append(f"{package} {importlib.metadata.version(package)}")
        except importlib.metadata.PackageNotFoundError:
            parts.append(f"{package} absent")
    return ", ".join(parts)


# The flags of /proc/cpuinfo that decide XLA's vector code (x86: SSE4.2 to AVX-512; Arm: NEON, SVE).
SIMD_FLAGS = (
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "avx512f",
    "avx512vl",
    "avx512_bf16",
    "amx_tile",
    "asimd",
    "sve",
)


def processor_description(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The processor's model and the vector extensions XLA compiles for, e.g. ``AMD EPYC (family
    25, model 1), sse4_2 avx avx2 fma``.

    XLA generates code for the host's vector width, which changes the order of its sums: with
    the same versions and CPU count, two processors with different extensions give different
    last digits, and the policy search amplifies them into another run (benchmarks/notes/
    reproducibility.md). Read from ``/proc/cpuinfo`` on Linux, else ``platform.processor()``.
    """
    try:
        text = cpuinfo.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return platform.processor() or platform.machine() or "unknown"
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            break  # the first processor's block describes them all
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name") or fields.get("CPU part") or platform.machine() or "unknown"
    family = (
        f" (family {fields['cpu family']}, model {fields['model']})"
        if "cpu family" in fields and "model" in fields
        else ""
    )
    present = set((fields.get("flags") or fields.get("Features") or "").split())
    extensions = " ".join(flag for flag in SIMD_FLAGS if flag in present)
    return f"{name}{family}" + (f", {extensions}" if extensions else "")


def usable_cpus() -> int:
    """The number of CPUs this process may run on (its affinity mask, else the machine's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class RunDirectory:
    """A run directory on disk: its typed records (module docstring)."""

    def __init__(self, files: RunFiles) -> None:
        self.files = files  # the durable files; generic group access for tests and benchmarks
        self.recovered: str | None = None  # what opening dropped from a damaged file, in words

    @property
    def path(self) -> Path:
        return self.files.path

    @property
    def task_file(self) -> Path:
        return self.path / TASK_FILE

    # ---- creating and opening -------------------------------------------------------------

    @classmethod
    def create(
        cls, path: Path | None, *, runs_root: Path, task_name: str, task_yaml: str, seed: int
    ) -> RunDirectory:
        """Create a new run (``runs_root/<task>-<UTC stamp>`` if ``path`` is None), write-locked.

        Refuses to overwrite: an existing non-empty directory or a file at ``path`` is a
        PilcoUserError. An empty directory is taken over.
        """
        now = datetime.now(UTC)
        auto = path is None
        if auto:
            # Task names hold letters of any script (spec/task.py); NFC keeps one spelling of each.
            normalised = unicodedata.normalize("NFC", task_name)
            safe_name = re.sub(r"[^\w.-]+", "-", normalised).strip("-.") or "run"
            path = Path(runs_root) / f"{safe_name}-{now.strftime('%Y%m%dT%H%M%SZ')}"
        attributes = root_attributes(
            __version__,
            task_name,
            seed,
            now.strftime("%Y-%m-%dT%H:%M:%SZ"),
            software_versions(),
            usable_cpus(),
            processor_description(),
            task_yaml,
        )

        def populate(handle: h5py.File) -> None:
            for name, value in attributes.items():
                handle.attrs[name] = value
            handle.create_group(ROLLOUTS)
            handle.create_group(SEARCHES)
            seal_tree(handle)

        return cls(RunFiles.create(path, auto=auto, text=task_yaml, populate=populate))

    @classmethod
    def open(cls, path: Path, *, write: bool = False, drop_damaged: bool = False) -> RunDirectory:
        """Open an existing run; with ``write`` take the write lock now instead of at first write.

        Raises PilcoUserError if ``path`` is missing or not a run directory, if ``run.h5`` is
        damaged or of another ``layout_version`` than this version reads, or if ``task.yaml`` is
        not the run's task. With ``write`` and ``drop_damaged`` (a resume), a damaged file whose
        root and task are intact is rebuilt from its intact steps instead (``recovered`` says
        what was dropped); with ``write``, a layout 1 file is rebuilt as layout 2.
        """
        run = cls(RunFiles(require_run_files(path)))
        if write:
            run.files.acquire_lock()
        elif run.files.try_lock():  # nobody is writing: clean up after a killed writer
            run.close()
        try:
            run._check(inspect(run.path), write, drop_damaged)
        except BaseException:
            run.close()
            raise
        return run

    def _check(self, found: RunCheck, write: bool, drop_damaged: bool) -> None:
        """Act on what :func:`~pilco_cli.check.inspect` found (see :meth:`open`)."""
        if found.pending_task is not None and (write or self.files.try_lock()):
            self._replace_task_file(found.pending_task)  # finish the stopped amendment
            found.pending_task = None
            if not write:
                self.close()
        steps = found.intact_steps() if write and drop_damaged else None
        if found.fatal or found.fingerprint or (found.damaged() and steps is None):
            raise found.refusal()
        self.files.checksums = found.verified
        if found.damaged():
            kept = self.files.keep_damaged_copy()
            self._rebuild(steps.paths())
            self.recovered = (
                f"{self.path}: {found.refusal().what.split('; intact')[0]}; dropped "
                f"{steps.dropped or 'nothing'}; the damaged file is kept as {kept.name}"
            )
        elif write and not found.verified:
            self._rebuild([part.path for part in found.parts() if not part.problem])

    def _rebuild(self, keep: list[str]) -> None:
        """Write ``run.h5`` anew in this layout from the record groups ``keep`` of the current
        file, value for value (compared with the current file before the swap); amendments are
        renumbered from 000 if some were left out."""
        amendments = [path for path in keep if path.startswith(AMENDMENTS + "/")]
        target_of = {path: member_path(AMENDMENTS, i) for i, path in enumerate(amendments)}
        text = self.task_yaml()

        def build(source: h5py.File, target: h5py.File) -> None:
            for name in (ROLLOUTS, SEARCHES) + ((AMENDMENTS,) if amendments else ()):
                target.create_group(name)
            for path in keep:
                copied = target.create_group(target_of.get(path, path))
                copy_verbatim(source[path], copied)
                mismatch = differences(source[path], copied, (CHECKSUM,))
                if mismatch:
                    raise RuntimeError(f"rebuilding {self.path}: {mismatch[0]} was not copied")
            for name, value in source.attrs.items():
                if name != CHECKSUM:
                    target.attrs[name] = value
            target.attrs["layout_version"] = LAYOUT_VERSION
            target.attrs[FINGERPRINT] = task_fingerprint(text)
            for name in target:
                seal(target[name])
            seal(target)

        self.files.rebuild(build)
        rebuilt = inspect(self.path)
        if rebuilt.fatal or rebuilt.fingerprint or rebuilt.damaged():
            raise RuntimeError(f"rebuilding {self.path} left {rebuilt.refusal().what}")

    def _replace_task_file(self, text: str) -> None:
        """Swap ``text`` in as ``task.yaml`` atomically (write lock held)."""
        temporary = self.task_file.with_name(TASK_FILE + TEMP_SUFFIX)
        write_text_durably(temporary, text)
        os.replace(temporary, self.task_file)
        fsync_path(self.path)

    def close(self) -> None:
        """Release the write lock if this object holds it (reading stays possible)."""
        self.files.close()

    def __enter__(self) -> RunDirectory:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RunDirectory({str(self.path)!r})"

    @contextlib.contextmanager
    def snapshot(self) -> Iterator[RunDirectory]:
        """Within ``with run.snapshot():`` all reads see the same committed state of the file."""
        with self.files.snapshot():
            yield self

    # ---- the run ----------------------------------------------------------------------------

    def task_yaml(self) -> str:
        """The task file text exactly as given to ``create``."""
        return self.files.read_text()

    def attributes(self) -> dict:
        """The root attributes (``pilco_version``, ``task``, ``seed``, ``created``, ...)."""
        return self.files.attributes()

    # ---- rollouts ---------------------------------------------------------------------------

    def rollouts(self) -> list[RolloutRecord]:
        """All complete rollouts, in order of their index."""
        return [
            RolloutRecord.from_stored(name, datasets, attributes)
            for name, datasets, attributes in self.files.read_children(ROLLOUTS)
        ]

    def experience(self) -> Experience:
        """The interaction time of the stored rollouts (:class:`pilco_cli.record.Experience`)."""
        return Experience.of(self.rollouts())

    def append_rollout(self, rollout: RolloutRecord) -> int:
        """Store one interaction with the system as the next ``/rollouts/NNN``; return NNN.

        ValueError if the record's parts do not fit together or its state or action dimension
        differs from the stored rollouts'.
        """
        rollout = rollout.checked()
        self._writable()
        result: list[int] = []

        def add(handle: h5py.File) -> None:
            container = handle.require_group(ROLLOUTS)
            names = complete_children(container)
            if names:
                previous = container[names[-1]]
                stored = (previous["states"].shape[1], previous["actions"].shape[1])
                if stored != (rollout.states.shape[1], rollout.actions.shape[1]):
                    raise ValueError(
                        f"rollout dimensions (D={rollout.states.shape[1]}, "
                        f"F={rollout.actions.shape[1]}) differ from the stored ones "
                        f"(D={stored[0]}, F={stored[1]})"
                    )
            index = max((int(name) for name in container if name.isdigit()), default=-1) + 1
            write_complete_group(
                handle, member_path(ROLLOUTS, index), rollout.datasets(), rollout.attributes()
            )
            result.append(index)

        self.files.commit(add)
        return result[0]

    # ---- policy searches --------------------------------------------------------------------

    def search_indices(self) -> list[int]:
        """The indices of the complete policy searches, in order."""
        return [int(name) for name in self.files.group_names(SEARCHES)]

    def search(self, index: int) -> SearchRecord:
        """The complete policy search ``index``; KeyError if there is none."""
        return SearchRecord.from_tree(self.files.read_group(member_path(SEARCHES, index)))

    def searches(self) -> list[SearchRecord]:
        """All complete policy searches, in order (read from one state of the file)."""
        with self.snapshot():
            return [self.search(index) for index in self.search_indices()]

    def search_summaries(self) -> list[SearchSummary]:
        """The summaries of all complete policy searches, in order (without the arrays)."""
        with self.snapshot():
            paths = [f"{member_path(SEARCHES, i)}/summary" for i in self.search_indices()]
            return [SearchSummary.from_tree(self.files.read_group(path)) for path in paths]

    def write_search(self, search: SearchRecord) -> None:
        """Store (or replace) ``/searches/NNN`` for the record's search index NNN."""
        self._writable()
        self.files.write_group(member_path(SEARCHES, search.index), search.tree())

    # ---- evaluation and amendments ----------------------------------------------------------

    def has_evaluation(self) -> bool:
        return self.files.has_group(EVALUATION)

    def evaluation(self) -> EvaluationRecord:
        """The stored evaluation; KeyError if the run has none."""
        return EvaluationRecord.from_tree(self.files.read_group(EVALUATION))

    def write_evaluation(
        self, evaluation: EvaluationRecord, curve: LearningCurve | None = None
    ) -> None:
        """Write ``/evaluation/`` and, if given, its learning curve ``/evaluation/curve/`` in one
        atomic step, replacing an earlier evaluation and its curve (so that a stored curve always
        belongs to the stored evaluation: an evaluation written without a curve drops the old one).

        ValueError if the curve does not belong to the evaluation (:meth:`LearningCurve.mismatch`)
        or its parts do not fit together.
        """
        tree = evaluation.tree()
        check_tree(tree)
        if curve is not None:
            curve = curve.checked()
            mismatch = curve.mismatch(evaluation.summary)
            if mismatch:
                raise ValueError(f"the learning curve {mismatch}")
        self._writable()

        def write(handle: h5py.File) -> None:
            write_complete_group(handle, EVALUATION, tree, {})
            if curve is not None:
                group = handle[EVALUATION]
                write_complete_group(group, CURVE, curve.datasets(), curve.attributes())

        # Repacking: the earlier evaluation, if any, with its curve is left out of the copy.
        self.files.commit(write, replacing=EVALUATION)

    def evaluation_curve(self) -> LearningCurve | None:
        """The learning curve stored with the evaluation (``pilco evaluate --all-searches``);
        None if the run has none."""
        with self.snapshot():
            if not self.files.has_group(EVALUATION_CURVE):
                return None
            datasets = self.files.read_group(EVALUATION_CURVE)
            attributes = self.files.group_attributes(EVALUATION_CURVE)
        return LearningCurve.from_stored(datasets, attributes)

    def amendments(self) -> list[Amendment]:
        """The recorded changes of the task file, in order."""
        return [Amendment.from_tree(tree) for _, tree, _ in self.files.read_children(AMENDMENTS)]

    def append_amendment(self, amendment: Amendment) -> None:
        """Record a change of the task file as the next ``/amendments/NNN``, with the fingerprint
        of ``amendment.task_yaml`` in the same commit. The caller swaps the task file in
        afterwards (a run opened in between finishes the swap: :meth:`open`), and is responsible
        for the change leaving every result as it is.
        """
        index = len(self.files.group_names(AMENDMENTS)) if self.files.has_group(AMENDMENTS) else 0

        def add(handle: h5py.File) -> None:
            handle.attrs[FINGERPRINT] = task_fingerprint(amendment.task_yaml)
            write_complete_group(handle, member_path(AMENDMENTS, index), amendment._asdict(), {})

        self._writable()
        self.files.commit(add)

    def replace_task(self, task_yaml: str, **attributes: str) -> None:
        """Make ``task_yaml`` the run's task file and set the root ``attributes`` (e.g. ``task``),
        the fingerprint updated in the same commit, then the file swapped in. For a copy of a run
        that becomes another run (the learning benchmark's ``continue_run``): a stop between the
        two steps leaves a run refused as not matching its task."""

        def update(handle: h5py.File) -> None:
            for name, value in {**attributes, FINGERPRINT: task_fingerprint(task_yaml)}.items():
                handle.attrs[name] = value
            seal(handle)

        self._writable()
        self.files.commit(update)
        self._replace_task_file(task_yaml)

    def _writable(self) -> None:
        """Rebuild a layout 1 file as layout 2 before its first write (taking the write lock)."""
        if not self.files.checksums:
            self.files.acquire_lock()
            self._check(inspect(self.path), write=True, drop_damaged=False)
