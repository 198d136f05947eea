"""The renderer against geometry worked out by hand: a 10 m box on a ground plane."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from shapely.geometry import MultiPoint, Point

from ofs_mission.geo.footprint import camera_axes
from ofs_mission.sitl.capture.sensor import SensorModel, develop, image_motion_px
from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
from ofs_mission.sitl.render.raycast import Lighting, Renderer
from ofs_mission.sitl.scene.materials import make_textures, material_id
from ofs_mission.sitl.scene.mesh import Box, MeshBuilder

CAMERA = PinholeCamera(width_px=320, height_px=240, fx_px=200.0, fy_px=200.0, cx_px=160.0, cy_px=120.0)
BOX = Box(-5.0, -5.0, 5.0, 5.0, 0.0, 10.0)
ROOF, WALL, GROUND = material_id("concrete"), material_id("plaster"), material_id("asphalt")


@pytest.fixture(scope="module")
def renderer() -> Renderer:
    mb = MeshBuilder()
    mb.ground_rect(-200, -200, 200, 200, GROUND)
    mb.box(BOX, WALL, ROOF)
    return Renderer(mb.build(), make_textures(0))


def _project(point: np.ndarray, centre: np.ndarray, heading: float, pitch: float,
             cam: PinholeCamera = CAMERA) -> tuple[float, float]:
    """Independent pinhole projection from the planner's camera axes."""
    forward, right, up = camera_axes(heading, pitch)
    rel = np.asarray(point, float) - centre
    z = rel @ forward
    return (cam.cx_px + cam.fx_px * (rel @ right) / z, cam.cy_px + cam.fy_px * (rel @ -up) / z)


# non-square pixels and an off-centre principal point: fx ≠ fy, (cx, cy) ≠ the image centre
ANISO = PinholeCamera(width_px=320, height_px=240, fx_px=200.0, fy_px=150.0, cx_px=150.0, cy_px=130.0)


def test_capture_render_non_square_pixels(renderer):
    frame = renderer.render(ANISO, CameraPose(position_m=(0.0, 0.0, 50.0), heading_deg=0.0, pitch_deg=-90.0),
                            Lighting())
    roof = frame.material == ROOF
    # roof 10 m wide at 40 m depth: fx·10/40 = 50 px across (u 125 … 175), fy·10/40 = 37.5 px down
    # (v 111.25 … 148.75: 38 pixel centres), around (cx, cy) = (150, 130)
    cols, rows = np.flatnonzero(roof.any(axis=0)), np.flatnonzero(roof.any(axis=1))
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (125, 174, 111, 148)
    assert int(roof[130].sum()) == 50 and int(roof[:, 150].sum()) == 38
    assert np.allclose(frame.depth_m[roof], 40.0, atol=1e-3)


@pytest.mark.parametrize(("position", "heading", "pitch"), [((0.0, 0.0, 50.0), 0.0, -90.0),
                                                            ((3.0, -60.0, 40.0), 10.0, -30.0),
                                                            ((-40.0, 25.0, 60.0), 245.0, -55.0)])
def test_camera_pose_project_matches_the_hand_projection(position, heading, pitch):
    pose = CameraPose(position_m=position, heading_deg=heading, pitch_deg=pitch)
    corners = np.array([(x, y, z) for x in (BOX.x0, BOX.x1) for y in (BOX.y0, BOX.y1) for z in (BOX.z0, BOX.z1)])
    uv, depth = pose.project(ANISO, corners)
    forward, _, _ = camera_axes(heading, pitch)
    for c, got, d in zip(corners, uv, depth, strict=True):
        assert tuple(got) == pytest.approx(_project(c, np.array(position), heading, pitch, ANISO), abs=1e-9)
        assert d == pytest.approx(float((c - np.array(position)) @ forward), abs=1e-9)
    if pitch == -90.0:  # roof corner NE (5, 5, 10) from 50 m: 40 m deep, u = 150 + 200·5/40, v = 130 − 150·5/40
        ne = int(np.flatnonzero((corners == [5.0, 5.0, 10.0]).all(axis=1))[0])
        assert tuple(uv[ne]) == pytest.approx((175.0, 111.25), abs=1e-9) and depth[ne] == pytest.approx(40.0)


def test_capture_render_nadir_box_roof_edges_within_one_pixel(renderer):
    frame = renderer.render(CAMERA, CameraPose(position_m=(0.0, 0.0, 50.0), heading_deg=0.0, pitch_deg=-90.0),
                            Lighting())
    roof = frame.material == ROOF
    # roof at 40 m depth: ±5 m → ±25 px around the centre, north up, east right
    ne = _project(np.array([5.0, 5.0, 10.0]), np.array([0.0, 0.0, 50.0]), 0.0, -90.0)
    assert ne == pytest.approx((185.0, 95.0), abs=1e-9)
    assert abs(int(roof[120].sum()) - 50) <= 1 and abs(int(roof[:, 160].sum()) - 50) <= 1
    for (cx, cy) in [(185, 95), (135, 95), (135, 145), (185, 145)]:
        inward = (cx - 2 if cx > 160 else cx + 1, cy + 1 if cy < 120 else cy - 2)
        outward = (cx + 1 if cx > 160 else cx - 2, cy - 2 if cy < 120 else cy + 1)
        assert roof[inward[1], inward[0]] and not roof[outward[1], outward[0]]
    assert np.allclose(frame.depth_m[roof], 40.0, atol=1e-3)
    ground = frame.material == GROUND
    assert np.allclose(frame.depth_m[ground], 50.0, atol=1e-3)
    assert np.allclose(frame.normal[roof], [0, 0, 1])


