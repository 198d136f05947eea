"""``ofs assess`` on a partial upload of a small rendered survey: geometry → quality → targets → a mission."""

from __future__ import annotations

import io
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from ofs_mission.cli import main
from ofs_mission.mission import load_mission

REMOVED = 10  # the last frames of the sortie have not arrived yet


def _partial_upload(cap: Path, dst: Path) -> Path:
    """The capture folder as it looks mid-flight: every record listed, the last frames missing, one half-copied."""
    shutil.copytree(cap, dst, ignore=shutil.ignore_patterns("truth"))
    records = json.loads((dst / "captures.json").read_text())["records"]
    for rec in records[-REMOVED:]:
        (dst / rec["file_name"]).unlink()
    half = dst / records[0]["file_name"]
    half.write_bytes(half.read_bytes()[: half.stat().st_size // 2])  # still being copied: no JPEG end marker
    return dst


@pytest.fixture(scope="module")
def assessed(tiny_field_world, tiny_quality_model, tmp_path_factory):
    root, _, mission, cap = tiny_field_world
    work = tmp_path_factory.mktemp("assess")
    partial = _partial_upload(cap, work / "partial")
    out = work / "out"
    assert main(["assess", str(partial), "--mission", str(mission), "-o", str(out), "--model",
                 str(tiny_quality_model), "--targets", "12", "--max-images", "60"]) == 0
    return partial, out, json.loads((out / "assess.json").read_text())


def test_assesses_only_the_frames_that_arrived(assessed):
    partial, out, doc = assessed
    listed = len(json.loads((partial / "captures.json").read_text())["records"])
    geo = json.loads((out / "geometry" / "geometry.json").read_text())
    assert doc["counts"]["frames_listed"] == listed == 87
    assert doc["counts"]["frames_arrived"] == geo["image_count"] == listed - REMOVED - 1
    assert geo["captures"] == str(partial.resolve())  # ofs recon register finds the images there
    assert doc["counts"]["images_registered"] == geo["registered"] >= 0.7 * (listed - REMOVED - 1)
    assert set(doc["timings_s"]) == {"inputs", "geometry", "quality", "targets", "reacquisition", "outputs"}
    assert doc["versions"]["pycolmap"] and doc["settings"]["limits"]["max_images"] == 60
    assert not [p for p in out.parent.iterdir() if ".staging-" in p.name] and not (out / ".work").exists()


def test_targets_are_the_worst_regions_facing_their_cameras(assessed):
    from ofs_mission.reacq.grouping import merge_duplicates
    from ofs_mission.reacq.targets import load_targets

    _, out, doc = assessed
    chosen = load_targets(out / "targets.json")
    predicted = load_targets(out / "quality" / "targets.json")
    kept, _ = merge_duplicates(predicted.regions)
    assert len(chosen.regions) == min(12, len(kept)) == doc["counts"]["targets"]
    ids = {r.id for r in chosen.regions}
    rest = [r.error for r in kept if r.id not in ids]
    assert min(r.error for r in chosen.regions) >= max(rest, default=0.0)
    assert [r.extra["rank"] for r in chosen.regions] == list(range(1, len(chosen.regions) + 1))
    geo = json.loads((out / "geometry" / "geometry.json").read_text())
    cams = np.array([e["centre_m"] for e in geo["images"] if e["registered"]])
    for r in chosen.regions:  # every target normal points to the side some camera saw it from
        assert ((cams - np.array(r.enu_m)) @ np.array(r.normal)).max() > 0


def test_reacquisition_mission_and_its_exports(assessed):
    from ofs_mission.adapters.export import export_files

    _, out, doc = assessed
    mission = load_mission(out / "mission.json")
    assert {leg.kind for leg in mission.legs} == {"reacquisition"}
    assert 0 < mission.summary.image_count <= 60 == doc["settings"]["limits"]["max_images"]
    assert doc["counts"]["reacq_images"] == mission.summary.image_count
    written = {p.name: p.read_bytes() for p in (out / "export").iterdir()}
    expected = dict(f for fmt in ("dji-json", "kmz", "plan") for f in export_files(mission, fmt))
    assert set(written) == set(expected)
    for name, data in written.items():  # the mission file exports to the same files (a KMZ stamps its time)
        assert _without_times(name, data) == _without_times(name, expected[name]), name
    dji = json.loads(written["reacquisition.dji.json"])
    assert dji["schema"] == "ofs.dji-mission/1"
    kmzs = [n for n in written if n.endswith(".kmz")]
    plans = [n for n in written if n.endswith(".plan")]
    assert len(plans) == mission.summary.sortie_count and len(kmzs) >= mission.summary.sortie_count
    with zipfile.ZipFile(io.BytesIO(written[kmzs[0]])) as z:
        assert "wpmz/template.kml" in z.namelist()
    assert json.loads(written[plans[0]])["fileType"] == "Plan"


def _without_times(name: str, data: bytes) -> object:
    if not name.endswith(".kmz"):
        return data
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return {n: [line for line in z.read(n).decode().splitlines() if "Time>" not in line] for n in z.namelist()}


def test_points_carry_the_nearest_region_error(assessed):
    import open3d as o3d

    from ofs_mission.assess.outputs import PLY_DTYPE
    from ofs_mission.quality.outputs import error_colours
    from ofs_mission.reacq.targets import load_targets

    _, out, doc = assessed
    raw = (out / "points.ply").read_bytes()
    data = np.frombuffer(raw[raw.index(b"end_header\n") + 11:], PLY_DTYPE)
    pcd = o3d.io.read_point_cloud(str(out / "points.ply"))
    xyz = np.column_stack([data["x"], data["y"], data["z"]])
    assert len(data) == len(pcd.points) == doc["counts"]["points"]
    assert np.allclose(np.asarray(pcd.points), xyz)
    predicted = load_targets(out / "quality" / "targets.json").arrays()
    _, nearest = cKDTree(predicted["pos"]).query(xyz)
    assert np.allclose(data["predicted_error"], predicted["error"][nearest], atol=1e-6)
    rgb = np.column_stack([data["red"], data["green"], data["blue"]])
    assert np.array_equal(rgb, error_colours(data["predicted_error"]))


def test_markers_put_each_target_at_its_place(assessed):
    from ofs_mission.reacq.targets import load_targets

    _, out, _ = assessed
    targets = load_targets(out / "targets.json")
    markers = json.loads((out / "markers.geojson").read_text())["features"]
    frame = targets.origin.frame()
    assert len(markers) == len(targets.regions)
    for m, r in zip(markers, targets.regions, strict=True):
        lon, lat, h = m["geometry"]["coordinates"]
        x, y = frame.to_local(lon, lat)
        assert np.hypot(x - r.enu_m[0], y - r.enu_m[1]) < 0.01 and h == pytest.approx(r.enu_m[2], abs=1e-3)
        assert m["properties"]["predicted_error"] == pytest.approx(r.error, abs=1e-4)
    assert (out / "assess.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "assess.png").stat().st_size > 20_000


def _err(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def test_too_few_frames_is_one_line_and_no_output(tiny_field_world, tiny_quality_model, tmp_path, capsys):
    _, _, mission, cap = tiny_field_world
    few = tmp_path / "few"
    shutil.copytree(cap, few, ignore=shutil.ignore_patterns("truth", "*.JPG"))
    first = json.loads((cap / "captures.json").read_text())["records"][:2]
    for rec in first:
        shutil.copyfile(cap / rec["file_name"], few / rec["file_name"])
    out = tmp_path / "out"
    code = main(["assess", str(few), "--mission", str(mission), "-o", str(out), "--model", str(tiny_quality_model)])
    assert code == 2
    assert _err(capsys) == [f"error: {few}: 2 of 87 listed frames have arrived; an assessment needs at least 3"]
    assert not out.exists() and not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


@pytest.mark.parametrize("args, message", [
    (["--max-images", "0"], "error: max images must be a positive integer"),
    (["--model", "/nonexistent/model.pt"], "error: --model /nonexistent/model.pt: no such file"),
])
def test_bad_options_are_one_line(tiny_field_world, tmp_path, capsys, args, message):
    _, _, mission, cap = tiny_field_world
    out = tmp_path / "out"
    assert main(["assess", str(cap), "--mission", str(mission), "-o", str(out), *args]) == 2
    assert _err(capsys) == [message] and not out.exists()


def test_refuses_to_replace_an_assessment_without_force(assessed, tiny_field_world, capsys):
    _, out, _ = assessed
    _, _, mission, cap = tiny_field_world
    before = (out / "assess.json").read_bytes()
    assert main(["assess", str(cap), "--mission", str(mission), "-o", str(out)]) == 2
    assert _err(capsys)[0].startswith(f"error: {out} already holds") and (out / "assess.json").read_bytes() == before
