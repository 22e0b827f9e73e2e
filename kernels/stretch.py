"""Stretching energy of one edge: ``E = EA/2 (|e|/|ē| − 1)² |ē|`` (docs/physics.md §3)."""

from __future__ import annotations

import numpy as np

from .jit import jit


@jit
def stretch_energy_local(e, rest_len, EA):
    """Energy of one edge; e: edge vector (3,), rest_len = |ē|, EA: stretching stiffness."""
    n = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    eps = n / rest_len - 1.0
    return 0.5 * EA * eps * eps * rest_len


@jit
def stretch_grad_hess_local(e, rest_len, EA, grad, hess, want_hess):
    """Energy, gradient (3,) and Hessian (3, 3) with respect to the edge vector e.

    ∇E = EA (|e|/|ē| − 1) t;  ∇²E = (EA/|ē|) t tᵀ + EA (|e|/|ē| − 1)(I − t tᵀ)/|e|.
    """
    n = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    eps = n / rest_len - 1.0
    for k in range(3):
        grad[k] = EA * eps * e[k] / n
    if want_hess:
        a = EA / rest_len
        b = EA * eps / n
        for k in range(3):
            for m in range(3):
                tt = e[k] * e[m] / (n * n)
                hess[k, m] = a * tt + b * ((1.0 if k == m else 0.0) - tt)
    return 0.5 * EA * eps * eps * rest_len
