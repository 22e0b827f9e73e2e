"""Closed rods (docs/physics.md §9): folded layout, periodic stencils with the frame's closure,
exact gradient and Hessian, the twisted ring.

References are written here: the periodic DER energy re-implemented in plain NumPy (with its
own periodic indexing and closure), finite differences, rigid-motion invariance, and the
closed forms of the uniformly twisted ring (E_twist = C Φ²/(2L), Tw = Φ/2π).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from derod.energy.rod_energy import RodEnergy, dense_from_band
from derod.kernels.layout import (
    CLOSED_HALF_BANDWIDTH,
    closed_block,
    closed_node_dof,
    closed_theta_dof,
    pack_q,
    unpack_q,
)
from derod.model.boundary import Boundary, End
from derod.model.rod import Rod

SETTINGS = settings(max_examples=60, deadline=None)
SEEDS = st.integers(0, 2**32 - 1)
FD_H = 1e-6


def _transport(u, t, v):
    """P_{u→t}(v) = c v + b × v + (b·v) b/(1 + c), b = u × t, c = u·t (docs/physics.md §3)."""
    b = np.cross(u, t)
    c = u @ t
    return c * v + np.cross(b, v) + (b @ v) * b / (1.0 + c)


def _signed(a, b, axis):
    return np.arctan2(np.cross(a, b) @ axis, a @ b)


def periodic_energy(rod: Rod, q: np.ndarray) -> float:
    """The closed-rod energy of docs/physics.md §9 for the frames stored in ``rod``, NumPy.

    Unknowns in the folded order written out here: block 2i holds node i for 2i < N, block
    2(N − i) − 1 otherwise.
    """
    n = rod.n_edges
    q4 = q.reshape(n, 4)
    blk = [2 * i if 2 * i < n else 2 * (n - i) - 1 for i in range(n)]
    x = np.array([q4[b, :3] for b in blk])
    theta = np.array([q4[b, 3] for b in blk])
    e = np.roll(x, -1, axis=0) - x  # e^j = x_{j+1} − x_j
    le = np.linalg.norm(e, axis=1)
    t = e / le[:, None]
    A = np.array([_transport(rod.ref_tangents[j], t[j], rod.ref_directors[j]) for j in range(n)])
    A2 = np.cross(t, A)
    rl = rod.rest_lengths
    energy = float(np.sum(0.5 * rod.EA * (le / rl - 1.0) ** 2 * rl))
    for i in range(n):
        j0, j1 = (i - 1) % n, i
        th0, th1 = theta[j0], theta[j1] + (rod.closure if i == 0 else 0.0)
        e0, e1 = e[j0], e[j1]
        kb = 2.0 * np.cross(e0, e1) / (le[j0] * le[j1] + e0 @ e1)
        lbar = 0.5 * (rl[j0] + rl[j1])
        mref = _signed(_transport(t[j0], t[j1], A[j0]), A[j1], t[j1])
        mref += 2 * np.pi * np.round((rod.ref_twist[i] - mref) / (2 * np.pi))
        m = th1 - th0 + mref
        # each edge's frame turned half the twist m towards the vertex
        for k, (j, th) in enumerate(((j0, th0 + 0.5 * m), (j1, th1 - 0.5 * m))):
            m1 = np.cos(th) * A[j] + np.sin(th) * A2[j]
            m2 = -np.sin(th) * A[j] + np.cos(th) * A2[j]
            w = np.array([kb @ m2, -kb @ m1]) - rod.rest_kappa[i, 2 * k : 2 * k + 2]
            # ω_1 = κb·m2 ≈ l̄ k2 is resisted by B2, ω_2 = −κb·m1 ≈ −l̄ k1 by B1 (= B)
            b1, b2 = rod.B[j], (rod.B if rod.B2 is None else rod.B2)[j]
            energy += (b2 * w[0] ** 2 + b1 * w[1] ** 2) / (4.0 * lbar)
        energy += 0.5 * (rod.C[j0] + rod.C[j1]) * (m - rod.rest_twist[i]) ** 2 / (2.0 * lbar)
    return energy


def random_ring(seed: int, n: int, frac: float) -> tuple[Rod, np.ndarray]:
    """A ring with random stiffness (anisotropic half the time), rest strains and twist, and
    a perturbed state q."""
    rng = np.random.default_rng(seed)
    L = 2 * np.pi * rng.uniform(0.5, 2.0)
    rod = Rod.ring(L, n, rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n),
                   rng.uniform(50.0, 200.0, n), twist=rng.uniform(-2.0, 2.0))
    rod.rest_kappa = rng.normal(0.0, 0.3, (n, 4)) * (L / n)
    rod.rest_twist = rng.normal(0.0, 0.3, n) * (L / n)
    if rng.uniform() < 0.5:  # an anisotropic section (the kernels' B2 weight)
        rod.B2 = rng.uniform(0.5, 2.0, n)
    h = L / n
    q = rod.q
    q4 = q.reshape(n, 4)
    q4[:, :3] += frac * h * rng.standard_normal((n, 3))
    q4[:, 3] += frac * rng.standard_normal(n)
    return rod, q


# ----------------------------------------------------------------------------- layout
@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 50, 51])
def test_folded_layout_is_a_permutation_and_packs_back(n):
    blocks = sorted(closed_block(i, n) for i in range(n))
    assert blocks == list(range(n))
    rng = np.random.default_rng(n)
    x, th = rng.standard_normal((n, 3)), rng.standard_normal(n)
    q = pack_q(x, th, closed=True)
    assert q.shape == (4 * n,)
    for i in range(n):
        assert np.array_equal(q[closed_node_dof(i, n) : closed_node_dof(i, n) + 3], x[i])
        assert q[closed_theta_dof(i, n)] == th[i]
    x2, th2 = unpack_q(q, closed=True)
    assert np.array_equal(x2, x) and np.array_equal(th2, th)
    assert not x2.flags.writeable


@pytest.mark.parametrize("n", range(3, 40))
def test_periodic_stencils_fit_in_the_closed_band(n):
    """Every pair of unknowns of one stencil (x_{i-1}, θ^{i-1}, x_i, θ^i, x_{i+1}, mod N) lies
    within CLOSED_HALF_BANDWIDTH of each other in the folded layout."""
    worst = 0
    for i in range(n):
        idx = [closed_node_dof(i - 1, n) + k for k in range(3)] + [closed_theta_dof(i - 1, n)]
        idx += [closed_node_dof(i, n) + k for k in range(3)] + [closed_theta_dof(i, n)]
        idx += [closed_node_dof(i + 1, n) + k for k in range(3)]
        worst = max(worst, max(idx) - min(idx))
    assert worst <= CLOSED_HALF_BANDWIDTH
    if n >= 10:
        assert worst == CLOSED_HALF_BANDWIDTH  # the band is not wider than it has to be


# ----------------------------------------------------------------------------- energy
@SETTINGS
@given(seed=SEEDS, n=st.integers(3, 9), frac=st.floats(0.05, 0.25))
def test_closed_energy_equals_the_periodic_formula(seed, n, frac):
    rod, q = random_ring(seed, n, frac)
    ev = RodEnergy(rod, Boundary()).evaluate(q, 0)
    ref = periodic_energy(rod, q)
    assert ev.energy == pytest.approx(ref, rel=1e-11)


@SETTINGS
@given(seed=SEEDS, n=st.integers(3, 9), frac=st.floats(0.05, 0.25), refreshed=st.booleans())
def test_closed_gradient_and_hessian_match_finite_differences(seed, n, frac, refreshed):
    rod, q = random_ring(seed, n, frac)
    if refreshed:
        rod.set_q(q)
        rod.refresh_frames()
        q = rod.q
    energy = RodEnergy(rod, Boundary())
    ev = energy.evaluate(q, 2)
    g = ev.grad.copy()
    H = dense_from_band(ev.hband.copy())
    eye = np.eye(q.size)
    gfd = np.array([(energy.evaluate(q + FD_H * eye[k], 0).energy
                     - energy.evaluate(q - FD_H * eye[k], 0).energy) / (2 * FD_H)
                    for k in range(q.size)])
    Hfd = np.array([(energy.evaluate(q + FD_H * eye[k], 1).grad.copy()
                     - energy.evaluate(q - FD_H * eye[k], 1).grad.copy()) / (2 * FD_H)
                    for k in range(q.size)])
    scale_g = max(np.abs(g).max(), 1.0)
    scale_H = np.abs(H).max()
    assert np.abs(gfd - g).max() <= 1e-6 * scale_g
    assert np.abs(Hfd - H).max() <= 1e-6 * scale_H
    i, j = np.indices(H.shape)
    assert np.abs(Hfd[np.abs(i - j) > CLOSED_HALF_BANDWIDTH]).max(initial=0.0) <= 1e-6 * scale_H


@SETTINGS
@given(seed=SEEDS, n=st.integers(3, 9), frac=st.floats(0.05, 0.25))
def test_closed_energy_invariant_under_rigid_motions(seed, n, frac):
    rod, q = random_ring(seed, n, frac)
    rod.set_q(q)
    e0 = RodEnergy(rod, Boundary()).evaluate(rod.q, 0).energy
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    moved = rod.copy()
    moved.nodes = rod.nodes @ Q.T + rng.standard_normal(3)
    moved.ref_tangents = rod.ref_tangents @ Q.T
    moved.ref_directors = rod.ref_directors @ Q.T
    e1 = RodEnergy(moved, Boundary()).evaluate(moved.q, 0).energy
    assert e1 == pytest.approx(e0, rel=1e-11)


@pytest.mark.parametrize("n", [12, 50, 400])
@pytest.mark.parametrize("turns", [0.0, 0.4, 1.7, -2.3])
def test_uniformly_twisted_ring_is_an_equilibrium_with_the_closed_form_twist(n, turns):
    """The regular N-gon with θ^j = Φ j/N: no force, twist energy C Φ²/(2L), Σ m_i = Φ,
    bending energy of the polygon Σ B |κb|²/(2 l̄) = N B (2 tan(π/N))²/(2h)."""
    L, B, C = 3.0, 1.3, 0.8
    rod = Rod.ring(L, n, B, C, twist=turns)
    ev = RodEnergy(rod, Boundary()).evaluate(rod.q, 1)
    phi = 2 * np.pi * turns
    h = L / n
    assert ev.twist == pytest.approx(C * phi**2 / (2 * L), rel=1e-12, abs=1e-14)
    assert ev.bend == pytest.approx(n * B * (2 * np.tan(np.pi / n)) ** 2 / (2 * h), rel=1e-12)
    assert np.max(np.abs(ev.grad)) <= 1e-9 * (B / h**2 + C * abs(phi) / (L * h))
    _, twist, _ = rod.strains()
    assert twist.sum() == pytest.approx(phi, abs=1e-12)
    assert rod.strain().max() < 1e-13


def test_closed_rod_refuses_ends():
    rod = Rod.ring(1.0, 10, 1.0, 1.0)
    for b in (Boundary.clamped(), Boundary(End("pin"), End()),
              Boundary(End(force=(1.0, 0.0, 0.0)), End())):
        with pytest.raises(Exception, match="closed rod has no ends"):
            RodEnergy(rod, b)


# ----------------------------------------------------------------------------- linear algebra
@pytest.mark.parametrize("seed", range(4))
def test_band_cholesky_matches_lapack_and_solves_the_ring(seed):
    """The flushed Cholesky (kernels/ldlt.py) equals LAPACK's dpbtrf on a random SPD band, says
    'not positive definite' like it, and cholesky_solve solves a closed rod's shifted
    Hessian (checked against a dense solve)."""
    from scipy.linalg import lapack

    from derod.energy.banded import cholesky_solve, shift_band
    from derod.kernels.ldlt import band_cholesky

    rng = np.random.default_rng(seed)
    n, ku = 60, CLOSED_HALF_BANDWIDTH
    A = np.zeros((n, n))
    for d in range(ku + 1):
        v = rng.standard_normal(n - d)
        A += np.diag(v, d) + (np.diag(v, -d) if d else 0)
    A += (np.abs(np.linalg.eigvalsh(A)).max() + 1.0) * np.eye(n)
    ab = np.zeros((ku + 1, n))
    for d in range(ku + 1):
        ab[ku - d, d:] = np.diag(A, d)
    ours = np.zeros_like(ab, order="F")
    assert band_cholesky(ab, ours) == 0
    ref, info = lapack.dpbtrf(np.asfortranarray(ab), lower=0)
    assert info == 0
    assert np.allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    bad = ab.copy()
    bad[ku, 7] = -abs(bad[ku, 7]) - 1e3
    assert band_cholesky(bad, ours) == lapack.dpbtrf(np.asfortranarray(bad), lower=0)[1] > 0

    rod, q = random_ring(seed, 40, 0.1)
    H = RodEnergy(rod, Boundary()).evaluate(q, 2).hband.copy()
    Hs = shift_band(H, 2.0 * np.abs(dense_from_band(H)).sum(axis=1).max())  # diagonally dominant
    b = rng.standard_normal(q.size)
    x = cholesky_solve(Hs, b)
    assert x is not None
    assert np.allclose(dense_from_band(Hs) @ x, b, rtol=1e-10, atol=1e-10 * np.abs(b).max())


def test_closure_gradient_column_matches_finite_differences():
    """∂g/∂Φ (kernels/periodic.py, exact) against a central difference of the gradient in the
    closure angle Φ."""
    from derod.kernels.periodic import closure_gradient_column

    rod, q = random_ring(3, 9, 0.2)
    out = np.empty(q.size)
    B1, B2 = rod.bending_pair()
    closure_gradient_column(q, rod.ref_tangents, rod.ref_directors, rod.ref_twist,
                            rod.rest_lengths, B1, B2, rod.C, rod.rest_kappa, rod.rest_twist,
                            float(rod.closure), out)
    h = 1e-6
    grads = []
    for s in (1.0, -1.0):
        r = rod.copy()
        r.closure = rod.closure + s * h
        grads.append(RodEnergy(r, Boundary()).evaluate(q, 1).grad.copy())
    fd = (grads[0] - grads[1]) / (2 * h)
    assert np.abs(out - fd).max() <= 1e-6 * max(np.abs(fd).max(), 1.0)
    assert np.count_nonzero(out) <= 11  # only the stencil of vertex 0


# ----------------------------------------------------------------------------- writhe, link
def _trefoil(phi):
    return np.column_stack([np.sin(phi) + 2 * np.sin(2 * phi), np.cos(phi) - 2 * np.cos(2 * phi),
                            -np.sin(3 * phi)])


def _gauss_writhe_quadrature(curve, m: int) -> float:
    """(1/4π)∬ (x′(u) × x′(v))·(x(u) − x(v)) / |x(u) − x(v)|³ du dv by the midpoint rule
    (periodic, spectrally accurate for smooth curves; the diagonal is an integrable point)."""
    u = (np.arange(m) + 0.5) * 2 * np.pi / m
    x = curve(u)
    h = 1e-5
    dx = (curve(u + h) - curve(u - h)) / (2 * h)
    total = 0.0
    for i in range(m):
        r = x[i] - x
        d = np.linalg.norm(r, axis=1)
        d[i] = np.inf
        total += float(np.sum(np.einsum("ij,ij->i", np.cross(dx[i], dx), r) / d**3))
    return total * (2 * np.pi / m) ** 2 / (4 * np.pi)


def test_writhe_of_polygons_converges_to_the_gauss_integral():
    from derod.analysis.writhe import writhe_of_polygon

    ref = _gauss_writhe_quadrature(_trefoil, 3000)
    errs = []
    for n in (100, 200, 400):
        phi = 2 * np.pi * np.arange(n) / n
        errs.append(abs(writhe_of_polygon(_trefoil(phi)) - ref))
    assert errs[2] < 1e-4 * abs(ref)
    assert 3.5 < errs[0] / errs[1] < 4.5 and 3.5 < errs[1] / errs[2] < 4.5  # O(h²)
    phi = 2 * np.pi * np.arange(200) / 200
    w = writhe_of_polygon(_trefoil(phi))
    mirrored = _trefoil(phi) * np.array([1.0, 1.0, -1.0])
    assert writhe_of_polygon(mirrored) == pytest.approx(-w, abs=1e-12)
    planar = np.column_stack([np.cos(phi), 0.5 * np.sin(phi) + 0.2 * np.sin(3 * phi),
                              np.zeros_like(phi)])
    assert abs(writhe_of_polygon(planar)) < 1e-12


@pytest.mark.parametrize("seed", range(3))
def test_calugareanu_link_is_conserved_along_a_deformation(seed):
    """Lk = Tw + Wr (Călugăreanu–White): a twisted ring deformed continuously (small steps,
    frames refreshed after each, no self-crossing) keeps Tw + Wr at its start value, with Tw
    from derod's discrete twists (the frame's closure included) and Wr from the Gauss sum."""
    from derod.analysis.writhe import total_twist, writhe

    rng = np.random.default_rng(seed)
    n = 60
    rod = Rod.ring(2 * np.pi, n, 1.0, 1.0, twist=rng.uniform(-2, 2))
    lk0 = total_twist(rod) + writhe(rod)
    phi = 2 * np.pi * np.arange(n) / n
    k = np.arange(1, 4)
    target = np.stack([np.cos(np.outer(phi, k)) @ rng.normal(0, 0.5, (3, 3))
                       + np.sin(np.outer(phi, k)) @ rng.normal(0, 0.5, (3, 3))], axis=0)[0]
    x0 = rod.nodes.copy()
    for step in range(1, 41):
        rod.nodes[:] = x0 + (step / 40) * target
        rod.refresh_frames()
    assert abs(writhe(rod)) > 0.05  # the deformation made it writhe
    assert total_twist(rod) + writhe(rod) == pytest.approx(lk0, abs=1e-10)


# ----------------------------------------------------------------------------- contact, states
def test_self_contact_of_closed_rods_takes_the_arc_gap_both_ways():
    """A circle does not touch itself (its nodes 0 and N−1 are neighbours across the seam); a
    figure eight through the origin does."""
    from derod.solvers.contact import self_contact

    circle = Rod.ring(2 * np.pi, 200, 1.0, 1.0, radius=0.05)
    sc = self_contact(circle)
    assert not sc.self_intersecting and sc.min_distance > 1.9
    n = 200
    t = 2 * np.pi * (np.arange(n) + 0.25) / n
    eight = np.column_stack([np.sin(t), np.sin(t) * np.cos(t), np.zeros(n)])
    rod = Rod.ring(6.0, n, 1.0, 1.0, radius=0.05, nodes=eight)
    sc = self_contact(rod)
    assert sc.self_intersecting and sc.min_distance < 1e-2


def test_damaged_closed_states_are_refused(tmp_path):
    """A state's ``closed`` flag must be 0 or 1, and a closed state needs N rows per vertex."""
    from derod.errors import DerodError
    from derod.output.state import read_state, save_state

    rod = Rod.ring(2 * np.pi, 12, 1.0, 1.0, twist=0.5)
    good = tmp_path / "good.npz"
    save_state(good, rod, Boundary())
    st = read_state(good)
    assert st.rod.closed and st.rod.closure == pytest.approx(rod.closure)
    data = dict(np.load(good))
    data["closed"] = np.array(2)
    np.savez(tmp_path / "flag.npz", **data)
    with pytest.raises(DerodError, match="'closed'.*must be 0 or 1, got 2"):
        read_state(tmp_path / "flag.npz")
    data = dict(np.load(good))
    data["rest_twist"] = data["rest_twist"][:-1]
    np.savez(tmp_path / "rows.npz", **data)
    with pytest.raises(DerodError, match="rest_twist"):
        read_state(tmp_path / "rows.npz")
    data = dict(np.load(good))
    data["boundary"] = np.array('{"start": {"kind": "clamp", "rotation": 0.0, "force": [0, 0, 0],'
                                ' "couple": [0, 0, 0]}, "end": {"kind": "free", "rotation": 0.0,'
                                ' "force": [0, 0, 0], "couple": [0, 0, 0]}}')
    np.savez(tmp_path / "ends.npz", **data)
    with pytest.raises(DerodError, match="closed rod has no ends"):
        read_state(tmp_path / "ends.npz")


@pytest.mark.parametrize("method", ["newton", "minimize"])
def test_solvers_do_not_drift_a_ring_along_its_zero_modes(method):
    """From 5 % off the circle, newton and minimize reach the twisted circle (Tw = 1, E of the
    closed form) with the centroid where it started: the steps carry no rigid motion."""
    from derod.model.discretize import perturb
    from derod.solvers.relax import relax

    L, n = 2 * np.pi, 400
    start = perturb(Rod.ring(L, n, 1.0, 1.0, twist=1.0), 0.05, 2, L)
    res = relax(start, Boundary(), method, max_iter=300)
    assert res.accepted and res.status.name == "SUCCESS"
    assert np.linalg.norm(res.rod.nodes.mean(axis=0) - start.nodes.mean(axis=0)) < 1e-9
    h = L / n
    e_circle = (2 * np.pi) ** 2 / (2 * L) + n * (2 * np.tan(np.pi / n)) ** 2 / (2 * h)
    assert res.energy == pytest.approx(e_circle, rel=1e-9)
