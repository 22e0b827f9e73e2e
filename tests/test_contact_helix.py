"""A Lancret helix past its critical length, with self-contact (issue 28, must-show 4).

The clamped helix of the paper's case (b) (scene fig1b: B = 1 + 0.007 s, C = 0.9 B,
M3 = 0.05, kF(0) = 0.24) at h = 0.26 (N = 119 edges near L = 31): the branch that bifurcates
from the helix at its first critical length is followed in the rod length L (the compensated
family of derod.analysis.helix_critical: the sampled helix is an exact equilibrium, the
bifurcation perfect) from the stable side, through its fold (where a slightly imperfect rod
jumps), and back down on its unstable half, on which a small loop forms at the end clamp and
closes until the rod touches itself (L ≈ 8.19); with contact on, the branch goes on in
contact. Contact radius a = rod.radius = 0.05: the radius of the solid section whose EA =
4B/a² (1600 B) the rod already has, a/r0 = 0.0125.

Independent references: the continuum conjugate point of the clamped helix (tests/continuum,
Jacobi fields along the exact helix with the same EA), which the path must leave the helix
at, to the O(h²) of the discretization; the tube radius a (min_gap ≥ −0.02 with contact, the
tubes overlapping by more than a radius without); a strand passage as a jump of ±2 in
Tw + Wr of the open rod (Gauss double integral, written here), which changes continuously
otherwise. (The link of the rod closed far along its end tangents, ``held_link``, is not
conserved along this path: the clamps move with L, and near L = 27.86 the rod passes
through the closure's ray from the end clamp, 4.1 from it, a jump of −2 with no strand
passing another.)
"""

from __future__ import annotations

import numpy as np
import pytest

from derod.analysis.continuation import continue_branch
from derod.analysis.helix_critical import compensated, locate_root, off_helix_start
from derod.analysis.spectrum import spectrum
from derod.energy.contact import contact_summary, enable_contact
from derod.scene import load_scene
from derod.scene.family import scene_family

H = 0.26  # edge length of the scene at L = 130 (500 edges)
R0 = 3.99334  # the helix radius (fig1b.toml)
L_END = 7.9  # followed into contact down to this length (contact begins at 8.19)
EPS_REL_H2 = 6.9e-5 * (H / 0.13) ** 2  # O(h²) error of the critical length (h = 0.13: 6.9e-5)


def _continuum_critical_length() -> float:
    from continuum.jacobi import conjugate_points

    def B(s):
        return 1.0 + 0.007 * s

    ((L, _),) = conjugate_points(B, lambda s: 0.9 * B(s), 0.05, 0.24, n=1, L_max=35.0,
                                 EA=lambda s: 4.0 * B(s) / 0.05**2)
    return L


def _segment_solid_angle(p1, p2, p3, p4) -> np.ndarray:
    """Signed solid angle Ω of segment pairs (p1 → p2, p3 → p4), arrays (..., 3): Gauss's
    integral over the pair is Ω/4π (Klenin & Langowski 2000, Eq. 13)."""
    def unit(v):
        n = np.linalg.norm(v, axis=-1, keepdims=True)
        return np.divide(v, n, out=np.zeros_like(v), where=n > 0)

    r13, r14, r23, r24 = p3 - p1, p4 - p1, p3 - p2, p4 - p2
    n = [unit(np.cross(r13, r14)), unit(np.cross(r14, r24)), unit(np.cross(r24, r23)),
         unit(np.cross(r23, r13))]
    om = sum(np.arcsin(np.clip(np.sum(n[k] * n[(k + 1) % 4], axis=-1), -1.0, 1.0))
             for k in range(4))
    return om * np.sign(np.sum(np.cross(p4 - p3, p2 - p1) * r13, axis=-1))


def open_link(rod) -> float:
    """Tw + Wr of the open rod (turns): the discrete twists and the writhe of the polygon
    alone (no closure). Continuous in the state except where two strands pass (±2)."""
    x = rod.nodes
    a, b = x[:-1], x[1:]
    om = _segment_solid_angles_upper(a, b)
    r = rod.copy()
    r.refresh_frames()
    return float(np.sum(r.strains()[1])) / (2 * np.pi) + om / (2 * np.pi)


def _segment_solid_angles_upper(a: np.ndarray, b: np.ndarray) -> float:
    """Σ over segment pairs i < j − 1 of Ω_ij (the writhe is this over 2π)."""
    n = a.shape[0]
    om = _segment_solid_angle(a[:, None], b[:, None], a[None, :], b[None, :])
    i, j = np.indices((n, n))
    return float(np.sum(np.where(j > i + 1, om, 0.0)))


def _gap(rod) -> dict:
    r = rod.copy()
    if "contact" not in r.meta:
        enable_contact(r)  # only to measure: the gaps of the tube of radius rod.radius
    return contact_summary(r)


