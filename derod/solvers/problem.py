"""A rod under boundary conditions, seen by the solvers through its free unknowns."""

from __future__ import annotations

import time

import numpy as np

from derod.energy.free_dofs import FreeDofs, free_dofs
from derod.energy.linalg import Hessian
from derod.energy.rod_energy import Evaluation, RodEnergy, lumped_load
from derod.errors import DerodError
from derod.kernels.layout import DOFS_PER_NODE, unpack_q
from derod.model.boundary import Boundary, clamp_edge, place_clamp
from derod.model.lengths import length_multipliers, project_to_lengths, tangent_moves
from derod.model.placement import fit_to
from derod.model.rod import Rod
from derod.model.writhe import link
from derod.solvers.contact import self_contact
from derod.solvers.passage import PassageWatch
from derod.solvers.result import (
    ACCEPT_FRACTION,
    MESSAGES,
    ROUNDOFF_FACTOR,
    RelaxResult,
    Status,
    acceptable,
    accepted_state,
    message_for,
)
from derod.solvers.zero_modes import off_zero_modes as off_open_zero_modes

DEFAULT_RTOL = 1e-9
"""Default relative tolerance: max |free force| ≤ rtol · force_scale (see :func:`resolve_tol`)."""
PLATEAU_FACTOR = 1e3
#: an open rod's Newton step is taken off its zero modes only within this factor of tol (the
#: round-off amplified along them stalls the last steps: derod.solvers.zero_modes)
ZERO_MODE_GATE = 1e3
"""A residual within this multiple of the floor that stops decreasing is at round-off."""
#: a failed run whose tolerance floor (ROUNDOFF_FACTOR × round-off floor) is at least this
#: fraction of the force scale is said to be unresolved: the floor grows as B/h³ (N³ at fixed
#: L) and as EA/h, so there fewer edges (or a less stiff EA), not more, are what helps. It is
#: the acceptance bound: no state with a residual above it is accepted
UNRESOLVED_FRACTION = ACCEPT_FRACTION


def apply_end_rotations(rod: Rod, boundary: Boundary) -> Rod:
    """A copy of ``rod`` with the clamps' prescribed positions, orientations and rotations.

    Positions and orientations are absolute (applying them twice changes nothing). The
    rotation about the tangent is relative: the rotation already applied is kept in
    ``rod.meta["applied_rotation"]`` so that a rod resumed from a result is not rotated twice.
    The interior angles get a linear ramp between the two end rotations as a better initial
    guess. Unknowns held by ``boundary.fixed`` keep their values through these moves (the
    ramps are guesses for the free unknowns), then go to their prescribed values, if any.
    """
    out = rod.copy()
    held = np.concatenate([f.dofs(out.n_edges, out.closed) for f in boundary.fixed]
                          ) if boundary.fixed else None
    q_held = None if held is None else out.q[held]
    done = out.meta.get("applied_rotation", (0.0, 0.0))
    n = out.n_edges
    for side, end, k in (("start", boundary.start, 0), ("end", boundary.end, 1)):
        if end.kind == "clamp" and (end.position is not None or end.orientation is not None):
            j = clamp_edge(n, side)[2]
            out.theta[j] -= done[k]  # the orientation is that of the unrotated clamp
            place_clamp(out, side, end.position, end.rotation_matrix)
            out.theta[j] += done[k]
    want = (boundary.start.rotation, boundary.end.rotation)
    d0, d1 = want[0] - done[0], want[1] - done[1]
    if d0 or d1:
        out.theta += d0 + (d1 - d0) * np.arange(n) / max(n - 1, 1)
        out.meta["applied_rotation"] = want
    if held is not None:
        q = out.q
        q[held] = q_held
        out.set_q(q)
        for f in boundary.fixed:
            f.apply(out)
    return out


