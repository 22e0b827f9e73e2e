"""Writhe, twist and link of a closed rod (docs/physics.md §9).

``writhe`` is the Gauss double integral Wr = (1/4π) ∮∮ (t(s) × t(σ))·(x(s) − x(σ)) /
|x(s) − x(σ)|³ ds dσ of the closed polygon, evaluated exactly for straight segments by the
solid-angle formula of Klenin & Langowski (Biopolymers 54, 307 (2000)): for segments i ≠ j
(p1 → p2, p3 → p4), with r_ab = p_b − p_a and the unit normals n1 ∝ r13 × r14,
n2 ∝ r14 × r24, n3 ∝ r24 × r23, n4 ∝ r23 × r13,

    Ω_ij = sign((r34 × r12)·r13) Σ_k arcsin(n_k · n_{k+1})   (k cyclic),

(each arcsin evaluated as π/2 − ∠(n_k, n_{k+1}) with the angle from atan2, which keeps full
precision where n_k·n_{k+1} → ±1),

and Wr = Σ_{i<j} Ω_ij / 2π (Ω_ij is the signed solid angle the pair sweeps, doubled by the
symmetric sum over i ≠ j; adjacent segments contribute 0). O(N²) work in blocks of rows.
"""

from __future__ import annotations

import numpy as np

from derod.model.rod import Rod

LINK_MAX_EDGES = 4000
"""Above this many edges the O(N²) writhe is not evaluated (:func:`link`: None)."""
BLOCK = 256
"""Rows of segment pairs per vectorized block (memory O(BLOCK·N))."""


def _unit_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c = np.cross(a, b)
    n = np.linalg.norm(c, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, c / np.where(n > 0, n, 1.0), 0.0)


def _pair_solid_angles(p1, p2, p3, p4) -> np.ndarray:
    """Ω for segment pairs (p1 → p2, p3 → p4), arrays (..., 3) broadcast together."""
    r13, r14, r23, r24 = p3 - p1, p4 - p1, p3 - p2, p4 - p2
    n = (_unit_cross(r13, r14), _unit_cross(r14, r24), _unit_cross(r24, r23),
         _unit_cross(r23, r13))
    om = np.zeros(np.broadcast_shapes(p1.shape, p3.shape)[:-1])
    for k in range(4):
        a, b = n[k], n[(k + 1) % 4]
        # arcsin(a·b) = π/2 − ∠(a, b), with the angle from atan2: accurate where a·b → ±1
        ang = np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))
        om += np.where(np.any(a != 0, axis=-1) & np.any(b != 0, axis=-1), 0.5 * np.pi - ang,
                       0.0)
    sgn = np.sign(np.sum(np.cross(p4 - p3, p2 - p1) * r13, axis=-1))
    return om * sgn


def writhe_of_polygon(x: np.ndarray) -> float:
    """Writhe of the closed polygon through the points x (N, 3) (x_0 not repeated)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 3:
        raise ValueError(f"a closed polygon needs (N >= 3, 3) points, got {x.shape}")
    n = x.shape[0]
    a, b = x, np.roll(x, -1, axis=0)  # segment i: a[i] → b[i]
    total = 0.0
    for i0 in range(0, n, BLOCK):
        i = np.arange(i0, min(i0 + BLOCK, n))
        om = _pair_solid_angles(a[i, None], b[i, None], a[None, :], b[None, :])
        j = np.arange(n)
        gap = (j[None, :] - i[:, None]) % n
        keep = (j[None, :] > i[:, None]) & (gap != 1) & (gap != n - 1)  # i < j, not adjacent
        total += float(np.sum(np.where(keep, om, 0.0)))
    return total / (2.0 * np.pi)


def writhe(rod: Rod) -> float:
    """Writhe of a closed rod's centerline (a ValueError for an open rod)."""
    if not rod.closed:
        raise ValueError("writhe: the rod is open (writhe and link need a closed centerline)")
    return writhe_of_polygon(rod.nodes)


