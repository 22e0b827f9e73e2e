"""Broad phase, exclusions and the continuous-collision step guard of self-contact
(derod/energy/contact.py), against brute force written here."""

from __future__ import annotations

import numpy as np
import pytest

from derod.energy import contact as C
from derod.kernels import contact as K


def seg_dist(p1, q1, p2, q2) -> float:
    return float(K.segment_distance(np.concatenate([p1, q1, p2, q2])))


def random_walk(rng, n_edges, step=1.0):
    d = rng.standard_normal((n_edges, 3))
    d *= step / np.linalg.norm(d, axis=1)[:, None]
    return np.vstack([np.zeros(3), np.cumsum(d, axis=0)])


@pytest.mark.parametrize("closed", [False, True])
def test_broad_phase_finds_every_close_pair(closed):
    rng = np.random.default_rng(7)
    n = 150
    x = random_walk(rng, n if not closed else n - 1, 0.3)
    if closed:
        x = x[:n]
    # arbitrary rest lengths (only exclusions use them)
    rest = np.full(n, 0.3)
    radius, reach = 0.05, 0.02
    pa, pb = C.candidate_pairs(x, rest, radius, reach, closed)
    found = set(zip(pa.tolist(), pb.tolist(), strict=True))
    s = np.concatenate([[0.0], np.cumsum(rest)])
    total = s[-1]
    for i in range(n):
        for j in range(i + 1, n):
            gap_arc = s[j] - s[i + 1]
            if closed:
                gap_arc = min(gap_arc, total - (s[j + 1] - s[i]))
            neighbours = j == i + 1 or (closed and j - i == n - 1)
            skip = neighbours or gap_arc < np.pi * radius
            if skip:
                assert (i, j) not in found
                continue
            ie, je = ((i + 1) % n, (j + 1) % n) if closed else (i + 1, j + 1)
            if seg_dist(x[i], x[ie], x[j], x[je]) - 2 * radius < reach:
                assert (i, j) in found


def test_exclusion_is_pi_a_of_arclength():
    """Edges of length h = 0.1 and a = 0.05: πa ≈ 0.157, so edges i, i+2 (0.1 apart along
    the rod) are excluded and i, i+3 (0.2 apart) are not."""
    rest = np.full(10, 0.1)
    a = np.array([0, 0, 0, 0], dtype=np.int64)
    b = np.array([1, 2, 3, 9], dtype=np.int64)
    np.testing.assert_array_equal(C.excluded(a, b, rest, 0.05, False),
                                  [True, True, False, False])
    # closed: 0 and 9 share a node, 0 and 8 are 0.1 apart round the ring
    a = np.zeros(3, dtype=np.int64)
    b = np.array([9, 8, 7], dtype=np.int64)
    np.testing.assert_array_equal(C.excluded(a, b, rest, 0.05, True), [True, True, False])


def test_bad_input_names_the_argument():
    x = np.zeros((3, 3))
    with pytest.raises(ValueError, match="radius"):
        C.candidate_pairs(x, np.ones(2), -1.0, 0.1)
    with pytest.raises(ValueError, match="safety"):
        C.max_step_fraction(x, x, (np.zeros(0, np.int64),) * 2, 0.1, safety=1.5)


def test_pair_step_through_another_is_capped_before_contact():
    """Edge B 1 above edge A (crossing at right angles) is moved 2 down: it would pass
    through A at τ = 0.5 and touch the tube (gap 0, a = 0.1) at τ = 0.4."""
    a = 0.1
    x = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, -1.0, 1.0], [0, 1.0, 1.0]])
    dx = np.array([[0, 0, 0], [0, 0, 0], [0, 0, -2.0], [0, 0, -2.0]])
    tau = float(K.pair_time_of_impact(x.ravel(), dx.ravel(), a, C.CCD_SAFETY, C.CCD_MAX_ITER))
    g0 = 1.0 - 2 * a
    assert 0 < tau < 0.4
    gap = seg_dist(*(x + tau * dx)) - 2 * a
    assert 0 < gap <= C.CCD_SAFETY * g0 * (1 + 1e-12)
    # a step that stays clear is not capped; one that starts in contact gets 0
    assert K.pair_time_of_impact(x.ravel(), -dx.ravel(), a, C.CCD_SAFETY, 200) == 1.0
    assert K.pair_time_of_impact(x.ravel(), dx.ravel(), 0.6, C.CCD_SAFETY, 200) == 0.0
    # a common translation never reduces the step
    assert K.pair_time_of_impact(x.ravel(), np.tile([5.0, 3.0, -7.0], 4), a,
                                 C.CCD_SAFETY, 200) == 1.0


def test_rod_step_through_itself_is_capped_before_contact():
    """A hairpin (two straight strands 1 apart joined by a bend) whose upper strand is moved
    through the lower one by a rigid step along the separation: the step fraction keeps every
    pair short of contact, and the uncapped step would have crossed."""
    h = 0.1
    lower = np.stack([np.arange(0, 3.0 + 1e-9, h), np.zeros(31), np.zeros(31)], axis=1)
    theta = np.linspace(-np.pi / 2, np.pi / 2, 12)[1:-1]
    bend = np.stack([3.0 + 0.5 * np.cos(theta), 0.5 + 0.5 * np.sin(theta), 0 * theta], axis=1)
    upper = lower[::-1] + [0, 1.0, 0]
    x = np.vstack([lower, bend, upper])
    dx = np.zeros_like(x)
    nl = lower.shape[0] + bend.shape[0]
    dx[nl:, 1] = -2.0  # the upper strand moves to y = −1: through the lower one
    rest = np.linalg.norm(np.diff(x, axis=0), axis=1)
    a = 0.05
    pairs = C.candidate_pairs(x, rest, a, 0.0, motion=dx)
    tau = C.max_step_fraction(x, dx, pairs, a)
    assert 0 < tau < 1

    def min_gap(y):
        p, e = C.edge_endpoints(y, False)
        return min(seg_dist(p[i], e[i], p[j], e[j]) - 2 * a
                   for i, j in zip(*pairs, strict=True))

    assert min_gap(x + tau * dx) > 0
    # the first time of impact, by dense sampling of the path: the cap is before it
    taus = np.linspace(0, 1, 401)
    first = next(t for t in taus if min_gap(x + t * dx) <= 0)
    assert tau < first - (taus[1] - taus[0])
