"""Bending and twisting energy of one interior vertex stencil, with exact derivatives.

Stencil of vertex i: nodes x_{i-1}, x_i, x_{i+1}, angles θ^{i-1}, θ^i (11 unknowns, contiguous in
the layout of :mod:`.layout`). Internally the energy is a function of the 8 variables
``z = (e0, e1, θ0, θ1)``, ``e0 = x_i − x_{i-1}``, ``e1 = x_{i+1} − x_i``; derivatives are mapped to
the 11 unknowns at the end.

Energy (PHYSICS.md §3, Bergou et al. 2008 Eqs. (1), (7)):

* curvature binormal ``κb = 2 e0 × e1 / (|e0||e1| + e0·e1)``;
* material curvatures in frame j ∈ {0, 1}: ``ω^(j) = (κb·m2^j, −κb·m1^j)``;
* ``E_bend = Σ_j B_j |ω^(j) − ω̄^(j)|² / (4 l̄)``;
* twist ``ψ = θ1 − θ0 + m_ref``; ``E_twist = C̄ (ψ − m̄)² / (2 l̄)``.

Material frames ``m1 = cos θ A + sin θ A2``, ``m2 = −sin θ A + cos θ A2`` use the reference
director transported in time from the stored state (:mod:`.frames`), so the energy is one smooth
function of the unknowns for fixed stored frames, and the derivatives below are its exact
derivatives at any configuration. The reference-twist gradient is
``∂m_ref/∂e0 = κb/(2|e0|) + λ0``, ``∂m_ref/∂e1 = κb/(2|e1|) − λ1`` where the first terms are
Bergou et al.'s (Sec. 7.2) and ``λ_j = (u_j × t_j) / (|e_j| (1 + u_j·t_j))`` is the rotation of
the time-transported reference director about its tangent (zero right after a refresh).
"""

from __future__ import annotations

import numpy as np

from .frames import signed_angle, transport
from .jit import jit
from .linalg3 import cross3, dot3, norm3


