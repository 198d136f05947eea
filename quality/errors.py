"""The quality stage's one error type (inherits ``ValueError`` so plain callers still catch it)."""

from ofs_mission.errors import OfsError


class QualityError(OfsError, ValueError):
    """Inputs the quality model cannot use: malformed regions files, mismatched arrays, empty clouds."""
