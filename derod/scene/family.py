"""A scene as a one-parameter family of rods, for :mod:`derod.analysis.critical`."""

from __future__ import annotations

from derod.analysis.critical import Family
from derod.model.boundary import Boundary
from derod.model.rod import Rod
from derod.scene.load import scene_from_dict
from derod.scene.setup import setup
from derod.scene.spec import Scene

SWEEPABLE = ("rod.length", "lancret.kappa0", "lancret.M3", "lancret.K0", "rod.twist")


def edges_for(scene: Scene, param: str, value: float) -> int:
    """Edges at ``value``: the scene's, or (for rod.length) those keeping its edge length."""
    if param != "rod.length":
        return scene.rod.edges
    h = scene.rod.length / scene.rod.edges
    return max(4, int(round(value / h)))


def scene_family(scene: Scene, param: str) -> Family:
    """``value, edges -> (rod, boundary)``: ``scene`` with ``param = value`` set up on its
    unperturbed closed form (``edges`` None: :func:`edges_for`)."""
    if param not in SWEEPABLE:
        raise ValueError(f"cannot sweep {param!r}: choose one of {', '.join(SWEEPABLE)}")

    def family(value: float, edges: int | None = None) -> tuple[Rod, Boundary]:
        n = edges if edges is not None else edges_for(scene, param, value)
        sc = scene_from_dict(scene.raw, scene.source,
                             overrides={param: float(value), "rod.edges": n,
                                        "start.perturbation": 0.0})
        su = setup(sc)
        return su.rod, su.boundary

    return family
