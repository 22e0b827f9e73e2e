"""derod (Newton, implicit damped dynamics) against PyElastica (damped explicit stepping).

The clamped Lancret helix of paper case (b) (scene ``fig1b``: B = 1 + 0.007 s, C = 0.9 B,
M3 = 0.05, kF(0) = 0.24) with L = 20 and L = 30, 100 elements, both ends clamped at the
closed form, started from the same 2 % (of r0) smooth perturbation of the nodes. Each method
runs until the centerline is within TARGET = 1e-3 (relative to r0) of the closed form, and the
wall time is reported. Optional: skipped (exit 0) when ``pyelastica`` is not installed
(``pip install pyelastica`` or the ``[bench]`` extra).

* derod ``newton``: ``relax(start, boundary, "newton", tol=1e-9)`` (to convergence; the
  criterion is checked on the result). Median of REPEAT runs after a warm-up.
* derod ``dynamics`` (backward Euler, unit mass per length): an untimed scouting run keeps a
  frame every step and gives the first step k at which the criterion holds; the timed runs use
  ``max_iter=k`` (median of REPEAT). If no step meets it, the run to ``tol`` is timed.
* PyElastica: CosseratRod on the same start (nodes of derod's start rod, directors d1, d2, d3 =
  rows of ``director_collection`` from derod's material frame, so there is no initial shear),
  rest state straight with rest lengths L/N (as derod), bend matrix B, B, C at the Voronoi
  points, shear/stretch matrix SHEAR_FACTOR · B (derod's default EA = 4 B / r², r = 0.05),
  ``FixedConstraint`` on nodes 0, N and elements 0, N-1, ``AnalyticalLinearDamper``
  (uniform constant), ``PositionVerlet``, stepped manually; the criterion is checked every
  CHECK_EVERY steps; stopped at CAP_S seconds. Only the stepping loop is timed (after one
  warm-up simulation that compiles PyElastica's Numba kernels).

Last line: ``vs_pyelastica n=100 derod_s=… pyelastica_s=… speedup=…`` for L = 20 (derod_s is
the Newton time; speedup = pyelastica_s / derod_s).
"""

from __future__ import annotations

import statistics
import sys
import time
from importlib.metadata import version

import numpy as np

try:
    import elastica as ea
except ImportError:
    print("bench_vs_pyelastica: skipped: pyelastica is not installed "
          "(pip install pyelastica, or pip install -e '.[bench]')")
    sys.exit(0)

from derod.analysis.compare import compare
from derod.scene import load_scene
from derod.scene.setup import Setup, setup
from derod.solvers.relax import relax

N = 100
LENGTHS = (20.0, 30.0)
TARGET = 1e-3  # max |x - X(s)| / r0
PERTURBATION = 0.02
SEED = 1
REPEAT = 3

# derod dynamics (backward Euler): dt resolves the slowest bending period (~100 time units at
# L = 20, unit mass per length); damping ~ critical for that mode.
DYN_DT = 10.0
DYN_DAMPING = 0.1

# PyElastica (tuned by hand on this machine, see benchmarks/README.md)
PE_DT = 4e-3  # explicit limit ~ h sqrt(rho A / S) = 5e-3 at L = 20 (h = 0.2)
PE_DAMPING = {20.0: 0.085, 30.0: 0.02}  # uniform_damping_constant (1/time)
PE_RADIUS = 0.4  # sets the rotary inertia only (stiffnesses are overridden); mass/length = 1
SHEAR_FACTOR = 1600.0  # shear and stretch stiffness = SHEAR_FACTOR * B(s)
CHECK_EVERY = 500
CAP_S = 300.0


def make_setup(length: float) -> Setup:
    scene = load_scene("fig1b", {"rod.length": length, "rod.edges": N,
                                 "start.perturbation": PERTURBATION, "start.seed": SEED})
    return setup(scene)


def centerline_error(nodes: np.ndarray, su: Setup) -> float:
    """max |x_i − X(s_i)| / r0 over the nodes at the rod's own arclengths s_i inside [0, L]
    (centred clamps put the outer nodes half an edge beyond the ends: comparing node i with
    X(i L/N) instead had a floor of h/(2 r0) = 0.025 at L = 20, above TARGET)."""
    s = su.start.arclength_nodes()
    inside = (s >= 0.0) & (s <= su.helix.length)
    gap = nodes[inside] - su.helix.centerline(s[inside])
    return float(np.max(np.linalg.norm(gap, axis=1)) / su.helix.r0)


def median_time(fn, repeat: int = REPEAT):
    out, times = None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def run_newton(su: Setup) -> dict:
    relax(su.start, su.boundary, "newton", tol=1e-9)  # warm-up
    t, res = median_time(lambda: relax(su.start, su.boundary, "newton", tol=1e-9))
    err = compare(res.rod, su.helix).errors["centerline"]
    return {"method": "derod newton", "time_s": t, "steps": res.iterations, "err": err,
            "reached": err <= TARGET, "note": f"{res.status.name}, tol 1e-9"}


def run_dynamics(su: Setup) -> dict:
    opts = {"dt": DYN_DT, "damping": DYN_DAMPING, "tol": 1e-7, "max_iter": 20000}
    scout = relax(su.start, su.boundary, "dynamics", frame_every=1, **opts)  # also warms up
    errs = [centerline_error(rod.nodes, su) for _, rod in scout.frames]  # (time, Rod)
    k = next((i for i, e in enumerate(errs) if e <= TARGET), None)
    if k is not None:
        opts["max_iter"] = k
    t, res = median_time(lambda: relax(su.start, su.boundary, "dynamics", **opts))
    err = compare(res.rod, su.helix).errors["centerline"]
    note = (f"stopped at step {k}" if k is not None
            else f"never within target; {res.status.name} at tol 1e-7")
    return {"method": "derod dynamics", "time_s": t, "steps": res.iterations, "err": err,
            "reached": err <= TARGET, "note": note}


