"""Anisotropic rings (closed rods with B1 ≠ B2, docs/physics.md §9 "Anisotropic rings").

References written independently of derod: the second variation of the continuum Kirchhoff
ring about its circular equilibrium, reduced exactly to 3×3 Hermitian matrices per Fourier
mode (tests/ring_checks.py, shared with the table of docs/validation.md); the closed form of
its determinant; Michell's √3 B/C as the isotropic limit; finite differences
(Taylor-remainder slopes); the invariance of the ring's energy under moving its seam (the
physical content of the half-turn closure).

Units: L = 2π, so κ = 1 and R = 1. The twisted base state is the circle of Lk = 0 of a
naturally *twisted* rod (rest twist τ0 = 2π·T/L, T in turns): with B1 ≠ B2 a circle with
Lk ≠ 0 is no equilibrium (derivation in docs/physics.md, checked below), so the twisting
moment M3 = −C τ0 is carried by the rest twist.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from ring_checks import (
    EA,
    L,
    closed_form_threshold,
    continuum_index,
    continuum_threshold,
    derod_threshold,
    mode_spectrum,
    relaxed_lowest,
    twisted_ring,
)

from derod.cli.main import main
from derod.energy.rod_energy import RodEnergy, dense_from_band
from derod.kernels.layout import pack_q
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.solvers.relax import relax

TAYLOR_H = 1e-2 * 2.0 ** -np.arange(6)


def test_continuum_threshold_reduces_to_michell_and_is_the_mode_2_closed_form():
    for C in (1.0, 0.6, 1.5):
        assert continuum_threshold(1.0, 1.0, C) == pytest.approx(math.sqrt(3.0) / C, rel=1e-12)
    for B1, B2, C in ((1.0, 3.0, 1.0), (1.0, 2.0, 0.7), (0.5, 4.0, 1.3), (1.0, 1.0001, 1.0)):
        assert continuum_threshold(B1, B2, C) == pytest.approx(
            closed_form_threshold(B1, B2, C), rel=1e-12)
    # the two exact zero modes of the rigid in-plane rotations (j = 1) and the in-plane
    # rotation (j = 0, a) at any twist; the uniform twist (j = 0, c) costs (B2 − B1)κ²
    ev = mode_spectrum(1, 1.0, 3.0, 1.0, 0.7)
    assert abs(ev[0]) < 1e-12 and ev[1] == pytest.approx(2.0 * (3.0 + 1.0 - 1.0))
    assert sorted(mode_spectrum(0, 1.0, 3.0, 1.0, 0.7)) == pytest.approx([0.0, 2.0])
    assert continuum_index(1.0, 3.0, 1.0, 0.99 * math.sqrt(6.0)) == 0
    assert continuum_index(1.0, 3.0, 1.0, 1.01 * math.sqrt(6.0)) == 2
    # bent about its stiff axis (B1 > B2) the untwisted circle is already unstable
    assert continuum_index(1.5, 1.0, 1.0, 0.0) == 1


# ----------------------------------------------------------------------------- derod
@pytest.mark.parametrize("B1, B2, C", [(1.0, 3.0, 1.0), (1.0, 2.0, 0.7), (1.0, 1.0, 1.0)])
def test_anisotropic_ring_threshold_converges_at_second_order(B1, B2, C):
    """The zero of the lowest eigenvalue of derod's relaxed ring (on the complement of its
    zero modes) at N, 2N, 4N: errors against the continuum threshold fall by ≥ 2^1.8 per
    doubling, and the Richardson limit is within a tenth of the finest error. B2 = B1 given
    as an array (the anisotropic path): Michell's √3 B/C of the rest-twisted ring."""
    tc = continuum_threshold(B1, B2, C)
    roots = np.array([derod_threshold(n, B1, B2, C, tc) for n in (32, 64, 128)])
    err = roots - tc
    order = math.log2(abs(err[0] / err[1])), math.log2(abs(err[1] / err[2]))
    assert min(order) >= 1.8, (roots, err, order)
    p = math.log2((roots[0] - roots[1]) / (roots[1] - roots[2]))
    limit = roots[2] + (roots[2] - roots[1]) / (2.0**p - 1.0)
    assert abs(limit - tc) <= 0.1 * abs(err[2]), (limit, tc, err)


