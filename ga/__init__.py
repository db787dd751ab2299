"""Expression trees for implicit surfaces, the paper's postfix file formats, genetic breeding.

NumPy only: this package never imports ``dsr``, VTK or PyVista.
"""

from .tree import ARITY, BINARY_OPS, VARIABLES, Expr, Node, X, Y, Z, const, var

__all__ = ["ARITY", "BINARY_OPS", "VARIABLES", "Expr", "Node", "X", "Y", "Z", "const", "var"]
