"""Checks of the DER kernels: energy, exact gradient and Hessian, invariances, discrete
geometry, band helpers, and input validation.

Reference values come from the formulas of docs/physics.md §3 re-implemented here in plain NumPy,
from finite differences, from exact properties (rigid-motion invariance, zero energy at the
rest state), or from the closed-form helix; never from stored outputs of derod itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from derod.energy.banded import reduce_band
from derod.energy.rod_energy import RodEnergy, dense_from_band
from derod.kernels.assemble import band_matvec, band_upper_to_general
from derod.kernels.bend_twist import (
    N_PAR,
    bend_twist_energy_local,
    bend_twist_grad_hess_local,
    new_scratch,
    stencil_params,
)
from derod.kernels.layout import (
    HALF_BANDWIDTH,
    STENCIL_SIZE,
    n_dofs,
    node_dof,
    node_slice,
    pack_q,
    stencil_start,
    theta_dof,
    unpack_q,
)
from derod.kernels.stretch import stretch_energy_local, stretch_grad_hess_local
from derod.model.boundary import Boundary, End, LineLoad
from derod.model.rod import Rod

SETTINGS = settings(max_examples=100, deadline=None)
SEEDS = st.integers(0, 2**32 - 1)
N_EDGES = st.integers(3, 8)
FRAC = st.floats(0.1, 0.3)
TAYLOR_H = 1e-2 * 2.0 ** -np.arange(6)  # h = 1e-2 · 2^-k, k = 0..5
FD_H = 1e-6


# ----------------------------------------------------------------------------- helpers
def _unpack(q: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(nodes, theta) from the interleaved unknowns (layout written out independently)."""
    q4 = q[: 4 * n].reshape(n, 4)
    nodes = np.vstack([q4[:, :3], q[4 * n :][None, :]])
    return nodes, q4[:, 3].copy()


def _transport(u, t, v):
    """P_{u→t}(v) = c v + b × v + (b·v) b / (1 + c), b = u × t, c = u·t (docs/physics.md §3)."""
    b = np.cross(u, t)
    c = u @ t
    return c * v + np.cross(b, v) + (b @ v) * b / (1.0 + c)


def reference_energy(rod: Rod, q: np.ndarray) -> float:
    """The DER energy of docs/physics.md §3 for the frames stored in ``rod``, in plain NumPy."""
    n = rod.n_edges
    x, theta = _unpack(q, n)
    e = np.diff(x, axis=0)
    le = np.linalg.norm(e, axis=1)
    t = e / le[:, None]
    A = np.array([_transport(rod.ref_tangents[j], t[j], rod.ref_directors[j]) for j in range(n)])
    A2 = np.cross(t, A)
    rl = rod.rest_lengths
    energy = float(np.sum(0.5 * rod.EA * (le / rl - 1.0) ** 2 * rl))
    for i in range(1, n):
        e0, e1 = e[i - 1], e[i]
        kb = 2.0 * np.cross(e0, e1) / (le[i - 1] * le[i] + e0 @ e1)
        lbar = 0.5 * (rl[i - 1] + rl[i])
        B1, B2 = rod.bending_pair()
        pa = _transport(t[i - 1], t[i], A[i - 1])
        ang = np.arctan2(np.cross(pa, A[i]) @ t[i], pa @ A[i])
        old = rod.ref_twist[i - 1]
        ang += 2.0 * np.pi * np.round((old - ang) / (2.0 * np.pi))
        m = theta[i] - theta[i - 1] + ang
        for col, j, half in ((0, i - 1, 0.5 * m), (2, i, -0.5 * m)):
            # ω = (κb·m2, −κb·m1) ≈ l̄ (k2, −k1) in edge j's frame turned by ±ψ/2 to the
            # vertex: B2 weights the first, B1 the second
            c, s = np.cos(theta[j] + half), np.sin(theta[j] + half)
            vm1 = c * A[j] + s * A2[j]
            vm2 = -s * A[j] + c * A2[j]
            d = np.array([kb @ vm2, -(kb @ vm1)]) - rod.rest_kappa[i - 1, col : col + 2]
            energy += (B2[j] * d[0] ** 2 + B1[j] * d[1] ** 2) / (4.0 * lbar)
        cbar = 0.5 * (rod.C[i - 1] + rod.C[i])
        energy += cbar * (m - rod.rest_twist[i - 1]) ** 2 / (2.0 * lbar)
    return energy


def _energy_fns(rod: Rod, boundary: Boundary | None = None):
    """(E(q), g(q) copied, H(q) dense) of a rod for its stored frames."""
    en = RodEnergy(rod, boundary or Boundary())

    def E(q):
        return en.evaluate(q, 0).energy

    def g(q):
        return en.evaluate(q, 1).grad.copy()  # the buffer is reused between calls

    def H(q):
        return dense_from_band(en.evaluate(q, 2).hband)

    return E, g, H


def _slope(hs, r) -> float:
    """Least-squares slope of log r against log h over the three smallest h (the asymptotic
    regime: at the largest h the h² and h³ terms can cancel by chance, e.g. vᵀHv ≈ 0)."""
    return float(np.polyfit(np.log(hs[-3:]), np.log(r[-3:]), 1)[0])