class Problem:
    """Working copy of a rod, its energy, and its free unknowns ``free`` (an index set,
    :class:`~derod.energy.free_dofs.FreeDofs`)."""

    def __init__(self, rod: Rod, boundary: Boundary, tol: float | None = None,
                 rtol: float = DEFAULT_RTOL):
        self.rod = apply_end_rotations(fit_to(rod, boundary), boundary)
        self.boundary = boundary
        self.energy = RodEnergy(self.rod, boundary)
        self.free_dofs: FreeDofs = free_dofs(boundary, self.rod.n_edges, self.rod.closed)
        check_sliding(self.rod, boundary)
        self.n_evaluations = 0
        self.t0 = time.perf_counter()
        self.last_finite = self.rod.copy()  # returned instead of a state that became NaN/inf
        self.floor = roundoff_floor(self.rod)
        self.explicit_tol = tol is not None
        self.tol, self.tol_is_floor = resolve_tol(self.rod, boundary, tol, rtol, self.floor)
        self.force_scale = force_scale(self.rod, boundary)
        self.tol_rel = rtol * self.force_scale
        self.limited_by: str | None = None
        # the largest distributed load lumped on one node (None: no distributed load)
        self.node_load = None
        if boundary.load is not None:
            self.node_load = float(np.max(np.linalg.norm(lumped_load(self.rod, boundary),
                                                         axis=1)))
        # the residual cannot see the distributed load: newton then accepts a floor-set
        # tolerance only with a vanishing step, not on a residual plateau
        self.load_unresolved = self.node_load is not None and self.node_load <= self.tol
        # (f, q0): an extra dead load f on the free unknowns, potential −f·(q − q0)
        self.homotopy_load: tuple[np.ndarray, np.ndarray] | None = None
        h = float(np.mean(self.rod.rest_lengths))
        # weights of the step norm: node coordinates in edge lengths, angles in radians
        w = np.ones(self.rod.n_dofs)
        if self.rod.closed:  # the folded layout of a ring: blocks (x, θ)
            w.reshape(-1, DOFS_PER_NODE)[:, :3] = 1.0 / h
        else:
            unpack_q(w)[0][:] = 1.0 / h
        self.weights = self.free_dofs.values(w)
        # passages of the rod through itself along the solver's states
        self.passages = PassageWatch(self.rod.edge_nodes(), self.rod.closed)
        # a ring's link Tw + Wr: changed (by an integer) only if the rod passed through itself
        self.link0 = link(self.rod) if self.rod.closed else None

    def see(self, iteration: int) -> None:
        """Record the current state as the solver's next one (the passage check)."""
        self.passages.see(self.rod.edge_nodes(), iteration)

    def norm(self, d: np.ndarray) -> float:
        """RMS of a step on the free unknowns (nodes in edge lengths, angles in radians)."""
        return float(np.sqrt(np.mean((self.weights * d) ** 2))) if d.size else 0.0

    def converged(self, res: float) -> bool:
        """res ≤ tol; sets ``limited_by = "round-off"`` when the default tol is the floor's."""
        if res <= self.tol:
            self.limited_by = "round-off" if self.tol_is_floor else None
            return True
        return False

    def at_roundoff(self, residuals: list[float], window: int = 3) -> bool:
        """The residual is within PLATEAU_FACTOR of the floor and has not halved in the last
        ``window`` iterations (the floor estimate is only an estimate)."""
        if len(residuals) <= window or residuals[-1] > PLATEAU_FACTOR * self.floor:
            return False
        return min(residuals[-window:]) > 0.5 * min(residuals[:-window])

    def keep_finite(self) -> None:
        """Remember the current state as the last finite one."""
        self.last_finite = self.rod.copy()

    def restore_finite(self) -> None:
        """Make the last finite state the working rod (after NaN/inf)."""
        self.rod = self.last_finite.copy()
        self.energy.rod = self.rod

    def evaluate(self, q: np.ndarray, want: int) -> Evaluation:
        """Energy (and gradient, Hessian) at q, with the homotopy load if one is set."""
        self.n_evaluations += 1
        ev = self.energy.evaluate(q, want)
        if self.homotopy_load is not None:
            f, q0 = self.homotopy_load
            dv = float(f @ (self.free_dofs.values(q) - q0))
            ev.energy -= dv
            ev.work -= dv
            if ev.grad is not None:
                ev.grad[self.free_dofs.sel] -= f  # Tᵀ of it is −f: a tie's follower gets none
        return ev

    def free(self, v: np.ndarray) -> np.ndarray:
        """Tᵀ v: a gradient (n_dofs,) on the free unknowns."""
        return self.free_dofs.take(v)

    @property
    def lo(self) -> int:
        """Start of the free range (DerodError unless the free unknowns are one range)."""
        return self.free_dofs.lo

    @property
    def hi(self) -> int:
        return self.free_dofs.hi

    def residual(self, ev: Evaluation) -> float:
        g = self.free(ev.grad)
        return float(np.max(np.abs(g))) if g.size else 0.0

    def reduced_hessian(self, ev: Evaluation) -> Hessian:
        """Tᵀ H T on the free unknowns: band plus the terms' coupling."""
        return self.free_dofs.hessian(ev.hband, ev.coupling)

    def newton_direction(self, ev: Evaluation) -> tuple[np.ndarray | None, bool]:
        """Solve H d = −g on the free unknowns; (d, positive definite). d None: singular.

        On a closed rod the components of d along its exact zero modes (rigid motions, and
        the uniform twist of an isotropic, naturally straight ring; docs/physics.md §9) are
        removed: H is singular there, so they are round-off amplified by the solve and would
        move the ring rigidly, far enough to lose digits in the coordinates."""
        H = self.reduced_hessian(ev)
        g = self.free(ev.grad)
        d = H.cholesky_solve(-g)
        if d is not None:
            return self.off_zero_modes(d, H, g), True
        d = H.lu_solve(-g)
        if d is None:
            # exactly singular (e.g. a symmetric zero mode): a tiny Levenberg shift
            scale = max(H.diagonal_max(), 1e-300)
            d = H.shifted(1e-12 * scale).lu_solve(-g)
        return (None if d is None else self.off_zero_modes(d, H, g)), False

    def off_zero_modes(self, d: np.ndarray, H: Hessian | None = None,
                       g: np.ndarray | None = None) -> np.ndarray:
        """d minus its least-squares fit by the zero-mode generators of a closed rod; of an
        open rod, by those its supports admit and the Hessian H (on the free unknowns, at the
        gradient g of d's state) annihilates (:mod:`derod.solvers.zero_modes`); an open
        rod's d is returned as it is without H."""
        rod = self.rod
        if not rod.closed:
            if H is None or H.n != d.size:
                return d
            if g is not None and g.size and float(np.max(np.abs(g))) > ZERO_MODE_GATE * self.tol:
                # far from convergence a step along an exact zero mode is a harmless rigid
                # move, and the test cannot tell one from a soft real mode: a compressed
                # column past its Euler load at 2000 and 4000 edges had the rotation about
                # its clamp axis (with a counter-twist; ‖H z‖ ≈ 9) cut from its early steps
                # and went to a buckled minimum, or failed, instead of the straight saddle
                return d
            return off_open_zero_modes(rod, H, self.free_dofs, d, g)
        if not np.isfinite(d).all():
            return d
        G = rod.symmetry_generators()
        isotropic = rod.B2 is None and not np.any(rod.rest_kappa)
        if not isotropic:
            G = G[:, :6]  # the uniform twist is a symmetry only of isotropic, straight rings
        coef, *_ = np.linalg.lstsq(G, d, rcond=None)
        return d - G @ coef

    def step_fraction(self, q: np.ndarray, d: np.ndarray) -> float:
        """The largest fraction τ ∈ [0, 1] of the step q + τ d (d on the free unknowns) that
        every term's guard allows: for self-contact a lower bound of the first time of impact
        (docs/physics.md, "Self-contact"); 1 when no term has a guard."""
        tau = 1.0
        dq = None
        for term in self.energy.terms:
            guard = getattr(term, "max_step_fraction", None)
            if guard is None:
                continue
            if dq is None:
                dq = self.step(np.zeros_like(q), d, 1.0)  # T d on all unknowns
            tau = min(tau, float(guard(self.rod, q, dq)))
        return tau

    def step(self, q: np.ndarray, d: np.ndarray, alpha: float) -> np.ndarray:
        """q + α T d (a new array)."""
        return self.free_dofs.step(q, d, alpha)

    def step_keep_lengths(self, q: np.ndarray, d: np.ndarray, alpha: float) -> np.ndarray:
        """``step``, then the second-order stretch of the step removed from the free nodes.

        A Cartesian step Δe on an edge e changes its length by t·Δe to first order and by
        |Δe_⊥|²/(2|e|) more; that excess, weighted by the stiff EA, is what makes a full
        Newton step along a soft bending mode look bad. One Gauss–Newton projection onto the
        lengths |e| + t·Δe (the first-order prediction) removes it: the smallest node
        correction δx (fixed nodes kept) with t'ᵢ·(δx_{i+1} − δx_i) = −excessᵢ, a tridiagonal
        system. The correction is O(|Δe|²), so Newton stays quadratic.
        """
        out = self.step(q, d, alpha)
        if self.rod.closed:  # the projection is written for an open chain of edges
            return out
        x0 = np.array(unpack_q(q)[0])
        x1 = np.array(unpack_q(out)[0])
        e0 = np.diff(x0, axis=0)
        e1 = np.diff(x1, axis=0)
        l0 = np.linalg.norm(e0, axis=1)
        t0 = e0 / l0[:, None]
        target = l0 + np.einsum("ij,ij->i", t0, e1 - e0)
        l1 = np.linalg.norm(e1, axis=1)
        excess = l1 - target
        if not (np.all(target > 0) and np.isfinite(excess).all()):
            return out
        t1 = e1 / l1[:, None]
        free = self.free_dofs.free_nodes(self.rod.n_nodes)
        lam = length_multipliers(t1, free, -excess)
        if lam is None:
            return out
        unpack_q(out)[0][:] = x1 + tangent_moves(t1, lam, free)
        return out

    def start_at_rest_lengths(self, rod: Rod, iterations: int = 6) -> Rod | None:
        """A copy of ``rod`` with its free nodes moved (Gauss–Newton, smallest displacement)
        so that every edge has its rest length; None if that does not lower the energy (a
        start stretched so much that the projection folds it)."""
        if rod.closed:  # the projection is written for an open chain of edges
            return None
        free = self.free_dofs.free_nodes(rod.n_nodes)
        x = project_to_lengths(rod.nodes, rod.rest_lengths, free, iterations)
        if x is None:
            return None
        out = rod.copy()
        out.nodes[:] = x
        e0 = self.energy.evaluate(rod.q, 0).energy
        out.refresh_frames()
        saved = self.energy.rod
        self.energy.rod = out
        e1 = self.energy.evaluate(out.q, 0).energy
        self.energy.rod = saved
        return out if np.isfinite(e1) and e1 < e0 else None

    def result(self, method: str, status: Status, residuals: list[float], ev: Evaluation,
               iterations: int, positive_definite: bool | None = None, **extra) -> RelaxResult:
        res = residuals[-1] if residuals else float("nan")
        r0 = residuals[0] if residuals else float("nan")
        floor = roundoff_floor(self.rod)
        if status == Status.SUCCESS and not acceptable(res, self.force_scale):
            # the acceptance rule (derod.solvers.result): a stop at a floor-set tolerance or
            # on a round-off plateau is no equilibrium when the residual is not small against
            # the loads
            status = Status.STAGNATED
            self.limited_by = None
        self.see(iterations)  # the state returned (a best or last finite one) is on the path
        link1 = link(self.rod) if self.link0 is not None else None
        if link1 is not None:
            # a ring: the link decides (a function of the two states alone); the passages
            # counted along the path only say where
            crossed = abs(link1 - self.link0) > 0.5
        else:
            # an open rod, or a ring too long for the O(N²) writhe: the signed passages
            crossed = self.passages.net != 0 and self.rod.closed
        if crossed and (status == Status.SUCCESS or res <= ROUNDOFF_FACTOR * floor) and \
                status not in (Status.INTERRUPTED, Status.STOPPED, Status.NOT_FINITE):
            status = Status.SELF_PASSAGE  # an equilibrium of another topology, not the scene's
        message = message_for(status, method)
        limited_by = self.limited_by if status == Status.SUCCESS else None
        if limited_by == "round-off" and res > self.tol:
            message = (f"converged at round-off: the residual stopped falling at {res:.2e} "
                       f"with a vanishing Newton step, within {PLATEAU_FACTOR:g} × the "
                       f"estimated round-off floor (about {floor:.1e}) of this rod, above "
                       f"tol {self.tol:.2e}")
        elif limited_by == "round-off":
            message = (f"converged at round-off: residual {res:.2e} ≤ tol {self.tol:.2e}, which "
                       f"the round-off floor of this rod sets (10 × about {floor:.1e}; "
                       f"rtol · force scale, {self.tol_rel:.1e}, is below what double "
                       "precision can resolve)")
            if self.node_load is not None and self.node_load <= self.tol:
                message += (f"; warning: the distributed load on one node (at most "
                            f"{self.node_load:.1e}) is below this tolerance, so the residual "
                            "does not resolve it: compare with a run on fewer edges")
        limit, scale = ROUNDOFF_FACTOR * floor, self.force_scale
        if status != Status.SUCCESS and accepted_state(status, res, floor, scale):  # at the floor
            reason = MESSAGES[status].split(": ", 1)[1].split(" (")[0]
            message = (f"converged at round-off: the solver stopped ({reason}) with the "
                       f"residual {res:.2e} within {ROUNDOFF_FACTOR:g} × the round-off floor "
                       f"(about {floor:.1e}) of this rod, the smallest it can resolve")
            if self.explicit_tol:
                message += (f"; the tol asked for, {self.tol:.2e}, is below that floor and "
                            "was not met: raise it (or leave tol unset: the default is "
                            "relative and never below the floor)")
        elif status not in (Status.SUCCESS, Status.INTERRUPTED, Status.STOPPED) and \
                limit >= UNRESOLVED_FRACTION * scale:
            stretch = _stretching_dominates(self.rod)
            message = MESSAGES[status] + (
                f"; at {self.rod.n_edges} edges ten times the round-off floor of the node "
                f"coordinates (floor about {floor:.1e}: one ulp of them times "
                f"{'EA/h' if stretch else 'B/h³'}) is "
                f"{100 * limit / scale:.2g} % of the rod's force scale ({scale:.2g}): double "
                f"precision {'cannot resolve' if limit >= scale else 'barely resolves'} this "
                "equilibrium and the Newton steps follow the round-off. " + (
                    "Use a smaller stretching stiffness rod.stretching (EA: an inextensible rod "
                    "needs EA only some decades above B/L²) or fewer edges" if stretch else
                    "Use fewer edges (the floor grows as N³ at a fixed length)"))
        elif status in (Status.MAX_ITER, Status.LINE_SEARCH, Status.STAGNATED) and \
                res <= PLATEAU_FACTOR * floor:
            message = MESSAGES[status] + (
                f"; the residual {res:.2e} has reached the round-off floor (about "
                f"{floor:.1e}) of this rod: " + (
                    "a smaller tol cannot be met, raise it (or leave tol unset: the default is "
                    "relative and never below the floor)" if self.explicit_tol else
                    f"it is not within {ROUNDOFF_FACTOR:g} × that floor, so the state is not "
                    "accepted: resume from it, or use fewer edges"))
        message += _passage_note(self.passages, self.rod.closed, crossed,
                                 None if link1 is None else (self.link0, link1))
        # with a contact term ([contact]), its radius is the section's and the barrier keeps
        # edges apart; without, the rod's radius and the warning that nothing keeps them apart
        spec = self.rod.meta.get("contact") if isinstance(self.rod.meta, dict) else None
        contact = self_contact(self.rod, spec.get("radius") if spec else None)
        if contact.self_intersecting:
            message += (f"; warning: the rod passes through itself (edges {contact.pair[0]} "
                        f"and {contact.pair[1]} are {contact.min_distance:.2e} apart, less "
                        f"than the section diameter {contact.contact_radius:.2e}" + (
                            ")" if spec else "; no contact term keeps edges apart: add "
                            "[contact] to the scene)"))
        return RelaxResult(
            rod=self.rod, method=method, status=status, message=message,
            residual_floor=floor,
            iterations=iterations, residual=res,
            residual_relative=(res / r0 if r0 > 0 else 0.0) if np.isfinite(r0) else float("nan"),
            residual_history=np.asarray(residuals), energy=float(ev.energy),
            energy_parts=energy_parts(ev),
            wall_s=time.perf_counter() - self.t0, n_evaluations=self.n_evaluations,
            positive_definite=positive_definite, tol=self.tol, limited_by=limited_by,
            min_distance=contact.min_distance, contact_radius=contact.contact_radius,
            self_intersecting=contact.self_intersecting, force_scale=self.force_scale,
            self_passages=self.passages.count, self_passages_net=self.passages.net, **extra,
        )


