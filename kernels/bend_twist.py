"""Bending and twisting energy of one interior vertex stencil, with exact derivatives.

Stencil of vertex i: nodes x_{i-1}, x_i, x_{i+1}, angles θ^{i-1}, θ^i (11 unknowns, contiguous in
the layout of :mod:`.layout`). Internally the energy is a function of the 8 variables
``z = (e0, e1, θ0, θ1)``, ``e0 = x_i − x_{i-1}``, ``e1 = x_{i+1} − x_i``; derivatives are mapped to
the 11 unknowns at the end.

Energy (docs/physics.md §3, Bergou et al. 2008 Eqs. (1), (7)):

* curvature binormal ``κb = 2 e0 × e1 / (|e0||e1| + e0·e1)``;
* material curvatures in frame j ∈ {0, 1}: ``ω^(j) = (κb·m2^j, −κb·m1^j)``, with edge j's frame
  turned half the twist towards the vertex, at the angle ``φ0 = θ0 + ψ/2`` or ``φ1 = θ1 − ψ/2``
  (both give the curvature in the vertex frame; the edge frames themselves would average an
  anisotropic section over ±ψ/2, docs/physics.md §3 "The vertex frame"). The bending
  derivatives are taken in ``(e0, e1, φ0, φ1)`` and mapped to z by the chain rule
  (:func:`_vertex_angle_chain`);
* ``E_bend = Σ_j [B2_j (ω^(j)_1 − ω̄^(j)_1)² + B1_j (ω^(j)_2 − ω̄^(j)_2)²] / (4 l̄)``: ω_1 ≈ l̄ k2
  is bending about d2, ω_2 ≈ −l̄ k1 about d1 (B1 = B2 = B for an isotropic rod);
* twist ``ψ = θ1 − θ0 + m_ref``; ``E_twist = C̄ (ψ − m̄)² / (2 l̄)``.

Material frames ``m1 = cos θ A + sin θ A2``, ``m2 = −sin θ A + cos θ A2`` use the reference
director transported in time from the stored state (:mod:`.frames`), so the energy is one smooth
function of the unknowns for fixed stored frames, and the derivatives below are its exact
derivatives at any configuration. The reference-twist gradient is
``∂m_ref/∂e0 = κb/(2|e0|) + λ0``, ``∂m_ref/∂e1 = κb/(2|e1|) − λ1`` where the first terms are
Bergou et al.'s (Sec. 7.2) and ``λ_j = (u_j × t_j) / (|e_j| (1 + u_j·t_j))`` is the rotation of
the time-transported reference director about its tangent (zero right after a refresh).

Arrays passed to the kernels (shapes; all float64):

======================  ===============  ==================================================
argument                shape            content
======================  ===============  ==================================================
``q11``                 (11,)            stencil unknowns x_{i-1}, θ0, x_i, θ1, x_{i+1}
``u``, ``a``            (2, 3)           stored tangents / reference directors of edges
                                         i-1 and i (rows of the rod's (N, 3) arrays)
``par``                 (N_PAR,)         per-stencil constants, rows ``P_*`` below; fill
                                         with :func:`stencil_params`
``want_hess``           bool             also compute the Hessian
``g11``, ``H11``        (11,), (11, 11)  out: gradient, Hessian (H11 only if want_hess)
``out_parts``           (3,)             out: ``[PART_BEND] +=`` bending, ``[PART_TWIST] +=``
                                         twisting energy (:mod:`.layout`)
``V``, ``M``            (N_V, 3),        scratch vectors / 3×3 matrices, rows named
                        (N_M, 3, 3)      ``EV_*``/``SV_*`` and ``EM_*``/``SM_*`` below
``Z8``, ``Z88``         (N_Z8, 8),       scratch 8-vectors / 8×8 matrices in z, rows
                        (N_Z88, 8, 8)    ``Z8_*`` / ``Z88_*``
======================  ===============  ==================================================

:func:`new_scratch` allocates (V, M, Z8, Z88). Both kernels return the reference twist m_ref.
"""

from __future__ import annotations

import numpy as np

