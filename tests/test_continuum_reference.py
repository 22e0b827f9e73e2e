"""Checks of the independent continuum reference (tests/continuum, numpy/scipy only): the
clamped Lancret helix's conjugate points from the Jacobi equations along the exact helix.

Each check can fail: classical closed forms (twisted straight rod), the equilibrium of the
closed form, the Jacobi equations as the derivative of the nonlinear Kirchhoff shooting map,
two formulations (lab and body frame), the integration tolerance, and the values quoted in
issue 24, which were obtained independently by someone else.
"""

from __future__ import annotations

import numpy as np
import pytest
from continuum.helix import LancretHelix, centerline
from continuum.jacobi import Shooting, conjugate_points, find_conjugate_points
from continuum.kirchhoff import rotation_vector_difference, shoot
from scipy.optimize import brentq

M3 = 0.05


def B_a(s):
    return 1.0 + 0.0 * s


def B_b(s):
    return 1.0 + 0.007 * s


def B_c(s):
    return 1.0 + 0.1 * np.sin(0.04 * s + 2.0)


def C_of(B):
    return lambda s: 0.9 * B(s)


def straight_roots(n: int) -> list[float]:
    """mu = M3 L / B of the clamped twisted straight rod: tan(mu/2) = mu/2, mu/2 in
    (k pi, k pi + pi/2), k = 1, 2, ... (written from the closed form)."""
    f = lambda x: np.sin(x) - x * np.cos(x)  # noqa: E731
    return [2.0 * brentq(f, k * np.pi + 1e-9, k * np.pi + np.pi / 2 - 1e-9, xtol=1e-15)
            for k in range(1, n + 1)]


@pytest.mark.parametrize("B, C, m3", [(1.0, 0.9, 1.0), (2.0, 1.3, 0.7)])
def test_straight_twisted_rod_conjugate_points_are_double(B, C, m3):
    mu = straight_roots(2)
    assert abs(mu[0] - 8.9868) < 1e-4
    pts = conjugate_points(B, C, m3, 0.0, L_max=mu[1] * B / m3 + 1.0, n=None)
    assert [m for _, m in pts] == [2, 2]
    for (L, _), muk in zip(pts, mu, strict=True):
        assert abs(m3 * L / B - muk) < 1e-8
    # the axial mode decouples: a finite EA changes nothing
    pe = conjugate_points(B, C, m3, 0.0, L_max=mu[0] * B / m3 + 1.0, n=None, EA=1600.0 * B)
    assert len(pe) == 1 and pe[0][1] == 2 and abs(pe[0][0] - pts[0][0]) < 1e-9


def test_nearly_straight_helix_with_finite_EA_splits_the_double_root():
    """kF(0) -> 0 at fixed EA: the helix's first two conjugate points tend to the straight
    rod's double one, the splitting shrinking with kF(0). (For the inextensible rod this
    limit is singular: one of the pair is lifted by the inextensibility constraint.)"""
    mu1 = straight_roots(1)[0]
    gaps = []
    for k0 in (1e-3, 1e-4):
        pts = conjugate_points(1.0, 0.9, 1.0, k0, L_max=12.0, n=2, EA=1600.0)
        assert all(m == 1 for _, m in pts)
        assert abs(pts[0][0] - mu1) < 10 * k0 and abs(pts[1][0] - mu1) < 200 * k0
        gaps.append(pts[1][0] - pts[0][0])
    assert gaps[1] < gaps[0] / 20


