"""The one exception type for bad input files."""

from __future__ import annotations

__all__ = ["FormatError"]


class FormatError(ValueError):
    """Bad input: names the file, line and column and says what was expected.

    Parameters
    ----------
    message : str
        What is wrong and what was expected, e.g. ``"unknown token 'q'; expected x, y, z, a<k>,
        + - * / ^"``.
    path : str, optional
        The file (``"<string>"`` for text not read from a file).
    line, column : int, optional
        1-based position of the offending token; 0 when not known.

    Notes
    -----
    ``str(error)`` is one line: ``"path:line:column: message"``.
    """

    def __init__(self, message: str, path: str | None = None, line: int = 0, column: int = 0):
        self.message = " ".join(str(message).split())
        self.path = path or "<string>"
        self.line = int(line)
        self.column = int(column)
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.path
        if self.line:
            where += f":{self.line}"
            if self.column:
                where += f":{self.column}"
        return f"{where}: {self.message}"

    def __reduce__(self):
        return (type(self), (self.message, self.path, self.line, self.column))
