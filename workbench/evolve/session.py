"""A breeding session: every generation, every ranking, the lineage – and a file that loses nothing.

A :class:`Session` is the whole state of an exploration, with no window attached: the parameters,
the seed, the tree of generations (going *back* and breeding again makes a branch, nothing is
overwritten), the user's ranking of each generation, and for every individual the operation and
parents that made it.  The GUI (:mod:`workbench.evolve.gui`) is a thin layer over it.

Determinism
-----------
The random numbers for generation ``g`` come from ``SeedSequence(seed, spawn_key=(g,))``, where
``g`` is the generation's id (its position in the session, branches included).  No generator
state has to be stored, and a session resumed from disk breeds exactly what it would have bred
had it never been closed.

File format
-----------
``session.json`` in the session directory, UTF-8, keys sorted, ``schema_version`` at top level.
Every float is stored as the string of its ``repr`` (``"0.1"``, ``"-0.0"``, ``"nan"``): the
shortest text that reads back to the same double, so constants round-trip exactly, and never a
bare ``NaN``/``Infinity`` token (which is not JSON).  Equations are the paper's postfix text plus
their constants, e.g. ``{"postfix": "xx*yy*+zz*+a1-", "constants": {"a1": "100.0"}}``.
Two saves of one state give identical bytes.

Examples
--------
>>> from ga import X, Y, Z, const
>>> s = Session.from_equations([X * X + Y * Y + Z * Z - const("a1", 100.0)], seed=1)
>>> s.set_ranking([0])
>>> len(s.current.individuals), s.current.ranking
(1, [0])
"""

from __future__ import annotations

import errno
import json
import os
from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Sequence

import numpy as np

from dsr import DEFAULT_DOMAIN, Domain
from ga import files, library
from ga.atomic import atomic_write_text
from ga.breeding import breed
from ga.errors import FormatError
from ga.postfix import parse_postfix, to_postfix
from ga.random_trees import crosses_level, random_population
from ga.ranking import RankingParams, describe_ranking
from ga.tree import Expr, Node
from workbench.render import TASK_METHODS

__all__ = [
    "SCHEMA_VERSION",
    "SESSION_FILE",
    "Individual",
    "Generation",
    "Session",
    "SessionParams",
    "ancestry",
    "zero_level",
    "diversity_settings",
    "DIVERSITY_RANGE",
    "PAPER_RANKING",
]

#: Version of the ``session.json`` layout this code writes; files with a larger one are refused.
SCHEMA_VERSION = 1
#: Name of the session file inside a session directory.
SESSION_FILE = "session.json"
_FORMAT = "dsr-workbench-session"

# --------------------------------------------------------------------------------------------
# data model
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Individual:
    """One surface of a generation.

    Parameters
    ----------
    expr : ga.Expr
        The implicit function f(x, y, z); the surface is ``f = iso``.
    domain : ((xmin, xmax), (ymin, ymax), (zmin, zmax)), default: dsr.DEFAULT_DOMAIN
        The box voxelised, world units.
    iso : float, default: 0.0
        The iso-value tau.
    name : str, default: ""
        A label, e.g. the library name for a surface taken from the library.
    op : str, default: ""
        The breeder description line that made it (``"m3"``, ``"c1,4"``, ``"b2,5,0.3"``, ``"k1"``,
        ``"n"``), 1-based equation numbers of the parent generation; ``""`` for a first
        generation's individual.
    parents : tuple of int, default: ()
        0-based indices of the parents in the parent generation.
    nodes : tuple of int, default: ()
        The tree nodes the operation touched (crossover / mutation points), as the breeder
        reports them.
    note : str, default: ""
        What the breeder says happened (``"+ -> *"``, ``"too large: copy of parent 1"``).
    retries : int, default: 0
        How many draws of its line the viability screen refused before it (issue 12).
    rejected : tuple of str, default: ()
        Why, one reason per refused draw (``"plane"``, ``"plane (render)"``, ``"fringes"``,
        ``"repeat of parent 1"``, ``"cut"``).
    """

    expr: Expr
    domain: tuple = DEFAULT_DOMAIN
    iso: float = 0.0
    name: str = ""
    op: str = ""
    parents: tuple[int, ...] = ()
    nodes: tuple[int, ...] = ()
    note: str = ""
    retries: int = 0
    rejected: tuple[str, ...] = ()

    def __post_init__(self):
        if not isinstance(self.expr, Expr):
            raise TypeError(f"expr must be a ga.Expr, not {type(self.expr).__name__}")
        # Canonical constant names (a1, a2, ... by first use): what the postfix format can spell,
        # so that a saved and re-loaded individual compares equal to the one in memory.
        object.__setattr__(self, "expr", self.expr.renamed_constants())
        object.__setattr__(self, "domain", Domain(self.domain))
        object.__setattr__(self, "iso", float(self.iso))
        object.__setattr__(self, "parents", tuple(int(p) for p in self.parents))
        object.__setattr__(self, "nodes", tuple(int(n) for n in self.nodes))
        object.__setattr__(self, "retries", int(self.retries))
        object.__setattr__(self, "rejected", tuple(str(r) for r in self.rejected))