@jit
def _edge_terms(e, u, a, kb, cth, sth, V, M, want_hess):
    """Director quantities of one edge for the contraction with c = κb.

    Fills V rows: 0 t, 1 A, 2 A2, 3 m1, 4 m2, 5 ∇_e(κb·m1), 6 ∇_e(κb·m2), 7 λ;
    M: 0 Q = ∂t/∂e, 1 ∂m1/∂e, 2 ∂m2/∂e, 3 ∇²_e(κb·m1), 4 ∇²_e(κb·m2), 5 ∂λ/∂e.
    Rows ≥ 8 of V and ≥ 6 of M are scratch. Without ``want_hess`` the matrices M[1:6] are
    not computed (only what the gradient needs). Returns |e|.
    """
    n = norm3(e)
    t = V[0]
    for k in range(3):
        t[k] = e[k] / n
    Q = M[0]
    for k in range(3):
        for m in range(3):
            Q[k, m] = ((1.0 if k == m else 0.0) - t[k] * t[m]) / n
    w = V[8]
    cross3(a, u, w)
    h = V[9]
    cross3(u, t, h)
    s = 1.0 + dot3(u, t)
    g = dot3(t, w)
    ut = dot3(u, t)
    at = dot3(a, t)
    A = V[1]
    for k in range(3):
        A[k] = ut * a[k] - at * u[k] + g * h[k] / s
    A2 = V[2]
    cross3(t, A, A2)
    # GA = ∂A/∂t = a uᵀ − u aᵀ + h wᵀ/s + (g/s)[u]× − (g/s²) h uᵀ
    GA = M[6]
    for k in range(3):
        for m in range(3):
            GA[k, m] = a[k] * u[m] - u[k] * a[m] + h[k] * w[m] / s - g * h[k] * u[m] / (s * s)
    GA[0, 1] += -g * u[2] / s
    GA[0, 2] += g * u[1] / s
    GA[1, 0] += g * u[2] / s
    GA[1, 2] += -g * u[0] / s
    GA[2, 0] += -g * u[1] / s
    GA[2, 1] += g * u[0] / s
    # G2 = ∂(t × A)/∂t = −[A]× + [t]× GA
    G2 = M[7]
    for m in range(3):
        G2[0, m] = t[1] * GA[2, m] - t[2] * GA[1, m]
        G2[1, m] = t[2] * GA[0, m] - t[0] * GA[2, m]
        G2[2, m] = t[0] * GA[1, m] - t[1] * GA[0, m]
    G2[0, 1] += A[2]
    G2[0, 2] -= A[1]
    G2[1, 0] -= A[2]
    G2[1, 2] += A[0]
    G2[2, 0] += A[1]
    G2[2, 1] -= A[0]
    # gradients in t: ∇φA = GAᵀ κb, ∇φ2 = G2ᵀ κb
    gA = V[13]
    g2 = V[14]
    for m in range(3):
        gA[m] = GA[0, m] * kb[0] + GA[1, m] * kb[1] + GA[2, m] * kb[2]
        g2[m] = G2[0, m] * kb[0] + G2[1, m] * kb[1] + G2[2, m] * kb[2]
    geA = V[15]
    ge2 = V[16]
    for k in range(3):
        geA[k] = Q[k, 0] * gA[0] + Q[k, 1] * gA[1] + Q[k, 2] * gA[2]
        ge2[k] = Q[k, 0] * g2[0] + Q[k, 1] * g2[1] + Q[k, 2] * g2[2]
    # material frame and its e-derivatives
    m1 = V[3]
    m2 = V[4]
    for k in range(3):
        m1[k] = cth * A[k] + sth * A2[k]
        m2[k] = -sth * A[k] + cth * A2[k]
    for k in range(3):
        V[5, k] = cth * geA[k] + sth * ge2[k]
        V[6, k] = -sth * geA[k] + cth * ge2[k]
    # λ = h / (|e| s) and ∂λ/∂e = [u]× Q/(|e| s) − h (Q u)ᵀ/(|e| s²) − h tᵀ/(|e|² s)
    for k in range(3):
        V[7, k] = h[k] / (n * s)
    if not want_hess:
        return n
    # Hessians in t of φA = κb·A and φ2 = κb·A2 = (κb × t)·A
    HtA = M[8]
    _hess_t_cA(kb, u, w, t, s, HtA, V[10], V[11])
    d = V[12]
    cross3(kb, t, d)
    Ht2 = M[9]
    _hess_t_cA(d, u, w, t, s, Ht2, V[10], V[11])
    # + [c]×ᵀ GA + GAᵀ [c]×, with [c]×ᵀ = −[c]×
    for k in range(3):
        for m in range(3):
            # ([c]×ᵀ GA)[k, m] = −(c × GA[:, m])[k]
            if k == 0:
                cg = kb[1] * GA[2, m] - kb[2] * GA[1, m]
            elif k == 1:
                cg = kb[2] * GA[0, m] - kb[0] * GA[2, m]
            else:
                cg = kb[0] * GA[1, m] - kb[1] * GA[0, m]
            Ht2[k, m] -= cg
    # Ht2 now holds HtA(d) + X with X = [c]×ᵀ GA; add GAᵀ [c]× = Xᵀ
    X = M[10]
    for k in range(3):
        for m in range(3):
            if k == 0:
                X[k, m] = -(kb[1] * GA[2, m] - kb[2] * GA[1, m])
            elif k == 1:
                X[k, m] = -(kb[2] * GA[0, m] - kb[0] * GA[2, m])
            else:
                X[k, m] = -(kb[0] * GA[1, m] - kb[1] * GA[0, m])
    for k in range(3):
        for m in range(3):
            Ht2[k, m] += X[m, k]
    # chain rule to e: ∇_e φ = Q ∇_t φ; ∇²_e φ = Q H_t Q + T(∇_t φ),
    # T(g) = −(g tᵀ + t gᵀ + (g·t)(I − 3 t tᵀ)) / |e|²
    HeA = M[11]
    He2 = M[12]
    _chain_hess(Q, HtA, gA, t, n, HeA, M[13])
    _chain_hess(Q, Ht2, g2, t, n, He2, M[13])
    JA = M[13]
    JA2 = M[14]
    for k in range(3):
        for m in range(3):
            JA[k, m] = GA[k, 0] * Q[0, m] + GA[k, 1] * Q[1, m] + GA[k, 2] * Q[2, m]
            JA2[k, m] = G2[k, 0] * Q[0, m] + G2[k, 1] * Q[1, m] + G2[k, 2] * Q[2, m]
    for k in range(3):
        for m in range(3):
            M[1, k, m] = cth * JA[k, m] + sth * JA2[k, m]
            M[2, k, m] = -sth * JA[k, m] + cth * JA2[k, m]
            M[3, k, m] = cth * HeA[k, m] + sth * He2[k, m]
            M[4, k, m] = -sth * HeA[k, m] + cth * He2[k, m]
    Qu = V[10]
    for k in range(3):
        Qu[k] = Q[k, 0] * u[0] + Q[k, 1] * u[1] + Q[k, 2] * u[2]
    for m in range(3):
        # [u]× Q[:, m] = u × Q[:, m]
        q0 = Q[0, m]
        q1 = Q[1, m]
        q2 = Q[2, m]
        M[5, 0, m] = (u[1] * q2 - u[2] * q1) / (n * s)
        M[5, 1, m] = (u[2] * q0 - u[0] * q2) / (n * s)
        M[5, 2, m] = (u[0] * q1 - u[1] * q0) / (n * s)
        for k in range(3):
            M[5, k, m] -= h[k] * Qu[m] / (n * s * s) + h[k] * t[m] / (n * n * s)
    return n


