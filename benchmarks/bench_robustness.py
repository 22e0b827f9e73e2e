"""Robustness of ``relax``: every packaged scene × N × seed × perturbation.

For each scene and N, the reference is the relax from the *unperturbed* start (the closed-form
helix, or the scene's straight rod). Every perturbed start (``start.seed`` k, ``start.
perturbation`` p) is then relaxed with the scene's solver defaults (``tol`` unset: the relative
default). A run counts as

* ``converged``: status SUCCESS (the round-off-limited stop included);
* ``to_start_equilibrium``: converged and its centerline within the O(h²) band of the
  reference: max |x − x_ref| / ℓ ≤ band, with ℓ the scene's length scale (r0, or L) and
  band = max((h/ℓ)², centerline error of the reference against the closed form).

Loaded saddles (``--scenes`` names ``helix_wrench``, ``column_past_euler``,
``twisted_past_threshold``): a clamped–free circular helix (κ = 1, τ = 0.5, B = 1, C = 1.25,
L = 2, material frame = Frenet frame, so twist density τ) held at its free end by the
Kirchhoff wrench of the closed form, F = ω(Cτ − Bτ) â and M = Bκ b + Cτ t at s = L (ω² =
κ² + τ², â the axis), an equilibrium of Morse index 1 (:func:`helix_wrench`); a clamped–free
column under 1.5 × its Euler load π²B/(4L²); and the straight rod of ``twisted_straight``
(L = 10) with uniform C = B twisted to M3 L/B = 10 > 8.9868, its start clamped and its end a
sliding clamp along z under no axial force: the Greenhill setting of the clamped–clamped
threshold 8.9868. Both straight rods are saddles of Morse index 2 (the two bending planes).
Their perturbations are 0.1 %, 1 % and 5 % (of r = κ/ω² for the helix, of L for the others);
a run counts as ``saddle`` if it is ``to_start_equilibrium`` and its Morse index is the
reference's, not another equilibrium's.

Also measured, and reported apart (``fixed_end_twist=P/Q``, not in ``loaded_saddles``):
``twisted_fixed_ends``, the same rod with both ends clamped at a fixed distance. Its linear
threshold is the same 8.9868, but an inextensible rod held at distance L from end to end can
only be straight: its buckled neighbours exist by the rod's extensibility alone, a
post-buckling amplitude set by EA, 0.3 % of L at M3 L/B = 10 (benchmarks/README.md). A 1 %
or 5 % start (which a rod held at both ends cannot take on its rest lengths, so it is also
stretched) lies 3–17× farther from the saddle than they do; Newton with the exact Hessian
and the residual as merit reaches them as well (the pitchfork g(a) = −μa + ca³: Newton from
|a| ≫ a* = √(μ/c) converges to ±a*).

Usage::

    python benchmarks/bench_robustness.py            # the full matrix (~10 min)
    python benchmarks/bench_robustness.py --quick    # N = 50, 100; seeds 1, 2
    python benchmarks/bench_robustness.py --scenes fig1a,cantilever --edges 400,1000

Last line: ``robustness runs=… converged=… to_start_equilibrium=… median_iterations=…
loaded_saddles=P/Q loaded_median_iterations=… [fixed_end_twist=P/Q]`` (``median_iterations``
over the converged runs at 5 %; P of the Q loaded-saddle runs at 5 % reached the saddle).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from derod.scene import load_scene
from derod.scene.setup import setup
from derod.solvers.relax import relax

SCENES = ("fig1a", "fig1b", "fig1c", "cantilever", "intrinsic", "twisted_straight",
          "self_weight")
HELICES = ("fig1a", "fig1b", "fig1c")
EDGES = (50, 100, 200, 400, 1000, 2000, 4000)
SEEDS = (1, 2, 3, 4, 5)
LOADED = ("helix_wrench", "column_past_euler", "twisted_past_threshold")
#: measured and reported apart (module docstring)
EXTRA = ("twisted_fixed_ends",)
LOADED_PERTURBATIONS = (0.001, 0.01, 0.05)


def loaded_scene(name: str, n: int, seed: int, p: float):
    """The scene of one loaded saddle (module docstring) at N edges, start seed and amplitude."""
    from derod.scene.load import scene_from_dict

    if name == "column_past_euler":
        return scene_from_dict({
            "rod": {"length": 1.0, "edges": n, "bending": 1.0, "twisting": 1.0,
                    "radius": 0.01},
            "boundary": {"start": "clamp", "end": "free",
                         "end_force": [0.0, 0.0, -1.5 * np.pi**2 / 4]},
            "start": {"perturbation": p, "seed": seed}})
    if name in ("twisted_past_threshold", "twisted_fixed_ends"):
        return load_scene("twisted_straight", overrides={
            "rod.edges": n, "start.seed": seed, "start.perturbation": p, "lancret.M3": 1.0,
            "rod.twisting": 1.0})
    raise ValueError(f"unknown loaded saddle {name!r}")


HELIX = {"kappa": 1.0, "tau": 0.5, "B": 1.0, "C": 1.25, "L": 2.0}


def _helix_frames(s: np.ndarray):
    """Centerline, tangent, normal, binormal (each (len(s), 3)) of the circular helix HELIX at
    arclengths s: radius κ/ω², pitch τ/ω² per radian, axis +z."""
    k, t = HELIX["kappa"], HELIX["tau"]
    w = np.hypot(k, t)
    r, c, ph = k / w**2, t / w**2, w * s
    x = np.column_stack([r * np.cos(ph), r * np.sin(ph), c * ph])
    tt = np.column_stack([-r * w * np.sin(ph), r * w * np.cos(ph), np.full_like(s, c * w)])
    nn = np.column_stack([-np.cos(ph), -np.sin(ph), np.zeros_like(s)])
    return x, tt, nn, np.cross(tt, nn)


def helix_wrench(n: int):
    """(rod, boundary, closed-form nodes) of the helix saddle (module docstring) at N edges:
    the nodes on the helix at the boundary's node arclengths, the material frame the Frenet
    frame (twist density τ), the end wrench the closed form's internal force and moment at
    s = L (n' = 0, m' + t × n = 0 with m = Bκ b + Cτ t give n = ω(Cτ − Bτ) â)."""
    from derod.energy.rod_energy import couple_tangents
    from derod.model.boundary import Boundary, End
    from derod.model.rod import Rod

    k, t, B, C, L = (HELIX[key] for key in ("kappa", "tau", "B", "C", "L"))
    w = np.hypot(k, t)
    _, tL, _, bL = _helix_frames(np.array([L]))
    axis = (t * tL[0] + k * bL[0]) / w
    force = w * (C * t - B * t) * axis
    couple = B * k * bL[0] + C * t * tL[0]
    bnd = Boundary(End("clamp"), End("free", force=tuple(force), couple=tuple(couple)))
    s = bnd.node_arclengths(L, n)
    x = _helix_frames(s)[0]
    d1 = _helix_frames(0.5 * (s[:-1] + s[1:]))[2]
    rod = Rod.from_nodes(x, B, C, d1=d1, rest="straight")
    couple_tangents(rod, bnd)  # the couple's axis from the model, not the perturbed start
    return rod, bnd, x


class _Loaded:
    """The Setup fields bench_robustness reads, for a loaded saddle built without a scene."""

    def __init__(self, rod, start, boundary, scale, exact):
        self.rod, self.start, self.boundary = rod, start, boundary
        self.length_scale, self.exact, self.helix = scale, exact, None


def _setup(name: str, n: int, seed: int, p: float):
    if name == "helix_wrench":
        from derod.model.discretize import perturb

        rod, bnd, exact = helix_wrench(n)
        k, t = HELIX["kappa"], HELIX["tau"]
        r = k / (k * k + t * t)
        start = perturb(rod, p, seed, r, fixed=(2, 1), held=(2, 0))
        return _Loaded(rod, start, bnd, r, exact)
    if name == "twisted_past_threshold":
        from dataclasses import replace

        from derod.model.boundary import End

        # the same starts as twisted_fixed_ends (the perturbation vanishes on the last two
        # nodes, so the end edge is along z), the end a sliding clamp along z
        su = setup(_scene(name, n, seed, p))
        bnd = replace(su.boundary, end=End("slide", axis="z"))
        return _Loaded(su.rod, su.start, bnd, su.length_scale, None)
    return setup(_scene(name, n, seed, p))


def _scene(name: str, n: int, seed: int, p: float):
    if name in LOADED + EXTRA:
        return loaded_scene(name, n, seed, p)
    return load_scene(name, overrides={"rod.edges": n, "start.seed": seed,
                                       "start.perturbation": p})


def _morse(rod, boundary) -> int:
    from derod.analysis.spectrum import spectrum

    return int(spectrum(rod, boundary, k=4, vectors=False, warn=False).morse_index)


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(v) for v in text.split(",") if v)


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v)


def perturbations(scene: str, chosen: tuple[float, ...] | None) -> tuple[float, ...]:
    if chosen is not None:
        return chosen
    if scene in LOADED + EXTRA:
        return LOADED_PERTURBATIONS
    return (0.05, 0.10, 0.20) if scene in HELICES else (0.05,)


def run_case(name: str, n: int, seeds, amps, method: str, max_iter: int | None) -> list[dict]:
    """The reference and the perturbed runs of one scene at N edges (rows of the table)."""
    from derod.analysis.compare import compare

    opts = {} if max_iter is None else {"max_iter": max_iter}
    su = _setup(name, n, 0, 0.0)
    ref = relax(su.rod, su.boundary, method, **opts)
    loaded = name in LOADED + EXTRA
    ref_morse = _morse(ref.rod, su.boundary) if loaded else None
    ell = su.length_scale
    h = float(np.mean(su.rod.rest_lengths))
    cf = 0.0
    if su.helix is not None:
        cf = float(compare(ref.rod, su.helix, su.boundary).errors["centerline"])
    elif getattr(su, "exact", None) is not None:
        cf = float(np.max(np.linalg.norm(ref.rod.nodes - su.exact, axis=1)) / ell)
    band = max((h / ell) ** 2, cf)
    rows = []
    for p in amps:
        for k in seeds:
            s = _setup(name, n, k, p)
            res = relax(s.start, s.boundary, method, **opts)
            err = float(np.max(np.linalg.norm(res.rod.nodes - ref.rod.nodes, axis=1)) / ell)
            morse = _morse(res.rod, s.boundary) if loaded and res.success else None
            rows.append({
                "scene": name, "edges": n, "seed": k, "perturbation": p,
                "status": res.status.name.lower(), "converged": bool(res.success),
                "limited_by": getattr(res, "limited_by", None),
                "iterations": int(res.iterations), "residual": float(res.residual),
                "floor": float(res.residual_floor), "error": err, "band": band,
                "to_start": bool(res.success and err <= band),
                "self_intersecting": getattr(res, "self_intersecting", None),
                "strategy": getattr(res, "strategy", None),
                "loaded": loaded, "morse": morse, "ref_morse": ref_morse,
                "saddle": bool(loaded and res.success and err <= band and morse == ref_morse),
                "ref_status": ref.status.name.lower(), "ref_residual": float(ref.residual),
                "wall_s": float(res.wall_s),
            })
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 50, 100 and seeds 1, 2 only")
    ap.add_argument("--scenes", type=lambda t: tuple(t.split(",")), default=SCENES + LOADED + EXTRA)
    ap.add_argument("--edges", type=_ints, default=None, help="comma-separated N")
    ap.add_argument("--seeds", type=_ints, default=None, help="comma-separated seeds")
    ap.add_argument("--perturbations", type=_floats, default=None,
                    help="comma-separated amplitudes (default 5 %%; helices also 10 %%, 20 %%)")
    ap.add_argument("--method", default="newton")
    ap.add_argument("--max-iter", type=int, default=None)
    ap.add_argument("--jsonl", help="also write every run as one JSON line to this file")
    args = ap.parse_args(argv)
    edges = args.edges or ((50, 100) if args.quick else EDGES)
    seeds = args.seeds or ((1, 2) if args.quick else SEEDS)
    rows: list[dict] = []
    t0 = time.perf_counter()
    out = open(args.jsonl, "w", encoding="utf-8") if args.jsonl else None  # noqa: SIM115
    try:
        for name in args.scenes:
            for n in edges:
                case = run_case(name, n, seeds, perturbations(name, args.perturbations),
                                args.method, args.max_iter)
                rows += case
                for r in case:
                    if out is not None:
                        out.write(json.dumps(r) + "\n")
                        out.flush()
                bad = [r for r in case if not r["to_start"]]
                print(f"# {name:16s} N={n:5d}: {len(case) - len(bad)}/{len(case)} to the start's "
                      f"equilibrium ({time.perf_counter() - t0:.0f} s)", file=sys.stderr,
                      flush=True)
    finally:
        if out is not None:
            out.close()
    _table(rows)
    five = [r for r in rows if r["perturbation"] == 0.05 and r["converged"] and not r["loaded"]]
    med = float(np.median([r["iterations"] for r in five])) if five else float("nan")
    lfive = [r for r in rows if r["perturbation"] == 0.05 and r["scene"] in LOADED]
    lits = [r["iterations"] for r in lfive if r["saddle"]]
    lmed = float(np.median(lits)) if lits else float("nan")
    xfive = [r for r in rows if r["perturbation"] == 0.05 and r["scene"] in EXTRA]
    extra = (f" fixed_end_twist={sum(r['saddle'] for r in xfive)}/{len(xfive)}"
             if xfive else "")
    print(f"robustness runs={len(rows)} converged={sum(r['converged'] for r in rows)} "
          f"to_start_equilibrium={sum(r['to_start'] for r in rows)} median_iterations={med:g} "
          f"loaded_saddles={sum(r['saddle'] for r in lfive)}/{len(lfive)} "
          f"loaded_median_iterations={lmed:g}{extra}")
    return 0


def _table(rows: list[dict]) -> None:
    print(f"{'scene':22s} {'pert':>5s} {'runs':>5s} {'conv':>5s} {'to_start':>8s} "
          f"{'med_it':>6s} {'max_it':>6s} {'round-off':>9s} {'self-int':>8s}")
    keys = sorted({(r["scene"], r["perturbation"]) for r in rows},
                  key=lambda k: ((SCENES + LOADED + EXTRA).index(k[0])
                                 if k[0] in SCENES + LOADED + EXTRA else 99, k[1]))
    for scene, p in keys:
        sel = [r for r in rows if r["scene"] == scene and r["perturbation"] == p]
        its = [r["iterations"] for r in sel if r["converged"]]
        print(f"{scene:22s} {p:5.3f} {len(sel):5d} {sum(r['converged'] for r in sel):5d} "
              f"{sum(r['to_start'] for r in sel):8d} "
              f"{(np.median(its) if its else float('nan')):6.1f} {max(its, default=0):6d} "
              f"{sum(r['limited_by'] == 'round-off' for r in sel):9d} "
              f"{sum(bool(r['self_intersecting']) for r in sel):8d}")
    for p in sorted({r["perturbation"] for r in rows}):
        sel = [r for r in rows if r["perturbation"] == p]
        print(f"{'all':22s} {p:5.3f} {len(sel):5d} {sum(r['converged'] for r in sel):5d} "
              f"{sum(r['to_start'] for r in sel):8d}")
    bad = [r for r in rows if not r["to_start"]]
    if bad:
        print("failures (not at the start's equilibrium):")
        for r in bad:
            mi = f", Morse index {r['morse']} (saddle {r['ref_morse']})" if r["loaded"] else ""
            print(f"  {r['scene']} N={r['edges']} seed={r['seed']} p={r['perturbation']}{mi}: "
                  f"{r['status']} after {r['iterations']} it, residual {r['residual']:.2e} "
                  f"(floor {r['floor']:.1e}), error {r['error']:.2e} (band {r['band']:.1e})")


if __name__ == "__main__":
    sys.exit(main())