@dataclass
class Generation:
    """One generation: its individuals, where it came from, and how the user ranked it.

    Parameters
    ----------
    id : int
        Position in :attr:`Session.generations`.
    parent : int or None
        Id of the generation it was bred from; None for the first.
    individuals : list of Individual
    ranking : list of int
        0-based indices of the chosen individuals, best first (the order of the clicks).
    description : list of str
        The breeder description lines that made it from ``parent`` (one per individual).
    """

    id: int
    parent: int | None
    individuals: list[Individual]
    ranking: list[int] = field(default_factory=list)
    description: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.individuals)

    @property
    def redraws(self) -> int:
        """Draws the viability screen refused while breeding this generation."""
        return sum(ind.retries for ind in self.individuals)


@dataclass(frozen=True)
class SessionParams:
    """Parameters of a session.

    Parameters
    ----------
    population : int, default: 20
        Individuals per generation.
    grid : int, default: 40
        Voxels per axis when rendering a generation.
    tile : int, default: 200
        Tile size in pixels (square) of the contact sheets.
    breed : dict, default: {}
        Keyword arguments passed to the breeder (``ga.breed.describe_ranking`` / ``breed``);
        JSON values only (numbers, strings, booleans, lists).  Besides those (``spread``,
        ``mutation``, ``elites``, ``to_power`` …) the session reads:

        ``paper`` (bool, default False)
            The paper's system exactly: mutation and crossover lines only (half each), no
            elites, blends or newcomers, no viability screen; ``from_random`` draws free random
            trees.
        ``diversity`` (int, default 0, -3..3)
            "More different" (> 0) / "more similar" (< 0): scales the mutation spread, the
            shares of crossovers and newcomers and the repeat threshold
            (:func:`diversity_settings`).
        ``viability`` (dict, default {})
            Fields of :class:`workbench.render.viability.ViabilityParams` (``prefer_closed``,
            ``similarity``, ``retries``, ``planes`` …).
        ``envelope`` (bool, default True)
            Newcomers (``n`` lines, ``from_random``) are closed shapes: a random tree deforming
            an ellipsoid, drawn until closed in the box.  False: free random trees (the old
            behaviour).
    method : one of ``workbench.render.TASK_METHODS``, default: "linear"
        How the generations' tiles are rendered (``RenderSettings.method``): DSR's ``linear``,
        ``exact`` or ``refine`` on the grid, or ``analytic`` on the tree, no voxels.  Saved with
        the session; a session file without it (written before it existed) renders ``linear``.
    """

    population: int = 20
    grid: int = 40
    tile: int = 200
    breed: dict = field(default_factory=dict)
    method: str = "linear"

    def __post_init__(self):
        for name in ("population", "grid", "tile"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or int(value) < (2 if name == "grid" else 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        object.__setattr__(self, "breed", dict(self.breed))
        if self.method not in TASK_METHODS:
            raise ValueError(f"method must be one of {', '.join(TASK_METHODS)}, got {self.method!r}")


# --------------------------------------------------------------------------------------------
# the session
# --------------------------------------------------------------------------------------------
class Session:
    """The state of a breeding session.

    Use a constructor – :meth:`from_library`, :meth:`from_random`, :meth:`from_file`,
    :meth:`from_equations`, :meth:`load` – rather than ``__init__``.

    Parameters
    ----------
    params : SessionParams
    seed : int
        Seed of every random choice of the session (see the module notes).
    generations : list of Generation
    current : int
        Id of the generation on screen.
    favourites : iterable of (generation id, index)
    directory : str, optional
        Session directory; when set, :meth:`autosave` writes ``session.json`` there.
    """

    def __init__(
        self,
        params: SessionParams,
        seed: int,
        generations: list[Generation],
        current: int = 0,
        favourites: Iterable[tuple[int, int]] = (),
        directory: str | os.PathLike | None = None,
    ):
        if not generations:
            raise ValueError("a session needs at least one generation")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.params = params
        self.seed = int(seed)
        self.generations = list(generations)
        self.favourites: list[tuple[int, int]] = []
        for gen, index in favourites:
            self._check(gen, index)
            if (int(gen), int(index)) not in self.favourites:
                self.favourites.append((int(gen), int(index)))
        self._current = 0
        self.current_id = current
        self.directory = None if directory is None else os.fspath(directory)
        #: The viability screen of the last :meth:`breed` (its ``counters``), None in paper mode.
        self.last_screen = None
        for position, g in enumerate(self.generations):
            self._validate_generation(position, g)

    # -- constructors -----------------------------------------------------------------------
    @classmethod
    def from_equations(
        cls,
        equations: Sequence[Expr | Individual],
        *,
        seed: int = 0,
        params: SessionParams | None = None,
        directory=None,
    ) -> "Session":
        """A session whose first generation is ``equations`` (trees or :class:`Individual`)."""
        individuals = [e if isinstance(e, Individual) else Individual(e) for e in equations]
        if not individuals:
            raise ValueError("need at least one equation")
        params = params or SessionParams(population=len(individuals))
        return cls(params, seed, [Generation(0, None, individuals)], directory=directory)

    @classmethod
    def from_library(
        cls,
        names: Sequence[str] | None = None,
        *,
        population: int = 20,
        seed: int = 0,
        params: SessionParams | None = None,
        directory=None,
    ) -> "Session":
        """A first generation of library surfaces (``ga.library``), filled up with variations.

        Parameters
        ----------
        names : sequence of str, optional
            Library names; all of them (in the library's order) when omitted.  When there are
            fewer than ``population``, the rest of the generation are mutations, crossovers and
            blends of them in turn, each drawn again (up to 20 times) until it crosses 0 in its
            box; their ``op`` names the library surfaces, e.g. ``"c3,7"``.  Outside paper mode
            each variation passes the bred generations' viability screen (no empty frame, no
            plane, no pole-only surface, no repeat of a classic or of another variation; up to
            20 draws, recorded in ``retries`` / ``rejected``); in paper mode it only has to
            cross 0 in its box.  Every surface is stored as ``f - iso = 0``.
        population : int, default: 20
            Ignored when ``params`` is given.
        """
        if names is None:
            names = list(library.LIBRARY)
        surfaces = [library.get(n) for n in names]
        if not surfaces:
            raise ValueError("no library surfaces given")
        params = params or SessionParams(population=population)
        population = params.population
        classics = [
            zero_level(Individual(s.expr, s.domain or DEFAULT_DOMAIN, s.iso, name=s.name)) for s in surfaces
        ]
        individuals = [
            Individual(e, s.domain or DEFAULT_DOMAIN, 0.0, name=s.name)
            for e, s in zip(classics[:population], surfaces)
        ]
        if len(individuals) < population:
            # Fill up with variations of the classics: mutations, crossovers and blends in turn.
            # Their ``op`` names the classics (1-based); generation 0 has no parent generation,
            # so no lineage links.
            _, breed, _ = _breeder()
            rng = _generation_rng(seed, 0)
            k = len(classics)
            breed_kwargs = {key: v for key, v in params.breed.items() if key in _BREED_KEYS}
            screen = None
            if not params.breed.get("paper", False):
                # The bred generations' viability screen (issue 12): the first grid is the one
                # a new user judges the program by.  The classics are its known surfaces, so a
                # variation that only resizes one of them is a repeat.
                viability = _viability_params(params.breed)
                known = [(f"library {ind.name}", e, ind.domain) for e, ind in zip(classics, individuals)]
                screen = _screen(viability, known,
                                 lambda line: individuals[_first_parent(line) - 1].domain, params.grid)
            turn = 0
            while len(individuals) < population:
                # A variation is drawn again (up to 20 times) until the screen takes it – in
                # paper mode, until it crosses 0 in its box: a first generation should show
                # surfaces, not empty frames.
                rejected: list[str] = []
                soft = None
                for _attempt in range(20):
                    i, j = (int(v) + 1 for v in rng.integers(k, size=2))
                    while k > 1 and j == i:
                        j = int(rng.integers(k)) + 1
                    kind = turn % 3
                    line = f"m{i}" if kind == 0 or k == 1 else f"c{i},{j}" if kind == 1 else f"b{i},{j}"
                    first = individuals[i - 1]
                    (child,) = breed(classics, [line], rng, domain=first.domain, **breed_kwargs)
                    if screen is None:
                        if crosses_level(child.expr, first.domain):
                            break
                        continue
                    verdict = screen.check(child.expr, line)
                    if verdict is None:
                        break
                    rejected.append(verdict.reason)
                    if verdict.soft:
                        soft = (child, line, first)
                else:
                    if soft is not None:  # only softly refused (cut by the box): better than a hard one
                        child, line, first = soft
                if screen is not None:
                    screen.take(child.expr, line)
                individuals.append(Individual(child.expr, first.domain, 0.0, op=line,
                                              nodes=tuple(child.lineage.nodes), note=child.lineage.note,
                                              retries=len(rejected), rejected=tuple(rejected)))
                turn += 1
        return cls(params, seed, [Generation(0, None, individuals)], directory=directory)

    @classmethod
    def from_random(
        cls, *, population: int = 20, seed: int = 0, params: SessionParams | None = None, directory=None
    ) -> "Session":
        """A first generation of random surfaces in the default box.

        By default closed shapes (``params.breed["envelope"]``), screened for viability and
        pairwise repeats like any bred generation (:meth:`breed`); in paper mode, or with
        ``envelope`` False, free random trees that cross 0 (the old behaviour).
        """
        params = params or SessionParams(population=population)
        rng = _generation_rng(seed, 0)
        options = params.breed
        if options.get("paper", False) or not options.get("envelope", True):
            trees = random_population(params.population, rng, domain=DEFAULT_DOMAIN, iso=0.0)
            individuals = [Individual(t, op="n") for t in trees]
        else:
            _, breed, _ = _breeder()
            viability = _viability_params(options)
            screen = _screen(viability, [], lambda line: DEFAULT_DOMAIN, params.grid)
            children = breed([], ["n"] * params.population, rng, domain=DEFAULT_DOMAIN, iso=0.0,
                             screen=screen, retries=viability.retries,
                             random_options=_newcomer_options(options))
            individuals = [Individual(c.expr, op="n", note=c.lineage.note, retries=c.lineage.retries,
                                      rejected=c.lineage.rejected) for c in children]
        return cls(params, seed, [Generation(0, None, individuals)], directory=directory)

    @classmethod
    def from_file(
        cls, path, *, seed: int = 0, params: SessionParams | None = None, directory=None,
        numbering: str = "auto",
    ) -> "Session":
        """A first generation read from an equation-renderer or genetic-breeder file (``ga.files``).

        A session file (``session.json`` or a directory holding one) is loaded as it is.
        ``numbering`` is the reading of constant names (:data:`ga.files.NUMBERINGS`).
        """
        path = os.fspath(path)
        if os.path.isdir(path) or path.endswith(".json"):
            session = cls.load(path)
            if directory is not None:
                session.directory = os.fspath(directory)
            return session

        parsed = files.read_file(path, numbering=numbering)
        individuals = [Individual(e, parsed.domain_of(k) or DEFAULT_DOMAIN)
                       for k, e in enumerate(parsed.equations)]
        if not individuals:
            raise FormatError("the file holds no equations", path)
        params = params or SessionParams(population=len(individuals))
        return cls(params, seed, [Generation(0, None, individuals)], directory=directory)

    # -- navigation -------------------------------------------------------------------------
    @property
    def current_id(self) -> int:
        """Id of the generation on screen."""
        return self._current

    @current_id.setter
    def current_id(self, gen: int) -> None:
        if not 0 <= int(gen) < len(self.generations):
            raise IndexError(f"no generation {gen}; the session has {len(self.generations)}")
        self._current = int(gen)

    @property
    def current(self) -> Generation:
        """The generation on screen."""
        return self.generations[self._current]

    def back(self) -> bool:
        """Go to the generation the current one was bred from; False if it is the first."""
        parent = self.current.parent
        if parent is None:
            return False
        self._current = parent
        return True

    def forward(self) -> bool:
        """Go to the most recent generation bred from the current one; False if there is none."""
        children = [g.id for g in self.generations if g.parent == self._current]
        if not children:
            return False
        self._current = children[-1]
        return True

    def go_to(self, gen: int) -> None:
        """Show generation ``gen`` (any generation of any branch)."""
        self.current_id = gen

    # -- ranking and favourites --------------------------------------------------------------
    def set_ranking(self, ranking: Sequence[int], gen: int | None = None) -> None:
        """Set the ranking of generation ``gen`` (default the current one), best first.

        The Python API counts from 0 (``ranking`` holds indices into ``individuals``, as stored
        in ``session.json``); every user interface numbers the tiles from 1, so the tiles a
        person calls 5, 1, 3 are ``set_ranking([4, 0, 2])``.
        """
        g = self.generations[self._current if gen is None else gen]
        ranking = [int(i) for i in ranking]
        if len(set(ranking)) != len(ranking):
            raise ValueError(f"a ranking lists each individual once, got {ranking}")
        for i in ranking:
            if not 0 <= i < len(g):
                raise IndexError(f"individual {i} out of range for a generation of {len(g)}")
        g.ranking = ranking

    def toggle_favourite(self, index: int, gen: int | None = None) -> bool:
        """Mark (or unmark) an individual as a favourite; returns True if it is one now."""
        key = (self._current if gen is None else int(gen), int(index))
        self._check(*key)
        if key in self.favourites:
            self.favourites.remove(key)
            return False
        self.favourites.append(key)
        return True

    # -- breeding ---------------------------------------------------------------------------
    def breed(self, description: Sequence[str] | None = None) -> Generation:
        """Breed a new generation from the current one and make it current.

        Parameters
        ----------
        description : sequence of str, optional
            Breeder description lines (``"m1"``, ``"c1,2"`` …, 1-based).  By default they are
            derived from the current ranking by ``ga.ranking.describe_ranking``.

        Returns
        -------
        Generation
            The new generation, a child of the current one (a branch if the current one already
            has children: nothing is overwritten).

        Raises
        ------
        ValueError
            If no description is given and the current generation is not ranked.
        """
        describe_ranking, breed, ranking_params = _breeder()
        parent = self.current
        new_id = len(self.generations)
        rng = _generation_rng(self.seed, new_id)
        options = dict(self.params.breed)
        paper = bool(options.get("paper", False))
        rank_kwargs = {k: _tuple_lists(v) for k, v in options.items() if k in _RANKING_KEYS}
        breed_kwargs = {k: v for k, v in options.items() if k in _BREED_KEYS}
        viability = None
        if paper:
            rank_kwargs.update(PAPER_RANKING)
        else:
            viability = _viability_params(options)
            tuned = diversity_settings(int(options.get("diversity", 0)),
                                       ranking_params(**rank_kwargs),
                                       float(breed_kwargs.get("spread", 0.5)), viability.similarity)
            rank_kwargs.update(tuned["ranking"])
            breed_kwargs["spread"] = tuned["spread"]
            viability = replace(viability, similarity=tuned["similarity"])
            breed_kwargs.setdefault("random_options", _newcomer_options(options))
        if description is None:
            if not parent.ranking:
                raise ValueError("rank at least one surface before breeding")
            ranking_1 = [i + 1 for i in parent.ranking]  # the breeder speaks 1-based numbers
            ops = describe_ranking(ranking_1, self.params.population, ranking_params(**rank_kwargs), rng)
        else:
            ops = list(description)
        # The breeder works on one box and threshold: those of the favourite (the first ranked),
        # whose children are the majority.
        lead = parent.individuals[parent.ranking[0]] if parent.ranking else parent.individuals[0]
        exprs = [zero_level(ind) for ind in parent.individuals]
        screen = None
        if viability is not None:
            # Children live in their first parent's box (_child_individual); newcomers in the lead's.
            def domain_of(line: str, parent=parent, lead=lead):
                first = _first_parent(line)
                return lead.domain if first is None else parent.individuals[first - 1].domain

            ranked = parent.ranking or [0]
            known = [(f"parent {i + 1}", exprs[i], parent.individuals[i].domain) for i in ranked]
            screen = _screen(viability, known, domain_of, self.params.grid)
        children = breed(exprs, ops, rng, domain=lead.domain, iso=0.0, screen=screen,
                         retries=0 if viability is None else viability.retries, **breed_kwargs)
        individuals = [_child_individual(child, parent, lead) for child in children]
        lines = [_op_line(op) for op in ops]
        generation = Generation(new_id, parent.id, individuals, [], lines)
        self.generations.append(generation)
        self._current = new_id
        self.last_screen = screen
        return generation

    # -- lineage ----------------------------------------------------------------------------
    def lineage(self, index: int, gen: int | None = None, max_depth: int | None = None):
        """Ancestry of an individual; see :func:`ancestry`."""
        return ancestry(self, self._current if gen is None else gen, index, max_depth=max_depth)

    # -- persistence ------------------------------------------------------------------------
    def to_json(self) -> str:
        """The session as JSON text (sorted keys, floats as exact ``repr`` strings, newline at end)."""
        return json.dumps(_encode_session(self), sort_keys=True, indent=1, allow_nan=False,
                          ensure_ascii=False) + "\n"

    @classmethod
    def from_json(cls, text: str, path: str | None = None, directory=None) -> "Session":
        """Parse :meth:`to_json` text; bad input raises one :class:`ga.errors.FormatError`."""
        return _decode_session(text, path or "<string>", directory)

    def save(self, directory: str | os.PathLike | None = None) -> str:
        """Write ``session.json`` atomically into ``directory`` (default :attr:`directory`).

        Returns the path written.  A failure leaves the previous file intact.
        """
        directory = self.directory if directory is None else os.fspath(directory)
        if directory is None:
            raise ValueError("the session has no directory; pass one")
        os.makedirs(directory, exist_ok=True)
        self.directory = directory
        path = os.path.join(directory, SESSION_FILE)
        atomic_write_text(path, self.to_json())
        return path

    def autosave(self) -> str | None:
        """:meth:`save` if the session has a directory; returns the path or None."""
        return self.save() if self.directory is not None else None

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Session":
        """Load a session from its directory or its ``session.json``.

        Raises
        ------
        ga.errors.FormatError
            Truncated, corrupt or newer-version file – one line naming the file and the problem.
        FileNotFoundError
            No such file.
        """
        path = os.fspath(path)
        if os.path.isdir(path):
            directory, path = path, os.path.join(path, SESSION_FILE)
            if not os.path.exists(path):
                raise FileNotFoundError(errno.ENOENT, f"not a session directory (it has no {SESSION_FILE})",
                                        directory)
        else:
            directory = os.path.dirname(os.path.abspath(path))
        with open(path, "rb") as handle:
            raw = handle.read()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FormatError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", path) from None
        return _decode_session(text, path, directory)

    # -- misc -------------------------------------------------------------------------------
    def individual(self, gen: int, index: int) -> Individual:
        self._check(gen, index)
        return self.generations[gen].individuals[index]

    def _check(self, gen: int, index: int) -> None:
        if not 0 <= int(gen) < len(self.generations):
            raise IndexError(f"no generation {gen}; the session has {len(self.generations)}")
        if not 0 <= int(index) < len(self.generations[int(gen)]):
            raise IndexError(f"no individual {index} in generation {gen}")

    def _validate_generation(self, position: int, g: Generation) -> None:
        if g.id != position:
            raise ValueError(f"generation ids must be their positions; {g.id} is misplaced")
        if g.parent is not None and not 0 <= g.parent < g.id:
            raise ValueError(f"generation {g.id}: parent {g.parent} must be an earlier generation")
        n = len(g)
        if len(set(g.ranking)) != len(g.ranking) or any(not 0 <= i < n for i in g.ranking):
            raise ValueError(f"generation {g.id}: bad ranking {g.ranking}")
        if g.parent is not None:
            m = len(self.generations[g.parent])
            for k, ind in enumerate(g.individuals):
                if any(not 0 <= p < m for p in ind.parents):
                    raise ValueError(f"generation {g.id} individual {k}: parent out of range")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Session):
            return NotImplemented
        return self.to_json() == other.to_json()

    def __repr__(self) -> str:
        return (f"Session(seed={self.seed}, generations={len(self.generations)}, "
                f"current={self._current}, population={self.params.population})")


# --------------------------------------------------------------------------------------------
# lineage
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AncestorLink:
    """One edge of an ancestry: ``child`` was made from ``parents`` by ``op``."""

    child: tuple[int, int]
    parents: tuple[tuple[int, int], ...]
    op: str


def ancestry(session: Session, gen: int, index: int, max_depth: int | None = None):
    """The ancestors of individual ``index`` of generation ``gen``.

    Walks the parent links iteratively (a thousand generations cannot hit a recursion limit).

    Returns
    -------
    nodes : list of (generation id, index)
        The individual first, then its ancestors generation by generation (oldest last); each
        once.
    links : list of AncestorLink
        For every node with parents, the operation that made it.
    """
    session._check(gen, index)
    nodes = [(int(gen), int(index))]
    seen = {nodes[0]}
    links: list[AncestorLink] = []
    frontier = [nodes[0]]
    depth = 0
    while frontier and (max_depth is None or depth < max_depth):
        nxt = []
        for g, i in frontier:
            ind = session.generations[g].individuals[i]
            parent_gen = session.generations[g].parent
            if parent_gen is None or not ind.parents:
                continue
            parents = tuple((parent_gen, p) for p in ind.parents)
            links.append(AncestorLink((g, i), parents, ind.op))
            for p in parents:
                if p not in seen:
                    seen.add(p)
                    nodes.append(p)
                    nxt.append(p)
        frontier = nxt
        depth += 1
    return nodes, links


# --------------------------------------------------------------------------------------------
# helpers: breeding
# --------------------------------------------------------------------------------------------
def _generation_rng(seed: int, gen: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(gen),)))


