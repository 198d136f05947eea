"""Regions from a point cloud: radius from spacing, PCA shape, confidence stats, chunk merge, JSON, PLY."""

import json

import numpy as np
import pytest

from ofs_mission.quality import regions_io
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.regions import RegionOptions, build_regions, local_radius, merge_chunks


def plane(spacing: float, n: int = 20) -> np.ndarray:
    x, y = np.meshgrid(np.arange(n) * spacing, np.arange(n) * spacing)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def test_radius_follows_spacing_and_is_clamped():
    opts = RegionOptions(k_neighbours=4, radius_scale=2.0, min_radius_m=0.5, max_radius_m=4.0)
    # on a square grid the 4th neighbour sits one spacing away: radius = 2 × spacing
    assert np.median(local_radius(plane(1.0), opts)) == pytest.approx(2.0)
    assert local_radius(plane(0.1), opts).max() == pytest.approx(0.5)  # 0.2 m clamped up
    assert local_radius(plane(5.0), opts).min() == pytest.approx(4.0)  # 10 m clamped down


def test_regions_cover_a_plane_with_flat_pca_shape_and_stats():
    pts = plane(0.5)
    conf = np.linspace(0.0, 1.0, len(pts))
    rs = build_regions(pts, conf, options=RegionOptions(k_neighbours=4))  # radius 1 m
    # interior seeds: 4th neighbour at 0.5 m → 1 m; the corner seed's 4th neighbour is 1 m away → 2 m
    assert min(r.radius_m for r in rs.regions) == pytest.approx(1.0)
    covered = np.unique(np.concatenate(rs.members))
    assert len(covered) == len(pts)  # every point belongs to some region
    first = rs.regions[0]
    assert first.centre_m == tuple(pts[-1])  # the most confident point seeds first
    assert first.normal == pytest.approx((0, 0, 1))  # PCA normal of a plane, oriented up
    assert first.eigenvalues_m2[2] == pytest.approx(0.0, abs=1e-12)
    # an interior seed holds the full disc i² + j² ≤ 4 (13 points): isotropic in-plane, λ1 = λ2 = Σi²/13 = (6·1 + 2·4)/13 × 0.25 m²
    disc = next(r for r in rs.regions if r.point_count == 13)
    assert disc.eigenvalues_m2 == pytest.approx((14 / 13 * 0.25, 14 / 13 * 0.25, 0.0), abs=1e-12)
    assert disc.shape_features() == pytest.approx((0.0, 1.0, 0.0), abs=1e-9)
    member_conf = conf[rs.members[0]]
    assert first.confidence.mean == pytest.approx(member_conf.mean())
    assert first.confidence.min == pytest.approx(member_conf.min())
    assert first.point_count == len(rs.members[0])
    # the corner seed (radius 2 m on a 0.5 m grid) holds the quarter disc i² + j² ≤ 16: 5+4+4+3+1 points
    assert first.radius_m == pytest.approx(2.0) and first.point_count == 17


def test_given_normals_win_and_pca_normals_face_the_viewpoint():
    pts = plane(0.5)
    down = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    assert build_regions(pts, np.ones(len(pts)), normals=down).regions[0].normal == pytest.approx((0, 0, -1))
    below = np.array([[5.0, 5.0, -20.0]])
    assert build_regions(pts, np.ones(len(pts)), viewpoints=below).regions[0].normal == pytest.approx((0, 0, -1))


def test_duplicates_across_overlapping_chunks_merge():
    pts = plane(0.5)
    opts = RegionOptions(radius_scale=2.1)  # radii off the grid's distances: no boundary ties
    a = build_regions(pts, np.ones(len(pts)), chunk=0, options=opts)
    b = build_regions(pts + [0.05, 0.0, 0.0], np.ones(len(pts)), chunk=1, options=opts)  # same surface, a little off
    far = build_regions(pts + [100.0, 0.0, 0.0], np.ones(len(pts)), chunk=2, options=opts)
    assert len(a) == len(b) == len(far)
    merged = merge_chunks([a, b, far], opts)
    assert len(merged) == len(a) + len(far)
    assert sum(len(r.merged_ids) for r in merged.regions) == len(b)
    assert {r.chunk for r in merged.regions if r.merged_ids} <= {0, 1}
    # regions of the same chunk never merge, however close
    assert len(merge_chunks([a, a], opts)) == 2 * len(a)


def test_bad_clouds_raise_one_line_errors():
    with pytest.raises(QualityError, match="confidence must have shape"):
        build_regions(np.zeros((5, 3)), np.zeros(4))
    with pytest.raises(QualityError, match="non-empty"):
        build_regions(np.zeros((0, 3)), np.zeros(0))


def test_json_round_trip_schema_and_unknown_keys(tmp_path):
    pts = plane(0.5, 10)
    rs = build_regions(pts, np.linspace(0, 1, len(pts)))
    doc = regions_io.to_dict(rs, frame="local ENU")
    doc["regions"][0]["note"] = "kept"
    back = regions_io.from_dict(json.loads(json.dumps(doc)))
    assert back.regions == rs.regions
    assert regions_io.to_dict(back, frame="local ENU") == doc
    regions_io.save_regions(back, tmp_path / "regions.json")
    assert regions_io.load_regions(tmp_path / "regions.json").regions[0].extra == {"note": "kept"}
    doc["regions"][1]["radius_m"] = -1
    with pytest.raises(QualityError, match="regions/1/radius_m"):
        regions_io.from_dict(doc)
    doc["regions"][1] = dict(doc["regions"][0])
    with pytest.raises(QualityError, match="appears twice"):
        regions_io.from_dict(doc)
    with pytest.raises(QualityError, match="not an ofs.regions/1"):
        regions_io.from_dict({"schema": "ofs.targets/1"})


def test_centres_ply_reads_back_in_open3d(tmp_path):
    import open3d as o3d

    pts = plane(0.5, 10)
    rs = build_regions(pts, np.ones(len(pts)))
    colours = np.tile([255, 0, 0], (len(rs), 1))
    regions_io.write_centres_ply(tmp_path / "regions.ply", rs, colours)
    cloud = o3d.io.read_point_cloud(str(tmp_path / "regions.ply"))
    np.testing.assert_allclose(np.asarray(cloud.points), rs.centres())
    np.testing.assert_allclose(np.asarray(cloud.normals), rs.normals(), atol=1e-6)
    np.testing.assert_allclose(np.asarray(cloud.colors), np.tile([1.0, 0, 0], (len(rs), 1)))