@jit
def _hess_t_cA(c, u, w, t, s, out, gp, r):
    """∇²_t (c·A(t)) for constant c: only the term (t·w)(t·r)/s with r = c × u is nonlinear.

    ∇² = (w rᵀ + r wᵀ)/s − (∇p uᵀ + u ∇pᵀ)/s² + 2 p u uᵀ/s³, p = (t·w)(t·r).
    """
    cross3(c, u, r)
    tw = dot3(t, w)
    tr = dot3(t, r)
    p = tw * tr
    for k in range(3):
        gp[k] = w[k] * tr + r[k] * tw
    for k in range(3):
        for m in range(3):
            out[k, m] = (
                (w[k] * r[m] + r[k] * w[m]) / s
                - (gp[k] * u[m] + u[k] * gp[m]) / (s * s)
                + 2.0 * p * u[k] * u[m] / (s * s * s)
            )


@jit
def _chain_hess(Q, Ht, gt, t, n, out, tmp):
    """out = Q Ht Q − (g tᵀ + t gᵀ + (g·t)(I − 3 t tᵀ))/n² with g = gt (chain rule t = e/|e|)."""
    for k in range(3):
        for m in range(3):
            tmp[k, m] = Ht[k, 0] * Q[0, m] + Ht[k, 1] * Q[1, m] + Ht[k, 2] * Q[2, m]
    gdt = dot3(gt, t)
    for k in range(3):
        for m in range(3):
            out[k, m] = (
                Q[k, 0] * tmp[0, m]
                + Q[k, 1] * tmp[1, m]
                + Q[k, 2] * tmp[2, m]
                - (
                    gt[k] * t[m]
                    + t[k] * gt[m]
                    + gdt * ((1.0 if k == m else 0.0) - 3.0 * t[k] * t[m])
                )
                / (n * n)
            )


@jit
def _reference_twist(t0, t1, A0, A1, ref_old, tmp):
    """Signed angle about t1 from P_{t0→t1}(A0) to A1, unwrapped to the 2π nearest ref_old."""
    transport(t0, t1, A0, tmp)
    m = signed_angle(tmp, A1, t1)
    return m + 2.0 * np.pi * np.round((ref_old - m) / (2.0 * np.pi))


