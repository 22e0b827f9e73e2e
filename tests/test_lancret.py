"""Tests of the closed-form Lancret helix (derod.model.lancret) against formulas and the paper.

Reference values are computed here from the paper's formulas (Eqs. X0, lambda, kf_1, tf_1,
xilinha, lincons) or are the paper's/brief's published numbers; strains and moments are
recomputed from the returned frames by finite differences, independently of the closed form.
"""

from __future__ import annotations

import numpy as np
import pytest

from derod.errors import DerodError
from derod.model.lancret import LancretHelix, straight_rod_M3

L = 130.0
M3 = 0.05
GAMMA = 0.9  # C/B
EZ = np.array([0.0, 0.0, 1.0])
FD_H = 1e-4  # finite-difference step (length)


def B_a(s):
    return np.ones_like(s)


def B_b(s):
    return 1.0 + 0.007 * s


def B_c(s):
    return 1.0 + 0.1 * np.sin(0.04 * s + 2.0)


CASES = {"a": (B_a, 0.24, 3.99334), "b": (B_b, 0.24, 3.99334), "c": (B_c, 0.22, 4.35638)}


def _helix(case: str, **kw) -> LancretHelix:
    B, k0, _ = CASES[case]
    return LancretHelix(B, lambda s: GAMMA * B(s), M3, k0, L, **kw)


@pytest.fixture(scope="module")
def helices() -> dict[str, LancretHelix]:
    return {c: _helix(c) for c in CASES}


def _rowdot(u, v):
    return np.einsum("ij,ij->i", u, v)


def _fd_strains(frame, s):
    """(k1, k2, k3) = (d2'.d3, d3'.d1, d1'.d2) by central differences of frame(s)."""
    d1, d2, d3 = frame(s)
    p1, p2, p3 = frame(s + FD_H)
    m1, m2, m3 = frame(s - FD_H)
    dd = [(p - m) / (2 * FD_H) for p, m in ((p1, m1), (p2, m2), (p3, m3))]
    return _rowdot(dd[1], d3), _rowdot(dd[2], d1), _rowdot(dd[0], d2)


def _moment_from_frames(h: LancretHelix, B, C, s, rest: bool):
    """M = B (k1-k1°) d1 + B (k2-k2°) d2 + C (k3-k3°) d3 (Eq. lincons), strains from frames."""
    k = _fd_strains(h.material_frame, s)
    k0 = _fd_strains(h.rest_material_frame, s) if rest else (0.0, 0.0, 0.0)
    d1, d2, d3 = h.material_frame(s)
    Bs, Cs = B(s), C(s)
    return (
        (Bs * (k[0] - k0[0]))[:, None] * d1
        + (Bs * (k[1] - k0[1]))[:, None] * d2
        + (Cs * (k[2] - k0[2]))[:, None] * d3
    )


# -- initial position (Eq. X0) -----------------------------------------------------------------
@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_r0_paper_values(helices, case):
    B, k0, r0_ref = CASES[case]
    h = helices[case]
    B0 = float(B(np.array([0.0]))[0])
    r0_formula = k0 * B0**2 / (M3**2 + k0**2 * B0**2)
    assert h.r0 == pytest.approx(r0_formula, rel=1e-14)
    assert abs(h.r0 - r0_ref) < 5e-6  # brief's 5-decimal values (paper: ~4, ~4.36)
    np.testing.assert_allclose(h.centerline(0.0)[0], [r0_ref, 0.0, 0.0], atol=5e-6)
    np.testing.assert_allclose(h.centerline(0.0)[0], [h.r0, 0.0, 0.0], atol=1e-15)


# -- circular helix (case a, Eq. lambda) ----------------------------------------------------------
def test_case_a_is_the_exact_circular_helix(helices):
    h = helices["a"]
    kap, tau = 0.24, M3 / 1.0
    lam2 = kap**2 + tau**2
    R, c = kap / lam2, tau / lam2  # radius, pitch / 2 pi
    w = np.sqrt(lam2)
    s = np.linspace(0.0, L, 1301)
    exact = np.stack([R * np.cos(w * s), R * np.sin(w * s), c * w * s], axis=1)
    np.testing.assert_allclose(h.centerline(s), exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h.radius(s), R, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h.pitch(s), 2 * np.pi * c, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h.g_lambda(s), 0.0, rtol=0, atol=1e-8)
    np.testing.assert_allclose(h.kF(s), kap, rtol=1e-14)
    np.testing.assert_allclose(h.tauF(s), tau, rtol=1e-14)


def test_case_a_number_of_turns(helices):
    h = helices["a"]
    s = np.linspace(0.0, L, 20001)
    R, P = h.radius(s[:1])[0], h.pitch(s[:1])[0]
    turns_rp = L / (2 * np.pi * np.hypot(R, P / (2 * np.pi)))
    x = h.centerline(s)
    turns_angle = np.unwrap(np.arctan2(x[:, 1], x[:, 0]))[-1] / (2 * np.pi)
    print(f"case a turns: {turns_rp:.4f} (R, P) / {turns_angle:.4f} (angle)  [paper: 5.07]")
    assert round(turns_rp, 2) == 5.07
    assert round(turns_angle, 2) == 5.07


