"""The paper's postfix notation: parse and print expression trees.

Jones (section 4) writes every equation in postfix (reverse Polish) notation, e.g. the torus
``xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-``.  This module reads and
writes that notation; :mod:`ga.files` wraps it into the paper's two file formats.

Tokens
------
============  =====================================================================
token         meaning
============  =====================================================================
``x y z``     the free variables (one character each, so ``xx*`` is ``x x *``)
``a<k>``      a named constant: a letter other than x, y, z followed by digits
              (``a0``, ``a12``; the digits are read greedily, so ``a4a4*`` is
              ``a4 a4 *``).  Its value comes from the constants given to the parser.
``+ * / ^``   binary operators (``^`` is power, protected: see :mod:`ga.evaluate`)
``-``         binary subtraction, **or unary negation when only one operand is on the
              stack** (rule U below)
``~``         unary negation, always (our extension; the printer uses it only where
              ``-`` would be read as subtraction)
``# ...``     a comment up to the end of the line
============  =====================================================================

Whitespace separates tokens but is never required.  There are no numeric literals: every
number is a named constant, as in the paper.

Rules that make both of the paper's examples readable
-----------------------------------------------------
U. **A** ``-`` **with a single operand is unary negation.**  Postfix evaluation keeps a stack of
   operands; ``-`` pops two when the stack holds two or more (``a b -`` is ``a - b``) and negates
   the top when it holds exactly one.  The paper's genetic-breeder torus ends in ``*zz*-*--``: the
   first ``-`` is the torus's subtraction, the last one finds a single operand and negates the
   whole torus.  The breeder's torus is therefore ``-T`` where the renderer's is ``T`` =
   (x²+y²+z²−(a²+b²))² − 4a²(b²−z²): the same surface T = 0, with inside and outside swapped.
L. **An expression may continue over several lines** (the paper splits its torus after
   ``a5a5``).  :func:`parse_postfix` reads all of its text as one expression; the file readers
   in :mod:`ga.files` continue an equation while two or more operands are pending or the next
   line starts with an operator, and end it otherwise.  :func:`to_postfix` with ``width`` breaks lines only where two or
   more operands are pending, so its output is read back the same way.
C. **Constant names are looked up, not counted.**  The parser is given the constants either as
   a mapping ``{"a4": 12.0, ...}`` or as a sequence ``[v0, v1, ...]`` where ``a<k>`` is
   ``values[k - base]``.  How a *file* numbers its constants (the breeder example counts from
   ``a0`` through the whole file, the renderer example from ``a1``) is the business of
   :mod:`ga.files`.

Printing
--------
The printers live in :mod:`ga.printing` (which :class:`ga.Expr`'s ``repr`` also uses, so that
``ga.tree`` need not import this module) and are re-exported here.  :func:`to_postfix` writes the paper's compact style (no spaces: ``xx*a1-``), which is
unambiguous because a constant name ends where its digits end and no other token starts with a
digit.  ``to_postfix`` then ``parse_postfix`` with ``expr.constants`` gives back an equal tree
(same structure, names and bit-identical values).  :func:`to_infix` gives a readable infix form
with the parentheses that show the tree's grouping.

Examples
--------
>>> from ga.postfix import parse_postfix, to_postfix, to_infix
>>> e = parse_postfix("xx*yy*+zz*+a1-", {"a1": 1.0})
>>> e.size, e.height
(13, 5)
>>> to_postfix(e)
'xx*yy*+zz*+a1-'
>>> to_infix(e)
'x*x + y*y + z*z - a1'
>>> to_infix(parse_postfix("x-y*", {}))
'-x*y'
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from .errors import FormatError
from .printing import CONSTANT_LETTERS, is_constant_name, to_infix, to_postfix
from .tree import Expr, Node

__all__ = ["parse_postfix", "to_postfix", "to_infix", "PostfixParser", "is_constant_name"]

_OPERATORS = frozenset("+-*/^~")
_VAR = {"x": Node("var", "x"), "y": Node("var", "y"), "z": Node("var", "z")}
_OP_NODE = {op: Node(op) for op in "+-*/^"}
_NEG = Node("neg")
_EXPECTED = "expected x, y, z, a constant such as a1, or an operator + - * / ^ ~"


def _show(token: str) -> str:
    token = token if len(token) <= 24 else token[:21] + "..."
    return repr(token)


class PostfixParser:
    """An incremental postfix reader: feed it lines, then :meth:`finish`.

    Used by :func:`parse_postfix` and by the file readers of :mod:`ga.files`, which need to know
    after each line whether the expression is complete (:attr:`depth` == 1, rule L).

    Parameters
    ----------
    lookup : callable
        ``lookup(name) -> float`` for a constant token; raises :class:`KeyError` (with a message
        saying what is defined) for an unknown one.
    path : str, optional
        File name used in error messages.
    """

    __slots__ = ("_lookup", "path", "nodes", "depth", "_last")

    def __init__(self, lookup, path: str | None = None):
        self._lookup = lookup
        self.path = path
        self.nodes: list[Node] = []
        self.depth = 0  # operands on the stack
        self._last = (0, 0)  # position just after the last token, for end-of-input errors

    def feed(self, text: str, line: int = 1, column: int = 1) -> None:
        """Read the tokens of one line (a ``#`` starts a comment up to the end of the line).

        Parameters
        ----------
        text : str
            One line, without its newline.
        line, column : int
            1-based position of ``text[0]`` in the file, for error messages.

        Raises
        ------
        FormatError
            Unknown token, undefined constant, or an operator without enough operands.
        """
        nodes = self.nodes
        depth = self.depth
        i, n = 0, len(text)
        while i < n:
            c = text[i]
            if c == "#":
                break
            if c in " \t\r\f\v":
                i += 1
                continue
            col = column + i
            if c in _VAR:
                nodes.append(_VAR[c])
                depth += 1
                i += 1
            elif c in _OPERATORS:
                if c == "~" or (c == "-" and depth == 1):
                    if depth < 1:
                        self.depth = depth
                        raise FormatError(
                            f"negation {c!r} needs 1 operand but the stack is empty", self.path, line, col
                        )
                    nodes.append(_NEG)
                else:
                    if depth < 2:
                        self.depth = depth
                        raise FormatError(
                            f"operator {c!r} needs 2 operands but the stack holds {depth}; "
                            "expected an operand (x, y, z or a constant) before it",
                            self.path,
                            line,
                            col,
                        )
                    nodes.append(_OP_NODE[c])
                    depth -= 1
                i += 1
            elif c in CONSTANT_LETTERS:
                j = i + 1
                while j < n and "0" <= text[j] <= "9":
                    j += 1
                name = text[i:j]
                if j == i + 1:
                    self.depth = depth
                    k = j
                    while k < n and not text[k].isspace() and text[k] != "#" and k - i < 24:
                        k += 1
                    raise FormatError(
                        f"unknown token {_show(text[i:k])}; a constant is a letter followed by "
                        f"digits such as a1; {_EXPECTED}",
                        self.path,
                        line,
                        col,
                    )
                try:
                    value = float(self._lookup(name))
                except KeyError as exc:
                    self.depth = depth
                    detail = exc.args[0] if exc.args and isinstance(exc.args[0], str) else ""
                    raise FormatError(
                        f"undefined constant {name}{'; ' + detail if detail else ''}",
                        self.path,
                        line,
                        col,
                    ) from None
                nodes.append(Node("const", name, value))
                depth += 1
                i = j
            else:
                k = i + 1
                while k < n and not text[k].isspace() and text[k] not in "#" and k - i < 24:
                    k += 1
                self.depth = depth
                raise FormatError(f"unknown token {_show(text[i:k])}; {_EXPECTED}", self.path, line, col)
            self._last = (line, column + i)
        self.depth = depth

    def finish(self, line: int | None = None, column: int | None = None) -> Expr:
        """The expression read so far; raises unless exactly one operand is on the stack.

        Parameters
        ----------
        line, column : int, optional
            Position reported for an empty expression or leftover operands (default: just after
            the last token).
        """
        if line is None:
            line, column = self._last
        if not self.nodes:
            raise FormatError(
                "empty expression; expected postfix tokens (x, y, z, constants, operators)",
                self.path,
                line,
                column or 0,
            )
        if self.depth != 1:
            missing = self.depth - 1
            raise FormatError(
                f"expression leaves {self.depth} operands on the stack; expected one – "
                f"{missing} binary operator{'s' if missing > 1 else ''} missing at the end",
                self.path,
                line,
                column or 0,
            )
        return Expr(self.nodes, _trusted=True)


def _make_lookup(constants, base: int):
    if constants is None:
        constants = {}
    if isinstance(constants, Mapping):
        table = dict(constants)

        def lookup(name: str) -> float:
            try:
                return table[name]
            except KeyError:
                names = list(table)
                shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
                raise KeyError(f"defined: {shown}" if names else "no constants are defined") from None

        return lookup
    if isinstance(constants, (str, bytes)) or not isinstance(constants, Sequence):
        raise TypeError("constants must be a mapping name -> value or a sequence of values")
    values = list(constants)

    def lookup(name: str) -> float:
        if name[0] == "a" and len(name) < 20:
            k = int(name[1:]) - base
            if 0 <= k < len(values):
                return values[k]
        if not values:
            raise KeyError("no constants are defined")
        raise KeyError(f"defined: a{base}..a{base + len(values) - 1}")

    return lookup


def parse_postfix(
    text: str,
    constants: Mapping[str, float] | Sequence[float] | None = None,
    *,
    path: str | None = None,
    line: int = 1,
    column: int = 1,
    base: int = 0,
) -> Expr:
    """Parse one expression in the paper's postfix notation.

    Parameters
    ----------
    text : str
        The expression; it may span several lines and hold ``#`` comments.  Rule U applies: a
        ``-`` with a single operand on the stack is unary negation.
    constants : mapping or sequence of float, optional
        Values of the constants: ``{"a4": 12.0}`` (any names of the form letter+digits), or a
        sequence where ``a<k>`` is ``constants[k - base]``.
    path : str, optional
        File name for error messages (``"<string>"`` if omitted).
    line, column : int, default: 1
        Position of ``text[0]`` in that file; columns restart at 1 on later lines.
    base : int, default: 0
        Index of the first constant when ``constants`` is a sequence (the paper's breeder files
        count from ``a0``, its renderer files from ``a1``).

    Returns
    -------
    Expr
        The tree; constant nodes carry the token's name and the looked-up value.

    Raises
    ------
    FormatError
        Unknown token, undefined constant, an operator without enough operands, operands left
        over at the end, or an empty expression.  ``str(error)`` is ``path:line:column: msg``.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be str, not {type(text).__name__}")
    parser = PostfixParser(_make_lookup(constants, base), path)
    lines = text.split("\n")
    for offset, chunk in enumerate(lines):
        parser.feed(chunk, line + offset, column if offset == 0 else 1)
    if not parser.nodes:
        last = lines[-1]
        return parser.finish(line + len(lines) - 1, (column if len(lines) == 1 else 1) + len(last))
    return parser.finish()