@pytest.fixture(scope="module")
def path():
    scene = load_scene("fig1b", {"start.perturbation": 0.0, "rod.edges": round(130 / H)})
    fam = scene_family(scene, "rod.length", max_value=35.0)
    n = fam(31.0, None)[0].n_edges

    def fixed(value, edges=None):
        return fam(value, n if edges is None else edges)

    Lh = locate_root(fixed, 0, 30.0, 31.5, n, 4)
    cf = compensated(fixed)
    rod, b = cf(Lh, n)
    sp = spectrum(rod, b, k=4, vectors=True, warn=False)
    phi = sp.free.expand(sp.modes[:, 0])
    phi /= np.max(np.linalg.norm(sp.mode_displacement(rod, 0), axis=1))
    starts = {}
    for amp in (-0.02 * R0, -0.01 * R0, 0.02 * R0, 0.01 * R0):
        starts[amp] = off_helix_start(cf, Lh, n, phi, amp)
    # the stable half (L above the critical length), followed up to its fold ...
    amp = -0.02 * R0 if starts[-0.02 * R0][1] > Lh else 0.02 * R0
    r, p = starts[amp]
    enable_contact(r)
    up = continue_branch(r, cf(p, n)[1], "rod.length", p, 31.5, family=cf, switch=False,
                         first_only=True, k=3, steps=40, max_points=60)
    # ... and from past the fold down on its unstable half, until and into contact
    last = up.points[-1]
    down = continue_branch(last.rod, cf(last.param, n)[1], "rod.length", last.param, L_END,
                           family=cf, switch=False, locate=False, k=3, steps=20,
                           max_points=300)
    return dict(Lh=Lh, starts=starts, amp=amp, up=up, down=down, family=cf, n=n)


@pytest.mark.slow
def test_the_path_leaves_the_helix_at_its_critical_length(path):
    """The starts off the helix at amplitudes ε and ε/2 on either half extrapolate (the
    branch is L* + c ε + O(ε²) at a transcritical point) to the continuum conjugate point,
    to the O(h²) of the discretization."""
    Lc = _continuum_critical_length()
    s = path["starts"]
    for e in (0.02 * R0, -0.02 * R0):
        L_eps, L_half = s[e][1], s[e / 2][1]
        L0 = 2.0 * L_half - L_eps
        assert abs(L0 - Lc) / Lc < 2.0 * EPS_REL_H2, (L0, Lc)
        # transcritical: the two halves lie on either side of where they meet the helix
        assert (s[e][1] - L0) * (s[-e][1] - L0) < 0


@pytest.mark.slow
def test_through_the_fold_to_self_contact_never_through_itself(path):
    up, down = path["up"], path["down"]
    (fold,) = up.critical
    assert fold["kind"] == "fold" and fold["resolved"], fold
    assert fold["value"] > path["Lh"]  # the stable half goes past the helix's critical length
    assert [p.morse_index for p in up.points[:2]] == [0, 0]
    assert down.points[-1].param <= L_END + 1e-9, down.message
    pts = list(up.points) + list(down.points[1:])
    summaries = [contact_summary(p.rod) for p in pts]
    touching = [i for i, s in enumerate(summaries) if s["pairs"] > 0]
    assert touching, "the rod never touched itself"
    first = touching[0]
    assert summaries[first]["force"] > 0 and summaries[-1]["force"] > summaries[first]["force"]
    assert pts[first].param < fold["value"] - 20.0  # on the unstable half, far down in L
    assert all(p.morse_index >= 1 for p in down.points)  # that half is unstable throughout
    for s in summaries:
        assert s["min_gap"] is None or s["min_gap"] >= -0.02
    links = np.array([open_link(p.rod) for p in pts])
    assert np.max(np.abs(np.diff(links))) < 0.25  # no strand passed another (that is ±2)


@pytest.mark.slow
def test_without_contact_the_same_path_runs_the_rod_into_itself(path):
    """From the last point before contact, the same continuation without the contact term:
    the tube of radius a overlaps itself by more than a radius (min_gap < −1)."""
    down = path["down"]
    before = [p for p in down.points if contact_summary(p.rod)["pairs"] == 0 and
              contact_summary(p.rod)["min_gap"] > 1.0][-1]
    r = before.rod.copy()
    r.meta.pop("contact")
    cf = path["family"]
    free = continue_branch(r, cf(before.param, path["n"])[1], "rod.length", before.param,
                           6.8, family=cf, switch=False, locate=False, k=3, steps=20,
                           max_points=100)
    assert free.points[-1].param <= 6.8 + 1e-9, free.message
    gaps = [_gap(p.rod)["min_gap"] for p in free.points]
    assert min(g for g in gaps if g is not None) < -1.0


def test_the_open_writhe_jumps_by_two_when_a_strand_passes_another():
    """The instrument of the path test: a strand along x and a strand crossing it along y,
    just above and just below (the rest of the polygon joining them unchanged): the writhe of
    the open polygon differs by 2 (to the solid angle the far parts subtend, small here)."""
    def polygon(z: float) -> np.ndarray:
        return np.array([(-50.0, 0, 0), (50.0, 0, 0), (50.0, 50.0, 0), (0.0, 50.0, z),
                         (0.0, -50.0, z)])

    wr = [_segment_solid_angles_upper(x[:-1], x[1:]) / (2 * np.pi)
          for x in (polygon(1e-3), polygon(-1e-3))]
    assert abs(abs(wr[0] - wr[1]) - 2.0) < 1e-3