_RANKING_KEYS = ("mutation", "crossover", "blend", "newcomer", "steepness", "elites", "blend_weights")
_BREED_KEYS = ("spread", "constants", "normalise_blends", "random_options", "to_power", "in_exponents",
               "into_exponents")

#: The ranking of paper mode (issue 12, part 5): mutation and crossover lines only.
PAPER_RANKING = {"mutation": 0.5, "crossover": 0.5, "blend": 0.0, "newcomer": 0.0, "elites": 0}

#: The range of the ``diversity`` level (more similar < 0 < more different).
DIVERSITY_RANGE = (-3, 3)


def diversity_settings(level: int, ranking, spread: float = 0.5, similarity: float = 0.9) -> dict:
    """What the "more different / more similar" level does to the breeder's parameters.

    Each step up multiplies the mutation spread by 1.4, the crossover share by 1.2 and the
    newcomer share by 1.5, divides the mutation share by 1.2, and lowers the repeat threshold by
    0.03 (children must differ more from each other and from their parents); each step down
    does the opposite.  Level 0 changes nothing.

    Parameters
    ----------
    level : int
        In :data:`DIVERSITY_RANGE`.
    ranking : ga.ranking.RankingParams
        The shares to scale.
    spread : float, default: 0.5
    similarity : float, default: 0.9

    Returns
    -------
    dict
        ``{"ranking": {"mutation", "crossover", "newcomer"}, "spread", "similarity"}``.
    """
    lo, hi = DIVERSITY_RANGE
    if isinstance(level, bool) or int(level) != level or not lo <= int(level) <= hi:
        raise ValueError(f"diversity must be an integer in [{lo}, {hi}], got {level!r}")
    d = int(level)
    return {
        "ranking": {"mutation": ranking.mutation / 1.2**d, "crossover": ranking.crossover * 1.2**d,
                    "newcomer": ranking.newcomer * 1.5**d},
        "spread": float(spread) * 1.4**d,
        "similarity": float(min(0.99, max(0.5, similarity - 0.03 * d))),
    }


