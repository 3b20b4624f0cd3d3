"""Exceptions of the synthesis package."""

from __future__ import annotations

__all__ = ["SynthesisError", "UncertaintySetError", "UnstableLoopError"]


class SynthesisError(RuntimeError):
    """A synthesis step could not produce a usable result."""


class UncertaintySetError(ValueError):
    """The uncertainty set (or the models file it comes from) is invalid."""


class UnstableLoopError(SynthesisError):
    """A closed loop that must be stable is not (its H-infinity norm is undefined)."""
