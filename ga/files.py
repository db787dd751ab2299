"""The paper's two file formats: equation-renderer input and genetic-breeder input.

Jones (section 4) gives one example of each (shipped verbatim as
``examples/data/paper_renderer.txt`` and ``examples/data/paper_breeder.txt``).  Both are
line-oriented: one item per line, a ``#`` starts a comment that runs to the end of the line,
and blank or comment-only lines are skipped anywhere.

Equation-renderer file
----------------------
::

    60 60 60       # voxel grid size nx ny nz (each 2..4096)
    10 10          # display layout: rows columns of the contact sheet
    3              # constants in the first equation
    12             # a1
    5              # a2
    4              # a3
    xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2
    *zz*-*-        # the equation in postfix, here continued over two lines
    ...            # more equations (constant count, values, postfix) up to the end of file

The format has no equation count: equations run to the end of the file.  The layout line
gives the sheet, not the count – the paper's own example asks for a 10×10 sheet and prints one
equation followed by ``...`` – so a file may hold **fewer** equations than ``rows * columns``
(empty cells stay blank), never more, and at least one.

Genetic-breeder file
--------------------
::

    2              # number of equations
    4              # constants in the first equation
    3              # a0 ... then the values, one a line
    ...
    xx*a0*yy*a1*+zz*a2*-a3+
    3              # constants in the second equation: a4, a5, a6
    ...
    2              # equations in the next generation
    m2             # one description line per child (see ga.description)
    c1,2

Rules that make both of the paper's examples readable
-----------------------------------------------------
- **Constant numbering** (rule C).  Constants are numbered through the *whole file*, in the
  order their values appear; an equation may use only its own constants.  The genetic-breeder
  format counts from ``a0`` (the paper's example: the first equation's four values are
  ``a0``..``a3`` – its comments' "constant 1 (a1)" are comments – and the torus's three are
  ``a4``..``a6``); the equation-renderer format counts from ``a1`` (the paper's example:
  ``a1``..``a3``).  Readers and writers take ``constant_base=`` to override.
- **Continuation lines** (rule L).  An equation's postfix continues onto the next line while
  two or more operands are pending (the paper's breeder torus ``...a5a5`` / ``*zz*-*--`` is
  read this way), and also when the next line starts with an operator ``+ - * / ^ ~`` that is
  not the sign of a number (so a final ``-`` on a line of its own still negates).  Otherwise it
  ends at the end of the line where exactly one operand is left.  No other item of either
  format can start with such an operator, so the rule is unambiguous.
- **Unary minus** (rule U, see :mod:`ga.postfix`): a ``-`` that finds a single operand negates
  it, so the breeder torus's last ``-`` negates the torus.

Our extension: the ``domain`` line
----------------------------------
``domain xmin xmax ymin ymax zmin zmax`` (six finite numbers, min < max on each axis, world
units) gives the box that is voxelised.  The paper's files do without it (then the renderer's
default box applies, ``dsr.DEFAULT_DOMAIN``).  It may stand

- as the **file's** domain: in an equation-renderer file directly after the grid-size line
  (before the layout line); in a genetic-breeder file as the very first line (before the number
  of equations);
- as **one equation's** domain: directly before that equation's constant count (overrides the
  file's domain for that equation only).

At most one domain line in each of these places.

Limits and errors
-----------------
Every problem raises :class:`ga.errors.FormatError` naming file, line and column and saying
what was expected: bad UTF-8 or NUL bytes (binary files), an empty or truncated file, lines
longer than :data:`MAX_LINE_CHARS`, files larger than :data:`MAX_FILE_BYTES`, wrong or
out-of-range counts, non-numeric or non-finite constants, undefined constants, bad postfix,
bad description lines, and anything after the last item.

Examples
--------
>>> import ga.files as files
>>> text = "20 20 20\\n1 1\\n1\\n1.5\\nxx*yy*+zz*+a1-\\n"
>>> f = files.parse_equation_text(text)
>>> f.grid, f.layout, len(f.equations), f.equations[0].constants
((20, 20, 20), (1, 1), 1, {'a1': 1.5})
>>> print(files.format_equation_file(f.equations, grid=20, comments=False), end="")
20 20 20
1 1
1
1.5
xx*yy*+zz*+a1-
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Iterable, Sequence

from .atomic import atomic_write_text
from .description import BreedOp, parse_breed_op
from .errors import FormatError
from .postfix import PostfixParser, to_postfix
from .tree import Expr, Node

__all__ = [
    "EquationFile",
    "BreederFile",
    "read_equation_file",
    "write_equation_file",
    "read_breeder_file",
    "write_breeder_file",
    "read_file",
    "parse_equation_text",
    "parse_breeder_text",
    "parse_text",
    "format_equation_file",
    "format_breeder_file",
    "number_constants",
    "sniff_format",
    "MAX_FILE_BYTES",
    "MAX_LINE_CHARS",
    "MAX_GRID",
    "RENDERER_CONSTANT_BASE",
    "BREEDER_CONSTANT_BASE",
    "NUMBERINGS",
]

#: Files larger than this are refused (bytes).
MAX_FILE_BYTES = 64 * 1024 * 1024
#: Lines longer than this are refused (characters); a 100,000-node chain fits on one line.
MAX_LINE_CHARS = 1 << 20
#: Largest voxel grid size per axis.
MAX_GRID = 4096
#: Largest number of equations, constants per equation, or description lines.
MAX_COUNT = 1_000_000
#: First constant number in equation-renderer files (``a1``), as in the paper's example.
RENDERER_CONSTANT_BASE = 1
#: First constant number in genetic-breeder files (``a0``), as in the paper's example.
BREEDER_CONSTANT_BASE = 0

Domain = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]

#: The readings of constant names (issue 12, part 7): ``"file"`` – the paper's, numbered through
#: the whole file from the format's base (rule C); ``"equation"`` – every equation's own
#: constants are ``a1, a2, …`` (what a user writing a file by hand, or the breeder example's
#: comments "Constants in first equation … # a1", naturally does); ``"auto"`` – the one reading
#: under which every equation's constants are defined, the paper's when both are.  Writing always
#: uses the file-wide numbering.
NUMBERINGS = ("file", "equation", "auto")

_INT = re.compile(r"\+?[0-9]{1,12}")
_FLOAT = re.compile(
    r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
    r"|0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)[pP][+-]?[0-9]+)"
)
_WRAP = 72


# -- results ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class EquationFile:
    """An equation-renderer file.

    Attributes
    ----------
    grid : (nx, ny, nz) tuple of int
        Voxel grid size.
    layout : (rows, columns) tuple of int
        Display layout of the contact sheet; ``rows * columns >= len(equations)``.
    equations : tuple of Expr
        In file order; constants named as in the file (``a1``, ``a2``, ...).
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)) or None
        The file's ``domain`` line (our extension); None when absent (the paper's files).
    domains : tuple of (domain or None)
        Per-equation ``domain`` lines, one entry per equation (None where absent).
    numbering : {"file", "equation"}
        The reading of the constant names that was used (see :data:`NUMBERINGS`).
    """

    grid: tuple[int, int, int]
    layout: tuple[int, int]
    equations: tuple[Expr, ...]
    domain: Domain | None = None
    domains: tuple[Domain | None, ...] = field(default=())
    numbering: str = "file"

    def domain_of(self, index: int) -> Domain | None:
        """The domain that applies to equation ``index`` (0-based): its own, else the file's."""
        own = self.domains[index] if index < len(self.domains) else None
        return own if own is not None else self.domain


