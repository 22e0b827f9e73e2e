"""Resources a scene will need, checked before anything runs.

Memory grows linearly with the number of edges. Measured peaks on this project's reference
machine (maximum resident set size, ``/usr/bin/time -v``): ``derod relax`` 2.8 kB per edge
without meshes and 7.4 kB per edge with them (the tube has 16 points and 32 triangles per
node), ``derod stability`` 4.4 kB per edge, on top of about 250 MB for Python, numpy and the
compiled kernels. :data:`BYTES_PER_EDGE` takes the largest, rounded up.
"""

from __future__ import annotations

import os

from derod.errors import DerodError

BYTES_PER_EDGE = 8_000
BASE_BYTES = 250_000_000


def estimate_bytes(n_edges: int) -> int:
    """Peak memory of one run on a rod of ``n_edges`` edges (solve, spectrum and meshes)."""
    return BASE_BYTES + BYTES_PER_EDGE * int(n_edges)


def available_bytes() -> int | None:
    """Memory available to a new process (``MemAvailable`` of /proc/meminfo), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB"


def memory_problem(n_edges: int, copies: int = 1, what: str = "rod.edges") -> str | None:
    """Why ``copies`` simultaneous runs of ``n_edges`` edges would not fit, or None."""
    need = copies * estimate_bytes(n_edges)
    have = available_bytes()
    if have is None or need <= have:
        return None
    runs = "" if copies == 1 else f" ({copies} workers at once)"
    return (f"{what} = {n_edges} needs about {_gb(need)} of memory{runs}, "
            f"{_gb(have)} are available (about {BYTES_PER_EDGE // 1000} kB per edge): "
            "use fewer edges" + ("" if copies == 1 else " or fewer workers"))


#: memory of one dynamics frame, kept until the run ends (a rod copy and its centerline mesh):
#: 345 B per edge measured with tracemalloc at 2000 edges, rounded up
FRAME_BYTES_PER_EDGE = 400


def frames_problem(n_edges: int, max_iter: int, frame_every: int) -> str | None:
    """Why the dynamics frames of a run (one every ``frame_every`` of at most ``max_iter``
    steps, plus the first and last) would not fit in memory beside the run, or None."""
    if frame_every <= 0:
        return None
    frames = max_iter // frame_every + 2
    need = frames * FRAME_BYTES_PER_EDGE * int(n_edges)
    have = available_bytes()
    if have is None or estimate_bytes(n_edges) + need <= have:
        return None
    return (f"solver.frame_every = {frame_every} keeps up to {frames} frames of {n_edges} "
            f"edges (solver.max_iter = {max_iter}), about {_gb(need)} of memory, "
            f"{_gb(have)} are available: raise solver.frame_every or lower solver.max_iter")


def check_memory(n_edges: int, copies: int = 1, what: str = "rod.edges") -> None:
    """Raise :class:`DerodError` if :func:`memory_problem` finds one."""
    problem = memory_problem(n_edges, copies, what)
    if problem:
        raise DerodError(problem)