@jit
def bend_twist_energy_local(
    q11, u0, a0, u1, a1, ref_old, B0, B1, Cbar, lbar, kbar, mbar, V, out_parts
):
    """Energy of one stencil (no derivatives). q11: the 11 local unknowns.

    kbar: rest material curvatures (ω̄^(0)_1, ω̄^(0)_2, ω̄^(1)_1, ω̄^(1)_2); mbar: rest twist.
    out_parts[0] += bending, out_parts[1] += twisting. Returns the reference twist.
    """
    e0 = V[0]
    e1 = V[1]
    for k in range(3):
        e0[k] = q11[4 + k] - q11[k]
        e1[k] = q11[8 + k] - q11[4 + k]
    n0 = norm3(e0)
    n1 = norm3(e1)
    t0 = V[2]
    t1 = V[3]
    for k in range(3):
        t0[k] = e0[k] / n0
        t1[k] = e1[k] / n1
    kb = V[4]
    cross3(e0, e1, kb)
    den = n0 * n1 + dot3(e0, e1)
    for k in range(3):
        kb[k] = 2.0 * kb[k] / den
    A0 = V[5]
    A1 = V[6]
    transport(u0, t0, a0, A0)
    transport(u1, t1, a1, A1)
    eb = 0.0
    for j in range(2):
        A = A0 if j == 0 else A1
        tj = t0 if j == 0 else t1
        th = q11[3] if j == 0 else q11[7]
        A2 = V[7]
        cross3(tj, A, A2)
        c = np.cos(th)
        s = np.sin(th)
        km1 = c * dot3(kb, A) + s * dot3(kb, A2)
        km2 = -s * dot3(kb, A) + c * dot3(kb, A2)
        Bj = B0 if j == 0 else B1
        d1 = km2 - kbar[2 * j]
        d2 = -km1 - kbar[2 * j + 1]
        eb += Bj * (d1 * d1 + d2 * d2) / (4.0 * lbar)
    mref = _reference_twist(t0, t1, A0, A1, ref_old, V[8])
    psi = q11[7] - q11[3] + mref
    et = Cbar * (psi - mbar) ** 2 / (2.0 * lbar)
    out_parts[0] += eb
    out_parts[1] += et
    return mref