@dataclass(frozen=True)
class BreederFile:
    """A genetic-breeder file.

    Attributes
    ----------
    equations : tuple of Expr
        The current generation, in file order (description lines refer to them as 1, 2, ...).
    description : tuple of BreedOp
        One per child of the next generation.
    domain : domain or None
        The file's ``domain`` line (our extension), None when absent.
    domains : tuple of (domain or None)
        Per-equation ``domain`` lines.
    numbering : {"file", "equation"}
        The reading of the constant names that was used (see :data:`NUMBERINGS`).
    """

    equations: tuple[Expr, ...]
    description: tuple[BreedOp, ...]
    domain: Domain | None = None
    domains: tuple[Domain | None, ...] = field(default=())
    numbering: str = "file"

    def domain_of(self, index: int) -> Domain | None:
        """The domain that applies to equation ``index`` (0-based): its own, else the file's."""
        own = self.domains[index] if index < len(self.domains) else None
        return own if own is not None else self.domain


# -- reading: lines ---------------------------------------------------------------------------

#: First bytes of files given by mistake for an equation file: named, rather than reported as
#: "invalid UTF-8 byte 0x89".
_NOT_EQUATIONS = (
    (b"\xff\xfe", "UTF-16 text (save it as UTF-8)"), (b"\xfe\xff", "UTF-16 text (save it as UTF-8)"),
    (b"\x89PNG\r\n\x1a\n", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"), (b"GIF8", "a GIF image"),
    (b"%PDF", "a PDF document"), (b"PK\x03\x04", "a zip archive"), (b"\x1f\x8b", "gzip-compressed data"),
    (b"\x93NUMPY", "a NumPy .npy array (a volume: workbench render/validate/inspect take it with --iso)"),
    (b"NRRD000", "a NRRD volume"), (b"# vtk DataFile", "a legacy VTK file"),
)


def _decode(data, path: str) -> list[str]:
    kind = None
    if isinstance(data, str):
        text = data
    else:
        data = bytes(data)
        if len(data) > MAX_FILE_BYTES:
            raise FormatError(
                f"file is {len(data)} bytes; at most {MAX_FILE_BYTES} expected for an equation file",
                path,
                1,
                1,
            )
        kind = next((what for magic, what in _NOT_EQUATIONS if data.startswith(magic)), None)
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            if kind is not None:
                raise FormatError(f"this is {kind}, not an equation file "
                                  f"(invalid UTF-8 byte 0x{data[exc.start]:02x})", path, 1, 1) from None
            line = data.count(b"\n", 0, exc.start) + 1
            column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
            raise FormatError(
                f"invalid UTF-8 byte 0x{data[exc.start]:02x} (a binary file?); expected a text file",
                path,
                line,
                column,
            ) from None
    if len(text) > MAX_FILE_BYTES:
        raise FormatError(f"file is {len(text)} characters; at most {MAX_FILE_BYTES} expected", path, 1, 1)
    if text.startswith("\ufeff"):
        text = text[1:]
    elif kind is not None:
        raise FormatError(f"this is {kind}, not an equation file", path, 1, 1)
    lines = text.split("\n")
    for number, line in enumerate(lines, 1):
        if len(line) > MAX_LINE_CHARS:
            raise FormatError(
                f"line is {len(line)} characters long; at most {MAX_LINE_CHARS} expected",
                path,
                number,
                MAX_LINE_CHARS + 1,
            )
        nul = line.find("\x00")
        if nul >= 0:
            raise FormatError("NUL byte (a binary file?); expected a text file", path, number, nul + 1)
    return [line[:-1] if line.endswith("\r") else line for line in lines]


def _show(token: str) -> str:
    return repr(token if len(token) <= 24 else token[:21] + "...")


class _Reader:
    """A cursor over the content lines of a file (comments and blank lines skipped)."""

    def __init__(self, data, path: str | None):
        self.path = os.fspath(path) if path is not None else "<string>"
        self.lines = _decode(data, self.path)
        self.index = 0  # next raw line to look at

    # position just after the last line, for end-of-file errors
    def _eof(self, expected: str) -> FormatError:
        last = len(self.lines)
        while last > 1 and not self.lines[last - 1].strip():
            last -= 1
        column = len(self.lines[last - 1]) + 1 if self.lines else 1
        if not any(self._code(line).strip() for line in self.lines):
            return FormatError(f"empty file; expected {expected}", self.path, 1, 1)
        return FormatError(f"unexpected end of file (truncated?); expected {expected}", self.path, last, column)

    @staticmethod
    def _code(line: str) -> str:
        cut = line.find("#")
        return line if cut < 0 else line[:cut]

    def peek(self) -> tuple[int, str] | None:
        """(line number, text before any comment) of the next content line, or None at EOF."""
        while self.index < len(self.lines):
            code = self._code(self.lines[self.index])
            if code.strip():
                return self.index + 1, code
            self.index += 1
        return None

    def next(self, expected: str) -> tuple[int, str]:
        item = self.peek()
        if item is None:
            raise self._eof(expected)
        self.index += 1
        return item

    def raw(self, number: int) -> str:
        return self.lines[number - 1]

    @staticmethod
    def tokens(code: str) -> list[tuple[str, int]]:
        return [(m.group(), m.start() + 1) for m in re.finditer(r"\S+", code)]

    def ints(self, count: int, expected: str, low: int, high: int) -> tuple[list[int], int, str]:
        number, code = self.next(expected)
        toks = self.tokens(code)
        values = []
        for k, (tok, col) in enumerate(toks):
            if k >= count:
                raise FormatError(
                    f"extra {_show(tok)}; expected {expected} ({count} integer{'s' if count > 1 else ''})",
                    self.path,
                    number,
                    col,
                )
            if not _INT.fullmatch(tok):
                raise FormatError(f"expected {expected} (an integer), found {_show(tok)}", self.path, number, col)
            value = int(tok)
            if not low <= value <= high:
                raise FormatError(
                    f"{expected} {value} out of range; expected {low}..{high}", self.path, number, col
                )
            values.append(value)
        if len(values) < count:
            col = len(code.rstrip()) + 1
            raise FormatError(
                f"expected {expected}: {count} integers, found {len(values)}", self.path, number, col
            )
        return values, number, code

    def number(self, expected: str) -> float:
        number, code = self.next(expected)
        toks = self.tokens(code)
        tok, col = toks[0]
        if len(toks) > 1:
            raise FormatError(f"extra {_show(toks[1][0])}; expected only {expected}", self.path, number, toks[1][1])
        value = _parse_float(tok)
        if value is None:
            raise FormatError(f"expected {expected} (a number such as 0.9), found {_show(tok)}", self.path, number, col)
        if not math.isfinite(value):
            raise FormatError(f"{expected} {tok} is not finite; expected a finite number", self.path, number, col)
        return value

    def maybe_domain(self) -> Domain | None:
        item = self.peek()
        if item is None:
            return None
        number, code = item
        toks = self.tokens(code)
        if toks[0][0] != "domain":
            return None
        self.index += 1
        return _parse_domain(toks, self.path, number, code)

    def expect_end(self, after: str) -> None:
        item = self.peek()
        if item is not None:
            number, code = item
            tok, col = self.tokens(code)[0]
            raise FormatError(f"unexpected {_show(tok)} after {after}; expected the end of the file", self.path, number, col)


def _looks_like_item(token: str) -> bool:
    """True for a line start that cannot be postfix: a number or a ``domain`` line."""
    return (
        token == "domain"
        or token[0].isdigit()
        or (len(token) > 1 and token[0] in "+-." and (token[1].isdigit() or token[1] == "."))
    )


def _continues(token: str) -> bool:
    """True if a line starting with ``token`` continues a complete-looking expression (rule L)."""
    return token[0] in "+-*/^~" and not _looks_like_item(token)


def _parse_float(token: str) -> float | None:
    if not _FLOAT.fullmatch(token):
        return None
    if "x" in token or "X" in token:
        return float.fromhex(token)
    return float(token)


def _parse_domain(toks, path: str, number: int, code: str) -> Domain:
    values = []
    for tok, col in toks[1:]:
        if len(values) == 6:
            raise FormatError(f"extra {_show(tok)}; expected 'domain xmin xmax ymin ymax zmin zmax'", path, number, col)
        value = _parse_float(tok)
        if value is None or not math.isfinite(value):
            raise FormatError(f"expected a finite number in the domain line, found {_show(tok)}", path, number, col)
        values.append((value, col))
    if len(values) < 6:
        raise FormatError(
            f"domain line has {len(values)} numbers; expected 'domain xmin xmax ymin ymax zmin zmax'",
            path,
            number,
            len(code.rstrip()) + 1,
        )
    box = []
    for axis, name in enumerate("xyz"):
        (lo, _), (hi, col) = values[2 * axis], values[2 * axis + 1]
        if not lo < hi:
            raise FormatError(f"domain {name}max {hi!r} must be greater than {name}min {lo!r}", path, number, col)
        box.append((lo, hi))
    return tuple(box)  # type: ignore[return-value]


# -- reading: equations -----------------------------------------------------------------------


class _Constants:
    """The constants of a file, numbered globally (rule C); lookups limited to one equation."""

    def __init__(self, base: int, per_equation: bool = False):
        self.base = base
        self.next = base
        self.per_equation = per_equation
        self.owner: dict[str, int] = {}

    def lookup_for(self, equation: int, first: int, values: list[float]):
        names = {f"a{first + k}": v for k, v in enumerate(values)}
        if values:
            own = f"a{first}" if len(values) == 1 else f"a{first}..a{first + len(values) - 1}"
            own = f"equation {equation} defines {own}"
        else:
            own = f"equation {equation} defines no constants"

        def lookup(name: str) -> float:
            try:
                return names[name]
            except KeyError:
                other = self.owner.get(name)
                if other is not None:
                    raise KeyError(f"{name} belongs to equation {other}; {own}") from None
                raise KeyError(own) from None

        return lookup


def _read_equation(reader: _Reader, table: _Constants, equation: int) -> Expr:
    (count,), number, _ = reader.ints(1, f"the number of constants in equation {equation}", 0, MAX_COUNT)
    if table.per_equation:
        table.next = 1  # "equation" numbering: every equation's constants are a1, a2, ...
        table.owner.clear()
    first = table.next
    values = []
    for k in range(count):
        name = f"a{first + k}"
        values.append(reader.number(f"the value of constant {name} ({k + 1} of {count} in equation {equation})"))
    table.next += count
    parser = PostfixParser(table.lookup_for(equation, first, values), reader.path)
    expected = f"the postfix expression of equation {equation}"
    number, code = reader.next(expected)
    tok, col = reader.tokens(code)[0]
    if _looks_like_item(tok):
        raise FormatError(
            f"expected {expected}, found {_show(tok)} (does the count of {count} constant"
            f"{'s' if count != 1 else ''} match the values given?)",
            reader.path,
            number,
            col,
        )
    while True:
        try:
            parser.feed(reader.raw(number), number, 1)
        except FormatError as exc:
            raise FormatError(f"equation {equation}: {exc.message}", exc.path, exc.line, exc.column) from None
        item = reader.peek()
        if parser.depth == 1:
            # Complete – unless the next line starts with an operator that is no number's sign
            # (e.g. a final unary '-' put on a line of its own): that continues the equation.
            if item is None or not _continues(reader.tokens(item[1])[0][0]):
                break
            number, _code = reader.next(expected)
            continue
        if item is None or _looks_like_item(reader.tokens(item[1])[0][0]):
            # The expression is incomplete and what follows is not postfix: report it here,
            # at the end of the expression, rather than as a bad token on the next line.
            end = len(reader.raw(number).split("#", 1)[0].rstrip()) + 1
            raise FormatError(
                f"equation {equation} is incomplete: {parser.depth} operands are left on the "
                f"stack at the end of line {number}; expected {parser.depth - 1} more binary "
                "operator(s) on this or a continuation line",
                reader.path,
                number,
                end,
            )
        number, _code = reader.next(expected)
    for k in range(count):
        table.owner[f"a{first + k}"] = equation
    return parser.finish()


def _check_base(base: int | None, default: int) -> int:
    base = default if base is None else int(base)
    if base < 0:
        raise ValueError(f"constant_base must be >= 0, got {base}")
    return base


def _check_numbering(numbering: str) -> str:
    if numbering not in NUMBERINGS:
        raise ValueError(f"numbering must be one of {NUMBERINGS}, got {numbering!r}")
    return numbering


def _with_numbering(parse, data, path, constant_base, numbering: str):
    """``parse`` under the reading ``numbering`` asks for; ``auto`` tries the paper's first."""
    numbering = _check_numbering(numbering)
    if numbering != "auto":
        return parse(data, path, constant_base, numbering == "equation")
    try:
        return parse(data, path, constant_base, False)
    except FormatError as first:
        try:
            return parse(data, path, constant_base, True)
        except FormatError:
            raise first from None  # neither reading fits: report the paper's


def parse_equation_text(data, path=None, *, constant_base: int | None = None,
                        numbering: str = "file") -> EquationFile:
    """Read an equation-renderer file from ``str`` or ``bytes`` (see the module docstring).

    Parameters
    ----------
    data : str or bytes
        The file's contents (bytes must be UTF-8).
    path : str, optional
        Shown in error messages.
    constant_base : int, default: RENDERER_CONSTANT_BASE (1)
        Number of the file's first constant (``"file"`` numbering).
    numbering : {"file", "equation", "auto"}, default: "file"
        How constant names are read (:data:`NUMBERINGS`); the result's ``numbering`` says
        which reading was used.

    Returns
    -------
    EquationFile

    Raises
    ------
    FormatError
    """
    return _with_numbering(_parse_equation_text, data, path, constant_base, numbering)


def _parse_equation_text(data, path, constant_base, per_equation: bool) -> EquationFile:
    reader = _Reader(data, path)
    base = _check_base(constant_base, RENDERER_CONSTANT_BASE)
    try:
        grid, _, _ = reader.ints(3, "the voxel grid size 'nx ny nz'", 2, MAX_GRID)
    except FormatError as exc:
        # One integer on the first line is how a genetic-breeder file starts: say so, since the
        # user most likely gave the breeder's input where its output was wanted.
        try:
            kind = sniff_format(data, path)
        except FormatError:
            kind = None
        if kind == "breeder":
            raise FormatError("a genetic-breeder file (its first line is the number of equations); expected "
                              "an equation-renderer file, which starts with the voxel grid size 'nx ny nz' "
                              "(`workbench breed FILE -o NEXT` makes one)", exc.path, exc.line, 1) from None
        raise
    domain = reader.maybe_domain()
    (rows, cols), number, _ = reader.ints(2, "the display layout 'rows columns'", 1, 100_000)
    cells = rows * cols
    table = _Constants(base, per_equation)
    equations: list[Expr] = []
    domains: list[Domain | None] = []
    while True:
        own = reader.maybe_domain()
        item = reader.peek()
        if item is None:
            if own is not None or not equations:
                raise reader._eof(f"equation {len(equations) + 1} (its number of constants)")
            break
        if len(equations) == cells:
            raise FormatError(
                f"the layout {rows}x{cols} shows {cells} equation{'s' if cells > 1 else ''}; "
                f"expected the end of the file, found equation {cells + 1}",
                reader.path,
                item[0],
                reader.tokens(item[1])[0][1],
            )
        if len(equations) >= MAX_COUNT:
            raise FormatError(f"more than {MAX_COUNT} equations", reader.path, item[0], 1)
        equations.append(_read_equation(reader, table, len(equations) + 1))
        domains.append(own)
    return EquationFile(tuple(grid), (rows, cols), tuple(equations), domain, tuple(domains),  # type: ignore[arg-type]
                        "equation" if per_equation else "file")


def parse_breeder_text(data, path=None, *, constant_base: int | None = None,
                       numbering: str = "file") -> BreederFile:
    """Read a genetic-breeder file from ``str`` or ``bytes`` (see the module docstring).

    Parameters
    ----------
    data : str or bytes
        The file's contents (bytes must be UTF-8).
    path : str, optional
        Shown in error messages.
    constant_base : int, default: BREEDER_CONSTANT_BASE (0)
        Number of the file's first constant (``"file"`` numbering).
    numbering : {"file", "equation", "auto"}, default: "file"
        How constant names are read (:data:`NUMBERINGS`).

    Returns
    -------
    BreederFile

    Raises
    ------
    FormatError
    """
    return _with_numbering(_parse_breeder_text, data, path, constant_base, numbering)


def _parse_breeder_text(data, path, constant_base, per_equation: bool) -> BreederFile:
    reader = _Reader(data, path)
    base = _check_base(constant_base, BREEDER_CONSTANT_BASE)
    domain = reader.maybe_domain()
    (n,), _, _ = reader.ints(1, "the number of equations", 1, MAX_COUNT)
    table = _Constants(base, per_equation)
    equations: list[Expr] = []
    domains: list[Domain | None] = []
    for k in range(n):
        domains.append(reader.maybe_domain())
        equations.append(_read_equation(reader, table, k + 1))
    (m,), _, _ = reader.ints(1, "the number of equations in the next generation", 0, MAX_COUNT)
    description = []
    for k in range(m):
        number, code = reader.next(f"description line {k + 1} of {m} (e.g. m2 or c1,2)")
        description.append(parse_breed_op(code, n_equations=n, path=reader.path, line=number, column=1))
    reader.expect_end(f"the {m} description line{'s' if m != 1 else ''}")
    return BreederFile(tuple(equations), tuple(description), domain, tuple(domains),
                       "equation" if per_equation else "file")


def sniff_format(data, path=None) -> str:
    """``"renderer"`` or ``"breeder"``, from the first content line of a file.

    A renderer file starts with the three grid sizes, a breeder file with one count (or with a
    ``domain`` line).  Raises :class:`FormatError` if it is neither.
    """
    reader = _Reader(data, path)
    number, code = reader.next("the voxel grid size 'nx ny nz' or the number of equations")
    toks = reader.tokens(code)
    if toks[0][0] == "domain" or len(toks) == 1:
        return "breeder"
    if len(toks) == 3:
        return "renderer"
    raise FormatError(
        f"expected the voxel grid size 'nx ny nz' (equation-renderer file) or the number of "
        f"equations (genetic-breeder file), found {len(toks)} items",
        reader.path,
        number,
        toks[0][1],
    )


def parse_text(data, path=None, *, numbering: str = "file") -> EquationFile | BreederFile:
    """Read either format, telling them apart with :func:`sniff_format`."""
    if sniff_format(data, path) == "renderer":
        return parse_equation_text(data, path, numbering=numbering)
    return parse_breeder_text(data, path, numbering=numbering)


def _read_bytes(path) -> bytes:
    path = os.fspath(path)
    with open(path, "rb") as handle:
        data = handle.read(MAX_FILE_BYTES + 1)
    return data


def read_equation_file(path, *, constant_base: int | None = None, numbering: str = "file") -> EquationFile:
    """Read an equation-renderer file (grid size, layout, equations; see the module docstring).

    Raises
    ------
    FormatError
        For any bad content; ``OSError`` (e.g. FileNotFoundError) if the file cannot be read.
    """
    return parse_equation_text(_read_bytes(path), os.fspath(path), constant_base=constant_base,
                               numbering=numbering)


def read_breeder_file(path, *, constant_base: int | None = None, numbering: str = "file") -> BreederFile:
    """Read a genetic-breeder file (equations, next-generation count, description lines)."""
    return parse_breeder_text(_read_bytes(path), os.fspath(path), constant_base=constant_base,
                              numbering=numbering)


def read_file(path, *, numbering: str = "file") -> EquationFile | BreederFile:
    """Read a file of either format (see :func:`sniff_format`); ``numbering`` as in
    :func:`parse_equation_text`."""
    return parse_text(_read_bytes(path), os.fspath(path), numbering=numbering)


# -- writing ----------------------------------------------------------------------------------


def number_constants(equations: Iterable[Expr], base: int) -> list[Expr]:
    """The equations with constants renamed ``a<base>``, ``a<base+1>``, ... through the list.

    This is exactly how the writers name constants (rule C), so reading a written file gives
    ``number_constants(equations, base)`` back.  Within one equation, leaves that share a name
    keep sharing it; an equation whose names are inconsistent (one name, two values) is first
    renamed by value (:meth:`ga.Expr.renamed_constants`).
    """
    out = []
    k = int(base)
    for expr in equations:
        if not isinstance(expr, Expr):
            raise TypeError(f"expected ga.Expr, not {type(expr).__name__}")
        if not expr.has_consistent_constants():
            expr = expr.renamed_constants()
        names: dict[str, str] = {}
        nodes = []
        for node in expr.nodes:
            if node.kind == "const":
                new = names.get(node.name)
                if new is None:
                    new = names[node.name] = f"a{k}"
                    k += 1
                node = Node("const", new, node.value)
            nodes.append(node)
        out.append(Expr(nodes, _trusted=True))
    return out


def _format_domain(domain) -> str:
    box = _check_domain(domain)
    return "domain " + " ".join(repr(v) for pair in box for v in pair)


def _check_domain(domain) -> Domain:
    try:
        flat = [float(v) for pair in domain for v in pair]
    except TypeError:
        flat = [float(v) for v in domain]
    if len(flat) != 6 or not all(math.isfinite(v) for v in flat):
        raise ValueError(f"domain must be ((xmin, xmax), (ymin, ymax), (zmin, zmax)), finite; got {domain!r}")
    box = tuple((flat[2 * i], flat[2 * i + 1]) for i in range(3))
    if not all(lo < hi for lo, hi in box):
        raise ValueError(f"domain needs min < max on every axis, got {box}")
    return box  # type: ignore[return-value]


def _equation_lines(expr: Expr, index: int, comments: bool) -> list[str]:
    constants = expr.constants
    for name, value in constants.items():
        if not math.isfinite(value):
            raise ValueError(f"equation {index}: constant {name} = {value!r} is not finite; files need finite numbers")
    lines = [_line(str(len(constants)), f"Constants in equation {index}", comments)]
    lines += [_line(repr(float(v)), name, comments) for name, v in constants.items()]
    lines += to_postfix(expr, width=_WRAP).split("\n")
    return lines


def _line(item: str, comment: str, comments: bool) -> str:
    return f"{item:<15} # {comment}" if comments else item


def _grid3(grid) -> tuple[int, int, int]:
    if isinstance(grid, (int,)) and not isinstance(grid, bool):
        grid = (grid,) * 3
    grid = tuple(int(g) for g in grid)
    if len(grid) != 3 or not all(2 <= g <= MAX_GRID for g in grid):
        raise ValueError(f"grid must be three integers in 2..{MAX_GRID}, got {grid}")
    return grid  # type: ignore[return-value]


def _domains(domains, n: int) -> list:
    if domains is None:
        return [None] * n
    domains = list(domains)
    if len(domains) != n:
        raise ValueError(f"domains has {len(domains)} entries for {n} equations")
    return domains


def format_equation_file(
    equations: Sequence[Expr],
    *,
    grid=60,
    layout: tuple[int, int] | None = None,
    domain=None,
    domains=None,
    comments: bool = True,
    constant_base: int | None = None,
) -> str:
    """The text of an equation-renderer file (see :func:`write_equation_file`)."""
    equations = list(equations)
    if not equations:
        raise ValueError("an equation-renderer file needs at least one equation")
    grid = _grid3(grid)
    if layout is None:
        cols = math.ceil(math.sqrt(len(equations)))
        layout = (math.ceil(len(equations) / cols), cols)
    rows, cols = (int(v) for v in layout)
    if rows < 1 or cols < 1 or rows * cols < len(equations):
        raise ValueError(f"layout {rows}x{cols} cannot show {len(equations)} equations")
    base = _check_base(constant_base, RENDERER_CONSTANT_BASE)
    lines = [_line(f"{grid[0]} {grid[1]} {grid[2]}", "Size of voxel data set", comments)]
    if domain is not None:
        lines.append(_line(_format_domain(domain), "Domain xmin xmax ymin ymax zmin zmax (extension)", comments))
    lines.append(_line(f"{rows} {cols}", f"Equations to be displayed {rows}x{cols}", comments))
    for k, (expr, own) in enumerate(zip(number_constants(equations, base), _domains(domains, len(equations))), 1):
        if own is not None:
            lines.append(_line(_format_domain(own), f"Domain of equation {k} (extension)", comments))
        lines += _equation_lines(expr, k, comments)
    return "\n".join(lines) + "\n"


def format_breeder_file(
    equations: Sequence[Expr],
    description: Iterable[BreedOp | str],
    *,
    domain=None,
    domains=None,
    comments: bool = True,
    constant_base: int | None = None,
) -> str:
    """The text of a genetic-breeder file (see :func:`write_breeder_file`)."""
    equations = list(equations)
    if not equations:
        raise ValueError("a genetic-breeder file needs at least one equation")
    ops = [parse_breed_op(op) if isinstance(op, str) else BreedOp(*op) for op in description]
    for op in ops:
        parse_breed_op(str(op), n_equations=len(equations))  # validates the parents' range
    base = _check_base(constant_base, BREEDER_CONSTANT_BASE)
    lines = []
    if domain is not None:
        lines.append(_line(_format_domain(domain), "Domain xmin xmax ymin ymax zmin zmax (extension)", comments))
    lines.append(_line(str(len(equations)), "Number of equations", comments))
    for k, (expr, own) in enumerate(zip(number_constants(equations, base), _domains(domains, len(equations))), 1):
        if own is not None:
            lines.append(_line(_format_domain(own), f"Domain of equation {k} (extension)", comments))
        lines += _equation_lines(expr, k, comments)
    lines.append(_line(str(len(ops)), "Equations in next generation", comments))
    lines += [str(op) for op in ops]
    return "\n".join(lines) + "\n"


def write_equation_file(
    path,
    equations: Sequence[Expr],
    *,
    grid=60,
    layout: tuple[int, int] | None = None,
    domain=None,
    domains=None,
    comments: bool = True,
    constant_base: int | None = None,
) -> None:
    """Write an equation-renderer file atomically.

    Parameters
    ----------
    path : str or path-like
        Target file (replaced atomically: readers see the old or the new file).
    equations : sequence of Expr
        At least one.  Constants are renamed ``a1, a2, ...`` through the file
        (:func:`number_constants`); values are written with ``repr`` (exact round trip).
    grid : int or (nx, ny, nz), default: 60
        Voxel grid size.
    layout : (rows, columns), optional
        Default: the smallest near-square sheet that holds all equations.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), optional
        Written as the file's ``domain`` line (our extension); omitted when None.
    domains : sequence of (domain or None), optional
        Per-equation domain lines.
    comments : bool, default: True
        Annotate lines with ``#`` comments like the paper's example.
    constant_base : int, default: 1
        Number of the first constant.

    Raises
    ------
    ValueError
        No equations, a layout too small, a bad grid or domain, or a non-finite constant.
    """
    text = format_equation_file(
        equations, grid=grid, layout=layout, domain=domain, domains=domains, comments=comments,
        constant_base=constant_base,
    )
    atomic_write_text(path, text)


def write_breeder_file(
    path,
    equations: Sequence[Expr],
    description: Iterable[BreedOp | str],
    *,
    domain=None,
    domains=None,
    comments: bool = True,
    constant_base: int | None = None,
) -> None:
    """Write a genetic-breeder file atomically.

    Parameters
    ----------
    path : str or path-like
        Target file.
    equations : sequence of Expr
        The current generation (at least one); constants renamed ``a0, a1, ...`` through the
        file.
    description : iterable of BreedOp or str
        One per child of the next generation, e.g. ``["m2", "c1,2"]``; parents must be in
        ``1..len(equations)``.
    domain, domains, comments, constant_base
        As for :func:`write_equation_file` (constant_base default 0).
    """
    text = format_breeder_file(
        equations, description, domain=domain, domains=domains, comments=comments,
        constant_base=constant_base,
    )
    atomic_write_text(path, text)
