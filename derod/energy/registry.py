"""The registry of energy terms: the factories :class:`derod.energy.rod_energy.RodEnergy`
calls, in order, to build the terms of a rod under a boundary (:mod:`derod.energy.term`).

The elastic term comes first (its kernel writes the buffers the others add to). Adding a
term: its module, and one line here (or ``register(build)`` from outside the library).
"""

from __future__ import annotations

from collections.abc import Callable

from derod.energy import contact, dead_loads, elastic, end_couples
from derod.energy.term import Term

Factory = Callable[..., "Term | None"]

TERMS: list[Factory] = [
    elastic.build,
    dead_loads.build,
    end_couples.build,
    contact.build,
]


def register(factory: Factory) -> Factory:
    """Append ``factory(rod, boundary) -> Term | None`` to :data:`TERMS` (once); returns it,
    so it can be used as a decorator."""
    if factory not in TERMS:
        TERMS.append(factory)
    return factory


def build_terms(rod, boundary) -> list[Term]:
    """The terms that apply to ``rod`` under ``boundary``, elastic first."""
    out = []
    for factory in TERMS:
        term = factory(rod, boundary)
        if term is not None:
            out.append(term)
    return out
