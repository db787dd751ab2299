"""Expression trees for implicit functions f(x, y, z).

An :class:`Expr` is an immutable tree stored as a flat tuple of :class:`Node` in **postfix
order** – the order of the paper's notation (section 4).  A subtree is a contiguous slice ending
at its root, so copying, crossover and mutation are tuple slicing and every traversal is a loop
over the tuple: there is no recursion anywhere and no depth limit (a 100,000-node chain is fine).

Because an ``Expr`` is immutable, a "copy" can never share mutable state with its original:
every edit (:meth:`Expr.replace_subtree`, :meth:`Expr.replace_node`) returns a new tree.

Node kinds
----------
========  =======  ======================================================
kind      arity    meaning
========  =======  ======================================================
``const`` 0        a named constant ``name`` with float ``value``
``var``   0        one of the free variables ``x``, ``y``, ``z``
``neg``   1        unary negation ``-a``
``+``     2        ``a + b``
``-``     2        ``a - b``
``*``     2        ``a * b``
``/``     2        ``a / b`` (protected, see :mod:`ga.evaluate`)
``^``     2        ``a ^ b`` (protected, see :mod:`ga.evaluate`)
========  =======  ======================================================

Examples
--------
>>> from ga import X, Y, Z, const
>>> r = const("a1", 1.0)
>>> sphere = X * X + Y * Y + Z * Z - r * r
>>> sphere.size, sphere.height
(15, 5)
>>> sorted(sphere.variables)
['x', 'y', 'z']
>>> from ga.postfix import to_postfix
>>> to_postfix(sphere)
'xx*yy*+zz*+a1a1*-'
>>> sphere.constants
{'a1': 1.0}
"""

from __future__ import annotations

import struct
from typing import Iterable, Iterator, NamedTuple, Sequence

from .printing import to_infix, to_postfix

__all__ = [
    "Node",
    "Expr",
    "X",
    "Y",
    "Z",
    "const",
    "var",
    "BINARY_OPS",
    "ARITY",
    "VARIABLES",
]

#: Binary operator symbols, as written in the paper's postfix notation.
BINARY_OPS = ("+", "-", "*", "/", "^")
#: Names of the free variables, in coordinate order.
VARIABLES = ("x", "y", "z")
#: Arity of every node kind.
ARITY = {"const": 0, "var": 0, "neg": 1, "+": 2, "-": 2, "*": 2, "/": 2, "^": 2}


def _float_key(value: float) -> bytes:
    # Bit pattern, so that equality and hashing are exact: -0.0 != 0.0 and NaN == NaN (same bits).
    return struct.pack("<d", value)


class Node(NamedTuple):
    """One node of an expression tree.

    Parameters
    ----------
    kind : str
        One of ``"const"``, ``"var"``, ``"neg"``, ``"+"``, ``"-"``, ``"*"``, ``"/"``, ``"^"``.
    name : str, default: ""
        The constant's name (``"a1"``) for ``const`` nodes, the variable (``"x"``) for ``var``
        nodes, empty for operators.
    value : float, default: 0.0
        The constant's value for ``const`` nodes; 0.0 otherwise.
    """

    kind: str
    name: str = ""
    value: float = 0.0

    @property
    def arity(self) -> int:
        """Number of children (0, 1 or 2)."""
        return ARITY[self.kind]

    @property
    def is_operator(self) -> bool:
        """True for ``neg`` and the binary operators."""
        return ARITY[self.kind] > 0

    def key(self) -> tuple:
        """A hashable key with exact (bitwise) comparison of constant values."""
        if self.kind == "const":
            return ("const", self.name, _float_key(float(self.value)))
        return (self.kind, self.name)

    def __eq__(self, other: object) -> bool:  # exact, bitwise on constants
        if not isinstance(other, Node):
            return NotImplemented
        return self.key() == other.key()

    def __ne__(self, other: object) -> bool:
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    def __hash__(self) -> int:
        return hash(self.key())


def _validate(nodes: Sequence[Node]) -> None:
    depth = 0
    for index, node in enumerate(nodes):
        if not isinstance(node, Node):
            raise TypeError(f"node {index} is {type(node).__name__}, not ga.Node")
        arity = ARITY.get(node.kind)
        if arity is None:
            raise ValueError(f"node {index}: unknown kind {node.kind!r}")
        if node.kind == "var" and node.name not in VARIABLES:
            raise ValueError(f"node {index}: variable must be x, y or z, not {node.name!r}")
        if node.kind == "const" and not node.name:
            raise ValueError(f"node {index}: a constant needs a name")
        if depth < arity:
            raise ValueError(f"node {index} ({node.kind}) needs {arity} operand(s), has {depth}")
        depth += 1 - arity
    if depth != 1:
        raise ValueError(f"postfix sequence leaves {depth} values on the stack, expected 1")


