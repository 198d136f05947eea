"""One sortie → the MISSION_ITEM_INT list a PX4 or ArduPilot autopilot flies.

Frames follow MAVLink's convention that PX4 enforces (survey-planning.md, "How PX4 treats mission
items"): positional items in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (6), DO_*, camera, gimbal and RTL items in
MAV_FRAME_MISSION (2) — a DO item in frame 6 makes PX4 answer MAV_MISSION_UNSUPPORTED. Heading goes in
NAV_WAYPOINT param 4 (PX4 takes no CONDITION_YAW in missions); on PX4 an oblique looking across its strip flies
nose along the strip with the camera yawed to its look (DO_GIMBAL_MANAGER_PITCHYAW param 2, see ``flown_heading``).
Params are float32 on the wire, so they are rounded to float32 here and a read-back compares exactly.
"""

from __future__ import annotations

import math
import struct
from dataclasses import MISSING, asdict, dataclass, fields
from typing import Any

from ofs_mission.adapters.route import RoutePoint, sortie_route, transit_speed_m_s
from ofs_mission.errors import MissionFormatError
from ofs_mission.mission import Leg, Mission

# MAV_CMD / MAV_FRAME numbers (MAVLink common.xml)
NAV_WAYPOINT = 16
NAV_RETURN_TO_LAUNCH = 20
NAV_TAKEOFF = 22
DO_CHANGE_SPEED = 178
DO_MOUNT_CONTROL = 205
DO_SET_CAM_TRIGG_DIST = 206
DO_DIGICAM_CONTROL = 203  # param5 (x) = 1: take one photo now
DO_GIMBAL_MANAGER_PITCHYAW = 1000
DO_GIMBAL_MANAGER_CONFIGURE = 1001  # p1/p2 = -2: this mission takes primary control (PX4 denies pitch otherwise)
IMAGE_START_CAPTURE = 2000
IMAGE_STOP_CAPTURE = 2001
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})  # x/y are lat/lon · 1e7 in these
MOUNT_MODE_MAVLINK_TARGETING = 2
GIMBAL_FLAGS_ROLL_PITCH_LOCK = 4 | 8  # GIMBAL_MANAGER_FLAGS_ROLL_LOCK | PITCH_LOCK: pitch is earth-frame
FIRMWARES = ("px4", "ardupilot")
PX4_ACCEPTANCE_RADIUS_M = 2.0  # NAV_ACC_RAD (PX4's default, set at boot by the SITL runner): a waypoint counts as
# reached this far short of it, so the exit of a strip is accepted ≈ 2 m before its last photo
# PX4's distance trigger fires on the first position past the distance and restarts from there: every spacing comes
# out 0.1–0.35 m long in SITL (5–15 m/s), ≈ 0.3 overlap points. It is asked for the spacing itself, not less: the strip
# speed's 2 % margin under s_photo / T_min is all there is for SIH flying up to 2 % fast late in a strip (6.31 m/s on a
# 6.18 m/s strip), and asking 0.2 m short gave that away (a 1.98 s interval there, one photo lost in 3 flights)
RUNOUT_PHASE_M = 5.0  # room for the distance trigger's phase error past the exit (see runout_m)
RUNIN_M = 15.0  # a run-in on the strip's line before its entry: PX4 corners there and crosses the entry straight,
# so the first photo (taken where the entry is accepted) is on the line. After the 90° turn out of the hop between
# strips PX4 SITL (SIH) overshoots the new line by 1.2-1.7 m and needs ~10 s to settle (its velocity integrator still
# pushes the way it flew the hop); with 6 m the first 2-3 photos of a strip were taken there, and the side overlap at
# strip starts came out 1.3-2.0 points short; from 15 m on they are within ≈ 1 m (QGC's multirotor turnaround is 10 m)
RUNIN_ACCEPTANCE_M = 5.0  # NAV_WAYPOINT p2 of a 15 m run-in: PX4 may turn onto the line 5 m early (faster corners,
# the straight 10 m still settle it); with the 2 m default the longer run-in added 3-5 % to a nadir sortie in SITL
RUNIN_HOLD_S = 1.0  # NAV_WAYPOINT p1 on an oblique strip's run-in (accepted at PX4's NAV_ACC_RAD): PX4 stops there on
# the line and flies the strip from rest. Obliques fly up to 15 m/s, where SIH tilts 50-55° and the turn onto the
# line leaves it 1-2 m off for the first photos; nadir strips (≤ 8 m/s here) corner through, turned onto 5 m early
ACROSS_TRACK_DEG = 45.0  # an oblique looking more than this off its flight line looks across it (E/W on N-S lines)
# PX4 flies such a strip along its line, nose on the track, with the camera yawed to its look azimuth
# (DO_GIMBAL_MANAGER_PITCHYAW p2, yaw in the vehicle frame), not sideways headed where it looks: rolled 40-55° in
# sideways flight (SIH's drag), every lateral correction turned the heading 1-2° at the strip starts, and the heading
# decides such a strip's front overlap (first pairs 1.9-3.4 points short in SITL); flown nose first it holds ±0.3°


