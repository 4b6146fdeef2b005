"""Task files as data: reading one safely, its YAML, and the ``extends`` chain of overlays.

A task file may start from another one: ``extends: cartpole.yaml`` (a path relative to the
extending file's directory) takes that file's task and changes what the extending file gives.
Mappings merge key by key, so ``cost: {width: 0.1}`` changes the width and keeps the rest of the
base's cost; any other value (a number, a list, a string, null) replaces the base's. A mapping
with a ``kind`` other than the base's (``policy: {kind: linear}`` over an RBF policy) replaces
the base's mapping whole, since the keys of one kind mean nothing to another. ``reproduces`` is
not inherited (:data:`NOT_INHERITED`). A key of a base's mapping cannot be removed, only given
another value. A base may extend
another file in turn, up to :data:`MAX_EXTENDS` files deep; a file that extends itself, directly
or through others, is refused. The base's system path (a plug-in's module directory, a server's
working directory) stays relative to the base's own directory.
"""

from __future__ import annotations

import os
import re
import stat
import typing
from pathlib import Path
from typing import Any, NoReturn

import yaml

from pilco_cli.errors import PilcoUserError
from pilco_cli.spec.limits import (
    LIMITS_DOC,
    MAX_FILE_BYTES,
    MAX_INTEGER_LITERAL,
    MAX_NESTING,
    integer_out_of_range,
)
from pilco_cli.spec.system_params import TASK_DIRECTORY, anchored_system

MAX_EXTENDS = 8
"""The most task files in one chain of ``extends``, the extending file counted."""

NOT_INHERITED = ("reproduces",)
"""Keys a task does not take from the task it extends: a variant is another experiment, and
reproduces a table of the report only where it says so."""

EXTENDS = "extends"
"""The key of a task file that names the file it extends."""

_YAML_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.VERBOSE,
)


class _TaskLoader(yaml.SafeLoader):
    """Safe YAML loader that reads ``1e-4`` as a number, rejects duplicate keys, and refuses
    input past the limits (nesting, integer size) with a :class:`PilcoUserError` at its line."""

    source = "<text>"
    _nesting = 0

    def _refuse(self, what: str, mark: yaml.Mark | None, fix: str | None = LIMITS_DOC) -> NoReturn:
        where = f"{self.source}:{mark.line + 1}:{mark.column + 1}" if mark else self.source
        raise PilcoUserError(what, where, fix)

    def compose_node(self, parent: Any, index: Any) -> Any:
        if not self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):
            return super().compose_node(parent, index)
        if self._nesting >= MAX_NESTING:
            levels = f"nests deeper than {MAX_NESTING} levels of mappings and lists"
            self._refuse(levels, self.peek_event().start_mark)
        self._nesting += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._nesting -= 1

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, ArithmeticError, TypeError) as error:  # e.g. !!float x, 2001-02-30
            self._refuse(f"invalid value: {error}", node.start_mark, "correct or quote it")

    def construct_document(self, node: yaml.Node) -> Any:
        try:  # collections are filled in here, after construct_object returned them
            return super().construct_document(node)
        except (ValueError, ArithmeticError, TypeError) as error:
            self._refuse(f"invalid value: {error}", node.start_mark, "correct or quote it")

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        literal = str(node.value).replace("_", "")
        if len(literal) > MAX_INTEGER_LITERAL:  # int() of a long literal is slow or refused
            self._refuse(integer_out_of_range(len(literal), literal), node.start_mark)
        return super().construct_yaml_int(node)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value if isinstance(node, yaml.MappingNode) else ():
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, typing.Hashable) and key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key '{key}'", key_node.start_mark
                )
            if isinstance(key, typing.Hashable):
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


_TaskLoader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML_FLOAT, list("-+0123456789."))
_TaskLoader.add_constructor("tag:yaml.org,2002:int", _TaskLoader.construct_yaml_int)

_FILE_KINDS = {
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
}


def read_task_text(path: str | Path) -> str:
    """The text of the task file at ``path``: a regular file of at most
    :data:`~pilco_cli.spec.limits.MAX_FILE_BYTES` bytes of UTF-8, with its line ends made
    ``\\n``."""
    source = str(path)
    try:
        data = _read_regular_file(path, source)
    except FileNotFoundError:
        raise PilcoUserError("task file not found", source, "check the path") from None
    except OSError as error:
        raise PilcoUserError(f"cannot read: {error.strerror}", source) from None
    except ValueError:  # a NUL character in the path
        raise PilcoUserError("cannot read: the path holds a NUL character", source) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise PilcoUserError(
            f"not UTF-8 text (byte {error.start})", source, "save the file as UTF-8"
        ) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def task_file_data(path: str | Path) -> Any:
    """The data of the task file at ``path`` laid over the files it extends, not yet validated
    (what :func:`pilco_cli.spec.load_task` validates)."""
    text = read_task_text(path)
    source = str(path)
    directory, identity = Path(path).absolute().parent, Path(path).resolve()
    return resolve_extends(yaml_data(text, source), source, directory, (identity,))