def _passage_note(watch: PassageWatch, closed: bool, crossed: bool,
                  links: tuple[float, float] | None) -> str:
    """What the message says of the rod's passages through itself ('' if none seen)."""
    if watch.first is None and not crossed:
        return ""
    where = ""
    if watch.first is not None:
        it, p = watch.first
        where = (f" (first between iterations {max(it - 1, 0)} and {it}, edges {p.i} and "
                 f"{p.j}; {watch.count} edge passage{'s' if watch.count != 1 else ''} counted)")
    if not crossed:
        kind = "ring keeps its link" if links else "rod"
        return (f"; warning: the rod's edges passed through each other during the solve{where}; "
                f"the {kind}{'' if links else ' may have changed its topology'} (derod has no "
                "contact model)")
    what = (f": its link Tw + Wr went from {links[0]:.4f} to {links[1]:.4f} turns" if links
            else f": the signed passages sum to {watch.net:+d}")
    return (f"; the rod passed through itself during the solve{where}{what}. derod has no "
            "contact model, so this state is not an equilibrium of the scene as posed: start "
            "closer (smaller perturbation), take smaller steps (newton instead of minimize, or "
            "dynamics with a smaller dt), or change the scene")

def roundoff_floor(rod: Rod) -> float:
    """Estimated smallest reachable residual: node coordinates are stored to one ulp of
    max |x|, and an ulp moves the forces by about ulp · (EA/|ē| + B/|ē|³)."""
    ulp = float(np.spacing(np.max(np.abs(rod.nodes))))
    le = rod.rest_lengths
    B = np.maximum(*rod.bending_pair())
    return 2.0 * ulp * float(np.max(rod.EA / le + B / le**3))