from .edge_terms import (
    EM_HM1,
    EM_HM2,
    EM_JLAM,
    EM_JM1,
    EM_JM2,
    EV_A,
    EV_A2,
    EV_GM1,
    EV_GM2,
    EV_LAM,
    EV_M1,
    EV_M2,
    EV_T,
    N_EM,
    N_EV,
    _edge_terms,
)
from .frames import curvature_binormal, material_frame, reference_twist, transport
from .jit import jit
from .layout import PART_BEND, PART_TWIST, node_dof, theta_dof
from .linalg3 import (
    add_skew3,
    cross3,
    dot3,
    matTvec3,
    norm3,
)

# ---------------------------------------------------------------- per-stencil constants (par)
# P_BEND..+3: the bending weights of the four material curvatures, in the order of the rest
# values at P_KBAR: (ω^(0)_1, ω^(0)_2, ω^(1)_1, ω^(1)_2), frame 0 = edge i-1, frame 1 = edge i.
# ω_1 = κb·m2 ≈ l̄ k2 is weighted by B2 of its edge and ω_2 = −κb·m1 ≈ −l̄ k1 by B1
# (docs/physics.md §3, "Anisotropic bending"); an isotropic rod has B1 = B2 = B.
P_BEND = 0
P_CBAR = 4  # twisting stiffness at the vertex, (C_{i-1} + C_i)/2
P_LBAR = 5  # Voronoi length l̄ = (|ē_{i-1}| + |ē_i|)/2
P_KBAR = 6  # 4 rest material curvatures (ω̄^(0)_1, ω̄^(0)_2, ω̄^(1)_1, ω̄^(1)_2) at P_KBAR..+3
P_MBAR = 10  # rest twist m̄
P_REF_OLD = 11  # stored reference twist (the 2π unwrap of m_ref is taken next to it)
N_PAR = 12

# ---------------------------------------------------------------- offsets in z = (e0, e1, θ0, θ1)
Z_E0 = 0  # e0 at Z_E0..+2
Z_E1 = 3  # e1 at Z_E1..+2
Z_TH0 = 6
Z_TH1 = 7
N_Z = 8


# ---------------------------------------------------------------- stencil rows after the edges
SV_E0 = 2 * N_EV  # e0 = x_i − x_{i-1}
SV_E1 = SV_E0 + 1  # e1 = x_{i+1} − x_i
SV_KB = SV_E0 + 2  # κb
SV_DD0 = SV_E0 + 3  # ∇_{e0} D = |e1| t0 + e1
SV_DD1 = SV_E0 + 4  # ∇_{e1} D = |e0| t1 + e0
SV_TMP = SV_E0 + 5  # scratch of reference_twist
SV_VTOT = SV_E0 + 6  # Σ w v over the four bending components
SV_DACC = SV_E0 + 7  # Σ w ∂v/∂θ_j (one edge j at a time)
SV_GACC = SV_E0 + 8  # Σ w ∇_{e_j}(κb·∂v/∂θ_j)
SV_JV0 = SV_E0 + 9  # Jκ0ᵀ v (scratch of _kappa_hess_contract)
SV_JV1 = SV_E0 + 10  # Jκ1ᵀ v
N_V = SV_E0 + 11

SM_JK0 = 2 * N_EM  # Jκ0 = ∂κb/∂e0
SM_JK1 = SM_JK0 + 1  # Jκ1 = ∂κb/∂e1
SM_JACC = SM_JK0 + 2  # Σ w ∂v/∂e_j
SM_HACC = SM_JK0 + 3  # Σ w ∇²_{e_j}(κb·v)
N_M = SM_JK0 + 4

Z8_G = 0  # gradient in z
Z8_GF = 1  # gradient of one component f in z
Z8_GPSI = 2  # ∇ψ, the gradient of the twist in z
Z8_GB = 3  # bending gradient in z' = (e0, e1, φ0, φ1) (copy, for the chain rule)
N_Z8 = 4
Z88_H = 0  # Hessian in z
Z88_HF = 1  # Σ w v·∇²κb over (e0, e1) (6 × 6 corner)
Z88_HM = 2  # ∇²m_ref over (e0, e1) (6 × 6 corner)
Z88_J = 3  # ∂z'/∂z of the vertex angles φ0, φ1 (chain rule)
Z88_T = 4  # scratch of the chain rule
N_Z88 = 5


