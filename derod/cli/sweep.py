"""``derod sweep``: run a parameter sweep (dask.distributed), export or plot its results.

    derod sweep SWEEP.toml [--workers N | --scheduler ADDRESS] [--out FILE] [--csv FILE]
    derod sweep plot RESULTS.jsonl --x PARAM --y FIELD [--hue PARAM] --out F.png
    derod sweep csv RESULTS.jsonl --out F.csv

The sweep file format is described in :mod:`derod.sweep.spec`. Results are JSON Lines, one record
per finished case, appended as each case finishes; re-running a sweep skips finished cases.
Exit status: 0 when every case converged, 1 when some failed or raised (all are recorded).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from derod.errors import DerodError

MODES = ("plot", "csv")


def add_args(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        "forms:\n"
        "  derod sweep SWEEP.toml [--workers N | --scheduler ADDRESS] [--out F] [--csv F]\n"
        "  derod sweep plot RESULTS.jsonl --x PARAM --y FIELD [--hue PARAM] --out F.png\n"
        "  derod sweep csv RESULTS.jsonl --out F.csv\n"
        "(a sweep file literally named 'plot' or 'csv': write ./plot)"
    )
    p.add_argument("target", metavar="SWEEP.toml|plot|csv",
                   help="the sweep file to run, or 'plot' / 'csv' to use a results file")
    p.add_argument("results", nargs="?", metavar="RESULTS.jsonl",
                   help="with plot/csv: the JSON Lines results file")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of a local dask cluster; 0 runs the cases serially "
                        "in this process; default: the first case runs here, and the rest "
                        "serially when a cluster with one worker per core would save less "
                        "than its start-up cost (30 s, measured: docs/outputs.md), else on that "
                        "cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing dask cluster, e.g. tcp://10.0.0.1:8786")
    p.add_argument("--out", type=Path, metavar="FILE",
                   help="sweep: the results file (default: the sweep's output.results); "
                        "plot/csv: the file to write")
    p.add_argument("--csv", type=Path, metavar="FILE",
                   help="sweep: also export this sweep's records as CSV")
    p.add_argument("--retry-errors", action="store_true",
                   help="sweep: also re-run cases whose record has status 'error'")
    p.add_argument("--dry-run", action="store_true",
                   help="sweep: validate and list the cases, run nothing")
    p.add_argument("--x", metavar="PARAM", help="plot: the x axis (a parameter or field)")
    p.add_argument("--y", metavar="FIELD",
                   help="plot: the y axis, e.g. errors.curvature or stability.critical")
    p.add_argument("--hue", metavar="PARAM", help="plot: one line per value of this")
    p.add_argument("--title", help="plot: the title")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")


def _reject(args, names: tuple[str, ...], mode: str) -> None:
    for name in names:
        value = getattr(args, name.lstrip("-").replace("-", "_"))
        if value not in (None, False):
            raise DerodError(f"{name} is not an option of 'derod sweep{mode}'")


def run(args) -> int:
    if args.target in MODES:
        if args.results is None:
            raise DerodError(f"derod sweep {args.target}: give the results file "
                             f"(derod sweep {args.target} RESULTS.jsonl ...)")
        _reject(args, ("--workers", "--scheduler", "--csv", "--retry-errors", "--dry-run"),
                f" {args.target}")
        return _plot(args) if args.target == "plot" else _csv(args)
    if args.results is not None:
        raise DerodError(f"unexpected argument {args.results!r} after the sweep file")
    _reject(args, ("--x", "--y", "--hue", "--title"), "")
    return _sweep(args)


def _read(path: Path) -> list[dict]:
    from derod.sweep import read_results

    if not path.is_file():
        raise DerodError(f"results file '{path}' not found")
    records, _ = read_results(path)
    if not records:
        raise DerodError(f"results file '{path}' holds no records")
    return records


def _plot(args) -> int:
    from derod.sweep import plot_results

    if not args.x or not args.y or args.out is None:
        raise DerodError("derod sweep plot: --x, --y and --out are required")
    if args.out.suffix.lower() != ".png":
        raise DerodError(f"--out: expected a .png file, got '{args.out}'")
    out = plot_results(_read(Path(args.results)), args.x, args.y, args.out, hue=args.hue,
                       title=args.title)
    if not args.quiet:
        print(f"written {out}")
    return 0


def _csv(args) -> int:
    from derod.sweep import latest_records, write_csv

    if args.out is None:
        raise DerodError("derod sweep csv: --out is required")
    records = list(latest_records(_read(Path(args.results))).values())
    out = write_csv(records, args.out)
    if not args.quiet:
        print(f"written {out} ({len(records)} records)")
    return 0


def _sweep(args) -> int:
    from derod.solvers.result import CONVERGED
    from derod.sweep import latest_records, load_sweep, read_results, run_sweep, write_csv

    spec = load_sweep(Path(args.target), results=args.out)
    if args.dry_run:
        done = latest_records(read_results(spec.results)[0])
        print(f"{spec.title}: {len(spec.cases)} cases, run {' + '.join(spec.run)}, "
              f"results {spec.results}")
        for c in spec.cases:
            prev = done.get(c.case_id)
            state = "to run" if prev is None else f"done ({prev.get('status')})"
            print(f"  {c.label()}: {state}  [{c.case_id[:12]}]")
        return 0
    # SIGINT/SIGTERM/SIGHUP raise (derod.cli.main): the cluster is shut down, the file closed
    summary = run_sweep(spec, workers=args.workers, scheduler=args.scheduler,
                        progress=not args.quiet, retry_errors=args.retry_errors)
    if args.csv is not None:
        write_csv(summary.records, args.csv)
    if not args.quiet:
        ran = summary.total - summary.skipped
        where = ("serially" if summary.workers == 0 else
                 f"on {summary.workers} worker{'s' if summary.workers != 1 else ''}")
        counts = ", ".join(f"{n} {k}" for k, n in sorted(summary.counts.items()))
        print(f"{spec.title}: {summary.total} cases, {summary.skipped} already done, {ran} run "
              f"{where if ran else ''}".rstrip())
        print(f"  {counts or 'no records'}; results in {summary.results}")
        if summary.why_serial:
            print(f"  (serially: {summary.why_serial}; --workers N forces a cluster)")
        if summary.repaired:
            print("  (a truncated last line of the results file was dropped)")
        for r in summary.records:
            if r.get("status") != CONVERGED:
                print(f"  case {r.get('index')} {r.get('params')}: {r.get('status')}: "
                      f"{r.get('message')}")
        if args.csv is not None:
            print(f"  CSV: {args.csv}")
    return 0 if summary.ok else 1
