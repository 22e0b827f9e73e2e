"""From a scene's tables to a validated :class:`~derod.scene.spec.Scene`, a section at a time.

Each ``_section`` builder reads its table through the :class:`~derod.scene.checker.Checker`
(which collects every problem) and returns the section's spec and its resolved ``raw`` table
(every default filled in, file paths absolute); :func:`build` raises one
:class:`~derod.errors.SceneError` listing all problems before any spec is made.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from derod.energy.contact import DEFAULT_WIDTH
from derod.errors import ExpressionError, SceneError
from derod.scene.checker import Checker, num, scaled, show
from derod.scene.resources import frames_problem, memory_problem
from derod.scene.schema import (
    ARRAY_SUFFIXES,
    BOUNDARY_KINDS,
    MAX_EDGES,
    REQUIRED,
    SCALE_MAX,
    SCALE_MIN,
    SOLVER_METHODS,
    STIFFNESS_MAX,
    default,
)
from derod.scene.spec import (
    BoundarySpec,
    ContactSpec,
    LancretSpec,
    LoadSpec,
    OutputSpec,
    RodSpec,
    Scene,
    SolverSpec,
    StartSpec,
    scene_name,
)
from derod.scene.stiffness import bending_tables, material_stiffness, profiles_on_domain


def table(data: Mapping[str, Any], section: str) -> dict | None:
    value = data.get(section)
    return dict(value) if isinstance(value, Mapping) else None


def readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr, dtype=np.float64).copy()
    arr.setflags(write=False)
    return arr


def build(data: Mapping[str, Any], source: str, checker: Checker) -> Scene:
    """The scene of ``data`` (overrides already applied, unknown keys already reported)."""
    name = scene_name(source)
    title = data.get("title", name)
    if not isinstance(title, str):
        checker.add(f"title: expected a string, got {show(title)}")
        title = name
    elif not title.isprintable():  # it is echoed to terminals: no escape sequences
        checker.add(f"title: contains control characters, got {show(title)}")
        title = name
    has_lancret = "lancret" in data
    rod = _rod(data, checker, has_lancret)
    if rod["closed"]:
        _refuse_for_closed(data, checker, has_lancret, rod)
    lancret = _lancret(data, checker, rod) if has_lancret and not rod["closed"] else None
    boundary = _boundary(data, checker, has_lancret, rod.get("edges"))
    if boundary is not None or rod["closed"]:
        profiles_on_domain(rod, checker, boundary, has_lancret and not rod["closed"])
    load = None if rod["closed"] else _load(data, checker, rod["length"], rod["edges"], boundary)
    start = _start(data, checker)
    solver = _solver(data, checker)
    if solver is not None and rod["edges"] is not None and solver.method == "dynamics" and \
            solver.frame_every and \
            (problem := frames_problem(rod["edges"], solver.max_iter_for(),
                                       solver.frame_every)):
        checker.add(problem)
    output = _output(data, checker, name, rod["radius"])
    contact = _contact(data, checker, rod["radius"]) if "contact" in data else None
    if checker.problems:
        raise SceneError("\n".join(checker.problems))

    rod_spec = RodSpec(
        length=rod["length"], edges=rod["edges"], bending=readonly(rod["bending"]),
        twisting=readonly(rod["twisting"]), stretching=readonly(rod["stretching"]),
        radius=rod["radius"], shape=None if rod["shape"] is None else readonly(rod["shape"]),
        rest=rod["rest"], bending_fn=rod["bending_fn"], twisting_fn=rod["twisting_fn"],
        closed=bool(rod["closed"]), twist=float(rod["twist"] or 0.0),
        bending2=None if rod["bending2"] is None else readonly(rod["bending2"]),
        bending2_fn=rod["bending2_fn"], director=rod["director"],
    )
    bend_keys = ("bending",) if rod["bending2"] is None else ("bending1", "bending2")
    raw_rod: dict[str, Any] = {k: rod["raw"][k] for k in ("length", "edges", *bend_keys,
                                                          "twisting")}
    if rod["raw"]["stretching"] is not None:
        raw_rod["stretching"] = rod["raw"]["stretching"]
    raw_rod["radius"] = rod["radius"]
    if lancret is None:
        raw_rod["shape"] = rod["raw"]["shape"]
        raw_rod["rest"] = rod["rest"]
        if rod["director"] is not None:
            raw_rod["director"] = list(rod["director"])
    if rod["closed"]:
        raw_rod["closed"] = True
        raw_rod["twist"] = rod["twist"]
    raw: dict[str, Any] = {"title": title, "rod": raw_rod}
    if lancret is not None:
        raw["lancret"] = {"M3": lancret.M3, "kappa0": lancret.kappa0, "K0": lancret.K0}
    if not rod["closed"]:  # a closed rod has no [boundary] (rebuilding from raw refuses one)
        raw["boundary"] = {k: (list(v) if isinstance(v, tuple) else v)
                           for k, v in vars(boundary).items()}
    if load is not None:
        raw["load"] = {"per_length": [c if isinstance(c, float) else c.text
                                      for c in load.per_length]}
    raw["start"] = {"perturbation": start.perturbation, "seed": start.seed}
    if start.state is not None:
        raw["start"]["state"] = str(start.state)
    raw["solver"] = {k: v for k, v in vars(solver).items() if v is not None}  # TOML: no null
    raw["output"] = {"dir": str(output.dir), "tube_radius": output.tube_radius}
    if contact is not None:
        raw["contact"] = {k: v for k, v in vars(contact).items() if v is not None}
    return Scene(title=title, source=source, rod=rod_spec, lancret=lancret, boundary=boundary,
                 start=start, solver=solver, output=output, raw=raw, load=load,
                 contact=contact)


def _rod(data: Mapping[str, Any], checker: Checker, has_lancret: bool) -> dict[str, Any]:
    """The [rod] values (None where missing or invalid) and their ``raw`` forms."""
    out: dict[str, Any] = dict.fromkeys(
        ("length", "edges", "radius", "bending", "twisting", "stretching", "bending_fn",
         "twisting_fn", "stretching_fn", "shape", "bending2", "bending2_fn"))
    out["rest"] = "straight"
    out["closed"] = False
    out["twist"] = 0.0
    out["director"] = None  # not given: +x (a rod.shape whose first edge is near x: +y)
    out["raw"] = {"length": None, "edges": None, "bending": None, "twisting": None,
                  "stretching": None, "shape": "straight", "bending1": None, "bending2": None}
    rod = table(data, "rod")
    if "rod" not in data:
        required = ", ".join(f"rod.{k}" for k in REQUIRED["rod"])
        checker.add(f"missing section [rod] (required keys: {required})")
    if rod is None:
        return out
    length = checker.real(rod, "rod", "length", positive=True)
    edges = checker.integer(rod, "rod", "edges", minimum=3)
    if edges is not None and edges > MAX_EDGES:
        checker.add(f"rod.edges: at most {MAX_EDGES} edges, got {edges}")
        edges = None
    if edges is not None and (problem := memory_problem(edges)):
        checker.add(problem)
    if length is not None and not (SCALE_MIN <= length <= SCALE_MAX):
        checker.add(f"rod.length: must be between {SCALE_MIN:g} and {SCALE_MAX:g} "
                    f"(energies scale with powers of the edge length), got {show(length)}")
        length = None
    elif length is not None and edges is not None and length / edges < SCALE_MIN:
        checker.add(f"rod.length / rod.edges = {num(length / edges)} is below {SCALE_MIN:g}: "
                    "the edges would be too short to compute with (fewer edges, or rescale)")
        length = None
    radius = scaled(checker, "rod.radius",
                     checker.real(rod, "rod", "radius", default("rod.radius"), positive=True))
    closed = checker.boolean(rod, "rod", "closed", default("rod.closed"))
    twist = checker.real(rod, "rod", "twist", default("rod.twist"))
    if "twist" in rod and closed is False:
        checker.add(f"rod.twist = {show(rod['twist'])} needs rod.closed = true (an open rod is "
                    "twisted through its ends: boundary.*_rotation)")
    if twist is not None and abs(twist) > 1e6:
        checker.add(f"rod.twist: at most 1e6 turns in magnitude, got {show(twist)}")
        twist = None
    out.update(length=length, edges=edges, radius=radius, closed=bool(closed),
               twist=0.0 if twist is None else twist)
    out["raw"].update(length=length, edges=edges)
    material = material_stiffness(rod, checker, radius)
    if material is not None:  # None: a bad material, reported (no "missing rod.bending" too)
        rod = material
        bending_tables(rod, checker, length, edges, has_lancret, out)
        for key in ("twisting", "stretching"):
            arr, fn, raw = checker.stiffness(rod, key, length, edges, key != "stretching")
            out[key] = arr
            out["raw"][key] = raw
            out[f"{key}_fn"] = fn
    if has_lancret:
        for key in ("shape", "rest"):
            if key in rod:
                checker.add(
                    f"rod.{key} conflicts with [lancret] (the Lancret helix sets the "
                    f"initial and rest shapes): remove one of them"
                )
    _shape(rod, checker, edges, out, bool(closed))
    out["rest"] = checker.choice(rod, "rod", "rest", default("rod.rest"), ("straight", "initial"))
    _director(rod, checker, has_lancret, out)
    shape = out["shape"]
    if out["rest"] == "initial" and shape is not None and length is not None:
        ring = np.vstack([shape, shape[:1]]) if closed else shape
        polyline = float(np.sum(np.linalg.norm(np.diff(ring, axis=0), axis=1)))
        if abs(polyline - length) > 1e-6 * length:
            checker.add(
                f"rod.length = {num(length)} differs from the length {num(polyline)} of "
                "rod.shape, which is the rest shape (rod.rest = 'initial')"
            )
    anisotropic = out["raw"]["bending1"] is not None or out["raw"]["bending2"] is not None
    if (out["stretching"] is None and out["bending"] is not None and radius is not None
            and out["raw"]["stretching"] is None
            and (out["bending2"] is not None or not anisotropic)):
        with np.errstate(all="ignore"):
            # docs/physics.md §3: EA = 4B/r², 4 √(B1 B2)/r² for an anisotropic section
            b = (out["bending"] if out["bending2"] is None
                 else np.sqrt(out["bending"] * out["bending2"]))
            ea = 4.0 * b / radius**2
        if np.all(np.isfinite(ea)) and np.max(ea) <= STIFFNESS_MAX:
            out["stretching"] = ea
        else:
            checker.add(f"rod.radius = {show(radius)} makes the default EA = 4 B / radius² "
                        f"exceed {STIFFNESS_MAX:g}: give rod.stretching, or a larger radius")
    for key in ("bending", "bending2", "twisting", "stretching"):
        arr = out[key]
        if arr is not None and np.max(arr) > STIFFNESS_MAX:
            name = "bending1" if key == "bending" and anisotropic else key
            checker.add(f"rod.{name}: at most {STIFFNESS_MAX:g}, got {num(np.max(arr))}")
            out[key] = None
    return out


def _director(rod: Mapping, checker: Checker, has_lancret: bool, out: dict[str, Any]) -> None:
    """``rod.director``: a finite 3-vector normal to the first edge (+z for a straight
    start, the first edge of rod.shape)."""
    if "director" not in rod:
        return
    if has_lancret:
        checker.add("rod.director conflicts with [lancret] (the Lancret closed form sets the "
                    "material frame): remove it")
        return
    vec = checker.vector(rod, "rod", "director", default("rod.director"))
    if vec is None:
        return
    d = np.array(vec)
    shape = out["shape"]
    t = np.array([0.0, 0.0, 1.0]) if shape is None else np.diff(shape[:2], axis=0)[0]
    t = t / np.linalg.norm(t)
    where = "+z, the straight rod" if shape is None else "the first edge of rod.shape"
    if not np.linalg.norm(d - (d @ t) * t) > 1e-9 * max(np.linalg.norm(d), 1e-300):
        checker.add(f"rod.director: must not be parallel to the rod ({where}), got "
                    f"{show(list(vec))}")
        return
    out["director"] = vec


def _shape(rod: Mapping, checker: Checker, edges: int | None, out: dict[str, Any],
           closed: bool = False) -> None:
    """``rod.shape``: "straight" or a file of (edges + 1, 3) node coordinates ((edges, 3), the
    nodes of a closed polygon without repeating the first, for a closed rod)."""
    value = rod.get("shape", default("rod.shape"))
    if isinstance(value, str) and value == "straight":
        return
    if not (isinstance(value, str) and value.strip().lower().endswith(ARRAY_SUFFIXES)):
        checker.add('rod.shape: expected "straight" or the path of a .npy/.csv file, '
                    f"got {show(value)}")
        return
    shown = value.strip()
    path = checker.path("rod", "shape", shown)
    arr = checker.read_array("rod.shape", shown, path)
    if arr is None:
        return
    if arr.ndim != 2 or arr.shape[1] != 3:
        checker.add(f"rod.shape: '{shown}' must hold an (edges + 1, 3) array of node "
                    f"coordinates, got shape {arr.shape}")
    elif edges is not None and arr.shape[0] != edges + (0 if closed else 1):
        want = f"edges = {edges} (a closed rod)" if closed else f"edges + 1 = {edges + 1}"
        checker.add(f"rod.shape: '{shown}' holds {arr.shape[0]} nodes, expected {want}")
    elif not np.all(np.isfinite(arr)):
        checker.add(f"rod.shape: '{shown}' holds non-finite values")
    else:
        ring = np.vstack([arr, arr[:1]]) if closed else arr
        seg = np.linalg.norm(np.diff(ring, axis=0), axis=1)
        if np.any(seg == 0):
            i = int(np.flatnonzero(seg == 0)[0])
            checker.add(f"rod.shape: nodes {i} and {(i + 1) % ring.shape[0] if closed else i + 1}"
                        f" of '{shown}' coincide")
        else:
            out["shape"] = arr
            out["raw"]["shape"] = str(path)


def _refuse_for_closed(data: Mapping[str, Any], checker: Checker, has_lancret: bool,
                       spec: Mapping[str, Any]) -> None:
    """A closed rod has no ends: [lancret] and every boundary key are refused; so are, for
    now, [load] (a free ring under a net load has no equilibrium) and rod.director (the
    ring's start frame has d1 along the plane normal). An anisotropic ring
    (rod.bending1/bending2) starts from the regular polygon (no rod.shape) with a link of
    whole or half turns: its material frame closes up to the section's half-turn symmetry
    only (docs/physics.md §9, "Anisotropic rings")."""
    if has_lancret:
        checker.add("[lancret] conflicts with rod.closed = true (the Lancret closed form is an "
                    "open helix clamped at its ends): remove one of them")
    bnd = table(data, "boundary") or {}
    for key in bnd:
        checker.add(f"boundary.{key} = {show(bnd[key])}: a closed rod (rod.closed = true) has "
                    "no ends: remove [boundary]")
    if "load" in data:
        checker.add("[load] conflicts with rod.closed = true (a free ring under a distributed "
                    "load is not supported): remove one of them")
    rod = table(data, "rod") or {}
    if "director" in rod:
        checker.add(f"rod.director = {show(rod['director'])} conflicts with rod.closed = true "
                    "(a ring's start frame has d1 along the normal of the start's plane)")
    if "bending1" in rod or "bending2" in rod:
        if spec.get("shape") is not None:  # a file of nodes ("straight": the polygon)
            checker.add(f"rod.shape = {show(rod['shape'])} conflicts with rod.bending1/bending2 "
                        "on a closed rod (an anisotropic ring starts from the regular polygon)")
        twist = spec.get("twist")
        if twist is not None and abs(2.0 * twist - round(2.0 * twist)) > 1e-12:
            checker.add(f"rod.twist = {show(twist)}: an anisotropic ring (rod.bending1/"
                        "bending2) closes its material frame only up to a half turn, so its "
                        "link must be a multiple of 0.5 turns (nearest "
                        f"{num(round(2.0 * twist) / 2.0)})")


def _lancret(data: Mapping[str, Any], checker: Checker, rod: dict[str, Any]
             ) -> LancretSpec | None:
    lt = table(data, "lancret")
    if lt is None:
        return None
    M3 = checker.real(lt, "lancret", "M3", nonzero=True)
    kappa0 = checker.real(lt, "lancret", "kappa0", nonnegative=True)
    K0 = checker.real(lt, "lancret", "K0", default("lancret.K0"), nonnegative=True)
    length, edges = rod["length"], rod["edges"]
    bending, twisting = rod["bending"], rod["twisting"]
    B0 = None
    if length is not None and edges is not None:
        nodes = np.linspace(0.0, length, edges + 1)
        for key, fn, arr in (("bending", rod["bending_fn"], bending),
                             ("twisting", rod["twisting_fn"], twisting)):
            if fn is None or arr is None:
                continue  # no closed-form profile, or already reported
            try:
                vals = fn(nodes)
            except ExpressionError as exc:
                checker.add(f"{exc} (the closed form samples the nodes)")
                continue
            bad = np.flatnonzero(~(vals > 0))
            if bad.size:
                i = int(bad[0])
                checker.add(
                    f"rod.{key} must be positive everywhere, got {num(vals[i])} at "
                    f"s={num(nodes[i])} (node {i}, the closed form samples the nodes)"
                )
            elif key == "bending":
                B0 = float(vals[0])
        if rod["bending_fn"] is None and bending is not None:
            B0 = float(bending[0])
    if None not in (K0, kappa0, B0) and K0 > 0:
        bound = kappa0 * B0
        if K0 > bound * (1 + 1e-12):
            checker.add(f"lancret.K0: must be <= kappa0*B(0) = {num(bound)}, got {show(K0)}")
        elif bending is not None and twisting is not None:
            ratio = twisting / bending
            if np.ptp(ratio) > 1e-9 * abs(ratio[0]):
                checker.add(
                    "lancret.K0: intrinsic curvature needs C/B constant along the rod, but "
                    f"rod.twisting/rod.bending varies from {num(ratio.min())} to "
                    f"{num(ratio.max())}"
                )
    if None in (M3, kappa0, K0):
        return None
    return LancretSpec(M3=M3, kappa0=kappa0, K0=K0)


def _boundary(data: Mapping[str, Any], checker: Checker, has_lancret: bool,
              edges: int | None) -> BoundarySpec | None:
    bnd = table(data, "boundary") or {}
    default_end = "clamp" if has_lancret else "free"
    kinds = {side: checker.choice(bnd, "boundary", side, default_end, BOUNDARY_KINDS)
             for side in ("start", "end")}
    values: dict[str, Any] = dict(kinds)
    for side, kind in kinds.items():
        rot = checker.real(bnd, "boundary", f"{side}_rotation",
                           default(f"boundary.{side}_rotation"))
        if rot is not None and rot != 0.0 and kind is not None and kind != "clamp":
            checker.add(
                f"boundary.{side}_rotation: a prescribed rotation needs a clamped {side}, but "
                f"boundary.{side} = '{kind}'"
            )
        values[f"{side}_rotation"] = rot
        for what in ("force", "couple"):
            vec = checker.vector(bnd, "boundary", f"{side}_{what}")
            if vec is not None and any(vec) and kind == "clamp":
                checker.add(
                    f"boundary.{side}_{what}: a {what} on a clamped {side} conflicts with the "
                    f"clamp (the support would take it up): set boundary.{side} to "
                    f"{'free' if what == 'force' else 'free or pin'}, or remove it"
                )
            values[f"{side}_{what}"] = vec
        for what in ("displacement", "turn"):
            vec = checker.vector(bnd, "boundary", f"{side}_{what}")
            if vec is not None and any(vec) and kind is not None and kind != "clamp":
                checker.add(f"boundary.{side}_{what}: a prescribed {what} needs a clamped "
                            f"{side}, but boundary.{side} = '{kind}'")
            values[f"{side}_{what}"] = vec
    if kinds["start"] == "clamp" and kinds["end"] == "clamp" and edges is not None and edges < 4:
        checker.add(f"rod.edges: at least 4 edges are needed with both ends clamped, got {edges}")
    if any(v is None for v in values.values()):
        return None
    return BoundarySpec(**values)


def _load(data: Mapping[str, Any], checker: Checker, length: float | None, edges: int | None,
          boundary: BoundarySpec | None) -> LoadSpec | None:
    """[load]: ``per_length``, checked finite at the nodes where it will be evaluated (the
    rest arclengths of the rod as placed for its ends, docs/physics.md §4)."""
    lt = table(data, "load")
    if lt is None:
        return None
    comps = checker.vector_profile(lt, "load", "per_length", length)
    if comps is None or length is None or edges is None or boundary is None:
        return None
    c = (boundary.start == "clamp") + (boundary.end == "clamp")
    h = length / (edges - 0.5 * c)
    s = (-0.5 * h if boundary.start == "clamp" else 0.0) + h * np.arange(edges + 1)
    s = s[(s >= -1e-12 * length) & (s <= length * (1 + 1e-12))]  # not the outer clamp node
    for fn in comps:
        if isinstance(fn, float):
            continue
        try:
            fn(s)
        except ExpressionError as exc:
            checker.add(str(exc))
            return None
    if all(isinstance(fn, float) and fn == 0.0 for fn in comps):
        return None
    return LoadSpec(per_length=comps)


def _start(data: Mapping[str, Any], checker: Checker) -> StartSpec | None:
    st = table(data, "start") or {}
    perturbation = checker.real(st, "start", "perturbation", default("start.perturbation"),
                                nonnegative=True)
    seed = checker.integer(st, "start", "seed", default("start.seed"), minimum=0)
    state_value = checker.string(st, "start", "state", None)
    state = None
    if state_value is not None:
        state = checker.path("start", "state", state_value)
        if not state.is_file():
            checker.add(f"start.state: cannot read '{state_value}' ({state}): file not found")
    return StartSpec(perturbation=perturbation, seed=seed, state=state)


def _solver(data: Mapping[str, Any], checker: Checker) -> SolverSpec:
    sv = table(data, "solver") or {}

    def real(key: str, **kw):
        return checker.real(sv, "solver", key, default(f"solver.{key}"), **kw)

    def integer(key: str, minimum: int):
        return checker.integer(sv, "solver", key, default(f"solver.{key}"), minimum=minimum)

    return SolverSpec(
        method=checker.choice(sv, "solver", "method", default("solver.method"), SOLVER_METHODS),
        tol=real("tol", positive=True) if sv.get("tol") is not None else None,
        rtol=real("rtol", positive=True), stall_iter=integer("stall_iter", 1),
        max_iter=integer("max_iter", 1) if sv.get("max_iter") is not None else None,
        dt=scaled(checker, "solver.dt", real("dt", positive=True)),
        damping=real("damping", nonnegative=True),
        density=real("density", positive=True), frame_every=integer("frame_every", 0),
    )


def _contact(data: Mapping[str, Any], checker: Checker,
             rod_radius: float | None) -> ContactSpec | None:
    """[contact]: a (default rod.radius), ĝ (default DEFAULT_WIDTH · a), κ (None: default)."""
    ct = table(data, "contact") or {}
    radius = checker.real(ct, "contact", "radius", rod_radius, positive=True)
    radius = scaled(checker, "contact.radius", radius)
    width = None
    if "width" in ct or radius is not None:  # every problem reported, not the first only
        width = checker.real(ct, "contact", "width",
                             None if radius is None else DEFAULT_WIDTH * radius, positive=True)
        width = scaled(checker, "contact.width", width)
    stiffness = None
    if ct.get("stiffness") is not None:
        stiffness = checker.real(ct, "contact", "stiffness", None, positive=True)
        if stiffness is not None and stiffness > STIFFNESS_MAX:
            checker.add(f"contact.stiffness: must be at most {STIFFNESS_MAX:g}, got "
                        f"{show(stiffness)}")
    if radius is None or width is None:
        return None
    return ContactSpec(radius=radius, width=width, stiffness=stiffness)


def _output(data: Mapping[str, Any], checker: Checker, name: str,
            radius: float | None) -> OutputSpec:
    out_t = table(data, "output") or {}
    out_dir = checker.string(out_t, "output", "dir", f"results/{name}")
    tube = None  # with an invalid rod.radius (reported) there is no default to take
    if "tube_radius" in out_t or radius is not None:
        tube = checker.real(out_t, "output", "tube_radius", radius, positive=True)
    return OutputSpec(dir=Path(out_dir if out_dir is not None else f"results/{name}"),
                      tube_radius=tube)