@jit(inline="always")
def new_scratch():
    """Scratch arrays (V, M, Z8, Z88) for one thread of stencil evaluations."""
    return (np.empty((N_V, 3)), np.empty((N_M, 3, 3)), np.empty((N_Z8, N_Z)),
            np.empty((N_Z88, N_Z, N_Z)))


@jit(inline="always")
def stencil_params(par, B1a, B2a, B1b, B2b, Cbar, lbar, kbar, mbar, ref_old):
    """Fill par (N_PAR,) with one stencil's constants: bending stiffness B1 (against k1,
    bending about d1) and B2 (against k2, about d2) of edge i-1 (``a``) and edge i (``b``),
    the vertex twisting stiffness, Voronoi length, rest curvatures kbar (4,), rest twist and
    stored reference twist."""
    par[P_BEND] = B2a
    par[P_BEND + 1] = B1a
    par[P_BEND + 2] = B2b
    par[P_BEND + 3] = B1b
    par[P_CBAR] = Cbar
    par[P_LBAR] = lbar
    for k in range(4):
        par[P_KBAR + k] = kbar[k]
    par[P_MBAR] = mbar
    par[P_REF_OLD] = ref_old


@jit(inline="always")
def _stencil_edges(q11, e0, e1):
    """e0 = x_i − x_{i-1}, e1 = x_{i+1} − x_i from the stencil unknowns."""
    x0 = node_dof(0)
    x1 = node_dof(1)
    x2 = node_dof(2)
    for k in range(3):
        e0[k] = q11[x1 + k] - q11[x0 + k]
        e1[k] = q11[x2 + k] - q11[x1 + k]


@jit
def bend_twist_energy_local(q11, u, a, par, V, out_parts):
    """Energy of one stencil (no derivatives); arguments as in the module table.

    Adds bending to out_parts[PART_BEND] and twisting to out_parts[PART_TWIST]; returns the
    reference twist.
    """
    e0 = V[SV_E0]
    e1 = V[SV_E1]
    _stencil_edges(q11, e0, e1)
    n0 = norm3(e0)
    n1 = norm3(e1)
    kb = V[SV_KB]
    curvature_binormal(e0, e1, n0, n1, kb)
    lbar = par[P_LBAR]
    for j in range(2):
        VE = V[0:N_EV] if j == 0 else V[N_EV : 2 * N_EV]
        tj = VE[EV_T]
        nj = n0 if j == 0 else n1
        ej = e0 if j == 0 else e1
        for k in range(3):
            tj[k] = ej[k] / nj
        transport(u[j], tj, a[j], VE[EV_A])
        cross3(tj, VE[EV_A], VE[EV_A2])
    mref = reference_twist(V[EV_T], V[N_EV + EV_T], V[EV_A], V[N_EV + EV_A], par[P_REF_OLD],
                           V[SV_TMP])
    psi = q11[theta_dof(1)] - q11[theta_dof(0)] + mref
    eb = 0.0
    for j in range(2):
        VE = V[0:N_EV] if j == 0 else V[N_EV : 2 * N_EV]
        # the vertex frame: edge j's frame turned half the twist towards the other edge
        th = q11[theta_dof(j)] + (0.5 * psi if j == 0 else -0.5 * psi)
        m1 = VE[EV_M1]
        m2 = VE[EV_M2]
        material_frame(np.cos(th), np.sin(th), VE[EV_A], VE[EV_A2], m1, m2)
        d1 = dot3(kb, m2) - par[P_KBAR + 2 * j]
        d2 = -dot3(kb, m1) - par[P_KBAR + 2 * j + 1]
        eb += (par[P_BEND + 2 * j] * d1 * d1 + par[P_BEND + 2 * j + 1] * d2 * d2) / (4.0 * lbar)
    et = par[P_CBAR] * (psi - par[P_MBAR]) ** 2 / (2.0 * lbar)
    out_parts[PART_BEND] += eb
    out_parts[PART_TWIST] += et
    return mref