def _viability_params(options: dict):
    from workbench.render.viability import ViabilityParams

    return ViabilityParams.from_dict(dict(options.get("viability", {}) or {}))


def _screen(viability, known, domain_of, grid: int):
    from workbench.render.viability import Screen

    # The tile rules judge each child on the session's own tile grid.
    return Screen(viability, domain_of, 0.0, known, grid=int(grid))


def _newcomer_options(options: dict) -> dict:
    from ga.breeding import NEWCOMER_OPTIONS

    return dict(NEWCOMER_OPTIONS) if options.get("envelope", True) else {"envelope": False, "closed": False}


def _first_parent(line: str) -> int | None:
    digits = ""
    for ch in line[1:]:
        if not ch.isdigit():
            break
        digits += ch
    return int(digits) if digits else None


def _tuple_lists(value):
    return tuple(value) if isinstance(value, list) else value


def _breeder():
    """(describe_ranking, breed, RankingParams) from the breeder's modules."""
    return describe_ranking, breed, RankingParams


def zero_level(ind: "Individual") -> Expr:
    """The individual's surface as ``f = 0``: its ``expr`` if ``iso`` is 0, else ``expr - tau``.

    The breeder works on f = 0; an individual with iso tau is bred (and exported) as f - tau,
    with the constant ``tau`` and canonical constant names (a1, a2, …).
    """
    if ind.iso == 0.0:
        return ind.expr
    return Expr(ind.expr.nodes + (Node("const", "tau", ind.iso), Node("-")), _trusted=True).renamed_constants()