@jit
def bend_twist_grad_hess_local(
    q11, u0, a0, u1, a1, ref_old, B0, B1, Cbar, lbar, kbar, mbar,
    g11, H11, want_hess, V, M, W, g8, H8, gf, Hf, out_parts,
):
    """Energy, gradient g11 (11,) and (if want_hess) Hessian H11 (11, 11) of one stencil.

    Scratch: V (≥ 60, 3), M (≥ 16, 3, 3) and W (≥ 16, 3, 3) for the edge terms, g8/gf (8,),
    H8/Hf (8, 8). Adds the bending and twisting energies to out_parts[0:2]; returns the
    reference twist. See the module docstring for the formulas.
    """
    e0 = V[20]
    e1 = V[21]
    for k in range(3):
        e0[k] = q11[4 + k] - q11[k]
        e1[k] = q11[8 + k] - q11[4 + k]
    n0 = norm3(e0)
    n1 = norm3(e1)
    kb = V[22]
    cross3(e0, e1, kb)
    den = n0 * n1 + dot3(e0, e1)
    for k in range(3):
        kb[k] = 2.0 * kb[k] / den
    th0 = q11[3]
    th1 = q11[7]
    VE0 = V[0:20]
    _edge_terms(e0, u0, a0, kb, np.cos(th0), np.sin(th0), VE0, M, want_hess)
    VE1 = V[40:60]
    _edge_terms(e1, u1, a1, kb, np.cos(th1), np.sin(th1), VE1, W, want_hess)
    t0 = VE0[0]
    t1 = VE1[0]
    # ∂κb/∂e0 = (−2[e1]× − κb (|e1| t0 + e1)ᵀ)/D, ∂κb/∂e1 = (2[e0]× − κb (|e0| t1 + e0)ᵀ)/D
    Jk0 = M[15]
    Jk1 = W[15]
    dD0 = V[23]
    dD1 = V[24]
    for k in range(3):
        dD0[k] = n1 * t0[k] + e1[k]
        dD1[k] = n0 * t1[k] + e0[k]
    for k in range(3):
        for m in range(3):
            Jk0[k, m] = -kb[k] * dD0[m] / den
            Jk1[k, m] = -kb[k] * dD1[m] / den
    Jk0[0, 1] += 2.0 * e1[2] / den
    Jk0[0, 2] -= 2.0 * e1[1] / den
    Jk0[1, 0] -= 2.0 * e1[2] / den
    Jk0[1, 2] += 2.0 * e1[0] / den
    Jk0[2, 0] += 2.0 * e1[1] / den
    Jk0[2, 1] -= 2.0 * e1[0] / den
    Jk1[0, 1] -= 2.0 * e0[2] / den
    Jk1[0, 2] += 2.0 * e0[1] / den
    Jk1[1, 0] += 2.0 * e0[2] / den
    Jk1[1, 2] -= 2.0 * e0[0] / den
    Jk1[2, 0] -= 2.0 * e0[1] / den
    Jk1[2, 1] += 2.0 * e0[0] / den
    for k in range(8):
        g8[k] = 0.0
        for m in range(8):
            H8[k, m] = 0.0
    eb = 0.0
    # bending: four components f = σ κb·v, v ∈ {m2^0, m1^0, m2^1, m1^1}. Each adds
    # 2c (∇f ∇fᵀ + (f − f̄) ∇²f); the second-derivative parts are linear in v (and in its
    # derivatives), so they are accumulated with weights w = 2c (f − f̄) σ and applied once.
    vtot = V[27]
    for k in range(3):
        vtot[k] = 0.0
    for j in range(2):
        VE = VE0 if j == 0 else VE1
        ME = M if j == 0 else W
        Bj = B0 if j == 0 else B1
        coef = Bj / (4.0 * lbar)
        oj = 3 * j  # offset of e_j in z
        othj = 6 + j  # offset of θ_j in z
        Jacc = ME[6]  # Σ w ∂v/∂e_j
        Hacc = ME[7]  # Σ w ∇²_e(κb·v)
        dacc = V[28 + j]  # Σ w ∂v/∂θ
        gacc = V[30 + j]  # Σ w ∇_e(κb·∂v/∂θ)
        for k in range(3):
            dacc[k] = 0.0
            gacc[k] = 0.0
            for m in range(3):
                Jacc[k, m] = 0.0
                Hacc[k, m] = 0.0
        thth = 0.0
        for comp in range(2):
            # comp 0: f = κb·m2 (v = m2, ∂v/∂θ = −m1); comp 1: f = −κb·m1 (v = m1, ∂v/∂θ = m2)
            if comp == 0:
                sig = 1.0
                v = VE[4]
                dv = VE[3]
                dsg = -1.0
                gv = VE[6]
                gdv = VE[5]
                Jv = ME[2]
                Hv = ME[4]
            else:
                sig = -1.0
                v = VE[3]
                dv = VE[4]
                dsg = 1.0
                gv = VE[5]
                gdv = VE[6]
                Jv = ME[1]
                Hv = ME[3]
            df = sig * dot3(kb, v) - kbar[2 * j + comp]
            eb += coef * df * df
            # gradient of κb·v: Jκᵀ v (e0, e1) + ∇_e(κb·v) (e_j) + κb·∂v/∂θ (θ_j)
            for k in range(8):
                gf[k] = 0.0
            for m in range(3):
                gf[m] = Jk0[0, m] * v[0] + Jk0[1, m] * v[1] + Jk0[2, m] * v[2]
                gf[3 + m] = Jk1[0, m] * v[0] + Jk1[1, m] * v[1] + Jk1[2, m] * v[2]
            for m in range(3):
                gf[oj + m] += gv[m]
            gf[othj] = dsg * dot3(kb, dv)
            w = 2.0 * coef * df * sig
            for k in range(8):
                g8[k] += w * gf[k]
            if want_hess:
                c2 = 2.0 * coef
                for k in range(8):
                    gk = c2 * gf[k]
                    for m in range(8):
                        H8[k, m] += gk * gf[m]
                for k in range(3):
                    vtot[k] += w * v[k]
                    dacc[k] += w * dsg * dv[k]
                    gacc[k] += w * dsg * gdv[k]
                    for m in range(3):
                        Jacc[k, m] += w * Jv[k, m]
                        Hacc[k, m] += w * Hv[k, m]
                thth -= w * dot3(kb, v)
        if want_hess:
            # cross terms Jκ_kᵀ (Σ w ∂v/∂e_j), the θ_j row, and the e_j–e_j block
            for kk in range(2):
                Jk = Jk0 if kk == 0 else Jk1
                ok = 3 * kk
                for a in range(3):
                    for b in range(3):
                        c = Jk[0, a] * Jacc[0, b] + Jk[1, a] * Jacc[1, b] + Jk[2, a] * Jacc[2, b]
                        H8[ok + a, oj + b] += c
                        H8[oj + b, ok + a] += c
                    c = Jk[0, a] * dacc[0] + Jk[1, a] * dacc[1] + Jk[2, a] * dacc[2]
                    H8[ok + a, othj] += c
                    H8[othj, ok + a] += c
            for a in range(3):
                for b in range(3):
                    H8[oj + a, oj + b] += Hacc[a, b]
                H8[oj + a, othj] += gacc[a]
                H8[othj, oj + a] += gacc[a]
            H8[othj, othj] += thth
    if want_hess:
        # Σ w v_k ∇²κb_k over (e0, e1), once for all four components
        _kappa_hess_contract(vtot, kb, Jk0, Jk1, dD0, dD1, t0, t1, n0, n1, den, Hf, V[25])
        for a in range(6):
            for b in range(6):
                H8[a, b] += Hf[a, b]
    # twisting
    mref = _reference_twist(t0, t1, VE0[1], VE1[1], ref_old, V[26])
    psi = th1 - th0 + mref
    ct = Cbar / (2.0 * lbar)
    dpsi = psi - mbar
    et = ct * dpsi * dpsi
    lam0 = VE0[7]
    lam1 = VE1[7]
    for k in range(8):
        gf[k] = 0.0
    for m in range(3):
        gf[m] = kb[m] / (2.0 * n0) + lam0[m]
        gf[3 + m] = kb[m] / (2.0 * n1) - lam1[m]
    gf[6] = -1.0
    gf[7] = 1.0
    for k in range(8):
        g8[k] += 2.0 * ct * dpsi * gf[k]
    if want_hess:
        Jl0 = M[5]
        Jl1 = W[5]
        for a in range(3):
            for b in range(3):
                h00 = Jk0[a, b] / (2.0 * n0) - kb[a] * t0[b] / (2.0 * n0 * n0) + Jl0[a, b]
                h01 = Jk1[a, b] / (2.0 * n0)
                h10 = Jk0[a, b] / (2.0 * n1)
                h11 = Jk1[a, b] / (2.0 * n1) - kb[a] * t1[b] / (2.0 * n1 * n1) - Jl1[a, b]
                H8[a, b] += 2.0 * ct * dpsi * h00
                H8[a, 3 + b] += 2.0 * ct * dpsi * h01
                H8[3 + a, b] += 2.0 * ct * dpsi * h10
                H8[3 + a, 3 + b] += 2.0 * ct * dpsi * h11
        for k in range(8):
            for m in range(8):
                H8[k, m] += 2.0 * ct * gf[k] * gf[m]
    out_parts[0] += eb
    out_parts[1] += et
    _z_to_local(g8, H8, g11, H11, want_hess)
    return mref