def f32(value: float) -> float:
    """``value`` rounded to the float32 the wire carries."""
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]


@dataclass(frozen=True, kw_only=True)
class MissionItem:
    """The fields of MAVLink's MISSION_ITEM_INT (target ids aside); x/y are lat/lon · 1e7 in global frames."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0

    @classmethod
    def from_fields(cls, obj: Any) -> MissionItem:
        """The item held by any object with MISSION_ITEM_INT's attribute names (a pymavlink message, a
        MAVSDK ``MissionRaw.MissionItem``); a missing optional field takes its default."""
        return cls(**{f.name: getattr(obj, f.name) if f.default is MISSING else getattr(obj, f.name, f.default)
                      for f in fields(cls)})

    def as_fields(self) -> dict[str, Any]:
        """The fields by MISSION_ITEM_INT name, as keyword arguments for a pymavlink or MAVSDK item."""
        return asdict(self)

    @property
    def is_global(self) -> bool:
        """True when x/y are latitude/longitude · 1e7."""
        return self.frame in GLOBAL_FRAMES

    @property
    def is_home(self) -> bool:
        """True for ArduPilot's home item (seq 0, NAV_WAYPOINT in MAV_FRAME_GLOBAL), which files and
        read-backs treat apart: the vehicle replaces it with its own home."""
        return self.seq == 0 and self.frame == FRAME_GLOBAL and self.command == NAV_WAYPOINT

    def key(self) -> tuple:
        """Everything a vehicle must store, float32-rounded, NaN-safe: equal keys mean the same item."""
        floats = tuple(_nan_safe(f32(v)) for v in (self.param1, self.param2, self.param3, self.param4, self.z))
        return (self.seq, self.frame, self.command, self.autocontinue, self.x, self.y, self.mission_type, floats)


def _nan_safe(v: float) -> float | str:
    return "nan" if math.isnan(v) else v


class _Builder:
    """Accumulates items with running sequence numbers and the vehicle's current speed."""

    def __init__(self, firmware: str) -> None:
        self.firmware = firmware
        self.items: list[MissionItem] = []
        self.speed: float | None = None
        self.pitch: tuple[float, float] | None = None  # (pitch, yaw) last commanded

    def add(self, command: int, frame: int, params: tuple[float, ...] = (), x: int = 0, y: int = 0,
            z: float = 0.0) -> None:
        """Append one item with the next seq (params float32-rounded)."""
        p = [f32(v) for v in (*params, 0.0, 0.0, 0.0, 0.0)[:4]]
        seq = len(self.items)  # current = 1 on item 0: the mission starts there (MAVSDK rejects none)
        self.items.append(MissionItem(seq=seq, frame=frame, command=command, current=int(seq == 0), param1=p[0],
                                      param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=f32(z)))

    def do(self, command: int, *params: float, x: int = 0, y: int = 0, z: float = 0.0) -> None:
        """A DO/camera/gimbal item in MAV_FRAME_MISSION."""
        self.add(command, FRAME_MISSION, params, x, y, z)

    def nav(self, command: int, lat: float, lon: float, alt: float, *params: float) -> None:
        """A positional item in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT."""
        self.add(command, FRAME_GLOBAL_RELATIVE_ALT_INT, params, _e7(lat), _e7(lon), alt)

    def set_speed(self, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED (p1 = 1 ground speed, p2 = m/s, p3 = −1 throttle unchanged) when it changes."""
        if self.speed is None or abs(self.speed - speed_m_s) > 1e-3:
            self.do(DO_CHANGE_SPEED, 1.0, speed_m_s, -1.0, 0.0)
            self.speed = speed_m_s

    def gimbal(self, pitch_deg: float, yaw_deg: float = 0.0) -> None:
        """Point the camera (on change): DO_GIMBAL_MANAGER_PITCHYAW on PX4 (pitch earth-frame, ``yaw_deg`` right of
        the nose, in the vehicle frame), DO_MOUNT_CONTROL on ArduPilot (pitch only)."""
        if self.pitch is not None and abs(self.pitch[0] - pitch_deg) < 1e-3 and abs(self.pitch[1] - yaw_deg) < 1e-3:
            return
        if self.firmware == "px4" and self.pitch is None:
            self.do(DO_GIMBAL_MANAGER_CONFIGURE, -2.0, -2.0, -1.0, -1.0)
        self.pitch = (pitch_deg, yaw_deg)
        if self.firmware == "px4":
            self.do(DO_GIMBAL_MANAGER_PITCHYAW, pitch_deg, yaw_deg, math.nan, math.nan, x=GIMBAL_FLAGS_ROLL_PITCH_LOCK)
        else:
            self.do(DO_MOUNT_CONTROL, pitch_deg, 0.0, 0.0, 0.0, z=MOUNT_MODE_MAVLINK_TARGETING)


def _e7(deg: float) -> int:
    return int(round(deg * 1e7))


def _heading(deg: float) -> float:
    """Yaw for NAV_WAYPOINT param 4 in [0, 360): PX4 stores it wrapped to [0, 2π) and reads it back so."""
    return float(deg) % 360.0


def _interval_capture(b: _Builder, leg: Leg) -> bool:
    """IMAGE_START_CAPTURE for interval legs on ArduPilot; PX4's camera_trigger ignores it (it needs a MAVLink
    camera), so PX4 gets the distance trigger at the planned photo spacing instead."""
    return leg.capture.mode == "interval" and b.firmware != "px4"


def _spacing_m(leg: Leg) -> float:
    return leg.capture.distance_m if leg.capture.distance_m > 0 else leg.capture.interval_s * leg.speed_m_s


def trigger_distance_m(leg: Leg) -> float:
    """DO_SET_CAM_TRIGG_DIST's distance: the photo spacing (on PX4 too, see the note above ``RUNOUT_PHASE_M``)."""
    return _spacing_m(leg)


