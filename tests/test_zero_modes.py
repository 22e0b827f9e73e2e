"""Zero modes forced by symmetry: nullity, names, and the Morse index on their complement
(docs/physics.md §6). The expected indices are classical: a straight unloaded rod is stable
(positive definite up to its rigid motions), a cantilever past the Euler load
P_E = π² B / (4 L²) buckles into a stable state whose only zero mode is the rotation about
the load axis, and the straight column there has index 2 (the double Euler mode)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from derod.analysis.spectrum import morse_index, reduced_hessian, spectrum
from derod.analysis.symmetry import generators
from derod.energy.rod_energy import dense_from_band
from derod.model.boundary import Boundary, End
from derod.model.rod import Rod
from derod.solvers.dynamics import lumped_mass
from derod.solvers.relax import relax

SIZES = (20, 50, 101, pytest.param(400, marks=pytest.mark.slow),
         pytest.param(1000, marks=pytest.mark.slow))


def _straight(kinds, n, L=1.0, B=1.0, C=1.0):
    b = Boundary(End(kinds[0]), End(kinds[1]))
    return Rod.straight(L, n, B, C, boundary=b), b


@pytest.mark.parametrize("n", SIZES)
def test_pinned_pinned_rod_has_one_twist_zero_mode_and_index_0(n):
    rod, b = _straight(("pin", "pin"), n)
    sp = spectrum(rod, b, k=3, warn=False)
    assert (sp.morse_index, sp.nullity, sp.symmetries) == (0, 1, ("twist",))
    assert sp.stable and not sp.singular
    # the complement's lowest eigenvalue is the pinned–pinned bending mode, ω² = B (π/L)⁴ / μ
    assert sp.eigenvalues[0] == pytest.approx(np.pi**4, rel=2e-2)


@pytest.mark.parametrize("n", SIZES)
def test_free_free_rod_has_six_rigid_zero_modes_and_index_0(n):
    rod, b = _straight(("free", "free"), n, L=2.0)
    sp = spectrum(rod, b, k=3, warn=False)
    assert sp.morse_index == 0 and sp.nullity == 6 and sp.stable and not sp.singular
    names = set(sp.symmetries)
    assert {"translation x", "translation y", "translation z", "twist"} <= names
    assert sum(s.startswith("rotation about") for s in sp.symmetries) == 2
    # free–free bending: ω² = (β L)⁴ B / (μ L⁴), β L = 4.730 (cos βL cosh βL = 1)
    bl = 4.730040745
    assert sp.eigenvalues[0] == pytest.approx(bl**4 / 2.0**4, rel=0.1 if n < 50 else 2e-2)


@pytest.mark.parametrize("n", (50, 200))
def test_zero_modes_are_null_vectors_and_the_complement_is_the_rest_of_the_dense_spectrum(n):
    rod, b = _straight(("free", "free"), n)
    rod.nodes[:, 0] += 0.0  # the straight state is an exact equilibrium
    sp = spectrum(rod, b, k=4, warn=False)
    hb, _, lo, hi = reduced_hessian(rod, b)
    H = dense_from_band(hb)
    M = lumped_mass(rod, 1.0, 0.5 * rod.radius**2)[lo:hi]
    w = sla.eigh(H, np.diag(M), eigvals_only=True)
    # dense: 6 eigenvalues at round-off, then the complement's
    assert np.all(np.abs(w[:6]) <= sp.zero_window)
    np.testing.assert_allclose(sp.eigenvalues, w[6:10], rtol=1e-7)
    Z = sp.zero_modes
    np.testing.assert_allclose(Z.T @ (M[:, None] * Z), np.eye(6), atol=1e-10)
    # the modes are M-orthogonal to the zero modes
    assert np.max(np.abs(Z.T @ (M[:, None] * sp.modes))) < 1e-8


def _buckled_cantilever(n, factor=1.5, L=1.0, B=1.0):
    P = factor * np.pi**2 * B / (4 * L**2)
    b = Boundary(End("clamp"), End("free", force=(0.0, 0.0, -P)))
    rod = Rod.straight(L, n, B, B, boundary=b)
    straight = rod.copy()
    rod.nodes[:, 0] += 0.05 * (rod.nodes[:, 2] / L) ** 2
    rod.refresh_frames()
    res = relax(rod, b, "minimize", max_iter=4000)
    res = relax(res.rod, b, "newton")
    return straight, res, b


@pytest.mark.parametrize("n", (40, 101, 400))
def test_buckled_column_is_stable_with_its_rotation_about_the_load_axis_as_only_zero_mode(n):
    straight, res, b = _buckled_cantilever(n)
    assert res.accepted and abs(res.rod.nodes[-1, 0]) > 0.5  # buckled (tip moved sideways)
    sp = spectrum(res.rod, b, k=3, warn=False)
    assert sp.morse_index == 0 and sp.stable and not sp.singular
    assert sp.nullity == 1 and sp.symmetries[0].startswith("rotation about (0, 0, 1)")
    # the compressed straight column (an exact equilibrium) is a saddle of index 2
    st = relax(straight, b, "newton")
    sp0 = spectrum(st.rod, b, k=3, warn=False)
    assert sp0.nullity == 0 and sp0.morse_index == 2 and not sp0.stable


@pytest.mark.parametrize("K0", (pytest.param(0.0, marks=pytest.mark.xfail(
    strict=False, reason="known defect, round-off dependent: Newton can stall at a residual "
    "of 1.3e-7 (floor 1.4e-10) when the rest lengths are exactly the sampled chords of this "
    "pinned helix (rest lengths 1e-13 away, or uniform, converge in 6 iterations); whether it "
    "does changed with the Numba cache's state and with the linear-algebra layer")), 1.5))
def test_pinned_helix_keeps_the_rotation_about_the_pin_axis_and_twist_only_if_isotropic(K0):
    """Pinned ends at the helix's end points: the rotation about the line through them is a
    symmetry; the uniform twist only without intrinsic curvature (K0 = 0)."""
    from derod.model.discretize import rod_on_helix
    from derod.model.lancret import LancretHelix

    one = lambda s: 0 * s + 1.0  # noqa: E731
    h = LancretHelix(one, one, 2.0, 3.0, 1.0, K0=K0)
    b = Boundary(End("pin"), End("pin"))
    rod = rod_on_helix(h, 80, one, one, boundary=b)
    res = relax(rod, b, "newton")
    assert res.accepted
    ix = morse_index(res.rod, b)
    rot = [s for s in ix.symmetries if s.startswith("rotation about")]
    assert len(rot) == 1
    assert ("twist" in ix.symmetries) == (K0 == 0.0)
    assert ix.nullity == (2 if K0 == 0.0 else 1)
    # the axis is the line through the pins
    x = res.rod.nodes
    axis = (x[-1] - x[0]) / np.linalg.norm(x[-1] - x[0])
    om = np.array([float(v) for v in rot[0].split("(")[1].split(")")[0].split(",")])
    assert abs(abs(om @ axis) / np.linalg.norm(om) - 1.0) < 1e-2


def test_clamped_rod_has_no_zero_mode_and_the_twist_threshold_is_singular():
    from scipy.optimize import brentq

    from derod.model.discretize import rod_on_helix
    from derod.model.lancret import LancretHelix

    one = lambda s: 0 * s + 1.0  # noqa: E731

    def at(M3):
        rod = rod_on_helix(LancretHelix(one, one, M3, 0.0, 1.0), 100, one, one)
        return spectrum(rod, Boundary.clamped(), k=2, vectors=False, warn=False)

    crit = brentq(lambda m: at(m).eigenvalues[0], 8.5, 9.5, xtol=1e-14, rtol=1e-15)
    below, near = at(0.98 * crit), at(crit)
    assert below.nullity == 0 and below.stable and not below.singular
    assert near.nullity == 0 and near.singular and not near.stable


def test_generators_are_exact_null_vectors_of_the_unconstrained_hessian():
    rng = np.random.default_rng(3)
    rod, b = _straight(("free", "free"), 30)
    rod.nodes += 0.02 * rng.standard_normal(rod.nodes.shape)
    rod.refresh_frames()
    res = relax(rod, b, "newton")
    hb, _, lo, hi = reduced_hessian(res.rod, b)
    H = dense_from_band(hb)
    r = res.rod.copy()
    r.refresh_frames()
    G = generators(r)[:, :6]  # rigid motions; the uniform twist is not one with κ ≠ 0
    rel = np.linalg.norm(H @ G, axis=0) / (np.abs(H).max() * np.linalg.norm(G, axis=0))
    assert np.all(rel < 1e-9), rel
