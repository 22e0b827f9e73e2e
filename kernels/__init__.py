"""Numba kernels of derod (installed as ``derod.kernels``).

One file per energy term (``stretch``, ``bend_twist``), the frame algebra (``frames``), and the
global O(N) assembly (``assemble``). The unknown layout is documented in :mod:`.layout`.
"""