class Expr:
    """An immutable expression tree in postfix order.

    Parameters
    ----------
    nodes : sequence of Node
        The tree in postfix order: every node's operands come before it, the root is last.
        Validated: the sequence must describe exactly one tree.

    Notes
    -----
    Node indices are positions in :attr:`nodes`.  The subtree rooted at index ``i`` is
    ``nodes[start(i) : i + 1]``.  Trees compare and hash by structure and exact constant bits.
    """

    __slots__ = ("_nodes", "_hash", "_starts")

    def __init__(self, nodes: Iterable[Node], *, _trusted: bool = False):
        nodes = tuple(nodes)
        if not _trusted:
            _validate(nodes)
        self._nodes: tuple[Node, ...] = nodes
        self._hash: int | None = None
        self._starts: tuple[int, ...] | None = None

    # -- basic queries -----------------------------------------------------------------------
    @property
    def nodes(self) -> tuple[Node, ...]:
        """The nodes in postfix order, root last."""
        return self._nodes

    @property
    def root(self) -> Node:
        """The root node (the last in postfix order)."""
        return self._nodes[-1]

    @property
    def size(self) -> int:
        """Number of nodes."""
        return len(self._nodes)

    def __len__(self) -> int:
        return len(self._nodes)

    def __iter__(self) -> Iterator[Node]:
        return iter(self._nodes)

    @property
    def height(self) -> int:
        """Number of nodes on the longest root-to-leaf path (a single leaf has height 1)."""
        stack: list[int] = []
        for node in self._nodes:
            arity = ARITY[node.kind]
            if arity == 0:
                stack.append(1)
            elif arity == 1:
                stack[-1] += 1
            else:
                right = stack.pop()
                stack[-1] = max(stack[-1], right) + 1
        return stack[0]

    @property
    def variables(self) -> frozenset[str]:
        """The free variables used, a subset of ``{"x", "y", "z"}``."""
        return frozenset(n.name for n in self._nodes if n.kind == "var")

    @property
    def constants(self) -> dict[str, float]:
        """Named constants in order of first use, ``{name: value}``.

        Raises
        ------
        ValueError
            If one name is bound to two different values (possible after editing); use
            :meth:`renamed_constants` first.
        """
        table: dict[str, float] = {}
        for node in self._nodes:
            if node.kind == "const":
                old = table.setdefault(node.name, node.value)
                if _float_key(old) != _float_key(node.value):
                    raise ValueError(f"constant {node.name} has two values: {old!r} and {node.value!r}")
        return table

    def has_consistent_constants(self) -> bool:
        """True if every constant name is bound to one value."""
        try:
            self.constants
        except ValueError:
            return False
        return True

    def renamed_constants(self, prefix: str = "a", start: int = 1) -> "Expr":
        """A copy whose distinct constant *values* are named ``a<start>``, ``a<start+1>``, …

        Leaves that share a value (bitwise) share a name, in order of first use.
        """
        names: dict[bytes, str] = {}
        out = []
        for node in self._nodes:
            if node.kind == "const":
                key = _float_key(node.value)
                if key not in names:
                    names[key] = f"{prefix}{start + len(names)}"
                node = Node("const", names[key], node.value)
            out.append(node)
        return Expr(out, _trusted=True)

    # -- structure ---------------------------------------------------------------------------
    @property
    def starts(self) -> tuple[int, ...]:
        """``starts[i]`` is the index of the first node of the subtree rooted at ``i``."""
        if self._starts is None:
            starts = [0] * len(self._nodes)
            stack: list[int] = []
            for i, node in enumerate(self._nodes):
                arity = ARITY[node.kind]
                if arity == 0:
                    starts[i] = i
                elif arity == 1:
                    starts[i] = stack.pop()
                else:
                    stack.pop()
                    starts[i] = stack.pop()
                stack.append(starts[i])
            self._starts = tuple(starts)
        return self._starts

    def subtree_slice(self, index: int) -> slice:
        """The slice of :attr:`nodes` holding the subtree rooted at ``index``."""
        index = self._check_index(index)
        return slice(self.starts[index], index + 1)

    def subtree(self, index: int) -> "Expr":
        """The subtree rooted at ``index`` as a tree of its own."""
        return Expr(self._nodes[self.subtree_slice(index)], _trusted=True)

    def children(self, index: int) -> tuple[int, ...]:
        """Indices of the children of node ``index``: ``()``, ``(a,)`` or ``(left, right)``."""
        index = self._check_index(index)
        arity = ARITY[self._nodes[index].kind]
        if arity == 0:
            return ()
        right = index - 1
        if arity == 1:
            return (right,)
        return (self.starts[right] - 1, right)

    def parents(self) -> tuple[int, ...]:
        """``parents()[i]`` is the index of node ``i``'s parent, ``-1`` for the root."""
        parent = [-1] * len(self._nodes)
        for i in range(len(self._nodes)):
            for child in self.children(i):
                parent[child] = i
        return tuple(parent)

    def depths(self) -> tuple[int, ...]:
        """Depth of every node (root 0), by one reverse sweep."""
        parent = self.parents()
        depth = [0] * len(self._nodes)
        for i in range(len(self._nodes) - 2, -1, -1):  # parents come after children
            depth[i] = depth[parent[i]] + 1
        return tuple(depth)

    def in_exponent(self) -> tuple[bool, ...]:
        """``in_exponent()[i]`` is True when node ``i`` lies in the right operand of some ``^``."""
        flags = [False] * len(self._nodes)
        parent = self.parents()
        for i in range(len(self._nodes) - 2, -1, -1):
            p = parent[i]
            flags[i] = flags[p] or (self._nodes[p].kind == "^" and self.children(p)[1] == i)
        return tuple(flags)

    # -- editing (always returns a new tree) -------------------------------------------------
    def replace_subtree(self, index: int, other: "Expr") -> "Expr":
        """A new tree with the subtree at ``index`` replaced by ``other``."""
        span = self.subtree_slice(index)
        return Expr(self._nodes[: span.start] + other._nodes + self._nodes[span.stop :], _trusted=True)

    def replace_node(self, index: int, node: Node) -> "Expr":
        """A new tree with node ``index`` replaced by ``node`` of the same arity."""
        index = self._check_index(index)
        if ARITY[node.kind] != ARITY[self._nodes[index].kind]:
            raise ValueError(f"cannot replace a {self._nodes[index].kind} node by a {node.kind} node")
        nodes = list(self._nodes)
        nodes[index] = node
        return Expr(nodes, _trusted=True)

    def copy(self) -> "Expr":
        """A copy (trees are immutable, so this shares the node tuple safely)."""
        return Expr(self._nodes, _trusted=True)

    __copy__ = copy

    def __deepcopy__(self, memo) -> "Expr":
        return self.copy()

    def __reduce__(self):
        # Only the nodes travel: the cached hash depends on the process's string-hash seed and
        # must not be carried into another process (e.g. a Dask worker).
        return (_rebuild, (self._nodes,))

    def _check_index(self, index: int) -> int:
        n = len(self._nodes)
        if not -n <= index < n:
            raise IndexError(f"node index {index} out of range for a tree of {n} nodes")
        return index % n

    # -- comparison --------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Expr):
            return NotImplemented
        if self is other:
            return True
        if len(self._nodes) != len(other._nodes) or hash(self) != hash(other):
            return False
        return all(a == b for a, b in zip(self._nodes, other._nodes))

    def __hash__(self) -> int:
        if self._hash is None:
            self._hash = hash(tuple(n.key() for n in self._nodes))
        return self._hash

    # -- composition (reads like the maths) ---------------------------------------------------
    def _binary(self, op: str, other: "Expr | float", swap: bool = False) -> "Expr":
        other = _as_expr(other)
        left, right = (other, self) if swap else (self, other)
        return Expr(left._nodes + right._nodes + (Node(op),), _trusted=True)

    def __add__(self, other):
        return self._binary("+", other)

    def __radd__(self, other):
        return self._binary("+", other, swap=True)

    def __sub__(self, other):
        return self._binary("-", other)

    def __rsub__(self, other):
        return self._binary("-", other, swap=True)

    def __mul__(self, other):
        return self._binary("*", other)

    def __rmul__(self, other):
        return self._binary("*", other, swap=True)

    def __truediv__(self, other):
        return self._binary("/", other)

    def __rtruediv__(self, other):
        return self._binary("/", other, swap=True)

    def __pow__(self, other):
        return self._binary("^", other)

    def __rpow__(self, other):
        return self._binary("^", other, swap=True)

    def __neg__(self):
        return Expr(self._nodes + (Node("neg"),), _trusted=True)

    def __repr__(self) -> str:
        try:
            text = to_postfix(self)
        except ValueError:  # a constant name that is no postfix token: show the infix instead
            text = to_infix(self)
        if len(text) > 80:
            text = text[:77] + "..."
        return f"Expr({text!r}, size={self.size})"


