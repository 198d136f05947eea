"""Region–view association on truth geometry: a box occludes part of a wall from a camera behind it."""

import numpy as np
import pytest

from ofs_mission.captures import CaptureRecord
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.quality.association import AssociationOptions, associate
from ofs_mission.quality.depth import MeshDepth, depth_from_points
from ofs_mission.quality.regions import RegionOptions, build_regions
from ofs_mission.quality.views import View
from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera


def segment_hits_box(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Slab test: does the segment a→b pass through the axis-aligned box [lo, hi]?"""
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - a) / d, (hi - a) / d
    t_near = np.nanmax(np.minimum(t0, t1))
    t_far = np.nanmin(np.maximum(t0, t1))
    return bool(t_near <= t_far and t_far >= 0 and t_near <= 1)


def wall_regions(points):
    normals = np.tile([1.0, 0.0, 0.0], (len(points), 1))
    return build_regions(points, np.ones(len(points)), normals=normals, options=RegionOptions(radius_scale=1.1))


def test_view_projection_matches_the_renderer_and_the_record_convention():
    pts = np.array([[5.0, 3.0, 0.0], [-2.0, 10.0, 1.0]])
    view = View.from_angles("a", (1.0, 2.0, 40.0), 30.0, -60.0, width_px=320, height_px=240, fx_px=250.0)
    cam = PinholeCamera(width_px=320, height_px=240, fx_px=250.0, fy_px=250.0, cx_px=160.0, cy_px=120.0)
    uv_ref, z_ref = CameraPose(position_m=(1.0, 2.0, 40.0), heading_deg=30.0, pitch_deg=-60.0).project(cam, pts)
    uv, z = view.project(pts)
    np.testing.assert_allclose(uv, uv_ref, atol=1e-9)
    np.testing.assert_allclose(z, z_ref, atol=1e-9)
    frame = LocalFrame(origin_lat_deg=31.0, origin_lon_deg=121.0)
    lon, lat = frame.to_wgs84(1.0, 2.0)
    rec = CaptureRecord(id="a", file_name="a.jpg", timestamp_s=0.0, sortie=0, leg=0, lat_deg=float(lat),
                        lon_deg=float(lon), alt_m=40.0, alt_rel_m=40.0, heading_deg=30.0, gimbal_pitch_deg=-60.0,
                        gimbal_yaw_deg=30.0, camera_model="m", width_px=320, height_px=240, fx_px=250.0,
                        fy_px=250.0, cx_px=160.0, cy_px=120.0)
    np.testing.assert_allclose(View.from_record(rec, frame).project(pts)[0], uv_ref, atol=1e-6)


def test_mesh_depth_is_z_along_the_optical_axis(behind_box_view, scene_mesh):
    v, t = scene_mesh
    depth = MeshDepth(v, t).depth(behind_box_view)
    # the central pixel ray hits the box's far face x = 6: z = 30 − 6
    assert depth[60, 80] == pytest.approx(24.0, abs=1e-4)
    # a ray 60 px left of centre (y ≈ −8.9 m) misses the box and hits the wall x = 0: z = 30 (fronto-parallel)
    assert depth[60, 20] == pytest.approx(30.0, abs=1e-3)
    assert np.isinf(depth[2, 2])  # past the wall's end at y = −10: open sky


def test_hidden_wall_regions_get_no_views_from_behind_the_box(wall_points, behind_box_view, side_view, scene_mesh,
                                                             box_bounds):
    box_lo, box_hi = box_bounds
    regions = wall_regions(wall_points)
    v, t = scene_mesh
    mesh = MeshDepth(v, t)
    views = [behind_box_view, side_view]
    assoc = associate(regions, views, mesh.depth, AssociationOptions(min_footprint_px=2.0))
    centres = regions.centres()
    seen_behind = {int(r) for r in assoc.region[assoc.view == 0]}
    hidden = [i for i, c in enumerate(centres) if segment_hits_box(c, behind_box_view.centre, box_lo, box_hi)]
    in_image = behind_box_view.project(centres)[0]
    inside = (in_image[:, 0] >= 0) & (in_image[:, 0] < 160) & (in_image[:, 1] >= 0) & (in_image[:, 1] < 120)
    # clear of the shadow's edge by more than a region radius, so centre-pixel tests are unambiguous
    clear = [i for i in range(len(regions)) if inside[i] and i not in hidden and not any(
        segment_hits_box(centres[i] + d, behind_box_view.centre, box_lo, box_hi)
        for d in np.array([[0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]) * regions.regions[i].radius_m)]
    assert len(hidden) > 10 and len(clear) > 50
    assert seen_behind.isdisjoint(hidden)
    assert set(clear) <= seen_behind
    # the side camera looks past the box onto part of the hidden wall
    seen_side = {int(r) for r in assoc.region[assoc.view == 1]}
    assert seen_side & set(hidden)
    # per-region listing: rows sorted by region, boxes inside the image and as wide as the footprint
    some = next(iter(seen_side & set(hidden)))
    assert list(assoc.views_of(some)) == [1]
    row = assoc.rows_of(some)[0]
    u0, v0, u1, v1 = assoc.box[row]
    assert 0 <= u0 < u1 <= 160 and 0 <= v0 < v1 <= 120
    assert u1 - u0 == pytest.approx(assoc.footprint_px[row], abs=2.0)
    assert assoc.view_counts().sum() == len(assoc)


def test_point_zbuffer_and_footprint_and_backface_rules(wall_points, behind_box_view, box_bounds):
    box_lo, box_hi = box_bounds
    regions = wall_regions(wall_points)
    box_pts = np.array([[x, y, z] for x in np.arange(box_lo[0], box_hi[0] + 1e-9, 0.25)
                        for y in np.arange(box_lo[1], box_hi[1] + 1e-9, 0.25)
                        for z in np.arange(box_lo[2], box_hi[2] + 1e-9, 0.25)])
    depth = depth_from_points(behind_box_view, np.concatenate([wall_points, box_pts]), splat_px=2)
    assoc = associate(regions, [behind_box_view], [depth], AssociationOptions(min_footprint_px=2.0))
    centres = regions.centres()
    seen = set(assoc.region.tolist())
    hidden = {i for i, c in enumerate(centres) if segment_hits_box(c, behind_box_view.centre, box_lo, box_hi)}
    assert seen and seen.isdisjoint(hidden)
    # footprint: an interior seed's 8th neighbour is 0.5·√2 m away → radius 1.1·0.707 m; at z = 30 m with
    # f = 200 px its sphere spans 2 × 0.778 × 200 / 30 = 10.37 px (edge seeds have larger radii)
    assert assoc.footprint_px.min() == pytest.approx(2 * 1.1 * 0.5 * np.sqrt(2) * 200 / 30, rel=1e-6)
    np.testing.assert_allclose(assoc.depth_m, 30.0)
    np.testing.assert_allclose(assoc.footprint_px, 2 * regions.radii()[assoc.region] * 200 / 30)
    big = assoc.footprint_px.max()
    assert len(associate(regions, [behind_box_view], [depth], AssociationOptions(min_footprint_px=big + 0.01))) == 0
    # a camera behind the wall sees its back face: nothing passes the incidence rule
    back = View.from_angles("back", (-30.0, 0.0, 3.0), 90.0, 0.0, width_px=160, height_px=120, fx_px=200.0)
    assert len(associate(regions, [back], [np.full((120, 160), np.inf)])) == 0
