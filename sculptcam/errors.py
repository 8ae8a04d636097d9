"""One error root for everything sculptcam reports to a user.

`InputError` (exit code 2) is bad input: a job, surface, mesh, machine file or
command line that is malformed. `UnsafeError` (exit code 3) is a valid job that
cannot be machined safely: inaccessible points, a gouge, a collision, an axis
limit. `ArgumentError` (exit code 1) is a library function called with arguments
it cannot take: arrays of the wrong shape, a policy name it does not know; it is
also a `ValueError`, as numpy's and scipy's are. The CLI prints ``str(error)`` as
one line and exits with ``error.exit_code``.
"""

from __future__ import annotations


class SculptcamError(Exception):
    """Root of all errors sculptcam reports to its user."""

    exit_code = 1


class InputError(SculptcamError):
    """Malformed input. ``str()`` is ``"<file>: <field>: <problem>"``.

    Parameters
    ----------
    problem : str
        What is wrong, with what was got and what was expected.
    file : str or path-like, optional
        The file the problem is in.
    field : str, optional
        The dotted field inside that file (``cutter.corner_radius``).
    """

    exit_code = 2

    def __init__(self, problem: str, file=None, field: str | None = None):
        self.problem = problem
        self.file = None if file is None else str(file)
        self.field = field
        super().__init__(self._format())

    def _format(self) -> str:
        parts = [p for p in (self.file, self.field) if p]
        return ": ".join([*parts, self.problem])


class UnsafeError(SculptcamError):
    """A valid job that cannot be machined safely; the message names where."""

    exit_code = 3


class ArgumentError(SculptcamError, ValueError):
    """A library function called with arguments it cannot take (shapes, options)."""


class StaleArtifactError(InputError):
    """An artifact file does not belong to the current job inputs."""
