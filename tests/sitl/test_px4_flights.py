"""Real PX4 SIH flights (when ../shared/px4-sitl or PX4_SITL_DIR is there): every planned photo, the planned
gimbal pitch, the realised overlaps and the flown time against the plan."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from ofs_mission.errors import SitlError  # noqa: E402
from ofs_mission.geo.area import load_area  # noqa: E402
from ofs_mission.geo.camera import load_camera  # noqa: E402
from ofs_mission.mission import Mission  # noqa: E402
from ofs_mission.settings import PlanSettings  # noqa: E402
from ofs_mission.sitl.flightlog import SortieFlight  # noqa: E402
from ofs_mission.survey import plan_survey  # noqa: E402

AREA = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5408, 47.37], [8.5408, 47.3706], [8.54, 47.3706],
                                            [8.54, 47.37]]]}

BUNDLE = Path(__file__).resolve().parents[2].parent / "shared" / "px4-sitl"  # ../shared/px4-sitl from the repo root
PX4_DIR = os.environ.get("PX4_SITL_DIR") or (str(BUNDLE) if (BUNDLE / "bin" / "px4").is_file() else None)
needs_px4 = pytest.mark.skipif(not PX4_DIR, reason="PX4 SITL not available: no ../shared/px4-sitl bundle and no "
                               "PX4_SITL_DIR (a bundle, a PX4-Autopilot tree or its build/px4_sitl_default)")
SPEED_FACTOR = 6.0  # 250 + 400 simulated seconds in ≈ 2.5 min; 10× lost sensor data on 2 busy cores
FLIGHT_TIME_TOLERANCE = 0.05  # flown vs planned (the plan times a MAVLink airframe as PX4 SITL flies)
# realised overlap from the triggered positions ≥ the request − 2 points, as the issue asks, in every direction. With a
# 6 m run-in the worst pair came out 1.3 … 2.3 points short: after the turn out of the hop between strips SIH ran
# 1.2-1.7 m off the new line for its first photos (side overlap at strip starts); a 15 m run-in (adapters/mavlink/
# items.py) keeps the nadir sortie within 0.99 points (4 of 4 flights). E/W obliques on N-S lines once flew sideways,
# headed where they look, rolled 40-55°: every lateral correction turned the heading 1-2°, which decides their front
# overlap (first E pair 1.94 and 2.05 points short in 2 of 10 flights, 2.0-3.2 with a stop at the 6 m run-in). PX4 now
# flies them nose along the line with the gimbal yawed 90° (camera heading = the nose's + the gimbal's reported yaw;
# within 0.6° of the plan at every photo), and every oblique stops 1 s at its 15 m run-in. 12 flights of the
# 5-direction sortie: E/W front worst 0.68-1.42 points short, N/S ≥ +6.2 front and ≥ −0.27 side; the tightest is the
# nadir side, 0.98-1.94 short (each strip's first photos ~1 m past its line in the direction of the hop into it; the
# nadir strips are exported as before). A 13th failed: at a load average of 4.5 PX4's distance trigger fired 1.8 m late
# on a nadir strip (front 3.4 points short; every other spacing of 23 flights ≤ 0.4 m long)
OVERLAP_TOLERANCE = 0.02
PITCH_TOLERANCE_DEG = 2.0


def fly_in_px4(mission: Mission, tmp_path: Path):  # type: ignore[no-untyped-def]
    """Fly sortie 1 in PX4 SITL; (result, flight), with the tlog's message types checked."""
    from ofs_mission.sitl.dryrun import dry_run

    try:
        result = dry_run(mission, [0], tmp_path, engine="px4", px4_dir=PX4_DIR, speed_factor=SPEED_FACTOR)
    except SitlError as exc:  # a starved SITL (2 busy cores) can lose its sensors before arming: boot it once more
        if "refused command 400" not in str(exc) and "not ready to arm" not in str(exc):
            raise
        result = dry_run(mission, [0], tmp_path, engine="px4", px4_dir=PX4_DIR, speed_factor=SPEED_FACTOR)
    log = mavutil.mavlink_connection(str(tmp_path / "telemetry_sortie1.tlog"))
    kinds: dict[str, int] = {}
    while (m := log.recv_match()) is not None:
        kinds[m.get_type()] = kinds.get(m.get_type(), 0) + 1
    log.close()
    assert kinds.get("CAMERA_TRIGGER", 0) >= len(result.flights[0].taken) - 5  # the tlog holds the triggers
    assert kinds.get("HEARTBEAT", 0) > 0 and kinds.get("GLOBAL_POSITION_INT", 0) > 100
    return result, result.flights[0]


def check_flight(mission: Mission, result, flight: SortieFlight) -> None:  # type: ignore[no-untyped-def]
    """What the issue promises of a PX4 flight: every planned photo, the planned pitch, the overlaps, the time."""
    s = result.report.sorties[0]
    misses = [(sh.leg_index, round(sh.time_s, 1), sh.reason) for sh in flight.missed]
    assert s.completed, flight.notes
    assert s.photos_missed == 0, misses
    per_leg = {i: sum(sh.leg_index == i for sh in flight.taken) for i in mission.sorties[0].leg_indices}
    planned = {i: mission.legs[i].photo_count for i in per_leg}
    assert per_leg == planned  # every planned photo, on its own strip
    for sh in flight.taken:
        assert sh.gimbal_pitch_deg == pytest.approx(mission.legs[sh.leg_index].gimbal_pitch_deg, abs=PITCH_TOLERANCE_DEG)
    for d in result.report.directions:
        assert d.front_overlap_min >= d.front_overlap_requested - OVERLAP_TOLERANCE, d
        if d.side_overlap_min is not None:
            assert d.side_overlap_min >= d.side_overlap_requested - OVERLAP_TOLERANCE, d
    assert s.flight_time_flown_s == pytest.approx(s.flight_time_planned_s, rel=FLIGHT_TIME_TOLERANCE)


@pytest.mark.sitl
@needs_px4
def test_px4_flies_a_small_nadir_sortie(tmp_path: Path) -> None:
    mission = plan_survey(load_area(AREA), load_camera("generic"), PlanSettings(altitude_m=60, directions=("nadir",)))
    assert {leg.direction for leg in mission.legs} == {"nadir"}
    result, flight = fly_in_px4(mission, tmp_path)
    check_flight(mission, result, flight)
    assert (tmp_path / "flightlog.csv").exists()


@pytest.mark.sitl
@needs_px4
def test_px4_flies_a_five_direction_sortie(tmp_path: Path) -> None:
    tiny = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5402, 47.37], [8.5402, 47.37015],
                                                [8.54, 47.37015], [8.54, 47.37]]]}
    settings = PlanSettings(altitude_m=50, front_overlap=0.7, side_overlap=0.6, directions=("nadir", "N", "E", "S", "W"))
    mission = plan_survey(load_area(tiny), load_camera("generic"), settings)
    assert len(mission.sorties) == 1 and {leg.direction for leg in mission.legs} == set(settings.directions)
    result, flight = fly_in_px4(mission, tmp_path)
    check_flight(mission, result, flight)
    pitches = {round(sh.gimbal_pitch_deg) for sh in flight.taken}
    assert {-90, -45} <= pitches  # the obliques were flown with their real pitch, not all at nadir
    for sh in flight.taken:  # each photo looks where its strip looks: E/W flown nose first, the gimbal yawed 90°
        planned = mission.legs[sh.leg_index].waypoints[0].heading_deg
        assert abs((sh.heading_deg - planned + 180.0) % 360.0 - 180.0) < 2.0, (sh.leg_index, sh.heading_deg)