def test_left_handed_circular_helix():
    """M3 < 0: the mirror image y -> -y of the right-handed helix, same axis and pitch."""
    h = LancretHelix(1.0, 0.9, -M3, 0.24, L, extend=0.3)
    kap, tau = 0.24, M3
    lam2 = kap**2 + tau**2
    R, c, w = kap / lam2, tau / lam2, np.sqrt(lam2)
    s = np.linspace(0.0, L, 301)
    exact = np.stack([R * np.cos(w * s), -R * np.sin(w * s), c * w * s], axis=1)
    np.testing.assert_allclose(h.centerline(s), exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h.pitch(s[:50]), 2 * np.pi * c, rtol=0, atol=1e-9)
    np.testing.assert_allclose(h.axis, EZ, atol=1e-15)
    np.testing.assert_allclose(h.tauF(s), -tau, rtol=1e-14)


# -- frames and strains ----------------------------------------------------------------------
@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_frames_and_strains(helices, case):
    B, k0, _ = CASES[case]
    h = helices[case]
    s = np.linspace(0.01, L - 0.01, 401)
    t, n, b = h.frenet(s)
    eye = np.eye(3)
    for F in (h.frenet(s), h.material_frame(s)):
        G = np.einsum("mia,mja->mij", np.stack(F, 1), np.stack(F, 1))
        assert np.abs(G - eye).max() < 1e-10
    np.testing.assert_allclose(np.cross(n, b), t, atol=1e-10)
    d1, d2, d3 = h.material_frame(s)
    np.testing.assert_allclose(np.cross(d1, d2), d3, atol=1e-10)
    np.testing.assert_allclose(d3, t, atol=0)
    # Curvature and torsion of the centerline itself (central differences of x).
    x = h.centerline
    x1 = (x(s + FD_H) - x(s - FD_H)) / (2 * FD_H)
    x2 = (x(s + FD_H) - 2 * x(s) + x(s - FD_H)) / FD_H**2
    np.testing.assert_allclose(x1, t, atol=1e-8)
    B0 = float(B(np.array([0.0]))[0])
    kF_ref = k0 * B0 / B(s)  # Eq. kf_1 with beta = kF(0) B(0) / M3
    np.testing.assert_allclose(np.linalg.norm(x2, axis=1), kF_ref, atol=1e-6)
    np.testing.assert_allclose(h.kF(s), kF_ref, rtol=1e-13)
    np.testing.assert_allclose(h.tauF(s), M3 / B(s), rtol=1e-13)
    tp = (h.frenet(s + FD_H)[2] - h.frenet(s - FD_H)[2]) / (2 * FD_H)  # b' = -tauF n
    np.testing.assert_allclose(-_rowdot(tp, n), M3 / B(s), atol=1e-7)
    # Material strains: k1 = kF sin xi, k2 = kF cos xi, k3 = M3 / C (Eqs. hel_k1-3, k3).
    k1, k2, k3 = _fd_strains(h.material_frame, s)
    C = GAMMA * B(s)
    np.testing.assert_allclose(k3, M3 / C, atol=1e-7)
    np.testing.assert_allclose(h.k3(s), M3 / C, rtol=1e-13)
    xi = h.xi(s)
    np.testing.assert_allclose(k1, kF_ref * np.sin(xi), atol=1e-7)
    np.testing.assert_allclose(k2, kF_ref * np.cos(xi), atol=1e-7)
    np.testing.assert_allclose(h.xi_prime(s), M3 * (B(s) - C) / (B(s) * C), rtol=1e-12)
    assert h.xi(0.0) == 0.0


@pytest.mark.parametrize("case", ["b", "c"])
def test_axis_is_constant_and_ez(helices, case):
    B, k0, _ = CASES[case]
    h = helices[case]
    B0 = float(B(np.array([0.0]))[0])
    alpha = np.arctan(k0 * B0 / M3)  # Eqs. beta, beta2
    assert h.alpha == pytest.approx(alpha, rel=1e-14)
    s = np.linspace(0.0, L, 521)
    t, _, b = h.frenet(s)
    a = np.cos(alpha) * t + np.sin(alpha) * b  # Eq. v_a
    np.testing.assert_allclose(a, np.broadcast_to(EZ, a.shape), rtol=0, atol=1e-9)
    np.testing.assert_allclose(h.axis, EZ, atol=1e-15)
    np.testing.assert_allclose(t[:, 2], np.cos(alpha), atol=1e-9)  # constant slope
    R = h.radius(s)
    assert np.ptp(R) > 0.1  # not a circular helix (paper Eq. Blinha)