def _op_line(op) -> str:
    if isinstance(op, str):
        return op.strip()
    text = getattr(op, "op", "") + ",".join(str(int(p)) for p in getattr(op, "parents", ()))
    weight = getattr(op, "weight", None)
    return text + (f",{weight:g}" if weight is not None else "")


def _child_individual(child, parent: Generation, lead: "Individual") -> Individual:
    lineage = child.lineage
    parents = tuple(int(p) - 1 for p in lineage.parents)  # Lineage numbers are 1-based
    # Children inherit the first parent's box (a newcomer the favourite's); all are f = 0.
    first = parent.individuals[parents[0]] if parents else lead
    name = first.name if lineage.op == "k" else ""
    return Individual(child.expr, first.domain, 0.0, name=name, op=lineage.line, parents=parents,
                      nodes=tuple(lineage.nodes), note=str(getattr(lineage, "note", "") or ""),
                      retries=lineage.retries, rejected=lineage.rejected)


# --------------------------------------------------------------------------------------------
# helpers: JSON encoding
# --------------------------------------------------------------------------------------------
def _fstr(value: float) -> str:
    # repr is the shortest string that reads back to the same double (exact round trip), and
    # spells NaN and the infinities as "nan", "inf", "-inf": inside a JSON string, never a bare
    # NaN / Infinity token.
    return repr(float(value))


