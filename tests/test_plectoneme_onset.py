"""A long twisted rod under tension with self-contact on, turned by continuation in the end
rotation: its buckling onset and the loop that closes on itself (issue 28, must-show 1 and 2;
the ply's plateau: tests/test_plectoneme_plateau.py).

Setup (units B = a = 1): length L = 300 a, clamped at s = 0, a sliding clamp along z at s = L
under the dead tension F = 0.0247 B/a², C = 3 B, contact radius a.

Independent references:
* the onset: the straight twisted rod carries M = C Φ / L and first buckles at the first
  root above 2√(BF) of the axial-slider determinant (derived in tests/test_sliding_clamp.py)
  f(M) = −2 (Δ/L) sin(θ₊/2) sin(θ₋/2) + (L F/B) sin(Δ/2), θ± = k± L, Δ = θ₊ − θ₋,
  k± = (M ± √(M² − 4BF)) / 2B; for a long rod it tends to the localized-helix value 2√(BF).
* no strand passes through another: the link of the rod closed far along its end axis is the
  imposed end rotation Φ/2π (it changes only by a passage), at every accepted point; every
  accepted state keeps min_gap ≥ −0.02.

Past the onset the branch is subcritical: the localized helix grows into a loop while the
torque drops and the end rotation goes back, until the loop's strands come into contact.
(Past that contact the branch turns sharply into the ply; the pseudo-arclength walk does
not follow that turn: the ply is reached by descent in tests/test_plectoneme_plateau.py.)
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from derod import Boundary, End, Rod
from derod.analysis.continuation import continue_branch
from derod.energy.contact import contact_summary, enable_contact
from derod.energy.rod_energy import end_reactions
from derod.model.writhe import held_link

A, B, C, F, EA = 1.0, 1.0, 3.0, 0.0247, 1e3
L, N = 300.0, 300


def _onset_moment() -> float:
    def f(M):
        disc = np.sqrt(M * M - 4 * B * F)
        tp, tm = (M + disc) / (2 * B) * L, (M - disc) / (2 * B) * L
        d = tp - tm
        return -2 * (d / L) * np.sin(tp / 2) * np.sin(tm / 2) + (L * F / B) * np.sin(d / 2)

    m0 = 2 * np.sqrt(B * F)
    Ms = np.linspace(m0 * (1 + 1e-9), 1.1 * m0, 200001)
    v = f(Ms)
    i = int(np.flatnonzero(np.sign(v[1:]) != np.sign(v[:-1]))[0])
    return float(brentq(f, Ms[i], Ms[i + 1]))


@pytest.mark.slow
def test_long_twisted_rod_buckles_near_2_sqrt_BF_and_its_loop_keeps_the_link():
    m_c = _onset_moment()
    assert m_c == pytest.approx(2 * np.sqrt(B * F), rel=5e-3)  # a long rod
    b = Boundary(End("clamp"), End("slide", axis="z", force=(0.0, 0.0, F)))
    rod = Rod.straight(L, N, B, C, EA, boundary=b, radius=A)
    enable_contact(rod, radius=A)
    start = 0.985 * m_c * L / C  # on the straight branch, just below the onset
    res = continue_branch(rod, b, "end_rotation", start, 2 * np.pi * 7, steps=260,
                          ds_max=40.0, max_points=44)
    assert res.critical, res.message
    cr = res.critical[0]
    assert cr["resolved"] and cr["kind"] == "bifurcation"
    m_found = C * cr["value"] / L
    # h = a: the O((h √(F/B))²) discretization error is a few 0.1 %
    assert m_found == pytest.approx(m_c, rel=1e-2)
    assert m_found == pytest.approx(2 * np.sqrt(B * F), rel=1e-2)
    gaps, writhes = [], []
    for p in res.points:
        link = held_link(p.rod)
        assert abs(link["link_turns"] - p.param / (2 * np.pi)) < 0.05
        s = contact_summary(p.rod)
        assert s["min_gap"] >= -0.02
        gaps.append(s["min_gap"])
        writhes.append(link["writhe"])
    # the loop: writhe of about a turn, its strands near contact, the torque well below onset
    assert max(abs(w) for w in writhes) > 0.5
    assert min(gaps) < 0.5
    assert abs(end_reactions(res.points[-1].rod, b)["start_moment"][2]) < 0.5 * m_c
