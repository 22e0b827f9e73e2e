"""Full turns of the closed-form helix (derod.model.lancret) about its axis: the unwrapped
polar angle on a fine grid and the arclength where the turn starting at s ends (what
:meth:`LancretHelix.pitch` and :meth:`LancretHelix.g_lambda` need)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from derod.model.lancret import LancretHelix

Array = NDArray[np.float64]

_TWO_PI = 2.0 * np.pi


def polar_grid(helix: LancretHelix) -> tuple[Array, Array]:
    """Fine grid and unwrapped, increasing polar angle psi = sign(alpha) atan2(y, x)."""
    if "polar" not in helix._lazy:
        n = max(20001, int(8 * helix.span / helix._max_step) + 1)
        while True:
            g = np.linspace(0.0, helix.span, n)
            x = helix._sol(g)[9:12]
            psi = np.sign(helix.alpha) * np.unwrap(np.arctan2(x[1], x[0]))
            if np.max(np.abs(np.diff(psi))) < 0.25 or n > 2**22:
                break
            n = 2 * n - 1
        helix._lazy["polar"] = (g, psi)
    return helix._lazy["polar"]


def psi_near(helix: LancretHelix, s: Array, psi_ref: Array) -> tuple[Array, Array]:
    """Polar angle at s, unwrapped to within pi of psi_ref; and d psi/ds."""
    y = helix._sol(s)
    x, t = y[9:12], y[0:3]
    sg = np.sign(helix.alpha)
    raw = sg * np.arctan2(x[1], x[0])
    psi = psi_ref + np.mod(raw - psi_ref + np.pi, _TWO_PI) - np.pi
    dpsi = sg * (x[0] * t[1] - x[1] * t[0]) / (x[0] ** 2 + x[1] ** 2)
    return psi, dpsi


def turn_end(helix: LancretHelix, s: ArrayLike) -> Array:
    """Arclength where the turn starting at s ends (projection swept 2 pi about the axis);
    NaN if that is beyond the integrated range L (1 + extend) or for the straight rod."""
    s = np.atleast_1d(helix._s(s))
    out = np.full(s.shape, np.nan)
    if helix.kappa0 == 0.0 or s.size == 0:
        return out
    g, psi_g = polar_grid(helix)
    k = np.clip(np.searchsorted(g, s, side="right") - 1, 0, g.size - 1)
    psi_s, _ = psi_near(helix, s, psi_g[k])
    target = psi_s + _TWO_PI
    if np.all(np.diff(psi_g) >= 0.0):
        j = np.searchsorted(psi_g, target, side="left")
    else:  # first grid point after s that reaches the target
        j = np.array(
            [
                kk + 1 + int(np.argmax(psi_g[kk + 1 :] >= tg))
                if np.any(psi_g[kk + 1 :] >= tg)
                else g.size
                for kk, tg in zip(k, target, strict=True)
            ]
        )
    ok = (j > 0) & (j < g.size)
    if not ok.any():
        return out
    j, tg = j[ok], target[ok]
    lo, hi = g[j - 1], g[j]
    p_lo, p_hi = psi_g[j - 1], psi_g[j]
    se = lo + (hi - lo) * np.clip((tg - p_lo) / np.maximum(p_hi - p_lo, 1e-300), 0.0, 1.0)
    for _ in range(10):  # Newton on psi(s_end) = target inside the bracket
        p, dp = psi_near(helix, se, p_lo)
        se = np.clip(se - (p - tg) / np.where(dp > 0.0, dp, np.inf), lo, hi)
    out[ok] = se
    return out
