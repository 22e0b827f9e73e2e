"""Director quantities of one edge of a bend–twist stencil and their derivatives in the edge
vector e (for fixed stored frames): the time-transported reference director A(t), the material
directors m1, m2, the reference-twist rate λ, and the contractions with c = κb that the
bending energy needs (docs/physics.md §3; used by :mod:`.bend_twist`).

Each edge owns a block of rows of the stencil's scratch: vectors ``V[EV_*]`` and matrices
``M[EM_*]`` (module-level names; Numba freezes them as constants).
"""

from __future__ import annotations

from .frames import material_frame
from .jit import jit
from .linalg3 import (
    add_skew3,
    cross3,
    dot3,
    matmul3,
    matTvec3,
    matvec3,
    norm3,
    skew_matmul3,
)

# ---------------------------------------------------------------- rows of one edge's V block
EV_T = 0  # t = e/|e|
EV_A = 1  # time-transported reference director A(t)
EV_A2 = 2  # A2 = t × A
EV_M1 = 3  # material director m1
EV_M2 = 4  # material director m2
EV_GM1 = 5  # ∇_e(κb·m1) at fixed κb
EV_GM2 = 6  # ∇_e(κb·m2) at fixed κb
EV_LAM = 7  # λ = (u × t)/(|e|(1 + u·t)), the e-gradient of A's rotation about t
EV_W = 8  # w = a × u
EV_H = 9  # h = u × t
EV_GP = 10  # scratch of _hess_t_cA: ∇p
EV_R = 11  # scratch of _hess_t_cA: r = c × u
EV_D = 12  # d = κb × t (κb·A2 = d·A)
EV_GTA = 13  # ∇_t(κb·A)
EV_GT2 = 14  # ∇_t(κb·A2)
EV_GEA = 15  # ∇_e(κb·A)
EV_GE2 = 16  # ∇_e(κb·A2)
EV_QU = 17  # Q u
N_EV = 18

# ---------------------------------------------------------------- rows of one edge's M block
EM_Q = 0  # Q = ∂t/∂e = (I − t tᵀ)/|e|
EM_JM1 = 1  # ∂m1/∂e
EM_JM2 = 2  # ∂m2/∂e
EM_HM1 = 3  # ∇²_e(κb·m1) at fixed κb
EM_HM2 = 4  # ∇²_e(κb·m2) at fixed κb
EM_JLAM = 5  # ∂λ/∂e
EM_GA = 6  # ∂A/∂t
EM_G2 = 7  # ∂A2/∂t
EM_HTA = 8  # ∇²_t(κb·A)
EM_HT2 = 9  # ∇²_t(κb·A2)
EM_K = 10  # [κb]× ∂A/∂t
EM_HEA = 11  # ∇²_e(κb·A)
EM_HE2 = 12  # ∇²_e(κb·A2)
EM_TMP = 13  # scratch of _chain_hess
EM_JA = 14  # ∂A/∂e
EM_JA2 = 15  # ∂A2/∂e
N_EM = 16