@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_moment_constant_free_standing(helices, case):
    """M from Eq. lincons with finite-difference strains is constant (M' = 0 = F x d3: F = 0)
    and equals (M3 / cos alpha) e_z."""
    B, k0, _ = CASES[case]
    h = helices[case]
    s = np.linspace(0.01, L - 0.01, 201)
    M = _moment_from_frames(h, B, lambda s: GAMMA * B(s), s, rest=False)
    B0 = float(B(np.array([0.0]))[0])
    expected = M3 * np.hypot(1.0, k0 * B0 / M3) * EZ  # M3 / cos(alpha), tan(alpha) = beta
    np.testing.assert_allclose(M, np.broadcast_to(expected, M.shape), atol=1e-7)
    np.testing.assert_allclose(h.moment, expected, rtol=1e-13, atol=1e-15)


# -- Eq. Glamb: the paper's Fig. 3 numbers ------------------------------------------------------
@pytest.mark.parametrize(("case", "bound"), [("b", 0.006), ("c", 0.008)])
def test_g_lambda_paper_bounds(helices, case, bound):
    """max |g_lambda| over s on the rod where the pitch is defined, both with the turn allowed
    to end on the analytic continuation past L (extend=1: every s in [0, L]) and without
    continuation (extend=0: only turns ending by s = L)."""
    s = np.linspace(0.0, L, 2601)
    g_cont = helices[case].g_lambda(s)
    assert np.all(np.isfinite(g_cont))
    h0 = _helix(case, extend=0.0)
    g_rod = h0.g_lambda(s)
    ok = np.isfinite(g_rod)
    assert 0.5 * L < s[ok].max() < L  # undefined for the last turn
    np.testing.assert_allclose(g_rod[ok], g_cont[ok], atol=1e-12)
    m_cont, m_rod = np.max(np.abs(g_cont)), np.max(np.abs(g_rod[ok]))
    print(
        f"case {case}: max|g_lambda| = {m_cont:.6f} (with continuation), "
        f"{m_rod:.6f} (turns on the rod)  [paper: < {bound}]"
    )
    assert m_cont < bound and m_rod < bound
    assert m_rod > 1e-3  # nonzero: not a circular helix
    assert np.any(g_rod[ok] > 0) and np.any(g_rod[ok] < 0)  # oscillates about zero


def test_pitch_turn_geometry(helices):
    """The turn that starts at s ends where the projection has swept exactly 2 pi."""
    h = helices["c"]
    s = np.array([0.0, 13.7, 60.0, 129.0])
    se = h.turn_end(s)
    x0, x1 = h.centerline(s), h.centerline(se)
    ang = np.arctan2(x1[:, 1], x1[:, 0]) - np.arctan2(x0[:, 1], x0[:, 0])
    np.testing.assert_allclose(np.cos(ang), 1.0, atol=1e-12)
    assert np.all(se > s + 10.0)
    np.testing.assert_allclose(h.pitch(s), x1[:, 2] - x0[:, 2], atol=1e-12)
    assert np.isnan(h.pitch(np.array([2 * L - 1.0]))[0])  # turn ends past L (1 + extend)


# -- intrinsic curvature (Sec. VII) ----------------------------------------------------------
def _intrinsic(K0_frac: float, **kw) -> LancretHelix:
    return LancretHelix(B_b, lambda s: GAMMA * B_b(s), M3, 0.24, L, K0=K0_frac * 0.24, **kw)


def test_intrinsic_unstressed():
    h = _intrinsic(1.0, extend=0.0)
    s = np.linspace(0.01, L - 0.01, 201)
    assert h.m3 == 0.0 and h.K == 0.0
    np.testing.assert_allclose(h.moment, 0.0, atol=0)
    np.testing.assert_allclose(h.rest_kF(s), h.kF(s), rtol=1e-14)
    np.testing.assert_allclose(h.rest_tauF(s), h.tauF(s), rtol=1e-14)
    np.testing.assert_allclose(h.rest_centerline(s), h.centerline(s), atol=1e-9)
    k = _fd_strains(h.material_frame, s)
    k0 = h.rest_strains(s)
    for a, b in zip(k, k0, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-7)
    M = _moment_from_frames(h, B_b, lambda s: GAMMA * B_b(s), s, rest=True)
    np.testing.assert_allclose(M, 0.0, atol=1e-7)


def test_intrinsic_K0_zero_is_the_straight_rod(helices):
    h0 = _intrinsic(0.0)
    h = helices["b"]
    s = np.linspace(0.0, L, 301)
    C = GAMMA * B_b(s)
    assert h0.m3 == M3 and h0.K == pytest.approx(0.24 * 1.0, rel=1e-15)
    np.testing.assert_array_equal(h0.centerline(s), h.centerline(s))
    np.testing.assert_array_equal(h0.xi(s), h.xi(s))
    np.testing.assert_allclose(h0.k3(s), M3 / C, rtol=1e-14)
    np.testing.assert_allclose(h0.xi_prime(s), M3 * (B_b(s) - C) / (B_b(s) * C), rtol=1e-12)
    np.testing.assert_allclose(h0.T0(s), M3 * (1.0 - B_b(s) / C), rtol=1e-12)
    np.testing.assert_allclose(h0.rest_kF(s), 0.0, atol=0)
    for a in h0.rest_strains(s):
        np.testing.assert_allclose(a, 0.0, atol=0)
    # the rest shape is the straight line from x(0) along t(0), its frame twist free
    x0, t0 = h0.centerline(0.0)[0], h0.frenet(0.0)[0][0]
    np.testing.assert_allclose(h0.rest_centerline(s), x0 + s[:, None] * t0, atol=1e-9)
    d1 = h0.rest_material_frame(s)[0]
    np.testing.assert_allclose(d1, np.broadcast_to(d1[0], d1.shape), atol=1e-9)
    np.testing.assert_allclose(h0.moment, h.moment, rtol=1e-15)


