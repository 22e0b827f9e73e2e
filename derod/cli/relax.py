"""``derod relax [SCENE]``: relax a rod, compare it with the closed form, write the results.

With no scene it runs ``fig1b``, the embedded default. Options override the scene.

Everything the user gave is checked before any computation (the scene, the ``--start`` state,
the output directory). A finished run writes ``state.npz`` (the last state, always finite: if
the solver ended on a NaN rod, the start), ``report.json`` and the meshes, and exits 0 if it
converged and 1 if it did not. Ctrl-C stops the solver at the next iteration; the last state and
a report with status ``interrupted`` are written (a second Ctrl-C aborts at once) and the exit
status is 130; ``--start results/.../state.npz`` resumes from it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from derod.analysis.compare import ERROR_KEYS, compare, observed_orders
from derod.cli.progress import progress_callback
from derod.errors import DerodError
from derod.output.files import atomic_write_json, prepare_output_dir
from derod.output.report import write_frames, write_run
from derod.output.state import load_state
from derod.scene.schema import load_scene, parse_override
from derod.scene.setup import setup
from derod.solvers.interrupt import SolverInterrupt, deferred_sigint
from derod.solvers.relax import relax
from derod.solvers.result import RelaxResult, Status

DEFAULT_SCENE = "fig1b"
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", nargs="?", default=DEFAULT_SCENE,
                   help="scene name (see `derod scenes`) or TOML file (default: fig1b)")
    p.add_argument("--out", type=Path, help="output directory (default: the scene's output.dir)")
    p.add_argument("--edges", type=int, help="number of edges (overrides rod.edges)")
    p.add_argument("--method", choices=("newton", "minimize", "dynamics"),
                   help="relaxation method (overrides solver.method)")
    p.add_argument("--perturbation", type=float, help="start perturbation A (start.perturbation)")
    p.add_argument("--seed", type=int, help="seed of the perturbation (start.seed)")
    p.add_argument("--tol", type=float, help="absolute residual tolerance (solver.tol)")
    p.add_argument("--max-iter", type=int, help="iteration limit (solver.max_iter)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any scene key, e.g. --set lancret.M3=0.06 (repeatable)")
    p.add_argument("--start", type=Path, metavar="STATE.npz",
                   help="resume from a saved state (e.g. an interrupted run)")
    p.add_argument("--convergence", action="store_true",
                   help="also run N, 2N, 4N edges and print the observed orders")
    p.add_argument("--no-meshes", action="store_true", help="do not write the VTK files")
    p.add_argument("--force", action="store_true",
                   help="allow writing into a non-empty output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no table")


def _overrides(args) -> dict:
    ov = {}
    for key, attr in (("rod.edges", "edges"), ("solver.method", "method"),
                      ("start.perturbation", "perturbation"), ("start.seed", "seed"),
                      ("solver.tol", "tol"), ("solver.max_iter", "max_iter")):
        value = getattr(args, attr)
        if value is not None:
            ov[key] = value
    for item in args.set:
        k, v = parse_override(item)
        ov[k] = v
    return ov


def solver_options(scene) -> dict:
    sv = scene.solver
    opts = {"tol": sv.tol, "max_iter": sv.max_iter}
    if sv.method == "dynamics":
        opts.update(dt=sv.dt, damping=sv.damping, density=sv.density,
                    frame_every=sv.frame_every)
    return opts


def _fmt(v) -> str:
    if v is None:
        return "—"
    return f"{v:.3e}"


def _finite_rod(rod) -> bool:
    """All the arrays that define the state (positions, angles, reference frames) are finite."""
    return all(np.isfinite(a).all() for a in (rod.nodes, rod.theta, rod.ref_tangents,
                                              rod.ref_directors, rod.ref_twist))


def last_good(result: RelaxResult, start) -> RelaxResult:
    """``result``, with the start rod instead of the final one if that is not finite.

    The solvers never accept a non-finite step, but they return the rod they found non-finite
    (e.g. a start that overflows); the state written must be one that can be resumed.
    """
    if _finite_rod(result.rod):
        return result
    return replace(result, rod=start.copy(),
                   message=result.message + "; the final rod was not finite, so the state "
                   "written is the start of this run (the last finite state)")


def _load_start(path: Path, edges: int):
    rod, _, _ = load_state(path)
    if rod.n_edges != edges:
        raise DerodError(f"start state '{path}' has {rod.n_edges} edges, the scene {edges} "
                         "(set --edges to match)")
    if not _finite_rod(rod):
        raise DerodError(f"start state '{path}': the rod has NaN or infinite values")
    return rod


def run(args) -> int:
    scene = load_scene(args.scene, _overrides(args))
    state_path = args.start if args.start is not None else scene.start.state
    resumed = None if state_path is None else _load_start(Path(state_path), scene.rod.edges)
    out = args.out if args.out is not None else Path(scene.output.dir)
    out = prepare_output_dir(out, force=args.force)  # before any computation
    su = setup(scene)
    start = su.start if resumed is None else resumed
    # Ctrl-C: while solving, stop at the next iteration; from then on, finish the writing
    with deferred_sigint():
        with SolverInterrupt() as stop, progress_callback(
                f"{scene.name} {scene.solver.method}", scene.solver.max_iter, scene.solver.tol,
                disable=args.quiet) as cb:
            result = relax(start, su.boundary, scene.solver.method, callback=stop.wrap(cb),
                           **solver_options(scene))
        result = last_good(result, start)
        argv = getattr(args, "_argv", None) or ["derod", *sys.argv[1:]]
        # a NaN/overflowing rod: no meshes (they need finite geometry), no floating-point noise
        sane = bool(np.isfinite(result.energy)) and result.status != Status.NOT_FINITE
        with np.errstate(**({} if sane else {"all": "ignore"})):
            report = write_run(out, result, su.boundary, su.helix, scene.raw, argv,
                               scene.start.seed, meshes=sane and not args.no_meshes)
            if result.frames and not args.no_meshes:
                write_frames(out, result, su.helix)
    if not args.quiet:
        _print_summary(scene, report, out)
    if report["status"] == "interrupted":
        state = out / "state.npz"
        print(f"derod: interrupted after {report['iterations']} iterations; the last state is "
              f"in {state} (resume with --start {state}, and --force or another --out)",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    if args.convergence:
        _convergence(scene, out, args.quiet)
    return 0 if result.success else 1


def _print_summary(scene, report: dict, out: Path) -> None:
    e = report["errors"]
    print(f"{scene.title}")
    print(f"  {report['method']}: {report['status']} after {report['iterations']} iterations, "
          f"residual {report['residual']:.2e} (relative {report['residual_relative']:.1e}), "
          f"{report['wall_s']:.2f} s, {report['edges']} edges")
    if report["status"] != "converged" or report.get("limited_by") or \
            report.get("self_intersecting") or report.get("left_start_equilibrium"):
        print(f"  {report['message']}")
    en = report["energy"]
    print(f"  energy: bend {en['bend']:.8g}  twist {en['twist']:.8g}  "
          f"stretch {en['stretch']:.3g}  total {en['total']:.10g}")
    print("  errors vs closed form: " + "  ".join(f"{k} {_fmt(e.get(k))}" for k in
          ("curvature", "torsion", "twist", "centerline", "clamp_force", "max_strain")))
    print(f"  written to {out}/")


def _convergence(scene, out: Path, quiet: bool) -> None:
    """N, 2N, 4N from the unperturbed closed-form start; table and convergence.json."""
    if scene.lancret is None:
        raise ValueError("--convergence needs a scene with [lancret] (a closed form)")
    from derod.scene.schema import scene_from_dict

    n0 = scene.rod.edges
    ns = [n0, 2 * n0, 4 * n0]
    rows = []
    for n in ns:
        sc = scene_from_dict(scene.raw, scene.source, overrides={"rod.edges": n})
        su = setup(sc)
        res = relax(su.rod, su.boundary, "newton", tol=max(sc.solver.tol, 0.0),
                    max_iter=sc.solver.max_iter)
        if not res.success and res.residual > 10 * res.residual_floor:
            raise RuntimeError(f"convergence study: N={n} did not converge: {res.message}")
        rows.append(compare(res.rod, su.helix, su.boundary).errors)
    orders = observed_orders(ns, rows)
    if not quiet:
        keys = [k for k in ERROR_KEYS]
        print("  convergence (unperturbed start):")
        print("    " + "N".rjust(6) + "".join(k.rjust(14) for k in keys))
        for n, r in zip(ns, rows, strict=True):
            print("    " + str(n).rjust(6) + "".join(_fmt(r[k]).rjust(14) for k in keys))
        for a, b, o in zip(ns[:-1], ns[1:], orders, strict=True):
            print("    " + f"{a}→{b}".rjust(6) + "".join(
                ("—" if o[k] is None else f"{o[k]:.2f}").rjust(14) for k in keys))
    atomic_write_json(out / "convergence.json",
                      {"edges": ns, "errors": rows, "orders": orders,
                       "ratios": [{k: (None if (a[k] in (None, 0) or b[k] in (None, 0))
                                      else float(a[k] / b[k])) for k in a}
                                  for a, b in zip(rows[:-1], rows[1:], strict=True)]})