def test_closed_form_is_a_free_standing_equilibrium():
    """m = R D (K - K°) along the Frenet–Serret centerline is constant (F = 0) for
    arclength-dependent B, C and intrinsic curvature; with the straight rod's m3 in place of
    the free-standing relation m3 kF = Kc tauF it is not."""
    L = 60.0
    for helix in (LancretHelix(B_b, C_of(B_b), M3, 0.24),
                  LancretHelix(B_c, lambda s: 0.8 + 0.05 * np.cos(0.1 * s), M3, 0.22, K0=0.1),
                  LancretHelix(B_a, C_of(B_a), M3, 0.24, K0=0.12)):
        curve = centerline(helix, L)
        ms = []
        for s in np.linspace(0.0, L, 41):
            _, _, _, _, xi, R = curve(s)
            ms.append(R @ helix.body_moment(s, xi))
        ms = np.array(ms)
        assert np.abs(ms - ms[0]).max() < 1e-9 * np.linalg.norm(ms[0])
        if helix.K0 > 0:
            m_wrong = []
            for s in np.linspace(0.0, L, 41):
                _, _, _, _, xi, R = curve(s)
                k = helix.body_moment(s, xi)
                k[2] = helix.M3  # the torsional moment of the intrinsically straight rod
                m_wrong.append(R @ k)
            m_wrong = np.array(m_wrong)
            assert np.abs(m_wrong - m_wrong[0]).max() > 1e-3 * np.linalg.norm(m_wrong[0])
    # (a): circular helix of radius r0 about e_z, moment (M3 / cos alpha) e_z
    helix = LancretHelix(B_a, C_of(B_a), M3, 0.24)
    assert abs(helix.r0 - 3.99334) < 1e-5
    curve = centerline(helix, L)
    for s in np.linspace(0.0, L, 13):
        x, _, _, _, xi, R = curve(s)
        assert abs(np.hypot(x[0], x[1]) - helix.r0) < 1e-9
        m = R @ helix.body_moment(s, xi)
        assert np.allclose(m, [0.0, 0.0, np.hypot(M3, 0.24)], atol=1e-12)
    assert abs(LancretHelix(B_c, C_of(B_c), M3, 0.22).r0 - 4.35638) < 1e-5


@pytest.mark.parametrize("EA", [None, lambda s: 1600.0 * B_b(s)])
def test_jacobi_fields_are_the_derivative_of_the_kirchhoff_shooting_map(EA):
    """Central differences of the nonlinear Kirchhoff IVP (moment m(0) + e dm, force e dF)
    against the lab-frame Jacobi fields: psi(L), dx(L)."""
    helix = LancretHelix(B_b, C_of(B_b), M3, 0.24, K0=0.07)
    L = 23.0
    sh = Shooting(helix, L, EA=EA, frame="lab")
    Y = sh.sol(L)[10:].reshape(12, 6)
    R0, _ = shoot(helix, L, np.zeros(3), np.zeros(3), EA=EA)
    assert np.abs(sh.sol(L)[:9].reshape(3, 3) - R0).max() < 1e-10  # same base frame
    rng = np.random.default_rng(3)
    for _ in range(2):
        c = rng.standard_normal(6)
        dm, dF = c[:3], c[3:] / sh.ell
        lin = Y @ c
        eps = 1e-5
        Rp, xp = shoot(helix, L, eps * dm, eps * dF, EA=EA)
        Rm, xm = shoot(helix, L, -eps * dm, -eps * dF, EA=EA)
        psi = (rotation_vector_difference(Rp, R0) - rotation_vector_difference(Rm, R0)) / (2 * eps)
        dx = (xp - xm) / (2 * eps)
        assert np.linalg.norm(psi - lin[0:3]) < 1e-7 * np.linalg.norm(lin[0:3])
        assert np.linalg.norm(dx - lin[3:6]) < 1e-7 * np.linalg.norm(lin[3:6])


def test_lab_and_body_frame_formulations_agree():
    kw = dict(K0=0.3 * 0.22 * B_c(0.0), L_max=70.0, n=None, EA=lambda s: 1600.0 * B_c(s))
    body = conjugate_points(B_c, lambda s: 0.8 * B_c(s) + 0.05, M3, 0.22, frame="body", **kw)
    lab = conjugate_points(B_c, lambda s: 0.8 * B_c(s) + 0.05, M3, 0.22, frame="lab", **kw)
    assert len(body) == len(lab) >= 2
    for (lb, mb), (ll, ml) in zip(body, lab, strict=True):
        assert mb == ml and abs(lb - ll) < 1e-8