def total_twist(rod: Rod) -> float:
    """Tw in turns: the discrete twists Σ_i m_i / 2π of a closed rod (closure included)."""
    if not rod.closed:
        raise ValueError("total_twist: the rod is open")
    r = rod.copy()
    r.refresh_frames()
    return float(np.sum(r.strains()[1])) / (2.0 * np.pi)


def link(rod: Rod) -> float | None:
    """Lk = Tw + Wr in turns of a closed rod (Călugăreanu; conserved while the rod does not
    pass through itself); None above LINK_MAX_EDGES edges or for a non-finite rod."""
    if not rod.closed:
        raise ValueError("link: the rod is open")
    if rod.n_edges > LINK_MAX_EDGES or not rod.is_finite():
        return None
    return total_twist(rod) + writhe(rod)


CLOSURE_FAR = 1.0e4
"""An open rod is closed this many times its extent away (:func:`closed_far`)."""


def closed_far(nodes: np.ndarray, far: float = CLOSURE_FAR) -> np.ndarray:
    """The closed polygon (M, 3) of an open centerline (N+1, 3) held at both ends: straight
    lines along the end tangents out to ``far`` × the rod's extent D, joined by a return
    through three far corners (docs/physics.md, "Self-contact").

    With the end tangents t0 (at the start, along the rod) and t1, the points
    P0 = x_0 − far·D t0 and P1 = x_N + far·D t1 are joined by P1 + far·D u, P0 + far·D u,
    u a unit vector normal to P1 − P0 (the one closest to normal to t0 and t1 as well).
    A straight rod closes into a planar rectangle (Wr = 0). The closure's own effect on the
    writhe falls like 1/far (a two-turn helix: 9e-5 from far = 100 to 1000, 1e-5 from 1000 to
    10⁴, 2e-11 from 10⁴ to 10⁵; tests/test_contact_link.py).
    """
    x = np.asarray(nodes, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 3:
        raise ValueError(f"an open centerline needs (N+1 >= 3, 3) nodes, got {x.shape}")
    if not (np.isfinite(far) and far > 1):
        raise ValueError(f"far must be a number > 1, got {far!r}")
    t0 = x[1] - x[0]
    t1 = x[-1] - x[-2]
    t0 = t0 / np.linalg.norm(t0)
    t1 = t1 / np.linalg.norm(t1)
    centre = 0.5 * (x.min(axis=0) + x.max(axis=0))
    d = max(float(np.max(np.linalg.norm(x - centre, axis=1))), 1e-300)
    r = far * 2.0 * d
    p0 = x[0] - r * t0
    p1 = x[-1] + r * t1
    e = p1 - p0
    e = e / np.linalg.norm(e)
    # u ⟂ e, as normal to t0 and t1 as can be: the least-used direction of (e, t0, t1)
    w, v = np.linalg.eigh(np.outer(e, e) * 1e6 + np.outer(t0, t0) + np.outer(t1, t1))
    u = v[:, 0] - np.dot(v[:, 0], e) * e
    u = u / np.linalg.norm(u)
    return np.vstack([p0, x, p1, p1 + r * u, p0 + r * u])


def held_link(rod: Rod, far: float = CLOSURE_FAR) -> dict | None:
    """For an open rod held at both ends: ``twist_turns`` Tw = Σ m_i/2π, ``writhe`` Wr of the
    centerline closed far along its end tangents (:func:`closed_far`) and ``link_turns``
    Tw + Wr, all in turns. Tw + Wr changes only when the rod passes through itself (or an end
    turns). None for a non-finite (or overflowing, |x| ≥ 1e100) rod or above LINK_MAX_EDGES
    edges."""
    if rod.closed:
        raise ValueError("held_link: the rod is closed (use link)")
    if rod.n_edges > LINK_MAX_EDGES or not rod.is_finite() or \
            not np.all(np.abs(rod.nodes) < 1e100):
        return None  # (a state that overflowed has no closure to measure)
    r = rod.copy()
    r.refresh_frames()
    tw = float(np.sum(r.strains()[1])) / (2.0 * np.pi)
    wr = writhe_of_polygon(closed_far(rod.nodes, far))
    return {"twist_turns": tw, "writhe": wr, "link_turns": tw + wr}