@jit
def _kappa_hess_contract(v, kb, Jk0, Jk1, dD0, dD1, t0, t1, n0, n1, den, out, jv):
    """out[0:6, 0:6] = Σ_k v_k ∇²κb_k over (e0, e1).

    ∇²κb_k = (∇²N_k − ∇κb_k ∇Dᵀ − ∇D ∇κb_kᵀ − κb_k ∇²D)/D with N = 2 e0 × e1,
    D = |e0||e1| + e0·e1.
    """
    vk = dot3(v, kb)
    for a in range(6):
        for b in range(6):
            out[a, b] = 0.0
    for a in range(3):
        jv0a = Jk0[0, a] * v[0] + Jk0[1, a] * v[1] + Jk0[2, a] * v[2]
        jv1a = Jk1[0, a] * v[0] + Jk1[1, a] * v[1] + Jk1[2, a] * v[2]
        for b in range(3):
            out[a, b] -= jv0a * dD0[b] + dD0[a] * (
                Jk0[0, b] * v[0] + Jk0[1, b] * v[1] + Jk0[2, b] * v[2]
            )
            out[3 + a, 3 + b] -= jv1a * dD1[b] + dD1[a] * (
                Jk1[0, b] * v[0] + Jk1[1, b] * v[1] + Jk1[2, b] * v[2]
            )
            x01 = jv0a * dD1[b] + dD0[a] * (Jk1[0, b] * v[0] + Jk1[1, b] * v[1] + Jk1[2, b] * v[2])
            out[a, 3 + b] -= x01
            out[3 + b, a] -= x01
    # ∇²D blocks
    for a in range(3):
        for b in range(3):
            dab = 1.0 if a == b else 0.0
            out[a, b] -= vk * n1 * (dab - t0[a] * t0[b]) / n0
            out[3 + a, 3 + b] -= vk * n0 * (dab - t1[a] * t1[b]) / n1
            out[a, 3 + b] -= vk * (t0[a] * t1[b] + dab)
            out[3 + b, a] -= vk * (t0[a] * t1[b] + dab)
    # ∇²N: (e0, e1) block = −2[v]×, (e1, e0) block = 2[v]×
    out[0, 4] += 2.0 * v[2]
    out[0, 5] -= 2.0 * v[1]
    out[1, 3] -= 2.0 * v[2]
    out[1, 5] += 2.0 * v[0]
    out[2, 3] += 2.0 * v[1]
    out[2, 4] -= 2.0 * v[0]
    out[4, 0] += 2.0 * v[2]
    out[5, 0] -= 2.0 * v[1]
    out[3, 1] -= 2.0 * v[2]
    out[5, 1] += 2.0 * v[0]
    out[3, 2] += 2.0 * v[1]
    out[4, 2] -= 2.0 * v[0]
    for a in range(6):
        for b in range(6):
            out[a, b] /= den