def taylor_slopes(E, g, H, q, v) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Slopes of r1(h) = |E(q+hv) − E − h g·v| and r2(h) = |g(q+hv) − g − h H v|."""
    E0, g0, Hv = E(q), g(q), H(q) @ v
    r1 = np.array([abs(E(q + h * v) - E0 - h * (g0 @ v)) for h in TAYLOR_H])
    r2 = np.array([np.linalg.norm(g(q + h * v) - g0 - h * Hv) for h in TAYLOR_H])
    return _slope(TAYLOR_H, r1), _slope(TAYLOR_H, r2), r1, r2


def fd_gradient(E, q, h=FD_H) -> np.ndarray:
    out = np.empty_like(q)
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = h
        out[k] = (E(q + dq) - E(q - dq)) / (2 * h)
    return out


def fd_jacobian(g, q, h=FD_H) -> np.ndarray:
    """Central-difference Jacobian of g: column k is ∂g/∂q_k."""
    cols = []
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = h
        cols.append((g(q + dq) - g(q - dq)) / (2 * h))
    return np.column_stack(cols)


def _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, refreshed):
    rng = np.random.default_rng(seed)
    rod = make_perturbed(make_random_rod(rng, n_edges), rng, frac)
    if refreshed:
        rod.refresh_frames()
    return rod, rng


def _random_rotation(rng) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


# ----------------------------------------------------------------------------- 0. energy
@SETTINGS
@given(seed=SEEDS, n_edges=N_EDGES, frac=FRAC, refreshed=st.booleans())
def test_energy_equals_formula_of_the_model(
    make_random_rod, make_perturbed, seed, n_edges, frac, refreshed
):
    """The assembled energy is the DER energy of docs/physics.md §3 (independent NumPy version),
    also away from the reference state of the stored frames; parts add up to the total."""
    rod, _ = _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, refreshed)
    q = rod.q
    ev = RodEnergy(rod, Boundary()).evaluate(q, 0)
    ref = reference_energy(rod, q)
    assert ref > 0
    assert abs(ev.energy - ref) <= 1e-12 * ref
    assert abs(ev.bend + ev.twist + ev.stretch - ev.energy) <= 1e-14 * ref


# ----------------------------------------------------------------------------- 1. derivatives
@SETTINGS
@given(seed=SEEDS, n_edges=N_EDGES, frac=FRAC, refreshed=st.booleans())
def test_taylor_remainders_are_second_order(
    make_random_rod, make_perturbed, seed, n_edges, frac, refreshed
):
    """r1(h) = |E(q+hv) − E − h g·v| and r2(h) = |g(q+hv) − g − h H v| are O(h²): an error in
    g (resp. H) leaves an O(h) term, slope 1. Stored frames from another configuration
    (refreshed=False) or from this one (refreshed=True)."""
    rod, rng = _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, refreshed)
    E, g, H = _energy_fns(rod)
    q = rod.q
    v = rng.standard_normal(q.size)
    s1, s2, r1, r2 = taylor_slopes(E, g, H, q, v)
    assert s1 > 1.8, (s1, r1)
    assert s2 > 1.8, (s2, r2)


@SETTINGS
@given(seed=SEEDS, n_edges=N_EDGES, frac=FRAC, refreshed=st.booleans())
def test_gradient_and_hessian_match_finite_differences(
    make_random_rod, make_perturbed, seed, n_edges, frac, refreshed
):
    """Central differences (h = 1e-6): of E vs g, of g vs the full (dense) H including zeros
    outside the band; the FD Jacobian of g is symmetric, so g is a true gradient."""
    rod, _ = _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, refreshed)
    E, g, H = _energy_fns(rod)
    q = rod.q
    g0, H0 = g(q), H(q)
    scale_g = np.abs(g0).max()
    scale_H = np.abs(H0).max()
    assert np.abs(fd_gradient(E, q) - g0).max() <= 1e-6 * scale_g
    Hfd = fd_jacobian(g, q)
    assert np.abs(Hfd - H0).max() <= 1e-6 * scale_H
    assert np.abs(Hfd - Hfd.T).max() <= 1e-6 * scale_H
    # the band storage holds the whole matrix: nothing outside the half-bandwidth
    i, j = np.indices(Hfd.shape)
    assert np.abs(Hfd[np.abs(i - j) > HALF_BANDWIDTH]).max(initial=0.0) <= 1e-6 * scale_H


@pytest.mark.parametrize("seed", [0, 1])
def test_checks_reject_derivatives_of_refreshed_frames(make_random_rod, make_perturbed, seed):
    """The known trap of docs/physics.md §3: derivatives taken as if the frames had been refreshed
    at q (exact only at the reference state) are NOT the derivatives of E for the stored
    frames away from it. The Taylor slopes and FD checks used above reject them, so those
    tests can fail."""
    rng = np.random.default_rng(seed)
    rod = make_perturbed(make_random_rod(rng, 6), rng, 0.2)
    E, g, H = _energy_fns(rod)

    def at_refreshed(p, want):
        r = rod.copy()
        r.set_q(p)
        r.refresh_frames()
        return RodEnergy(r, Boundary()).evaluate(p, want)

    def g_trap(p):
        return at_refreshed(p, 1).grad.copy()

    def H_trap(p):
        return dense_from_band(at_refreshed(p, 2).hband)

    q = rod.q
    v = rng.standard_normal(q.size)
    s1, _, _, _ = taylor_slopes(E, g_trap, H, q, v)
    _, s2, _, _ = taylor_slopes(E, g, H_trap, q, v)
    assert s1 < 1.5 and s2 < 1.5, (s1, s2)
    assert np.abs(g_trap(q) - g(q)).max() > 1e-3 * np.abs(g(q)).max()
    assert np.abs(H_trap(q) - H(q)).max() > 1e-3 * np.abs(H(q)).max()


# ----------------------------------------------------------------------------- 2. rigid motions
@SETTINGS
@given(seed=SEEDS, n_edges=N_EDGES, frac=FRAC)
def test_energy_invariant_under_rigid_motions(make_random_rod, make_perturbed, seed, n_edges,
                                              frac):
    """Rotating the nodes and the stored tangents/directors by R and translating: E is
    unchanged, node forces rotate (g_x → R g_x), angle forces are unchanged, H → Q H Qᵀ."""
    rod, rng = _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, False)
    R = _random_rotation(rng)
    moved = rod.copy()
    moved.nodes = rod.nodes @ R.T + 10.0 * rng.standard_normal(3)
    moved.ref_tangents = rod.ref_tangents @ R.T
    moved.ref_directors = rod.ref_directors @ R.T
    ev0 = RodEnergy(rod, Boundary()).evaluate(rod.q, 2)
    E0, g0, H0 = ev0.energy, ev0.grad.copy(), dense_from_band(ev0.hband)
    ev1 = RodEnergy(moved, Boundary()).evaluate(moved.q, 2)
    assert abs(ev1.energy - E0) <= 1e-12 * E0
    n = rod.n_edges
    Q = np.zeros((n_dofs(n), n_dofs(n)))
    for i in range(n + 1):
        Q[4 * i : 4 * i + 3, 4 * i : 4 * i + 3] = R
    for j in range(n):
        Q[4 * j + 3, 4 * j + 3] = 1.0
    assert np.abs(ev1.grad - Q @ g0).max() <= 1e-10 * np.abs(g0).max()
    H1 = dense_from_band(ev1.hband)
    assert np.abs(H1 - Q @ H0 @ Q.T).max() <= 1e-10 * np.abs(H0).max()


# ----------------------------------------------------------------------------- 3. rest state
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rest_configuration_is_stress_free(make_random_curve, seed):
    """rest="initial" with a random material frame: E = 0 and g = 0 to round-off; the Hessian
    of the free rod is positive semi-definite with exactly 6 zero modes (rigid motions)."""
    rng = np.random.default_rng(seed)
    n = 9
    x = make_random_curve(rng, n)
    rod = Rod.from_nodes(x, rng.uniform(0.3, 3, n), rng.uniform(0.3, 3, n),
                         d1=rng.standard_normal((n, 3)), rest="initial")
    ev = RodEnergy(rod, Boundary()).evaluate(rod.q, 2)
    lmin = rod.rest_lengths.min()
    force_scale = max(rod.EA.max(), rod.B.max() / lmin**2, rod.C.max() / lmin**2)
    assert abs(ev.energy) <= 1e-20 * force_scale * lmin
    assert np.abs(ev.grad).max() <= 1e-10 * force_scale
    w = np.linalg.eigvalsh(dense_from_band(ev.hband))
    tiny = 1e-9 * w[-1]
    assert w[0] > -tiny
    assert np.sum(np.abs(w) <= tiny) == 6


# ----------------------------------------------------------------------------- 4. helix geometry
HELIX_R, HELIX_P = 1.0, 0.4  # x = (r cos(s/c), r sin(s/c), p s/c), c = sqrt(r² + p²)
HELIX_C = np.hypot(HELIX_R, HELIX_P)
HELIX_KAPPA = HELIX_R / HELIX_C**2
HELIX_TAU = HELIX_P / HELIX_C**2


def _helix_rod(n_edges: int, frenet_frame: bool = False) -> Rod:
    """One turn of the helix sampled at equal arclength; optionally d1 = Frenet binormal at the
    edge midpoints (a frame that rotates at rate τ relative to parallel transport)."""
    c = HELIX_C
    s = np.linspace(0.0, 2 * np.pi * c, n_edges + 1)
    x = np.column_stack([HELIX_R * np.cos(s / c), HELIX_R * np.sin(s / c), HELIX_P * s / c])
    d1 = None
    if frenet_frame:
        sm = 0.5 * (s[1:] + s[:-1])
        d1 = np.column_stack([HELIX_P * np.sin(sm / c), -HELIX_P * np.cos(sm / c),
                              np.full_like(sm, HELIX_R)]) / c
    return Rod.from_nodes(x, 1.0, 1.0, d1=d1)


def _helix_errors(n_edges: int) -> tuple[float, float, float]:
    rod = _helix_rod(n_edges)
    ek = np.abs(rod.curvature() - HELIX_KAPPA).max() / HELIX_KAPPA
    et = np.abs(rod.torsion() - HELIX_TAU).max() / HELIX_TAU
    fr = _helix_rod(n_edges, frenet_frame=True)
    em = np.abs(fr.ref_twist / fr.voronoi_lengths - HELIX_TAU).max() / HELIX_TAU
    return ek, et, em


def test_helix_curvature_torsion_second_order():
    """κ_i = |κb_i|/l̄_i → r/(r²+p²) and the binormal torsion → p/(r²+p²) at O(h²): error
    ratio ≈ 4 on doubling N. The reference twist of the Frenet frame per unit length → τ."""
    e16 = np.array(_helix_errors(16))
    e32 = np.array(_helix_errors(32))
    assert (e32 < 1e-2).all()
    ratios = e16 / e32
    assert ((ratios > 3.5) & (ratios < 4.5)).all(), ratios


# ----------------------------------------------------------------------------- 5. frames
def test_parallel_transport_along_planar_curve_has_zero_reference_twist(make_random_curve):
    """In the xy-plane, the plane normal e_z is parallel transported along the curve; a rod
    whose reference directors are all e_z (given explicitly, or transported from the first
    edge) has zero reference twist, and its transported directors stay e_z."""
    rng = np.random.default_rng(3)
    x = make_random_curve(rng, 12)
    x[:, 2] = 0.0
    ez = np.array([0.0, 0.0, 1.0])
    given_frame = Rod.from_nodes(x, 1.0, 1.0, d1=np.tile(ez, (12, 1)))
    assert np.abs(given_frame.ref_twist).max() <= 1e-14
    transported = Rod.from_nodes(x, 1.0, 1.0, d1_first=ez)
    assert np.abs(transported.ref_directors - ez).max() <= 1e-14
    assert np.abs(transported.ref_twist).max() <= 1e-14


@SETTINGS
@given(seed=SEEDS, n_edges=N_EDGES, frac=FRAC)
def test_refresh_frames_keeps_energy_material_frame_and_theta(
    make_random_rod, make_perturbed, seed, n_edges, frac
):
    """refresh_frames moves the stored frames to the current configuration only."""
    rod, _ = _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, False)
    E0 = RodEnergy(rod, Boundary()).evaluate(rod.q, 0).energy
    d1, d2 = rod.material_frame()
    theta = rod.theta.copy()
    rod.refresh_frames()
    E1 = RodEnergy(rod, Boundary()).evaluate(rod.q, 0).energy
    assert abs(E1 - E0) <= 1e-12 * E0
    e1, e2 = rod.material_frame()
    assert np.abs(e1 - d1).max() <= 1e-12 and np.abs(e2 - d2).max() <= 1e-12
    assert np.array_equal(rod.theta, theta)
    assert np.abs(rod.ref_tangents - rod.tangents()).max() <= 1e-14
    assert np.abs(np.sum(rod.ref_directors * rod.ref_tangents, axis=1)).max() <= 1e-14


# ----------------------------------------------------------------------------- 6. local kernels
def test_stretch_kernel_matches_formula_and_finite_differences():
    rng = np.random.default_rng(11)
    grad = np.empty(3)
    hess = np.empty((3, 3))
    for _ in range(20):
        e = rng.standard_normal(3)
        rest = rng.uniform(0.5, 2.0)
        EA = rng.uniform(0.3, 3.0)
        exact = 0.5 * EA * (np.linalg.norm(e) / rest - 1.0) ** 2 * rest
        E = stretch_grad_hess_local(e, rest, EA, grad, hess, True)
        assert abs(E - exact) <= 1e-14 * max(exact, 1e-300)
        assert abs(stretch_energy_local(e, rest, EA) - exact) <= 1e-14 * max(exact, 1e-300)
        g0, H0 = grad.copy(), hess.copy()

        def f(p, rest=rest, EA=EA):
            return stretch_energy_local(p, rest, EA)

        def gr(p, rest=rest, EA=EA):
            out = np.empty(3)
            stretch_grad_hess_local(p, rest, EA, out, np.empty((3, 3)), False)
            return out

        assert np.abs(fd_gradient(f, e) - g0).max() <= 1e-8 * np.abs(g0).max()
        assert np.abs(fd_jacobian(gr, e) - H0).max() <= 1e-8 * np.abs(H0).max()


def _local_stencil(rng):
    """A random bend–twist stencil with stored frames from a different configuration."""
    steps = np.array([0.0, 0.0, 1.0]) + 0.4 * rng.standard_normal((2, 3))
    steps *= rng.uniform(0.5, 1.5, (2, 1)) / np.linalg.norm(steps, axis=1)[:, None]
    x = rng.standard_normal(3) + np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
    q11 = np.concatenate([x[0], [rng.uniform(-3, 3)], x[1], [rng.uniform(-3, 3)], x[2]])
    frames = []
    for e in (x[1] - x[0], x[2] - x[1]):
        u = e / np.linalg.norm(e) + 0.3 * rng.standard_normal(3)  # old tangent, not e/|e|
        u /= np.linalg.norm(u)
        a = rng.standard_normal(3)
        a -= (a @ u) * u
        frames += [u, a / np.linalg.norm(a)]
    params = dict(ref_old=rng.uniform(-1, 1), B0=rng.uniform(0.3, 3), B1=rng.uniform(0.3, 3),
                  Cbar=rng.uniform(0.3, 3), lbar=rng.uniform(0.5, 1.5),
                  kbar=0.3 * rng.standard_normal(4), mbar=0.3 * rng.standard_normal())
    return q11, frames, params


def _local_fns(frames, p):
    u0, a0, u1, a1 = frames
    u, a = np.array([u0, u1]), np.array([a0, a1])
    V, M, Z8, Z88 = new_scratch()
    par = np.empty(N_PAR)
    stencil_params(par, p["B0"], p.get("B20", p["B0"]), p["B1"], p.get("B21", p["B1"]),
                   p["Cbar"], p["lbar"], p["kbar"], p["mbar"], p["ref_old"])

    def full(q, want_hess):
        g = np.empty(11)
        H = np.empty((11, 11))
        parts = np.zeros(3)
        mref = bend_twist_grad_hess_local(q, u, a, par, want_hess, g, H, V, M, Z8, Z88, parts)
        return parts[0] + parts[1], g, H, mref

    def energy(q):
        parts = np.zeros(3)
        mref = bend_twist_energy_local(q, u, a, par, V, parts)
        return parts[0] + parts[1], mref

    return full, energy


@pytest.mark.parametrize("seed", range(6))
def test_bend_twist_local_kernel(seed):
    """One stencil on its 11 unknowns: the energy-only and derivative kernels agree, and the
    gradient/Hessian pass the Taylor and finite-difference checks."""
    rng = np.random.default_rng(seed)
    q11, frames, p = _local_stencil(rng)
    full, energy = _local_fns(frames, p)
    E0, g0, H0, mref = full(q11, True)
    Ee, mref_e = energy(q11)
    assert E0 > 0 and abs(Ee - E0) <= 1e-13 * E0 and abs(mref_e - mref) <= 1e-14
    assert np.abs(H0 - H0.T).max() <= 1e-14 * np.abs(H0).max()

    def E(q):
        return energy(q)[0]

    def g(q):
        return full(q, False)[1]

    def H(q):
        return full(q, True)[2]

    v = rng.standard_normal(11)
    s1, s2, r1, r2 = taylor_slopes(E, g, H, q11, v)
    assert s1 > 1.8 and s2 > 1.8, (s1, s2, r1, r2)
    assert np.abs(fd_gradient(E, q11) - g0).max() <= 1e-6 * np.abs(g0).max()
    assert np.abs(fd_jacobian(g, q11) - H0).max() <= 1e-6 * np.abs(H0).max()


# ----------------------------------------------------------------------------- 6b. layout
def test_layout_helpers_agree_with_the_interleaved_layout():
    """pack_q/unpack_q against _unpack (the layout written out independently above); the
    views write through; the index helpers name the same places."""
    rng = np.random.default_rng(5)
    n = 6
    nodes, theta = rng.standard_normal((n + 1, 3)), rng.standard_normal(n)
    q = pack_q(nodes, theta)
    assert q.shape == (n_dofs(n),)
    x, th = _unpack(q, n)
    assert np.array_equal(x, nodes) and np.array_equal(th, theta)
    xv, thv = unpack_q(q)
    assert np.array_equal(xv, nodes) and np.array_equal(thv, theta)
    xv[2] = 7.0
    thv[4] = -3.0
    assert np.array_equal(q[node_slice(2)], [7.0, 7.0, 7.0]) and q[theta_dof(4)] == -3.0
    for i in range(n + 1):
        assert np.array_equal(q[node_dof(i) : node_dof(i) + 3], xv[i])
    for i in range(1, n):  # stencil: x_{i-1}, θ^{i-1}, x_i, θ^i, x_{i+1}
        s = q[stencil_start(i) : stencil_start(i) + STENCIL_SIZE]
        assert np.array_equal(s, np.r_[xv[i - 1], thv[i - 1], xv[i], thv[i], xv[i + 1]])
    with pytest.raises(ValueError, match="4N"):
        unpack_q(np.zeros(8))
    with pytest.raises(ValueError, match="shape"):
        pack_q(nodes[:-1], theta)


# ----------------------------------------------------------------------------- 7. band helpers
def _random_band(rng, n):
    ku = HALF_BANDWIDTH
    A = rng.standard_normal((n, n))
    A = A + A.T
    i, j = np.indices(A.shape)
    A[np.abs(i - j) > ku] = 0.0
    band = np.zeros((ku + 1, n))
    for c in range(n):
        for r in range(max(0, c - ku), c + 1):
            band[ku + r - c, c] = A[r, c]  # LAPACK upper storage, written out here
    return A, band


@pytest.mark.parametrize("n", [5, 11, 35])
def test_band_helpers_match_dense(n):
    rng = np.random.default_rng(n)
    A, band = _random_band(rng, n)
    assert np.array_equal(dense_from_band(band), A)
    ku = HALF_BANDWIDTH
    gen = band_upper_to_general(band, np.full((2 * ku + 1, n), np.nan))
    for r in range(n):
        for c in range(n):
            if abs(r - c) <= ku:
                assert gen[ku + r - c, c] == A[r, c]
    x = rng.standard_normal(n)
    assert np.abs(band_matvec(band, x, np.empty(n)) - A @ x).max() <= 1e-13 * np.abs(A).sum()
    for lo, hi in ((0, n), (3, n - 2), (min(7, n - 1), n)):
        assert np.array_equal(dense_from_band(reduce_band(band, lo, hi)), A[lo:hi, lo:hi])


# ----------------------------------------------------------------------------- 8. bad input
X6 = np.column_stack([np.zeros(6), np.zeros(6), np.arange(6.0)])
X6_COINCIDENT = X6.copy()
X6_COINCIDENT[3] = X6_COINCIDENT[2]


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(nodes=X6, B=[1, 1, np.nan, 1, 1], C=1.0), r"^B .*nan"),
        (dict(nodes=X6, B=1.0, C=[1, 1, -2.0, 1, 1]), r"^C .*-2\.0"),
        (dict(nodes=X6, B=1.0, C=1.0, EA=0.0), r"^EA .*0\.0"),
        (dict(nodes=X6, B=[1.0] * 4, C=1.0), r"^B .*\(5\).*\(4,\)"),
        (dict(nodes=X6, B=1.0, C=np.ones(6)), r"^C .*\(5\).*\(6,\)"),
        (dict(nodes=X6[:3], B=1.0, C=1.0), r"at least 3 edges, got 2"),
        (dict(nodes=X6_COINCIDENT, B=1.0, C=1.0), r"nodes 2 and 3 coincide"),
        (dict(nodes=X6, B=1.0, C=1.0, d1=np.ones((4, 3))), r"^d1 .*\(4, 3\)"),
        (dict(nodes=X6, B=1.0, C=1.0, rest="bogus"), r"rest .*'bogus'"),
    ],
)
def test_bad_rod_input_raises_value_error(kwargs, pattern):
    kw = dict(kwargs)
    with pytest.raises(ValueError, match=pattern):
        Rod.from_nodes(kw.pop("nodes"), kw.pop("B"), kw.pop("C"), **kw)


def test_bad_straight_rod_input():
    with pytest.raises(ValueError, match=r"n_edges .*2"):
        Rod.straight(1.0, 2, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"length .*-1"):
        Rod.straight(-1.0, 5, 1.0, 1.0)


def test_bad_boundary_input():
    with pytest.raises(ValueError, match=r"end condition .*'bogus'"):
        End("bogus")
    with pytest.raises(ValueError, match=r"rotation .*clamped end, got 'free'"):
        End("free", rotation=0.5)
    # the message names the offending load but not its value (see the report)
    with pytest.raises(ValueError, match=r"clamped end cannot carry a dead force"):
        End("clamp", force=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"^force .*nan"):
        End("free", force=(1.0, np.nan, 0.0))
    with pytest.raises(ValueError, match=r"clamp/clamp needs at least 4 edges, got 3"):
        Boundary.clamped().check(3)
    rod3 = Rod.straight(1.0, 3, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"at least 4 edges, got 3"):
        RodEnergy(rod3, Boundary.clamped())
    RodEnergy(rod3, Boundary(End("clamp"), End("free")))  # one clamp: 3 edges are enough


TERMS_PER_ENTRY = 5
"""Most stencils adding to one gradient or Hessian entry: a node is in 2 stretching and 3
bend–twist stencils, an angle in 2 bend–twist stencils."""


def _term_magnitudes(rod: Rod) -> tuple[np.ndarray, np.ndarray]:
    """Σ over the stencils that touch an entry of that stencil's magnitude, for each gradient
    entry (n,) and band entry (11, n).

    A stencil's magnitude is the largest entry of its local gradient (resp. Hessian): each
    local entry is a fastmath combination of intermediates of about that size, so its
    round-off is a few ε times it, whatever the entry's own value (cancellation).
    """
    n, q = rod.n_edges, rod.q
    sg = np.zeros(rod.n_dofs)
    sh = np.zeros((rod.n_dofs, rod.n_dofs))
    ge, He = np.empty(3), np.empty((3, 3))
    for j in range(n):
        o0, o1 = 4 * j, 4 * j + 4
        stretch_grad_hess_local(q[o1 : o1 + 3] - q[o0 : o0 + 3], rod.rest_lengths[j], rod.EA[j],
                                ge, He, True)
        idx = np.r_[o0 : o0 + 3, o1 : o1 + 3]
        sg[idx] += np.abs(ge).max()
        sh[np.ix_(idx, idx)] += np.abs(He).max()
    V, M, Z8, Z88 = new_scratch()
    par = np.empty(N_PAR)
    g11, H11 = np.empty(11), np.empty((11, 11))
    for i in range(1, n):
        s0 = 4 * i - 4
        B1, B2 = rod.bending_pair()
        stencil_params(par, B1[i - 1], B2[i - 1], B1[i], B2[i], 0.5 * (rod.C[i - 1] + rod.C[i]),
                       0.5 * (rod.rest_lengths[i - 1] + rod.rest_lengths[i]),
                       rod.rest_kappa[i - 1], rod.rest_twist[i - 1], rod.ref_twist[i - 1])
        bend_twist_grad_hess_local(q[s0 : s0 + 11], rod.ref_tangents[i - 1 : i + 1],
                                   rod.ref_directors[i - 1 : i + 1], par, True, g11, H11, V, M,
                                   Z8, Z88, np.zeros(3))
        sg[s0 : s0 + 11] += np.abs(g11).max()
        sh[s0 : s0 + 11, s0 : s0 + 11] += np.abs(H11).max()
    ku = HALF_BANDWIDTH
    band = np.zeros((ku + 1, rod.n_dofs))
    for d in range(ku + 1):
        band[ku - d, d:] = np.diagonal(sh, d)  # H[c - d, c]
    return sg, band


@pytest.mark.parametrize("n_edges", [4, 5, 6, 7, 50, 301])
@pytest.mark.parametrize("want", [0, 1, 2])
def test_parallel_assembly_equals_serial(make_random_rod, make_perturbed, n_edges, want):
    """The coloured parallel assembly adds the same stencil terms as the serial loop, in
    another order (colour by colour), and its local kernels may be compiled differently (other
    specializations, fastmath contraction and reassociation). Each entry is a sum of at most
    T = TERMS_PER_ENTRY terms, each carrying a few ε times its stencil's magnitude m_s;
    summing in another order adds (T − 1) ε Σ|t|. Hence |Δ| ≤ 4 T ε Σ_s m_s (ε: machine
    epsilon; :func:`_term_magnitudes`). A missing or doubled stencil changes entries by whole
    terms, ~10¹³ times more."""
    from derod.kernels.assemble import assemble, assemble_parallel

    rng = np.random.default_rng(n_edges)
    rod = make_perturbed(make_random_rod(rng, n_edges), rng, 0.2)
    args = (rod.q, rod.ref_tangents, rod.ref_directors, rod.ref_twist, rod.rest_lengths,
            *rod.bending_pair(), rod.C, rod.EA, rod.rest_kappa, rod.rest_twist, want)
    out = []
    for fn in (assemble, assemble_parallel):
        g = np.full(rod.n_dofs, np.nan)
        H = np.full((11, rod.n_dofs), np.nan)
        ref = np.zeros(n_edges - 1)
        parts = np.zeros(3)
        e = fn(*args, g, H, ref, parts)
        out.append((e, g, H, ref, parts))
    (e1, g1, H1, r1, p1), (e2, g2, H2, r2, p2) = out
    eps = np.finfo(float).eps
    tol = 4.0 * TERMS_PER_ENTRY * eps
    # energies: sums of N non-negative terms (so Σ|t| = the sum), in chunks
    assert abs(e1 - e2) <= 4.0 * n_edges * eps * abs(e1)
    assert np.all(np.abs(p2 - p1) <= 4.0 * n_edges * eps * np.abs(p1))
    # reference twists: one angle per vertex from an arctan2, no sum: a few ulp of π
    assert np.all(np.abs(r2 - r1) <= 8.0 * eps * np.pi)
    if want >= 1:
        sg, sh = _term_magnitudes(rod)
        assert np.all(np.abs(g2 - g1) <= tol * sg)
        if want >= 2:
            assert np.all(np.abs(H2 - H1) <= tol * sh)


# ----------------------------------------------------------------------------- 9. anisotropy, loads
def _anisotropic(rod: Rod, rng) -> Rod:
    """The rod with its own B2 per edge in [0.3, 3] (B stays B1)."""
    out = rod.copy()
    out.B2 = rng.uniform(0.3, 3.0, rod.n_edges)
    return out


def _line_load(rng):
    """A LineLoad with one constant and two s-dependent components (plain callables)."""
    a, b, c = rng.standard_normal(3)
    return LineLoad((a, lambda s: b * np.sin(s), lambda s: c * (1.0 + s * s)))


@SETTINGS
@given(seed=SEEDS, n_edges=N_EDGES, frac=FRAC, refreshed=st.booleans())
def test_anisotropic_energy_equals_formula(make_random_rod, make_perturbed, seed, n_edges, frac,
                                           refreshed):
    """With B1 ≠ B2 the assembled energy is Σ [B2 (ω_1 − ω̄_1)² + B1 (ω_2 − ω̄_2)²]/(4 l̄) + …
    (docs/physics.md §3; NumPy version in :func:`reference_energy`), and the distributed load
    adds −Σ w_i q(s_i)·x_i with the lumped node lengths w_i (written out here)."""
    rod, rng = _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, refreshed)
    rod = _anisotropic(rod, rng)
    load = _line_load(rng)
    q = rod.q
    ref = reference_energy(rod, q)
    ev = RodEnergy(rod, Boundary()).evaluate(q, 0)
    assert abs(ev.energy - ref) <= 1e-12 * ref
    # the load, free ends: w = half of each adjacent rest edge
    le = rod.rest_lengths
    w = np.concatenate([[0.0], le]) / 2 + np.concatenate([le, [0.0]]) / 2
    s = rod.s_start + np.concatenate([[0.0], np.cumsum(le)])
    qs = np.column_stack([np.full(s.size, load.per_length[0]), load.per_length[1](s),
                          load.per_length[2](s)])
    work = -float(np.sum(w[:, None] * qs * rod.nodes))
    ev = RodEnergy(rod, Boundary(load=load)).evaluate(q, 0)
    assert abs(ev.work - work) <= 1e-13 * np.abs(w[:, None] * qs * rod.nodes).sum()
    assert abs(ev.energy - (ref + work)) <= 1e-12 * (ref + abs(work))
    # a clamped end's outer node lies outside [0, L]: weight 0
    b = Boundary(End("clamp"), End("free"), load=load)
    assert b.load_weights(le)[0] == 0.0 and b.load_weights(le)[1] == w[1]


@SETTINGS
@given(seed=SEEDS, n_edges=N_EDGES, frac=FRAC, refreshed=st.booleans())
def test_anisotropic_loaded_derivatives_match_finite_differences(
    make_random_rod, make_perturbed, seed, n_edges, frac, refreshed
):
    """Anisotropic bending plus a distributed load: Taylor remainders of order 2 for g and H,
    and central differences (the load's gradient is −f, its Hessian zero)."""
    rod, rng = _rod_state(make_random_rod, make_perturbed, seed, n_edges, frac, refreshed)
    rod = _anisotropic(rod, rng)
    E, g, H = _energy_fns(rod, Boundary(load=_line_load(rng)))
    q = rod.q
    v = rng.standard_normal(q.size)
    s1, s2, r1, r2 = taylor_slopes(E, g, H, q, v)
    assert s1 > 1.8, (s1, r1)
    assert s2 > 1.8, (s2, r2)
    g0, H0 = g(q), H(q)
    assert np.abs(fd_gradient(E, q) - g0).max() <= 1e-6 * np.abs(g0).max()
    assert np.abs(fd_jacobian(g, q) - H0).max() <= 1e-6 * np.abs(H0).max()


@pytest.mark.parametrize("seed", range(6))
def test_bend_twist_local_kernel_anisotropic(seed):
    """One stencil with four different bending weights (B1, B2 of both edges): both kernels
    agree, the derivatives pass the Taylor and finite-difference checks."""
    rng = np.random.default_rng(100 + seed)
    q11, frames, p = _local_stencil(rng)
    p.update(B20=rng.uniform(0.3, 3), B21=rng.uniform(0.3, 3))
    full, energy = _local_fns(frames, p)
    E0, g0, H0, _ = full(q11, True)
    assert abs(energy(q11)[0] - E0) <= 1e-13 * E0
    assert np.abs(H0 - H0.T).max() <= 1e-14 * np.abs(H0).max()
    v = rng.standard_normal(11)
    s1, s2, r1, r2 = taylor_slopes(lambda q: energy(q)[0], lambda q: full(q, False)[1],
                                   lambda q: full(q, True)[2], q11, v)
    assert s1 > 1.8 and s2 > 1.8, (s1, s2, r1, r2)
    assert np.abs(fd_gradient(lambda q: energy(q)[0], q11) - g0).max() <= 1e-6 * np.abs(g0).max()
    assert (np.abs(fd_jacobian(lambda q: full(q, False)[1], q11) - H0).max()
            <= 1e-6 * np.abs(H0).max())


@pytest.mark.parametrize("seed", range(4))
def test_both_edge_frames_turned_to_the_vertex_read_the_same_curvature(make_random_rod,
                                                                        make_perturbed, seed):
    """At every vertex, edge i−1's frame turned by +ψ/2 and edge i's by −ψ/2 give the same
    material curvature (the vertex frame; docs/physics.md §3), at a perturbed state with
    unrefreshed frames and twists of order 1; the edge frames themselves differ by the twist
    ψ (they would not agree)."""
    from derod.kernels.strains import vertex_strains

    rng = np.random.default_rng(seed)
    rod = make_perturbed(make_random_rod(rng, 12), rng, 0.2)
    n = rod.n_edges
    kappa, twist, kb = np.empty((n - 1, 4)), np.empty(n - 1), np.empty((n - 1, 3))
    vertex_strains(rod.nodes, rod.theta, rod.ref_tangents, rod.ref_directors, rod.ref_twist,
                   kappa, twist, kb)
    assert np.abs(twist).max() > 0.1  # the frames do differ
    np.testing.assert_allclose(kappa[:, :2], kappa[:, 2:], atol=1e-12 * np.abs(kappa).max())
    # and the magnitude is that of κb (the turned frames are still orthonormal about t)
    np.testing.assert_allclose(np.hypot(kappa[:, 0], kappa[:, 1]), np.linalg.norm(kb, axis=1),
                               rtol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_anisotropic_energy_invariant_under_rigid_rotation_with_its_frame(
        make_random_rod, make_perturbed, seed):
    """Rotating the nodes and the stored frames of an anisotropic rod by R (and translating)
    leaves E unchanged and rotates the forces; turning every material frame about its tangent
    (θ → θ + π/2, the frame does not follow a rigid motion) changes it: the anisotropy is
    seen by the energy."""
    rng = np.random.default_rng(seed)
    rod = make_perturbed(make_random_rod(rng, 12, rest_strain=0.0), rng, 0.2)
    rod.rest_kappa[:] = 0.0
    rod.rest_twist[:] = 0.0
    rod = _anisotropic(rod, rng)
    rod.B2 = 4.0 * rod.B
    R = _random_rotation(rng)
    moved = rod.copy()
    moved.nodes = rod.nodes @ R.T + 10.0 * rng.standard_normal(3)
    moved.ref_tangents = rod.ref_tangents @ R.T
    moved.ref_directors = rod.ref_directors @ R.T
    ev0 = RodEnergy(rod, Boundary()).evaluate(rod.q, 1)
    E0, g0 = ev0.energy, ev0.grad.copy()
    ev1 = RodEnergy(moved, Boundary()).evaluate(moved.q, 1)
    assert abs(ev1.energy - E0) <= 1e-12 * E0
    gx0, gt0 = unpack_q(g0)
    gx1, gt1 = unpack_q(ev1.grad)
    assert np.abs(gx1 - gx0 @ R.T).max() <= 1e-10 * np.abs(g0).max()
    assert np.abs(gt1 - gt0).max() <= 1e-10 * np.abs(g0).max()
    turned = rod.copy()
    turned.theta = rod.theta + 0.5 * np.pi
    e_turned = RodEnergy(turned, Boundary()).evaluate(turned.q, 0).energy
    assert abs(e_turned - E0) > 1e-3 * E0
    iso = rod.copy()
    iso.B2 = None
    iso_turned = turned.copy()
    iso_turned.B2 = None
    e_iso = RodEnergy(iso, Boundary()).evaluate(iso.q, 0).energy
    assert abs(RodEnergy(iso_turned, Boundary()).evaluate(iso_turned.q, 0).energy - e_iso) <= (
        1e-12 * e_iso)


def test_bad_anisotropic_and_load_input():
    x = np.column_stack([np.zeros(5), np.zeros(5), np.arange(5.0)])
    with pytest.raises(ValueError, match=r"^B2 .*-1\.0"):
        Rod.from_nodes(x, 1.0, 1.0, B2=[1, 1, -1.0, 1])
    with pytest.raises(ValueError, match=r"3 components"):
        LineLoad((1.0, 2.0))
    with pytest.raises(ValueError, match=r"finite"):
        LineLoad((1.0, np.nan, 0.0))
    with pytest.raises(ValueError, match=r"per_length\[1\] is not finite"):
        LineLoad((0.0, lambda s: np.full_like(s, np.inf), 0.0)).values(np.arange(3.0))
    assert Boundary(load=(0.0, 0.0, 0.0)).load is None
