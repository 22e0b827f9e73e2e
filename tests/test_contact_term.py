"""The self-contact term through RodEnergy: band + coupling Hessian by Taylor slopes, the
Newton solver with contact, and the step guard inside the solver."""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy.contact import contact_term, enable_contact
from derod.energy.rod_energy import RodEnergy, dense_from_band
from derod.kernels.contact import pair_gaps
from derod.kernels.layout import pack_q, unpack_q
from derod.model.boundary import Boundary
from derod.model.rod import Rod


def figure_eight_ring(n_edges: int, lift: float) -> Rod:
    """A closed rod on a figure eight whose two strands cross 2·lift apart near the origin."""
    s = 2 * np.pi * np.arange(n_edges) / n_edges
    nodes = np.stack([np.sin(s), np.sin(s) * np.cos(s), lift * np.cos(s)], axis=1)
    rng = np.random.default_rng(11)
    nodes += 1e-3 * rng.standard_normal(nodes.shape)
    rod = Rod.ring(float(np.sum(np.linalg.norm(np.roll(nodes, -1, 0) - nodes, axis=1))),
                   n_edges, 1.0, 1.0, nodes=nodes)
    rod.theta = 0.1 * rng.standard_normal(n_edges)
    return rod


def taylor(energy, q, v, hs):
    ev = energy.evaluate(q, 2)
    H = dense_from_band(ev.hband)
    if ev.coupling is not None:
        H = H + _dense(ev.coupling, q.size)
    g = ev.grad.copy()
    e0 = ev.energy
    r1, r2 = [], []
    for h in hs:
        e = energy.evaluate(q + h * v, 0).energy
        r1.append(abs(e - e0 - h * g @ v))
        r2.append(abs(e - e0 - h * g @ v - 0.5 * h * h * v @ H @ v))
    lh = np.log(hs)
    return np.polyfit(lh, np.log(r1), 1)[0], np.polyfit(lh, np.log(r2), 1)[0], ev


def _dense(c, n):
    M = np.zeros((n, n))
    np.add.at(M, (c.rows, c.cols), c.vals)
    return M


def test_contact_term_taylor_slopes_on_a_ring():
    rod = figure_eight_ring(40, 0.03)
    par = enable_contact(rod, radius=0.025, width=0.02)
    energy = RodEnergy(rod, Boundary())
    term = contact_term(energy)
    assert term is not None and term.params == par
    q = rod.q
    rng = np.random.default_rng(12)
    v = rng.standard_normal(q.size)
    v /= np.linalg.norm(v)
    s1, s2, ev = taylor(energy, q, v, 1e-5 * 2.0 ** -np.arange(5))
    assert ev.parts["contact"] > 0 and term.last[0] >= 1
    assert ev.coupling is not None
    assert s1 > 1.9 and s2 > 2.85, (s1, s2)
    f = energy.fields(q)["contact_force"]
    assert f.shape == (40, 3) and np.abs(f).max() > 0
    np.testing.assert_allclose(f.sum(axis=0), 0, atol=1e-10 * np.abs(f).max())
    summ = term.summary(rod, q)
    assert summ["pairs"] >= 1 and 0 < summ["min_gap"] < par.width / par.radius
    assert summ["force"] > 0


def test_newton_with_contact_separates_the_strands_without_crossing():
    """Strands pushed to within 0.4 ĝ of contact relax: converged, the contact force
    balances the elastic one, no state ever at contact."""
    from derod.solvers.newton import newton

    rod = figure_eight_ring(60, 0.027)
    enable_contact(rod, radius=0.025, width=0.01)
    res = newton(rod, Boundary(), max_iter=200)
    assert res.success, res.message
    term = contact_term(RodEnergy(res.rod, Boundary()))
    s = term.summary(res.rod, res.rod.q)
    assert s["min_gap"] > 0
    assert res.energy_parts["contact"] >= 0


@pytest.mark.parametrize("closed", [True])
def test_step_fraction_caps_a_step_through_the_other_strand(closed):
    from derod.solvers.problem import Problem

    rod = figure_eight_ring(40, 0.03)
    enable_contact(rod, radius=0.01)
    p = Problem(rod, Boundary())
    q = p.rod.q
    nodes = p.rod.nodes.copy()
    # move the upper strand (z > 0) down by 0.12: its centreline would pass the lower one
    dx = np.zeros_like(nodes)
    dx[nodes[:, 2] > 0, 2] = -0.12
    moved = p.rod.copy()
    moved.nodes = nodes + dx
    d = (moved.q - q)[p.lo:p.hi]
    tau = p.step_fraction(q, d)
    assert 0 < tau < 0.5