@pytest.mark.parametrize("B1, B2, C, T", [
    (1.0, 3.0, 1.0, 0.9 * math.sqrt(6.0)),   # below the threshold √6: stable
    (1.0, 3.0, 1.0, 1.1 * math.sqrt(6.0)),   # above: the double mode j = 2
    (1.0, 2.0, 0.7, 0.0),                    # untwisted, soft axis in the plane
    (1.5, 1.0, 1.0, 0.0),                    # bent about the stiff axis: the twist mode
    (1.5, 1.0, 1.0, 2.5),                    # and j = 2 as well
])
def test_morse_index_of_the_relaxed_ring_is_the_continuum_count(B1, B2, C, T):
    want = continuum_index(B1, B2, C, T)
    sp = relaxed_lowest(T, 64, B1, B2, C)
    assert sp.morse_index == want and not sp.singular
    assert sp.nullity == 6  # the rigid motions; the uniform twist is no symmetry (B1 ≠ B2)


def test_a_twisted_anisotropic_circle_is_not_an_equilibrium():
    """Lk = 1 with uniform twist on the circle: the twist balance C φ'' = (B1 − B2) κ² sin φ
    cos φ fails by (B2 − B1)κ²/2 at most (the θ-gradient per unit length tends to it), and
    the relaxed ring leaves the circle by O(1) at every N (docs/physics.md §9). Lk = 0 with
    rest twist: no force on the frames at all."""
    B1, B2 = 1.0, 3.0
    spreads = []
    for n in (40, 80):
        rod = Rod.ring(L, n, B1, 1.0, EA, twist=1.0, B2=B2)
        g = RodEnergy(rod, Boundary()).evaluate(rod.q, 1).grad
        assert np.max(np.abs(g[3::4])) / (L / n) == pytest.approx((B2 - B1) / 2.0, rel=1e-2)
        res = relax(rod, Boundary())
        assert res.success
        x = res.rod.nodes
        r = np.linalg.norm(x - x.mean(axis=0), axis=1)
        spreads.append(np.ptp(r))
    assert min(spreads) > 0.3 and spreads[1] == pytest.approx(spreads[0], rel=0.05)
    rod = twisted_ring(40, B1, B2, 1.0, 2.0)
    g = RodEnergy(rod, Boundary()).evaluate(rod.q, 1).grad
    assert np.max(np.abs(g[3::4])) < 1e-12


# ----------------------------------------------------------------------------- kernels
def random_anisotropic_ring(seed: int, n: int, twist: float) -> Rod:
    rng = np.random.default_rng(seed)
    rod = Rod.ring(L * rng.uniform(0.5, 2.0), n, rng.uniform(0.5, 2.0, n),
                   rng.uniform(0.5, 2.0, n), rng.uniform(50.0, 200.0, n), twist=twist,
                   B2=rng.uniform(0.5, 3.0, n))
    h = float(rod.rest_lengths[0])
    rod.rest_twist = rng.normal(0.0, 0.3, n) * h
    x = rod.nodes + 0.2 * h * rng.standard_normal((n, 3))
    rod.set_q(pack_q(x, rod.theta + 0.3 * rng.standard_normal(n), closed=True))
    return rod


def _slope(r: np.ndarray) -> float:
    return float(np.polyfit(np.log(TAYLOR_H[-3:]), np.log(r[-3:]), 1)[0])


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("twist", [0.5, 1.0, -1.5])
@pytest.mark.parametrize("refreshed", [False, True])
def test_taylor_slopes_on_a_random_anisotropic_ring(seed, twist, refreshed):
    """|E(q+hv) − E − h g·v| = O(h²), |g(q+hv) − g − h H v| = O(h²) and
    |E(q+hv) − E − h g·v − ½h² vᵀHv| = O(h³), with per-edge B1 ≠ B2, rest twist and the
    half-turn (twist 0.5, −1.5) or whole-turn closure."""
    rod = random_anisotropic_ring(seed, 9, twist)
    if refreshed:
        rod.refresh_frames()
    en = RodEnergy(rod, Boundary())
    q = rod.q
    v = np.random.default_rng(seed + 100).standard_normal(q.size)
    ev = en.evaluate(q, 2)
    E0, g0 = ev.energy, ev.grad.copy()
    Hv = dense_from_band(ev.hband.copy()) @ v
    r1, r2, r3 = [], [], []
    for h in TAYLOR_H:
        e = en.evaluate(q + h * v, 1)
        r1.append(abs(e.energy - E0 - h * (g0 @ v)))
        r2.append(np.linalg.norm(e.grad - g0 - h * Hv))
        r3.append(abs(e.energy - E0 - h * (g0 @ v) - 0.5 * h * h * (v @ Hv)))
    assert _slope(np.array(r1)) > 1.8, r1
    assert _slope(np.array(r2)) > 1.8, r2
    assert _slope(np.array(r3)) > 2.7, r3