@pytest.mark.parametrize("frac", [0.3, 0.75])
def test_intrinsic_free_standing(frac):
    h = _intrinsic(frac, extend=0.0)
    s = np.linspace(0.01, L - 0.01, 201)
    Bs = B_b(s)
    K0 = frac * 0.24
    # the relation m3 (K + K0) = K (T + T0) and the deformed shape
    np.testing.assert_allclose(h.m3 * (h.K + h.K0), h.K * (h.T(s) + h.T0(s)), rtol=1e-13)
    np.testing.assert_allclose(h.T(s) + h.T0(s), M3, rtol=1e-13)
    np.testing.assert_allclose(h.rest_kF(s), K0 / Bs, rtol=1e-13)
    np.testing.assert_allclose(h.k3(s), h.m3 / (GAMMA * Bs), rtol=1e-13)
    # rest curve: curvature K0/B (finite differences), twist-free rest material frame
    x = h.rest_centerline
    x2 = (x(s + FD_H) - 2 * x(s) + x(s - FD_H)) / FD_H**2
    np.testing.assert_allclose(np.linalg.norm(x2, axis=1), K0 / Bs, atol=1e-6)
    r1, r2, r3 = _fd_strains(h.rest_material_frame, s)
    np.testing.assert_allclose(r3, 0.0, atol=1e-7)  # d1°'.d2° = 0
    k10, k20, k30 = h.rest_strains(s)
    np.testing.assert_allclose(r1, k10, atol=1e-7)
    np.testing.assert_allclose(r2, k20, atol=1e-7)
    assert np.all(k30 == 0.0)
    # M (Eq. lincons) from the deformed and rest frames: constant, F = 0, = (m3/cos a) e_z
    M = _moment_from_frames(h, B_b, lambda s: GAMMA * B_b(s), s, rest=True)
    tan_a = 0.24 / M3
    m3_ref = M3 * (0.24 - K0) / 0.24
    expected = m3_ref * np.hypot(1.0, tan_a) * EZ
    np.testing.assert_allclose(M, np.broadcast_to(expected, M.shape), atol=1e-7)
    np.testing.assert_allclose(h.moment, expected, rtol=1e-13)
    assert np.linalg.norm(expected) > 0.1 * M3


# -- input validation -------------------------------------------------------------------------
def _bad(**kw):
    args = dict(bending=B_b, twisting=lambda s: GAMMA * B_b(s), M3=M3, kappa0=0.24, length=L)
    args.update(kw)
    return args


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        (dict(kappa0=-1.0), "kappa0"),
        (dict(kappa0=np.inf), "kappa0"),
        (dict(length=0.0), "length"),
        (dict(length=np.nan), "length"),
        (dict(M3=np.nan), "M3"),
        (dict(M3=0.0), "M3"),
        (dict(K0=-0.01), "K0"),
        (dict(K0=0.25), "K0"),
        (dict(bending=lambda s: 1.0 - 0.01 * s), "bending"),
        (dict(bending=np.array([1.0, np.nan, 1.0])), "bending"),
        (dict(bending=np.ones((2, 2))), "bending"),
        (dict(twisting=-0.9), "twisting"),
        (dict(twisting=lambda s: np.ones(3)), "twisting"),
        (dict(twisting=0.9, K0=0.1), "B/C"),
        (dict(extend=-1.0), "extend"),
        (dict(rtol=0.0), "rtol"),
    ],
)
def test_bad_input(kw, name):
    with pytest.raises(ValueError, match=name) as exc:
        LancretHelix(**_bad(**kw))
    bad = next(iter(kw.values()))
    if np.ndim(bad) == 0 and not callable(bad) and name != "B/C":
        assert repr(float(bad)) in str(exc.value)  # shows the bad value


def test_s_out_of_range(helices):
    with pytest.raises(ValueError, match="s must"):
        helices["a"].centerline(np.array([-1.0, 3.0]))
    with pytest.raises(ValueError, match="s must"):
        helices["a"].kF(2.5 * L)


