"""PX4 telemetry → a dry-run flight: positions, attitude, gimbal, camera triggers and landing state.

Input is the list of pymavlink messages recorded from the vehicle, each stamped with the vehicle's
boot time in seconds (``time_boot_ms`` where the message has it, else the last one seen), because in
lockstep SITL boot time is simulated time and runs faster than the wall clock. Time zero of the flight
log is the take-off (first landed-state change off the ground, or the first armed heartbeat).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ofs_mission.mission import Mission
from ofs_mission.sitl.flightlog import MISSED_PHOTO, PHOTO, LogRow, Shot, SortieFlight, apply_capture_interval

os.environ.setdefault("MAVLINK20", "1")

MAX_LOST_TRIGGERS = 5  # CAMERA_TRIGGER seq gaps up to this are photos whose message the link lost
RECORDED_TYPES = (
    "GLOBAL_POSITION_INT", "ATTITUDE", "GIMBAL_DEVICE_ATTITUDE_STATUS", "MOUNT_ORIENTATION", "CAMERA_TRIGGER",
    "CAMERA_IMAGE_CAPTURED", "MISSION_ITEM_REACHED", "EXTENDED_SYS_STATE", "HEARTBEAT", "STATUSTEXT",
)
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF = 1, 2, 3
ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED
AIRBORNE_MM = 2000  # relative altitude that proves a take-off when no landed state is streamed
LEG_MATCH_M = 25.0  # a photo farther than this from every leg of the sortie is not assigned to a leg


@dataclass
class Telemetry:
    """Recorded messages with their boot-time stamps, and what the recorder concluded."""

    messages: list[tuple[float, Any]] = field(default_factory=list)
    boot_s: float = 0.0
    armed: bool = False
    took_off: bool = False
    landed: bool = False

    def add(self, msg: Any) -> None:
        """Stamp and keep one message; follow take-off and landing."""
        kind = msg.get_type()
        if kind not in RECORDED_TYPES:
            return
        if hasattr(msg, "time_boot_ms"):
            self.boot_s = max(self.boot_s, msg.time_boot_ms / 1000.0)
        self.messages.append((self.boot_s, msg))
        if kind == "EXTENDED_SYS_STATE":
            if msg.landed_state in (LANDED_IN_AIR, LANDED_TAKEOFF):
                self.took_off = True
            elif msg.landed_state == LANDED_ON_GROUND and self.took_off:
                self.landed = True
        elif kind == "GLOBAL_POSITION_INT" and self.armed and msg.relative_alt > AIRBORNE_MM:
            self.took_off = True  # in case the link does not stream EXTENDED_SYS_STATE
        elif kind == "HEARTBEAT" and msg.autopilot != 8:  # 8 = MAV_AUTOPILOT_INVALID: a GCS or camera, not the vehicle
            self.armed = bool(msg.base_mode & ARMED_FLAG)
            if self.took_off and not self.armed:
                self.landed = True  # disarmed after flying

    def of_type(self, kind: str) -> list[tuple[float, Any]]:
        """The stamped messages of one MAVLink type, in arrival order."""
        return [(t, m) for t, m in self.messages if m.get_type() == kind]


def telemetry_from(messages: Iterable[Any]) -> Telemetry:
    """A ``Telemetry`` from messages in arrival order (e.g. parsed back from a recorded .tlog)."""
    tel = Telemetry()
    for msg in messages:
        tel.add(msg)
    return tel


def takeoff_time_s(tel: Telemetry) -> float | None:
    """Boot time of the take-off: landed state leaves the ground, else the vehicle arms."""
    for t, m in tel.of_type("EXTENDED_SYS_STATE"):
        if m.landed_state in (LANDED_IN_AIR, LANDED_TAKEOFF):
            return t
    for t, m in tel.of_type("HEARTBEAT"):
        if m.autopilot != 8 and m.base_mode & ARMED_FLAG:
            return t
    return None


def telemetry_to_flight(tel: Telemetry, mission: Mission, sortie_index: int) -> SortieFlight:
    """Convert recorded telemetry of one sortie into flight-log rows and photo shots."""
    pos = tel.of_type("GLOBAL_POSITION_INT")
    t0 = takeoff_time_s(tel)
    notes = []
    if not pos:
        return SortieFlight(sortie_index=sortie_index, engine="px4", rows=[], shots=[], completed=False,
                            notes=["no GLOBAL_POSITION_INT received"])
    if t0 is None:
        t0, _ = pos[0]
        notes.append("no take-off seen; time zero is the first position")
    track = _Track(pos, tel)
    land_t = next((t for t, m in tel.of_type("EXTENDED_SYS_STATE")
                   if t > t0 and m.landed_state == LANDED_ON_GROUND), None)
    end_t = land_t if land_t is not None else track.t[-1]
    keep = (track.t >= t0) & (track.t <= end_t)
    rows = [LogRow(time_s=float(t - t0), lat_deg=float(la), lon_deg=float(lo), alt_m=float(al),
                   heading_deg=float(h), gimbal_pitch_deg=float(g))
            for t, la, lo, al, h, g in zip(track.t[keep], track.lat[keep], track.lon[keep], track.alt[keep],
                                           track.heading[keep], track.pitch[keep], strict=True)]
    shots = _shots(tel, track, mission, sortie_index, t0)
    if not shots:
        notes.append("no CAMERA_TRIGGER or CAMERA_IMAGE_CAPTURED received (interval capture goes to a MAVLink "
                     "camera, which SIH does not simulate)")
    rows += [_event_row(track, t0, t, kind) for t, kind in _events(tel, t0, end_t)]
    rows += [_event_row(track, t0, s.time_s + t0, PHOTO if s.taken else MISSED_PHOTO) for s in shots]
    rows.sort(key=lambda r: (r.time_s, r.event != ""))
    return SortieFlight(sortie_index=sortie_index, engine="px4", rows=rows, shots=shots,
                        completed=land_t is not None or tel.landed, notes=notes)


class _Track:
    """Positions with camera heading and gimbal pitch, interpolated at any boot time."""

    def __init__(self, pos: list[tuple[float, Any]], tel: Telemetry) -> None:
        self.t = np.array([m.time_boot_ms / 1000.0 for _, m in pos])
        self.lat = np.array([m.lat / 1e7 for _, m in pos])
        self.lon = np.array([m.lon / 1e7 for _, m in pos])
        self.alt = np.array([m.relative_alt / 1000.0 for _, m in pos])
        att = tel.of_type("ATTITUDE")
        if att:
            self._nose_t = np.array([m.time_boot_ms / 1000.0 for _, m in att])
            self._nose = np.array([math.degrees(m.yaw) % 360.0 for _, m in att])
        else:
            self._nose_t = self.t
            self._nose = np.array([(m.hdg / 100.0) % 360.0 if m.hdg != 65535 else 0.0 for _, m in pos])
        self._g_t, self._g_pitch, self._g_yaw, self._g_earth = _gimbal_series(tel)
        self.heading = self.camera_heading(self.t)
        self.pitch = self.gimbal_pitch(self.t)

    def camera_heading(self, at_t: np.ndarray) -> np.ndarray:
        """Where the camera looks: the vehicle's heading plus the gimbal's yaw right of the nose (0 unless a strip is
        flown nose first with the camera yawed across it, adapters/mavlink/items.py ``flown_heading``), or the
        gimbal's earth-frame yaw where it reports one. Looking straight down (pitch below −89°) the Z-Y-X yaw is
        undefined (it is the image's roll): the nose's heading."""
        nose = _hold(self._nose_t, self._nose, at_t)
        if not len(self._g_t):
            return nose
        yaw, earth = _hold(self._g_t, self._g_yaw, at_t), _hold(self._g_t, self._g_earth, at_t)
        down = _hold(self._g_t, self._g_pitch, at_t) < NADIR_PITCH_DEG
        return np.where(down, nose, np.where(earth, yaw, nose + yaw)) % 360.0

    def gimbal_pitch(self, at_t: np.ndarray) -> np.ndarray:
        """Gimbal pitch (°) at each time; −90 without gimbal telemetry."""
        return _hold(self._g_t, self._g_pitch, at_t) if len(self._g_t) else np.full(len(at_t), -90.0)

    def at(self, t: float) -> tuple[float, float, float, float, float]:
        """(lat, lon, alt, camera heading, pitch) at boot time ``t`` (linear in position, hold in attitude)."""
        lat, lon, alt = (float(np.interp(t, self.t, v)) for v in (self.lat, self.lon, self.alt))
        at_t = np.array([t])
        return lat, lon, alt, float(self.camera_heading(at_t)[0]), float(self.gimbal_pitch(at_t)[0])


def _hold(src_t: np.ndarray, values: np.ndarray, at_t: np.ndarray) -> np.ndarray:
    """Last value at or before each time (the first value before the series starts)."""
    idx = np.clip(np.searchsorted(src_t, at_t, side="right") - 1, 0, len(values) - 1)
    return values[idx]


NADIR_PITCH_DEG = -89.0  # below this a gimbal quaternion's yaw is degenerate
GIMBAL_YAW_LOCK, GIMBAL_YAW_IN_VEHICLE_FRAME, GIMBAL_YAW_IN_EARTH_FRAME = 16, 32, 64  # GIMBAL_DEVICE_FLAGS


def _gimbal_series(tel: Telemetry) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gimbal (time, pitch, yaw, yaw-in-earth-frame) from GIMBAL_DEVICE_ATTITUDE_STATUS (quaternion, Z-Y-X angles;
    its yaw is earth-frame under YAW_LOCK or YAW_IN_EARTH_FRAME, else right of the nose) or MOUNT_ORIENTATION (yaw
    relative to the vehicle). PX4 1.16's AUX gimbal output reports flags 12 (roll, pitch lock): vehicle-frame yaw."""
    out = []
    for t, m in tel.messages:
        kind = m.get_type()
        if kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            w, x, y, z = m.q
            pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x)))))
            yaw = math.degrees(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
            flags = int(m.flags)
            earth = bool(flags & GIMBAL_YAW_IN_EARTH_FRAME or (flags & GIMBAL_YAW_LOCK
                                                              and not flags & GIMBAL_YAW_IN_VEHICLE_FRAME))
            out.append((t, pitch, yaw, earth))
        elif kind == "MOUNT_ORIENTATION":
            out.append((t, float(m.pitch), float(m.yaw), False))
    return tuple(np.array([r[k] for r in out]) for k in range(4))  # type: ignore[return-value]


def _trigger_times(tel: Telemetry) -> list[tuple[float, tuple[float, float, float] | None]]:
    """Boot times of camera triggers (CAMERA_TRIGGER, else CAMERA_IMAGE_CAPTURED with its own position)."""
    stamped = []
    for t, m in tel.of_type("CAMERA_TRIGGER"):
        stamp = m.time_usec / 1e6
        stamped.append((stamp if 0 < stamp < 1e7 else t, int(m.seq)))  # boot-time µs; a UNIX stamp: arrival
    if stamped:
        return [(t, None) for t in _fill_lost_triggers(sorted(stamped))]
    return sorted(((m.time_boot_ms / 1000.0, (m.lat / 1e7, m.lon / 1e7, m.relative_alt / 1000.0))
                   for _, m in tel.of_type("CAMERA_IMAGE_CAPTURED")), key=lambda x: x[0])


def _fill_lost_triggers(stamped: list[tuple[float, int]], max_gap: int = MAX_LOST_TRIGGERS) -> list[float]:
    """Trigger times with the shots whose CAMERA_TRIGGER was lost on the link put back: PX4 numbers its
    triggers (``seq``), so a gap of g between two received ones means g − 1 photos taken evenly between them —
    when they are as evenly spaced as the strip's other triggers (not across a turn, where times say nothing)."""
    steps = [b[0] - a[0] for a, b in zip(stamped[:-1], stamped[1:], strict=True) if b[1] == a[1] + 1]
    typical = float(np.median(steps)) if steps else 0.0
    times: list[float] = []
    for k, (t, seq) in enumerate(stamped):
        if k:
            t0, s0 = stamped[k - 1]
            lost = seq - s0 - 1
            if 0 < lost <= max_gap and (t - t0) / (lost + 1) <= 1.5 * typical:
                times += [t0 + (t - t0) * (j + 1) / (lost + 1) for j in range(lost)]
        times.append(t)
    return times


def _shots(tel: Telemetry, track: _Track, mission: Mission, sortie_index: int, t0: float) -> list[Shot]:
    triggers = _trigger_times(tel)
    verdicts = apply_capture_interval([t for t, _ in triggers], mission.camera.min_capture_interval_s)
    shots = []
    for (t, fix), (taken, reason) in zip(triggers, verdicts, strict=True):
        lat, lon, alt, heading, pitch = track.at(t)
        if fix is not None:
            lat, lon, alt = fix
        x, y = mission.frame.to_local(lon, lat)
        shots.append(Shot(time_s=t - t0, x_m=float(x), y_m=float(y), alt_m=alt, heading_deg=heading,
                          gimbal_pitch_deg=pitch, leg_index=assign_leg(mission, sortie_index, x, y, heading),
                          taken=taken, reason=reason))
    return shots


def assign_leg(mission: Mission, sortie_index: int, x: float, y: float, heading_deg: float) -> int:
    """The sortie leg nearest a photo at (x, y), among legs flown at about that heading; -1 when none is near."""
    best, best_d = -1, LEG_MATCH_M
    p = np.array([x, y], dtype=float)
    for i in mission.sorties[sortie_index].leg_indices:
        leg = mission.legs[i]
        a, b = (np.array(mission.frame.to_local(w.lon_deg, w.lat_deg)) for w in (leg.waypoints[0], leg.waypoints[-1]))
        if abs((leg.waypoints[0].heading_deg - heading_deg + 180.0) % 360.0 - 180.0) > 30.0:
            continue
        ab = b - a
        u = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0))
        d = float(np.linalg.norm(p - (a + u * ab)))
        if d < best_d:
            best, best_d = i, d
    return best


def _events(tel: Telemetry, t0: float, end_t: float) -> list[tuple[float, str]]:
    out = [(t0, "takeoff")]
    last_seq = None
    for t, m in tel.of_type("MISSION_ITEM_REACHED"):
        if t0 <= t <= end_t and m.seq != last_seq:  # PX4 repeats MISSION_ITEM_REACHED
            out.append((t, "item_reached"))
            last_seq = m.seq
    if tel.landed or any(m.landed_state == LANDED_ON_GROUND for t, m in tel.of_type("EXTENDED_SYS_STATE") if t > t0):
        out.append((end_t, "land"))
    return out


def _event_row(track: _Track, t0: float, t: float, kind: str) -> LogRow:
    lat, lon, alt, heading, pitch = track.at(t)
    return LogRow(time_s=t - t0, lat_deg=lat, lon_deg=lon, alt_m=alt, heading_deg=heading,
                  gimbal_pitch_deg=pitch, event=kind)