def recut(rod: Rod) -> Rod:
    """The same ring with its seam moved one vertex on: node i → old node i+1, edge j → old
    edge j+1, and the last edge (old edge 0, now reached across the old seam) at θ^0 + Φ."""
    new = rod.copy()
    new.nodes = np.roll(rod.nodes, -1, axis=0)
    new.theta = np.concatenate([rod.theta[1:], [rod.theta[0] + rod.closure]])
    for name in ("B", "B2", "C", "EA", "rest_lengths", "ref_tangents", "ref_directors"):
        if getattr(rod, name) is not None:
            setattr(new, name, np.roll(getattr(rod, name), -1, axis=0))
    for name in ("rest_kappa", "rest_twist", "ref_twist"):  # per vertex: vertex i → old i+1
        setattr(new, name, np.roll(getattr(rod, name), -1, axis=0))
    return new


@pytest.mark.parametrize("seed", [4, 5])
def test_the_seam_is_invisible_exactly_for_half_turn_closures(seed):
    """Moving the seam of an anisotropic ring (naturally straight) leaves its energy unchanged
    when Φ is a multiple of π (the frame closes on itself or on its half-turn image, which
    the section cannot tell apart) and changes it otherwise: the reason Rod.ring refuses
    other twists. An isotropic ring is seam-free at every Φ."""
    rod = random_anisotropic_ring(seed, 12, 0.5)
    rod.rest_twist[:] = 0.0
    for closure, same in ((np.pi, True), (2 * np.pi, True), (-3 * np.pi, True),
                          (0.6 * np.pi, False)):
        rod.closure = closure
        e0 = RodEnergy(rod, Boundary()).evaluate(rod.q, 0).energy
        moved = recut(rod)
        e1 = RodEnergy(moved, Boundary()).evaluate(moved.q, 0).energy
        if same:
            assert e1 == pytest.approx(e0, rel=1e-12)
        else:
            assert abs(e1 - e0) > 1e-4 * e0
        iso = rod.copy()
        iso.B2 = None
        iso_moved = recut(iso)
        assert (RodEnergy(iso_moved, Boundary()).evaluate(iso_moved.q, 0).energy
                == pytest.approx(RodEnergy(iso, Boundary()).evaluate(iso.q, 0).energy,
                                 rel=1e-12))


# ----------------------------------------------------------------------------- input
def test_rod_ring_refuses_a_closure_that_is_not_a_half_turn():
    with pytest.raises(ValueError, match=r"twist = 0\.3 turns: an anisotropic ring .*"
                                         r"nearest admissible twist 0\.5"):
        Rod.ring(L, 20, 1.0, 1.0, twist=0.3, B2=2.0)
    rod = Rod.ring(L, 20, 1.0, 1.0, twist=-1.5, B2=2.0)
    assert rod.anisotropic and rod.closure == pytest.approx(-3 * np.pi)
    assert rod.EA == pytest.approx(4.0 * math.sqrt(2.0) / rod.radius**2)


RING = """[rod]
length = 6.283185307179586
edges = 40
bending1 = 1.0
bending2 = 3.0
twisting = 1.0
closed = true
twist = {twist}
"""