# -- per-edge arrays ----------------------------------------------------------------------
def test_per_edge_arrays_match_callable(helices):
    N = 2000
    mid = (np.arange(N) + 0.5) * L / N
    ha = LancretHelix(B_b(mid), GAMMA * B_b(mid), M3, 0.24, L, extend=0.0)
    h = helices["b"]
    assert abs(ha.r0 - h.r0) < 1e-5
    s = np.linspace(0.0, L, 1001)
    np.testing.assert_allclose(ha.centerline(s), h.centerline(s), rtol=0, atol=1e-5)
    np.testing.assert_allclose(ha.bending(mid), B_b(mid), rtol=1e-14)
    # piecewise linear between midpoints: a kinked profile is reproduced at the kinks
    v = np.array([1.0, 2.0, 1.0, 1.5])
    hk = LancretHelix(v, GAMMA * v, M3, 0.1, 4.0, extend=0.5)
    np.testing.assert_allclose(hk.bending([0.5, 1.0, 1.5, 2.5, 3.5]), [1.0, 1.5, 2.0, 1.0, 1.5])
    np.testing.assert_allclose(hk.bending([0.0, 4.0, 5.0]), [0.5, 1.75, 1.75])


# -- straight rod -----------------------------------------------------------------------------
def test_straight_rod():
    C = lambda s: GAMMA * B_b(s)  # noqa: E731
    phi = 2.0
    M3s = straight_rod_M3(C, L, phi)
    integral = np.log(B_b(L)) / (GAMMA * 0.007)  # int_0^L ds / (0.9 (1 + 0.007 s))
    assert M3s == pytest.approx(phi / integral, rel=1e-12)
    h = LancretHelix(B_b, C, M3s, 0.0, L)
    s = np.linspace(0.0, L, 301)
    assert h.r0 == 0.0 and h.alpha == 0.0
    np.testing.assert_array_equal(h.kF(s), 0.0)
    np.testing.assert_allclose(h.centerline(s), np.stack([0 * s, 0 * s, s], 1), atol=1e-12)
    np.testing.assert_array_equal(h.radius(s), 0.0)
    assert np.all(np.isnan(h.pitch(s))) and np.all(np.isnan(h.g_lambda(s)))
    np.testing.assert_allclose(h.moment, M3s * EZ, rtol=1e-15)
    # the material frame turns by the end rotation phi about the axis
    d1 = h.material_frame(np.array([0.0, L]))[0]
    angle = np.arctan2(np.cross(d1[0], d1[1]) @ EZ, d1[0] @ d1[1])
    assert angle == pytest.approx(phi, abs=1e-10)
    # no twist at all
    h0 = LancretHelix(B_b, C, 0.0, 0.0, L)
    np.testing.assert_allclose(h0.material_frame(s)[0], [[-1.0, 0.0, 0.0]] * s.size, atol=1e-15)


def test_straight_rod_M3_arrays_and_constants():
    assert straight_rod_M3(0.9, 10.0, 1.5) == pytest.approx(0.9 * 1.5 / 10.0, rel=1e-15)
    assert straight_rod_M3(np.full(7, 0.9), 10.0, 1.5) == pytest.approx(0.135, rel=1e-14)
    v = 1.0 + 0.5 * np.sin(np.arange(9.0))
    h = LancretHelix(1.0, v, 1.0, 0.0, 9.0, extend=0.0)
    ref = 2.0 / np.trapezoid(1.0 / h.twisting(np.linspace(0, 9.0, 200001)), dx=9.0 / 200000)
    assert straight_rod_M3(v, 9.0, 2.0) == pytest.approx(ref, rel=1e-9)
    with pytest.raises(ValueError, match="length"):
        straight_rod_M3(0.9, -1.0, 1.0)
    with pytest.raises(ValueError, match="twisting"):
        straight_rod_M3(lambda s: s - 1.0, 10.0, 1.0)


@pytest.mark.parametrize("value", [
    "1 + 0.1*sin(0.04*s + 2)", "exp(-s/L) + 0.5", 1.3, [1.0, 1.2, 0.9, 1.1],
    lambda s: 1.0 + 0.01 * np.asarray(s) ** 2])
def test_the_scalar_stiffness_path_of_the_ode_is_the_vectorized_value_exactly(value):
    """The closed form's right-hand side reads B(s) and C(s) through ``scalar`` (a scene
    expression skips the per-call array checks); it is the same number as the array path."""
    from derod.model.lancret import _Stiffness
    from derod.scene.expressions import parse_expression

    length = 40.0
    if isinstance(value, str):
        value = parse_expression(value).bind(length)
    stiff = _Stiffness(value, "bending", length)
    s = np.linspace(0.0, length, 97)
    vec = stiff(s)
    assert [stiff.scalar(float(x)) for x in s] == vec.tolist()


