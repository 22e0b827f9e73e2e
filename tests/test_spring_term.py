"""A term that couples distant unknowns, added the way a contributor would: a linear spring
tying two nodes of a rod, written in this one file against derod/energy/term.py and
registered with one line. Its Hessian is not banded, so the solvers, the inertia (Morse
index) and the spectrum must go through the band + coupling linear algebra.

Checks: the spring's gradient and Hessian (Taylor slopes 2 and 3, total energy), the Newton
equilibrium against the closed-form compression of the tied segment, and the Morse index
against a dense ``numpy.linalg.eigh`` of the full Hessian on the free unknowns.
"""

from __future__ import annotations

import numpy as np

from derod import Boundary, End, Rod, relax
from derod.analysis.spectrum import free_hessian, spectrum
from derod.energy.free_dofs import free_dofs
from derod.energy.linalg import Hessian
from derod.energy.registry import register
from derod.energy.rod_energy import RodEnergy
from derod.energy.term import Coupling, Term
from derod.kernels.layout import node_slice

SPRINGS = "springs"  # rod.meta key: [(node a, node b, stiffness k, rest length)]


class Springs(Term):
    """Linear springs between node pairs: E = Σ k (|x_a − x_b| − ℓ₀)² / 2."""

    name = "springs"
    parts = ("springs",)

    def __init__(self, springs):
        self.springs = [(int(a), int(b), float(k), float(l0)) for a, b, k, l0 in springs]

    def _local(self, q, a, b, k, l0):
        d = q[node_slice(a)] - q[node_slice(b)]
        ell = float(np.linalg.norm(d))
        u = d / ell
        g = k * (ell - l0) * u  # ∂E/∂x_a = −∂E/∂x_b
        K = k * (np.outer(u, u) + (1.0 - l0 / ell) * (np.eye(3) - np.outer(u, u)))
        return 0.5 * k * (ell - l0) ** 2, g, K

    def add(self, rod, q, want, grad, hband, parts):
        e = 0.0
        for a, b, k, l0 in self.springs:
            ea, g, _ = self._local(q, a, b, k, l0)
            e += ea
            if want >= 1:
                grad[node_slice(a)] += g
                grad[node_slice(b)] -= g
        parts["springs"] = parts.get("springs", 0.0) + e

    def coupling(self, rod, q):
        blocks = []
        for a, b, k, l0 in self.springs:
            _, _, K = self._local(q, a, b, k, l0)
            dofs = np.r_[np.arange(node_slice(a).start, node_slice(a).stop),
                         np.arange(node_slice(b).start, node_slice(b).stop)]
            blocks.append(Coupling.block(dofs, np.block([[K, -K], [-K, K]])))
        return Coupling.join(blocks)


@register
def build(rod, boundary):
    springs = rod.meta.get(SPRINGS)
    return Springs(springs) if springs else None


# ---------------------------------------------------------------------------- the tests
TAYLOR_H = 1e-2 * 2.0 ** -np.arange(6)


def _slope(r) -> float:
    return float(np.polyfit(np.log(TAYLOR_H[-3:]), np.log(r[-3:]), 1)[0])


def _rod(n=40, k=500.0, l0=0.3, EA=1e4):
    b = Boundary(End("clamp"), End("free"))
    rod = Rod.straight(1.0, n, 1.0, 1.0, EA, boundary=b)
    a, c = n // 4, 3 * n // 4
    rod.meta[SPRINGS] = [(a, c, k, l0)]
    return rod, b, a, c


def test_spring_gradient_and_hessian_taylor_slopes():
    rod, b, a, c = _rod(n=16)
    rng = np.random.default_rng(7)
    rod.nodes += 0.02 * rng.standard_normal(rod.nodes.shape)
    rod.theta += 0.05 * rng.standard_normal(rod.theta.shape)
    en = RodEnergy(rod, b)
    assert [t.name for t in en.terms][-1] == "springs"
    q = rod.q
    ev = en.evaluate(q, 2)
    assert ev.coupling is not None and "springs" in ev.parts
    E0, g0 = ev.energy, ev.grad.copy()
    H = Hessian(ev.hband.copy(), ev.coupling).dense()
    v = rng.standard_normal(q.size)
    r2 = np.array([abs(en.evaluate(q + h * v, 0).energy - E0 - h * g0 @ v) for h in TAYLOR_H])
    r3 = np.array([abs(en.evaluate(q + h * v, 0).energy - E0 - h * g0 @ v
                       - 0.5 * h * h * v @ H @ v) for h in TAYLOR_H])
    assert _slope(r2) > 1.9 and _slope(r3) > 2.9
    # the spring's own part: the tied nodes' block is outside the band (|a − c| > 10 dofs)
    dofs = np.r_[np.arange(node_slice(a).start, node_slice(a).stop),
                 np.arange(node_slice(c).start, node_slice(c).stop)]
    assert dofs.max() - dofs.min() > 10
    assert np.max(np.abs(H[np.ix_(dofs[:3], dofs[3:])])) > 0


