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


class CaptureFormatError(OfsError, ValueError):
    """A capture manifest does not match the ``ofs.captures/1`` schema."""


class SceneError(OfsError, ValueError):
    """A synthetic scene directory is missing, malformed, or its options are impossible."""


class ServiceError(OfsError, RuntimeError):
    """The workstation service cannot start, or a client cannot deliver to it."""


class TargetsFormatError(OfsError, ValueError):
    """A reacquisition targets file does not match the ``ofs.targets/1`` schema."""


class ReacquisitionError(OfsError, ValueError):
    """Reacquisition inputs or limits that cannot produce a plan (no surface, impossible limits, ...)."""


class ReconstructionError(OfsError, ValueError):
    """Captures or a model that geometry/registration cannot use (no images, no metadata, bad JPEGs, ...)."""


class MissionRejectedError(LinkError):
    """The vehicle answered a mission transfer with a MAV_MISSION_RESULT error (NO_SPACE, UNSUPPORTED, ...)."""


class SitlError(OfsError, RuntimeError):
    """A simulator dry run could not run: no PX4 build, ports in use, PX4 refused or exited."""


class DryRunProblemError(OfsError, RuntimeError):
    """A dry run flew but found something the operator must fix (missed photos, overlap, battery)."""

    exit_code = 3
