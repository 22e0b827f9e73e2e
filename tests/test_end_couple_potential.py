"""The axial part of an end couple is a potential of the end frame in 3-D: −(M·t₀)ψ, ψ the
angle of the end director d1 from the minimal-rotation transport of a fixed u₀ ⊥ t₀ to the
end tangent (derod.energy.end_couples). Checked here independently of derod's formula: ψ
is computed by Rodrigues rotations, and the gradient and Hessian by Taylor remainders."""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy.rod_energy import RodEnergy, couple_tangents
from derod.model.boundary import Boundary, End
from derod.model.rod import Rod


def _rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minimal rotation taking the unit vector a to the unit vector b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(a @ b)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _psi(rod: Rod, t0: np.ndarray, u0: np.ndarray) -> float:
    """The angle about the end tangent t from P(t₀→t)u₀ to the end director d1."""
    d1 = rod.material_frame()[0][-1]
    e = rod.nodes[-1] - rod.nodes[-2]
    t = e / np.linalg.norm(e)
    w = _rotation(t0, t) @ u0
    return float(np.arctan2(np.cross(w, d1) @ t, w @ d1))


def _cantilever(n: int = 12, side: str = "end"):
    couple = (0.6, -0.4, 1.2)
    if side == "end":
        bnd = Boundary(End("clamp"), End("free", couple=couple))
    else:
        bnd = Boundary(End("free", couple=(0.5, 0.3, -1.0)), End("clamp"))
    rod = Rod.straight(1.0, n, 1.0, 0.8, boundary=bnd)
    couple_tangents(rod, bnd)
    return rod, bnd, np.asarray(couple)


def _moved(rod: Rod, rng, size: float) -> Rod:
    """The rod with its free nodes and angles moved by a smooth random step, frames refreshed
    (a new chart)."""
    out = rod.copy()
    s = np.linspace(0.0, 1.0, rod.n_nodes)[:, None] ** 2
    out.nodes[2:] += size * (s[2:] * rng.standard_normal(3) + s[2:] ** 2 * rng.standard_normal(3))
    out.theta[1:] += size * rng.standard_normal() * np.linspace(0.0, 1.0, rod.n_edges - 1)
    out.refresh_frames()
    return out


def test_the_axial_couple_is_the_potential_of_the_end_frame_along_a_loop():
    """A loop of finite steps away from t₀, each taken in the chart of the state it starts
    from: the load energy difference of every step is exactly −(M·t₀)Δψ (so their sum over
    the loop is −(M·t₀)(ψ_end − ψ_start), whatever the path). The old −(M·t₀)θ missed the
    holonomy Ω(t₀, t_ref, t) of the transported reference frame, and Newton converged only
    linearly (factor ≈ 0.3 per iteration on a helix under its wrench). A couple along t₀ has
    no bending part."""
    rng = np.random.default_rng(4)
    ma = 1.3
    bnd = Boundary(End("clamp"), End("free", couple=(0.0, 0.0, ma)))
    rod = Rod.straight(1.0, 12, 1.0, 0.8, boundary=bnd)
    couple_tangents(rod, bnd)
    t0 = np.array([0.0, 0.0, 1.0])
    u0 = np.array([1.0, 0.0, 0.0])
    en = RodEnergy(rod, bnd)
    state = _moved(rod, rng, 0.3)  # end tangent well off t₀
    worst = 0.0
    for _ in range(6):
        nxt = _moved(state, rng, 0.1)  # frames transported from state's: state's chart
        en.rod = state
        dv = en.evaluate(nxt.q, 0).work - en.evaluate(state.q, 0).work
        exact = -ma * (_psi(nxt, t0, u0) - _psi(state, t0, u0))
        worst = max(worst, abs(dv - exact))
        assert abs(exact) > 1e-3  # the steps turn the end frame
        state = nxt
    assert worst < 1e-12, worst


@pytest.mark.parametrize("side", ["end", "start"])
def test_end_couple_gradient_and_hessian_taylor_slopes(side):
    """Taylor remainders of the full energy with an oblique couple on a free end (or start) at a
    bent, twisted state whose end tangent is off t₀: slope 2 for the gradient, 3 for the
    Hessian."""
    rng = np.random.default_rng(7)
    rod, bnd, _ = _cantilever(side=side)
    state = rod.copy()
    z = state.nodes[:, 2].copy()
    state.nodes[:, 0] += 0.3 * (z - 0.5) ** 2  # a smooth bend that tilts both end edges
    state.nodes[:, 1] -= 0.2 * (z - 0.4) ** 3
    for _ in range(2):  # two charts away from the model: the reference tangent off t₀
        state.nodes += 0.01 * rng.standard_normal(state.nodes.shape)
        state.theta += 0.2 * rng.standard_normal(state.theta.shape)
        state.refresh_frames()
    t_ref = state.ref_tangents[0 if side == "start" else -1]
    assert np.linalg.norm(t_ref - np.asarray(couple_tangents(rod, bnd)[side])) > 0.05
    en = RodEnergy(state, bnd)
    q = state.q
    ev = en.evaluate(q, 2)
    e0, g0 = ev.energy, ev.grad.copy()
    from derod.energy.rod_energy import dense_from_band

    H = dense_from_band(ev.hband)
    d = rng.standard_normal(q.size)
    eps = np.array([2e-4, 1e-4, 5e-5, 2.5e-5])
    r1, r2 = [], []
    for h in eps:
        ev_h = en.evaluate(q + h * d, 1)
        r1.append(abs(ev_h.energy - e0 - h * g0 @ d))
        r2.append(np.linalg.norm(ev_h.grad - g0 - h * H @ d))
    s1 = np.polyfit(np.log(eps), np.log(r1), 1)[0]
    s2 = np.polyfit(np.log(eps), np.log(r2), 1)[0]
    assert s1 > 1.9 and s2 > 1.9, (s1, s2)
    r3 = []
    for h in eps:
        r3.append(abs(en.evaluate(q + h * d, 0).energy - e0 - h * g0 @ d
                      - 0.5 * h * h * d @ H @ d))
    s3 = np.polyfit(np.log(eps), np.log(r3), 1)[0]
    assert s3 > 2.9, s3
