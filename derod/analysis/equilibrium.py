"""The final state of a solve and what is known there, each computed once: built once after a
solve (:func:`derod.studies.relax_run.relax_scene`, the stability study), then read by the
report (reactions, Morse index), the VTK files (internal force and moment) and the stability
study (spectrum) instead of each evaluating the rod again.

Every quantity is computed when first asked for and kept: a run that writes no meshes never
computes the resultants, a failed run never the Morse index. The rod is the solver's, not a
copy, and must not be changed while the object is in use.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from derod.analysis.spectrum import Index, Spectrum, morse_index, spectrum
from derod.energy.resultants import internal_resultants
from derod.energy.rod_energy import end_reactions
from derod.model.boundary import Boundary
from derod.model.rod import Rod


class Equilibrium:
    """The rod at the end of a solve under ``boundary``, with the quantities every consumer
    reads: :attr:`resultants`, :attr:`reactions`, :attr:`morse` and :meth:`spectrum`."""

    def __init__(self, rod: Rod, boundary: Boundary):
        self.rod = rod
        self.boundary = boundary
        self._spectra: dict[tuple, Spectrum] = {}

    def __repr__(self) -> str:
        known = [k for k in ("resultants", "reactions", "morse") if k in self.__dict__]
        if self._spectra:
            known.append("spectrum")
        return f"Equilibrium(edges={self.rod.n_edges}, computed={known})"

    @property
    def finite(self) -> bool:
        return bool(self.rod.is_finite())

    @cached_property
    def resultants(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(force (N, 3) per edge, moment (N+1, 3) per vertex) of
        :func:`derod.energy.resultants.internal_resultants`; None for a closed rod (a ring cut
        once stays connected) or a rod that is not finite."""
        if self.rod.closed or not self.finite:
            return None
        return internal_resultants(self.rod, self.boundary)

    @cached_property
    def reactions(self) -> dict[str, np.ndarray] | None:
        """The forces and moments the supports exert (:func:`derod.energy.rod_energy.
        end_reactions`); None for a closed rod or a rod that is not finite."""
        if self.rod.closed or not self.finite:
            return None
        with np.errstate(all="ignore"):
            return end_reactions(self.rod, self.boundary)

    @cached_property
    def morse(self) -> Index:
        """Morse index, nullity and symmetries of the plain (not mass-weighted) Hessian: O(N),
        without eigenpairs (:func:`derod.analysis.spectrum.morse_index`)."""
        return morse_index(self.rod, self.boundary, mass_weighted=False)

    def spectrum(self, k: int = 6, mass_weighted: bool = True, density: float = 1.0,
                 vectors: bool = True) -> Spectrum:
        """The ``k`` lowest eigenpairs (:func:`derod.analysis.spectrum.spectrum`, no
        warnings), computed once per set of arguments; with ``vectors`` False a spectrum
        already computed with vectors is returned."""
        key = (int(k), bool(mass_weighted), float(density))
        got = self._spectra.get(key + (True,)) or self._spectra.get(key + (bool(vectors),))
        if got is None:
            got = spectrum(self.rod, self.boundary, k=k, mass_weighted=mass_weighted,
                           density=density, vectors=vectors, warn=False)
            self._spectra[key + (bool(vectors),)] = got
        return got
