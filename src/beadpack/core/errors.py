"""Exceptions and input validation shared by every module."""

from __future__ import annotations


class BeadpackError(Exception):
    """Base class of every error beadpack raises on purpose."""


class ParameterError(BeadpackError, ValueError):
    """A parameter is outside its allowed range.  The message names it."""


class StateFileError(BeadpackError):
    """A state file is corrupt, foreign, or of an unsupported version."""


class NumericalBlowUp(BeadpackError, FloatingPointError):
    """The dynamics produced NaN or an absurd overlap; carries a diagnostic."""


class NotEquilibrated(BeadpackError):
    """A state does not meet the equilibrium criteria where it must."""


class SingularBackbone(BeadpackError):
    """The stiffness matrix has a mechanism that is not a known floppy mode."""