# -- the quadratures against an independent integration of the Frenet–Serret equations -------
def _reference(B, C, M3_, k0, K0, span, s, rest=False, breaks=()):
    """The state (t, n, b, x, xi) (13, m), or the rest curve's (t°, n°, b°, x°) (12, m), by
    DOP853 at rtol 1e-13 of the Frenet–Serret equations written here from the paper (Sec. IV,
    VII), from its initial frame: kF = kF(0)B(0)/B, tauF = M3/B, xi' = m3/C - M3/B, and the
    rest curve k°F = K0/B, tau°F = M3/B - m3/C. ``s`` may lie below 0 (integrated backwards).
    ``breaks``: kinks of B, C in (0, span) where the integration restarts (s >= 0 only)."""
    from scipy.integrate import solve_ivp

    B0 = float(B(np.array([0.0]))[0])
    kb0 = k0 * B0
    m3 = M3_ * (kb0 - K0) / kb0
    al = np.arctan(kb0 / M3_)
    ca, sa = np.cos(al), np.sin(al)
    r0 = kb0 * B0 / (M3_**2 + kb0**2)

    def rhs(u, y):
        bs = float(B(np.array([u]))[0])
        cs = float(C(np.array([u]))[0])
        kf, tf = (K0 / bs, M3_ / bs - m3 / cs) if rest else (kb0 / bs, M3_ / bs)
        t, n, b = y[0:3], y[3:6], y[6:9]
        return np.concatenate((kf * n, tf * b - kf * t, -tf * n, t, [m3 / cs - M3_ / bs]))

    y0 = np.array([0, sa, ca, -1, 0, 0, 0, -ca, sa, r0, 0, 0, 0.0])
    out = np.empty((13, s.size))
    if (s < 0).any():
        sol = solve_ivp(rhs, (0.0, s.min()), y0, method="DOP853", rtol=1e-13, atol=1e-14,
                        dense_output=True).sol
        out[:, s < 0] = sol(s[s < 0])
    ends = np.concatenate([[0.0], np.sort(breaks), [max(span, s.max())]])
    y = y0
    for a, b in zip(ends[:-1], ends[1:], strict=True):
        res = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-13, atol=1e-14,
                        dense_output=True)
        inside = (s >= a) & (s <= b)
        out[:, inside] = res.sol(s[inside])
        y = res.y[:, -1]
    return out[:12] if rest else out


#: the closed form's agreement with the reference (the reference's own error is ~3e-12 in x)
CLOSED_FORM_TOL = 1e-10

VARIANTS = [  # (case, M3, kappa0, K0 as a fraction of kappa0 B(0), length)
    ("a", M3, 0.24, 0.0, L), ("b", M3, 0.24, 0.0, L), ("c", M3, 0.22, 0.0, L),
    ("a", M3, 0.24, 0.5, L), ("b", M3, 0.24, 0.5, L), ("c", M3, 0.22, 0.25, L),
    ("b", 0.02, 0.24, 0.0, 40.0), ("b", 0.2, 0.24, 0.0, 40.0), ("c", -0.05, 0.22, 0.0, 40.0),
    ("b", M3, 0.05, 0.0, 40.0), ("c", M3, 0.6, 0.0, 40.0), ("b", M3, 0.24, 0.9, 40.0),
    ("c", 0.12, 0.4, 0.75, 40.0),
]


@pytest.mark.parametrize(("case", "m3_", "k0", "frac", "length"), VARIANTS)
def test_the_closed_form_is_the_integrated_frenet_serret_solution(case, m3_, k0, frac, length):
    """The quadrature closed form (derod.model.lancret: the frame turns rigidly about the fixed
    axis) equals an independent integration of the Frenet–Serret and twist equations on all
    of [0, 2L], for every lancret parameter (M3, kappa0, K0) and (a), (b), (c): frames, x, xi
    and the rest curve, to 1e-10 (x relative to r0), and past both ends (the clamp nodes'
    continuation)."""
    B, _, _ = CASES[case]
    C = lambda s: GAMMA * B(s)  # noqa: E731
    B0 = float(B(np.array([0.0]))[0])
    K0 = frac * k0 * B0
    h = LancretHelix(B, C, m3_, k0, length, K0=K0)
    s = np.concatenate([np.linspace(0.0, 2 * length, 1201), [1e-9, 2 * length - 1e-9]])
    ref = _reference(B, C, m3_, k0, K0, 2 * length, s)
    got = h._y(s)
    scale = max(h.r0, 1.0)
    assert np.abs(got[0:9] - ref[0:9]).max() < CLOSED_FORM_TOL
    assert np.abs(got[9:12] - ref[9:12]).max() < CLOSED_FORM_TOL * scale
    assert np.abs(got[12] - ref[12]).max() < CLOSED_FORM_TOL * max(1.0, np.abs(ref[12]).max())
    out = np.array([-0.3, -2.0, 2 * length + 0.4, 2 * length + 3.0])
    ref_out = _reference(B, C, m3_, k0, K0, 2 * length, out)
    np.testing.assert_allclose(h.continued_centerline(out), ref_out[9:12].T, rtol=0,
                               atol=CLOSED_FORM_TOL * scale)
    if K0 > 0:
        rref = _reference(B, C, m3_, k0, K0, 2 * length, s, rest=True)
        rgot = h._rest(s)
        assert np.abs(rgot[0:9] - rref[0:9]).max() < CLOSED_FORM_TOL
        assert np.abs(rgot[9:12] - rref[9:12]).max() < CLOSED_FORM_TOL * scale
        rout = _reference(B, C, m3_, k0, K0, 2 * length, out, rest=True)
        np.testing.assert_allclose(h.continued_centerline(out, rest=True), rout[9:12].T,
                                   rtol=0, atol=CLOSED_FORM_TOL * scale)


