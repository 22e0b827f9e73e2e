"""The derod energy, gradient and banded Hessian in vectorized NumPy (the reference of
``bench_vs_numpy.py`` and ``tests/test_numpy_reference.py``).

Same function as :func:`derod.kernels.assemble.assemble` (docs/physics.md §3): stretching
``EA/2 (|e|/|ē| − 1)² |ē|`` per edge; at each interior vertex the bending energy
``Σ_j B_j |ω^(j) − ω̄^(j)|² / (4 l̄)`` with ``κb = 2 e0 × e1 / (|e0||e1| + e0·e1)``,
``ω^(j) = (κb·m2^j, −κb·m1^j)`` in edge j's frame turned half the twist towards the vertex
(angles ``φ0 = θ0 + ψ/2``, ``φ1 = θ1 − ψ/2``), and the twisting energy ``C̄ (ψ − m̄)² / (2 l̄)``,
``ψ = θ1 − θ0 + m_ref``. The material frame ``m1 = cos θ A + sin θ (t × A)``,
``m2 = −sin θ A + cos θ (t × A)`` uses the reference director transported in time from the stored
tangent ``u`` to the current one, ``A = P_{u→t}(a)``, ``P(v) = c v + b × v + (b·v) b/(1 + c)``;
``m_ref`` is the signed angle about ``t1`` from ``P_{t0→t1}(A0)`` to ``A1``, unwrapped to the 2π
nearest the stored reference twist. The derivatives are exact for any configuration.

Organization (not the kernels'): every edge gets the full first and second derivatives of its
material directors with respect to its own four unknowns ``(e, θ)``, as arrays (N, 3, 4) and
(N, 3, 4, 4), from the derivatives of ``A(t)`` in ``t`` and the chain rule ``t = e/|e|``; every
stencil gets the full derivatives of ``κb`` in ``(e0, e1)``, (N-1, 3, 6) and (N-1, 3, 6, 6). The
bending components ``f = ±κb·v`` then follow from the product rule, all stencils at once. The
reference-twist gradient is ``(κb/(2|e0|) + λ0, κb/(2|e1|) − λ1)``, ``λ = (u × t)/(|e|(1 + u·t))``
(Bergou et al. 2008 §7.2 plus the rotation of the time-transported reference director), and its
Hessian the derivative of that expression; the bending derivatives in ``(e0, e1, φ0, φ1)`` are
mapped to ``(e0, e1, θ0, θ1)`` by the chain rule. Derivatives in ``z = (e0, e1, θ0, θ1)`` map to
the 11 stencil unknowns with a constant 8 × 11 matrix; everything is scattered into the band with
one vectorized update per (row, column) pair of the stencil (no Python loop over stencils).
"""

from __future__ import annotations

import numpy as np

KU = 10  # half-bandwidth of the interleaved layout
EYE = np.eye(3)
LEVI = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    LEVI[_i, _j, _k] = 1.0
    LEVI[_i, _k, _j] = -1.0

# z = (e0, e1, θ0, θ1) = ZMAP @ (x_{i-1}, θ0, x_i, θ1, x_{i+1})
ZMAP = np.zeros((8, 11))
for _k in range(3):
    ZMAP[_k, 4 + _k] = 1.0
    ZMAP[_k, _k] = -1.0
    ZMAP[3 + _k, 8 + _k] = 1.0
    ZMAP[3 + _k, 4 + _k] = -1.0
ZMAP[6, 3] = 1.0
ZMAP[7, 7] = 1.0
# columns of z holding the four unknowns (e_j, θ_j) of edge j of a stencil
EDGE_Z = (np.array([0, 1, 2, 6]), np.array([3, 4, 5, 7]))


# ----------------------------------------------------------------------------- small algebra
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (broadcasting)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def skew(v: np.ndarray) -> np.ndarray:
    """[v]× (..., 3, 3) with [v]× w = v × w."""
    return -np.einsum("ijk,...k->...ij", LEVI, v)


def outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., :, None] * b[..., None, :]


def transport(u: np.ndarray, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """P_{u→t}(v) = c v + b × v + (b·v) b / (1 + c), b = u × t, c = u·t, row by row."""
    b = cross(u, t)
    c = dot(u, t)
    return c[:, None] * v + cross(b, v) + (dot(b, v) / (1.0 + c))[:, None] * b


def signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    return np.arctan2(dot(cross(a, b), axis), dot(a, b))


def unwrap_to(m: np.ndarray, old: np.ndarray) -> np.ndarray:
    """m shifted by the multiple of 2π that brings it nearest to old."""
    return m + 2.0 * np.pi * np.round((old - m) / (2.0 * np.pi))


# ----------------------------------------------------------------------------- edges
def edge_frames(e: np.ndarray, u: np.ndarray, a: np.ndarray, theta: np.ndarray):
    """Length, tangent, transported director A and material directors m1, m2 (no derivatives)."""
    n = np.sqrt(dot(e, e))
    t = e / n[:, None]
    A = transport(u, t, a)
    A2 = cross(t, A)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return n, t, A, c * A + s * A2, -s * A + c * A2


def edge_derivatives(e: np.ndarray, u: np.ndarray, a: np.ndarray, theta: np.ndarray,
                     hessian: bool) -> dict[str, np.ndarray]:
    """Per-edge directors and their derivatives in the edge's own unknowns y = (e, θ).

    Returns n, t, Q = ∂t/∂e, A, m1, m2, Jm1, Jm2 (N, 3, 4), lam = λ and, with ``hessian``,
    Hm1, Hm2 (N, 3, 4, 4) and Jlam = ∂λ/∂e (N, 3, 3).
    """
    ne = e.shape[0]
    n = np.sqrt(dot(e, e))
    t = e / n[:, None]
    Q = (EYE - outer(t, t)) / n[:, None, None]
    w = cross(a, u)
    h = cross(u, t)
    ut = dot(u, t)
    s = 1.0 + ut
    g = dot(t, w)
    U = skew(u)
    A = ut[:, None] * a - dot(a, t)[:, None] * u + (g / s)[:, None] * h
    A2 = cross(t, A)
    s1, s2 = s[:, None, None], (s * s)[:, None, None]
    gs = g[:, None, None]
    # ∂A/∂t (k, m)
    GA = (outer(a, u) - outer(u, a) + outer(h, w) / s1 + gs * U / s1 - gs * outer(h, u) / s2)
    JA = GA @ Q  # ∂A/∂e
    # ∂A2/∂e, A2 = t × A:  [t]× JA − [A]× Q
    J2 = skew(t) @ JA - skew(A) @ Q
    c = np.cos(theta)[:, None, None]
    sn = np.sin(theta)[:, None, None]
    m1 = c[:, :, 0] * A + sn[:, :, 0] * A2
    m2 = -sn[:, :, 0] * A + c[:, :, 0] * A2
    J1e = c * JA + sn * J2
    J2e = -sn * JA + c * J2
    Jm1 = np.concatenate([J1e, m2[:, :, None]], axis=2)
    Jm2 = np.concatenate([J2e, -m1[:, :, None]], axis=2)
    lam = h / (n * s)[:, None]
    out = dict(n=n, t=t, Q=Q, A=A, m1=m1, m2=m2, Jm1=Jm1, Jm2=Jm2, lam=lam)
    if not hessian:
        return out
    # second derivatives of t(e): T2[m, p, q] = −(Q_mp t_q + Q_mq t_p + Q_pq t_m)/|e|
    T2 = -(
        Q[:, :, :, None] * t[:, None, None, :]
        + Q[:, :, None, :] * t[:, None, :, None]
        + Q[:, None, :, :] * t[:, :, None, None]
    ) / n[:, None, None, None]
    # ∂²A/∂t² (k, m, p): only R = g h / s is nonlinear
    s3 = (s * s * s)[:, None, None, None]
    s1_, s2_ = s[:, None, None, None], (s * s)[:, None, None, None]
    g4 = g[:, None, None, None]
    wU = w[:, None, :, None] * U[:, :, None, :]  # w_m U_kp  -> (k, m, p)
    wh_u = w[:, None, :, None] * h[:, :, None, None] * u[:, None, None, :]  # w_m h_k u_p
    Uu = U[:, :, :, None] * u[:, None, None, :]  # U_km u_p
    HAt = (
        (wU + wU.transpose(0, 1, 3, 2)) / s1_
        - (wh_u + wh_u.transpose(0, 1, 3, 2)) / s2_
        - g4 * (Uu + Uu.transpose(0, 1, 3, 2)) / s2_
        + 2.0 * g4 * h[:, :, None, None] * u[:, None, :, None] * u[:, None, None, :] / s3
    )
    # chain rule to e: Q HAt[k] Q + Σ_m GA[k, m] T2[m]
    HA = Q[:, None] @ HAt @ Q[:, None] + np.einsum("nkm,nmpq->nkpq", GA, T2)
    # A2 = t × A: H2_k = ε_kij (T2_i A_j + Q_i ⊗ JA_j + JA_j ⊗ Q_i + t_i HA_j)
    QJ = np.einsum("nip,njq->nijpq", Q, JA)
    H2 = np.einsum(
        "kij,nijpq->nkpq", LEVI,
        T2[:, :, None] * A[:, None, :, None, None] + QJ + QJ.transpose(0, 1, 2, 4, 3)
        + t[:, :, None, None, None] * HA[:, None],
    )
    H1e = c[:, :, :, None] * HA + sn[:, :, :, None] * H2
    H2e = -sn[:, :, :, None] * HA + c[:, :, :, None] * H2
    Hm1 = np.zeros((ne, 3, 4, 4))
    Hm2 = np.zeros((ne, 3, 4, 4))
    Hm1[:, :, :3, :3] = H1e
    Hm1[:, :, :3, 3] = J2e  # ∂²m1/∂e∂θ = ∂m2/∂e
    Hm1[:, :, 3, :3] = J2e
    Hm1[:, :, 3, 3] = -m1
    Hm2[:, :, :3, :3] = H2e
    Hm2[:, :, :3, 3] = -J1e  # ∂²m2/∂e∂θ = −∂m1/∂e
    Hm2[:, :, 3, :3] = -J1e
    Hm2[:, :, 3, 3] = -m2
    # λ = h/(|e| s): ∂λ/∂e = [u]× Q/(|e| s) − h (Q u)ᵀ/(|e| s²) − h tᵀ/(|e|² s)
    ns = (n * s)[:, None, None]
    Qu = np.einsum("nkm,nm->nk", Q, u)
    Jlam = U @ Q / ns - outer(h, Qu) / (ns * s1) - outer(h, t) / (ns * n[:, None, None])
    out.update(Hm1=Hm1, Hm2=Hm2, Jlam=Jlam)
    return out


# ----------------------------------------------------------------------------- stencils
def curvature_binormal(e0, e1, n0, n1, t0, t1, hessian: bool):
    """κb (S, 3), its Jacobian in (e0, e1) (S, 3, 6) and, with ``hessian``, (S, 3, 6, 6)."""
    S = e0.shape[0]
    D = n0 * n1 + dot(e0, e1)
    kb = 2.0 * cross(e0, e1) / D[:, None]
    dD = np.concatenate([n1[:, None] * t0 + e1, n0[:, None] * t1 + e0], axis=1)  # (S, 6)
    JN = np.concatenate([-2.0 * skew(e1), 2.0 * skew(e0)], axis=2)  # ∂(2 e0×e1)
    Jk = (JN - outer(kb, dD)) / D[:, None, None]
    if not hessian:
        return kb, Jk, None
    HD = np.zeros((S, 6, 6))
    HD[:, :3, :3] = (n1 / n0)[:, None, None] * (EYE - outer(t0, t0))
    HD[:, 3:, 3:] = (n0 / n1)[:, None, None] * (EYE - outer(t1, t1))
    HD[:, :3, 3:] = outer(t0, t1) + EYE
    HD[:, 3:, :3] = HD[:, :3, 3:].transpose(0, 2, 1)
    HN = np.zeros((3, 6, 6))
    HN[:, :3, 3:] = 2.0 * LEVI
    HN[:, 3:, :3] = 2.0 * LEVI.transpose(0, 2, 1)
    JdD = Jk[:, :, :, None] * dD[:, None, None, :]
    Hk = (
        HN[None] - JdD - JdD.transpose(0, 1, 3, 2) - kb[:, :, None, None] * HD[:, None]
    ) / D[:, None, None, None]
    return kb, Jk, Hk


def stencil_z_derivatives(x, theta, u, a, ref_old, B, lbar, Cbar, kbar, mbar, hessian):
    """Bending + twisting energy of every stencil, its gradient (S, 8) and Hessian (S, 8, 8)
    in z = (e0, e1, θ0, θ1); also the reference twists (S,) and the (bend, twist) parts."""
    e = np.diff(x, axis=0)
    ed = edge_derivatives(e, u, a, theta, hessian)
    n, t = ed["n"], ed["t"]
    S = e.shape[0] - 1
    e0, e1 = e[:-1], e[1:]
    n0, n1 = n[:-1], n[1:]
    t0, t1 = t[:-1], t[1:]
    kb, Jk6, Hk6 = curvature_binormal(e0, e1, n0, n1, t0, t1, hessian)
    # the twist, its gradient and Hessian in z
    A = ed["A"]
    mref = unwrap_to(signed_angle(transport(t0, t1, A[:-1]), A[1:], t1), ref_old)
    psi = theta[1:] - theta[:-1] + mref
    lam0, lam1 = ed["lam"][:-1], ed["lam"][1:]
    gpsi = np.zeros((S, 8))
    gpsi[:, 0:3] = kb / (2.0 * n0[:, None]) + lam0
    gpsi[:, 3:6] = kb / (2.0 * n1[:, None]) - lam1
    gpsi[:, 6] = -1.0
    gpsi[:, 7] = 1.0
    if hessian:
        Jl = ed["Jlam"]
        Hpsi = np.zeros((S, 8, 8))
        i0 = (2.0 * n0)[:, None, None]
        i1 = (2.0 * n1)[:, None, None]
        Hpsi[:, 0:3, 0:3] = Jk6[:, :, :3] / i0 - outer(kb, t0) / (i0 * n0[:, None, None]) + Jl[:-1]
        Hpsi[:, 0:3, 3:6] = Jk6[:, :, 3:] / i0
        Hpsi[:, 3:6, 0:3] = Jk6[:, :, :3] / i1
        Hpsi[:, 3:6, 3:6] = Jk6[:, :, 3:] / i1 - outer(kb, t1) / (i1 * n1[:, None, None]) - Jl[1:]
    # bending frames at the vertex angles: edge i-1 at θ0 + ψ/2, edge i at θ1 − ψ/2
    eds = (edge_derivatives(e0, u[:-1], a[:-1], theta[:-1] + 0.5 * psi, hessian),
           edge_derivatives(e1, u[1:], a[1:], theta[1:] - 0.5 * psi, hessian))
    Jk = np.zeros((S, 3, 8))
    Jk[:, :, :6] = Jk6
    if hessian:
        Hk = np.zeros((S, 3, 8, 8))
        Hk[:, :, :6, :6] = Hk6
    g8 = np.zeros((S, 8))
    H8 = np.zeros((S, 8, 8)) if hessian else None
    e_bend = np.zeros(S)
    for j, sl in ((0, slice(0, S)), (1, slice(1, S + 1))):
        cols = EDGE_Z[j]
        coef = B[sl] / (4.0 * lbar)
        for comp, (name, sig) in enumerate((("m2", 1.0), ("m1", -1.0))):
            v = eds[j][name]
            Jv = np.zeros((S, 3, 8))
            Jv[:, :, cols] = eds[j]["J" + name]
            f = sig * dot(kb, v)
            df = f - kbar[:, 2 * j + comp]
            e_bend += coef * df * df
            grad_f = sig * (np.einsum("skz,sk->sz", Jk, v) + np.einsum("skz,sk->sz", Jv, kb))
            g8 += (2.0 * coef * df)[:, None] * grad_f
            if hessian:
                Hv = np.zeros((S, 3, 8, 8))
                Hv[:, :, cols[:, None], cols[None, :]] = eds[j]["H" + name]
                cross_term = Jk.transpose(0, 2, 1) @ Jv
                hess_f = sig * (
                    np.einsum("sk,skab->sab", v, Hk) + cross_term
                    + cross_term.transpose(0, 2, 1) + np.einsum("sk,skab->sab", kb, Hv)
                )
                H8 += (2.0 * coef)[:, None, None] * (
                    outer(grad_f, grad_f) + df[:, None, None] * hess_f
                )
    # chain rule (e0, e1, φ0, φ1) → z: ∇φ_j = e_θj ± ∇ψ/2, ∇²φ_j = ±∇²ψ/2
    Jz = np.broadcast_to(np.eye(8), (S, 8, 8)).copy()
    Jz[:, 6] = 0.5 * gpsi
    Jz[:, 7] = -0.5 * gpsi
    Jz[:, 6, 6] += 1.0
    Jz[:, 7, 7] += 1.0
    w = 0.5 * (g8[:, 6] - g8[:, 7])
    g8 = np.einsum("sab,sa->sb", Jz, g8)
    if hessian:
        H8 = Jz.transpose(0, 2, 1) @ H8 @ Jz + w[:, None, None] * Hpsi
    # twisting
    ct = Cbar / (2.0 * lbar)
    dpsi = psi - mbar
    e_twist = ct * dpsi * dpsi
    g8 += (2.0 * ct * dpsi)[:, None] * gpsi
    if hessian:
        H8 += (2.0 * ct)[:, None, None] * (outer(gpsi, gpsi) + dpsi[:, None, None] * Hpsi)
    return g8, H8, mref, float(e_bend.sum()), float(e_twist.sum())


# ----------------------------------------------------------------------------- assembly
def unpack(q: np.ndarray, n_edges: int) -> tuple[np.ndarray, np.ndarray]:
    q4 = q[: 4 * n_edges].reshape(n_edges, 4)
    return np.vstack([q4[:, :3], q[4 * n_edges :][None, :]]), q4[:, 3].copy()


def _stretch(x, rest_len, EA, want):
    e = np.diff(x, axis=0)
    n = np.sqrt(dot(e, e))
    eps = n / rest_len - 1.0
    energy = float(np.sum(0.5 * EA * eps * eps * rest_len))
    if want == 0:
        return energy, None, None
    t = e / n[:, None]
    ge = (EA * eps)[:, None] * t
    He = None
    if want >= 2:
        tt = outer(t, t)
        He = (EA / rest_len)[:, None, None] * tt + (EA * eps / n)[:, None, None] * (EYE - tt)
    return energy, ge, He


STRETCH_OFFSETS = (0, 1, 2, 4, 5, 6)  # x_j, x_{j+1} relative to 4j


def assemble_numpy(q, u, a, ref_old, rest_len, B, C, EA, kbar, mbar, want=2):
    """Energy, gradient (4N+3,), upper band (11, 4N+3), reference twists (N-1,) and parts
    (bend, twist, stretch), as :func:`derod.kernels.assemble.assemble` (grad/band None when not
    wanted). Same arguments except the outputs."""
    N = rest_len.shape[0]
    x, theta = unpack(q, N)
    es, ge, He = _stretch(x, rest_len, EA, want)
    lbar = 0.5 * (rest_len[:-1] + rest_len[1:])
    Cbar = 0.5 * (C[:-1] + C[1:])
    if want == 0:
        e = np.diff(x, axis=0)
        n, t, A, m1, m2 = edge_frames(e, u, a, theta)
        kb = 2.0 * cross(e[:-1], e[1:]) / (n[:-1] * n[1:] + dot(e[:-1], e[1:]))[:, None]
        mref = unwrap_to(signed_angle(transport(t[:-1], t[1:], A[:-1]), A[1:], t[1:]), ref_old)
        psi = theta[1:] - theta[:-1] + mref
        eb = 0.0
        for j, sl, half in ((0, slice(0, N - 1), 0.5), (1, slice(1, N), -0.5)):
            _, _, _, m1, m2 = edge_frames(e[sl], u[sl], a[sl], theta[sl] + half * psi)
            d1 = dot(kb, m2) - kbar[:, 2 * j]
            d2 = -dot(kb, m1) - kbar[:, 2 * j + 1]
            eb += float(np.sum(B[sl] * (d1 * d1 + d2 * d2) / (4.0 * lbar)))
        et = float(np.sum(Cbar * (psi - mbar) ** 2 / (2.0 * lbar)))
        parts = np.array([eb, et, es])
        return eb + et + es, None, None, mref, parts
    g8, H8, mref, eb, et = stencil_z_derivatives(
        x, theta, u, a, ref_old, B, lbar, Cbar, kbar, mbar, want >= 2
    )
    nd = 4 * N + 3
    grad = np.zeros(nd)
    o = 4 * np.arange(N)
    for k in range(3):
        grad[o + k] -= ge[:, k]
        grad[o + 4 + k] += ge[:, k]
    s0 = 4 * np.arange(N - 1)
    g11 = g8 @ ZMAP
    for k in range(11):
        grad[s0 + k] += g11[:, k]
    hband = None
    if want >= 2:
        hband = np.zeros((KU + 1, nd))
        sign = (1.0, 1.0, 1.0, -1.0, -1.0, -1.0)
        for r, orr in enumerate(STRETCH_OFFSETS):
            for c, oc in enumerate(STRETCH_OFFSETS):
                if orr <= oc:
                    hband[KU + orr - oc, o + oc] += sign[r] * sign[c] * He[:, r % 3, c % 3]
        H11 = ZMAP.T @ H8 @ ZMAP
        for c in range(11):
            for r in range(c + 1):
                hband[KU + r - c, s0 + c] += H11[:, r, c]
    parts = np.array([eb, et, es])
    return eb + et + es, grad, hband, mref, parts


def assemble_rod(rod, q=None, want=2):
    """:func:`assemble_numpy` on a :class:`~derod.model.rod.Rod` (stored frames, parameters)."""
    q = rod.q if q is None else q
    return assemble_numpy(q, rod.ref_tangents, rod.ref_directors, rod.ref_twist,
                          rod.rest_lengths, rod.B, rod.C, rod.EA, rod.rest_kappa,
                          rod.rest_twist, want)


def main() -> None:
    """Tiny self-check: energy, gradient and Hessian against derod's kernels on one rod."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _common import Buffers, perturbed_helix
    from _common import assemble_rod as assemble_kernel

    rod = perturbed_helix(50, frac=0.1)
    q = rod.q
    buf = Buffers.for_rod(rod)
    e_k = assemble_kernel(rod, q, 2, buf)
    e_n, g_n, h_n, _, _ = assemble_rod(rod, q, 2)
    print(f"energy rel diff {abs(e_n - e_k) / abs(e_k):.2e}  "
          f"grad {np.abs(g_n - buf.grad).max() / np.abs(buf.grad).max():.2e}  "
          f"hess {np.abs(h_n - buf.hband).max() / np.abs(buf.hband).max():.2e}")


if __name__ == "__main__":
    main()
