"""Entry point of the ``derod`` command.

User errors (:class:`derod.errors.DerodError`, ``ValueError``, ``OSError`` on inputs) exit with
status 2 and one line on stderr; ``--debug`` shows the traceback. Anything else is an internal
error: status 1 and a line saying how to report it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback

from derod import __version__

# name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "relax": ("derod.cli.relax", "relax a rod (default: the fig1b scene) and compare it"),
    "scenes": ("derod.cli.scenes", "list the scenes shipped with derod"),
    "validate": ("derod.cli.validate", "check a scene file without running it"),
    "paper": ("derod.cli.paper", "reproduce the Lancret-helix figures of da Fonseca & Malta"),
    "export": ("derod.cli.export", "convert a saved state.npz to VTK files"),
    "show": ("derod.cli.show", "render a PNG of a saved state"),
    "stability": ("derod.cli.stability", "spectrum, Morse index and critical parameters"),
    "sweep": ("derod.cli.sweep", "run a parameter sweep on dask.distributed"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="derod", description="Discrete elastic rods and Lancret helices."
    )
    parser.add_argument("--version", action="version", version=f"derod {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (modname, help_text) in SUBCOMMANDS.items():
        try:
            module = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue  # subcommand not built yet
            raise
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
        module.add_args(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 internal error, 2 user error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("derod: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:
        if args.debug:
            traceback.print_exc()
        msg = str(exc).strip().replace("\n", "; ")
        print(f"derod: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if args.debug:
            traceback.print_exc()
        print(
            f"derod: internal error: {type(exc).__name__}: {exc} "
            "(rerun with --debug and report the traceback with the scene file)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