RING_SCENE = """title = "twisted ring, contact"
[rod]
length = 1.0
edges = {edges}
bending = 1.0
twisting = 1.0
closed = true
twist = 3.0
radius = 0.01
[start]
perturbation = 0.02
seed = 3
[solver]
method = "minimize"
max_iter = {max_iter}
[contact]
{contact}
"""


def test_scene_contact_table_defaults_and_errors(tmp_path):
    from derod.energy.contact import DEFAULT_WIDTH
    from derod.errors import SceneError
    from derod.scene import load_scene

    path = tmp_path / "ring.toml"
    path.write_text(RING_SCENE.format(edges=40, max_iter=5, contact=""))
    scene = load_scene(str(path))
    assert scene.contact.radius == 0.01
    assert scene.contact.width == pytest.approx(DEFAULT_WIDTH * 0.01)  # the default fraction
    assert scene.contact.stiffness is None
    path.write_text(RING_SCENE.format(edges=40, max_iter=5,
                                      contact="radius = -1\nstiffness = 'x'"))
    with pytest.raises(SceneError) as exc:
        load_scene(str(path))
    assert "contact.radius" in str(exc.value) and "contact.stiffness" in str(exc.value)


def test_relax_writes_the_contact_report_and_vtk_field(tmp_path, capsys):
    import json

    import meshio

    from derod.cli.main import main

    path = tmp_path / "ring.toml"
    path.write_text(RING_SCENE.format(edges=40, max_iter=3, contact="width = 0.002"))
    out = tmp_path / "out"
    main(["relax", str(path), "--out", str(out), "--quiet"])
    report = json.loads((out / "report.json").read_text())
    c = report["contact"]
    assert set(c) >= {"pairs", "min_gap", "force"}
    assert c["width"] == 0.002 and c["radius"] == 0.01
    cells = meshio.read(out / "rod.vtu").cell_data
    assert cells["contact_force"][0].shape == (40, 3)
    assert report["provenance"]["scene"]["contact"] == {"radius": 0.01, "width": 0.002}


def test_the_kept_candidate_list_covers_every_pair_in_reach():
    """The term's candidate list, kept while the nodes stay within skin/2 of where it was
    built: at states moved less than that, and farther, it holds every pair the broad phase
    finds afresh within ĝ, and energy, gradient and Hessian are those of a fresh term."""
    rod = figure_eight_ring(60, 0.03)
    enable_contact(rod, radius=0.025, width=0.02)
    energy = RodEnergy(rod, Boundary())
    term = contact_term(energy)
    q0 = rod.q.copy()
    energy.evaluate(q0, 2)
    assert term.list_builds == 1
    rng = np.random.default_rng(5)
    theta = unpack_q(q0, True)[1]
    for scale, builds in ((0.1, 1), (0.15, 1), (2.0, 2), (0.05, 2)):
        # a move of at most scale · skin/2 per node (|Δx| ≤ |Δx|₁), from the last build
        base = term._list[2]
        dx = rng.uniform(-1.0, 1.0, base.shape) * scale * term.skin / 6.0
        q = pack_q(base + dx, theta, True)
        ev = energy.evaluate(q, 2)
        assert term.list_builds == builds, scale
        listed = set(zip(*term._list[:2], strict=True))
        pa, pb = term.pairs(rod, q)  # the broad phase afresh, then those within ĝ
        gap = pair_gaps(q, rod.n_edges, True, pa, pb, term.params.radius, np.empty(pa.size))
        fresh = set(zip(pa[gap < term.params.width], pb[gap < term.params.width], strict=True))
        assert fresh <= listed and fresh
        ref = RodEnergy(rod, Boundary()).evaluate(q, 2)
        # the same nonzero terms in the same order (pairs beyond ĝ add exact zeros); a
        # tolerance of round-off for the fastmath sums
        assert abs(ev.energy - ref.energy) <= 1e-13 * abs(ref.energy)
        assert np.abs(ev.grad - ref.grad).max() <= 1e-13 * np.abs(ref.grad).max()
        Hk, Hf = _dense(ev.coupling, q.size), _dense(ref.coupling, q.size)
        assert np.abs(Hk - Hf).max() <= 1e-13 * np.abs(Hf).max()
