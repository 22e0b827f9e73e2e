"""``state.npz``: everything needed to export or resume a rod, in a versioned format.

Format version 1 (all arrays float64 unless noted):

========================  =========  ==============================================
key                       shape      meaning
========================  =========  ==============================================
``format``                ()         the string ``"derod-state"``
``format_version``        () int     1
``nodes``                 (N+1, 3)   node positions
``theta``                 (N,)       twist angles from the reference directors
``B``, ``C``, ``EA``      (N,)       stiffness per edge
``rest_lengths``          (N,)       rest edge lengths
``rest_kappa``            (N-1, 4)   rest material curvatures
``rest_twist``            (N-1,)     rest twists
``ref_tangents``          (N, 3)     tangents at the last frame refresh
``ref_directors``         (N, 3)     reference directors at those tangents
``ref_twist``             (N-1,)     reference twists
``applied_rotation``      (2,)       end rotations already applied (rad)
``boundary``              () str     JSON of the boundary conditions
``scene``                 () str     JSON of the resolved scene (may be ``{}``)
``status``                () str     status of the run that wrote it
========================  =========  ==============================================
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from derod.errors import DerodError
from derod.model.boundary import Boundary, End
from derod.model.rod import Rod
from derod.output.files import atomic_savez, to_jsonable

FORMAT_VERSION = 1
_ROD_KEYS = ("nodes", "theta", "B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist",
             "ref_tangents", "ref_directors", "ref_twist")


def boundary_to_dict(b: Boundary) -> dict:
    return {side: {"kind": e.kind, "rotation": e.rotation, "force": list(e.force),
                   "couple": list(e.couple)}
            for side, e in (("start", b.start), ("end", b.end))}


def boundary_from_dict(d: dict) -> Boundary:
    return Boundary(*(End(d[side]["kind"], float(d[side]["rotation"]),
                          tuple(d[side]["force"]), tuple(d[side]["couple"]))
                      for side in ("start", "end")))


def save_state(path: str | Path, rod: Rod, boundary: Boundary, scene: dict | None = None,
               status: str = "") -> Path:
    """Write ``rod`` and ``boundary`` atomically to ``path``."""
    arrays = {k: getattr(rod, k) for k in _ROD_KEYS}
    return atomic_savez(
        path, format=np.array("derod-state"), format_version=np.array(FORMAT_VERSION),
        applied_rotation=np.asarray(rod.meta.get("applied_rotation", (0.0, 0.0)), dtype=float),
        boundary=np.array(json.dumps(boundary_to_dict(boundary))),
        scene=np.array(json.dumps(to_jsonable(scene or {}))), status=np.array(status),
        **arrays,
    )


def load_state(path: str | Path) -> tuple[Rod, Boundary, dict]:
    """(rod, boundary, resolved scene dict) from a ``state.npz``; DerodError if unreadable."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data.get("format", "")) != "derod-state":
                raise DerodError(f"{path}: not a derod state file")
            version = int(data["format_version"])
            if version != FORMAT_VERSION:
                raise DerodError(f"{path}: state format version {version} is not supported "
                                 f"(this derod reads version {FORMAT_VERSION})")
            arrays = {k: np.ascontiguousarray(data[k], dtype=float) for k in _ROD_KEYS}
            boundary = boundary_from_dict(json.loads(str(data["boundary"])))
            scene = json.loads(str(data["scene"]))
            applied = tuple(float(v) for v in data["applied_rotation"])
    except DerodError:
        raise
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise DerodError(f"cannot read state file '{path}': {exc}") from None
    rod = Rod(**arrays, meta={"applied_rotation": applied})
    n = rod.n_edges
    if rod.theta.shape != (n,) or rod.rest_kappa.shape != (n - 1, 4):
        raise DerodError(f"{path}: inconsistent array shapes in the state file")
    return rod, boundary, scene
