"""The arrays of a rod's meshes, validated: nodes ``(N+1, 3)``, point and cell fields, and
the averages between edge and node values (conventions: :mod:`derod.output.vtk`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def as_nodes(x: ArrayLike) -> FloatArray:
    """``x`` as a float64 ``(N+1, 3)`` array with ``N >= 1`` and finite entries."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 2:
        raise ValueError(f"nodes x must have shape (N+1, 3) with N >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("nodes x contain NaN or inf")
    return np.ascontiguousarray(arr)


def as_field(name: str, values: ArrayLike, n: int, where: str) -> np.ndarray:
    """A data array of length ``n`` (``(n,)`` or ``(n, k)``), in a dtype VTK files can hold."""
    arr = np.asarray(values)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.uint8)
    elif arr.dtype.kind not in "iuf":
        raise ValueError(f"{where} field '{name}' must be numeric, got dtype {arr.dtype}")
    if arr.ndim not in (1, 2) or arr.shape[0] != n:
        raise ValueError(
            f"{where} field '{name}' must have length {n} (shape ({n},) or ({n}, k)), "
            f"got shape {arr.shape}"
        )
    return np.ascontiguousarray(arr)


def unit_rows(v: FloatArray) -> tuple[FloatArray, NDArray[np.float64]]:
    """Row-normalized copy of ``v`` and the row norms (zero rows stay zero)."""
    norm = np.linalg.norm(v, axis=1)
    safe = np.where(norm > 0.0, norm, 1.0)
    return v / safe[:, None], norm


# edge and node values


def edge_to_node(values: ArrayLike) -> np.ndarray:
    """Average per-edge values ``(N,)``/``(N, k)`` to the nodes ``(N+1,)``/``(N+1, k)``.

    Interior node ``i`` gets the mean of edges ``i-1`` and ``i``; the two end nodes copy their
    single edge. Averaged unit vectors (e.g. ``d1``) are not unit any more: normalize if needed.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim not in (1, 2) or v.shape[0] < 1:
        raise ValueError(f"edge values must have shape (N,) or (N, k) with N >= 1, got {v.shape}")
    out = np.empty((v.shape[0] + 1,) + v.shape[1:], dtype=np.float64)
    out[0] = v[0]
    out[-1] = v[-1]
    out[1:-1] = 0.5 * (v[:-1] + v[1:])
    return out


def node_to_edge(values: ArrayLike) -> np.ndarray:
    """Average per-node values ``(N+1,)``/``(N+1, k)`` to the edges: ``(v[j] + v[j+1]) / 2``."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim not in (1, 2) or v.shape[0] < 2:
        raise ValueError(
            f"node values must have shape (N+1,) or (N+1, k) with N >= 1, got {v.shape}"
        )
    return 0.5 * (v[:-1] + v[1:])
