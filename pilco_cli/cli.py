"""The ``pilco`` command line: a thin typer app over the library.

Each command parses its arguments, calls library code and prints the result; heavy modules (the
spec models, JAX, h5py, matplotlib) are imported inside the command bodies so that
``pilco --help`` and ``pilco --version`` answer at once. Errors are translated in one place,
:func:`main`: a :class:`~pilco_cli.errors.PilcoUserError` (or several, in an ``ExceptionGroup``)
or a command-line usage error becomes one line per problem on stderr and exit code 2, with no
traceback.

To add a command, decorate a function with ``@app.command()``; raise ``PilcoUserError`` for bad
input and let :func:`main` report it.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pilco_cli import __version__
from pilco_cli.errors import PilcoUserError

if TYPE_CHECKING:
    from pilco_cli.spec import Task

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
PROGRAM = "pilco"

app = typer.Typer(
    name=PROGRAM,
    help="Learn controllers for unknown dynamic systems from little experience (PILCO).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"{PROGRAM} {__version__}")
        raise typer.Exit(EXIT_OK)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_show_version, is_eager=True, help="Show the version and exit."
        ),
    ] = False,
) -> None:
    """Learn controllers for unknown dynamic systems from little experience (PILCO)."""


@app.command()
def validate(
    task_files: Annotated[
        list[Path],
        typer.Argument(metavar="TASK.yaml", help="Task files to check.", show_default=False),
    ],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the resolved tasks as one JSON object.")
    ] = False,
) -> None:
    """Check task files and print each resolved task, every default filled in.

    Exit code 0 when every file is valid, 2 otherwise (one line on stderr per bad file).
    """
    from pilco_cli.spec import load_task

    tasks: dict[str, Task] = {}
    problems: list[PilcoUserError] = []
    for path in task_files:
        try:
            tasks[str(path)] = load_task(path)
        except PilcoUserError as problem:
            problems.append(problem)
    if as_json:
        resolved = {path: task.model_dump(mode="json") for path, task in tasks.items()}
        typer.echo(json.dumps(resolved, indent=2))
    else:
        for path, task in tasks.items():
            _print_task_table(path, task)
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise ExceptionGroup("invalid task files", problems)


def _print_task_table(path: str, task: Task) -> None:
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    from pilco_cli.spec.reference import task_rows

    console = Console()
    console.print(Text(f"{path}: valid task '{task.name}'"), soft_wrap=True)
    table = Table()
    table.add_column("key", no_wrap=True)
    table.add_column("value", overflow="fold")
    table.add_column("unit", overflow="fold")
    for key, value, unit in task_rows(task):
        table.add_row(Text(key), Text(value), Text(unit))
    console.print(table)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default ``sys.argv[1:]``) and return the exit code.

    The one place where errors become what the user sees: one line each on stderr, exit 2.
    """
    command = typer.main.get_command(app)
    arguments = list(sys.argv[1:] if argv is None else argv)
    try:
        result = command.main(args=arguments, prog_name=PROGRAM, standalone_mode=False)
    except PilcoUserError as error:
        return _report([error])
    except ExceptionGroup as group:
        matched, unexpected = group.split(PilcoUserError)
        if unexpected is not None or matched is None:
            raise
        return _report(list(_leaves(matched)))
    except typer.Abort:
        typer.echo(f"{PROGRAM}: aborted", err=True)
        return EXIT_FAILURE
    except typer.TyperException as error:  # usage errors: bad option, missing argument
        if type(error).__name__ == "NoArgsIsHelpError":  # bare `pilco`: help (already shown)
            if error.format_message():
                typer.echo(error.format_message())
            return EXIT_OK
        return _report([_usage_error(error)])
    return result if isinstance(result, int) else EXIT_OK


def _usage_error(error: typer.TyperException) -> PilcoUserError:
    context = getattr(error, "ctx", None)
    command_path = context.command_path if context is not None else PROGRAM
    return PilcoUserError(error.format_message().rstrip("."), fix=f"see '{command_path} --help'")


def _leaves(group: BaseExceptionGroup) -> list[PilcoUserError]:
    leaves: list[PilcoUserError] = []
    for error in group.exceptions:
        if isinstance(error, BaseExceptionGroup):
            leaves.extend(_leaves(error))
        else:
            leaves.append(error)  # type: ignore[arg-type]
    return leaves


def _report(errors: list[PilcoUserError]) -> int:
    for error in errors:
        typer.echo(f"{PROGRAM}: error: {error.one_line()}", err=True)
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