def yaml_data(text: str, source: str) -> Any:
    """The data of the YAML ``text`` (named ``source`` in errors); an empty file is an error."""
    check_size(len(text.encode("utf-8", "surrogatepass")), source)
    try:
        data = _load_yaml(text, source)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = error.problem or error.context or "invalid YAML"
        fix = "keep one of them" if "duplicate" in problem else "check indentation, quotes, ':'"
        raise PilcoUserError(f"YAML syntax error: {problem}", where, fix) from None
    except yaml.YAMLError as error:
        raise PilcoUserError(f"YAML syntax error: {error}", source) from None
    if data is None:
        raise PilcoUserError("the task file is empty", source, "see docs/task-reference.md")
    return data


def resolve_extends(
    data: Any, source: str, directory: Path | None, chain: tuple[Path, ...] = ()
) -> Any:
    """``data`` of the task file ``source`` (in ``directory``) laid over the task it
    ``extends``, recursively (the module docstring); data without ``extends`` as it is.
    ``chain`` holds the resolved paths of the files read so far, this one's included."""
    if not isinstance(data, dict) or EXTENDS not in data:
        return data
    reference = data[EXTENDS]
    where = f"{source}: {EXTENDS}"
    if not isinstance(reference, str) or not reference.strip():
        raise PilcoUserError(
            f"must be the path of a task file, got {reference!r}"[:120],
            where,
            "write the path of the task file to start from, relative to this file",
        )
    base_path = (directory or Path.cwd()) / reference
    try:
        identity = base_path.resolve()
    except (ValueError, OSError, RuntimeError) as error:  # a NUL, a loop of symbolic links
        raise PilcoUserError(
            f"cannot resolve the path {reference!r}: {error}"[:160], where, "check the path"
        ) from None
    if identity in chain:
        cycle = " -> ".join(str(p) for p in (*chain, identity))
        raise PilcoUserError(f"the task files extend each other in a cycle: {cycle}", where)
    if len(chain) + 1 > MAX_EXTENDS:
        raise PilcoUserError(
            f"more than {MAX_EXTENDS} task files extend one another", where, "shorten the chain"
        )
    base_source = str(base_path)
    try:
        text = read_task_text(base_path)
    except PilcoUserError as error:
        raise PilcoUserError(f"{error.what}: {base_source}", where, error.fix) from None
    base = yaml_data(text, base_source)
    if not isinstance(base, dict):
        raise PilcoUserError("the task it extends is not a mapping of keys", base_source)
    base = resolve_extends(base, base_source, base_path.parent, (*chain, identity))
    system = base.get("system")
    if isinstance(system, dict):
        base = {**base, "system": anchored_system(system, {TASK_DIRECTORY: base_path.parent})}
    base = {key: value for key, value in base.items() if key not in NOT_INHERITED}
    changes = {key: value for key, value in data.items() if key != EXTENDS}
    return overlay(base, changes)


def overlay(base: Any, changes: Any) -> Any:
    """``changes`` laid over ``base``: mappings merge key by key unless their ``kind`` differs;
    every other value of ``changes`` replaces the base's."""
    if not isinstance(base, dict) or not isinstance(changes, dict):
        return changes
    if "kind" in changes and "kind" in base and changes["kind"] != base["kind"]:
        return changes
    merged = dict(base)
    for key, value in changes.items():
        merged[key] = overlay(base[key], value) if key in base else value
    return merged


def _read_regular_file(path: str | Path, source: str) -> bytes:
    """The bytes of ``path`` if it is a regular file within the size limit. The type is
    checked before opening and again on the open descriptor, which is opened non-blocking: a
    FIFO put in its place meanwhile cannot make the read wait."""
    _check_file_type(os.stat(path), source)
    descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(descriptor, "rb") as handle:
        _check_file_type(os.fstat(descriptor), source)
        data = handle.read(MAX_FILE_BYTES + 1)
    check_size(len(data), source)
    return data


def _check_file_type(info: os.stat_result, source: str) -> None:
    if stat.S_ISDIR(info.st_mode):
        raise PilcoUserError("is a directory, not a task file", source)
    if not stat.S_ISREG(info.st_mode):
        kind = _FILE_KINDS.get(stat.S_IFMT(info.st_mode), "not a regular file")
        raise PilcoUserError(
            f"is {kind}, not a regular file", source, "give the path of a YAML task file"
        )
    check_size(info.st_size, source)


def check_size(size: int, source: str) -> None:
    if size > MAX_FILE_BYTES:
        raise PilcoUserError(
            f"is larger than the limit of {MAX_FILE_BYTES:,} bytes for a task file",
            source,
            LIMITS_DOC,
        )


def _load_yaml(text: str, source: str) -> Any:
    """``yaml.load(text, _TaskLoader)`` with ``source`` named in the loader's own errors."""
    loader = _TaskLoader(text)  # checks the characters first: a NUL is a ReaderError
    loader.source = source
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()
