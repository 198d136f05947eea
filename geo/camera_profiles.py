"""Built-in camera profiles, every number with its source.

Sources: [dji] dji.com product specification pages (Mini 2, Mini 3 Pro, Mini 4 Pro, Air 3);
[exif] focal length written in the EXIF of the drone's own JPEGs as reported by hotosm/drone-tm and
FlyPath; [ref] ../shared/reference/survey-planning.md (which collects the above);
[qgc] the QGroundControl CameraCalc worked example.
Where sources disagree the choice and the spread are noted.
"""

from __future__ import annotations

from ofs_mission.geo.camera import Camera

MINI_2 = Camera(
    name="mini2",
    label="DJI Mini 2 (12 MP)",
    # 1/2.3" CMOS 12 MP [dji]; 6.17 × 4.55 mm is the usual 1/2.3" active area [ref].
    sensor_width_mm=6.17,
    sensor_height_mm=4.55,
    # 24 mm equiv., FOV 83° [dji]; real focal length 4.3–4.5 mm across sources, EXIF says 4.49 mm [exif].
    focal_length_mm=4.49,
    image_width_px=4000,  # 4:3, 4000 × 3000 [dji]
    image_height_px=3000,
    min_capture_interval_s=2.0,  # timed shot 2 s JPEG (5 s JPEG+RAW) [dji][ref]
    max_speed_m_s=10.0,  # 16 m/s in S mode, ~10 m/s in normal mode [dji]; surveys fly normal mode
    gimbal_pitch_min_deg=-90.0,  # −90° … 0° (+20° extended) [dji]
    gimbal_pitch_max_deg=0.0,
    flight_time_s=31 * 60.0,  # 31 min max flight time [dji]
    battery_wh=17.32,  # 2250 mAh × 7.7 V [dji]
    climb_rate_m_s=5.0,  # max ascent 5 m/s [dji]
    descent_rate_m_s=3.5,  # max descent 3.5 m/s [dji]
    sdk="msdk-v4-virtual-stick",  # MSDK v4 only, no waypoint missions [ref]
    supports_waypoint_mission=False,
    max_waypoints=99,  # the app flies point to point; chunks kept at DJI Fly's ~99 for symmetry [ref]
)

MINI_4_PRO_12MP = Camera(
    name="mini4pro",
    label="DJI Mini 4 Pro (12 MP mode)",
    # 1/1.3" CMOS [dji]; ≈ 9.6 × 7.2 mm [ref] (2.4 µm binned pixels × 4032 × 3024 gives 9.68 × 7.26).
    sensor_width_mm=9.6,
    sensor_height_mm=7.2,
    # FOV 82.1°, 24 mm equiv. [dji]; real focal length 6.66–6.89 mm depending on source, EXIF ≈ 6.7 [exif].
    focal_length_mm=6.7,
    image_width_px=4032,  # 12 MP 4032 × 3024 [dji]
    image_height_px=3024,
    min_capture_interval_s=2.0,  # timed shot 2 s at 12 MP [dji][ref]
    max_speed_m_s=12.0,  # 16 m/s S mode [dji]; DJI Fly resets waypoint speeds above 12 m/s [ref]
    gimbal_pitch_min_deg=-90.0,  # −90° … +60° [dji]
    gimbal_pitch_max_deg=60.0,
    flight_time_s=34 * 60.0,  # 34 min standard battery (45 min Plus) [dji]
    battery_wh=18.96,  # 2590 mAh × 7.32 V [dji]
    climb_rate_m_s=5.0,  # max ascent 5 m/s [dji]
    descent_rate_m_s=5.0,  # max descent 5 m/s [dji]
    sdk="msdk-v5-waypoint",  # waypoint KMZ through MSDK v5 from 5.13 [ref]
    supports_waypoint_mission=True,
    max_waypoints=99,  # DJI Fly is reported to fail above ~99 waypoints [ref]
    wpml_drone_enum=68,  # undocumented; open projects use 68 [ref]
    wpml_drone_sub_enum=0,
)

