"""``derod relax [SCENE]``: relax a rod, compare it with the closed form, write the results.

With no scene it runs ``fig1b``, the embedded default. Options override the scene.

Everything the user gave is checked before any computation (the scene, the ``--start`` state,
the output directory). A finished run writes ``state.npz`` (the last state, always finite: if
the solver ended on a NaN rod, the start), ``report.json`` and the meshes, and exits 0 if it
converged and 1 if it did not. Ctrl-C (SIGINT), SIGTERM and SIGHUP stop the solver at the next
iteration; the last state and a report with status ``interrupted`` are written (a second signal
aborts at once) and the exit status is 128 + the signal: 130 (SIGINT), 143 (SIGTERM), 129
(SIGHUP); ``--start results/.../state.npz`` resumes from it. A start state gives the positions,
angles and frames only: stiffness and rest shape are the scene's (with ``--set``).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from derod.analysis.compare import ERROR_KEYS
from derod.cli.arguments import positive_float
from derod.cli.progress import COMPILE_NOTICE, kernels_cached, progress_callback
from derod.errors import DerodError
from derod.output.files import atomic_write_json, prepare_output_dir
from derod.output.state import StateFile, read_state
from derod.scene import load_scene, parse_override
from derod.solvers.defaults import MAX_ITER, RTOL
from derod.solvers.interrupt import Interrupted
from derod.solvers.result import CONVERGED, INTERRUPTED
from derod.studies.convergence import check_convergence_scene, convergence_study
from derod.studies.relax_job import JobOptions, relax_job

DEFAULT_SCENE = "fig1b"


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", nargs="?", default=DEFAULT_SCENE,
                   help="scene name (see `derod scenes`) or TOML file (default: fig1b)")
    p.add_argument("--out", type=Path, help="output directory (default: the scene's output.dir)")
    p.add_argument("--edges", type=int, help="number of edges (overrides rod.edges)")
    p.add_argument("--method", choices=("newton", "minimize", "dynamics"),
                   help="relaxation method (overrides solver.method)")
    p.add_argument("--perturbation", type=float, help="start perturbation A (start.perturbation)")
    p.add_argument("--seed", type=int, help="seed of the perturbation (start.seed)")
    p.add_argument("--tol", type=positive_float,
                   help="absolute residual tolerance (solver.tol; default: relative, --rtol)")
    p.add_argument("--rtol", type=positive_float,
                   help=f"relative residual tolerance (solver.rtol, default {RTOL:g})")
    p.add_argument("--max-iter", type=int,
                   help="iteration limit (solver.max_iter; default the method's own: "
                        + ", ".join(f"{m} {n}" for m, n in MAX_ITER.items()) + ")")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any scene key, e.g. --set lancret.M3=0.06 (repeatable)")
    p.add_argument("--start", type=Path, metavar="STATE.npz",
                   help="resume from a saved state (e.g. an interrupted run)")
    p.add_argument("--convergence", action="store_true",
                   help="also run N, 2N, 4N edges and print the observed orders")
    p.add_argument("--no-meshes", action="store_true", help="do not write the VTK files")
    p.add_argument("--tube-radius", type=positive_float, metavar="R",
                   help="radius of tube.vtu (output.tube_radius; default rod.radius)")
    p.add_argument("--force", action="store_true",
                   help="allow writing into a non-empty output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no table")


def _overrides(args) -> dict:
    ov = {}
    for key, attr in (("rod.edges", "edges"), ("solver.method", "method"),
                      ("start.perturbation", "perturbation"), ("start.seed", "seed"),
                      ("solver.tol", "tol"), ("solver.rtol", "rtol"),
                      ("solver.max_iter", "max_iter"),
                      ("output.tube_radius", "tube_radius")):
        value = getattr(args, attr)
        if value is not None:
            ov[key] = value
    for item in args.set:
        k, v = parse_override(item)
        ov[k] = v
    return ov


def _fmt(v) -> str:
    if v is None:
        return "—"
    return f"{v:.3e}"


def _load_start(path: Path, edges: int) -> StateFile:
    """The validated state for ``--start`` (read before any computation)."""
    state = read_state(path)
    if state.rod.n_edges != edges:
        raise DerodError(f"start state '{path}' has {state.rod.n_edges} edges, the scene {edges} "
                         "(set --edges to match)")
    return state


def run(args) -> int:
    # the walk: scene (every input checked) → output (the folder) → studies (the job);
    # cli.main releases the folder at the end
    overrides = _overrides(args)
    scene = load_scene(args.scene, overrides)
    if args.convergence:
        check_convergence_scene(scene)
    state_path = args.start if args.start is not None else scene.start.state
    resumed = None if state_path is None else _load_start(Path(state_path), scene.rod.edges)
    out = args.out if args.out is not None else Path(scene.output.dir)
    # before any computation; a start state inside the folder is an input, never removed
    out = prepare_output_dir(out, force=args.force, inputs=(state_path,))
    job = JobOptions(source=args.scene, overrides=overrides,
                     argv=getattr(args, "_argv", None) or ["derod", *sys.argv[1:]],
                     meshes=not args.no_meshes, quiet=args.quiet,
                     compiling=kernels_cached() is False)

    def progress(label: str, max_iter: int, tol: float | None):
        return progress_callback(label, max_iter, tol, disable=args.quiet)

    # signals: while solving, stop at the next iteration; from then on, finish the writing
    try:
        done = relax_job(scene, job, out, progress, COMPILE_NOTICE, resumed)
    except Interrupted as exc:  # a signal during the warm-up or while the results were written
        if exc.signum == signal.SIGINT:
            raise  # derod.cli.main: "derod: interrupted", 130
        print(f"derod: interrupted ({signal.Signals(exc.signum).name})", file=sys.stderr)
        return exc.exit_status
    report = done.report
    if not args.quiet:
        _print_summary(scene, report, out)
    if report["status"] == INTERRUPTED:
        state = out / "state.npz"
        print(f"derod: interrupted after {report['iterations']} iterations; the last state is "
              f"in {state} (resume with --start {state}, and --force or another --out)",
              file=sys.stderr)
        return done.interrupted_status
    ok = done.accepted
    if args.convergence:
        ok = _convergence(scene, out, args.quiet) and ok
    return 0 if ok else 1


def _print_summary(scene, report: dict, out: Path) -> None:
    e = report["errors"]
    print(f"{scene.title}")
    print(f"  {report['method']}: {report['status']} after {report['iterations']} iterations, "
          f"residual {report['residual']:.2e} (relative {report['residual_relative']:.1e}), "
          f"{report['wall_s']:.2f} s, {report['edges']} edges")
    if report["status"] != CONVERGED or report.get("limited_by") or \
            report.get("self_intersecting") or report.get("self_passages") or \
            report.get("left_start_equilibrium"):
        print(f"  {report['message']}")
    if report["morse_index"]:
        print(f"  a saddle: the equilibrium is unstable (Morse index {report['morse_index']}: "
              "negative directions of the Hessian; see `derod stability`)")
    en = report["energy"]
    print(f"  energy: bend {en['bend']:.8g}  twist {en['twist']:.8g}  "
          f"stretch {en['stretch']:.3g}  load {en['load']:.8g}  total {en['total']:.10g}")
    closed = report.get("closed")
    if closed:
        wr, lk = closed["writhe"], closed["link_turns"]
        print(f"  closed: twist {_fmt(closed['twist_turns'])} turns, writhe {_fmt(wr)}, "
              f"link {_fmt(lk)} (Lk = Tw + Wr)")
    else:
        tip = report["tip"]
        print(f"  tip (last node): ({tip[0]:.6g}, {tip[1]:.6g}, {tip[2]:.6g})")
    for side, r in report["reactions"].items():
        f, m = r["force"], r["moment"]
        print(f"  {side} {r['kind']} reaction: force ({f[0]:.4g}, {f[1]:.4g}, {f[2]:.4g})  "
              f"moment ({m[0]:.4g}, {m[1]:.4g}, {m[2]:.4g})")
    if scene.lancret is not None:
        print("  errors vs closed form: " + "  ".join(f"{k} {_fmt(e.get(k))}" for k in
              ("curvature", "torsion", "twist", "centerline", "clamp_force", "max_strain")))
    else:
        print(f"  max strain {_fmt(e.get('max_strain'))} (no closed form to compare with)")
    print(f"  written to {out}/")


def _convergence(scene, out: Path, quiet: bool) -> bool:
    """N, 2N, 4N from the unperturbed closed-form start; table and convergence.json.
    False if a level did not converge (reported, not raised: non-convergence is a result)."""
    study = convergence_study(scene)
    if not quiet:
        keys = list(ERROR_KEYS)
        print("  convergence (unperturbed start):")
        print("    " + "N".rjust(6) + "".join(k.rjust(14) for k in keys))
        for n, r in zip(study.edges, study.errors, strict=True):
            print("    " + str(n).rjust(6) + "".join(_fmt(r[k]).rjust(14) for k in keys))
        for a, b, o in zip(study.edges[:-1], study.edges[1:], study.orders, strict=True):
            print("    " + f"{a}→{b}".rjust(6) + "".join(
                ("—" if o[k] is None else f"{o[k]:.2f}").rjust(14) for k in keys))
    if study.failed:
        print(f"derod: convergence study stopped: {study.failed}", file=sys.stderr)
    atomic_write_json(out / "convergence.json", study.as_dict())
    return study.failed is None