def _stretching_dominates(rod: Rod) -> bool:
    """EA/h, not B/h³, sets the round-off floor of ``rod``."""
    le = rod.rest_lengths
    B = np.maximum(*rod.bending_pair())
    return bool(np.max(rod.EA / le) > np.max(B / le**3))


def check_sliding(rod: Rod, boundary: Boundary) -> None:
    """DerodError unless the end edge of every sliding clamp lies along its axis (the clamp
    holds it there; the placement puts a straight rod along its own axis)."""
    if rod.closed:
        return
    n = rod.n_edges
    for side, end, (i, k) in (("start", boundary.start, (0, 1)),
                              ("end", boundary.end, (n - 1, n))):
        if end.kind != "slide":
            continue
        e = rod.nodes[k] - rod.nodes[i]
        t = e / np.linalg.norm(e)
        axis = {"x": 0, "y": 1, "z": 2}[end.axis]
        if abs(abs(t[axis]) - 1.0) > 1e-9:
            raise DerodError(f"boundary.{side}: a sliding clamp along {end.axis} holds its end "
                             f"edge along {end.axis}, but the rod's end edge has the tangent "
                             f"{tuple(round(float(c), 6) for c in t)}")


def force_scale(rod: Rod, boundary: Boundary) -> float:
    """Force scale of a rod (force units, as the residual): B_max / L² (the Euler buckling
    load scale) plus the dead end loads |F| + |M| / L and the total distributed load
    ∫ |q| ds."""
    L = float(np.sum(rod.rest_lengths))
    f = float(np.max(np.maximum(*rod.bending_pair()))) / L**2
    for end in (boundary.start, boundary.end):
        if end.loaded:
            f += float(np.linalg.norm(end.force)) + float(np.linalg.norm(end.couple)) / L
    if boundary.load is not None:
        f += float(np.sum(np.linalg.norm(lumped_load(rod, boundary), axis=1)))
    return f


