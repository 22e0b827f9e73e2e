"""Edge–edge passages on a straight path between two states (derod/solvers/passage.py).

For a pair of edges A = a₀a₁, B = b₀b₁ whose nodes move linearly in t ∈ [0, 1], the cubic
f(t) = (d_A × d_B)·(a₀ − b₀) vanishes where they are coplanar; a passage is a sign change of
f at which the two segments meet.
"""

from __future__ import annotations

import numpy as np

from .jit import jit

# inverse Vandermonde matrix of the samples t = 0, 1/3, 2/3, 1: coefficients c0..c3 of f
_T = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
VANDER_INV = np.linalg.inv(np.vander(_T, 4, increasing=True))


@jit
def _pair_f(x0, x1, i, j, t):
    """f(t) for edges i and j (nodes i, i+1 and j, j+1)."""
    a0 = x0[i] + t * (x1[i] - x0[i])
    a1 = x0[i + 1] + t * (x1[i + 1] - x0[i + 1])
    b0 = x0[j] + t * (x1[j] - x0[j])
    b1 = x0[j + 1] + t * (x1[j + 1] - x0[j + 1])
    da = a1 - a0
    db = b1 - b0
    w = a0 - b0
    cx = da[1] * db[2] - da[2] * db[1]
    cy = da[2] * db[0] - da[0] * db[2]
    cz = da[0] * db[1] - da[1] * db[0]
    return cx * w[0] + cy * w[1] + cz * w[2]


@jit
def _segment_distance(p1, q1, p2, q2):
    """Distance between the segments [p1, q1] and [p2, q2] (Ericson, Real-Time Collision
    Detection, §5.1.9)."""
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = d1 @ d1
    e = d2 @ d2
    f = d2 @ r
    tiny = 1e-300
    if a <= tiny and e <= tiny:
        return np.sqrt(r @ r)
    if a <= tiny:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1 @ r
        if e <= tiny:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = d1 @ d2
            den = a * e - b * b
            s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > 1e-14 * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    diff = p1 + s * d1 - (p2 + t * d2)
    return np.sqrt(diff @ diff)


@jit
def edge_passages(x0, x1, pi, pj, vinv, bisections, meet_tol, t_out, sign_out, meets_out):
    """For each candidate pair (pi[k], pj[k]): the number of passages in meets_out[k] (up to
    three: f is a cubic), the sum of the signs of their writhe jumps in sign_out[k] and the
    first passage time in t_out[k] (nan: none). Returns the number of passages."""
    count = 0
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        sign_out[k] = 0
        meets_out[k] = 0
        t_out[k] = np.nan
        fs = np.empty(4)
        for m in range(4):
            fs[m] = _pair_f(x0, x1, i, j, m / 3.0)
        c = vinv @ fs
        # monotone pieces of f: between the real roots of f' = 3c3 t² + 2c2 t + c1 in (0, 1)
        a, b, cc = 3.0 * c[3], 2.0 * c[2], c[1]
        brk = np.array([0.0, 0.0, 1.0, 1.0])
        disc = b * b - 4.0 * a * cc
        if a != 0.0 and disc >= 0.0:
            sq = np.sqrt(disc)
            brk[1] = min(max((-b - sq) / (2.0 * a), 0.0), 1.0)
            brk[2] = min(max((-b + sq) / (2.0 * a), 0.0), 1.0)
        elif a == 0.0 and b != 0.0:
            brk[1] = min(max(-cc / b, 0.0), 1.0)
        brk.sort()
        for piece in range(3):
            lo = brk[piece]
            hi = brk[piece + 1]
            if not hi > lo:
                continue
            flo = _pair_f(x0, x1, i, j, lo)
            fhi = _pair_f(x0, x1, i, j, hi)
            # a strict sign change (a root at the left end of a later piece counted once)
            if not ((flo < 0.0 and fhi >= 0.0) or (flo > 0.0 and fhi <= 0.0)):
                continue
            s0 = -1 if flo > 0.0 else 1
            for _ in range(bisections):
                mid = 0.5 * (lo + hi)
                fm = _pair_f(x0, x1, i, j, mid)
                if (fm > 0.0) == (flo > 0.0) and fm != 0.0:
                    lo = mid
                    flo = fm
                else:
                    hi = mid
            t = 0.5 * (lo + hi)
            a0 = x0[i] + t * (x1[i] - x0[i])
            a1 = x0[i + 1] + t * (x1[i + 1] - x0[i + 1])
            b0 = x0[j] + t * (x1[j] - x0[j])
            b1 = x0[j + 1] + t * (x1[j + 1] - x0[j + 1])
            la = np.sqrt((a1 - a0) @ (a1 - a0))
            lb = np.sqrt((b1 - b0) @ (b1 - b0))
            if _segment_distance(a0, a1, b0, b1) <= meet_tol * min(la, lb):
                if meets_out[k] == 0:
                    t_out[k] = t
                sign_out[k] += s0
                meets_out[k] += 1
                count += 1
    return count
