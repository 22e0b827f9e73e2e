"""A rod passing through itself during a solve (derod has no contact model) is detected and
not reported as the scene's equilibrium (issue 30, item 1).

The passage test is checked against the writhe (Gauss integral, derod.analysis.writhe): a
passage changes the writhe of a closed curve by ±2, and that jump's sign is the passage's.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import derod
from derod.analysis.writhe import writhe_of_polygon
from derod.cli.main import main
from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.passage import passages
from derod.solvers.relax import relax
from derod.solvers.result import Status


def figure_eight(h: float, n: int = 64) -> np.ndarray:
    """A closed space curve (n, 3) whose projection on xy is a figure eight; at the
    crossing of the projection the strands are 2|h| apart in z (h > 0: the first above)."""
    u = 2 * np.pi * (np.arange(n) + 0.5) / n
    return np.column_stack([np.sin(2 * u), np.sin(u), h * np.cos(u)])


def closed_edges(x: np.ndarray) -> np.ndarray:
    return np.vstack([x, x[:1]])


@pytest.mark.parametrize("h0, h1", [(0.3, -0.3), (-0.2, 0.4)])
def test_one_passage_with_the_writhe_jump(h0, h1):
    x0, x1 = figure_eight(h0), figure_eight(h1)
    found = passages(closed_edges(x0), closed_edges(x1), closed=True)
    assert len(found) == 1
    # the writhe jumps by 2·sign where the strands meet (h = 0) and changes continuously
    # elsewhere: across a small interval around h = 0 the change is the jump
    eps = 1e-4 * np.sign(h0)
    jump = writhe_of_polygon(figure_eight(-eps)) - writhe_of_polygon(figure_eight(eps))
    assert jump == pytest.approx(2 * found[0].sign, abs=1e-2)
    # back along the same path: the opposite passage
    back = passages(closed_edges(x1), closed_edges(x0), closed=True)
    assert len(back) == 1 and back[0].sign == -found[0].sign


def test_no_passage_without_crossing():
    rng = np.random.default_rng(3)
    x0 = figure_eight(0.3)
    assert passages(closed_edges(x0), closed_edges(figure_eight(0.6)), True) == []
    # a rigid motion
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    x1 = x0 @ q.T + rng.standard_normal(3)
    assert passages(closed_edges(x0), closed_edges(x1), True) == []
    # a planar circle (every pair coplanar: f is round-off) moved off its plane a little
    u = 2 * np.pi * np.arange(200) / 200
    c = np.column_stack([np.cos(u), np.sin(u), np.zeros_like(u)])
    c1 = c + 1e-3 * np.column_stack([0 * u, 0 * u, np.sin(3 * u)])
    assert passages(closed_edges(c), closed_edges(c1), True) == []
    # an open rod: its own neighbours never count
    line = np.column_stack([np.linspace(0, 1, 30), np.zeros(30), np.zeros(30)])
    assert passages(line, line + 0.01 * rng.standard_normal(line.shape), False) == []


def test_open_rod_passage():
    """An open rod whose far strand crosses over its first arm, then under it: one passage
    (no node of either strand at the crossing point)."""

    def rod(z: float) -> np.ndarray:
        x = np.linspace(0, 1, 22)
        arm = np.column_stack([x, 0 * x, 0 * x])
        y = np.linspace(1, -1, 20)
        strand = np.column_stack([0.5 + 0 * y, y, z + 0 * y])
        return np.vstack([arm, [[1.0, 1.0, z]], strand])

    found = passages(rod(0.2), rod(-0.2), closed=False)
    assert len(found) == 1 and {found[0].i, found[0].j} & set(range(21))
    assert passages(rod(0.2), rod(0.4), closed=False) == []


def _ring(twist: float, method: str, edges: int):
    sc = load_scene("michell", {"rod.twist": twist, "solver.method": method,
                                "rod.edges": edges})
    su = setup(sc)
    return relax(su.start, su.boundary, method, **sc.solver.options())


@pytest.mark.parametrize("twist, method", [(1.9, "minimize"), (2.5, "minimize")])
def test_ring_that_passes_through_itself_is_not_converged(twist, method):
    """The issue's reproductions (at fewer edges): minimize unknots the over-twisted ring by
    passing it through itself; the link changes by an even number of turns."""
    r = _ring(twist, method, 60)
    link = derod.analysis.writhe.writhe(r.rod) + derod.analysis.writhe.total_twist(r.rod)
    if abs(link - twist) < 0.5:
        pytest.skip("this run did not pass through itself")  # pragma: no cover
    assert r.self_passages >= 1
    jump = link - twist  # Lk of the start is the closure's (a circle: Wr = 0)
    assert abs(jump) > 0.5 and jump == pytest.approx(round(jump), abs=1e-6)
    assert not r.accepted and r.outcome == "failed"
    assert r.status == Status.SELF_PASSAGE
    assert "passed through itself" in r.message


def test_ring_by_newton_keeps_its_link():
    r = _ring(1.9, "newton", 60)
    assert r.accepted and r.status == Status.SUCCESS


@pytest.mark.slow
def test_a_wild_path_that_keeps_the_link_is_converged():
    """Newton's first steps from a 5 % start fling a 400-edge ring about (edges pass through
    each other), but it ends on the twisted circle with the start's link: converged, with a
    warning."""
    from derod.model.boundary import Boundary
    from derod.model.discretize import perturb
    from derod.model.rod import Rod

    L, n = 2 * np.pi, 400
    start = perturb(Rod.ring(L, n, 1.0, 1.0, twist=1.0), 0.05, 2, L)
    r = relax(start, Boundary(), "newton", max_iter=300)
    assert r.accepted and r.status == Status.SUCCESS
    if r.self_passages:
        assert "keeps its link" in r.message


def test_cli_says_so_and_exits_1(tmp_path, capsys):
    status = main(["relax", "michell", "--set", "rod.twist=1.9", "--set", "rod.edges=60",
                   "--method", "minimize", "--out", str(tmp_path / "o"), "--no-meshes"])
    out = capsys.readouterr().out
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert status == 1
    assert report["status"] == "failed" and not report["converged"]
    assert report["self_passages"] >= 1
    assert "passed through itself" in out