def test_capture_render_oblique_silhouette_and_ground_depth(renderer):
    centre, heading, pitch = np.array([3.0, -60.0, 40.0]), 10.0, -30.0
    frame = renderer.render(CAMERA, CameraPose(position_m=tuple(centre), heading_deg=heading, pitch_deg=pitch),
                            Lighting())
    corners = [(x, y, z) for x in (BOX.x0, BOX.x1) for y in (BOX.y0, BOX.y1) for z in (BOX.z0, BOX.z1)]
    hull = MultiPoint([_project(np.array(c), centre, heading, pitch) for c in corners]).convex_hull
    box_mask = np.isin(frame.material, [ROOF, WALL])
    checked = 0
    for v in range(CAMERA.height_px):
        for u in range(CAMERA.width_px):
            p = Point(u + 0.5, v + 0.5)
            if hull.exterior.distance(p) > 1.0:
                assert box_mask[v, u] == hull.contains(p), (u, v)
                checked += 1
    assert checked > 0.9 * CAMERA.width_px * CAMERA.height_px and box_mask.sum() > 1000
    forward, right, up = camera_axes(heading, pitch)
    vv, uu = np.nonzero(frame.material == GROUND)
    d = (forward[None] + ((uu + 0.5 - 160) / 200)[:, None] * right[None] - ((vv + 0.5 - 120) / 200)[:, None] * up[None])
    t = -centre[2] / d[:, 2]  # where the un-normalised ray meets z = 0; z-depth is t (forward has unit weight)
    assert np.allclose(frame.depth_m[vv, uu], t, rtol=1e-4)


def test_capture_render_shadow_is_darker_than_sun(renderer):
    sun = Lighting(sun_azimuth_deg=90.0, sun_elevation_deg=45.0)  # sun in the east: shadow 10 m to the west
    pose = CameraPose(position_m=(0.0, 0.0, 80.0), heading_deg=0.0, pitch_deg=-90.0)
    frame = renderer.render(CAMERA, pose, sun)

    def patch(x: float, y: float) -> tuple[float, bool]:
        u, v = _project(np.array([x, y, 0.0]), np.array(pose.position_m), 0.0, -90.0)
        sl = np.s_[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3]
        assert np.all(frame.material[sl] == GROUND)
        return float(frame.radiance[sl].mean()), bool(frame.sunlit[sl].all())

    shade, shade_lit = patch(-10.0, 0.0)
    sunny, sunny_lit = patch(10.0, 0.0)
    north, north_lit = patch(-10.0, 15.0)
    assert not shade_lit and sunny_lit and north_lit
    assert shade < 0.4 * sunny and shade < 0.4 * north
    no_shadows = renderer.render(CAMERA, pose, Lighting(sun_azimuth_deg=90.0, shadows=False))
    assert no_shadows.sunlit.sum() > frame.sunlit.sum()


def test_capture_render_barycentric_hits_lie_on_their_triangle(renderer):
    rng = np.random.default_rng(1)
    origins = np.column_stack([rng.uniform(-30, 30, (500, 2)), np.full(500, 60.0)]).astype(np.float32)
    dirs = np.tile(np.array([0.1, -0.05, -1.0], np.float32) / np.linalg.norm([0.1, -0.05, -1.0]), (500, 1))
    t, tri, bary = renderer.cast(np.hstack([origins, dirs]))
    assert np.all(tri >= 0)
    c = renderer.mesh.corners()[tri]
    p = (1 - bary[:, 0] - bary[:, 1])[:, None] * c[:, 0] + bary[:, 0:1] * c[:, 1] + bary[:, 1:2] * c[:, 2]
    assert np.allclose(p, origins + t[:, None] * dirs, atol=1e-3)


def test_capture_sky_where_nothing_is_hit(renderer):
    frame = renderer.render(CAMERA, CameraPose(position_m=(0.0, 0.0, 20.0), heading_deg=0.0, pitch_deg=0.0),
                            Lighting())
    top = frame.triangle[:100]
    assert np.all(top == -1) and np.all(np.isinf(frame.depth_m[:100])) and np.all(frame.material[:100] == 0)
    assert frame.radiance[:100, :, 2].mean() > frame.radiance[:100, :, 0].mean()  # blue sky