@pytest.mark.parametrize(("m3_", "k0"), [(M3, 0.24), (-M3, 0.24), (0.3, 0.1), (0.01, 0.5)])
def test_uniform_closed_form_is_the_analytic_circular_helix_to_round_off(m3_, k0):
    """Uniform B: x = (R cos ws, ±R sin ws, c w s) with w = sqrt(kF² + tauF²), R = kF/w²,
    c = tauF/w², and xi = M3 (1/C - 1/B) s, on [0, 2L] and past both ends, to 1e-12."""
    Bv, Cv = 1.3, 0.9 * 1.3
    h = LancretHelix(Bv, Cv, m3_, k0, L)
    kap, tau = k0, m3_ / Bv
    w = np.hypot(kap, tau)
    R, c = kap / w**2, tau / w**2
    s = np.linspace(0.0, 2 * L, 2001)
    sg = np.sign(m3_)
    exact = np.stack([R * np.cos(w * s), sg * R * np.sin(w * s), c * w * s * sg], axis=1)
    np.testing.assert_allclose(h.centerline(s), exact, rtol=0, atol=1e-12)
    np.testing.assert_allclose(h.xi(s), m3_ * (1 / Cv - 1 / Bv) * s, rtol=0, atol=1e-12)
    out = np.array([-0.07, -5.0, 2 * L + 0.07, 2 * L + 5.0])
    ex_out = np.stack([R * np.cos(w * out), sg * R * np.sin(w * out), c * w * out * sg], 1)
    np.testing.assert_allclose(h.continued_centerline(out), ex_out, rtol=0, atol=1e-12)


def test_a_per_edge_closed_form_is_the_reference_integration():
    """Per-edge stiffness (piecewise linear through the midpoints, kinks at the knots): the
    quadrature's cells end at the knots, so it is as accurate there as for a smooth B. (A
    DOP853 run straight through the kinks, the closed form before, is 3.4e-9 off here; the
    reference restarts at every knot.)"""
    from derod.model.lancret import _Stiffness

    N, length = 300, 40.0
    mid = (np.arange(N) + 0.5) * length / N
    v = B_c(mid) + 0.02 * np.sin(7.0 * mid)
    Bp, Cp = _Stiffness(v, "bending", length), _Stiffness(GAMMA * v, "twisting", length)
    h = LancretHelix(v, GAMMA * v, M3, 0.22, length)
    s = np.linspace(0.0, 2 * length, 801)
    ref = _reference(Bp, Cp, M3, 0.22, 0.0, 2 * length, s, breaks=Bp.knots[0][1:-1])
    got = h._y(s)
    assert np.abs(got[9:12] - ref[9:12]).max() < CLOSED_FORM_TOL * h.r0
    assert np.abs(got[0:9] - ref[0:9]).max() < CLOSED_FORM_TOL


@pytest.mark.parametrize(("param", "value"), [("lancret.M3", 0.061), ("lancret.kappa0", 0.2),
                                              ("lancret.K0", 0.1)])
@pytest.mark.parametrize("name", ["fig1a", "fig1b", "fig1c"])
def test_a_family_member_along_a_lancret_parameter_is_the_scene_set_with_it(name, param,
                                                                             value):
    """A member of a family along lancret.M3 / kappa0 / K0 is, bit for bit, the scene set up
    with that value (what ``--set`` and a sweep case do), after other members."""
    from derod.model.rod import _ARRAY_FIELDS
    from derod.scene import load_scene
    from derod.scene.family import scene_family
    from derod.scene.setup import setup

    base = {"start.perturbation": 0.0, "rod.length": 30.0, "rod.edges": 120}
    fam = scene_family(load_scene(name, base), param)
    fam(value * 0.9, None)
    got, got_b = fam(value, None)
    su = setup(load_scene(name, {**base, param: value}))
    for field in _ARRAY_FIELDS:
        x, y = getattr(got, field), getattr(su.rod, field)
        assert (x is None and y is None) or np.array_equal(x, y), field
    for side in ("start", "end"):
        a, b = getattr(got_b, side), getattr(su.boundary, side)
        assert repr(a) == repr(b)


def test_a_family_member_does_not_depend_on_the_members_made_before():
    """The clamped edges' outer nodes lie on the closed form continued past its ends
    (derod.model.discretize._continued_nodes), an integration kept on the helix. Its reach
    once came from the first request, so the same member had other last digits after other
    members (and fig1a's bifurcation moved by 1.4e-8 between two identical studies)."""
    from derod.model.rod import _ARRAY_FIELDS
    from derod.scene import load_scene
    from derod.scene.family import scene_family

    sc = load_scene("fig1b", {"start.perturbation": 0.0})
    fresh = scene_family(sc, "rod.length", max_value=130.0)
    used = scene_family(sc, "rod.length", max_value=130.0)
    used(30.0, 231)
    used(61.0, 40)  # a long clamp edge: a farther continuation
    for value, n in ((30.1, 231), (34.5, 269), (130.0, 1000)):
        a, b = fresh(value, n)[0], used(value, n)[0]
        for name in _ARRAY_FIELDS:
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None and y is None) or np.array_equal(x, y), (value, n, name)