@jit
def bend_twist_grad_hess_local(q11, u, a, par, want_hess, g11, H11, V, M, Z8, Z88, out_parts):
    """Energy, gradient g11 (11,) and (if want_hess) Hessian H11 (11, 11) of one stencil.

    Arguments as in the module table. Adds the bending and twisting energies to
    out_parts[PART_BEND], out_parts[PART_TWIST]; returns the reference twist. See the module
    docstring for the formulas.
    """
    e0 = V[SV_E0]
    e1 = V[SV_E1]
    _stencil_edges(q11, e0, e1)
    n0 = norm3(e0)
    n1 = norm3(e1)
    kb = V[SV_KB]
    den = curvature_binormal(e0, e1, n0, n1, kb)
    th0 = q11[theta_dof(0)]
    th1 = q11[theta_dof(1)]
    lbar = par[P_LBAR]
    VE0 = V[0:N_EV]
    VE1 = V[N_EV : 2 * N_EV]
    ME0 = M[0:N_EM]
    ME1 = M[N_EM : 2 * N_EM]
    # the twist first: the bending frames are turned by ψ/2 (vertex angles φ0, φ1)
    for k in range(3):
        VE0[EV_T, k] = e0[k] / n0
        VE1[EV_T, k] = e1[k] / n1
    transport(u[0], VE0[EV_T], a[0], VE0[EV_A])
    transport(u[1], VE1[EV_T], a[1], VE1[EV_A])
    mref = reference_twist(VE0[EV_T], VE1[EV_T], VE0[EV_A], VE1[EV_A], par[P_REF_OLD], V[SV_TMP])
    psi = th1 - th0 + mref
    ph0 = th0 + 0.5 * psi
    ph1 = th1 - 0.5 * psi
    _edge_terms(e0, u[0], a[0], kb, np.cos(ph0), np.sin(ph0), VE0, ME0, want_hess)
    _edge_terms(e1, u[1], a[1], kb, np.cos(ph1), np.sin(ph1), VE1, ME1, want_hess)
    t0 = VE0[EV_T]
    t1 = VE1[EV_T]
    # ∂κb/∂e0 = (−2[e1]× − κb (|e1| t0 + e1)ᵀ)/D, ∂κb/∂e1 = (2[e0]× − κb (|e0| t1 + e0)ᵀ)/D
    Jk0 = M[SM_JK0]
    Jk1 = M[SM_JK1]
    dD0 = V[SV_DD0]
    dD1 = V[SV_DD1]
    for k in range(3):
        dD0[k] = n1 * t0[k] + e1[k]
        dD1[k] = n0 * t1[k] + e0[k]
    for k in range(3):
        for m in range(3):
            Jk0[k, m] = -kb[k] * dD0[m] / den
            Jk1[k, m] = -kb[k] * dD1[m] / den
    add_skew3(-2.0 / den, e1, Jk0)
    add_skew3(2.0 / den, e0, Jk1)
    g8 = Z8[Z8_G]
    gf = Z8[Z8_GF]
    H8 = Z88[Z88_H]
    Hf = Z88[Z88_HF]
    for k in range(N_Z):
        g8[k] = 0.0
        for m in range(N_Z):
            H8[k, m] = 0.0
    eb = 0.0
    # bending: four components f = σ κb·v, v ∈ {m2^0, m1^0, m2^1, m1^1}. Each adds
    # 2c (∇f ∇fᵀ + (f − f̄) ∇²f); the second-derivative parts are linear in v (and in its
    # derivatives), so they are accumulated with weights w = 2c (f − f̄) σ and applied once.
    vtot = V[SV_VTOT]
    Jacc = M[SM_JACC]
    Hacc = M[SM_HACC]
    dacc = V[SV_DACC]
    gacc = V[SV_GACC]
    for k in range(3):
        vtot[k] = 0.0
    for j in range(2):
        VE = VE0 if j == 0 else VE1
        ME = ME0 if j == 0 else ME1
        oj = Z_E0 if j == 0 else Z_E1
        othj = Z_TH0 if j == 0 else Z_TH1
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
                v = VE[EV_M2]
                dv = VE[EV_M1]
                dsg = -1.0
                gv = VE[EV_GM2]
                gdv = VE[EV_GM1]
                Jv = ME[EM_JM2]
                Hv = ME[EM_HM2]
            else:
                sig = -1.0
                v = VE[EV_M1]
                dv = VE[EV_M2]
                dsg = 1.0
                gv = VE[EV_GM1]
                gdv = VE[EV_GM2]
                Jv = ME[EM_JM1]
                Hv = ME[EM_HM1]
            coef = par[P_BEND + 2 * j + comp] / (4.0 * lbar)
            df = sig * dot3(kb, v) - par[P_KBAR + 2 * j + comp]
            eb += coef * df * df
            # gradient of κb·v: Jκᵀ v (e0, e1) + ∇_e(κb·v) (e_j) + κb·∂v/∂θ (θ_j)
            for k in range(N_Z):
                gf[k] = 0.0
            matTvec3(Jk0, v, gf[Z_E0 : Z_E0 + 3])
            matTvec3(Jk1, v, gf[Z_E1 : Z_E1 + 3])
            for m in range(3):
                gf[oj + m] += gv[m]
            gf[othj] = dsg * dot3(kb, dv)
            w = 2.0 * coef * df * sig
            for k in range(N_Z):
                g8[k] += w * gf[k]
            if want_hess:
                c2 = 2.0 * coef
                for k in range(N_Z):
                    gk = c2 * gf[k]
                    for m in range(N_Z):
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
                ok = Z_E0 if kk == 0 else Z_E1
                for p in range(3):
                    for r in range(3):
                        c = Jk[0, p] * Jacc[0, r] + Jk[1, p] * Jacc[1, r] + Jk[2, p] * Jacc[2, r]
                        H8[ok + p, oj + r] += c
                        H8[oj + r, ok + p] += c
                    c = Jk[0, p] * dacc[0] + Jk[1, p] * dacc[1] + Jk[2, p] * dacc[2]
                    H8[ok + p, othj] += c
                    H8[othj, ok + p] += c
            for p in range(3):
                for r in range(3):
                    H8[oj + p, oj + r] += Hacc[p, r]
                H8[oj + p, othj] += gacc[p]
                H8[othj, oj + p] += gacc[p]
            H8[othj, othj] += thth
    if want_hess:
        # Σ w v_k ∇²κb_k over (e0, e1), once for all four components
        _kappa_hess_contract(vtot, kb, Jk0, Jk1, dD0, dD1, t0, t1, n0, n1, den, Hf,
                             V[SV_JV0], V[SV_JV1])
        for p in range(6):
            for r in range(6):
                H8[p, r] += Hf[p, r]
    # ∇ψ and ∇²ψ (= ∇²m_ref, (e0, e1) only): m_ref's gradient as in the module docstring
    gpsi = Z8[Z8_GPSI]
    lam0 = VE0[EV_LAM]
    lam1 = VE1[EV_LAM]
    for m in range(3):
        gpsi[Z_E0 + m] = kb[m] / (2.0 * n0) + lam0[m]
        gpsi[Z_E1 + m] = kb[m] / (2.0 * n1) - lam1[m]
    gpsi[Z_TH0] = -1.0
    gpsi[Z_TH1] = 1.0
    Hm = Z88[Z88_HM]
    if want_hess:
        Jl0 = ME0[EM_JLAM]
        Jl1 = ME1[EM_JLAM]
        for p in range(3):
            for r in range(3):
                Hm[Z_E0 + p, Z_E0 + r] = (Jk0[p, r] / (2.0 * n0) - kb[p] * t0[r] / (2.0 * n0 * n0)
                                          + Jl0[p, r])
                Hm[Z_E0 + p, Z_E1 + r] = Jk1[p, r] / (2.0 * n0)
                Hm[Z_E1 + p, Z_E0 + r] = Jk0[p, r] / (2.0 * n1)
                Hm[Z_E1 + p, Z_E1 + r] = (Jk1[p, r] / (2.0 * n1) - kb[p] * t1[r] / (2.0 * n1 * n1)
                                          - Jl1[p, r])
    _vertex_angle_chain(g8, H8, gpsi, Hm, Z8[Z8_GB], Z88[Z88_J], Z88[Z88_T], want_hess)
    # twisting
    ct = par[P_CBAR] / (2.0 * lbar)
    dpsi = psi - par[P_MBAR]
    et = ct * dpsi * dpsi
    for k in range(N_Z):
        g8[k] += 2.0 * ct * dpsi * gpsi[k]
    if want_hess:
        for p in range(6):
            for r in range(6):
                H8[p, r] += 2.0 * ct * dpsi * Hm[p, r]
        for k in range(N_Z):
            for m in range(N_Z):
                H8[k, m] += 2.0 * ct * gpsi[k] * gpsi[m]
    out_parts[PART_BEND] += eb
    out_parts[PART_TWIST] += et
    _z_to_local(g8, H8, g11, H11, want_hess)
    return mref


