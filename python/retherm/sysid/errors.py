"""Exceptions raised by :mod:`retherm.sysid`."""

from __future__ import annotations


class IdentificationError(ValueError):
    """A data set cannot be identified.

    The message names the data set (usually its file) and what is wrong with
    it, e.g. ``"site_017.csv: input power is constant (no excitation)"``.
    """


class DataFormatError(IdentificationError):
    """A data file cannot be read or has the wrong columns or values."""
