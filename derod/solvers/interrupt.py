"""Ctrl-C, SIGTERM and SIGHUP during long runs: stop at a safe point, finish writing results.

SIGINT (Ctrl-C), SIGTERM (what batch schedulers and ``kill`` send) and SIGHUP (the terminal
went away) are handled alike. Python raises :class:`KeyboardInterrupt` wherever the main
thread happens to be when SIGINT arrives, e.g. between updating a rod's reference frames and
its reference twists (and SIGTERM/SIGHUP would kill the process). Two context managers make
the outcome predictable:

:class:`SolverInterrupt`
    While a solver runs, the first signal only sets a flag; :meth:`SolverInterrupt.wrap` gives
    a solver callback that raises :class:`Interrupted` (a ``KeyboardInterrupt``) at the top of
    the next iteration, where the rod is consistent and its energy was just found finite. The
    solvers turn that into an ``INTERRUPTED`` result holding the current state. A second signal
    raises at once. :meth:`SolverInterrupt.exit_status` is 128 + the signal number: 130
    (SIGINT), 143 (SIGTERM), 129 (SIGHUP), as a shell reports a process killed by it.

:func:`deferred_sigint`
    While the results are written, the signals are recorded and :class:`Interrupted` is raised
    when the block ends, so that ``state.npz`` and ``report.json`` are both written; a second
    signal raises at once (every file is written atomically, so that leaves each file complete
    or absent, never partial).

:func:`signals_exit_at_once`
    While the Numba kernels compile (the CLI's warm-up, which writes nothing), a signal ends the
    process at once with 128 + the signal: the compiler holds the interpreter in LLVM for up
    to a minute at a stretch, so a Python handler would only run that much later.

Outside the main thread (where signal handlers cannot be installed) they leave the signals
alone, and a signal that is ignored (SIGINT of a background job, SIGHUP under ``nohup``)
stays ignored.

For tests, if the environment variable ``DEROD_TEST_SIGNAL_READY`` names a file, the wrapped
callback creates it once the solver loop has started, so a test knows when to send a signal;
and ``DEROD_TEST_ITERATION_DELAY`` (seconds) slows every iteration down, so that a fast solve
is still running when the signal arrives (interrupt tests must not race the solver).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator

from derod.solvers.callback import Callback, Iterate

READY_ENV = "DEROD_TEST_SIGNAL_READY"
DELAY_ENV = "DEROD_TEST_ITERATION_DELAY"

#: the signals handled like Ctrl-C (those this platform has)
SIGNALS: tuple[int, ...] = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                                 if hasattr(signal, name))

__all__ = ["DELAY_ENV", "READY_ENV", "SIGNALS", "Interrupted", "SolverInterrupt",
           "deferred_signals", "deferred_sigint", "exit_status", "signals_exit_at_once",
           "signals_raise"]


class Interrupted(KeyboardInterrupt):
    """Raised for a handled signal; ``signum`` says which (SIGINT for a plain Ctrl-C)."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)

    @property
    def exit_status(self) -> int:
        return exit_status(self.signum)


def exit_status(signum: int | None) -> int:
    """128 + the signal number (130 for SIGINT or ``None``), as a shell reports it."""
    return 128 + int(signal.SIGINT if signum is None else signum)


