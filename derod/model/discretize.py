"""Discrete rods sampled from the closed form, and perturbed starts.

Nodes ``x_i = X(s_i)`` at ``s_i = i L/N``; the material director of edge j is the closed-form
``d1`` at the edge midpoint transported (minimal rotation) from the closed-form tangent onto the
chord (PHYSICS.md §4). Rest lengths are ``L/N`` (the continuum rod is inextensible).
"""

from __future__ import annotations

import numpy as np

from derod.kernels.frames import transport
from derod.model.lancret import LancretHelix
from derod.model.rod import DEFAULT_RADIUS, Rod


def _chord_directors(t_mid: np.ndarray, d1_mid: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Transport each closed-form d1 from the curve tangent onto the chord tangent (N, 3)."""
    chords = np.diff(x, axis=0)
    chords /= np.linalg.norm(chords, axis=1)[:, None]
    out = np.empty_like(d1_mid)
    for j in range(len(chords)):
        transport(np.ascontiguousarray(t_mid[j]), np.ascontiguousarray(chords[j]),
                  np.ascontiguousarray(d1_mid[j]), out[j])
    return out


def rod_on_helix(
    helix: LancretHelix,
    n_edges: int,
    B: np.ndarray,
    C: np.ndarray,
    EA: np.ndarray | None = None,
    radius: float = DEFAULT_RADIUS,
) -> Rod:
    """The closed-form helix sampled as a discrete rod with per-edge B, C, EA (N,).

    Rest state: straight and untwisted for K0 = 0; for K0 > 0 the closed-form rest helix with
    its twist-free material frame, sampled the same way. Rest lengths are L/N in both cases.
    """
    L = helix.length
    s = np.linspace(0.0, L, n_edges + 1)
    sm = 0.5 * (s[:-1] + s[1:])
    x = helix.centerline(s)
    t_mid, _, _ = helix.frenet(sm)
    d1_mid, _, _ = helix.material_frame(sm)
    rod = Rod.from_nodes(x, B, C, EA, d1=_chord_directors(t_mid, d1_mid, x), rest="straight",
                         radius=radius)
    if helix.K0 > 0:
        xr = helix.rest_centerline(s)
        tr, _, _ = _rest_tangents(helix, sm)
        d1r, _, _ = helix.rest_material_frame(sm)
        rest = Rod.from_nodes(xr, B, C, EA, d1=_chord_directors(tr, d1r, xr), rest="straight",
                              radius=radius)
        rod.set_rest_from(rest)
    rod.rest_lengths = np.full(n_edges, L / n_edges)
    rod.meta["lancret"] = {"M3": helix.M3, "kappa0": helix.kappa0, "K0": helix.K0,
                           "length": L}
    return rod


def _rest_tangents(helix: LancretHelix, s: np.ndarray):
    """Tangent of the rest curve (the third vector of its material frame is the tangent)."""
    d1, d2, d3 = helix.rest_material_frame(s)
    return d3, d1, d2


def perturb(rod: Rod, amplitude: float, seed: int, scale: float, n_modes: int = 4,
            fixed: tuple[int, int] = (2, 2)) -> Rod:
    """A copy of ``rod`` with a smooth, seeded random perturbation of the interior.

    Positions move by at most ``amplitude·scale`` (e.g. scale = r0, or L for a straight rod),
    angles by at most ``amplitude`` radians. The perturbation is a sum of ``n_modes`` random
    sine modes times a smooth window, and vanishes on the first/last ``fixed`` nodes (the clamps)
    and on their edges' angles.
    """
    if not (np.isfinite(amplitude) and amplitude >= 0):
        raise ValueError(f"perturbation amplitude must be >= 0, got {amplitude!r}")
    out = rod.copy()
    if amplitude == 0:
        return out
    rng = np.random.default_rng(seed)
    n = rod.n_edges
    i0, i1 = fixed[0] - 1, n - fixed[1] + 1  # window zero at nodes i0 and i1
    u_nodes = np.clip((np.arange(n + 1) - i0) / (i1 - i0), 0.0, 1.0)
    u_edges = np.clip((np.arange(n) + 0.5 - i0) / (i1 - i0), 0.0, 1.0)

    def field(u, ncomp):
        k = np.arange(1, n_modes + 1)
        coef = rng.standard_normal((n_modes, ncomp)) / k[:, None]
        f = np.sin(np.pi * np.outer(u, k)) @ coef
        f *= (np.sin(np.pi * u) ** 2)[:, None]
        peak = np.abs(f).max()
        return f / peak if peak > 0 else f

    dx = field(u_nodes, 3) * amplitude * scale
    dth = field(u_edges, 1)[:, 0] * amplitude
    dx[: fixed[0]] = 0.0
    dx[n + 1 - fixed[1] :] = 0.0
    dth[: fixed[0] - 1] = 0.0
    dth[n - fixed[1] + 1 :] = 0.0
    out.nodes += dx
    out.theta += dth
    return out
