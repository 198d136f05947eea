"""What a dry run flew: the flight-log rows, the photo triggers, and the CSV both engines write.

The CSV has exactly the columns ``time_s, lat_deg, lon_deg, alt_m, heading_deg, gimbal_pitch_deg,
event``; ``alt_m`` is the height above home, ``event`` is empty on plain samples and ``photo`` on
every image actually taken (the capture simulator renders those rows), ``missed_photo`` on a trigger
the camera could not serve, plus ``takeoff``, ``waypoint`` (a detour point reached), ``leg_start``,
``leg_end``, ``item_reached`` (PX4) and ``land``.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

from ofs_mission.errors import MissionFormatError

FLIGHT_LOG_COLUMNS = ("time_s", "lat_deg", "lon_deg", "alt_m", "heading_deg", "gimbal_pitch_deg", "event")
_DECIMALS = {"time_s": 3, "lat_deg": 9, "lon_deg": 9, "alt_m": 3, "heading_deg": 3, "gimbal_pitch_deg": 3}
CAMERA_TIMING_TOLERANCE_S = 1e-3  # cameras do not time shots to better than a millisecond

PHOTO = "photo"
MISSED_PHOTO = "missed_photo"


@dataclass(frozen=True, kw_only=True)
class LogRow:
    """One flight-log line: where the drone was, where it looked, and what happened."""

    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float  # above home
    heading_deg: float
    gimbal_pitch_deg: float
    event: str = ""

    def rounded(self) -> LogRow:
        """The row as the CSV stores it (fixed decimals), so read(write(rows)) == rounded rows."""
        values = {name: round(float(getattr(self, name)), d) for name, d in _DECIMALS.items()}
        return LogRow(**values, event=self.event)


@dataclass(frozen=True, kw_only=True)
class Shot:
    """A photo trigger in the local frame: taken, or missed with the reason why."""

    time_s: float
    x_m: float
    y_m: float
    alt_m: float
    heading_deg: float
    gimbal_pitch_deg: float
    leg_index: int  # mission leg index (global), -1 when it could not be assigned
    taken: bool = True
    reason: str = ""


@dataclass(kw_only=True)
class SortieFlight:
    """One flown sortie, whichever engine flew it; times are seconds from take-off."""

    sortie_index: int
    engine: str
    rows: list[LogRow]
    shots: list[Shot]
    completed: bool = True
    notes: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        """Take-off to landing (first to last row)."""
        return self.rows[-1].time_s - self.rows[0].time_s if self.rows else 0.0

    @property
    def taken(self) -> list[Shot]:
        """The photos the camera took."""
        return [s for s in self.shots if s.taken]

    @property
    def missed(self) -> list[Shot]:
        """The triggers the camera could not serve."""
        return [s for s in self.shots if not s.taken]


def apply_capture_interval(times_s: list[float], min_interval_s: float) -> list[tuple[bool, str]]:
    """Which triggers the camera serves: a trigger sooner than ``min_interval_s`` after the last photo is missed."""
    out: list[tuple[bool, str]] = []
    last: float | None = None
    for t in times_s:
        if last is not None and t - last < min_interval_s - CAMERA_TIMING_TOLERANCE_S:
            out.append((False, f"trigger {t - last:.2f} s after the previous photo; the camera needs "
                               f"{min_interval_s:.2f} s"))
            continue
        out.append((True, ""))
        last = t
    return out


def flight_log_text(rows: list[LogRow]) -> str:
    """The CSV text of ``rows`` (header first, fixed decimals)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(FLIGHT_LOG_COLUMNS)
    for row in rows:
        writer.writerow([f"{getattr(row, n):.{_DECIMALS[n]}f}" for n in FLIGHT_LOG_COLUMNS[:-1]] + [row.event])
    return buf.getvalue()


def write_flight_log(rows: list[LogRow], path: str | Path) -> None:
    """Write the flight log CSV atomically."""
    from ofs_mission.fileio import atomic_write_text

    atomic_write_text(Path(path), flight_log_text(rows))


def read_flight_log(path: str | Path) -> list[LogRow]:
    """Parse a flight log CSV; a missing column or a bad number is one readable error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionFormatError(f"{path}: no such flight log") from None
    reader = csv.DictReader(io.StringIO(text))
    if tuple(reader.fieldnames or ()) != FLIGHT_LOG_COLUMNS:
        raise MissionFormatError(f"{path}: flight log columns must be {', '.join(FLIGHT_LOG_COLUMNS)}")
    rows = []
    for line_no, rec in enumerate(reader, start=2):
        try:
            rows.append(LogRow(**{n: float(rec[n]) for n in FLIGHT_LOG_COLUMNS[:-1]}, event=rec["event"] or ""))
        except (TypeError, ValueError):
            raise MissionFormatError(f"{path}:{line_no}: not a valid flight-log row") from None
    return rows
