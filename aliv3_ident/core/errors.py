"""Errors raised for bad input: each names the file, the row and the column."""

from __future__ import annotations


class InputError(Exception):
    """Bad input data or configuration.

    Parameters
    ----------
    message : str
        What was wrong.
    file : str, optional
        The file concerned.
    row : int, optional
        1-based line number in that file (the header is line 1).
    column : str, optional
        The column (header as written in the file, or a bench.yaml key).
    """

    def __init__(self, message: str, file=None, row=None, column=None):
        self.message = message
        self.file = None if file is None else str(file)
        self.row = row
        self.column = column
        super().__init__(str(self))

    def __str__(self) -> str:
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.row is not None:
            where.append(f"row {self.row}")
        if self.column is not None:
            where.append(f"column '{self.column}'")
        return (": ".join([", ".join(where), self.message]) if where else self.message)


class StageError(Exception):
    """A stage could not compute its result from valid input."""
