"""Exceptions raised by uavcert.

Every error a user can cause derives from :class:`UavcertError`. Scenario problems
carry the file, the field and the reason, and print as one line, for example
``forest3.toml: obstacles[2].vertices: polygon is clockwise``.
"""

from __future__ import annotations

__all__ = ["UavcertError", "ScenarioError", "SolverError", "CertificateError", "UsageError"]


class UavcertError(Exception):
    """Base class of every error uavcert raises on purpose."""


class ScenarioError(UavcertError, ValueError):
    """A scenario (file or dictionary) is malformed.

    Parameters
    ----------
    path
        The file name (or ``"<scenario>"`` for an in-memory dictionary).
    field
        Dotted path of the offending field, e.g. ``"obstacles[2].vertices"``.
    reason
        What is wrong, in a few words.

    Examples
    --------
    >>> str(ScenarioError("f.toml", "sensor.rays", "must be >= 1, got 0"))
    'f.toml: sensor.rays: must be >= 1, got 0'
    """

    def __init__(self, path: str, field: str, reason: str) -> None:
        self.path = path
        self.field = field
        self.reason = reason
        super().__init__(f"{path}: {field}: {reason}" if field else f"{path}: {reason}")

    def __reduce__(self) -> tuple:
        """Pickle by the three fields (an error raised in a worker process reaches the parent whole)."""
        return (type(self), (self.path, self.field, self.reason))


class SolverError(UavcertError, RuntimeError):
    """An optimisation back end is missing, unusable or failed unexpectedly."""


class CertificateError(UavcertError, ValueError):
    """A certificate file is malformed (not a failed check: a file that cannot be read).

    Examples
    --------
    >>> str(CertificateError("cert.json", "barriers[0].monomials", "ragged"))
    'cert.json: barriers[0].monomials: ragged'
    """

    def __init__(self, path: str, field: str, reason: str) -> None:
        self.path = path
        self.field = field
        self.reason = reason
        super().__init__(f"{path}: {field}: {reason}" if field else f"{path}: {reason}")

    def __reduce__(self) -> tuple:
        """Pickle by the three fields (an error raised in a worker process reaches the parent whole)."""
        return (type(self), (self.path, self.field, self.reason))


class UsageError(UavcertError, ValueError):
    """A command-line argument that cannot work (an ``--out`` that is a file, a solver that is missing).

    Found before any work starts; ``uavcert`` prints it as one line and exits with code 2.

    Examples
    --------
    >>> str(UsageError("--out", "/etc/passwd", "exists and is not a folder"))
    '--out /etc/passwd: exists and is not a folder'
    """

    def __init__(self, option: str, value: str, reason: str) -> None:
        self.option = option
        self.value = value
        self.reason = reason
        super().__init__(f"{option} {value}: {reason}")

    def __reduce__(self) -> tuple:
        """Pickle by the three fields (as :class:`ScenarioError`)."""
        return (type(self), (self.option, self.value, self.reason))
