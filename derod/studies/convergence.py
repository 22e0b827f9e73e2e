"""Mesh refinement against the closed form: a scene at N, 2N, 4N edges from its unperturbed
closed-form start, errors and observed orders (docs/physics.md §5)."""

from __future__ import annotations

from dataclasses import dataclass

from derod.analysis.compare import compare, observed_orders
from derod.errors import DerodError
from derod.scene.load import scene_from_dict
from derod.scene.setup import setup
from derod.scene.spec import Scene
from derod.solvers.relax import relax


@dataclass(frozen=True)
class ConvergenceStudy:
    """Errors per refinement level; ``failed`` names the first level that did not converge
    (the levels before it are kept)."""

    edges: list[int]
    errors: list[dict]
    orders: list[dict]
    failed: str | None = None

    def ratios(self) -> list[dict]:
        """Error ratios between consecutive levels (about 4 for second order)."""
        return [{k: (None if a[k] in (None, 0) or b[k] in (None, 0) else float(a[k] / b[k]))
                 for k in a} for a, b in zip(self.errors[:-1], self.errors[1:], strict=True)]

    def as_dict(self) -> dict:
        return {"edges": self.edges, "errors": self.errors, "orders": self.orders,
                "ratios": self.ratios(), "failed": self.failed}


def check_convergence_scene(scene: Scene) -> None:
    """Raise before any computation if ``scene`` has no closed form to refine against."""
    if scene.lancret is None:
        raise DerodError(f"{scene.name}: --convergence needs a scene with [lancret] "
                         "(a closed form to compare with)")


def convergence_study(scene: Scene, factors: tuple[int, ...] = (1, 2, 4)) -> ConvergenceStudy:
    """Relax ``scene`` at ``factor × rod.edges`` edges from the unperturbed closed form."""
    check_convergence_scene(scene)
    ns = [f * scene.rod.edges for f in factors]
    done: list[int] = []
    rows: list[dict] = []
    for n in ns:
        sc = scene_from_dict(scene.raw, scene.source, overrides={"rod.edges": n})
        su = setup(sc)
        res = relax(su.rod, su.boundary, "newton", **sc.solver.options("newton"))
        if not res.accepted:
            return ConvergenceStudy(done, rows, observed_orders(done, rows),
                                    failed=f"N={n} did not converge: {res.message}")
        done.append(n)
        rows.append(compare(res.rod, su.helix, su.boundary).errors)
    return ConvergenceStudy(done, rows, observed_orders(done, rows))
