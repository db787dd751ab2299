"""Breeder description lines: one line = one child of the next generation.

The genetic-breeder file (paper, section 4) ends with the number of equations in the next
generation and one description line per child.  The paper shows ``m2`` (a mutation of equation
2) and ``c1,2`` (a cross-over of equations 1 and 2); we add the extensions its section 5 asks
for.  Equation numbers are 1-based, as in the paper.

========================  ==========================================================
line                      child
========================  ==========================================================
``m<i>``                  a mutation of equation i
``c<i>,<j>``              a cross-over of i and j: parent i's tree with a subtree of j's
                          (the first offspring of the paper's swap)
``k<i>``                  equation i kept unchanged (elitism)
``n``                     a new random equation
``b<i>,<j>``              a blend of i and j (even weights)
``b<i>,<j>,<w>``          a blend of i and j with weight w (a finite decimal number)
========================  ==========================================================

Spaces around the commas are allowed; nothing else may follow on the line except a ``#``
comment.  The operations themselves are carried out by :func:`ga.breed.breed`.

Examples
--------
>>> from ga.description import parse_breed_op
>>> op = parse_breed_op("c1,2")
>>> op
BreedOp(op='c', parents=(1, 2), weight=None)
>>> str(op), str(parse_breed_op("b3, 1, 0.25"))
('c1,2', 'b3,1,0.25')
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

from .errors import FormatError

__all__ = ["BreedOp", "parse_breed_op", "BREED_OP_ARITY"]

#: Number of parents each operation takes.
BREED_OP_ARITY = {"m": 1, "c": 2, "k": 1, "n": 0, "b": 2}

_INDEX = re.compile(r"[0-9]{1,9}")
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]{1,4})?")
_EXPECTED = "expected m<i>, c<i>,<j>, k<i>, n, b<i>,<j> or b<i>,<j>,<w> (e.g. m2, c1,2)"


class BreedOp(NamedTuple):
    """One breeder description line.

    Parameters
    ----------
    op : str
        ``"m"``, ``"c"``, ``"k"``, ``"n"`` or ``"b"``.
    parents : tuple of int
        1-based equation numbers (one for m and k, two for c and b, none for n).
    weight : float or None
        Blend weight for ``b<i>,<j>,<w>``; None otherwise.
    """

    op: str
    parents: tuple[int, ...] = ()
    weight: float | None = None

    def __str__(self) -> str:
        text = self.op + ",".join(str(int(p)) for p in self.parents)
        if self.weight is not None:
            text += "," + repr(float(self.weight))
        return text


def parse_breed_op(
    text: str,
    *,
    n_equations: int | None = None,
    path: str | None = None,
    line: int = 0,
    column: int = 1,
) -> BreedOp:
    """Parse one description line such as ``"m2"`` or ``"c1,2"``.

    Parameters
    ----------
    text : str
        The line (a trailing ``# comment`` is ignored).
    n_equations : int, optional
        If given, parent numbers must lie in ``1..n_equations``.
    path, line, column : optional
        Where ``text[0]`` stands, for error messages.

    Returns
    -------
    BreedOp
        ``str(result)`` gives the line back in canonical form.

    Raises
    ------
    FormatError
        Unknown operation, wrong number of parents, a parent number out of range, or a bad
        weight; the column points at the offending character.
    """
    body = text.split("#", 1)[0]
    stripped = body.lstrip()
    col0 = column + (len(body) - len(stripped))
    body = stripped.rstrip()
    if not body:
        raise FormatError(f"empty description line; {_EXPECTED}", path, line, col0)
    op = body[0]
    if op not in BREED_OP_ARITY:
        raise FormatError(f"unknown breeder operation {body[:12]!r}; {_EXPECTED}", path, line, col0)
    arity = BREED_OP_ARITY[op]
    fields: list[tuple[str, int]] = []  # (text, column)
    if len(body) > 1:
        start = 1
        for part in body[1:].split(","):
            lead = len(part) - len(part.lstrip())
            fields.append((part.strip(), col0 + start + lead))
            start += len(part) + 1
    max_fields = arity + (1 if op == "b" else 0)
    if not arity and fields:
        raise FormatError(f"'n' takes no equation numbers; {_EXPECTED}", path, line, col0 + 1)
    if len(fields) < arity or len(fields) > max_fields:
        where = fields[max_fields][1] if len(fields) > max_fields else col0 + len(body)
        want = f"{arity} equation number{'s' if arity > 1 else ''}" + (" and an optional weight" if op == "b" else "")
        raise FormatError(f"{op!r} takes {want}, got {len(fields)} field(s); {_EXPECTED}", path, line, where)
    parents = []
    for value, col in fields[:arity]:
        if not _INDEX.fullmatch(value):
            raise FormatError(f"expected an equation number (1, 2, ...), found {value[:12]!r}", path, line, col)
        number = int(value)
        if number < 1 or (n_equations is not None and number > n_equations):
            limit = f"1..{n_equations}" if n_equations is not None else "1 or more"
            raise FormatError(f"equation number {number} out of range; expected {limit}", path, line, col)
        parents.append(number)
    weight = None
    if len(fields) > arity:
        value, col = fields[arity]
        if not _NUMBER.fullmatch(value) or not math.isfinite(float(value)):
            raise FormatError(f"expected a finite blend weight such as 0.25, found {value[:12]!r}", path, line, col)
        weight = float(value)
    return BreedOp(op, tuple(parents), weight)