@pytest.mark.parametrize("extra, needle", [
    ("", "rod.twist = 0.3: an anisotropic ring (rod.bending1/bending2) closes its material "
         "frame only up to a half turn, so its link must be a multiple of 0.5 turns (nearest 0.5)"),
    ('shape = "ring.npy"\n', "rod.shape = 'ring.npy' conflicts with rod.bending1/bending2"),
])
def test_scene_refuses_other_links_and_shapes_for_anisotropic_rings(tmp_path, capsys, extra,
                                                                    needle):
    np.save(tmp_path / "ring.npy", Rod.ring(L, 40, 1.0, 1.0).nodes)
    twist = 0.3 if not extra else 0.5
    (tmp_path / "s.toml").write_text(RING.format(twist=twist) + extra)
    assert main(["validate", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_an_anisotropic_ring_scene_relaxes_to_a_stable_half_twisted_ring(tmp_path):
    """Link ½ (the frame closes on its half-turn image): accepted, relaxed off the circle
    (no circle of Lk ≠ 0 is an equilibrium for B1 ≠ B2) to a stable ring, Tw + Wr = ½."""
    import json

    (tmp_path / "s.toml").write_text(RING.format(twist=0.5)
                                     + "[start]\nperturbation = 0.001\n")
    out = tmp_path / "out"
    assert main(["relax", str(tmp_path / "s.toml"), "--out", str(out), "--quiet"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["converged"]
    c = rep["closed"]
    assert c["link_turns"] == pytest.approx(0.5, abs=1e-10)
    assert c["twist_turns"] + c["writhe"] == pytest.approx(0.5, abs=1e-10)
    assert c["writhe"] > 1e-2  # non-planar


def test_an_anisotropic_ring_scene_through_a_stability_sweep(tmp_path):
    """`derod stability --sweep` rebuilds the scene from its raw keys (rod.shape "straight"
    among them, which is the polygon, not a file): accepted; the relaxed ring of link 1 is
    not a circle, so its zero modes are the six rigid motions and the slide, not the uniform
    twist."""
    import json

    (tmp_path / "s.toml").write_text(RING.format(twist=1.0))
    out = tmp_path / "out"
    assert main(["stability", str(tmp_path / "s.toml"), "--sweep", "rod.length=6.0:6.5:2",
                 "--out", str(out), "--quiet", "--modes", "2"]) == 0
    rep = json.loads((out / "stability.json").read_text())
    assert all(rep["sweep"]["converged"])
    assert all(n == 7 for n in rep["sweep"]["nullity"]), rep["sweep"]


def test_the_slide_of_a_non_circular_uniform_ring_is_a_zero_mode():
    """The relaxed anisotropic ring of link 1 is not a circle, so sliding its material along
    the curve is a seventh continuum symmetry: derod counts it ("slide"), and the 7 modes lie
    in the 7-dimensional near-null space of the dense Hessian (numpy eigh). A ring whose
    stiffness differs on one edge has no such symmetry."""
    from derod.analysis.spectrum import spectrum

    rod = Rod.ring(L, 40, 1.0, 1.0, EA, twist=1.0, B2=3.0)
    res = relax(rod, Boundary())
    assert res.success
    sp = spectrum(res.rod, Boundary(), k=2, mass_weighted=False, warn=False)
    assert sp.nullity == 7 and sp.symmetries[-1] == "slide" and not sp.singular
    r = res.rod.copy()
    r.refresh_frames()
    H = dense_from_band(RodEnergy(r, Boundary()).evaluate(r.q, 2).hband.copy())
    w, V = np.linalg.eigh(H)
    assert np.sum(np.abs(w) < 1e-6) == 7 and np.sort(np.abs(w))[7] > 1e-2
    null = V[:, np.abs(w) < 1e-6]
    Z = sp.zero_modes
    assert np.linalg.norm(Z - null @ (null.T @ Z)) < 1e-6 * np.linalg.norm(Z)
    bumped = res.rod.copy()
    bumped.B = bumped.B.copy()
    bumped.B[3] *= 1.01
    from derod.analysis.symmetry import uniform_ring

    assert uniform_ring(res.rod) and not uniform_ring(bumped)


def test_a_twist_sweep_of_an_anisotropic_ring_is_refused_up_front(tmp_path, capsys):
    """Its link takes whole and half turns only: a crossing cannot be located between samples
    (the refinement tried 1.500015 turns and the run exited 2 midway); now refused at once,
    one line naming rod.twist and the way out, nothing written."""
    (tmp_path / "s.toml").write_text(RING.format(twist=1.0))
    out = tmp_path / "out"
    assert main(["stability", str(tmp_path / "s.toml"), "--sweep", "rod.twist=0.5:2.5:5",
                 "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "rod.twist" in err and "half turns" in err, err
    assert not (out / "stability.json").exists()
