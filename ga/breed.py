"""The genetic breeder's public API in one place (paper, sections 3–4).

Re-exports :mod:`ga.operators` (mutation, crossover, blend, bloat control),
:mod:`ga.breeding` (breeder descriptions → next generation, lineage),
:mod:`ga.ranking` (ranking → breeder description), :mod:`ga.random_trees` (random trees and
initial populations) and :mod:`ga.simplification` (simplification for display).

Note: ``ga.breed`` as an *attribute* of the package is the function :func:`breed`; import
names from this module with ``from ga.breed import mutate, crossover, ...``.
"""

from .breeding import BREED_OPS, NEWCOMER_OPTIONS, Child, Lineage, Screen, Verdict, breed
from .operators import (
    DEFAULT_LIMITS,
    MUTABLE_OPERATORS,
    Limits,
    blend,
    crossover,
    crossover_at,
    crossover_points,
    field_orientation,
    field_scale,
    mutate,
    mutate_at,
    mutation_points,
    root_chain,
    static_limit,
)
from .random_trees import (
    ENVELOPE_STRENGTH,
    closed_in,
    crosses_level,
    library_members,
    library_population,
    population_from_file,
    random_expr,
    random_population,
    rescaled,
    enveloped,
)
from .random_trees import DEFAULT_DOMAIN
from .ranking import RankingParams, describe_ranking, parent_counts
from .simplification import identity_rules, simplify

__all__ = [
    "BREED_OPS",
    "Child",
    "Lineage",
    "breed",
    "NEWCOMER_OPTIONS",
    "Screen",
    "Verdict",
    "DEFAULT_LIMITS",
    "MUTABLE_OPERATORS",
    "Limits",
    "blend",
    "crossover",
    "crossover_at",
    "crossover_points",
    "field_scale",
    "field_orientation",
    "mutate",
    "mutate_at",
    "mutation_points",
    "root_chain",
    "static_limit",
    "ENVELOPE_STRENGTH",
    "closed_in",
    "crosses_level",
    "library_members",
    "library_population",
    "population_from_file",
    "random_expr",
    "random_population",
    "rescaled",
    "enveloped",
    "DEFAULT_DOMAIN",
    "RankingParams",
    "describe_ranking",
    "parent_counts",
    "identity_rules",
    "simplify",
]
