"""Finding a plug-in system: the object a task's ``system.entry`` names, and its description.

A task with ``system: {kind: python, entry: "package.module:Name", path: DIR}`` names a system
that lives outside the package. This module imports ``package.module`` (looked up in ``DIR``
first, then on the Python path), takes its attribute ``Name`` (a class, instantiated without
arguments, or an instance) and reads the system's facts from its ``catalog_entry``, a
:class:`pilco_cli.catalog.SystemDescription`. Everything that can go wrong (a malformed entry,
a missing module, a module that raises while it is imported, a missing attribute, a missing or
malformed description, a class that cannot be made without arguments) is a
:class:`PilcoUserError` of one line; the traceback of the plug-in's own error is not shown, only
its type and message.

The behaviour (dynamics, tip distance, cost geometry) is checked one layer up, by
:mod:`pilco_cli.systems.plugin`, which needs the simulators; the task specification only needs
the facts, so it can validate a task without them. A loaded plug-in is kept per (path, entry):
loading the same task again, as every command and every sweep run does, imports nothing twice.
"""

from __future__ import annotations

import importlib
import re
import sys
import threading
from pathlib import Path
from typing import Any, NamedTuple

from pilco_cli.catalog import CATALOG, SystemDescription
from pilco_cli.errors import PilcoUserError

__all__ = ["ENTRY_PATTERN", "LoadedPlugin", "brief", "load_plugin"]

ENTRY_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*$"
_ENTRY = re.compile(ENTRY_PATTERN)
ENTRY_FORM = "write it as 'module:Name' or 'package.module:Name'"


class LoadedPlugin(NamedTuple):
    """A plug-in as the task names it: the system object and its description."""

    entry: str
    path: Path | None
    system: Any
    description: SystemDescription


_LOADED: dict[tuple[str, str | None], LoadedPlugin] = {}
_LOCK = threading.Lock()


def load_plugin(entry: str, path: Path | None = None) -> LoadedPlugin:
    """The plug-in system ``entry`` (``module:Name``), its module searched in ``path`` first.

    Raises :class:`PilcoUserError` (``what`` and ``fix``, no ``where``: the caller knows the
    field) if the plug-in cannot be loaded or does not describe itself.
    """
    key = (entry, None if path is None else str(path))
    with _LOCK:
        if key not in _LOADED:
            _LOADED[key] = _load(entry, path)
        return _LOADED[key]


def _load(entry: str, path: Path | None) -> LoadedPlugin:
    if not _ENTRY.match(entry):
        raise PilcoUserError(f"{entry!r} is not a plug-in entry", fix=ENTRY_FORM)
    module_name, attribute = entry.split(":")
    path = None if path is None else path.resolve()
    if path is not None and not path.is_dir():
        raise PilcoUserError(
            f"the plug-in directory {str(path)!r} does not exist",
            fix="set system.path to the directory that holds the plug-in's module",
        )
    module = _import(module_name, path)
    origin = getattr(module, "__file__", None)
    if path is not None and origin is not None and not Path(origin).resolve().is_relative_to(path):
        raise PilcoUserError(
            f"plug-in module {module_name!r} is already loaded from {origin}, not from "
            f"{str(path)!r}",
            fix="give the plug-ins different module names: Python imports a name only once",
        )
    if not hasattr(module, attribute):
        raise PilcoUserError(
            f"module {module_name!r} ({_origin(module)}) has no attribute {attribute!r}",
            fix="name a class or instance the module defines",
        )
    system = getattr(module, attribute)
    if isinstance(system, type):
        try:
            system = system()
        except Exception as error:
            raise PilcoUserError(
                f"plug-in class {entry} cannot be made without arguments ({brief(error)})",
                fix="give every argument of its constructor a default, or name an instance",
            ) from None
    description = getattr(system, "catalog_entry", None)
    if not isinstance(description, SystemDescription):
        raise PilcoUserError(
            f"plug-in {entry} has no catalog_entry that is a pilco_cli.catalog.SystemDescription "
            f"(got {type(description).__name__})",
            fix="set the class attribute catalog_entry to a SystemDescription; see docs/plugins.md",
        )
    if description.kind in CATALOG or description.kind == "python":
        raise PilcoUserError(
            f"plug-in {entry} calls itself {description.kind!r}, a kind the tool ships",
            fix="give its SystemDescription a kind of its own",
        )
    return LoadedPlugin(entry, path, system, description)


def _import(module_name: str, path: Path | None) -> Any:
    """Import ``module_name`` with ``path`` at the front of ``sys.path`` while it is imported."""
    added = path is not None and str(path) not in sys.path
    if added:
        sys.path.insert(0, str(path))
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name is not None and (module_name + ".").startswith(error.name + "."):
            where = f"in {str(path)!r} or on the Python path" if path else "on the Python path"
            raise PilcoUserError(
                f"plug-in module {error.name!r} is not found {where}",
                fix="check system.entry and system.path, or install the plug-in's package",
            ) from None
        raise _raised(module_name, error) from None
    except Exception as error:
        raise _raised(module_name, error) from None
    finally:
        if added:
            sys.path.remove(str(path))


def _raised(module_name: str, error: BaseException) -> PilcoUserError:
    return PilcoUserError(
        f"importing plug-in module {module_name!r} raised {brief(error)}",
        fix="fix the module; `python -c 'import " + module_name + "'` shows the traceback",
    )


def brief(error: BaseException) -> str:
    """``Type: message`` of an error raised by a plug-in's code, on one line of at most 160
    characters of message."""
    text = " ".join(str(error).split())
    text = text if len(text) <= 160 else text[:157] + "..."
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _origin(module: Any) -> str:
    return str(getattr(module, "__file__", None) or "built in")