def _encode_individual(ind: Individual) -> dict:
    return {
        "postfix": to_postfix(ind.expr),
        "constants": {name: _fstr(v) for name, v in ind.expr.constants.items()},
        "domain": [[_fstr(a), _fstr(b)] for a, b in ind.domain],
        "iso": _fstr(ind.iso),
        "name": ind.name,
        "op": ind.op,
        "parents": list(ind.parents),
        "nodes": list(ind.nodes),
        "note": ind.note,
        "retries": ind.retries,
        "rejected": list(ind.rejected),
    }


def _encode_session(s: Session) -> dict:
    return {
        "format": _FORMAT,
        "schema_version": SCHEMA_VERSION,
        "seed": s.seed,
        "current": s.current_id,
        "params": {
            "population": s.params.population,
            "grid": s.params.grid,
            "tile": s.params.tile,
            "breed": _encode_params(s.params.breed),
            "method": s.params.method,
        },
        "favourites": [list(f) for f in s.favourites],
        "generations": [
            {
                "id": g.id,
                "parent": g.parent,
                "ranking": list(g.ranking),
                "description": list(g.description),
                "individuals": [_encode_individual(ind) for ind in g.individuals],
            }
            for g in s.generations
        ],
    }


def _encode_params(params: dict) -> dict:
    # Floats as tagged repr strings so that they round-trip; ints, str, bool, None as they are.
    def enc(v):
        if isinstance(v, bool) or v is None or isinstance(v, (int, str)):
            return v
        if isinstance(v, float):
            return {"float": _fstr(v)}
        if isinstance(v, (list, tuple)):
            return [enc(x) for x in v]
        if isinstance(v, dict):
            return {str(k): enc(x) for k, x in v.items()}
        raise TypeError(f"breeding parameter of type {type(v).__name__} cannot be saved")

    return {str(k): enc(v) for k, v in params.items()}


