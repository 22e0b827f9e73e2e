"""Shared test helpers: random rods for the kernel checks.

The helpers are exposed as session-scoped fixtures that return plain functions, so that they
can be used from Hypothesis tests (function-scoped fixtures are not reset between examples).
"""

from __future__ import annotations

import numpy as np
import pytest

from derod.model.rod import Rod


def random_curve(rng: np.random.Generator, n_edges: int, max_turn: float = 0.8) -> np.ndarray:
    """Nodes (n_edges+1, 3) of a random space curve: edge lengths in [0.5, 1.5], turning
    angle between consecutive edges at most ``max_turn`` (rad), so no edge folds back."""
    t = rng.standard_normal(3)
    t /= np.linalg.norm(t)
    x = [rng.standard_normal(3)]
    for _ in range(n_edges):
        x.append(x[-1] + rng.uniform(0.5, 1.5) * t)
        # rotate t by a random angle <= max_turn about a random axis normal to it
        w = rng.standard_normal(3)
        w -= (w @ t) * t
        w /= np.linalg.norm(w)
        phi = rng.uniform(0.0, max_turn)
        t = np.cos(phi) * t + np.sin(phi) * w
    return np.array(x)


def random_rod(rng: np.random.Generator, n_edges: int, rest_strain: float = 0.3) -> Rod:
    """A random rod: random curve and material frame, per-edge B, C, EA in [0.3, 3], random
    rest curvatures/twists of size ~``rest_strain``, rest lengths off by up to 20 %, and
    random angles θ. Its stored reference frames are those of its own configuration."""
    x = random_curve(rng, n_edges)
    rod = Rod.from_nodes(
        x,
        rng.uniform(0.3, 3.0, n_edges),
        rng.uniform(0.3, 3.0, n_edges),
        rng.uniform(0.3, 3.0, n_edges),
        d1=rng.standard_normal((n_edges, 3)),
        rest="initial",
    )
    rod.rest_kappa = rod.rest_kappa + rest_strain * rng.standard_normal((n_edges - 1, 4))
    rod.rest_twist = rod.rest_twist + rest_strain * rng.standard_normal(n_edges - 1)
    rod.rest_lengths = rod.rest_lengths * rng.uniform(0.8, 1.2, n_edges)
    rod.theta = rng.uniform(-np.pi, np.pi, n_edges)
    return rod


def perturb(rod: Rod, rng: np.random.Generator, frac: float) -> Rod:
    """Move every node by ``frac`` times the shortest edge length in a random direction and
    every angle by up to ``frac`` rad, WITHOUT refreshing the stored reference frames: the
    configuration is then away from the reference state of the stored frames."""
    out = rod.copy()
    lmin = float(np.linalg.norm(np.diff(rod.nodes, axis=0), axis=1).min())
    dirs = rng.standard_normal(rod.nodes.shape)
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    out.nodes += frac * lmin * dirs
    out.theta += frac * rng.uniform(-1.0, 1.0, rod.n_edges)
    return out


@pytest.fixture(scope="session")
def make_random_rod():
    """``make_random_rod(rng, n_edges, rest_strain=0.3)`` → :func:`random_rod`."""
    return random_rod


@pytest.fixture(scope="session")
def make_perturbed():
    """``make_perturbed(rod, rng, frac)`` → :func:`perturb`."""
    return perturb


@pytest.fixture(scope="session")
def make_random_curve():
    """``make_random_curve(rng, n_edges, max_turn=0.8)`` → :func:`random_curve`."""
    return random_curve


@pytest.fixture(autouse=True)
def _release_output_dirs():
    """Output directories locked by a test are released after it (as the CLI does at exit)."""
    yield
    from derod.output.files import release_outputs

    release_outputs()
