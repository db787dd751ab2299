"""A library of classic implicit surfaces, each in the paper's postfix notation.

Every entry is a :class:`LibrarySurface`: the tree (parsed from postfix with constants
``a1, a2, ...``), a cubic ``domain`` that frames the surface with a margin, and the ``iso`` value
whose level set is the surface (``f = iso``; 0 except where noted).  Inside is ``f <= iso``, as
in the paper's transverse-cube test.

=============  ============================================================================
name           surface
=============  ============================================================================
sphere         x² + y² + z² − r², r = 1
ellipsoid      (x/a)² + (y/b)² + (z/c)² − 1, a, b, c = 1.5, 1, 0.75
torus          the paper's torus (x²+y²+z²−(a²+b²))² − 4a²(b²−z²), a = 12, b = 5, postfix
               exactly as in the paper's equation-renderer example
heart          the paper's heart −(2x²+y²+z²−1)³ − (1/10)x²z³ − y²z³, exactly as printed in
               its section 3.  Note the leading minus: this is −h(x, y, −z) for Taubin's heart
               h = (2x²+y²+z²−1)³ − (1/10)x²z³ − y²z³, i.e. the same heart upside down, with
               f > 0 inside.
heart_taubin   Taubin's heart h above, the right way up (f < 0 inside)
hyperboloid    the paper's 3x² + 2y² − 0.9z² + 1 (its breeder example's first equation): a
               hyperboloid of two sheets, |z| ≥ 1.05; unbounded, so the domain cuts it
goursat        Goursat's "tangle cube" x⁴ − 5x² + y⁴ − 5y² + z⁴ − 5z² + 11.8
genus2         a genus-2 surface: a tube around Gerono's lemniscate y² = x² − x⁴,
               4(x² − x⁴ − y²)² + z² − 0.1
steiner        Steiner's Roman surface x²y² + y²z² + z²x² − r·xyz, r = 1.  Its zero set also
               holds the coordinate axes, where f touches 0 without changing sign; iso =
               −1e−9 puts them outside, so grid samples lying exactly on an axis do not show
               up as spurious lines.
cube_sphere    a blend of a cube and a sphere, ½(x⁸ + y⁸ + z⁸ − 1) + ½(x² + y² + z² − 1)
chmutov4       Chmutov's quartic T₄(x) + T₄(y) + T₄(z), T₄(t) = 8t⁴ − 8t² + 1 (Chebyshev)
klein          the figure-8 immersion of the Klein bottle,
               (r² + 2y − 1)((r² − 2y − 1)² − 8z²) + 16xz(r² − 2y − 1), r² = x²+y²+z²
=============  ============================================================================

Examples
--------
>>> from ga import library
>>> s = library.get("torus")
>>> s.expr.size, s.domain[0], s.iso
(53, (-20.0, 20.0), 0.0)
>>> sorted(library.LIBRARY)[:3]
['chmutov4', 'cube_sphere', 'ellipsoid']
"""

from __future__ import annotations

from typing import NamedTuple

from .postfix import parse_postfix
from .tree import Expr

__all__ = ["LibrarySurface", "LIBRARY", "get", "names"]

Domain = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


class LibrarySurface(NamedTuple):
    """One classic surface.

    Attributes
    ----------
    name : str
        Key in :data:`LIBRARY`.
    expr : Expr
        f(x, y, z), constants named ``a1, a2, ...``.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax))
        A cube that frames the surface (world units); for bounded surfaces the whole boundary
        of the domain lies outside.
    iso : float
        The surface is ``f = iso``.
    description : str
        One line: the formula and where it comes from.
    postfix : str
        The postfix text the tree was parsed from (the paper's notation).
    constants : tuple of float
        Values of ``a1, a2, ...``.
    bounded : bool
        False for surfaces that run out of every box (the hyperboloid): the domain cuts them.
    """

    name: str
    expr: Expr
    domain: Domain
    iso: float
    description: str
    postfix: str = ""
    constants: tuple[float, ...] = ()
    bounded: bool = True


def _cube(h: float) -> Domain:
    return ((-float(h), float(h)),) * 3  # type: ignore[return-value]


def _surface(name, postfix, constants, half_width, description, iso=0.0, bounded=True) -> LibrarySurface:
    expr = parse_postfix(postfix, [float(c) for c in constants], base=1, path=f"<library:{name}>")
    return LibrarySurface(
        name, expr, _cube(half_width), float(iso), description, postfix, tuple(float(c) for c in constants), bounded
    )


_TORUS = "xx*yy*+zz*+a1a1*a2a2*+-xx*yy*+zz*+a1a1*a2a2*+-*a3a1*a1*a2a2*zz*-*-"
_T4 = "a1{v}a2^*a1{v}{v}**-a3+"  # 8t^4 - 8t^2 + 1
_KLEIN_R = "xx*yy*+zz*+"  # r^2