class _Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Damping):
    pass


def pyelastica_sim(su: Setup, damping: float):
    """A finalized PyElastica simulation on derod's perturbed start, and its rod."""
    # derod's clamps are centred: the end nodes sit half an edge beyond s = 0 and s = L, so the
    # PyElastica rod spans the same nodes (length L + h, its arclengths s from −h/2), not L
    s = su.start.arclength_nodes()
    length = float(s[-1] - s[0])
    sm = 0.5 * (s[:-1] + s[1:])
    density = 1.0 / (np.pi * PE_RADIUS**2)  # unit mass per length, as derod's dynamics
    rod = ea.CosseratRod.straight_rod(
        N, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), length,
        PE_RADIUS, density, youngs_modulus=1.0, shear_modulus=1.0)
    # straight rest state with rest lengths L/N and zero rest curvature; the start is derod's
    rod.position_collection[:] = su.start.nodes.T
    d1, d2 = su.start.material_frame()
    rod.director_collection[0] = d1.T
    rod.director_collection[1] = d2.T
    rod.director_collection[2] = su.start.tangents().T
    b_vor = 1.0 + 0.007 * s[1:-1]
    rod.bend_matrix[0, 0, :] = b_vor
    rod.bend_matrix[1, 1, :] = b_vor
    rod.bend_matrix[2, 2, :] = 0.9 * b_vor
    for k in range(3):
        rod.shear_matrix[k, k, :] = SHEAR_FACTOR * (1.0 + 0.007 * sm)
    sim = _Simulator()
    sim.append(rod)
    sim.constrain(rod).using(ea.FixedConstraint, constrained_position_idx=(0, -1),
                             constrained_director_idx=(0, -1))
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=damping,
                          time_step=PE_DT)
    sim.finalize()
    return sim, rod


def run_pyelastica(su: Setup) -> dict:
    damping = PE_DAMPING[su.helix.length]
    sim, rod = pyelastica_sim(su, damping)
    stepper = ea.PositionVerlet()
    t_sim, step, err = 0.0, 0, centerline_error(rod.position_collection.T, su)
    t0 = time.perf_counter()
    while True:
        for _ in range(CHECK_EVERY):
            t_sim = stepper.step(sim, t_sim, PE_DT)
        step += CHECK_EVERY
        err = centerline_error(rod.position_collection.T, su)
        elapsed = time.perf_counter() - t0
        if not np.isfinite(err) or err <= TARGET or elapsed >= CAP_S:
            break
    capped = err > TARGET
    note = (f"dt {PE_DT:g}, damping {damping:g}, t = {t_sim:.0f}"
            + (f"; CAPPED at {CAP_S:.0f} s" if capped else ""))
    return {"method": "pyelastica", "time_s": elapsed, "steps": step, "err": err,
            "reached": not capped, "note": note}


def warm_up_pyelastica() -> None:
    su = make_setup(LENGTHS[0])
    sim, _ = pyelastica_sim(su, PE_DAMPING[LENGTHS[0]])
    stepper = ea.PositionVerlet()
    t = 0.0
    for _ in range(10):
        t = stepper.step(sim, t, PE_DT)


def main() -> None:
    print(f"bench_vs_pyelastica: clamped Lancret helix case (b), N = {N}, "
          f"{PERTURBATION:.0%} perturbed start, target centerline error {TARGET:g} (of r0); "
          f"pyelastica {version('pyelastica')}")
    warm_up_pyelastica()
    rows = []
    for length in LENGTHS:
        su = make_setup(length)
        disc = compare(relax(su.start, su.boundary, "newton", tol=1e-9).rod,
                       su.helix).errors["centerline"]
        print(f"L = {length:g}: r0 = {su.helix.r0:.5f}, start error "
              f"{centerline_error(su.start.nodes, su):.4f}, derod N = {N} equilibrium error "
              f"{disc:.2e}", flush=True)
        for fn in (run_newton, run_dynamics, run_pyelastica):
            row = fn(su)
            row["L"] = length
            rows.append(row)
            print(f"  {row['method']}: {row['time_s']:.4g} s", flush=True)
    print()
    print(f"{'L':>4} {'method':<15} {'time_s':>10} {'steps':>8} {'centerline':>11} "
          f"{'reached':>8}  note")
    for r in rows:
        print(f"{r['L']:>4g} {r['method']:<15} {r['time_s']:>10.4g} {r['steps']:>8d} "
              f"{r['err']:>11.3e} {('yes' if r['reached'] else 'NO'):>8}  {r['note']}")
    for length in LENGTHS:
        by = {r["method"]: r for r in rows if r["L"] == length}
        pe = by["pyelastica"]["time_s"]
        print(f"L = {length:g}: pyelastica / newton = {pe / by['derod newton']['time_s']:.4g}, "
              f"pyelastica / dynamics = {pe / by['derod dynamics']['time_s']:.4g}")
    by = {r["method"]: r for r in rows if r["L"] == LENGTHS[0]}
    d_s, p_s = by["derod newton"]["time_s"], by["pyelastica"]["time_s"]
    print(f"vs_pyelastica n={N} derod_s={d_s:.6g} pyelastica_s={p_s:.6g} "
          f"speedup={p_s / d_s:.6g}")


if __name__ == "__main__":
    main()