@jit
def _vertex_angle_chain(g8, H8, gpsi, Hm, gb, J, T, want_hess):
    """Chain rule from the bending variables z' = (e0, e1, φ0, φ1) to z = (e0, e1, θ0, θ1).

    The bending frames sit at the vertex angles φ0 = θ0 + ψ/2, φ1 = θ1 − ψ/2 (ψ the twist), so
    ∇φ_j = e_{θj} ± ∇ψ/2 and ∇²φ_j = ±∇²ψ/2. On entry g8, H8 hold the bending gradient and
    Hessian in z'; on exit in z: g ← Jᵀ g', H ← Jᵀ H' J + (g'_φ0 − g'_φ1) ∇²ψ/2. gpsi (8,) ∇ψ,
    Hm (8, 8) ∇²ψ in its (e0, e1) corner; gb (8,), J, T (8, 8) scratch.
    """
    for k in range(N_Z):
        gb[k] = g8[k]
        for m in range(N_Z):
            J[k, m] = 1.0 if k == m else 0.0
    for m in range(N_Z):
        J[Z_TH0, m] = 0.5 * gpsi[m]
        J[Z_TH1, m] = -0.5 * gpsi[m]
    J[Z_TH0, Z_TH0] += 1.0
    J[Z_TH1, Z_TH1] += 1.0
    for k in range(N_Z):
        acc = 0.0
        for m in range(N_Z):
            acc += J[m, k] * gb[m]
        g8[k] = acc
    if not want_hess:
        return
    for k in range(N_Z):
        for m in range(N_Z):
            acc = 0.0
            for r in range(N_Z):
                acc += H8[k, r] * J[r, m]
            T[k, m] = acc
    w = 0.5 * (gb[Z_TH0] - gb[Z_TH1])
    for k in range(N_Z):
        for m in range(N_Z):
            acc = 0.0
            for r in range(N_Z):
                acc += J[r, k] * T[r, m]
            H8[k, m] = acc
    for p in range(6):
        for r in range(6):
            H8[p, r] += w * Hm[p, r]