def test_capture_auto_exposure_normalises_and_jitter_is_applied():
    rng = np.random.default_rng(0)
    radiance = rng.uniform(0.1, 0.5, (60, 80, 3)).astype(np.float32)
    fixed = SensorModel(exposure_jitter_ev=0.0, white_balance_jitter=0.0, vignetting=0.0)
    a, info_a = develop(radiance, np.random.default_rng(1), fixed)
    b, info_b = develop(4.0 * radiance, np.random.default_rng(1), fixed)
    assert abs(float(a.mean()) - float(b.mean())) < 1.0 and info_a["gain"] == pytest.approx(4 * info_b["gain"])
    gains = [develop(radiance, np.random.default_rng(k), SensorModel())[1]["ev_error"] for k in range(200)]
    assert np.std(gains) == pytest.approx(0.25, rel=0.2)


def test_capture_motion_blur_direction_and_length():
    pose = CameraPose(position_m=(0.0, 0.0, 50.0), heading_deg=0.0, pitch_deg=-90.0)
    dx, dy = image_motion_px(pose.rotation_wc, np.array([0.0, 10.0, 0.0]), 0.1, 200.0, 50.0)
    assert dx == pytest.approx(0.0, abs=1e-9) and dy == pytest.approx(4.0)  # flying north: scene slides down
    img = np.zeros((20, 20, 3), np.float32)
    img[10, 10] = 1.0
    from ofs_mission.sitl.capture.sensor import motion_blur

    out = motion_blur(img, (0.0, 4.0))
    column = out[:, 10, 0]
    assert math.isclose(float(column.sum()), 1.0, rel_tol=1e-6) and np.count_nonzero(column) == 5


def test_capture_numba_fast_path_matches_numpy_reference():
    from ofs_mission.sitl.scene.world import generate_scene

    scene = generate_scene(5, (120.0, 120.0), "lakeside", max_height_m=50.0)
    fast = Renderer(scene.mesh, scene.textures, backend="numba")
    ref = Renderer(scene.mesh, scene.textures, backend="numpy")
    for heading, pitch in ((0.0, -90.0), (200.0, -40.0), (75.0, -15.0)):  # the last one sees the sky
        pose = CameraPose(position_m=(10.0, -70.0, 45.0), heading_deg=heading, pitch_deg=pitch)
        a, b = fast.render(CAMERA, pose, Lighting()), ref.render(CAMERA, pose, Lighting())
        assert np.array_equal(a.triangle, b.triangle)
        close = np.abs(a.radiance - b.radiance).max(axis=-1) < 1e-3
        assert close.mean() > 0.999  # a handful of shadow-edge / texel-boundary pixels may differ
        assert np.mean(a.sunlit == b.sunlit) > 0.999
    rad = a.radiance
    img_a, info_a = develop(rad, np.random.default_rng(4), SensorModel(), backend="numba")
    img_b, info_b = develop(rad, np.random.default_rng(4), SensorModel(), backend="numpy")
    assert info_a == info_b and np.abs(img_a.astype(int) - img_b).max() <= 1


def test_capture_water_mirrors_the_building_only_with_reflections():
    water = material_id("water")
    mb = MeshBuilder()
    mb.ground_rect(-200, -200, 200, 200, water)
    mb.box(Box(-10.0, 20.0, 10.0, 30.0, 0.0, 40.0), material_id("brick"), ROOF)
    r = Renderer(mb.build(), make_textures(0))
    pose = CameraPose(position_m=(0.0, -40.0, 20.0), heading_deg=0.0, pitch_deg=-20.0)
    on = r.render(CAMERA, pose, Lighting(sun_azimuth_deg=180.0))
    off = r.render(CAMERA, pose, replace(Lighting(sun_azimuth_deg=180.0), reflections=False))
    changed = np.abs(on.radiance - off.radiance).max(axis=-1) > 1e-3
    assert changed.sum() > 500 and np.all(on.material[changed] == water)
    # the mirrored brick is redder than the mirrored sky
    assert on.radiance[changed][:, 0].mean() > off.radiance[changed][:, 0].mean()


OPEN3D_ALONE = """
import json, sys
import numpy as np
from ofs_mission.sitl.render.raycast import import_open3d
o3d = import_open3d()
scene = o3d.t.geometry.RaycastingScene()
scene.add_triangles(o3d.core.Tensor(np.array([[0, 0, 0], [4, 0, 0], [0, 4, 0]], np.float32)),
                    o3d.core.Tensor(np.array([[0, 1, 2]], np.uint32)))
hit = scene.cast_rays(o3d.core.Tensor(np.array([[1, 1, 2.5, 0, 0, -1]], np.float32)))["t_hit"].numpy()
try:
    o3d.visualization.draw_plotly([])
    viewer = "ran"
except RuntimeError as exc:
    viewer = str(exc)
print(json.dumps({"t": float(hit[0]), "dash": "dash" in sys.modules, "plotly": "plotly" in sys.modules,
                  "viewer": viewer}))
"""


def test_capture_open3d_loads_without_its_plotly_viewer():
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", OPEN3D_ALONE], capture_output=True, text=True, timeout=120,
                         check=True).stdout
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["t"] == pytest.approx(2.5) and not doc["dash"] and not doc["plotly"]
    assert "import_open3d" in doc["viewer"]