MINI_4_PRO_48MP = Camera(
    **{
        **MINI_4_PRO_12MP.to_dict(),
        "name": "mini4pro-48mp",
        "label": "DJI Mini 4 Pro (48 MP mode)",
        "image_width_px": 8064,  # 48 MP 8064 × 6048 [dji]
        "image_height_px": 6048,
        "min_capture_interval_s": 5.0,  # timed shot 5 s at 48 MP [dji][ref]
    }
)

MINI_3_PRO = Camera(
    name="mini3pro",
    label="DJI Mini 3 Pro (12 MP)",
    sensor_width_mm=9.6,  # 1/1.3" CMOS, the same sensor class as the Mini 4 Pro [dji][ref]
    sensor_height_mm=7.2,
    focal_length_mm=6.7,  # FOV 82.1°, 24 mm equiv. [dji]; EXIF ≈ 6.7 mm [exif]
    image_width_px=4032,  # 12 MP mode 4032 × 3024 [dji]
    image_height_px=3024,
    min_capture_interval_s=2.0,  # timed shot 2 s [dji]
    max_speed_m_s=12.0,  # 16 m/s S mode [dji]; capped like the Mini 4 Pro for waypoint flight
    gimbal_pitch_min_deg=-90.0,  # −90° … +60° [dji]
    gimbal_pitch_max_deg=60.0,
    flight_time_s=34 * 60.0,  # 34 min standard battery [dji]
    battery_wh=18.96,  # 2453 mAh × 7.38 V ≈ 18.1 Wh [dji]; Intelligent Flight Battery Plus is larger
    climb_rate_m_s=5.0,
    descent_rate_m_s=5.0,
    # DJI Fly has waypoints on the Mini 3 Pro; MSDK v5 lists it, waypoint support through MSDK is
    # version-dependent (unverified here) — the app falls back to virtual stick when it is absent.
    sdk="msdk-v5-waypoint",
    supports_waypoint_mission=True,
    max_waypoints=99,
    wpml_drone_enum=None,
)

AIR_3 = Camera(
    name="air3",
    label="DJI Air 3 (wide camera, 12 MP)",
    sensor_width_mm=9.6,  # wide camera 1/1.3" CMOS 48 MP [dji]
    sensor_height_mm=7.2,
    focal_length_mm=6.7,  # 24 mm equiv., FOV 82° [dji]; real focal length assumed as Mini 4 Pro (same class)
    image_width_px=4032,  # 12 MP mode 4032 × 3024 [dji]
    image_height_px=3024,
    min_capture_interval_s=2.0,  # timed shot 2 s at 12 MP [dji]
    max_speed_m_s=15.0,  # 21 m/s S mode [dji]; 15 m/s waypoint speed limit in DJI Fly (reported)
    gimbal_pitch_min_deg=-90.0,  # −90° … +60° [dji]
    gimbal_pitch_max_deg=60.0,
    flight_time_s=46 * 60.0,  # 46 min [dji]
    battery_wh=62.6,  # 4241 mAh × 14.76 V [dji]
    climb_rate_m_s=10.0,  # max ascent 10 m/s [dji]
    descent_rate_m_s=10.0,
    sdk="msdk-v5-waypoint",  # DJI Fly waypoints; MSDK v5 support announced, not verified here
    supports_waypoint_mission=True,
    max_waypoints=99,
)

GENERIC = Camera(
    name="generic",
    label="Generic 1/2.3\" camera (QGC CameraCalc example)",
    sensor_width_mm=6.3,  # the worked oracle of [qgc][ref]
    sensor_height_mm=4.7,
    focal_length_mm=4.5,
    image_width_px=4000,
    image_height_px=3000,
    min_capture_interval_s=2.0,  # [ref]: with T_min 2 s the oracle gives v ≤ 8.4 m/s
    max_speed_m_s=15.0,  # a typical PX4/ArduPilot survey multirotor (MPC_XY_CRUISE up to 15 m/s)
    gimbal_pitch_min_deg=-90.0,
    gimbal_pitch_max_deg=30.0,
    flight_time_s=25 * 60.0,
    battery_wh=80.0,
    sdk="mavlink",
    supports_waypoint_mission=True,
    max_waypoints=65535,
)

PROFILES: dict[str, Camera] = {
    c.name: c for c in (MINI_2, MINI_4_PRO_12MP, MINI_4_PRO_48MP, MINI_3_PRO, AIR_3, GENERIC)
}
