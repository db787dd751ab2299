"""Expression trees for implicit surfaces, the paper's postfix file formats, genetic breeding.

NumPy only: this package never imports ``dsr``, VTK or PyVista.

Public API
----------
- trees: :class:`Expr`, :class:`Node`, :data:`X`, :data:`Y`, :data:`Z`, :func:`const`, :func:`var`
- postfix notation: :func:`parse_postfix`, :func:`to_postfix`, :func:`to_infix`
- evaluation: :func:`evaluate`, :func:`compile_expr` (protected semantics, see :mod:`ga.evaluate`)
- errors: :class:`FormatError`
- files: :func:`read_equation_file`, :func:`write_equation_file`, :func:`read_breeder_file`,
  :func:`write_breeder_file`, :func:`read_file`; breeder description lines :class:`BreedOp`
- classic surfaces: :mod:`ga.library` (:data:`LIBRARY`, :func:`ga.library.get`)

Note that ``ga.evaluate`` is the *function* (the module of the same name is shadowed at package
level): import module contents as ``from ga.evaluate import LIMIT``, not ``import ga.evaluate``.
"""

# One block per module; each module's own __all__ says what it exports.  Engineers adding a
# module: import it here and append its names to __all__ in a block of your own.
from .errors import FormatError
from .evaluate import DIVISION_EPSILON, LIMIT, CompiledExpr, compile_expr, evaluate
from .postfix import parse_postfix, to_infix, to_postfix
from .tree import ARITY, BINARY_OPS, VARIABLES, Expr, Node, X, Y, Z, const, var

__all__ = [
    # ga.tree
    "ARITY",
    "BINARY_OPS",
    "VARIABLES",
    "Expr",
    "Node",
    "X",
    "Y",
    "Z",
    "const",
    "var",
    # ga.errors
    "FormatError",
    # ga.postfix
    "parse_postfix",
    "to_postfix",
    "to_infix",
    # ga.evaluate
    "evaluate",
    "compile_expr",
    "CompiledExpr",
    "LIMIT",
    "DIVISION_EPSILON",
]

# ga.description and ga.files (the paper's two file formats)
from .description import BreedOp, parse_breed_op  # noqa: E402
from .files import (  # noqa: E402
    BreederFile,
    EquationFile,
    read_breeder_file,
    read_equation_file,
    read_file,
    write_breeder_file,
    write_equation_file,
)

__all__ += [
    "BreedOp",
    "parse_breed_op",
    "BreederFile",
    "EquationFile",
    "read_breeder_file",
    "read_equation_file",
    "read_file",
    "write_breeder_file",
    "write_equation_file",
]

# ga.library (classic surfaces); ``ga.library`` stays the module: ``ga.library.get("torus")``
from . import library  # noqa: E402
from .library import LIBRARY, LibrarySurface  # noqa: E402

__all__ += ["library", "LIBRARY", "LibrarySurface"]

# ga.breed (the breeder: ga.operators, ga.breeding, ga.ranking, ga.random_trees,
# ga.simplification).  ``ga.breed`` at package level is the *function*; import the rest as
# ``from ga.breed import mutate``.
from .breed import (  # noqa: E402
    Child,
    Limits,
    Lineage,
    RankingParams,
    blend,
    breed,
    crossover,
    describe_ranking,
    library_population,
    mutate,
    random_expr,
    random_population,
    simplify,
)

__all__ += [
    "Child",
    "Limits",
    "Lineage",
    "RankingParams",
    "blend",
    "breed",
    "crossover",
    "describe_ranking",
    "library_population",
    "mutate",
    "random_expr",
    "random_population",
    "simplify",
]

# ga.derivative (symbolic differentiation).  ``ga.derivative`` at package level is the
# *function*; import the module's other names as ``from ga.derivative import gradient``.
from .derivative import derivative, gradient  # noqa: E402

__all__ += ["derivative", "gradient"]

# ga.poles (where a sign change of f is a pole or jump, not a surface).  Import the module's
# other names as ``from ga.poles import denominators``.
from .poles import pole_mask  # noqa: E402

__all__ += ["pole_mask"]
