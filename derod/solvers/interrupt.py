"""Ctrl-C (SIGINT) during long runs: stop at a safe point, and finish writing the results.

Python raises :class:`KeyboardInterrupt` wherever the main thread happens to be when SIGINT
arrives, e.g. between updating a rod's reference frames and its reference twists. Two context
managers make the outcome predictable:

:class:`SolverInterrupt`
    While a solver runs, the first SIGINT only sets a flag; :meth:`SolverInterrupt.wrap` gives a
    solver callback that raises ``KeyboardInterrupt`` at the top of the next iteration, where the
    rod is consistent and its energy was just found finite. The solvers turn that into an
    ``INTERRUPTED`` result holding the current state. A second SIGINT raises at once.

:func:`deferred_sigint`
    While the results are written, SIGINT is recorded and raised when the block ends, so that
    ``state.npz`` and ``report.json`` are both written; a second SIGINT raises at once (every
    file is written atomically, so that leaves each file complete or absent, never partial).

Outside the main thread (where signal handlers cannot be installed), or where SIGINT is ignored,
both leave SIGINT alone.

For tests, if the environment variable ``DEROD_TEST_SIGNAL_READY`` names a file, the wrapped
callback creates it once the solver loop has started, so a test knows when to send SIGINT; and
``DEROD_TEST_ITERATION_DELAY`` (seconds) slows every iteration down, so that a fast solve is
still running when the signal arrives (interrupt tests must not race the solver).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator

READY_ENV = "DEROD_TEST_SIGNAL_READY"
DELAY_ENV = "DEROD_TEST_ITERATION_DELAY"

__all__ = ["DELAY_ENV", "READY_ENV", "SolverInterrupt", "deferred_sigint"]


def _can_handle_signals() -> bool:
    """In the main thread, and SIGINT not ignored (e.g. a background job of a shell)."""
    if threading.current_thread() is not threading.main_thread():
        return False
    return signal.getsignal(signal.SIGINT) is not signal.SIG_IGN


def _restore(previous) -> None:
    signal.signal(signal.SIGINT, signal.default_int_handler if previous is None else previous)


class SolverInterrupt:
    """Context manager turning SIGINT into a request checked by the solver callback."""

    def __init__(self) -> None:
        self.requested = False
        self._previous = None
        self._installed = False
        self._ready = os.environ.get(READY_ENV) or None
        self._delay = float(os.environ.get(DELAY_ENV) or 0.0)

    def _handler(self, signum, frame) -> None:
        if self.requested:  # second Ctrl-C: do not wait for the next iteration
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> SolverInterrupt:
        if _can_handle_signals():
            self._previous = signal.signal(signal.SIGINT, self._handler)
            self._installed = True
        return self

    def __exit__(self, *exc) -> None:
        if self._installed:
            _restore(self._previous)
            self._installed = False

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` if SIGINT arrived since the block started."""
        if self.requested:
            raise KeyboardInterrupt

    def wrap(self, callback: Callable[[int, float], None] | None
             ) -> Callable[[int, float], None]:
        """A solver callback: calls ``callback`` then :meth:`check`."""

        def wrapped(it: int, res: float) -> None:
            if self._ready is not None:
                path, self._ready = self._ready, None
                with open(path, "w", encoding="utf-8") as fh:
                    fh.write(f"{os.getpid()}\n")
            if callback is not None:
                callback(it, res)
            if self._delay > 0:
                time.sleep(self._delay)
            self.check()

        return wrapped


@contextlib.contextmanager
def deferred_sigint(note: str = "finishing writing the results") -> Iterator[None]:
    """Hold back SIGINT during the block; raise ``KeyboardInterrupt`` after it if one came."""
    if not _can_handle_signals():
        yield
        return
    received = []

    def handler(signum, frame) -> None:
        if received:
            raise KeyboardInterrupt
        received.append(signum)
        print(f"derod: {note} (press Ctrl-C again to abort)", file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        _restore(previous)
    if received:
        raise KeyboardInterrupt
