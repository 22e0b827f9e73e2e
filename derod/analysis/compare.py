"""Comparison of a discrete rod with the closed form (docs/physics.md §5), and convergence orders.

The closed form is sampled at the placement's arclengths (:meth:`Boundary.node_arclengths`:
with centred clamps the interior vertices sit at s = h/2, 3h/2, …, L − h/2), the material
points the nodes of a rod built on the closed form sample; not at the sums of the rest lengths,
which are the chords there (shorter by O(h²), :func:`derod.model.discretize.rod_on_helix`).

All errors are maxima over the interior vertices (or interior edges for torsion), relative to
the maximum of the closed-form quantity (for the twist of an unstressed intrinsic helix, where
k3 ≡ 0, relative to max sqrt(kF² + τF²)), except the centerline (relative to r0, or to L for a
straight rod) and the clamp force (relative to M3·kF(0), or to M3/L for a straight rod).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from derod.energy.rod_energy import end_reactions
from derod.model.boundary import Boundary
from derod.model.lancret import LancretHelix
from derod.model.rod import Rod

ERROR_KEYS = ("curvature", "torsion", "twist", "centerline", "clamp_force", "clamp_moment",
              "max_strain")


@dataclass(frozen=True)
class Comparison:
    """Errors of a discrete rod against the closed form (None where undefined)."""

    errors: dict[str, float | None]
    clamp_force: np.ndarray  # end clamp reaction force (3,)
    clamp_moment: np.ndarray  # end clamp reaction moment (3,)
    closed_form_moment: np.ndarray  # (m3/cos α) a (3,)


def compare(rod: Rod, helix: LancretHelix, boundary: Boundary | None = None,
            reactions: dict[str, np.ndarray] | None = None) -> Comparison:
    """Errors of ``rod`` (clamped at ``helix``, N edges) against the closed form.
    ``reactions``: those of :func:`derod.energy.rod_energy.end_reactions` at ``rod`` under
    ``boundary`` if computed already (:attr:`derod.analysis.equilibrium.Equilibrium.
    reactions`)."""
    boundary = boundary or Boundary.clamped()
    L = helix.length
    # the placement (centred clamps: s_0 = −h/2); the rest lengths are chords, so their sums
    # fall short of these by O(h²)
    s = boundary.node_arclengths(L, rod.n_edges)
    si = s[1:-1]
    straight = helix.kappa0 == 0
    kf = helix.kF(si)
    k3 = helix.k3(si)
    errs: dict[str, float | None] = {}
    kappa = rod.curvature()
    if straight:
        errs["curvature"] = float(np.max(np.abs(kappa)) * L)
        errs["torsion"] = None
    else:
        errs["curvature"] = float(np.max(np.abs(kappa - kf)) / np.max(np.abs(kf)))
        sm = (0.5 * (s[:-1] + s[1:]))[1:-1]
        tau = helix.tauF(sm)
        errs["torsion"] = float(np.max(np.abs(rod.torsion() - tau)) / np.max(np.abs(tau)))
    k3_scale = float(np.max(np.abs(k3)))
    if k3_scale == 0.0:  # unstressed intrinsic helix: no twist; scale by the Darboux vector
        k3_scale = float(np.max(np.hypot(kf, helix.tauF(si))))
    errs["twist"] = float(np.max(np.abs(rod.twist_density() - k3)) / k3_scale)
    scale = L if straight else helix.r0
    inside = (s >= 0.0) & (s <= helix.span)  # the outer clamp nodes lie beyond [0, L]
    errs["centerline"] = float(np.max(np.linalg.norm(
        rod.nodes[inside] - helix.centerline(s[inside]), axis=1)) / scale)
    reac = end_reactions(rod, boundary) if reactions is None else reactions
    f_scale = abs(helix.M3) / L if straight else abs(helix.M3) * helix.kappa0
    m_cf = helix.moment
    errs["clamp_force"] = float(np.linalg.norm(reac["end_force"]) / f_scale)
    m_norm = np.linalg.norm(m_cf)
    errs["clamp_moment"] = (
        float(np.linalg.norm(reac["end_moment"] - m_cf) / m_norm) if m_norm > 0
        else float(np.linalg.norm(reac["end_moment"]) / (abs(helix.M3) or 1.0))
    )
    errs["max_strain"] = float(np.max(np.abs(rod.strain())))
    return Comparison(errs, reac["end_force"], reac["end_moment"], m_cf)


def observed_orders(ns: list[int], errors: list[dict]) -> list[dict]:
    """log2 of successive error ratios per key (None where an error is undefined or zero)."""
    out = []
    for a, b, na, nb in zip(errors[:-1], errors[1:], ns[:-1], ns[1:], strict=True):
        row = {}
        for k in a:
            ea, eb = a[k], b[k]
            if ea is None or eb is None or ea <= 0 or eb <= 0:
                row[k] = None
            else:
                row[k] = float(np.log(ea / eb) / np.log(nb / na))
        out.append(row)
    return out
