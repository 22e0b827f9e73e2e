"""Self-contact kernels (kernels/contact.py): distance, barrier, local derivatives, assembly.

Distances are checked against a brute-force dense sampling of both segments written here;
derivatives by Taylor-remainder slopes (2 for the gradient, 3 for the Hessian).
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest
import scipy.sparse as sp

from derod.kernels import contact as K
from derod.kernels.coupling import block_triplets
from derod.kernels.layout import closed_node_dof, dofs_of, node_dof


def brute_distance(x: np.ndarray, n: int = 1501) -> tuple[float, float]:
    """Smallest distance over n × n samples of the two segments and its sampling error bound
    (|d₁| + |d₂|)/(2(n − 1)): the exact distance lies in [brute − bound, brute]."""
    s = np.linspace(0.0, 1.0, n)
    P = x[0:3] + s[:, None] * (x[3:6] - x[0:3])
    Q = x[6:9] + s[:, None] * (x[9:12] - x[6:9])
    diff = P[:, None, :] - Q[None, :, :]
    d = float(np.sqrt(np.einsum("ijk,ijk->ij", diff, diff).min()))
    bound = (np.linalg.norm(x[3:6] - x[0:3]) + np.linalg.norm(x[9:12] - x[6:9])) / (2 * (n - 1))
    return d, bound


def rot(axis: np.ndarray, ang: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    Kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * Kx + (1 - np.cos(ang)) * Kx @ Kx


def pair(p1, q1, p2, q2) -> np.ndarray:
    return np.concatenate([p1, q1, p2, q2]).astype(float)


def crossing_pair(rng, angle: float, offset: float, s0=0.5, t0=0.5, length=1.0) -> np.ndarray:
    """Two edges whose lines cross at ``angle`` with the common normal of length ``offset``
    at parameters (s0, t0), randomly placed and rotated."""
    u = np.array([1.0, 0.0, 0.0])
    v = rot(np.array([0.0, 0.0, 1.0]), angle) @ u
    c1 = np.zeros(3)
    c2 = np.array([0.0, 0.0, -offset])
    p1 = c1 - s0 * length * u
    q1 = p1 + length * u
    p2 = c2 - t0 * length * v
    q2 = p2 + length * v
    R = rot(rng.standard_normal(3), rng.uniform(0, np.pi))
    shift = rng.standard_normal(3)
    return np.concatenate([R @ p + shift for p in (p1, q1, p2, q2)])


def test_distance_matches_brute_force_on_random_pairs():
    rng = np.random.default_rng(1)
    for _ in range(30):
        x = rng.standard_normal(12)
        d = K.segment_distance(x)
        db, bound = brute_distance(x)
        assert db - bound - 1e-12 <= d <= db + 1e-12


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-6, 1e-3, 0.3, np.pi / 2])
@pytest.mark.parametrize("offset", [0.0, 1e-3, 0.2])
@pytest.mark.parametrize("shift", [(0.5, 0.5), (0.9, 0.2), (1.3, 0.5), (-0.4, 1.6)])
def test_distance_matches_brute_force_on_special_pairs(angle, offset, shift):
    """(Near-)parallel, crossing, touching and point–edge pairs; known exact distance when the
    common perpendicular falls inside both edges."""
    rng = np.random.default_rng(2)
    x = crossing_pair(rng, angle, offset, *shift)
    d = K.segment_distance(x)
    db, bound = brute_distance(x)
    assert db - bound - 1e-12 <= d <= db + 1e-12
    s0, t0 = shift
    if 0 < s0 < 1 and 0 < t0 < 1:
        assert d == pytest.approx(offset, abs=1e-12)


def test_parallel_and_collinear_pairs():
    """Parallel overlapping edges at distance h, collinear disjoint ones, shared endpoints."""
    e = np.array([1.0, 0.0, 0.0])
    h = np.array([0.0, 0.3, 0.0])
    x = pair(0 * e, e, 0.25 * e + h, 1.75 * e + h)
    assert K.segment_distance(x) == pytest.approx(0.3, abs=1e-15)
    assert K.closest_case(x) == K.CASE_POINT_EDGE
    x = pair(0 * e, e, 1.5 * e, 3 * e)
    assert K.segment_distance(x) == pytest.approx(0.5, abs=1e-15)
    assert K.closest_case(x) == K.CASE_POINT_POINT
    x = pair(0 * e, e, e, e + h)
    assert K.segment_distance(x) == 0.0
    # the parallel pair nudged off parallel by 1e-8 rad: the same distance within 1e-8·length
    R = rot(np.array([0.0, 0.0, 1.0]), 1e-8)
    x = pair(0 * e, e, R @ (0.25 * e) + h, R @ (1.75 * e) + h)
    assert K.segment_distance(x) == pytest.approx(0.3, abs=2e-8)


def test_cases():
    e = np.array([1.0, 0.0, 0.0])
    z = np.array([0.0, 0.0, 1.0])
    y = np.array([0.0, 1.0, 0.0])
    assert K.closest_case(pair(-e, e, -y + z, y + z)) == K.CASE_EDGE_EDGE
    assert K.closest_case(pair(-e, e, z, 2 * z)) == K.CASE_POINT_EDGE
    assert K.closest_case(pair(-e, e, 2 * e + z, 3 * e + 2 * z)) == K.CASE_POINT_POINT
    assert K.segment_distance(pair(-e, e, 2 * e + z, 3 * e + 2 * z)) == pytest.approx(np.sqrt(2))


def slopes(f, g, H, x, v, hs):
    """Log–log slopes of the Taylor remainders r1 = |f(x+hv) − f − h g·v| and
    r2 = |f(x+hv) − f − h g·v − h²/2 vᵀHv| over the steps hs, fitted on the steps whose
    remainder stands above the rounding floor (10³ ε |f|, at least three must), the four
    smallest of them."""
    f0 = f(x)
    floor = 1e3 * np.finfo(float).eps * max(abs(f0), 1e-300)
    out = []
    for order in (1, 2):
        hh, rr = [], []
        for h in hs:
            r = f(x + h * v) - f0 - h * (g @ v)
            if order == 2:
                r -= 0.5 * h * h * (v @ H @ v)
            if abs(r) > floor:
                hh.append(h)
                rr.append(abs(r))
        assert len(hh) >= 3, (order, hs, rr)
        # the four smallest steps above the floor: the asymptotic end of the range
        out.append(np.polyfit(np.log(hh[-4:]), np.log(rr[-4:]), 1)[0])
    return out


def steps_in_one_case(x, v, scale, radius, ghat, n=8):
    """n halving steps from the largest h0 = scale·2^m (m ≤ 10) whose steps ±h v all keep the
    closest-point case of x (the domain where the distance is smooth) and the gap between
    half its value at x and the barrier width (where the barrier is smooth)."""
    case = K.closest_case(x)
    g0 = K.segment_distance(x) - 2 * radius

    def ok(y):
        g = K.segment_distance(y) - 2 * radius
        return K.closest_case(y) == case and 0.5 * g0 < g < ghat

    for m in range(10, -1, -1):
        hs = scale * 2.0 ** (m - np.arange(n))
        if all(ok(x + sg * h * v) for h in hs for sg in (1, -1)):
            return hs
    raise AssertionError("no step keeps the closest-point case")


def point_point_pair(rng, dist: float) -> np.ndarray:
    """Two edges whose closest points are an end of each, ``dist`` apart."""
    p1 = np.zeros(3)
    q1 = np.array([-1.0, 0.2, -0.3])
    p2 = np.array([0.0, 0.0, dist])
    q2 = p2 + np.array([0.3, 0.5, 0.8])
    R = rot(rng.standard_normal(3), rng.uniform(0, np.pi))
    return np.concatenate([R @ p for p in (p1, q1, p2, q2)])


def derivative_cases():
    """(name, pair x, radius, barrier width, step scale) for the Taylor tests; the radius is
    chosen so the gap lies inside the barrier."""
    rng = np.random.default_rng(3)
    out = []
    for k in range(4):
        x = rng.standard_normal(12)
        d = K.segment_distance(x)
        out.append((f"random{k}", x, 0.4 * d, 0.5 * d, 1e-3 * d))
    for ang in (1e-2, 1e-3):
        x = crossing_pair(rng, ang, 0.05)  # near-parallel, crossing: edge–edge
        out.append((f"near_parallel_ee_{ang}", x, 0.02, 0.02, 1e-4 * ang))
        x = crossing_pair(rng, ang, 0.05, 0.7, 1.4)  # near-parallel, overlapping: point–edge
        out.append((f"near_parallel_pe_{ang}", x, 0.02, 0.02, 1e-4))
    for gap in (1e-2, 1e-4):  # near-touching (gap ≪ ĝ = 0.1)
        x = crossing_pair(rng, 0.7, 0.2 + gap)
        out.append((f"touching_ee_{gap}", x, 0.1, 0.1, 0.05 * gap))
        x = point_point_pair(rng, 0.2 + gap)
        out.append((f"touching_pp_{gap}", x, 0.1, 0.1, 0.05 * gap))
        x = crossing_pair(rng, 0.7, 0.2 + gap, 0.5, 1.3)
        out.append((f"touching_pe_{gap}", x, 0.1, 0.1, 0.05 * gap))
    return out


CASES = derivative_cases()


@pytest.mark.parametrize("name,x,radius,ghat,scale", CASES, ids=[c[0] for c in CASES])
def test_distance_and_energy_taylor_slopes(name, x, radius, ghat, scale):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    v = rng.standard_normal(12)
    v /= np.linalg.norm(v)
    g = np.empty(12)
    H = np.empty((12, 12))
    K.distance_grad_hess_local(x, g, H, True)
    np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-10 * np.abs(H).max())
    hs = steps_in_one_case(x, v, scale, 0.0, np.inf)
    s1, s2 = slopes(K.segment_distance, g, H, x, v, hs)
    assert s1 > 1.9 and s2 > 2.85, (s1, s2)
    weight = 1.7
    e, gap = K.contact_grad_hess_local(x, radius, ghat, weight, g, H, True)
    assert 0 < gap < ghat
    assert e == pytest.approx(K.contact_energy_local(x, radius, ghat, weight), rel=1e-13)
    hs = steps_in_one_case(x, v, scale, radius, ghat)
    s1, s2 = slopes(lambda y: K.contact_energy_local(y, radius, ghat, weight), g, H, x, v, hs)
    assert s1 > 1.9 and s2 > 2.85, (s1, s2)


def test_barrier_is_c2_at_its_width_and_unbounded_at_contact():
    ghat = 0.3
    # b, b', b'' vanish at ĝ like δ³, δ², δ (δ = ĝ − g): C², with a finite jump of b'''
    for n, p in ((0, 3), (1, 2), (2, 1)):
        vals = [abs(K.barrier_derivatives(ghat * (1 - dl), ghat)[n]) for dl in (1e-3, 1e-4)]
        assert np.log10(vals[0] / vals[1]) == pytest.approx(p, abs=0.02)
    assert K.barrier_derivatives(ghat, ghat) == (0.0, 0.0, 0.0)
    assert K.barrier_derivatives(ghat * (1 + 1e-9), ghat) == (0.0, 0.0, 0.0)
    # the derivatives are those of b (central differences)
    for g in (0.01, 0.1, 0.25):
        h = 1e-6 * g
        b, db, d2b = K.barrier_derivatives(g, ghat)
        bp = K.barrier_derivatives(g + h, ghat)
        bm = K.barrier_derivatives(g - h, ghat)
        assert db == pytest.approx((bp[0] - bm[0]) / (2 * h), rel=1e-6)
        assert d2b == pytest.approx((bp[1] - bm[1]) / (2 * h), rel=1e-6)
        assert b >= 0 and db <= 0 and d2b >= 0
    assert K.barrier_derivatives(1e-12 * ghat, ghat)[0] > 20
    assert K.barrier_derivatives(0.0, ghat)[0] == np.inf
    assert K.barrier_derivatives(-1e-3, ghat)[0] == np.inf


def rod_fixture(closed: bool):
    """Unknowns of a rod (a figure eight, open or closed) whose strands cross near the
    origin, its edge count, all non-neighbouring edge pairs and the edge lengths."""
    n_edges = 24
    if closed:
        s = 2 * np.pi * np.arange(n_edges) / n_edges
    else:
        s = np.linspace(0.3, 2 * np.pi - 0.3, n_edges + 1)
    # a figure-eight lifted a little: the strands cross 0.04 apart near the origin
    nodes = np.stack([np.sin(s), np.sin(s) * np.cos(s), 0.02 * np.cos(s)], axis=1)
    rng = np.random.default_rng(4)
    nodes = nodes + 1e-3 * rng.standard_normal(nodes.shape)
    theta = rng.standard_normal(n_edges)
    q = np.empty(dofs_of(n_edges, closed))
    for i in range(nodes.shape[0]):
        o = closed_node_dof(i, n_edges) if closed else node_dof(i)
        q[o:o + 3] = nodes[i]
    for j in range(n_edges):
        o = (closed_node_dof(j, n_edges) if closed else node_dof(j)) + 3
        q[o] = theta[j]
    pa, pb = np.triu_indices(n_edges, 2)
    if closed:
        keep = (pb - pa) < n_edges - 1
        pa, pb = pa[keep], pb[keep]
    rest = np.linalg.norm(np.diff(np.vstack([nodes, nodes[:1]]) if closed else nodes, axis=0),
                          axis=1)
    return q, n_edges, pa.astype(np.int64), pb.astype(np.int64), rest


def assemble(q, n_edges, closed, pa, pb, rest, radius, ghat, kappa, want):
    """(energy, gradient, dense Hessian: the band part plus the node-pair triplets, force,
    summary) of contact_assemble."""
    grad = np.zeros_like(q)
    ku = 19 if closed else 10
    hband = np.zeros((ku + 1, q.size))
    nb = K.CROSS_BLOCKS_PER_PAIR * pa.shape[0]
    table = np.full(1 << (K.TABLE_PER_PAIR * pa.shape[0] - 1).bit_length(), -1, np.int64)
    block_key = np.empty(nb, dtype=np.int64)
    block_val = np.empty((nb, 9))
    force = np.zeros((n_edges, 3))
    summary = np.empty(K.N_SUMMARY)
    e = K.contact_assemble(q, n_edges, closed, pa, pb, rest, radius, ghat, kappa, want, grad,
                           hband, table, block_key, block_val, force, summary)
    assert np.all(table == -1)  # the scratch is left empty for the next call
    n_blocks = int(summary[K.SUM_N_BLOCKS])
    m = K.TRIPLETS_PER_BLOCK * n_blocks
    rows = np.empty(m, dtype=np.int64)
    cols = np.empty(m, dtype=np.int64)
    vals = np.empty(m)
    keys = block_key[:n_blocks]
    block_triplets(keys // q.size, keys % q.size, block_val[:n_blocks], rows, cols, vals)
    if m:  # each node pair once (summed over the edge pairs), and not all within the band
        keys = block_key[:n_blocks]
        assert np.unique(keys).size == n_blocks
        u, v = keys // q.size, keys % q.size
        assert np.all(u < v) and np.all(v - u + 2 > ku)
    H = sp.coo_matrix((vals, (rows, cols)), shape=(q.size, q.size)).toarray()
    for d in range(ku + 1):  # the band: hband[ku + r − c, c] = H[r, c], r ≤ c
        c = np.arange(d, q.size)
        H[c - d, c] += hband[ku - d, d:]
        if d:
            H[c, c - d] += hband[ku - d, d:]
    return e, grad, H, force, summary


def pairwise_hessian(q, n_edges, closed, pa, pb, rest, radius, ghat, kappa):
    """The contact Hessian summed here pair by pair from each pair's 12 × 12 local block."""
    H = np.zeros((q.size, q.size))
    x = np.empty(12)
    offs = np.empty(4, dtype=np.int64)
    g12 = np.empty(12)
    H12 = np.empty((12, 12))
    for a_, b_ in zip(pa, pb, strict=True):
        K.gather_pair(q, n_edges, closed, a_, b_, x, offs)
        _, g = K.contact_grad_hess_local(x, radius, ghat, kappa * rest[a_] * rest[b_], g12,
                                         H12, True)
        if g < ghat:
            idx = (offs[:, None] + np.arange(3)).ravel()
            H[np.ix_(idx, idx)] += H12
    return H


