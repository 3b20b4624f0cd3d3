"""Exceptions of the synthesis package."""

from __future__ import annotations

from retherm.band import UncertaintySetError

__all__ = ["SynthesisError", "UncertaintySetError", "UnstableLoopError"]


class SynthesisError(RuntimeError):
    """A synthesis step could not produce a usable result."""


class UnstableLoopError(SynthesisError):
    """A closed loop that must be stable is not (its H-infinity norm is undefined)."""