def _rebuild(nodes) -> "Expr":
    return Expr(nodes, _trusted=True)


def _as_expr(value: "Expr | float") -> Expr:
    if isinstance(value, Expr):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = float(value)
        # A literal gets a name derived from its bits, so equal literals share a name and unequal
        # ones never do; letter + decimal digits keeps it a valid postfix token.
        bits = struct.unpack("<Q", _float_key(value))[0]
        return Expr((Node("const", f"k{bits}", value),), _trusted=True)
    raise TypeError(f"cannot combine an expression with {type(value).__name__}")


def const(name: str, value: float) -> Expr:
    """A one-node tree: the named constant ``name`` with ``value``.

    Parameters
    ----------
    name : str
        Name used when printing, e.g. ``"a1"``.
    value : float
        The constant's value.
    """
    value = float(value)
    if not name:
        raise ValueError("a constant needs a name")
    return Expr((Node("const", name, value),), _trusted=True)


def var(name: str) -> Expr:
    """A one-node tree: the free variable ``name`` (``"x"``, ``"y"`` or ``"z"``)."""
    if name not in VARIABLES:
        raise ValueError(f"variable must be x, y or z, not {name!r}")
    return Expr((Node("var", name),), _trusted=True)


#: The free variables as one-node trees.
X, Y, Z = var("x"), var("y"), var("z")

