"""Writhe, twist and link of a closed rod (docs/physics.md §9): the functions live in
:mod:`derod.model.writhe` (the solvers check a ring's link during a solve); this is their
analysis-layer name."""

from __future__ import annotations

from derod.model.writhe import closed_far, held_link, total_twist, writhe, writhe_of_polygon

__all__ = ["closed_far", "held_link", "total_twist", "writhe", "writhe_of_polygon"]
