"""``state.npz``: everything needed to export or resume a rod, in a versioned format.

Format version 4 (all arrays float64 unless noted). Older versions are still read: version 3
has no ``closed`` and ``closure`` (an open rod), version 2 no ``B2`` either (an isotropic rod),
version 1 neither ``radius``, ``s_start`` nor ``meta`` (the defaults 0.05, 0 and no couple
tangents). A closed rod (``closed`` = 1, docs/physics.md §9) has N nodes instead of N+1 and N
rows in the per-vertex arrays instead of N−1:

========================  =========  ==============================================
key                       shape      meaning
========================  =========  ==============================================
``format``                ()         the string ``"derod-state"``
``format_version``        () int     4
``nodes``                 (N+1, 3)   node positions
``theta``                 (N,)       twist angles from the reference directors
``B``, ``C``, ``EA``      (N,)       stiffness per edge (``B``: B1, against k1)
``B2``                    (N,)       B2, against k2 (= ``B`` for an isotropic rod); v3
                                     (the material frame d1, d2 of every edge is that of
                                     ``ref_directors`` turned by ``theta``)
``rest_lengths``          (N,)       rest edge lengths
``rest_kappa``            (N-1, 4)   rest material curvatures
``rest_twist``            (N-1,)     rest twists
``ref_tangents``          (N, 3)     tangents at the last frame refresh
``ref_directors``         (N, 3)     reference directors at those tangents
``ref_twist``             (N-1,)     reference twists
``applied_rotation``      (2,)       end rotations already applied (rad)
``radius``                ()         section radius (EA default, twist inertia)
``s_start``               ()         rest arclength of node 0 (−h/2 after a centred clamp)
``closed``                () int     1: a closed rod (a ring), 0: open; v4
``closure``               ()         closed rods: the frame's closure Φ (rad), θ^N = θ^0 + Φ;
                                     v4
``meta``                  () str     JSON: the reference tangents of end couples
``boundary``              () str     JSON of the boundary conditions (kinds, rotations,
                                     loads, clamp positions and orientations) and of the
                                     distributed load ``load.per_length``: per component a
                                     number, ``{"expression", "L"}`` or samples ``{"s",
                                     "values"}`` (a Python callable, sampled at the nodes)
``scene``                 () str     JSON of the resolved scene (may be ``{}``)
``status``                () str     status of the run that wrote it
========================  =========  ==============================================

Reading is strict (:func:`read_state`): the file must be a regular file holding an ``.npz``
archive; every array must be present, of a real numeric dtype (no objects, so nothing is
unpickled) castable to float64 without loss, of the shape above for the N of ``nodes``, and
finite; B, C, EA and the rest lengths positive; the boundary conditions valid for N edges.
Array headers are checked before the data are read, so a hostile shape allocates nothing.
Any failure is one :class:`~derod.errors.DerodError` line naming the file and the array.

A state is a start, not a scene: :func:`load_start` takes the configuration (positions,
angles, reference frames) from a state and the stiffness and rest shape from a scene's rod.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.lib.format as npy_format

from derod.errors import DerodError, ExpressionError
from derod.model.boundary import Boundary, End, LineLoad
from derod.model.rod import Rod
from derod.output.files import atomic_savez, open_regular_file, to_jsonable
from derod.scene.expressions import BoundExpression, parse_expression

__all__ = ["FORMAT_VERSION", "StateFile", "boundary_from_dict", "boundary_to_dict",
           "load_start", "load_state", "read_state", "save_state"]

FORMAT_VERSION = 4
_READABLE_VERSIONS = (1, 2, 3, 4)
MAX_EDGES = 10_000_000  # as rod.edges in a scene
_ROD_KEYS = ("nodes", "theta", "B", "C", "EA", "rest_lengths", "rest_kappa", "rest_twist",
             "ref_tangents", "ref_directors", "ref_twist")
#: the configuration a start takes from a state (the rest from the scene's rod)
_START_KEYS = ("nodes", "theta", "ref_tangents", "ref_directors", "ref_twist")
_POSITIVE = ("B", "C", "EA", "rest_lengths")
_TEXT_KEYS = ("format", "boundary", "scene", "status")
_MAX_TEXT = 1 << 30  # characters of a JSON string member (a scene with 10^7 per-edge values)
_UNIT_TOL = 1e-6  # reference tangents and directors: unit length, orthogonal


def _shapes(n: int, closed: bool = False) -> dict[str, tuple[tuple[int, ...], str]]:
    """Expected shape of each numeric array and what it holds, for N = n edges."""
    kind = "vertex of a closed rod of" if closed else "interior vertex of"
    edge, vertex = f"one per edge; 'nodes' has {n} edges", f"one per {kind} {n} edges"
    nv = n if closed else n - 1
    return {
        "theta": ((n,), edge), "B": ((n,), edge), "C": ((n,), edge), "EA": ((n,), edge),
        "rest_lengths": ((n,), edge),
        "rest_kappa": ((nv, 4), f"4 per {kind} {n} edges"),
        "rest_twist": ((nv,), vertex),
        "ref_tangents": ((n, 3), f"a vector per edge; 'nodes' has {n} edges"),
        "ref_directors": ((n, 3), f"a vector per edge; 'nodes' has {n} edges"),
        "ref_twist": ((nv,), vertex),
        "applied_rotation": ((2,), "one per end"),
    }


@dataclass(frozen=True)
class StateFile:
    """A validated ``state.npz``: the rod, its boundary, the resolved scene, the run status."""

    path: Path
    rod: Rod
    boundary: Boundary
    scene: dict
    status: str
    version: int


class SampledLoad:
    """A load component given by samples: linear interpolation in s (picklable)."""

    def __init__(self, s: np.ndarray, values: np.ndarray) -> None:
        self.s = np.asarray(s, dtype=float)
        self.values = np.asarray(values, dtype=float)
        if (self.s.ndim != 1 or self.s.shape != self.values.shape or self.s.size < 2
                or not (np.diff(self.s) > 0).all() or not np.isfinite(self.values).all()):
            raise ValueError("load samples must be finite, with increasing s, of equal length")

    def __call__(self, s: np.ndarray) -> np.ndarray:
        return np.interp(s, self.s, self.values)


def _load_to_json(load: LineLoad | None, s_nodes: np.ndarray | None) -> dict | None:
    """The JSON form of a distributed load (see the module table); a component that is
    neither a number nor a scene expression is sampled at ``s_nodes``."""
    if load is None:
        return None
    comps: list = []
    for c in load.per_length:
        if not callable(c):
            comps.append(float(c))
        elif isinstance(c, BoundExpression):
            comps.append({"expression": c.text, "L": c.L})
        elif isinstance(c, SampledLoad):
            comps.append({"s": c.s.tolist(), "values": c.values.tolist()})
        elif s_nodes is not None:
            comps.append({"s": list(map(float, s_nodes)),
                          "values": list(map(float, np.broadcast_to(c(s_nodes),
                                                                    s_nodes.shape)))})
        else:
            raise ValueError("a load given by a Python callable needs the node arclengths")
    return {"per_length": comps}


def _load_from_json(d: Any) -> LineLoad | None:
    if d is None:
        return None
    if not isinstance(d, dict) or not isinstance(d.get("per_length"), list):
        raise TypeError("'load' must be a JSON object with a list 'per_length'")
    comps: list = []
    for c in d["per_length"]:
        if isinstance(c, dict) and "expression" in c:
            try:
                comps.append(parse_expression(str(c["expression"]), where="load.per_length")
                             .bind(float(c["L"])))
            except ExpressionError as exc:
                raise ValueError(str(exc)) from None
        elif isinstance(c, dict):
            comps.append(SampledLoad(c["s"], c["values"]))
        elif isinstance(c, int | float) and not isinstance(c, bool):
            comps.append(float(c))
        else:
            raise TypeError(f"a load component must be a number or an object, got {c!r}")
    return LineLoad(tuple(comps))


def boundary_to_dict(b: Boundary, s_nodes: np.ndarray | None = None) -> dict:
    """JSON form of ``b``; ``s_nodes``: where a load component given as a Python callable
    is sampled."""
    out = {}
    for side, e in (("start", b.start), ("end", b.end)):
        d = {"kind": e.kind, "rotation": e.rotation, "force": list(e.force),
             "couple": list(e.couple)}
        if e.position is not None:
            d["position"] = list(e.position)
        if e.orientation is not None:
            d["orientation"] = [list(r) for r in e.orientation]
        out[side] = d
    load = _load_to_json(b.load, s_nodes)
    if load is not None:
        out["load"] = load
    return out


def boundary_from_dict(d: dict) -> Boundary:
    """Boundary from :func:`boundary_to_dict` output; ValueError/TypeError/KeyError if bad."""
    if not isinstance(d, dict):
        raise TypeError(f"expected a JSON object, got {type(d).__name__}")
    ends = []
    for side in ("start", "end"):
        e = d[side]
        if not isinstance(e, dict):
            raise TypeError(f"'{side}' must be a JSON object, got {type(e).__name__}")
        ends.append(End(str(e["kind"]), float(e["rotation"]), tuple(e["force"]),
                        tuple(e["couple"]), position=e.get("position"),
                        orientation=e.get("orientation")))
    return Boundary(*ends, load=_load_from_json(d.get("load")))


def save_state(path: str | Path, rod: Rod, boundary: Boundary, scene: dict | None = None,
               status: str = "") -> Path:
    """Write ``rod`` and ``boundary`` atomically to ``path``."""
    arrays = {k: getattr(rod, k) for k in _ROD_KEYS}
    arrays["B2"] = rod.bending_pair()[1]
    return atomic_savez(
        path, format=np.array("derod-state"), format_version=np.array(FORMAT_VERSION),
        applied_rotation=np.asarray(rod.meta.get("applied_rotation", (0.0, 0.0)), dtype=float),
        radius=np.array(float(rod.radius)), s_start=np.array(float(rod.s_start)),
        closed=np.array(int(bool(rod.closed))), closure=np.array(float(rod.closure)),
        meta=np.array(json.dumps(to_jsonable(
            {"couple_tangents": rod.meta.get("couple_tangents", {})}))),
        boundary=np.array(json.dumps(boundary_to_dict(boundary, rod.arclength_nodes()))),
        scene=np.array(json.dumps(to_jsonable(scene or {}))), status=np.array(status),
        **arrays,
    )


class _Archive:
    """The members of an ``.npz`` archive, read one by one with their headers checked first."""

    def __init__(self, name: str, fh: IO[bytes]) -> None:
        self.name = name
        try:
            self.zf = zipfile.ZipFile(fh)
            self.members = {i.filename: i for i in self.zf.infolist()}
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError,
                NotImplementedError) as exc:
            raise self.error(f"is damaged or truncated (not a readable .npz archive: "
                             f"{_short(exc)})") from None

    def error(self, what: str, key: str | None = None) -> DerodError:
        where = f"state file '{self.name}'" + ("" if key is None else f": array '{key}'")
        return DerodError(f"{where} {what}" if key is None else f"{where}: {what}")

    def header(self, key: str) -> tuple[tuple[int, ...], np.dtype]:
        info = self.members.get(f"{key}.npy")
        if info is None:
            raise self.error("is missing (the file is not a complete derod state)", key)
        try:
            with self.zf.open(info) as m:
                version = npy_format.read_magic(m)
                if version == (1, 0):
                    shape, _, dtype = npy_format.read_array_header_1_0(m)
                elif version == (2, 0):
                    shape, _, dtype = npy_format.read_array_header_2_0(m)
                else:
                    raise ValueError(f"unsupported .npy format version {version}")
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, TypeError,
                SyntaxError, NotImplementedError) as exc:
            raise self.error(f"cannot be read (damaged file: {_short(exc)})", key) from None
        if dtype.hasobject:
            raise self.error("holds Python objects (a pickle), which derod never loads", key)
        return tuple(shape), dtype

    def read(self, key: str, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
        info = self.members[f"{key}.npy"]
        need = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if need > info.file_size:  # a header that claims more data than the member holds
            raise self.error(f"claims {need} bytes of data but the archive holds "
                             f"{info.file_size}", key)
        try:
            with self.zf.open(info) as m:
                return npy_format.read_array(m, allow_pickle=False)
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError,
                NotImplementedError) as exc:
            raise self.error(f"cannot be read (damaged file: {_short(exc)})", key) from None

    def numeric(self, key: str, shape: tuple[int, ...] | None, meaning: str = "") -> np.ndarray:
        """A finite float64 array of ``shape`` (any 2-D (m, 3) shape for ``None``)."""
        got, dtype = self.header(key)
        if dtype.kind not in "iuf" or not np.can_cast(dtype, np.float64, "safe"):
            raise self.error(f"has dtype {dtype}, expected float64 (or a real type that "
                             "converts to it exactly)", key)
        if shape is None:
            ok = len(got) == 2 and got[1] == 3
            want = "(N+1, 3)"
        else:
            ok = got == shape
            want = f"{shape} ({meaning})" if meaning else f"{shape}"
        if not ok:
            raise self.error(f"has shape {got}, expected {want}", key)
        arr = np.ascontiguousarray(self.read(key, got, dtype), dtype=np.float64)
        bad = ~np.isfinite(arr)
        if bad.any():
            i = np.unravel_index(int(np.argmax(bad)), arr.shape)
            raise self.error(f"has a non-finite value {arr[i]!r} at index "
                             f"{tuple(int(j) for j in i)}", key)
        return arr

    def text(self, key: str) -> str:
        got, dtype = self.header(key)
        if dtype.kind != "U" or got != ():
            raise self.error(f"must be a text scalar, got dtype {dtype} and shape {got}", key)
        if dtype.itemsize // 4 > _MAX_TEXT:
            raise self.error(f"is {dtype.itemsize // 4} characters long, at most {_MAX_TEXT}",
                             key)
        return str(self.read(key, got, dtype)[()])

    def json(self, key: str) -> Any:
        try:
            return json.loads(self.text(key))
        except (json.JSONDecodeError, RecursionError) as exc:
            raise self.error(f"is not valid JSON ({_short(exc)})", key) from None


def _short(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _sniff(name: str, fh: IO[bytes]) -> None:
    """Refuse an empty file, a plain ``.npy`` and anything that is not a zip archive."""
    magic = fh.read(6)
    fh.seek(0)
    if not magic:
        raise DerodError(f"state file '{name}' is empty")
    if magic == b"\x93NUMPY":
        raise DerodError(f"state file '{name}' is a single .npy array, not a derod state "
                         "(.npz archive)")
    if not magic.startswith(b"PK"):
        raise DerodError(f"state file '{name}' is not a derod state file (not an .npz archive)")


def read_state(path: str | os.PathLike[str]) -> StateFile:
    """Read and validate a ``state.npz`` completely; one-line DerodError naming the array."""
    name = os.fspath(path)
    with open_regular_file(name, "state file") as fh:
        _sniff(name, fh)
        a = _Archive(name, fh)
        with a.zf:
            return _validate(a, Path(name))


def _validate(a: _Archive, path: Path) -> StateFile:
    if "format.npy" not in a.members:
        raise a.error("is not a derod state file (it has no 'format' array)")
    if a.text("format") != "derod-state":
        raise a.error("is not a derod state file (its 'format' is not 'derod-state')")
    got, dtype = a.header("format_version")
    if dtype.kind not in "iu" or got != ():
        raise a.error(f"must be an integer scalar, got dtype {dtype} and shape {got}",
                      "format_version")
    version = int(a.read("format_version", got, dtype)[()])
    if version not in _READABLE_VERSIONS:
        raise a.error(f"has state format version {version}, which is not supported (this "
                      f"derod reads versions {', '.join(map(str, _READABLE_VERSIONS))})")
    closed, closure = False, 0.0
    if version >= 4:
        got, dtype = a.header("closed")
        if dtype.kind not in "iub" or got != ():
            raise a.error(f"must be an integer scalar 0 or 1, got dtype {dtype} and shape {got}",
                          "closed")
        flag = int(a.read("closed", got, dtype)[()])
        if flag not in (0, 1):
            raise a.error(f"must be 0 or 1, got {flag}", "closed")
        closed = bool(flag)
        closure = float(a.numeric("closure", ()).reshape(-1)[0])
    nodes = a.numeric("nodes", None)
    n = nodes.shape[0] - (0 if closed else 1)
    if not 3 <= n <= MAX_EDGES:
        raise a.error(f"has {n} edges (shape {nodes.shape}), expected 3 to {MAX_EDGES}",
                      "nodes")
    with np.errstate(over="ignore"):  # |x| ~ 1e200 (a start that overflowed): lengths inf
        ring = np.vstack([nodes, nodes[:1]]) if closed else nodes
        lengths = np.linalg.norm(np.diff(ring, axis=0), axis=1)
    if not (lengths > 0.0).all():  # coincident nodes: no tangent (the kernels divide by 0)
        j = int(np.argmin(lengths))
        raise a.error(f"nodes {j} and {(j + 1) % ring.shape[0] if closed else j + 1} coincide "
                      f"(edge length {float(lengths[j]):g})", "nodes")
    arrays: dict[str, np.ndarray] = {"nodes": nodes}
    for key, (shape, meaning) in _shapes(n, closed).items():
        arrays[key] = a.numeric(key, shape, meaning)
    for key in _POSITIVE:
        v = arrays[key]
        if not (v > 0).all():
            j = int(np.argmax(~(v > 0)))
            raise a.error(f"must be positive on every edge, got {float(v[j]):g} at edge {j}",
                          key)
    for key in ("ref_tangents", "ref_directors"):
        norm = np.linalg.norm(arrays[key], axis=1)
        if not (np.abs(norm - 1.0) <= _UNIT_TOL).all():
            j = int(np.argmax(np.abs(norm - 1.0)))
            raise a.error(f"must hold unit vectors, got length {float(norm[j]):g} at edge {j}",
                          key)
    dots = np.abs(np.sum(arrays["ref_tangents"] * arrays["ref_directors"], axis=1))
    if not (dots <= _UNIT_TOL).all():
        j = int(np.argmax(dots))
        raise a.error(f"must be normal to ref_tangents, got |a·t| = {float(dots[j]):g} at edge "
                      f"{j}", "ref_directors")
    raw_boundary = a.json("boundary")
    try:
        boundary = boundary_from_dict(raw_boundary)
        boundary.check(n, closed)
    except (ValueError, TypeError, KeyError, DerodError) as exc:
        detail = f"missing key {exc}" if isinstance(exc, KeyError) else _short(exc)
        raise a.error(f"is not a valid boundary ({detail})", "boundary") from None
    scene = a.json("scene")
    if not isinstance(scene, dict):
        raise a.error(f"must be a JSON object, got {type(scene).__name__}", "scene")
    status = a.text("status")
    applied = tuple(float(v) for v in arrays.pop("applied_rotation"))
    meta: dict[str, Any] = {"applied_rotation": applied}
    extra: dict[str, float] = {}
    extra_b2 = None
    if version >= 3:
        B2 = a.numeric("B2", (n,), f"one per edge; 'nodes' has {n} edges")
        if not (B2 > 0).all():
            j = int(np.argmax(~(B2 > 0)))
            raise a.error(f"must be positive on every edge, got {float(B2[j]):g} at edge {j}",
                          "B2")
        if not np.array_equal(B2, arrays["B"]):
            extra_b2 = B2
    if version >= 2:
        radius = float(a.numeric("radius", ()).reshape(-1)[0])
        if not radius > 0:
            raise a.error(f"must be positive, got {radius:g}", "radius")
        extra = {"radius": radius, "s_start": float(a.numeric("s_start", ()).reshape(-1)[0])}
        m = a.json("meta")
        tangents = m.get("couple_tangents", {}) if isinstance(m, dict) else None
        if not isinstance(tangents, dict) or not all(
                k in ("start", "end") and isinstance(v, list) and len(v) == 3
                and all(isinstance(c, int | float) and math.isfinite(c) for c in v)
                for k, v in tangents.items()):
            raise a.error("must hold couple_tangents as {start|end: [x, y, z]}", "meta")
        if tangents:
            meta["couple_tangents"] = {k: tuple(float(c) for c in v)
                                       for k, v in tangents.items()}
    rod = Rod(**arrays, meta=meta, **extra, B2=extra_b2, closed=closed, closure=closure)
    return StateFile(path=path, rod=rod, boundary=boundary, scene=scene, status=status,
                     version=version)


def load_state(path: str | Path) -> tuple[Rod, Boundary, dict]:
    """(rod, boundary, resolved scene dict) from a validated ``state.npz`` (see
    :func:`read_state`); DerodError naming the file and the array if it is not valid."""
    st = read_state(path)
    return st.rod, st.boundary, st.scene


def load_start(path: str | Path | StateFile, rod: Rod) -> Rod:
    """A start for ``rod``: its stiffness and rest shape, the state's configuration.

    Positions, twist angles, reference frames (and the end rotations already applied) come
    from the state at ``path`` (or an already read :class:`StateFile`); B, C, EA, rest
    lengths, curvatures and twists from ``rod`` (the scene's, with any overrides). DerodError
    if the state is invalid or has a different number of edges.
    """
    st = path if isinstance(path, StateFile) else read_state(path)
    if st.rod.closed != rod.closed:
        state_kind = "a closed" if st.rod.closed else "an open"
        raise DerodError(f"start state '{os.fspath(st.path)}' is of {state_kind} rod, the "
                         f"scene's rod is {'closed' if rod.closed else 'open'} (rod.closed = "
                         f"{'true' if rod.closed else 'false'})")
    if st.rod.n_edges != rod.n_edges:
        raise DerodError(f"start state '{os.fspath(st.path)}' has {st.rod.n_edges} edges, the "
                         f"scene's rod {rod.n_edges} (set rod.edges / --edges to match)")
    start = rod.copy()
    for key in _START_KEYS:
        setattr(start, key, np.array(getattr(st.rod, key)))
    start.meta = dict(rod.meta)
    for key in ("applied_rotation", "couple_tangents"):  # the history of this configuration
        if key in st.rod.meta:
            start.meta[key] = st.rod.meta[key]
    return start
