"""Independent continuum references for the tests (numpy/scipy only; never imports derod).

- :mod:`continuum.helix`: the exact Lancret helix (arclength-dependent B, C; helical intrinsic
  curvature K0) and its centerline/material frame by Frenet–Serret integration.
- :mod:`continuum.jacobi`: the linearised Kirchhoff (Jacobi) equations about it with both ends
  clamped, and its conjugate points (critical lengths) by shooting.

The derivation is in ``tests/continuum/README.md``.
"""