@jit
def _z_to_local(g8, H8, g11, H11, want_hess):
    """Map derivatives in z = (e0, e1, θ0, θ1) to the 11 stencil unknowns.

    Local unknowns: x_{i-1} (0..2), θ0 (3), x_i (4..6), θ1 (7), x_{i+1} (8..10);
    e0 = x_i − x_{i-1}, e1 = x_{i+1} − x_i, so the node blocks are (−E0, E0 − E1, E1).
    """
    for k in range(3):
        g11[k] = -g8[k]
        g11[4 + k] = g8[k] - g8[3 + k]
        g11[8 + k] = g8[3 + k]
    g11[3] = g8[6]
    g11[7] = g8[7]
    if not want_hess:
        return
    for a in range(3):
        for b in range(3):
            h00 = H8[a, b]
            h01 = H8[a, 3 + b]
            h10 = H8[3 + a, b]
            h11 = H8[3 + a, 3 + b]
            H11[a, b] = h00
            H11[a, 4 + b] = -h00 + h01
            H11[a, 8 + b] = -h01
            H11[4 + a, b] = -h00 + h10
            H11[4 + a, 4 + b] = h00 - h01 - h10 + h11
            H11[4 + a, 8 + b] = h01 - h11
            H11[8 + a, b] = -h10
            H11[8 + a, 4 + b] = h10 - h11
            H11[8 + a, 8 + b] = h11
    for t in range(2):
        pt = 3 + 4 * t  # local index of θ_t
        zt = 6 + t
        for b in range(3):
            r0 = H8[zt, b]
            r1 = H8[zt, 3 + b]
            H11[pt, b] = -r0
            H11[pt, 4 + b] = r0 - r1
            H11[pt, 8 + b] = r1
            H11[b, pt] = -r0
            H11[4 + b, pt] = r0 - r1
            H11[8 + b, pt] = r1
        for u in range(2):
            H11[pt, 3 + 4 * u] = H8[zt, 6 + u]