def resolve_tol(rod: Rod, boundary: Boundary, tol: float | None, rtol: float,
                floor: float | None = None) -> tuple[float, bool]:
    """The absolute residual tolerance of a run, and whether it was set by the round-off floor.

    ``tol`` given: it is used as is (absolute, max |free generalized force| in the rod's
    units); a ``tol`` below the floor is not met, and the run says so. ``tol`` None: the
    default ``max(rtol · force_scale, ROUNDOFF_FACTOR · floor)``, which means the same
    relative accuracy at every N and never asks for less than round-off; when the floor term
    is the larger, a converged run reports ``limited_by = "round-off"``. Either way the
    tolerance is at most ACCEPT_FRACTION · force_scale (the acceptance rule,
    :mod:`derod.solvers.result`): a rod whose floor is above that cannot converge.
    """
    if floor is None:
        floor = roundoff_floor(rod)
    if tol is not None:
        if not (np.isfinite(tol) and tol > 0):
            raise ValueError(f"tol must be > 0, got {tol!r}")
        return min(float(tol), ACCEPT_FRACTION * force_scale(rod, boundary)), False
    if not (np.isfinite(rtol) and rtol > 0):
        raise ValueError(f"rtol must be > 0, got {rtol!r}")
    scale = force_scale(rod, boundary)
    rel = rtol * scale
    if rel >= ROUNDOFF_FACTOR * floor:
        return min(rel, ACCEPT_FRACTION * scale), False
    return min(ROUNDOFF_FACTOR * floor, ACCEPT_FRACTION * scale), True


def energy_parts(ev: Evaluation) -> dict[str, float]:
    """The energy by part: bend, twist, stretch, load (always), those of any other term,
    and the total."""
    out = {"bend": float(ev.bend), "twist": float(ev.twist), "stretch": float(ev.stretch),
           "load": float(ev.work)}
    out.update({k: float(v) for k, v in ev.parts.items() if k not in out})
    out["total"] = float(ev.energy)
    return out


def finite(ev: Evaluation) -> bool:
    return bool(np.isfinite(ev.energy) and (ev.grad is None or np.isfinite(ev.grad).all()))
