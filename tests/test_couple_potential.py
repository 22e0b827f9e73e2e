"""The axial part of an end couple is a potential in 3-D (docs/physics.md §4, End loads).

V_axial = −(M·t₀) ψ, ψ the angle about the end tangent t from P_{t₀→t}(d1₀) to the end
director d1, ψ = θ + δ(e) (:meth:`derod.energy.end_couples.EndCouple.twist`). Checks: δ's
gradient and Hessian (Taylor slopes 2 and 3) at end rotations up to 150°, with the stored
reference frame refreshed and not; the whole energy's; the moment it exerts on a rigid
rotation of the end edge, A (t₀ + t)/(1 + t₀·t), derived here; the work around closed loops of
end-edge configurations (zero, where the old −(M·t₀)θ gives A times the enclosed solid angle);
NaN, never a number, at t = −t₀.
"""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy.end_couples import EndCouple
from derod.energy.rod_energy import RodEnergy, dense_from_band
from derod.kernels.layout import node_slice, theta_dof
from derod.model.boundary import Boundary, End
from derod.model.rod import Rod

TAYLOR_H = 1e-2 * 2.0 ** -np.arange(7)


def _slope(r) -> float:
    return float(np.polyfit(np.log(TAYLOR_H[-3:]), np.log(r[-3:]), 1)[0])


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _rot(axis, angle):
    """Rodrigues' rotation matrix about the unit ``axis`` by ``angle`` (rad)."""
    k = _unit(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def _transport(v, t, x):
    """P_{v→t}(x) written here: the rotation about v × t by the angle between v and t."""
    b = np.cross(v, t)
    if np.linalg.norm(b) < 1e-15:
        return x.copy()
    return _rot(b, np.arccos(np.clip(v @ t, -1, 1))) @ x


def _angle(a, b, axis):
    return float(np.arctan2(np.cross(a, b) @ axis, a @ b))


def _normal(rng, t):
    w = rng.standard_normal(3)
    return _unit(w - (w @ t) * t)


def _case(rng, beta, refreshed):
    """(couple, e, u, a): t₀ random, the edge e at angle ``beta`` from t₀, its stored frame
    (u, a) at t (refreshed) or 40° away from it."""
    t0 = _unit(rng.standard_normal(3))
    c = EndCouple(1.3 * t0 + 0.7 * _normal(rng, t0), t0, 1.0)
    t = _rot(_normal(rng, t0), beta) @ t0
    e = rng.uniform(0.5, 2.0) * t
    u = t if refreshed else _rot(_normal(rng, t), np.radians(40)) @ t
    return c, e, u, _normal(rng, u)


@pytest.mark.parametrize("refreshed", [True, False], ids=["refreshed", "not refreshed"])
@pytest.mark.parametrize("beta_deg", [0.0, 30.0, 120.0, 150.0])
def test_reference_twist_to_the_transported_frame_taylor_slopes(beta_deg, refreshed):
    rng = np.random.default_rng(int(beta_deg) + 7 * refreshed)
    for _ in range(3):
        c, e, u, a = _case(rng, np.radians(beta_deg), refreshed)
        # the value: the angle from P_{t₀→t}(d1₀) to P_{u→t}(a), with this file's transport
        t = _unit(e)
        d0, g, H = c.twist(e, u, a, 2)
        assert abs(d0 - _angle(_transport(c.t0, t, c.d0), _transport(u, t, a), t)) < 1e-12
        assert np.max(np.abs(H - H.T)) < 1e-12 * max(1.0, np.max(np.abs(H)))  # δ is a function
        if beta_deg == 0.0 and refreshed:
            # u = t₀: both directors come by the same transport, δ is constant (the old
            # chart's Hessian about the state t = t₀, hence the same stability thresholds)
            assert np.max(np.abs(g)) < 1e-15 and np.max(np.abs(H)) < 1e-15
            continue
        v = rng.standard_normal(3)
        r1, r2 = [], []
        for h in TAYLOR_H:
            dh = c.twist(e + h * v, u, a, 0)[0]
            r1.append(abs(dh - d0 - h * g @ v))
            r2.append(abs(dh - d0 - h * g @ v - 0.5 * h * h * v @ H @ v))
        assert _slope(r1) > 1.9 and _slope(r2) > 2.9, (r1, r2)
        assert abs(g @ e) < 1e-12 * np.linalg.norm(g) + 1e-15  # stretching changes nothing


def _end_state(rod, R, spin=0.0):
    """q of ``rod`` with its last edge rigidly rotated by R about its inner node, the end
    director turned with it and then by ``spin`` about the new tangent: θ is read in the
    chart of the rod's stored frame, nearest its current value."""
    q = rod.q
    n = rod.n_edges
    x0, x1 = rod.nodes[n - 1], rod.nodes[n]
    d1 = rod.material_frame()[0][n - 1]
    t_new = _unit(R @ (x1 - x0))
    q[node_slice(n)] = x0 + R @ (x1 - x0)
    A = _transport(rod.ref_tangents[n - 1], t_new, rod.ref_directors[n - 1])
    th = float(rod.theta[n - 1])
    new = _angle(A, _rot(t_new, spin) @ R @ d1, t_new)
    q[theta_dof(n - 1)] = th + float(np.angle(np.exp(1j * (new - th))))
    return q


@pytest.mark.parametrize("beta_deg", [0.0, 60.0, 120.0])
def test_axial_couple_moment_is_along_the_bisector(beta_deg):
    """Rigid rotations of the end edge and its director by ω: ψ is equivariant under
    rotations about t₀ except for the fixed d1₀ (δψ = ω·t₀) and changes by the spin about t
    (δψ = ω·t); about t₀ × t the transported frame turns with the edge (δψ = 0). So
    δV = −m·ω with m = A (t₀ + t)/(1 + t₀·t): A along both t₀ and t (the semi-tangential
    couple's A (t₀ + t)/2 to first order in the end rotation)."""
    n = 8
    rod = Rod.straight(1.0, n, 1.0, 1.0, boundary=Boundary(End("clamp"), End("free")))
    A = 0.9
    bnd = Boundary(End("clamp"), End("free", couple=(0.0, 0.0, A)))  # t₀ = z
    en = RodEnergy(rod, bnd)
    en.evaluate(rod.q, 0)  # records t₀ on the straight rod
    t0 = np.array(rod.meta["couple_tangents"]["end"])
    # bend the end edge by β about x, then refresh (the chart follows the rod)
    q = _end_state(rod, _rot([1, 0, 0], np.radians(beta_deg)))
    rod.set_q(q)
    rod.refresh_frames()
    t = rod.tangents()[-1]
    m = A * (t0 + t) / (1.0 + t0 @ t)
    base = RodEnergy(rod, Boundary(End("clamp"), End("free"))).evaluate(rod.q, 0).energy
    V0 = en.evaluate(rod.q, 0).energy - base
    rng = np.random.default_rng(3)
    for _ in range(3):
        w = _unit(rng.standard_normal(3))
        slopes = []
        for h in (1e-4, -1e-4):
            qh = _end_state(rod, _rot(w, h))
            plain = RodEnergy(rod, Boundary(End("clamp"), End("free")))
            slopes.append((en.evaluate(qh, 0).energy - plain.evaluate(qh, 0).energy - V0) / h)
        dV = 0.5 * (slopes[0] + slopes[1])
        assert abs(dV - (-m @ w)) < 1e-7, (dV, -m @ w)


def _loop(s, tilt, gamma, director):
    """End tangent on a cone of half angle γ about an axis tilted from t₀ = z, and a director
    (both 1-periodic in s): a loop of vectors projected normal to t ("projected"), or the
    transport of x̂ from t₀ turned by 0.3 sin 2πs about t ("transported")."""
    t0 = np.array([0.0, 0.0, 1.0])
    axis = _rot([1, 0, 0], tilt) @ t0
    side = _unit(np.cross(axis, [0.3, 1.0, 0.0]))
    t = _rot(axis, 2 * np.pi * s) @ (_rot(side, gamma) @ axis)
    if director == "transported":
        return t, _rot(t, 0.3 * np.sin(2 * np.pi * s)) @ _transport(t0, t, np.eye(3)[0])
    w = np.array([1.0, 0.2 * np.sin(2 * np.pi * s), 0.3 * np.cos(4 * np.pi * s)])
    return t, _unit(w - (w @ t) * t)


@pytest.mark.parametrize("tilt_deg, gamma_deg, director", [
    (50.0, 40.0, "projected"), (100.0, 60.0, "projected"), (0.0, 120.0, "transported")])
def test_work_around_a_closed_loop_of_end_configurations_vanishes(tilt_deg, gamma_deg,
                                                                 director):
    """Integrate the generalized force of V_axial along a closed loop of end-edge states
    (t, d1), in the chart of a reference frame transported in time (refreshed every step, as
    the solvers do): the work of −(M·t₀)ψ vanishes to O(ds²); that of the old −(M·t₀)θ is
    A times the holonomy of the loop, the solid angle Ω = 2π(1 − cos γ) its tangent encloses
    (a circular cone). The third loop (Ω = 3π) takes δ through ±π, where its value wraps by
    2π: the gradient, integrated here, is continuous there."""
    A = 1.3
    t0 = np.array([0.0, 0.0, 1.0])
    c = EndCouple(A * t0, t0, 1.0)
    tilt, gamma = np.radians(tilt_deg), np.radians(gamma_deg)
    works = {}
    for k in (400, 800):
        s = np.linspace(0.0, 1.0, k + 1)
        t, d1 = _loop(0.0, tilt, gamma, director)
        u, a = t, _normal(np.random.default_rng(0), t)  # stored frame
        ell = 1.7
        W_new = W_old = 0.0
        theta = _angle(a, d1, t)
        for s1 in s[1:]:
            t1, d11 = _loop(s1, tilt, gamma, director)
            A1 = _transport(u, t1, a)
            theta1 = theta + np.angle(np.exp(1j * (_angle(A1, d11, t1) - theta)))
            dq_e, dq_th = ell * (t1 - t), theta1 - theta
            g0 = c.twist(ell * t, u, a, 1)[1]
            g1 = c.twist(ell * t1, u, a, 1)[1]
            W_new += -A * (0.5 * (g0 + g1) @ dq_e + dq_th)  # trapezoid of −A ∇ψ·dq
            W_old += -A * dq_th
            u, a, t, d1, theta = t1, A1, t1, d11, theta1  # refresh: time transport
        works[k] = W_new
    # O(ds²): the trapezoid rule's error (ratio 4 per halving)
    assert abs(works[800]) < 2e-4 * A and 3.5 < works[400] / works[800] < 4.5, works
    # the old form's work: A Ω (θ is continuous; the geodesic polygon's area is Ω to 1e-5)
    omega = 2 * np.pi * (1 - np.cos(gamma))
    assert abs(abs(W_old) / (A * omega) - 1) < 1e-4, (W_old, A * omega)


def test_reversed_end_tangent_is_nan_never_a_number():
    t0 = np.array([0.0, 0.0, 1.0])
    c = EndCouple(np.array([0.0, 0.0, 1.0]), t0, 1.0)
    d, g, H = c.twist(np.array([0.0, 0.0, -0.5]), t0, np.array([1.0, 0.0, 0.0]), 2)
    assert np.isnan(d) and np.isnan(g).all() and np.isnan(H).all()
    n = 6
    rod = Rod.straight(1.0, n, 1.0, 1.0, boundary=Boundary(End("clamp"), End("free")))
    en = RodEnergy(rod, Boundary(End("clamp"), End("free", couple=(0.0, 0.0, 1.0))))
    en.evaluate(rod.q, 0)
    q = rod.q
    q[node_slice(n)] = 2 * rod.nodes[n - 1] - rod.nodes[n]  # end edge folded back on t₀
    assert np.isnan(en.evaluate(q, 0).energy)


@pytest.mark.parametrize("refreshed", [True, False], ids=["refreshed", "not refreshed"])
def test_bent_end_energy_gradient_and_hessian_taylor_slopes(refreshed):
    """The whole energy (elastic + oblique couples at both free ends) with the end edges
    turned by 120° and 100° from their t₀: slopes 2 and 3 on all unknowns."""
    n = 6
    rod = Rod.straight(1.0, n, 1.0, 1.3, boundary=Boundary(End("free"), End("free")))
    bnd = Boundary(End("free", couple=(0.4, -0.2, 1.1)), End("free", couple=(0.6, -0.4, 1.2)))
    en = RodEnergy(rod, bnd)
    en.evaluate(rod.q, 0)  # t₀ on the straight rod
    q = _end_state(rod, _rot([1, 0.3, 0], np.radians(120)), 0.4)
    x0, x1 = q[node_slice(1)], q[node_slice(0)]
    q[node_slice(0)] = x0 + _rot([0.2, 1, 0], np.radians(100)) @ (x1 - x0)
    rod.set_q(q)
    if refreshed:
        rod.refresh_frames()
    rng = np.random.default_rng(11)
    q = rod.q + (0.0 if refreshed else 0.05) * rng.standard_normal(rod.n_dofs)
    v = rng.standard_normal(rod.n_dofs)
    E0 = en.evaluate(q, 0).energy
    g0 = en.evaluate(q, 1).grad.copy()
    H = dense_from_band(en.evaluate(q, 2).hband)
    r1, r2 = [], []
    for h in TAYLOR_H:
        Eh = en.evaluate(q + h * v, 0).energy
        r1.append(abs(Eh - E0 - h * g0 @ v))
        r2.append(abs(Eh - E0 - h * g0 @ v - 0.5 * h * h * v @ H @ v))
    assert _slope(r1) > 1.9 and _slope(r2) > 2.9, (r1, r2)


def test_the_clamp_of_an_obliquely_loaded_cantilever_takes_the_couples_moment():
    """Under an end couple alone the rod's total moment balances: the clamp's reaction moment
    is −m, m = |M⊥| (p1 t × v − p2 t × u)/(p1² + p2²) (the azimuth φ = atan2(p2, p1) of t in
    the plane (u, v) normal to ê, turned by ω: δp = ω·(t × ·)) plus the axial part's
    (M·t₀)(t₀ + t)/(1 + t₀·t). The oblique couple turns the end by 48°, where the bisector
    differs from t₀ and from t."""
    from derod.energy.rod_energy import end_reactions
    from derod.scene.load import scene_from_dict
    from derod.scene.setup import setup
    from derod.solvers.relax import relax

    M = np.array([0.6, -0.4, 1.2])
    data = {"rod": {"length": 1.0, "edges": 25, "bending": 1.0, "twisting": 1.0,
                    "shape": "straight", "rest": "straight"},
            "boundary": {"start": "clamp", "end": "free", "end_couple": M.tolist()},
            "start": {"perturbation": 0.02, "seed": 1}}
    su = setup(scene_from_dict(data))
    res = relax(su.start, su.boundary, "newton", tol=1e-11, max_iter=200)
    assert res.success, res.message
    rod = res.rod
    t0 = np.array(rod.meta["couple_tangents"]["end"])
    t = rod.tangents()[-1]
    assert np.degrees(np.arccos(t @ t0)) > 40.0
    axial = M @ t0
    e_hat = _unit(M - axial * t0)
    u = _unit(t0 - (t0 @ e_hat) * e_hat)
    v = np.cross(e_hat, u)
    p1, p2 = t @ u, t @ v
    m = (np.linalg.norm(M - axial * t0) * (p1 * np.cross(t, v) - p2 * np.cross(t, u))
         / (p1 * p1 + p2 * p2) + axial * (t0 + t) / (1.0 + t0 @ t))
    r = end_reactions(rod, su.boundary)
    assert np.max(np.abs(r["start_moment"] + m)) < 1e-10, (r["start_moment"], -m)
    assert np.max(np.abs(r["start_force"])) < 1e-10