@pytest.mark.parametrize("sets", [
    {"rod.bending": "1 + 0.5*s/L", "rod.twisting": "0.9*(1 + 0.5*s/L)"},
    {"rod.stretching": "2e4*L"}, {"rod.stretching": "4e4*(1 + 0.007*s)"},
    {"load.per_length": [0.0, 0.0, "-0.001*s/L"]}])
@pytest.mark.slow
def test_a_family_member_along_the_length_is_the_scene_set_up_at_that_length(sets):
    """A member at L is the scene set up at L, also where a stiffness uses L (the closed form
    of a longer rod restricted to L is then not the member's: a B(s) = 1 + 0.5 s/L was once
    bound to the longest L), up to the restriction's round-off."""
    from derod.model.rod import _ARRAY_FIELDS
    from derod.scene import load_scene
    from derod.scene.family import scene_family
    from derod.scene.setup import setup

    def scene(length, edges):
        return load_scene("fig1b", {"start.perturbation": 0.0, "rod.length": length,
                                    "rod.edges": edges, **sets})

    fam = scene_family(scene(40.0, 300), "rod.length", max_value=40.0)
    fam(25.0, 150)  # a first member at these edges: the next are placed on it
    (got, got_bc), su = fam(20.0, 150), setup(scene(20.0, 150))
    want = su.rod
    if su.boundary.load is not None:  # a load in s/L: the member's own L
        s = np.linspace(0.0, 20.0, 7)
        for q, p in zip(got_bc.load.per_length, su.boundary.load.per_length, strict=True):
            assert np.array_equal(np.broadcast_to(q(s) if callable(q) else q, s.shape),
                                  np.broadcast_to(p(s) if callable(p) else p, s.shape))
    for name in _ARRAY_FIELDS:
        x, y = getattr(got, name), getattr(want, name)
        assert (x is None and y is None) or np.allclose(x, y, rtol=0, atol=1e-12), name
    assert np.array_equal(got.EA, want.EA) and np.array_equal(got.B, want.B)


@pytest.mark.parametrize(("change", "length"), [({"M3": 0.03}, 30.0), ({"kappa0": 0.3}, 30.0),
                                                ({"K0": 0.1}, 30.0), ({"kappa0": 3.0}, 130.0)])
def test_a_closed_form_with_other_parameters_is_the_one_constructed_with_them(change, length):
    """:meth:`LancretHelix.with_parameters` shares the quadratures of 1/B and 1/C (they do not
    depend on M3, kappa0, K0) where the new turn rate makes the same cells, else integrates
    again; either way the curve, frames and the continuation past the ends are, bit for bit,
    those of a closed form constructed with the new parameters. kappa0 = 3 on L = 130: the
    frame turns more than the cell bound allows on the stiffness' own cells, so the cells
    differ and must not be shared."""
    B = B_b
    base = LancretHelix(B, lambda s: GAMMA * B(s), M3, 0.24, length)
    par = {"M3": M3, "kappa0": 0.24, "K0": 0.0, **change}
    want = LancretHelix(B, lambda s: GAMMA * B(s), par["M3"], par["kappa0"], length,
                        K0=par["K0"])
    got = base.with_parameters(**change)
    shared = got._theta is base._theta
    assert shared == (base._theta.cells == want._theta.cells
                      and np.array_equal(base._theta.a, want._theta.a))
    assert shared == ("kappa0" not in change or change["kappa0"] < 1.0)
    s = np.linspace(0.0, 2 * length, 401)
    assert np.array_equal(got._y(s), want._y(s))
    out = np.array([-0.3, -0.05, 2 * length + 0.05, 2 * length + 0.3])
    for rest in (False, True):
        assert np.array_equal(got.continued_centerline(out, rest=rest),
                              want.continued_centerline(out, rest=rest))
    if par["K0"] > 0:
        assert np.array_equal(got._rest(s), want._rest(s))
    for name in ("M3", "kappa0", "K0", "r0", "alpha", "m3", "K"):
        assert getattr(got, name) == getattr(want, name), name
    # the original is untouched
    assert base.kappa0 == 0.24 and base.M3 == M3 and base.K0 == 0.0
    assert np.array_equal(base._y(s), LancretHelix(B, lambda s: GAMMA * B(s), M3, 0.24,
                                                   length)._y(s))


def test_a_closed_form_with_other_parameters_refuses_what_the_constructor_refuses():
    base = _helix("a")
    with pytest.raises(DerodError, match="K0 must lie in"):
        base.with_parameters(K0=1.0)
    with pytest.raises(DerodError, match="M3 must be nonzero"):
        base.with_parameters(M3=0.0)
    with pytest.raises(DerodError, match="kappa0 must be >= 0"):
        base.with_parameters(kappa0=-0.1)
    with pytest.raises(DerodError, match="K0 > 0 requires B/C constant"):
        LancretHelix(B_b, lambda s: 0.9 + 0.0 * s, M3, 0.24, 30.0).with_parameters(K0=0.1)
