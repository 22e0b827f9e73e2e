"""Numba kernels of derod (installed as ``derod.kernels``).

One file per energy term (``stretch``, ``bend_twist``; its per-edge terms in ``edge_terms``), the
frame algebra and discrete geometry
(``frames``: transport, curvature binormal, material frame, reference twist), the strains of a
configuration (``strains``), 3-vector helpers (``linalg3``), the global O(N) assembly
(``assemble``) and the banded inertia count (``ldlt``). The unknown layout is owned by
:mod:`.layout`; :mod:`.jit` holds the decorator and the stale-cache guard.
"""