def test_spring_newton_equilibrium_and_dense_morse_index():
    n, k, l0, EA = 40, 500.0, 0.3, 1e4
    rod, b, a, c = _rod(n, k, l0, EA)
    res = relax(rod, b, "newton")
    assert res.success, res.message
    x = res.rod.nodes
    # closed form: only the tied segment carries the spring force F = k (ℓ − ℓ₀) as a
    # compression, so ℓ = ℓ_r (1 − F/EA) with ℓ_r its rest length: ℓ = ℓ_r (1 + k ℓ₀/EA) /
    # (1 + k ℓ_r/EA); the rest of the rod keeps its rest length and stays straight
    ell_r = float(np.sum(rod.rest_lengths[a:c]))
    ell = ell_r * (1 + k * l0 / EA) / (1 + k * ell_r / EA)
    assert abs(float(np.linalg.norm(x[c] - x[a])) - ell) < 1e-9
    assert np.max(np.abs(x[:, :2])) < 1e-9  # straight (the state is a symmetric saddle)
    assert res.energy_parts["springs"] > 0
    # the Morse index and the lowest eigenvalues of the layer against the dense spectrum
    H, _, free = free_hessian(res.rod, b)
    w = np.linalg.eigvalsh(H.dense())
    Hd = H.dense()
    # the dense matrix is the full Hessian on the free unknowns: rebuild it independently
    r = res.rod.copy()
    r.refresh_frames()
    ev = RodEnergy(r, b).evaluate(r.q, 2)
    from derod.energy.rod_energy import dense_from_band

    full = dense_from_band(ev.hband)
    np.add.at(full, (ev.coupling.rows, ev.coupling.cols), ev.coupling.vals)
    idx = free.index
    np.testing.assert_allclose(Hd, full[np.ix_(idx, idx)], rtol=0, atol=1e-9 * np.abs(full).max())
    gaps = [i for i in range(10) if w[i + 1] - w[i] > 1e-6 * abs(w).max()]
    for shift in [0.0, -1.0] + [0.5 * (w[i] + w[i + 1]) for i in gaps]:
        assert H.inertia(shift)[0] == int(np.sum(w < shift))
    sp = spectrum(res.rod, b, k=4, mass_weighted=False)
    assert sp.morse_index == int(np.sum(w < -sp.zero_window))
    np.testing.assert_allclose(sp.eigenvalues, w[:4], rtol=1e-7, atol=1e-9 * abs(w).max())


def test_the_index_and_the_solves_need_the_coupling():
    """The spring compresses the tied segment. Its transverse stiffness k (1 − ℓ₀/ℓ) > 0 acts
    between the far nodes, outside the band, and offsets the compression's geometric
    softening there: with k = 100 the straight state is stable (index 0, dense count) though
    the band alone has two negative directions; with k = 500 it is a saddle. Solves (Cholesky
    when positive definite, LU with the Woodbury correction otherwise) agree with dense."""
    for k, stable in ((100.0, True), (500.0, False)):
        rod, b, a, c = _rod(40, k, 0.3, 1e4)
        res = relax(rod, b, "newton")
        assert res.success, res.message
        H, _, free = free_hessian(res.rod, b)
        w = np.linalg.eigvalsh(H.dense())
        neg = int(np.sum(w < 0))
        assert H.inertia(0.0) == (neg, 0) and (neg == 0) == stable
        wb = np.linalg.eigvalsh(Hessian(H.band).dense())
        assert Hessian(H.band).inertia(0.0)[0] == int(np.sum(wb < 0)) > neg
        assert spectrum(res.rod, b, k=3).morse_index == neg
        rhs = np.linspace(-1.0, 1.0, free.size)
        x = np.linalg.solve(H.dense(), rhs)
        got, pd = H.solve(rhs)
        assert pd == stable
        np.testing.assert_allclose(got, x, rtol=0, atol=1e-8 * np.abs(x).max())
        assert (H.cholesky_solve(rhs) is None) == (not stable)
        assert free_dofs(b, 40).range is not None