def _start_capture(b: _Builder, leg: Leg) -> None:
    if _interval_capture(b, leg):
        b.do(IMAGE_START_CAPTURE, 0.0, leg.capture.interval_s, 0.0, 0.0)
    else:  # p3 = 1: one photo at once, so the strip entry is covered (ArduPilot #13779)
        b.do(DO_SET_CAM_TRIGG_DIST, trigger_distance_m(leg), 0.0, 1.0, 0.0)


def _stop_capture(b: _Builder, leg: Leg) -> None:
    if _interval_capture(b, leg):
        b.do(IMAGE_STOP_CAPTURE, 0.0)
    else:
        b.do(DO_SET_CAM_TRIGG_DIST, 0.0, 0.0, 0.0, 0.0)


def runout_m(leg: Leg) -> float:
    """How far past a strip's exit PX4 keeps its distance trigger on: the acceptance radius plus room for the
    trigger's phase (5 m, at most half a spacing). The first photo is taken where the entry is accepted, and
    each shot lands a little past its distance, so the last one lands up to ≈ 3 m past the exit; stopping at the
    exit itself (accepted 2 m early) lost it, and a DO_DIGICAM shot there came < T_min after the one before.
    Less than a spacing past the last photo, the run-out never adds one."""
    return min(RUNOUT_PHASE_M, 0.5 * _spacing_m(leg)) + PX4_ACCEPTANCE_RADIUS_M


def runin_hold_and_acceptance(leg: Leg) -> tuple[float, float]:
    """NAV_WAYPOINT (p1 hold s, p2 acceptance m) of a PX4 run-in: obliques stop there (``RUNIN_HOLD_S``, p2 = 0:
    NAV_ACC_RAD), nadir strips turn onto their line ``RUNIN_ACCEPTANCE_M`` early."""
    return (RUNIN_HOLD_S, 0.0) if leg.gimbal_pitch_deg > -80.0 else (0.0, RUNIN_ACCEPTANCE_M)


def _track_deg(leg: Leg) -> float:
    """Azimuth (°) of the strip from its entry to its exit."""
    a, b = leg.waypoints[0], leg.waypoints[-1]
    return math.degrees(math.atan2((b.lon_deg - a.lon_deg) * math.cos(math.radians(a.lat_deg)), b.lat_deg - a.lat_deg))


def looks_across_track(leg: Leg) -> bool:
    """True for an oblique whose camera looks more than ``ACROSS_TRACK_DEG`` off its flight line."""
    off = abs(math.sin(math.radians(leg.look_azimuth_deg - _track_deg(leg))))
    return leg.length_m > 0 and leg.gimbal_pitch_deg > -80.0 and off > math.sin(math.radians(ACROSS_TRACK_DEG))