@jit
def _kappa_hess_contract(v, kb, Jk0, Jk1, dD0, dD1, t0, t1, n0, n1, den, out, jv0, jv1):
    """out[0:6, 0:6] = Σ_k v_k ∇²κb_k over (e0, e1); jv0, jv1: (3,) scratch.

    ∇²κb_k = (∇²N_k − ∇κb_k ∇Dᵀ − ∇D ∇κb_kᵀ − κb_k ∇²D)/D with N = 2 e0 × e1,
    D = |e0||e1| + e0·e1.
    """
    vk = dot3(v, kb)
    for p in range(6):
        for r in range(6):
            out[p, r] = 0.0
    matTvec3(Jk0, v, jv0)  # (∂κb/∂e0)ᵀ v
    matTvec3(Jk1, v, jv1)
    for p in range(3):
        for r in range(3):
            out[Z_E0 + p, Z_E0 + r] -= jv0[p] * dD0[r] + dD0[p] * jv0[r]
            out[Z_E1 + p, Z_E1 + r] -= jv1[p] * dD1[r] + dD1[p] * jv1[r]
            x01 = jv0[p] * dD1[r] + dD0[p] * jv1[r]
            out[Z_E0 + p, Z_E1 + r] -= x01
            out[Z_E1 + r, Z_E0 + p] -= x01
    # ∇²D blocks
    for p in range(3):
        for r in range(3):
            dpr = 1.0 if p == r else 0.0
            out[Z_E0 + p, Z_E0 + r] -= vk * n1 * (dpr - t0[p] * t0[r]) / n0
            out[Z_E1 + p, Z_E1 + r] -= vk * n0 * (dpr - t1[p] * t1[r]) / n1
            out[Z_E0 + p, Z_E1 + r] -= vk * (t0[p] * t1[r] + dpr)
            out[Z_E1 + r, Z_E0 + p] -= vk * (t0[p] * t1[r] + dpr)
    # ∇²N: (e0, e1) block = −2[v]×, (e1, e0) block = 2[v]×
    add_skew3(-2.0, v, out[Z_E0 : Z_E0 + 3, Z_E1 : Z_E1 + 3])
    add_skew3(2.0, v, out[Z_E1 : Z_E1 + 3, Z_E0 : Z_E0 + 3])
    for p in range(6):
        for r in range(6):
            out[p, r] /= den


