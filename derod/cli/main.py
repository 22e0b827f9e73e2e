"""Entry point of the ``derod`` command.

User errors (:class:`derod.errors.DerodError`, ``ValueError``, ``OSError`` on inputs, and
command-line usage errors) exit with status 2 and one line on stderr; ``--debug`` (before or
after the command) shows the traceback. Anything else is an internal error: status 1 and a line
saying how to report it. Ctrl-C exits with status 130.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys
import traceback
import warnings

from derod import __version__
from derod.output.files import release_outputs

EXIT_INTERNAL = 1  # also: a relaxation that did not converge
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT

# name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "relax": ("derod.cli.relax", "relax a rod (default: the fig1b scene) and compare it"),
    "scenes": ("derod.cli.scenes", "list the scenes shipped with derod, or print one (a "
                                   "template)"),
    "validate": ("derod.cli.validate", "check a scene file without running it"),
    "paper": ("derod.cli.paper", "reproduce the Lancret-helix figures of da Fonseca & Malta"),
    "export": ("derod.cli.export", "convert a saved state.npz to VTK files"),
    "show": ("derod.cli.show", "render a PNG of a saved state"),
    "stability": ("derod.cli.stability", "spectrum, Morse index and critical parameters"),
    "sweep": ("derod.cli.sweep", "run a parameter sweep on dask.distributed"),
}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str):
        message = " ".join(str(message).split())
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or (``only``) with the arguments of that one alone:
    the others are listed by name and help, without importing their modules (which load
    Numba, SciPy or Matplotlib)."""
    parser = _Parser(prog="derod", description="Discrete elastic rods and Lancret helices.")
    parser.add_argument("--version", action="version", version=f"derod {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log what derod does to stderr (-v: steps and files, -vv: detail)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (modname, help_text) in SUBCOMMANDS.items():
        if only is not None and name != only:
            sub.add_parser(name, help=help_text, description=help_text)
            continue
        try:
            module = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue  # subcommand not built yet
            raise
        p = sub.add_parser(name, help=help_text, description=help_text)
        # SUPPRESS: when not given after the command, the subparser sets no default that
        # would clobber a `derod --debug COMMAND` given before it
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show tracebacks on errors")
        p.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                       help="log what derod does to stderr (-v: steps and files, -vv: detail)")
        module.add_args(p)
        p.set_defaults(_run=module.run)
    return parser


def _one_line(exc: BaseException) -> str:
    """The message on one line, with control characters (terminal escapes) made visible."""
    text = " ".join(str(exc).replace("\n", "; ").split()) or type(exc).__name__
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


@contextlib.contextmanager
def verbose_logging(level: int):
    """Log records of the ``derod`` loggers to stderr while the command runs: none for 0, INFO
    for 1 (``-v``), DEBUG for 2 or more (``-vv``); the handler is removed afterwards (the
    logger is the only state)."""
    if level <= 0:
        yield
        return
    logger = logging.getLogger("derod")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("derod: %(levelname)s: %(name)s: %(message)s"))
    old = logger.level
    logger.setLevel(logging.INFO if level == 1 else logging.DEBUG)
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 failed or internal error, 2 user error,
    130 interrupted)."""
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    debug = "--debug" in argv
    try:
        # the command: the first argument that is not an option (derod's own options take no
        # value); only its module is imported
        command = next((a for a in argv if not a.startswith("-")), None)
        parser = build_parser(command if command in SUBCOMMANDS else "")
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version, usage errors
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        debug = bool(getattr(args, "debug", False))
        if getattr(args, "_run", None) is None:
            parser.print_help()
            print("derod: error: a command is required (see 'derod --help')", file=sys.stderr)
            return EXIT_USAGE
        args._argv = ["derod", *argv]
        from derod.solvers.interrupt import signals_raise  # loads the solvers (Numba)

        try:
            # floating-point RuntimeWarnings (overflow in a diverging run, ...) are reported as
            # solver statuses, not as numpy's multi-line warnings in the middle of the output
            with signals_raise(), warnings.catch_warnings(), \
                    verbose_logging(int(getattr(args, "verbose", 0) or 0)):
                warnings.simplefilter("ignore", RuntimeWarning)
                return int(args._run(args) or 0)
        finally:
            release_outputs()
    except KeyboardInterrupt as exc:
        if debug:
            traceback.print_exc()
        print("derod: interrupted", file=sys.stderr)
        return getattr(exc, "exit_status", EXIT_INTERRUPTED)
    except (ValueError, OSError) as exc:  # DerodError is a ValueError
        if debug:
            traceback.print_exc()
        print(f"derod: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if debug:
            traceback.print_exc()
        hint = "" if debug else "rerun with --debug to see the traceback, then "
        print(
            f"derod: internal error: {type(exc).__name__}: {_one_line(exc)} (this is a bug in "
            f"derod {__version__}: {hint}report the traceback, the command line and the scene "
            "file to the derod developers)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
