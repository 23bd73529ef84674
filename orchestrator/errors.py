"""Errors a user can act on. The CLI prints them as one line and exits non-zero; anything else is a bug."""

from __future__ import annotations


class SoftGraspError(Exception):
    """Base class of the errors reported to users without a traceback."""


class InputError(SoftGraspError, ValueError):
    """Bad user input: names where (file, field) and what is wrong."""

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        where = ": ".join(p for p in (source, field) if p)
        super().__init__(f"{where}: {message}" if where else message)


class FMUError(SoftGraspError):
    """A missing or invalid FMU, an unknown variable, or a failed simulation step."""


class BuildError(SoftGraspError):
    """The Modelica compiler or the C compiler failed."""
