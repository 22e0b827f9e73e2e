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


def disk_size(n: float) -> str:
    """A size in bytes as a short text: MB below a GB."""
    return _gb(n) if n >= 1e9 else f"{n / 1e6:.3g} MB"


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


#: disk use of one dynamics frame (its centerline and tube .vtu), written as it comes:
#: FRAME_BYTES + FRAME_BYTES_PER_EDGE · edges, from 50 kB at 50 edges and 401 kB at 500 edges
#: measured (`derod relax cantilever --edges N --set solver.method="dynamics"
#: --set solver.frame_every=1`), rounded up
FRAME_BYTES = 12_000
FRAME_BYTES_PER_EDGE = 800
#: the most disk the frames of one run may take (a run past it is refused before it starts)
FRAMES_DISK_LIMIT = 2_000_000_000


def frames_estimate(n_edges: int, max_iter: int, frame_every: int) -> tuple[int, int]:
    """(frames, bytes on disk): the most dynamics frames a run writes (one every
    ``frame_every`` of at most ``max_iter`` steps, plus the first and the last) and their
    size."""
    if frame_every <= 0:
        return 0, 0
    frames = max_iter // frame_every + 2
    return frames, frames * (FRAME_BYTES + FRAME_BYTES_PER_EDGE * int(n_edges))


def frames_problem(n_edges: int, max_iter: int, frame_every: int,
                   free: int | None = None, where: str | None = None) -> str | None:
    """Why the dynamics frames of a run would take too much disk, or None: more than
    :data:`FRAMES_DISK_LIMIT`, or (``free``, the bytes free where they go, ``where``) more
    than there is room for."""
    frames, need = frames_estimate(n_edges, max_iter, frame_every)
    limit, what = FRAMES_DISK_LIMIT, f"the limit of {disk_size(FRAMES_DISK_LIMIT)}"
    if free is not None and free < limit:
        limit, what = free, f"the {disk_size(free)} free in '{where}'"
    if need <= limit:
        return None
    return (f"solver.frame_every = {frame_every} writes up to {frames} frames of {n_edges} "
            f"edges (solver.max_iter = {max_iter}), about {disk_size(need)} on disk, more than "
            f"{what}: raise solver.frame_every or lower solver.max_iter")


def check_memory(n_edges: int, copies: int = 1, what: str = "rod.edges") -> None:
    """Raise :class:`DerodError` if :func:`memory_problem` finds one."""
    problem = memory_problem(n_edges, copies, what)
    if problem:
        raise DerodError(problem)