def _install(handler) -> dict[int, object]:
    """Install ``handler`` for every signal of :data:`SIGNALS` that is not ignored; the previous
    handlers. Nothing outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig in SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            previous[sig] = signal.signal(sig, handler)
    return previous


def _restore(previous: dict[int, object]) -> None:
    for sig, old in previous.items():
        if old is None:  # installed from C: the Python default
            old = signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL
        signal.signal(sig, old)


@contextlib.contextmanager
def signals_raise() -> Iterator[list[int]]:
    """SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (a ``KeyboardInterrupt``) while
    inside; the CLI wraps every command in it, so a batch scheduler's SIGTERM unwinds like a
    Ctrl-C (sweeps shut their cluster down, files stay whole) and exits 128 + the signal.
    Yields the list of the signals received, for code inside that may catch the exception (a
    solver returns an interrupted result instead) and must still act on it."""
    received: list[int] = []

    def handler(signum, frame) -> None:
        received.append(signum)
        raise Interrupted(signum)

    previous = _install(handler)
    try:
        yield received
    finally:
        _restore(previous)


@contextlib.contextmanager
def signals_exit_at_once(message: str = "derod: interrupted") -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP end the process at once while inside (print ``message``,
    exit 128 + the signal), for code that saves nothing and may hold the interpreter in C for
    long stretches (the first compilation of the kernels: LLVM keeps the main thread from
    running a Python handler for a minute or more).

    Python's C-level handler, in whichever thread the signal lands (numpy's BLAS threads
    included), writes the signal number to the wakeup fd at once; a watcher thread waits on it
    (LLVM, called through ctypes, lets the watcher run) and exits. Signals without a Python
    handler get one that raises :class:`Interrupted`. Outside the main thread the signals are
    left alone."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    import select

    def handler(signum, frame) -> None:
        raise Interrupted(signum)

    sigs = [s for s in SIGNALS if signal.getsignal(s) is not signal.SIG_IGN]
    previous = {s: signal.signal(s, handler) for s in sigs
                if not callable(signal.getsignal(s))}
    r, w = os.pipe()
    os.set_blocking(w, False)
    old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    done = threading.Event()

    def watch() -> None:
        while not done.is_set():
            if not select.select([r], [], [], 0.05)[0]:
                continue
            for signum in os.read(r, 64):
                if signum in sigs:
                    with contextlib.suppress(Exception):
                        print(message, file=sys.stderr, flush=True)
                    os._exit(exit_status(signum))

    watcher = threading.Thread(target=watch, name="derod-signal-watcher", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        signal.set_wakeup_fd(old_fd)
        done.set()
        watcher.join()
        os.close(r)
        os.close(w)
        _restore(previous)


class SolverInterrupt:
    """Context manager turning SIGINT/SIGTERM/SIGHUP into a request checked by the solver
    callback; ``signum`` is the first signal received (None if none)."""

    def __init__(self) -> None:
        self.requested = False
        self.signum: int | None = None
        self._previous: dict[int, object] = {}
        self._ready = os.environ.get(READY_ENV) or None
        self._delay = float(os.environ.get(DELAY_ENV) or 0.0)

    def _handler(self, signum, frame) -> None:
        if self.requested:  # second signal: do not wait for the next iteration
            raise Interrupted(signum)
        self.requested = True
        self.signum = signum

    def __enter__(self) -> SolverInterrupt:
        self._previous = _install(self._handler)
        return self

    def __exit__(self, *exc) -> None:
        _restore(self._previous)
        self._previous = {}

    def exit_status(self) -> int:
        """128 + the signal received (130 if none, e.g. a KeyboardInterrupt from elsewhere)."""
        return exit_status(self.signum)

    def check(self) -> None:
        """Raise :class:`Interrupted` if a signal arrived since the block started."""
        if self.requested:
            raise Interrupted(signal.SIGINT if self.signum is None else self.signum)

    def wrap(self, callback: Callback | None) -> Callback:
        """A solver callback: calls ``callback`` (its return value passed on) then
        :meth:`check`."""

        def wrapped(it: Iterate) -> object:
            if self._ready is not None:
                path, self._ready = self._ready, None
                with open(path, "w", encoding="utf-8") as fh:
                    fh.write(f"{os.getpid()}\n")
            stop = callback(it) if callback is not None else None
            if self._delay > 0:
                time.sleep(self._delay)
            self.check()
            return stop

        return wrapped


@contextlib.contextmanager
def deferred_sigint(note: str = "finishing writing the results") -> Iterator[None]:
    """Hold back SIGINT/SIGTERM/SIGHUP during the block; raise :class:`Interrupted` after it
    if one came (at once for a second one)."""
    received: list[int] = []

    def handler(signum, frame) -> None:
        if received:
            raise Interrupted(signum)
        received.append(signum)
        again = "press Ctrl-C" if signum == signal.SIGINT else "send it"
        print(f"derod: {note} ({again} again to abort)", file=sys.stderr, flush=True)

    previous = _install(handler)
    try:
        yield
    finally:
        _restore(previous)
    if received:
        raise Interrupted(received[0])


deferred_signals = deferred_sigint
