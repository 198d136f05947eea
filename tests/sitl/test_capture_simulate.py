"""The capture simulator end to end: a mission planned on the scene's area, rendered and reported."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import jsonschema
import numpy as np
import pytest
from PIL import Image

from ofs_mission.captures import SCHEMA_PATH, CaptureManifest, load_captures
from ofs_mission.cli import main
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.mission import load_mission, save_mission
from ofs_mission.settings import PlanSettings
from ofs_mission.sitl.capture.sensor import GnssError, PoseNoise
from ofs_mission.sitl.capture.shots import shots_from_flight, shots_from_mission
from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
from ofs_mission.sitl.scene.io import write_scene
from ofs_mission.sitl.scene.materials import MATERIALS
from ofs_mission.sitl.scene.world import generate_scene
from ofs_mission.survey import plan_survey

BUILDING_IDS = [m.id for m in MATERIALS if m.name in (
    "brick", "plaster", "glass", "window_grid", "roof_gravel", "roof_metal", "concrete")]


def scene_materials(scene) -> np.ndarray:
    """Materials of the triangles inside the scene square (the margin field is not a target)."""
    c = scene.mesh.corners().mean(axis=1)
    x0, y0, x1, y1 = scene.extent_m
    inside = (c[:, 0] > x0) & (c[:, 0] < x1) & (c[:, 1] > y0) & (c[:, 1] < y1)
    return scene.mesh.material[inside]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("world")
    scene = generate_scene(11, (140.0, 140.0), "block", max_height_m=40.0)
    write_scene(scene, root / "scene", sample_spacing_m=4.0, preview=False)
    assert main(["plan", str(root / "scene" / "area.geojson"), "--altitude", "70", "--directions", "nadir,N,E",
                 "--front-overlap", "0.7", "--side-overlap", "0.6", "-o", str(root / "plan")]) == 0
    mission = load_mission(root / "plan" / "mission.json")
    save_mission(mission, root / "mission.json")
    return root, scene, mission


@pytest.fixture(scope="module")
def capture(world):
    root, scene, mission = world
    options = CaptureOptions(width_px=160, noise=replace(PoseNoise(), correlation_s=0.0), workers=1)
    result = simulate_captures(mission, scene, shots_from_mission(mission), root / "cap", options)
    return root / "cap", result


def test_capture_every_image_sees_the_buildings(world, capture):
    _, _, mission = world
    out, result = capture
    assert len(result.manifest.records) == sum(len(leg.photos) for leg in mission.legs) > 40
    seen: set[int] = set()
    with_buildings = 0
    for rec in result.manifest.records:
        with np.load(out / "truth" / f"{rec.file_name[:-4]}.npz") as z:
            material = z["material"]
        assert (material > 0).mean() > 0.9, rec.file_name  # every image hits the world, not the sky
        with_buildings += bool(np.isin(material, BUILDING_IDS).any())
        seen |= set(np.unique(material).tolist())
        img = Image.open(out / rec.file_name)
        assert img.size == (160, 120) and img.format == "JPEG"
    # the planner's lead-in photos beyond the area edge may show only the surrounding field
    assert with_buildings >= 0.8 * len(result.manifest.records)
    in_scene = set(np.unique(scene_materials(world[1])).tolist())
    assert in_scene <= seen | {0}


def test_capture_manifest_validates_and_round_trips(capture):
    out, result = capture
    data = json.loads((out / "captures.json").read_text())
    jsonschema.validate(data, json.loads(SCHEMA_PATH.read_text()))
    back = load_captures(out)
    assert back == result.manifest and back.to_dict() == data
    assert CaptureManifest.from_dict(back.to_dict()) == back
    rec = back.records[0]
    assert rec.camera_model == "mini4pro" and rec.width_px == 160 and rec.fx_px == pytest.approx(160 * 6.7 / 9.6)
    assert back.camera.width_px == 160 and back.camera.height_px == 120 and back.camera.cx_px == 80.0
    assert all(np.array_equal(r.matrix(), back.camera.matrix()) for r in back.records)  # one camera, every image
    times = [r.timestamp_s for r in back.records]
    assert times == sorted(times)
    import hashlib

    assert rec.sha256 == hashlib.sha256((out / rec.file_name).read_bytes()).hexdigest()


def test_capture_gps_noise_has_the_requested_spread(world, capture):
    _, scene, _ = world
    out, result = capture
    truth = json.loads((out / "truth" / "poses.json").read_text())
    err = []
    for rec, t in zip(result.manifest.records, truth["images"], strict=True):
        x, y = scene.frame.to_local(rec.lon_deg, rec.lat_deg)
        err.append([x - t["position_m"][0], y - t["position_m"][1], rec.alt_rel_m - t["position_m"][2]])
    err = np.array(err)
    n = len(err)
    assert np.std(err[:, :2]) == pytest.approx(1.5, rel=4 / np.sqrt(n))
    assert np.std(err[:, 2]) == pytest.approx(0.3, rel=4 / np.sqrt(n))
    assert abs(err[:, :2].mean()) < 4 * 1.5 / np.sqrt(n)
    process = GnssError(PoseNoise(horizontal_sigma_m=2.0, correlation_s=30.0), np.random.default_rng(3))
    samples = np.array([process.sample(2.0 * k) for k in range(20000)])
    assert np.std(samples[:, 0]) == pytest.approx(2.0, rel=0.1)
    lag1 = np.corrcoef(samples[:-1, 0], samples[1:, 0])[0, 1]
    assert lag1 == pytest.approx(np.exp(-2.0 / 30.0), abs=0.02)


def test_capture_truth_poses_reproject_the_scene(world, capture):
    _, scene, _ = world
    out, _ = capture
    truth = json.loads((out / "truth" / "poses.json").read_text())
    assert truth["scene_hash"] == scene.meta["hash"]
    entry = truth["images"][len(truth["images"]) // 2]
    with np.load(out / "truth" / entry["maps"]) as z:
        depth = z["depth_m"]
    k, m = np.array(entry["K"]), np.array(entry["world_to_camera"])
    v, u = 60, 80
    ray = np.linalg.inv(k) @ np.array([u + 0.5, v + 0.5, 1.0])
    point_cam = ray * depth[v, u]
    point_world = np.linalg.inv(m) @ np.append(point_cam, 1.0)
    # back-projected truth depth lands on the mesh: cast the same ray and compare
    from ofs_mission.sitl.render.raycast import Renderer

    r = Renderer(scene.mesh, scene.textures)
    c = np.array(entry["position_m"])
    d = (point_world[:3] - c) / np.linalg.norm(point_world[:3] - c)
    t, tri, _ = r.cast(np.hstack([c, d])[None].astype(np.float32))
    assert tri[0] >= 0 and t[0] == pytest.approx(np.linalg.norm(point_world[:3] - c), rel=1e-4)


def test_capture_truth_maps_are_the_renderers_maps_losslessly(world, capture):
    _, scene, mission = world
    out, _ = capture
    from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
    from ofs_mission.sitl.render.raycast import Lighting, Renderer

    entry = json.loads((out / "truth" / "poses.json").read_text())["images"][7]
    pose = CameraPose(position_m=tuple(entry["position_m"]), heading_deg=entry["heading_deg"],
                      pitch_deg=entry["pitch_deg"])
    frame = Renderer(scene.mesh, scene.textures).render(PinholeCamera.from_profile(mission.camera, width_px=160),
                                                        pose, Lighting())
    with np.load(out / "truth" / entry["maps"]) as z:
        assert sorted(z.files) == ["depth_m", "material", "normal", "sunlit", "triangle"]
        assert np.array_equal(z["depth_m"], frame.depth_m) and z["depth_m"].dtype == np.float32
        assert np.array_equal(z["triangle"], frame.triangle) and np.array_equal(z["material"], frame.material)
        assert np.array_equal(z["sunlit"], frame.sunlit) and z["sunlit"].dtype == np.bool_
        assert z["normal"].dtype == np.int8 and np.array_equal(z["normal"], np.round(frame.normal * 127))


def test_capture_from_flight_log_matches_legs(world, tmp_path):
    root, scene, mission = world
    planned = shots_from_mission(mission)[::9]
    path = tmp_path / "flight.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "lat_deg", "lon_deg", "alt_m", "heading_deg", "gimbal_pitch_deg", "event"])
        for s in planned:
            w.writerow([s.time_s - 0.5, s.lat_deg, s.lon_deg, s.alt_rel_m, s.heading_deg, s.gimbal_pitch_deg, ""])
            w.writerow([s.time_s, s.lat_deg + 2e-6, s.lon_deg, s.alt_rel_m + 0.2, s.heading_deg, s.gimbal_pitch_deg,
                        "photo"])
    shots = shots_from_flight(path, mission)
    assert [(s.leg, s.photo_index) for s in shots] == [(p.leg, p.photo_index) for p in planned]
    assert [s.sortie for s in shots] == [p.sortie for p in planned]
    out = tmp_path / "cap"
    assert main(["sim", "capture", str(root / "mission.json"), "--scene", str(root / "scene"), "--flight",
                 str(path), "--width", "96", "--no-truth-maps", "--motion-blur", "-o", str(out)]) == 0
    manifest = load_captures(out / "captures.json")
    assert len(manifest.records) == len(planned)
    assert [r.leg for r in manifest.records] == [p.leg for p in planned]
    assert not list((out / "truth").glob("*.npz"))


def test_capture_bad_inputs_are_one_line_errors(world, tmp_path, capsys):
    root, _, _ = world
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,lat_deg,lon_deg,alt_m\n0,47,8,60\n")
    out = tmp_path / "cap"
    args = ["sim", "capture", str(root / "mission.json"), "--scene", str(root / "scene"), "-o", str(out)]
    assert main(args + ["--flight", str(bad)]) == 2
    assert "missing column(s) heading_deg, gimbal_pitch_deg, event" in capsys.readouterr().err
    assert main(["sim", "capture", str(root / "mission.json"), "--scene", str(tmp_path), "-o", str(out)]) == 2
    assert main(args + ["--scale", "7"]) == 2
    assert main(args + ["--sun", "90"]) == 2
    far = plan_survey(load_area({"type": "Polygon", "coordinates": [[[8.0, 46.0], [8.001, 46.0], [8.001, 46.001],
                                                                      [8.0, 46.001], [8.0, 46.0]]]}),
                      load_camera("mini4pro"), PlanSettings(altitude_m=60))
    save_mission(far, tmp_path / "far.json")
    assert main(["sim", "capture", str(tmp_path / "far.json"), "--scene", str(root / "scene"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "outside the scene" in err and "Traceback" not in err
    assert not out.exists()


FORKED_RUN = """
import json, sys
from dataclasses import replace
from pathlib import Path
from ofs_mission.mission import load_mission
from ofs_mission.sitl.capture.shots import shots_from_mission
from ofs_mission.sitl.capture.simulate import CaptureOptions, pool_context, simulate_captures
from ofs_mission.sitl.scene.io import load_scene
root = Path(sys.argv[1])
scene, mission = load_scene(root / "scene"), load_mission(root / "mission.json")
shots = shots_from_mission(mission)[20:26]
before = pool_context().get_start_method()
warm = "numba.np.arraymath" in sys.modules and "dash" not in sys.modules  # numba registries in, no viewer
base = CaptureOptions(width_px=96, truth_maps=False)
two = simulate_captures(mission, scene, shots, root / "fork2", replace(base, workers=2))
one = simulate_captures(mission, scene, shots, root / "fork1", replace(base, workers=1))
print(json.dumps({"before": before, "warm": warm, "after": pool_context().get_start_method(),
                  "same": [r.sha256 for r in one.manifest.records] == [r.sha256 for r in two.manifest.records]}))