class _Reader:
    """Validating accessors that raise one FormatError naming the JSON location."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, where: str, message: str):
        raise FormatError(f"{where}: {message}", self.path)

    def get(self, obj: Any, key: str, kind, where: str):
        if not isinstance(obj, dict):
            self.fail(where, "expected an object")
        if key not in obj:
            self.fail(where, f"missing field {key!r}")
        value = obj[key]
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if kind is int and isinstance(value, bool):
            ok = False
        if not ok:
            names = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
            self.fail(f"{where}.{key}", f"expected {names}, got {type(value).__name__}")
        return value

    def read_float(self, value: Any, where: str) -> float:
        if not isinstance(value, str):
            self.fail(where, f"expected a float string such as \"0.1\", got {type(value).__name__}")
        try:
            number = float(value)
        except ValueError:
            number = None
        # Only the canonical spelling (repr), so that what is read is exactly what was written.
        if number is None or repr(number) != value:
            self.fail(where, f"not an exact float string: {value!r} (expected repr of a float, e.g. '0.1')")
        return number

    def params(self, value: Any, where: str):
        if isinstance(value, dict) and set(value) == {"float"}:
            return self.read_float(value["float"], where)
        if isinstance(value, dict):
            return {k: self.params(v, f"{where}.{k}") for k, v in value.items()}
        if isinstance(value, list):
            return [self.params(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, float):
            self.fail(where, "floats must be stored as {\"float\": \"repr\"}")
        return value


def _decode_session(text: str, path: str, directory) -> Session:
    try:
        data = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        what = "truncated file" if exc.pos >= len(text.rstrip()) else "corrupt JSON"
        raise FormatError(f"{what}: {exc.msg}", path, exc.lineno, exc.colno) from None
    except ValueError as exc:  # from _refuse_constant
        raise FormatError(str(exc), path) from None
    except RecursionError:
        # json's decoder recurses once per [ or {: a hostile file nested 100,000 deep exhausts
        # the stack; no session is nested more than a few levels.
        raise FormatError("JSON nested too deeply to be a session", path) from None
    r = _Reader(path)
    if not isinstance(data, dict):
        r.fail("top level", "expected a JSON object")
    if data.get("format") != _FORMAT:
        r.fail("top level", f"not a workbench session (format field is {data.get('format')!r})")
    version = r.get(data, "schema_version", int, "top level")
    if version > SCHEMA_VERSION:
        r.fail("schema_version", f"written by a newer workbench (version {version}, this one reads "
                                 f"up to {SCHEMA_VERSION}); upgrade the workbench")
    if version < 1:
        r.fail("schema_version", f"invalid version {version}")

    p = r.get(data, "params", dict, "top level")
    try:
        params = SessionParams(
            population=r.get(p, "population", int, "params"),
            grid=r.get(p, "grid", int, "params"),
            tile=r.get(p, "tile", int, "params"),
            breed=r.params(r.get(p, "breed", dict, "params"), "params.breed"),
            # optional: sessions written before the field existed render linear
            method=r.get(p, "method", str, "params") if "method" in p else "linear",
        )
    except ValueError as exc:
        r.fail("params", str(exc))
    generations = []
    for gi, g in enumerate(r.get(data, "generations", list, "top level")):
        where = f"generations[{gi}]"
        individuals = []
        for ii, d in enumerate(r.get(g, "individuals", list, where)):
            w = f"{where}.individuals[{ii}]"
            consts = r.get(d, "constants", dict, w)
            constants = {k: r.read_float(v, f"{w}.constants.{k}") for k, v in consts.items()}
            postfix = r.get(d, "postfix", str, w)
            try:
                expr = parse_postfix(postfix, constants, path=path)
            except FormatError as exc:
                r.fail(f"{w}.postfix", exc.message)
            dom = r.get(d, "domain", list, w)
            if len(dom) != 3 or any(not isinstance(ab, list) or len(ab) != 2 for ab in dom):
                r.fail(f"{w}.domain", "expected three [min, max] pairs")
            try:
                domain = Domain([[r.read_float(v, f"{w}.domain") for v in ab] for ab in dom])
            except ValueError:
                r.fail(f"{w}.domain", "expected finite [min, max] pairs with min < max")
            ints = []
            for key in ("parents", "nodes"):
                values = r.get(d, key, list, w)
                if any(not isinstance(v, int) or isinstance(v, bool) for v in values):
                    r.fail(f"{w}.{key}", "expected a list of integers")
                ints.append(tuple(values))
            # retries / rejected came with issue 12; older files have none
            retries = d.get("retries", 0)
            rejected = d.get("rejected", [])
            if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
                r.fail(f"{w}.retries", "expected a non-negative integer")
            if not isinstance(rejected, list) or any(not isinstance(v, str) for v in rejected):
                r.fail(f"{w}.rejected", "expected a list of strings")
            individuals.append(Individual(
                expr, domain, r.read_float(r.get(d, "iso", str, w), f"{w}.iso"),
                name=r.get(d, "name", str, w), op=r.get(d, "op", str, w), parents=ints[0], nodes=ints[1],
                note=r.get(d, "note", str, w), retries=retries, rejected=tuple(rejected),
            ))
        parent = g.get("parent") if isinstance(g, dict) else None
        if parent is not None and (not isinstance(parent, int) or isinstance(parent, bool)):
            r.fail(f"{where}.parent", "expected an integer or null")
        ranking = r.get(g, "ranking", list, where)
        description = r.get(g, "description", list, where)
        if any(not isinstance(v, int) or isinstance(v, bool) for v in ranking):
            r.fail(f"{where}.ranking", "expected a list of integers")
        if any(not isinstance(v, str) for v in description):
            r.fail(f"{where}.description", "expected a list of strings")
        generations.append(Generation(r.get(g, "id", int, where), parent, individuals, list(ranking),
                                      list(description)))
    favourites = r.get(data, "favourites", list, "top level")
    if any(not isinstance(f, list) or len(f) != 2 or not all(isinstance(v, int) for v in f) for f in favourites):
        r.fail("favourites", "expected [generation, index] pairs")
    try:
        return Session(params, r.get(data, "seed", int, "top level"), generations,
                       current=r.get(data, "current", int, "top level"),
                       favourites=[tuple(f) for f in favourites], directory=directory)
    except (ValueError, IndexError) as exc:
        r.fail("session", str(exc))


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not JSON (floats are stored as strings such as \"nan\")")
