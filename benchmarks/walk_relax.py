"""The walk of ``derod relax``: which layers the command visits, in order, and how often it
goes back to a layer it had already left.

A *room* is a layer of the package (``derod.scene``, ``derod.model``, ``derod.energy``,
``derod.solvers``, ``derod.analysis``, ``derod.output``, …; ``derod.kernels`` counts as part
of ``derod.energy``, the layer that drives it). The command's *walk* is the sequence of rooms
entered by calls from the room above them, recorded by ``sys.setprofile`` over one in-process
``derod relax SCENE --edges N --out TMP``:

- ``top``: the rooms the CLI calls into, in order, consecutive repeats merged;
- ``nested``: the same one level down (the rooms called from the rooms the CLI called).

A *return* is a step of the walk into a room that already appears earlier in it (the
pipeline scene → model → solvers → analysis → output has none). The counts are structural (no
timing): the same tree gives the same walk. Works on any tree since the layers (run it with
``PYTHONPATH`` = the tree). Last line:
``walk scene=S edges=N top_rooms=R top_returns=K nested_returns=M``.

    python benchmarks/walk_relax.py [scene] [--edges 40]
"""

from __future__ import annotations

import argparse
import sys
import tempfile


def room(module: str | None) -> str | None:
    """The layer of a module name, or None outside derod."""
    if not module or not module.startswith("derod."):
        return None
    part = module.split(".")[1]
    return "energy" if part == "kernels" else part


def returns(walk: list[str]) -> int:
    """Steps of ``walk`` into a room seen earlier in it."""
    seen: set[str] = set()
    n = 0
    for r in walk:
        n += r in seen
        seen.add(r)
    return n


def merged(seq: list[str]) -> list[str]:
    out: list[str] = []
    for r in seq:
        if not out or out[-1] != r:
            out.append(r)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="fig1b")
    ap.add_argument("--edges", type=int, default=40)
    args = ap.parse_args()
    from derod.cli.main import main as derod_main

    top: list[str] = []
    nested: dict[str, list[str]] = {}

    def profile(frame, event, _arg):
        if event != "call":
            return
        callee = room(frame.f_globals.get("__name__"))
        caller_frame = frame.f_back
        caller = room(caller_frame.f_globals.get("__name__")) if caller_frame else None
        if callee is None or caller is None or callee == caller:
            return
        if caller == "cli":
            top.append(callee)
        else:
            nested.setdefault(caller, []).append(callee)

    with tempfile.TemporaryDirectory() as tmp:
        argv = ["relax", args.scene, "--edges", str(args.edges), "--out", tmp, "--quiet"]
        sys.setprofile(profile)
        try:
            code = derod_main(argv)
        except SystemExit as e:  # older trees exit from main
            code = e.code
        finally:
            sys.setprofile(None)
    walk = merged(top)
    nested_walks = {k: merged(v) for k, v in nested.items()}
    nested_ret = sum(returns(w) for w in nested_walks.values())
    print(f"# derod relax {args.scene} --edges {args.edges}: exit {code}")
    print("top:", " → ".join(walk))
    for k, w in sorted(nested_walks.items()):
        print(f"  from {k}: {len(w)} steps, {returns(w)} returns")
    print(f"walk scene={args.scene} edges={args.edges} top_rooms={len(walk)} "
          f"top_returns={returns(walk)} nested_returns={nested_ret}")


if __name__ == "__main__":
    main()
