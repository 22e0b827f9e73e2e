"""Exceptions and warnings raised by derod."""

from __future__ import annotations


class DerodWarning(UserWarning):
    """Warnings issued by derod (solver hints, clamped inputs, …)."""


class DerodError(ValueError):
    """Bad user input: a scene, an argument or a file. The message names what is wrong."""


class SceneError(DerodError):
    """A scene file is invalid; the message lists every problem found, one per line."""


class ExpressionError(DerodError):
    """An expression in a scene (e.g. ``bending = "1 + 0.007*s"``) is not allowed or invalid."""
