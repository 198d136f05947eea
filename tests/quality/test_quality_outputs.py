"""targets.json is read by the reacquisition planner; PLY and PNG outputs; evaluation tables and ablation."""

import json

import numpy as np
import pytest
from PIL import Image

from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.evaluation import cumulative_ablation, mean_table, ranking_table
from ofs_mission.quality.outputs import error_colours, targets_document, write_error_map, write_error_ply, write_targets
from ofs_mission.quality.regions import build_regions
from ofs_mission.reacq.targets import SCHEMA_PATH, TargetSet

ORIGIN = {"lat_deg": 31.2, "lon_deg": 121.5, "alt_m": 4.0}


def regions():
    x, y = np.meshgrid(np.arange(10.0), np.arange(10.0))
    pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(100)])
    return build_regions(pts, np.full(100, 0.8))


def test_targets_file_validates_and_parses_in_reacq(tmp_path):
    import jsonschema

    rs = regions()
    err = np.linspace(-0.1, 1.2, len(rs))  # out-of-range predictions are clipped
    write_targets(tmp_path / "targets.json", rs, err, ORIGIN)
    doc = json.loads((tmp_path / "targets.json").read_text())
    jsonschema.validate(doc, json.loads(SCHEMA_PATH.read_text()))
    ts = TargetSet.from_dict(doc)
    assert len(ts.regions) == len(rs)
    arr = ts.arrays()
    np.testing.assert_allclose(arr["pos"], rs.centres())
    np.testing.assert_allclose(arr["radius"], rs.radii())
    assert ts.regions[0].error == 0.0 and ts.regions[-1].error == 1.0
    assert ts.regions[0].confidence == pytest.approx(0.8)
    with pytest.raises(QualityError):
        targets_document(rs, err[:-1], ORIGIN)


def test_error_ply_and_map(tmp_path):
    import open3d as o3d

    rs = regions()
    err = np.linspace(0, 1, len(rs))
    write_error_ply(tmp_path / "regions.ply", rs, err)
    colours = np.asarray(o3d.io.read_point_cloud(str(tmp_path / "regions.ply")).colors)
    np.testing.assert_allclose(colours * 255, error_colours(err), atol=0.5)
    assert not np.array_equal(colours[0], colours[-1])
    write_error_map(tmp_path / "map.png", rs, err)
    with Image.open(tmp_path / "map.png") as im:
        assert im.format == "PNG" and im.size[0] > 200


def test_ranking_table_and_cumulative_ablation():
    true = np.arange(10.0)
    t = ranking_table(true, {"perfect": true, "inverse": -true})
    assert t["perfect"] == {"recall": 1.0, "spearman": pytest.approx(1.0)}
    assert t["inverse"]["recall"] == 0.0
    assert mean_table([t, ranking_table(true, {"perfect": np.zeros(10), "inverse": -true})])["perfect"]["recall"] \
        == pytest.approx(0.6)  # (1 + 0.2) / 2
    # a score that reads image column 0, then geometry column 1: ablating each in turn loses what it carried
    desc = np.zeros((10, 2))
    geo = np.zeros((10, 3, 2))
    img = np.zeros((10, 3, 1))
    img[:, 0, 0] = true
    geo[:, 0, 1] = true

    def score(d, g, i):
        return i[:, 0, 0] + 0.1 * g[:, 0, 1]

    rows = cumulative_ablation(score, desc, geo, img, true, [("image", "image", [0]), ("geometry", "geometry", [1])])
    assert [r[0] for r in rows] == ["full", "w/o image", "w/o geometry"]
    assert rows[0][1] == 1.0 and rows[1][1] == 1.0 and rows[2][1] == pytest.approx(0.2)
    assert img[:, 0, 0].tolist() == true.tolist()  # the caller's arrays are not modified