@jit
def _z_to_local(g8, H8, g11, H11, want_hess):
    """Map derivatives in z = (e0, e1, θ0, θ1) to the 11 stencil unknowns.

    Local unknowns (:mod:`.layout` with node/edge indices 0, 1, 2 of the stencil): x_{i-1},
    θ0, x_i, θ1, x_{i+1}; e0 = x_i − x_{i-1}, e1 = x_{i+1} − x_i, so the node blocks are
    (−E0, E0 − E1, E1).
    """
    x0 = node_dof(0)
    x1 = node_dof(1)
    x2 = node_dof(2)
    for k in range(3):
        g11[x0 + k] = -g8[Z_E0 + k]
        g11[x1 + k] = g8[Z_E0 + k] - g8[Z_E1 + k]
        g11[x2 + k] = g8[Z_E1 + k]
    g11[theta_dof(0)] = g8[Z_TH0]
    g11[theta_dof(1)] = g8[Z_TH1]
    if not want_hess:
        return
    for p in range(3):
        for r in range(3):
            h00 = H8[Z_E0 + p, Z_E0 + r]
            h01 = H8[Z_E0 + p, Z_E1 + r]
            h10 = H8[Z_E1 + p, Z_E0 + r]
            h11 = H8[Z_E1 + p, Z_E1 + r]
            H11[x0 + p, x0 + r] = h00
            H11[x0 + p, x1 + r] = -h00 + h01
            H11[x0 + p, x2 + r] = -h01
            H11[x1 + p, x0 + r] = -h00 + h10
            H11[x1 + p, x1 + r] = h00 - h01 - h10 + h11
            H11[x1 + p, x2 + r] = h01 - h11
            H11[x2 + p, x0 + r] = -h10
            H11[x2 + p, x1 + r] = h10 - h11
            H11[x2 + p, x2 + r] = h11
    for jt in range(2):
        pt = theta_dof(jt)  # local index of θ_jt
        zt = Z_TH0 if jt == 0 else Z_TH1
        for r in range(3):
            r0 = H8[zt, Z_E0 + r]
            r1 = H8[zt, Z_E1 + r]
            H11[pt, x0 + r] = -r0
            H11[pt, x1 + r] = r0 - r1
            H11[pt, x2 + r] = r1
            H11[x0 + r, pt] = -r0
            H11[x1 + r, pt] = r0 - r1
            H11[x2 + r, pt] = r1
        for ju in range(2):
            H11[pt, theta_dof(ju)] = H8[zt, Z_TH0 if ju == 0 else Z_TH1]