def test_conjugate_points_do_not_depend_on_the_integration_tolerance():
    loose = conjugate_points(B_b, C_of(B_b), M3, 0.24, L_max=90.0, n=None, rtol=1e-9,
                             atol=1e-11)
    tight = conjugate_points(B_b, C_of(B_b), M3, 0.24, L_max=90.0, n=None, rtol=1e-12,
                             atol=1e-14)
    assert len(loose) == len(tight) == 4
    for (a, _), (b, _) in zip(loose, tight, strict=True):
        assert abs(a - b) < 1e-8
    # the dense output is no interpolation artefact: a fresh integration ending at the root
    sh = Shooting(LancretHelix(B_b, C_of(B_b), M3, 0.24), 90.0)
    for p in find_conjugate_points(sh):
        sv = np.linalg.svd(sh.matrix_direct(p.L), compute_uv=False)
        assert sv[-1] / sv[0] < 1e-9 and sv[-2] / sv[0] > 1e-2


def test_a_close_pair_in_one_scan_cell_is_found():
    """(a) with K0 = 0.5 kF(0)B(0) has conjugate points 0.83 apart near 60.25 and 61.08; a
    scan step of 2.5 puts both in one cell (det has no sign change across it)."""
    sh = Shooting(LancretHelix(B_a, C_of(B_a), M3, 0.24, K0=0.12), 70.0)
    fine = find_conjugate_points(sh)
    coarse = find_conjugate_points(sh, step=2.5)
    grid = np.linspace(sh.ell / 4, 70.0, int(np.ceil((70.0 - sh.ell / 4) / 2.5)) + 1)
    assert np.searchsorted(grid, fine[-2].L) == np.searchsorted(grid, fine[-1].L)
    assert len(coarse) == len(fine) == 2
    for p, q in zip(coarse, fine, strict=True):
        assert abs(p.L - q.L) < 1e-9 and p.multiplicity == q.multiplicity == 1


def test_finite_EA_shift_is_first_order_in_1_over_EA():
    base = conjugate_points(B_a, C_of(B_a), M3, 0.24, L_max=30.0, n=1)[0][0]
    d1 = conjugate_points(B_a, C_of(B_a), M3, 0.24, L_max=30.0, n=1, EA=1600.0)[0][0] - base
    d2 = conjugate_points(B_a, C_of(B_a), M3, 0.24, L_max=30.0, n=1, EA=3200.0)[0][0] - base
    assert d1 < 0 and abs(d1 / d2 - 2.0) < 0.01


# issue 24's continuum values (independent Jacobi-field computation by someone else), with
# the absolute tolerance of half a unit of the last digit quoted
ISSUE = [
    ("(a) first", B_a, 0.24, 0.0, 0, 27.9730, 5e-5),
    ("(a) second", B_a, 0.24, 0.0, 1, 39.907, 5e-4),
    ("(a) fourth", B_a, 0.24, 0.0, 3, 68.037, 5e-4),
    ("(b) first", B_b, 0.24, 0.0, 0, 30.8921, 5e-5),
    ("(c) first", B_c, 0.22, 0.0, 0, 29.3363, 5e-5),
    ("B = 1 + 0.0125 s first", lambda s: 1.0 + 0.0125 * s, 0.24, 0.0, 0, 33.4596, 5e-5),
    ("(a) K0 = 0.5 kF(0)B(0) first", B_a, 0.24, 0.12, 0, 60.251, 5e-4),
]


@pytest.mark.parametrize("name, B, k0, K0, k, expected, tol", ISSUE, ids=[c[0] for c in ISSUE])
def test_issue_24_continuum_values(name, B, k0, K0, k, expected, tol):
    pts = conjugate_points(B, C_of(B), M3, k0, K0=K0, L_max=expected + 2.0, n=None)
    L, mult = pts[k]
    assert abs(L - expected) < tol, (name, L)
    assert mult == 1
