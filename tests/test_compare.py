"""Discrete rods against the Lancret closed form: metrics, relaxation, orders (PHYSICS.md §5)."""

from __future__ import annotations

import numpy as np
import pytest

from derod.analysis.compare import compare, observed_orders
from derod.model.boundary import Boundary
from derod.model.discretize import perturb, rod_on_helix
from derod.model.lancret import LancretHelix
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.relax import relax

B1B = lambda s: 1 + 0.007 * s  # noqa: E731 - paper case (b)


def helix_b(L=20.0, K0=0.0, bend=B1B):
    return LancretHelix(bend, lambda s: 0.9 * bend(s), 0.05, 0.24, L, K0=K0)


def sampled(helix, n, bend=B1B):
    # B, C sampled at the rod's own edge midpoints (the clamp edges are centred on the ends)
    return rod_on_helix(helix, n, bend, lambda s: 0.9 * bend(s))


def relaxed_errors(helix, n, amplitude=0.0, bend=B1B):
    rod = sampled(helix, n, bend)
    start = perturb(rod, amplitude, 1, helix.r0)
    res = relax(start, Boundary.clamped(), "newton", tol=1e-9, max_iter=60)
    assert res.success, res.message
    return compare(res.rod, helix).errors


def test_metrics_of_the_exact_sampled_helix_are_second_order():
    h = helix_b()
    e = [compare(sampled(h, n), h).errors for n in (100, 200, 400)]
    for key in ("curvature", "torsion", "twist"):
        ratios = [a[key] / b[key] for a, b in zip(e[:-1], e[1:], strict=True)]
        assert all(3.7 < r < 4.3 for r in ratios), (key, ratios)
    assert e[0]["centerline"] == 0.0  # nodes are sampled on the closed form


@pytest.mark.slow
def test_relaxed_short_helix_matches_the_closed_form_at_second_order():
    h = helix_b()
    ns = [100, 200, 400]
    errs = [relaxed_errors(h, n, amplitude=0.05 if n == 200 else 0.0) for n in ns]
    assert errs[1]["curvature"] < 1e-3 and errs[1]["centerline"] < 1e-3
    for row in observed_orders(ns, errs):
        for key in ("curvature", "torsion", "twist", "centerline", "clamp_force",
                    "clamp_moment"):
            assert row[key] > np.log2(3.5), (key, row[key])


def test_a_wrong_closed_form_is_detected_by_the_clamp_force():
    good = helix_b()
    rod = sampled(good, 200)
    res = relax(rod, Boundary.clamped(), "newton", tol=1e-9)
    wrong = LancretHelix(B1B, lambda s: 0.9 * B1B(s), 0.05 * 1.01, 0.24, 20.0)
    assert compare(res.rod, good).errors["clamp_force"] < 1e-3
    assert compare(res.rod, wrong).errors["centerline"] > 10 * compare(
        res.rod, good).errors["centerline"]


@pytest.mark.parametrize("fraction", [0.0, 0.5, 1.0])
def test_intrinsic_curvature_helix_is_free_standing(fraction):
    bend = lambda s: 1.0 + 0 * s  # noqa: E731 - B/C constant, as Sec. VII needs
    h = LancretHelix(bend, lambda s: 0.9 + 0 * s, 0.05, 0.24, 20.0, K0=fraction * 0.24)
    e = [relaxed_errors(h, n, bend=bend) for n in (100, 200)]
    # the vanishing clamp force checks m3 (K + K0) = K (T + T0) (PHYSICS.md §2)
    # (K0 = kF: the rod is sampled at its own rest shape, rest lengths its chords, so the
    # force is round-off at every h)
    assert e[1]["clamp_force"] < 1e-9 or e[0]["clamp_force"] / e[1]["clamp_force"] > 3.5
    assert e[1]["clamp_force"] < 1e-3 and e[1]["curvature"] < 1e-3


def test_wrong_free_standing_relation_leaves_a_clamp_force():
    """If the torsional moment ignored the intrinsic curvature (m3 = M3), the clamps would
    have to push: the relaxed rod drifts from the helix and the reaction grows."""
    bend = lambda s: 1.0 + 0 * s  # noqa: E731
    h = LancretHelix(bend, lambda s: 0.9 + 0 * s, 0.05, 0.24, 20.0, K0=0.12)
    rod = sampled(h, 200, bend)
    res = relax(rod, Boundary.clamped(), "newton", tol=1e-9)
    straight = LancretHelix(bend, lambda s: 0.9 + 0 * s, 0.05, 0.24, 20.0)
    assert np.linalg.norm(compare(res.rod, h).closed_form_moment
                          - compare(res.rod, straight).closed_form_moment) > 1e-3
    err_h = np.linalg.norm(compare(res.rod, h).clamp_moment - h.moment)
    err_s = np.linalg.norm(compare(res.rod, h).clamp_moment - straight.moment)
    assert err_s > 100 * err_h


@pytest.mark.slow
def test_straight_twisted_rod_with_variable_C_has_twist_density_M3_over_C():
    scene = load_scene("twisted_straight", {"rod.edges": 4000, "start.perturbation": 0.0})
    su = setup(scene)
    res = relax(su.rod, su.boundary, "newton", tol=1e-8)  # round-off floor ~1e-9 here
    assert res.success, res.message
    e = compare(res.rod, su.helix).errors
    assert e["twist"] < 1e-6
    assert e["curvature"] < 1e-9 and e["torsion"] is None
