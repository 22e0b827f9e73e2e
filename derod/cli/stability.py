"""``derod stability SCENE``: spectrum and Morse index at an equilibrium, or along a sweep.

Without ``--sweep``: relax the scene (from its closed form when it has one) and print the
lowest eigenvalues of the mass-weighted Hessian, the Morse index and whether it is stable;
write ``DIR/stability.json``, the state and the lowest modes as VTK. With
``--sweep PARAM=LO:HI:N``: the same at N values, the located critical values, and a plot.

SIGINT, SIGTERM and SIGHUP stop the run (at the next Newton iteration of the relaxation, or
after the sweep or continuation point being computed): ``stability.json`` then has
``"status": "interrupted"`` and what was done (the relaxed state so far in ``state.npz``, or
the finished points), and the exit status is 128 + the signal (130, 143, 129).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from derod.analysis.branch_parameter import LoadParameter
from derod.analysis.continuation import continue_branch
from derod.analysis.equilibrium import Equilibrium
from derod.analysis.spectrum import dynamic_confirmation
from derod.cli.arguments import positive_float
from derod.errors import DerodError
from derod.output.figures import plot_continuation, plot_sweep
from derod.output.files import atomic_write_json, prepare_output_dir
from derod.output.report import provenance
from derod.output.rod_vtk import centerline_of, mesh_arclengths, rod_fields
from derod.output.state import load_start, save_state
from derod.output.vtk import mode_meshes, write_mesh, write_series
from derod.scene import load_scene, parse_override
from derod.scene.family import SWEEPABLE
from derod.scene.setup import setup
from derod.solvers.defaults import RTOL
from derod.solvers.interrupt import Interrupted, SolverInterrupt, deferred_signals
from derod.solvers.result import CONVERGED, DONE, INTERRUPTED
from derod.studies.stability import (
    at_equilibrium,
    continuation_record,
    helix_record,
    relax_equilibrium,
    relax_record,
    stability_sweep,
)


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", nargs="?", default="fig1b", help="scene name or TOML file")
    p.add_argument("--modes", type=int, default=6, metavar="K", help="eigenpairs (default 6)")
    p.add_argument("--sweep", metavar="PARAM=LO:HI:N",
                   help=f"sweep one of {', '.join(SWEEPABLE)} over N values in [LO, HI]")
    p.add_argument("--continue", dest="cont", metavar="PARAM=LO:HI",
                   help="pseudo-arclength continuation from LO to HI in boundary.end_rotation "
                        "(clamped end, about its tangent), boundary.end_force (magnitude along "
                        "--direction), boundary.end_displacement (the clamp at s = L moved by "
                        "λ along --direction) or boundary.end_turn (the clamp turned by λ rad "
                        "about --direction), with branch switching at the first loss of "
                        "stability")
    p.add_argument("--direction", "--force-direction", dest="force_direction",
                   default=None, metavar="X,Y,Z",
                   help="with --continue: direction of the end force or displacement, or the "
                        "turn axis (default: along the end tangent t at s = L, compressive for a "
                        "positive value: force and displacement along −t, the turn about t)")
    p.add_argument("--tol", type=positive_float,
                   help="absolute residual tolerance of every equilibrium (solver.tol; "
                        "default: relative, --rtol)")
    p.add_argument("--rtol", type=positive_float,
                   help=f"relative residual tolerance (solver.rtol, default {RTOL:g})")
    p.add_argument("--extrapolate", action="store_true",
                   help="with --sweep: locate every critical value again at h/2 and h/4 (twice "
                        "and four times the edges) and report the observed order and the "
                        "Richardson value with an error estimate")
    p.add_argument("--no-fold", action="store_true",
                   help="with --sweep of a scene with [lancret]: locate and classify the "
                        "helix's critical points only, without following the branch that "
                        "bifurcates at each to its fold (where an imperfect rod jumps)")
    p.add_argument("--edges", type=int, help="number of edges (overrides rod.edges)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key (repeatable)")
    p.add_argument("--no-mass-weighting", action="store_true",
                   help="eigenvalues of the plain Hessian instead of H v = λ M v")
    p.add_argument("--dynamic", action="store_true",
                   help="(single equilibrium) also perturb it along its lowest mode and run damped "
                        "dynamics: does the rod return or depart? (writes dynamic.pvd)")
    p.add_argument("--out", type=Path,
                   help="output directory (default: the scene's output.dir + '_stability')")
    p.add_argument("--force", action="store_true", help="allow a non-empty output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no table")


MAX_SWEEP_POINTS = 10_000


def parse_sweep(text: str) -> tuple[str, np.ndarray]:
    """``PARAM=LO:HI:N`` → (param, values)."""
    try:
        param, rng = text.split("=", 1)
        lo, hi, n = rng.split(":")
        lo, hi, n = float(lo), float(hi), int(n)
    except ValueError:
        raise DerodError(f"--sweep: expected PARAM=LO:HI:N, got {text!r}") from None
    param = param.strip()
    if param not in SWEEPABLE:
        raise DerodError(f"--sweep: cannot sweep {param!r} (choose one of {', '.join(SWEEPABLE)})")
    if n < 2 or not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        raise DerodError(f"--sweep: need LO < HI and N >= 2, got {text!r}")
    if n > MAX_SWEEP_POINTS:
        raise DerodError(f"--sweep: at most {MAX_SWEEP_POINTS} values, got N = {n}")
    return param, np.linspace(lo, hi, n)


CONTINUABLE = {"boundary.end_rotation": "end_rotation", "boundary.end_force": "end_force",
               "boundary.end_displacement": "end_displacement",
               "boundary.end_turn": "end_turn"}


def parse_continue(text: str) -> tuple[str, float, float]:
    """``PARAM=LO:HI`` → (param, lo, hi)."""
    try:
        param, rng = text.split("=", 1)
        lo, hi = (float(v) for v in rng.split(":"))
    except ValueError:
        raise DerodError(f"--continue: expected PARAM=LO:HI, got {text!r}") from None
    param = param.strip()
    if param not in CONTINUABLE:
        raise DerodError(f"--continue: cannot continue in {param!r} "
                         f"(choose one of {', '.join(CONTINUABLE)})")
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo == hi:
        raise DerodError(f"--continue: need finite LO != HI, got {text!r}")
    return param, lo, hi


def _continue(scene, args, out: Path, param: str, lo: float, hi: float,
              on_point=None) -> int:
    direction = None
    if args.force_direction is not None:
        try:
            direction = tuple(float(v) for v in args.force_direction.split(","))
            if len(direction) != 3 or not np.all(np.isfinite(direction)) or \
                    not np.any(direction):
                raise ValueError
        except ValueError:
            raise DerodError("--direction: expected three finite numbers X,Y,Z, not all zero, "
                             f"got {args.force_direction!r}") from None
    su = setup(scene)
    newton = scene.solver.options("newton")
    bar = tqdm(desc=f"continue {param}", disable=True if args.quiet else None, leave=False,
               unit="pt")
    c = continue_branch(su.rod, su.boundary, CONTINUABLE[param], lo, hi, k=min(args.modes, 4),
                        direction=direction, callback=lambda p: _progress(bar, on_point, p),
                        tol=newton["tol"], rtol=newton["rtol"])
    bar.close()
    report = {"scene": scene.name, **continuation_record(param, c, su.rod),
              "provenance": provenance(scene.raw, None, None)}
    transverse = report["continuation"]["max_displacement"]
    atomic_write_json(out / "stability.json", report)
    plot_continuation(out / "continuation.png", param, c.points, transverse, c.critical,
                      title=scene.title)
    loaded = LoadParameter(su.rod, su.boundary, CONTINUABLE[param], direction)
    for b in sorted({p.branch for p in c.points}):
        last = [p for p in c.points if p.branch == b][-1]
        # the fields of rod.vtu, with the loads at the branch end's parameter value
        pd, cd = rod_fields(last.rod, None, loaded.boundary(last.param))
        write_mesh(out / f"branch_{b}_end.vtu", centerline_of(last.rod, None, pd, cd),
                   {param: float(last.param)})
        # every point of a branch is a corrector-converged equilibrium
        save_state(out / f"branch_{b}_end.npz", last.rod, su.boundary, scene.raw, CONVERGED)
    if not args.quiet:
        print(f"{scene.title}: continuation in {param} from {lo:g} to {hi:g}: {c.status} "
              f"({c.message}), {len(c.points)} points")
        for cr in c.critical:
            how = "located" if cr["resolved"] else f"NOT located: {cr['reason']}"
            print(f"  critical {param} = {cr['value']:.10g} on branch {cr['branch']}: "
                  f"{cr['kind']}, multiplicity {cr['multiplicity']} (Morse index "
                  f"{cr['morse_before']} → {cr['morse_after']}; {how})")
        switched = [p for p in c.points if p.branch == 1]
        if switched:
            print(f"  switched to the post-critical branch at {param} = {switched[0].param:.6g};"
                  f" at the end its largest displacement is {transverse[-1]:.4g}, "
                  f"Morse index {c.points[-1].morse_index}")
        print(f"  written to {out}/")
    return 0 if c.status == DONE else 1


def _check_combination(args) -> None:
    """Options that would be ignored in the mode chosen are refused (before any work)."""
    if args.sweep and args.cont:
        raise DerodError("--sweep and --continue: choose one (a sweep samples the parameter "
                         "and locates its critical values, a continuation follows one branch)")
    if getattr(args, "no_fold", False) and not args.sweep:
        raise DerodError("--no-fold needs --sweep (the folds of a sweep's critical points)")
    if args.extrapolate and not args.sweep:
        raise DerodError("--extrapolate needs --sweep (it locates the sweep's critical values "
                         "again at h/2 and h/4)")
    if args.dynamic and (args.cont or args.sweep):
        raise DerodError("--dynamic is for a single equilibrium (not with --sweep or "
                         "--continue)")
    if args.force_direction is not None and not args.cont:
        raise DerodError("--direction needs --continue (the direction of its end force, "
                         "displacement or turn)")


def run(args) -> int:
    _check_combination(args)
    overrides = {"start.perturbation": 0.0}
    if args.edges is not None:
        overrides["rod.edges"] = args.edges
    for key, attr in (("solver.tol", "tol"), ("solver.rtol", "rtol")):
        if getattr(args, attr, None) is not None:
            overrides[key] = getattr(args, attr)
    for item in args.set:
        k, v = parse_override(item)
        overrides[k] = v
    scene = load_scene(args.scene, overrides)
    sweep_spec = parse_sweep(args.sweep) if args.sweep else None
    if args.modes < 1:
        raise DerodError(f"--modes must be >= 1, got {args.modes}")
    out = args.out if args.out is not None else Path(f"{scene.output.dir}_stability")
    out = prepare_output_dir(out, force=args.force, inputs=(scene.start.state,))
    mw = not args.no_mass_weighting
    cont = parse_continue(args.cont) if args.cont else None
    done: list = []  # the points of a sweep or continuation finished so far
    with SolverInterrupt() as stop:
        point_done = stop.wrap(done.append)  # keeps the point, then stops on a signal
        try:
            if cont is not None:
                return _continue(scene, args, out, *cont, on_point=point_done)
            if sweep_spec is None:
                return _single(scene, args, out, mw, stop)
            return _sweep(scene, args, out, mw, *sweep_spec, on_point=point_done,
                          check=lambda _p: stop.check())
        except Interrupted as exc:
            with deferred_signals():
                _interrupted_report(out, scene, cont, sweep_spec, done, exc.signum)
            return exc.exit_status


def _interrupted_report(out: Path, scene, cont, sweep_spec, done: list, signum) -> None:
    """stability.json of a sweep or continuation stopped by a signal: the points done."""
    report = {"scene": scene.name, "status": INTERRUPTED, "signal": int(signum),
              "message": f"interrupted after {len(done)} points; rerun to complete",
              "provenance": provenance(scene.raw, None, None)}
    if cont is not None:
        report["continuation"] = {"param": cont[0], "values": [p.param for p in done],
                                  "morse_index": [p.morse_index for p in done]}
    elif sweep_spec is not None:
        report["sweep"] = {"param": sweep_spec[0], "values": [p.value for p in done],
                           "morse_index": [p.morse_index for p in done],
                           "lowest_eigenvalue": [float(p.eigenvalues[0]) for p in done]}
    atomic_write_json(out / "stability.json", report)
    print(f"derod stability: interrupted after {len(done)} points; stability.json written to "
          f"{out}/", file=sys.stderr)


def _progress(bar, on_point, p) -> None:
    bar.update(1)
    if on_point is not None:
        on_point(p)


def _single(scene, args, out: Path, mw: bool, stop: SolverInterrupt | None = None) -> int:
    su = setup(scene)
    # the unperturbed rod (start.perturbation is 0 unless --set), or the saved start.state
    start = load_start(scene.start.state, su.rod) if scene.start.state is not None \
        else su.start
    res = relax_equilibrium(scene, su, start, None if stop is None else stop.wrap(None))
    if stop is not None and stop.requested:  # a signal: the relaxed state so far, no spectrum
        with deferred_signals():
            save_state(out / "state.npz", res.rod, su.boundary, scene.raw, res.outcome)
            atomic_write_json(out / "stability.json", {
                "scene": scene.name, "edges": res.rod.n_edges, "status": INTERRUPTED,
                "relax_status": res.outcome, "signal": stop.signum, "message": res.message,
                "residual": res.residual, "provenance": provenance(scene.raw, None, None)})
        print(f"derod stability: interrupted while relaxing; the last state is in "
              f"{out}/state.npz", file=sys.stderr)
        return stop.exit_status()
    eq = Equilibrium(res.rod, su.boundary)  # the final state: spectrum and fields read it
    sp, record = at_equilibrium(scene, eq, args.modes, mw, vectors=True)
    if sp is None:
        raise DerodError(f"derod stability: the relaxed rod is not finite ({res.message})")
    report = {"scene": scene.name, **relax_record(res), **record,
              "provenance": provenance(scene.raw, None, None)}
    helix = helix_record(scene, su, args.modes, mw)
    if helix is not None:
        report["helix"] = helix
    save_state(out / "state.npz", res.rod, su.boundary, scene.raw, res.outcome)
    s = mesh_arclengths(res.rod)
    pd, cd = rod_fields(res.rod, su.helix, su.boundary, eq.resultants)
    # mode_1 is the lowest: every computed eigenpair, named as the summary counts them
    for j in range(len(sp.eigenvalues)):
        dx = sp.mode_displacement(res.rod, j)
        lam = {"eigenvalue": float(sp.eigenvalues[j])}
        write_mesh(out / f"mode_{j + 1}.vtu",
                   centerline_of(res.rod, None, {**pd, "mode": dx}, cd), lam)
        amp = 0.1 * (su.length_scale or 1.0)
        # the equilibrium's fields (internal force and moment included) ride on every frame
        meshes, times = mode_meshes(res.rod.nodes, dx, amp, n_frames=24,
                                    point_data={**pd, "s": s}, closed=res.rod.closed,
                                    cell_data=cd)
        write_series(out / f"mode_{j + 1}_animation.pvd", meshes, times, lam)
    if args.dynamic:
        dc = dynamic_confirmation(res.rod, su.boundary, sp, density=scene.solver.density)
        report["dynamic"] = {"mode": dc.mode, "eigenvalue": dc.eigenvalue,
                             "amplitude": dc.amplitude, "times": dc.times,
                             "distance": dc.distance, "returned": dc.returned,
                             "departed": dc.departed}
        meshes = [centerline_of(r, None, {"s": s, "displacement": r.nodes - res.rod.nodes})
                  for _, r in dc.frames]
        write_series(out / "dynamic.pvd", meshes, [float(f[0]) for f in dc.frames])
    atomic_write_json(out / "stability.json", report)
    if not args.quiet:
        print(f"{scene.title}: {res.rod.n_edges} edges, relax {res.outcome}, "
              f"residual {sp.residual:.2e}")
        kind = "mass-weighted " if mw else ""
        print(f"  lowest {kind}eigenvalues: " + "  ".join(f"{v:.6e}" for v in sp.eigenvalues))
        verdict = "STABLE" if sp.stable else "UNSTABLE" if sp.equilibrium else "no equilibrium"
        check = "agrees with" if sp.inertia_consistent else "DISAGREES with"
        print(f"  Morse index {sp.morse_index} (LDLᵀ inertia; {check} the eigenvalue signs); "
              f"{verdict}")
        if "helix" in report:
            hh = report["helix"]
            print("  the sampled closed-form helix (exact equilibrium with its compensating "
                  f"load): Morse index {hh['morse_index']}, lowest eigenvalue "
                  f"{hh['eigenvalues'][0]:.6e}")
        if sp.nullity:
            print(f"  {sp.nullity} zero mode(s) from symmetry, not counted: "
                  + ", ".join(sp.symmetries))
        if sp.singular:
            print("  singular: an eigenvalue is zero within "
                  f"{sp.zero_window:.1e} and no symmetry explains it (a critical state)")
        if args.dynamic:
            d = report["dynamic"]
            verdict = ("returns" if d["returned"] else "departs" if d["departed"]
                       else "neither returns nor departs clearly")
            print(f"  dynamics along mode 1 (λ = {d['eigenvalue']:.3e}): start distance "
                  f"{d['distance'][0]:.2e}, max {np.max(d['distance']):.2e}, final "
                  f"{d['distance'][-1]:.2e}: the rod {verdict}")
        print(f"  written to {out}/")
    return 0 if sp.equilibrium else 1


def _sweep(scene, args, out: Path, mw: bool, param: str, values: np.ndarray,
           on_point=None, check=None) -> int:
    bar = tqdm(total=len(values), desc=f"sweep {param}", disable=True if args.quiet else None,
               leave=False)

    def progress(p):
        if p is not None:
            _progress(bar, on_point, p)

    # check: a signal stops the crossings' continuations too (minutes along M3 or κ0)
    st = stability_sweep(scene, param, values, k=min(args.modes, 4), mass_weighted=mw,
                         extrapolate=args.extrapolate, fold=not args.no_fold,
                         callback=progress, check=check)
    bar.close()
    pts, crossings = st.pop("points"), st.pop("crossings")
    report = {"scene": scene.name, "mass_weighted": mw, "method": st["method"],
              "sweep": st["sweep"], "critical": st["critical"],
              "provenance": provenance(scene.raw, None, None)}
    atomic_write_json(out / "stability.json", report)
    plot_sweep(out / "sweep.png", param, pts, crossings, title=scene.title)
    if not args.quiet:
        (_print_helix_sweep if st["method"] == "helix" else _print_branch_sweep)(
            scene, param, pts, st["critical"])
        print(f"  written to {out}/")
    return 0


def _print_extrapolated(ex: dict | None) -> None:
    if ex is None:
        return
    vals = ", ".join(f"{v:.10g}" if v is not None else "—" for v in ex["values"])
    if ex["value"] is not None:
        print(f"    at h, h/2, h/4: {vals}; observed order {ex['order']:.2f}, "
              f"Richardson {ex['value']:.10g} ± {ex['error']:.1e}")
    else:
        print(f"    at h, h/2, h/4: {vals}; not extrapolated: {ex['reason']}")


def _print_branch_sweep(scene, param: str, pts, critical: list[dict]) -> None:
    print(f"{scene.title}: sweep of {param}")
    print(f"  {'value':>12} {'edges':>6} {'lowest eigenvalues':>44} {'Morse':>6} "
          f"{'residual':>9}")
    for p in pts:
        ev = " ".join(f"{v:+.3e}" for v in p.eigenvalues[:3])
        flag = "" if p.converged else "  (relax not converged)"
        print(f"  {p.value:12.6g} {p.edges:6d} {ev:>44} {p.morse_index:6d} "
              f"{p.residual:9.1e}{flag}")
    for d in critical:
        note = "" if d["resolved"] else f"; NOT located: {d['reason']}"
        print(f"  critical {param} = {d['value']:.10g}: {d['kind']}, multiplicity "
              f"{d['multiplicity']} (Morse index {d['morse_before']} → {d['morse_after']}, "
              f"{d['edges']} edges{note})")
        _print_extrapolated(d.get("extrapolated"))
    if not critical:
        print("  no sign change of the lowest eigenvalue in the sweep")


def _print_helix_sweep(scene, param: str, pts, critical: list[dict]) -> None:
    print(f"{scene.title}: sweep of {param} (the sampled closed-form helix, exact "
          "equilibrium by its compensating load)")
    print(f"  {'value':>12} {'edges':>6} {'lowest eigenvalues':>44} {'Morse':>6}")
    for p in pts:
        ev = " ".join(f"{v:+.3e}" for v in p.eigenvalues[:3])
        print(f"  {p.value:12.6g} {p.edges:6d} {ev:>44} {p.morse_index:6d}")
    for d in critical:
        if not d["resolved"]:
            print(f"  critical {param} NOT located between {d['bracket'][0]:g} and "
                  f"{d['bracket'][1]:g}: {d['reason']}")
            continue
        print(f"  the helix {'loses' if d['direction'] == 'loss' else 'regains'} "
              f"stability at {param} = {d['value']:.10g}: {d['kind']} bifurcation, "
              f"multiplicity {d['multiplicity']} (Morse index {d['morse_before']} → "
              f"{d['morse_after']}, {d['edges']} edges)")
        f = d.get("fold")
        if f:
            dist = f"{f['distance_r0']:.3g} r0" if f["distance_r0"] is not None else \
                f"{f['distance']:.3g}"
            print(f"    the branch bifurcating there folds at {param} = {f['value']:.10g}"
                  f" ({dist} from the helix): where a slightly imperfect rod jumps")
        _print_extrapolated(d.get("extrapolated"))
    if not critical:
        print("  no change of the helix's Morse index in the sweep")
