"""User-facing errors: one line that says what is wrong, where, and how to fix it.

Every layer raises :class:`PilcoUserError` (or a subclass) for bad input; the CLI translates it in
one place into a single line on stderr and exit code 2.
"""

from __future__ import annotations


class PilcoUserError(Exception):
    """Bad input from the user: a task file, a run directory, a command-line option."""

    def __init__(self, what: str, where: str | None = None, fix: str | None = None) -> None:
        self.what = what
        self.where = where
        self.fix = fix
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The message as printed by the CLI: ``where: what; fix``, on one line: white space
        (line breaks included) collapsed, other unprintable characters escaped (a key written
        ``"\\e[2J"`` in a task file must not clear the terminal)."""
        text = f"{self.where}: {self.what}" if self.where else self.what
        if self.fix:
            text = f"{text}; {self.fix}"
        text = " ".join(text.split())
        return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)
