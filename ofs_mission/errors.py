"""The one exception hierarchy of OpenFlyScan.

Every user-facing failure is an ``OfsError``; each subclass also inherits the matching builtin so
callers that only know Python's exceptions still catch it. The CLI turns an ``OfsError`` into one
line on stderr and exit code 2. This module imports nothing, so every layer may use it.
"""


class OfsError(Exception):
    """Root of all OpenFlyScan errors; the message is meant for the operator."""

    exit_code = 2


class InvalidAreaError(OfsError, ValueError):
    """The survey area GeoJSON is unusable (invalid ring, swapped coordinates, too large, ...)."""


class CameraError(OfsError, ValueError):
    """A camera profile is unknown, incomplete or physically impossible."""


class GeometryError(OfsError, ValueError):
    """A requested view geometry cannot work (e.g. a gimbal pitch that shows the horizon)."""


class PlanningError(OfsError, ValueError):
    """Settings that cannot produce a flyable mission."""


class MissionFormatError(OfsError, ValueError):
    """A mission file does not match the ``ofs.mission/1`` schema."""


class LinkError(OfsError, ConnectionError):
    """A vehicle link failed: no answer, refused upload, or a read-back that does not match."""