"""


def test_capture_fresh_process_forks_its_workers_and_writes_the_same_images(world):
    import subprocess
    import sys

    root, _, _ = world
    out = subprocess.run([sys.executable, "-c", FORKED_RUN, str(root)], capture_output=True, text=True, timeout=300,
                         check=True).stdout
    doc = json.loads(out.strip().splitlines()[-1])
    # nothing rendered yet: fork (children inherit open3d without its plotly viewer and numba's typing
    # registries, ~0.3 CPU-s each otherwise); once a scene exists here: spawn
    assert doc == {"before": "fork", "warm": True, "after": "spawn", "same": True}


def test_capture_worker_pool_writes_the_same_images(world, tmp_path):
    _, scene, mission = world
    shots = shots_from_mission(mission)[20:26]
    base = CaptureOptions(width_px=96, truth_maps=False)
    one = simulate_captures(mission, scene, shots, tmp_path / "one", replace(base, workers=1))
    two = simulate_captures(mission, scene, shots, tmp_path / "two", replace(base, workers=2))
    assert [r.sha256 for r in one.manifest.records] == [r.sha256 for r in two.manifest.records]
    assert one.manifest == two.manifest


def test_capture_flight_log_clock_restarting_per_sortie_stays_monotonic(world, tmp_path):
    _, _, mission = world
    planned = shots_from_mission(mission)[:4]
    path = tmp_path / "restart.csv"
    rows = ["time_s,lat_deg,lon_deg,alt_m,heading_deg,gimbal_pitch_deg,event"]
    for k, s in enumerate(planned):
        t = 10.0 + 2 * (k % 2)  # two "sorties", each starting its clock at 10 s
        rows.append(f"{t},{s.lat_deg},{s.lon_deg},{s.alt_rel_m},{s.heading_deg},{s.gimbal_pitch_deg},photo")
    path.write_text("\n".join(rows) + "\n")
    times = [s.time_s for s in shots_from_flight(path, mission)]
    assert times[0] == 10.0 and times[1] == 12.0 and times[2] > times[1] and times[3] == times[2] + 2.0
