"""The link of a rod held at both ends, closed far along its end tangents (issue 28):
Tw + Wr against closed forms written here (a twisted straight rod; Fuller's writhe of a
helix joined to its axis by planar bends)."""

from __future__ import annotations

import numpy as np
import pytest

from derod.analysis.writhe import closed_far, held_link
from derod.model.boundary import Boundary, End
from derod.model.rod import Rod
from derod.output.report import _held_fields


def _twisted_straight(turns: float, n_edges: int = 40) -> Rod:
    rod = Rod.straight(1.0, n_edges, 1.0, 1.0, boundary=Boundary.clamped())
    rod.theta[:] = 2.0 * np.pi * turns * np.arange(n_edges) / (n_edges - 1)
    return rod


@pytest.mark.parametrize("turns", [0.0, 0.3, 1.0, 3.0, -2.5])
def test_straight_clamped_rod_twisted_by_n_turns_has_link_n(turns):
    info = held_link(_twisted_straight(turns))
    assert abs(info["writhe"]) < 1e-9  # the closure of a straight rod is a planar rectangle
    assert info["link_turns"] == pytest.approx(turns, abs=1e-6)


def test_report_holds_the_link_for_clamp_clamp_and_clamp_slide_only():
    rod = _twisted_straight(1.0)
    for b in (Boundary.clamped(), Boundary(End("clamp"), End("slide", axis="z"))):
        assert _held_fields(rod, b)["link_turns"] == pytest.approx(1.0, abs=1e-6)
    assert _held_fields(rod, Boundary(End("clamp"), End("free"))) is None
    assert _held_fields(rod, None) is None


def _helix_with_bends(theta: float, turns: int, per_turn: int, per_bend: int) -> np.ndarray:
    """Nodes of a polygon whose unit tangents run: +z; along the meridian to colatitude
    theta (a planar bend); a right-handed helix of ``turns`` turns about z at that
    colatitude; back along the same meridian to +z; +z."""
    tz = [np.array([0.0, 0.0, 1.0])] * 10
    psi = np.linspace(0.0, theta, per_bend + 1)[1:]
    up = [np.array([0.0, np.sin(p), np.cos(p)]) for p in psi]
    phi = np.linspace(0.0, 2.0 * np.pi * turns, turns * per_turn + 1)[1:]
    hel = [np.array([-np.sin(theta) * np.sin(f), np.sin(theta) * np.cos(f), np.cos(theta)])
           for f in phi]
    down = up[::-1][1:] + [tz[0]]
    t = np.array(tz + up + hel + down + tz)
    return np.vstack([np.zeros(3), np.cumsum(0.01 * t, axis=0)])


def test_writhe_of_a_helix_closed_along_its_axis_is_fullers_n_one_minus_cos():
    """Fuller (1978): while the tangent avoids −z, Wr = (1/2π) ∫ (z × t)·t′/(1 + z·t) ds for
    a curve closed far along z. On the meridian bends the integrand vanishes (t′ in the plane
    of z and t); on a right-handed helix at colatitude θ it is (1 − cos θ) φ′: Wr = n(1 − cos θ)
    for n turns. The polygon's tangent indicatrix is the inscribed geodesic polygon of that
    circle, O(1/per_turn²) away."""
    theta, turns = 0.5, 3
    x = _helix_with_bends(theta, turns, per_turn=400, per_bend=40)
    rod = Rod.from_nodes(x, 1.0, 1.0, d1_first=(1.0, 0.0, 0.0))  # space-parallel: Tw = 0
    info = held_link(rod)
    expected = turns * (1.0 - np.cos(theta))
    assert abs(info["twist_turns"]) < 1e-9
    assert info["writhe"] == pytest.approx(expected, rel=1e-3)
    assert info["link_turns"] == pytest.approx(expected, rel=1e-3)


def test_closure_far_enough_not_to_matter():
    x = _helix_with_bends(0.7, 2, per_turn=100, per_bend=20)
    from derod.analysis.writhe import writhe_of_polygon

    w = [writhe_of_polygon(closed_far(x, far)) for far in (1e2, 1e3, 1e4, 1e5)]
    assert abs(w[0] - w[3]) < 2e-4
    assert abs(w[1] - w[3]) < 2e-5
    assert abs(w[2] - w[3]) < 1e-6  # the default far = 1e4


def test_closed_far_refuses_bad_input():
    with pytest.raises(ValueError, match="far"):
        closed_far(np.eye(3), far=0.5)
    with pytest.raises(ValueError, match="nodes"):
        closed_far(np.zeros((2, 3)))