def _pair_distances(q, n_edges, closed, pa, pb) -> np.ndarray:
    """The centreline distances of the candidate pairs (sorted)."""
    x = np.empty(12)
    offs = np.empty(4, dtype=np.int64)
    ds = []
    for a_, b_ in zip(pa, pb, strict=True):
        K.gather_pair(q, n_edges, closed, a_, b_, x, offs)
        ds.append(K.segment_distance(x))
    return np.sort(ds)


@pytest.mark.parametrize("closed", [False, True])
def test_assembly_splits_band_and_node_pairs_as_the_pairwise_sum(closed):
    """Band part plus node-pair blocks (summed over many pairs sharing nodes) equal the sum of
    the pairs' 12 × 12 blocks."""
    q, n_edges, pa, pb, rest = rod_fixture(closed)
    ds = _pair_distances(q, n_edges, closed, pa, pb)
    radius = 0.45 * ds[0]
    ghat = ds[min(40, ds.size - 1)] - 2 * radius  # dozens of active pairs sharing nodes
    e, grad, H, force, summary = assemble(q, n_edges, closed, pa, pb, rest, radius, ghat, 2.0,
                                          2)
    assert summary[K.SUM_ACTIVE] >= 20 and summary[K.SUM_N_BLOCKS] >= 20
    ref = pairwise_hessian(q, n_edges, closed, pa, pb, rest, radius, ghat, 2.0)
    np.testing.assert_allclose(H, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("closed", [False, True])
def test_assembly_taylor_slopes_and_balance(closed):
    q, n_edges, pa, pb, rest = rod_fixture(closed)
    # gaps of the pairs: pick a, ĝ so a few pairs are active and none is in contact
    dmin = float(_pair_distances(q, n_edges, closed, pa, pb)[0])
    radius = 0.45 * dmin
    ghat = 0.3 * dmin
    kappa = 2.0
    e, grad, H, force, summary = assemble(q, n_edges, closed, pa, pb, rest, radius, ghat,
                                          kappa, 2)
    assert summary[K.SUM_ACTIVE] >= 2
    assert summary[K.SUM_MIN_GAP] == pytest.approx(dmin - 2 * radius)
    assert e > 0
    np.testing.assert_allclose(H, H.T, atol=1e-12 * np.abs(H).max())
    # contact forces balance (translation invariance) and are the gradient's node sums
    np.testing.assert_allclose(force.sum(axis=0), 0.0, atol=1e-10 * np.abs(force).max())
    rng = np.random.default_rng(5)
    v = rng.standard_normal(q.size)
    v /= np.linalg.norm(v)

    def f(y):
        return assemble(y, n_edges, closed, pa, pb, rest, radius, ghat, kappa, 0)[0]

    hs = 1e-3 * dmin * 2.0 ** -np.arange(6)
    s1, s2 = slopes(f, grad, H, q, v, hs)
    assert s1 > 1.9 and s2 > 2.85, (s1, s2)


def test_assembly_reports_contact_as_infinite_energy():
    q, n_edges, pa, pb, rest = rod_fixture(False)
    e, _, _, _, summary = assemble(q, n_edges, False, pa, pb, rest, 0.2, 0.01, 1.0, 1)
    assert e == np.inf
    assert summary[K.SUM_MIN_GAP] < 0


def test_line_contact_energy_converges_as_h_goes_to_zero():
    """Two parallel straight strands of length ℓ at distance D (gap inside the barrier): the
    pair sum κ Σ l_i l_j b(d_ij − 2a) tends to the double integral
    κ ∫∫ b(√(D² + (s − s′)²) − 2a) ds ds′ (computed here by quadrature) at first order in h."""
    from scipy import integrate

    ell, D, radius, ghat, kappa = 1.0, 0.25, 0.1, 0.1, 1.0

    def b(g):
        return K.barrier(g, ghat)

    # the integrand depends on u = s − s′ only: ∫∫ f(s − s′) = ∫ (ℓ − |u|) f(u) du
    umax = np.sqrt((2 * radius + ghat) ** 2 - D**2)
    exact = kappa * 2 * integrate.quad(
        lambda u: (ell - u) * b(np.sqrt(D * D + u * u) - 2 * radius), 0, umax,
        epsabs=1e-13, epsrel=1e-12, limit=200)[0]
    errors = []
    for n in (50, 100, 200, 400):
        s = np.linspace(0, ell, n + 1)
        nodes = np.concatenate([np.stack([s, 0 * s, 0 * s], 1), np.stack([s, 0 * s + D, 0 * s], 1)])
        q = np.zeros(4 * (2 * n + 1) + 3)
        for i in range(nodes.shape[0]):
            q[node_dof(i):node_dof(i) + 3] = nodes[i]
        # edges 0..n−1 on strand 1, n+1..2n on strand 2 (edge n would join the strands)
        pa, pb = np.meshgrid(np.arange(n), np.arange(n + 1, 2 * n + 1), indexing="ij")
        pa = pa.ravel().astype(np.int64)
        pb = pb.ravel().astype(np.int64)
        rest = np.full(2 * n + 1, ell / n)
        e = assemble(q, 2 * n + 1, False, pa, pb, rest, radius, ghat, kappa, 0)[0]
        errors.append((e - exact) / exact)
    errors = np.array(errors)
    rates = np.log2(errors[:-1] / errors[1:])
    assert np.all((rates > 0.9) & (rates < 1.1)), (errors, rates)  # first order in h
    # the first-order term removed (Richardson): the limit is the double integral
    assert abs(2 * errors[-1] - errors[-2]) < 1e-3, errors
