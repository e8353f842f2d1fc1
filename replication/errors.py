"""User-facing errors: one clear message, exit code 2, no traceback.

Raise :class:`InputError` for anything wrong with what the user gave us
(a file, a row, a column, a flag). The CLI catches it, prints
``error: <file>: row <r>, column <c>: <what is wrong>. <what to do>`` to
stderr and exits with :data:`EXIT_INPUT_ERROR`.
"""

from __future__ import annotations

from pathlib import Path

EXIT_INPUT_ERROR = 2


class InputError(Exception):
    """Bad input, reported as one line naming where and what, plus a hint.

    Args:
        message: what is wrong, e.g. ``"value 'abc' is not a number"``.
        path: the offending file (or directory), if any.
        row: 1-based line number in the file (the header is line 1), if known.
        column: the offending column or field name, if known.
        hint: what the user can do about it.
    """

    def __init__(self, message: str, *, path: str | Path | None = None,
                 row: int | None = None, column: str | None = None,
                 hint: str | None = None):
        self.message = message
        self.path = None if path is None else str(path)
        self.row = row
        self.column = column
        self.hint = hint
        super().__init__(self.format())

    def format(self) -> str:
        where = []
        if self.path is not None:
            where.append(self.path)
        loc = []
        if self.row is not None:
            loc.append(f"row {self.row}")
        if self.column is not None:
            loc.append(f"column '{self.column}'")
        if loc:
            where.append(", ".join(loc))
        text = ": ".join(where + [self.message]) if where else self.message
        if self.hint:
            text += f". {self.hint}"
        return text