@jit
def _edge_terms(e, u, a, kb, cth, sth, V, M, want_hess):
    """Director quantities of one edge for the contraction with c = κb.

    Fills the rows ``EV_*`` of V (N_EV, 3) and ``EM_*`` of M (N_EM, 3, 3); the outputs used by
    the caller are EV_T … EV_LAM and EM_Q … EM_JLAM. Without ``want_hess`` the matrices
    EM_JM1 … EM_JLAM are not computed (only what the gradient needs). Returns |e|.
    """
    n = norm3(e)
    t = V[EV_T]
    for k in range(3):
        t[k] = e[k] / n
    Q = M[EM_Q]
    for k in range(3):
        for m in range(3):
            Q[k, m] = ((1.0 if k == m else 0.0) - t[k] * t[m]) / n
    w = V[EV_W]
    cross3(a, u, w)
    h = V[EV_H]
    cross3(u, t, h)
    s = 1.0 + dot3(u, t)
    g = dot3(t, w)
    ut = dot3(u, t)
    at = dot3(a, t)
    A = V[EV_A]
    for k in range(3):
        A[k] = ut * a[k] - at * u[k] + g * h[k] / s
    A2 = V[EV_A2]
    cross3(t, A, A2)
    # GA = ∂A/∂t = a uᵀ − u aᵀ + h wᵀ/s + (g/s)[u]× − (g/s²) h uᵀ
    GA = M[EM_GA]
    for k in range(3):
        for m in range(3):
            GA[k, m] = a[k] * u[m] - u[k] * a[m] + h[k] * w[m] / s - g * h[k] * u[m] / (s * s)
    add_skew3(g / s, u, GA)
    # G2 = ∂(t × A)/∂t = [t]× GA − [A]×
    G2 = M[EM_G2]
    skew_matmul3(t, GA, G2)
    add_skew3(-1.0, A, G2)
    # gradients in t: ∇φA = GAᵀ κb, ∇φ2 = G2ᵀ κb; in e: Q ∇_t (Q is symmetric)
    gA = V[EV_GTA]
    g2 = V[EV_GT2]
    matTvec3(GA, kb, gA)
    matTvec3(G2, kb, g2)
    geA = V[EV_GEA]
    ge2 = V[EV_GE2]
    matvec3(Q, gA, geA)
    matvec3(Q, g2, ge2)
    # material frame and its e-gradients contracted with κb (same rotation by θ)
    material_frame(cth, sth, A, A2, V[EV_M1], V[EV_M2])
    material_frame(cth, sth, geA, ge2, V[EV_GM1], V[EV_GM2])
    lam = V[EV_LAM]
    for k in range(3):
        lam[k] = h[k] / (n * s)
    if not want_hess:
        return n
    # Hessians in t of φA = κb·A and φ2 = κb·A2 = (κb × t)·A
    HtA = M[EM_HTA]
    _hess_t_cA(kb, u, w, t, s, HtA, V[EV_GP], V[EV_R])
    d = V[EV_D]
    cross3(kb, t, d)
    Ht2 = M[EM_HT2]
    _hess_t_cA(d, u, w, t, s, Ht2, V[EV_GP], V[EV_R])
    # the t-dependence of d adds [κb]×ᵀ GA + GAᵀ [κb]× = −(K + Kᵀ), K = [κb]× GA
    K = M[EM_K]
    skew_matmul3(kb, GA, K)
    for k in range(3):
        for m in range(3):
            Ht2[k, m] = Ht2[k, m] - K[k, m] - K[m, k]
    # chain rule to e: ∇_e φ = Q ∇_t φ; ∇²_e φ = Q H_t Q + T(∇_t φ),
    # T(g) = −(g tᵀ + t gᵀ + (g·t)(I − 3 t tᵀ)) / |e|²
    HeA = M[EM_HEA]
    He2 = M[EM_HE2]
    _chain_hess(Q, HtA, gA, t, n, HeA, M[EM_TMP])
    _chain_hess(Q, Ht2, g2, t, n, He2, M[EM_TMP])
    JA = M[EM_JA]
    JA2 = M[EM_JA2]
    matmul3(GA, Q, JA)
    matmul3(G2, Q, JA2)
    JM1 = M[EM_JM1]
    JM2 = M[EM_JM2]
    HM1 = M[EM_HM1]
    HM2 = M[EM_HM2]
    for k in range(3):  # row by row: the frame rotation acts on the first index
        material_frame(cth, sth, JA[k], JA2[k], JM1[k], JM2[k])
        material_frame(cth, sth, HeA[k], He2[k], HM1[k], HM2[k])
    # ∂λ/∂e = [u]× Q/(|e| s) − h (Q u)ᵀ/(|e| s²) − h tᵀ/(|e|² s)
    Qu = V[EV_QU]
    matvec3(Q, u, Qu)
    Jl = M[EM_JLAM]
    skew_matmul3(u, Q, Jl)
    for k in range(3):
        for m in range(3):
            Jl[k, m] = Jl[k, m] / (n * s) - (h[k] * Qu[m] / (n * s * s) + h[k] * t[m] / (n * n * s))
    return n


@jit
def _hess_t_cA(c, u, w, t, s, out, gp, r):
    """∇²_t (c·A(t)) for constant c: only the term (t·w)(t·r)/s with r = c × u is nonlinear.

    ∇² = (w rᵀ + r wᵀ)/s − (∇p uᵀ + u ∇pᵀ)/s² + 2 p u uᵀ/s³, p = (t·w)(t·r). gp, r: (3,)
    scratch.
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
    matmul3(Ht, Q, tmp)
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
