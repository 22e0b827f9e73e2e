"""The plectoneme problem shared by tests/test_plectoneme_plateau.py and
benchmarks/plectoneme_plateau.py (issue 28, must-show 1, 2 and 5).

Setup (units B = a = 1): length L = 200 a, clamped at s = 0, a sliding clamp along z at
s = L under the dead tension F = 0.0247 B/a², C = 3 B, EA = 10³ B/a², contact radius a and
the default barrier width (or another). The straight rod turned by Φ = 3.6 turns (past its
onset at about 3.35 turns, tests/test_plectoneme_onset.py) with a small localized kink
relaxes by descent into a ply; the ply is then followed by continuation in Φ.

Independent references, computed here:
* the hard-core ply relations of Clauvelin, Audoly & Neukirch (Biophys. J. 96, 2009, Eq. 9,
  no electrostatics): F R²/B = sin³α (cos α tan 2α − ½ sin α) at R = a gives the
  superhelical angle α, and M = (2/sin 2α)(B sin⁴α/(2R) + R F) the ply's torque
  (α = 20.0°, M = 0.0981 B/a at F a²/B = 0.0247);
* the ply radius R, half the distance between the strands' axes, measured from the nodes
  (each strand's axis: the cubic spline through its nodes);
* no strand passes through another: the link of the rod closed far along its end axis
  stays Φ/2π (it changes only by a passage), and min_gap ≥ −0.02 at every accepted state.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from derod import Boundary, End, Rod, relax
from derod.energy.contact import contact_summary, enable_contact
from derod.energy.rod_energy import end_reactions
from derod.model.writhe import held_link

A, B, C, F, EA = 1.0, 1.0, 3.0, 0.0247, 1e3
L = 200.0
TURNS = 3.6
BOUNDARY = Boundary(End("clamp"), End("slide", axis="z", force=(0.0, 0.0, F)))


def hard_core_ply(f: float) -> tuple[float, float]:
    """(α, M a/B) of the two-strand ply at R = a under F a²/B = f (Clauvelin et al. Eq. 9)."""
    def tension(al):
        return np.sin(al) ** 3 * (np.cos(al) * np.tan(2 * al) - 0.5 * np.sin(al)) - f

    al = brentq(tension, 1e-6, np.pi / 4 - 1e-9)
    return al, 2.0 / np.sin(2 * al) * (B * np.sin(al) ** 4 / (2 * A) + A * f)


def ply_radius(x: np.ndarray) -> float:
    """Half the mean distance between the strands' axes over the middle of the ply (a).

    The ply's nodes are those with a node farther than 8πa along the rod within 3a (their
    partner: the nearest such node). The other strand's axis is the cubic spline through
    the nodes in arclength (not the chords, which sag by h²κ/8 towards the ply's axis); from
    each node of the middle half of each strand its distance to that spline near the partner."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))]
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    d[np.abs(np.subtract.outer(s, s)) <= 8 * np.pi * A] = np.inf
    ply = np.flatnonzero(d.min(axis=1) < 3 * A)
    if ply.size < 12:
        raise ValueError("no ply: fewer than 12 nodes in contact along the rod")
    cut = int(np.argmax(np.diff(ply))) + 1  # the end loop between the two strands
    middle = np.concatenate([p[p.size // 4: p.size - p.size // 4] for p in (ply[:cut], ply[cut:])])
    axis = CubicSpline(s, x)
    h = float(np.max(np.diff(s)))
    dist = []
    for i in middle:
        t = s[int(np.argmin(d[i]))] + np.linspace(-h, h, 81)
        dist.append(np.linalg.norm(axis(t) - x[i], axis=1).min())
    return 0.5 * float(np.mean(dist))


def torque(rod) -> float:
    """The axial torque at the clamp (B/a)."""
    return float(-end_reactions(rod, BOUNDARY)["start_moment"][2])


def ply_by_descent(n_edges: int, width: float | None = None,
                   watch: list | None = None) -> Rod:
    """The straight rod at Φ = TURNS turns with a localized kink, relaxed into a ply
    (``width``: the barrier width; None: the default). ``watch``: a list that receives
    :func:`passage_measures` of every iterate of the descent and of Newton after it."""
    rod = Rod.straight(L, n_edges, B, C, EA, boundary=BOUNDARY, radius=A)
    enable_contact(rod, radius=A, width=width)
    rod.theta[:] = np.linspace(0.0, 2 * np.pi * TURNS, n_edges)
    s = rod.nodes[:, 2]
    bump = 0.5 * A * np.exp(-(((s - L / 2) / (10 * A)) ** 2))
    rod.nodes[:, 0] += bump * np.cos(s / A)
    rod.nodes[:, 1] += bump * np.sin(s / A)

    def see(it, stop: float = 0.0) -> bool:
        if watch is not None:
            watch.append(passage_measures(it.rod, TURNS))
        return it.residual < stop

    res = relax(rod, BOUNDARY, "minimize", max_iter=3000, callback=lambda it: see(it, 1e-6))
    res = relax(res.rod, BOUNDARY, "newton", callback=see)
    if not res.success:
        raise RuntimeError(f"the ply at {n_edges} edges: {res.message}")
    return res.rod


def passage_measures(rod, turns: float) -> tuple[float, float]:
    """(|Lk − Φ/2π|, min_gap / a) of a state at Φ = 2π turns: a strand passage shows in
    either."""
    s = contact_summary(rod)
    gap = np.inf if s["min_gap"] is None else s["min_gap"]
    return abs(held_link(rod)["link_turns"] - turns), gap
