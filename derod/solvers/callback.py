"""What a solver callback sees, and how it stops the solver.

Every solver (``newton``, ``minimize``, ``dynamics``) calls ``callback(iterate)`` once per
iteration (per time step for dynamics) with an :class:`Iterate`. A callback that returns a
true value stops the solver: the result has status ``STOPPED`` and the current state. A
callback may also raise ``KeyboardInterrupt`` (status ``INTERRUPTED``). Example::

    def watch(it: derod.Iterate) -> bool:
        print(it.iteration, it.residual)
        return it.rod.nodes[-1, 0] > 0.3   # stop once the tip has moved far enough

    derod.relax(rod, bc, callback=watch)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from derod.model.rod import Rod


@dataclass(frozen=True)
class Iterate:
    """One iteration of a solver, as a callback sees it.

    ``rod`` is the solver's current state, not a copy: read it, or ``rod.copy()`` it to keep
    it (the solver goes on changing it); never modify it. ``residual``: max |free generalized
    force| (scaled force units). ``energy``: the elastic energy plus the load potential.
    ``time``: simulated time (dynamics), else None. ``tol``: the residual tolerance the run
    stops at (resolved: the relative default made absolute), None if not known.
    """

    method: str
    iteration: int
    residual: float
    energy: float
    rod: Rod
    time: float | None = None
    tol: float | None = None


Callback = Callable[[Iterate], object]
"""A solver callback: a true return value stops the solver (status ``STOPPED``)."""


class StopRequested(KeyboardInterrupt):
    """Raised inside a solver when its callback asks to stop (handled like an interrupt, with
    its own status)."""


def notify(callback: Callback | None, iterate: Iterate) -> None:
    """Call ``callback`` (if any); raise :class:`StopRequested` when it returns true."""
    if callback is not None and callback(iterate):
        raise StopRequested