def flown_heading(b: _Builder, leg: Leg, heading_deg: float) -> tuple[float, float]:
    """(vehicle heading, gimbal yaw right of the nose) a strip waypoint is flown with: on PX4 an oblique that looks
    across its track heads along the line (the way that keeps the camera yawed right, 0-180°) with the gimbal yawed
    to the look azimuth; every other strip heads where it looks, gimbal yaw 0."""
    if b.firmware != "px4" or not looks_across_track(leg):
        return heading_deg, 0.0
    track = round(_track_deg(leg), 2)  # to 0.01°: the strips of one direction get one gimbal command
    for nose in (track, track + 180.0):
        yaw = round((leg.look_azimuth_deg - nose) % 360.0, 2)
        if yaw < 180.0:
            return nose % 360.0, yaw
    return track % 360.0, 0.0  # unreachable: one of the two noses has the look within 0-180° to its right


def _along_strip(leg: Leg, from_exit: bool, metres: float) -> tuple[float, float]:
    """(lat, lon) ``metres`` past the exit (or before the entry) along the strip (linear in degrees: exact to
    < 1 mm over a strip)."""
    a, b = leg.waypoints[0], leg.waypoints[-1]
    f = metres / float(leg.length_m)
    if from_exit:
        return b.lat_deg + f * (b.lat_deg - a.lat_deg), b.lon_deg + f * (b.lon_deg - a.lon_deg)
    return a.lat_deg - f * (b.lat_deg - a.lat_deg), a.lon_deg - f * (b.lon_deg - a.lon_deg)


def _point(b: _Builder, p: RoutePoint, transit: float) -> None:
    """A route point's NAV_WAYPOINT with the speed, gimbal and camera items around it."""
    w, leg = p.waypoint, p.leg
    heading = w.heading_deg
    if leg is None:  # a detour point: transit at its own speed, no photos
        b.set_speed(w.speed_m_s)
    else:
        heading, gimbal_yaw = flown_heading(b, leg, w.heading_deg)
    if leg is not None and p.role == "entry":
        b.gimbal(leg.gimbal_pitch_deg, gimbal_yaw)
        b.set_speed(transit)
        if _runs_in_and_out(b, leg):  # corner here, then straight on through the entry at the strip speed
            lat, lon = _along_strip(leg, from_exit=False, metres=RUNIN_M)
            hold, accept = runin_hold_and_acceptance(leg)
            b.nav(NAV_WAYPOINT, lat, lon, w.alt_rel_m, hold, accept, 0.0, _heading(heading))
            b.set_speed(leg.speed_m_s)
    b.nav(NAV_WAYPOINT, w.lat_deg, w.lon_deg, w.alt_rel_m, 0.0, 0.0, 0.0, _heading(heading))
    if leg is None:
        return
    if p.role == "entry":
        b.set_speed(leg.speed_m_s)
        _start_capture(b, leg)
        return
    if _runs_in_and_out(b, leg):  # on along the strip, the trigger still on
        lat, lon = _along_strip(leg, from_exit=True, metres=runout_m(leg))
        b.nav(NAV_WAYPOINT, lat, lon, w.alt_rel_m, 0.0, 0.0, 0.0, _heading(heading))
    _stop_capture(b, leg)


def _runs_in_and_out(b: _Builder, leg: Leg) -> bool:
    """PX4 distance-triggered strips get a run-in before the entry and a run-out past the exit."""
    return b.firmware == "px4" and not _interval_capture(b, leg) and leg.length_m > 0


def mission_items(mission: Mission, sortie: int, firmware: str = "px4") -> list[MissionItem]:
    """The MAVLink mission of one sortie: take-off, legs with camera triggers, detours, RTL.

    For ArduPilot, item 0 is the home position (ArduPilot stores seq 0 as home); PX4 starts at the take-off.
    """
    if firmware not in FIRMWARES:
        raise MissionFormatError(f"firmware must be one of {', '.join(FIRMWARES)}, got {firmware!r}")
    route = sortie_route(mission, sortie)
    b = _Builder(firmware)
    home = mission.home
    if firmware == "ardupilot":
        b.add(NAV_WAYPOINT, FRAME_GLOBAL, (), _e7(home.lat_deg), _e7(home.lon_deg), home.alt_amsl_m)
    first = route[0].waypoint
    b.nav(NAV_TAKEOFF, home.lat_deg, home.lon_deg, first.alt_rel_m, 0.0, 0.0, 0.0, _heading(first.heading_deg))
    transit = transit_speed_m_s(mission)
    for p in route:
        _point(b, p, transit)
    b.set_speed(transit)
    b.do(NAV_RETURN_TO_LAUNCH)
    return b.items
