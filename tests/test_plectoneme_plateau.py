"""The plectoneme's plateau (issue 28, must-show 1, 2 and 5): a twisted rod under tension,
turned past its buckling, forms a ply in self-contact whose torque and radius are the
hard-core ply's, along its plateau, converged in the barrier width and in N.

The problem and its independent references (the hard-core ply relations of Clauvelin,
Audoly & Neukirch 2009, solved there; the ply radius measured from the nodes; the link):
tests/plectoneme_checks.py.
"""

from __future__ import annotations

import numpy as np
import plectoneme_checks as pc
import pytest

from derod import relax
from derod.analysis.continuation import continue_branch
from derod.analysis.spectrum import spectrum
from derod.energy.contact import contact_summary, enable_contact


def check_state(rod, turns: float) -> None:
    """No strand passed another, none is inside the other's tube."""
    link_error, gap = pc.passage_measures(rod, turns)
    assert link_error < 0.05
    assert gap >= -0.02


@pytest.mark.slow
def test_the_ply_keeps_the_hard_core_torque_and_radius_along_its_plateau():
    alpha, m_ply = pc.hard_core_ply(pc.F * pc.A**2 / pc.B)
    assert np.degrees(alpha) == pytest.approx(20.0, abs=0.1)
    watch: list[tuple[float, float]] = []
    rod = pc.ply_by_descent(200, watch=watch)
    # every iterate of the descent (the rod buckles, loops, touches and plies) keeps the link
    # and stays out of the other strand's tube
    assert len(watch) > 50
    assert max(w[0] for w in watch) < 0.05
    assert min(w[1] for w in watch) >= -0.02
    assert spectrum(rod, pc.BOUNDARY, k=2, warn=False).morse_index == 0
    check_state(rod, pc.TURNS)
    assert contact_summary(rod)["pairs"] > 0
    torques, radii, ext = [], [], []

    def see(p):
        check_state(p.rod, p.param / (2 * np.pi))
        if p.morse_index == 0:
            torques.append(pc.torque(p.rod))
            radii.append(pc.ply_radius(p.rod.nodes) / pc.A)
            ext.append(p.rod.nodes[-1, 2])

    r = rod.copy()
    phi0 = 2 * np.pi * pc.TURNS
    r.theta[-1] -= phi0  # the parameter adds λ to the held angle
    res = continue_branch(r, pc.BOUNDARY, "end_rotation", phi0, phi0 + 2 * np.pi * 0.5,
                          steps=20, switch=False, callback=see, max_points=40)
    assert len(torques) >= 5, res.message
    for m, rr in zip(torques, radii, strict=True):
        assert m == pytest.approx(m_ply, rel=0.03)
        assert 0.97 < rr < 1.05
    # a plateau: the torque stays put while the end rotation goes on (the end moves in)
    assert max(torques) - min(torques) < 0.01 * m_ply
    assert ext[-1] < ext[0] - 1.0
    # the barrier width halved: the torque moves by less than 1 %
    half = rod.copy()
    par = half.meta["contact"]
    enable_contact(half, radius=par["radius"], width=0.5 * par["width"])
    res = relax(half, pc.BOUNDARY, "newton")
    assert res.success, res.message
    check_state(res.rod, pc.TURNS)
    assert pc.torque(res.rod) == pytest.approx(pc.torque(rod), rel=0.01)
    assert pc.torque(res.rod) == pytest.approx(m_ply, rel=0.03)


@pytest.mark.slow
def test_the_ply_torque_converges_in_the_number_of_edges():
    m = {}
    for n in (200, 400):
        rod = pc.ply_by_descent(n)
        check_state(rod, pc.TURNS)
        assert spectrum(rod, pc.BOUNDARY, k=2, warn=False).morse_index == 0
        m[n] = pc.torque(rod)
        assert 0.97 < pc.ply_radius(rod.nodes) / pc.A < 1.05
    assert m[400] == pytest.approx(m[200], rel=0.01)
    assert m[400] == pytest.approx(pc.hard_core_ply(pc.F * pc.A**2 / pc.B)[1], rel=0.03)