_ENTRIES = [
    _surface("sphere", "xx*yy*+zz*+a1a1*-", [1.0], 1.5, "sphere x² + y² + z² − r², r = 1"),
    _surface(
        "ellipsoid",
        "xa1/xa1/*ya2/ya2/*+za3/za3/*+a4-",
        [1.5, 1.0, 0.75, 1.0],
        1.8,
        "ellipsoid (x/a)² + (y/b)² + (z/c)² − 1, a = 1.5, b = 1, c = 0.75",
    ),
    _surface(
        "torus",
        _TORUS,
        [12.0, 5.0, 4.0],
        20.0,
        "the paper's torus (x²+y²+z²−(a²+b²))² − 4a²(b²−z²), a = 12, b = 5",
    ),
    _surface(
        "heart",
        "xx*a1*yy*+zz*+a2-a3^-a4xx*za3^**-yy*za3^*-",
        [2.0, 1.0, 3.0, 0.1],
        1.5,
        "the paper's heart −(2x²+y²+z²−1)³ − (1/10)x²z³ − y²z³ (Taubin's heart upside down, f > 0 inside)",
    ),
    _surface(
        "heart_taubin",
        "xx*a1*yy*+zz*+a2-a3^a4xx*za3^**-yy*za3^*-",
        [2.0, 1.0, 3.0, 0.1],
        1.5,
        "Taubin's heart (2x²+y²+z²−1)³ − (1/10)x²z³ − y²z³",
    ),
    _surface(
        "hyperboloid",
        "xx*a1*yy*a2*+zz*a3*-a4+",
        [3.0, 2.0, 0.9, 1.0],
        3.0,
        "the paper's 3x² + 2y² − 0.9z² + 1: a hyperboloid of two sheets (unbounded)",
        bounded=False,
    ),
    _surface(
        "goursat",
        "xa1^xx*a2*-ya1^+yy*a2*-za1^+zz*a2*-a3+",
        [4.0, 5.0, 11.8],
        3.0,
        "Goursat's tangle cube x⁴ − 5x² + y⁴ − 5y² + z⁴ − 5z² + 11.8",
    ),
    _surface(
        "genus2",
        "xx*xa1^-yy*-xx*xa1^-yy*-*a2*zz*+a3-",
        [4.0, 4.0, 0.1],
        1.3,
        "genus-2 tube around Gerono's lemniscate: 4(x² − x⁴ − y²)² + z² − 0.1",
    ),
    _surface(
        "steiner",
        "xx*yy**yy*zz**+zz*xx**+a1x*y*z*-",
        [1.0],
        0.6,
        "Steiner's Roman surface x²y² + y²z² + z²x² − xyz (iso −1e−9 keeps the axes outside)",
        iso=-1e-9,
    ),
    _surface(
        "cube_sphere",
        "xa1^ya1^+za1^+a2-a3*xx*yy*+zz*+a2-a4*+",
        [8.0, 1.0, 0.5, 0.5],
        1.4,
        "cube-sphere blend ½(x⁸ + y⁸ + z⁸ − 1) + ½(x² + y² + z² − 1)",
    ),
    _surface(
        "chmutov4",
        _T4.format(v="x") + _T4.format(v="y") + "+" + _T4.format(v="z") + "+",
        [8.0, 4.0, 1.0],
        1.3,
        "Chmutov's quartic T₄(x) + T₄(y) + T₄(z), T₄(t) = 8t⁴ − 8t² + 1",
    ),
    _surface(
        "klein",
        f"{_KLEIN_R}a1y*+a2-{_KLEIN_R}a1y*-a2-{_KLEIN_R}a1y*-a2-*a3zz**-*"
        f"a4xz**{_KLEIN_R}a1y*-a2-*+",
        [2.0, 1.0, 8.0, 16.0],
        4.0,
        "Klein bottle (figure-8 immersion) (r²+2y−1)((r²−2y−1)² − 8z²) + 16xz(r²−2y−1)",
    ),
]

#: The library, name → :class:`LibrarySurface`, in the order of the table above.
LIBRARY: dict[str, LibrarySurface] = {s.name: s for s in _ENTRIES}


def names() -> list[str]:
    """The library's names, in library order."""
    return list(LIBRARY)


def get(name: str) -> LibrarySurface:
    """The library surface called ``name``.

    Raises
    ------
    KeyError
        With the list of known names.
    """
    try:
        return LIBRARY[name]
    except KeyError:
        raise KeyError(f"no library surface {name!r}; known: {', '.join(LIBRARY)}") from None
