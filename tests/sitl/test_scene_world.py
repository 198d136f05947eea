"""Procedural scenes: determinism, contents, files on disk, surface samples, the ``ofs sim scene`` CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ofs_mission.cli import main
from ofs_mission.errors import SceneError
from ofs_mission.geo.area import load_area
from ofs_mission.sitl.scene.io import load_scene, load_surface_samples, write_scene
from ofs_mission.sitl.scene.materials import MATERIALS, make_textures, material_id
from ofs_mission.sitl.scene.world import generate_scene, scene_hash, surface_samples

SIZE = (120.0, 120.0)


@pytest.fixture(scope="module")
def scene():
    return generate_scene(7, SIZE, "block", max_height_m=60.0)


@pytest.fixture(scope="module")
def scene_dir(scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("scene")
    write_scene(scene, out, sample_spacing_m=1.5)
    return out


def test_scene_same_seed_same_hash_and_different_seeds_differ(scene):
    again = generate_scene(7, SIZE, "block", max_height_m=60.0)
    assert again.meta["hash"] == scene.meta["hash"] == scene_hash(again.mesh, again.textures)
    assert np.array_equal(again.mesh.vertices, scene.mesh.vertices)
    other = generate_scene(8, SIZE, "block", max_height_m=60.0)
    assert other.meta["hash"] != scene.meta["hash"]
    assert not np.array_equal(make_textures(1), make_textures(2))


@pytest.mark.parametrize("preset", ["block", "campus", "lakeside"])
def test_scene_presets_hold_buildings_trees_water_and_many_materials(preset):
    s = generate_scene(3, (200.0, 200.0), preset)
    assert len(s.meta["buildings"]) >= 4 and len(s.meta["trees"]) >= 5
    assert 5.0 <= s.meta["tallest_m"] <= 100.0
    present = set(np.unique(s.mesh.material).tolist())
    assert material_id("water") in present
    assert len(present) >= 9  # rich, weak, repetitive and view-dependent surfaces all appear
    assert present <= {m.id for m in MATERIALS}
    kinds = {b["kind"] for b in s.meta["buildings"]}
    assert len(kinds) >= 3


def test_scene_max_height_is_respected():
    s = generate_scene(4, (200.0, 200.0), "block", max_height_m=25.0)
    assert s.meta["tallest_m"] <= 25.0 + 1.6  # rooftop plant may stand on a 25 m roof
    assert float(s.mesh.vertices[:, 2].max()) <= 25.0 + 1.6


def test_scene_triangles_are_outward_and_non_degenerate(scene):
    areas = scene.mesh.areas()
    assert areas.min() > 1e-6
    normals = scene.mesh.normals()
    roofs = scene.mesh.material == material_id("roof_gravel")
    if roofs.any():
        assert np.all(normals[roofs][:, 2] > 0.99)  # flat roofs face the sky
    ground = np.isin(scene.mesh.material, [material_id("asphalt"), material_id("field")])
    assert np.allclose(normals[ground], [0, 0, 1])
    # walls: a step along the normal leaves the building the wall belongs to, a step against it enters it
    trees = np.isin(scene.mesh.material, [material_id("foliage"), material_id("bark")])
    walls = np.flatnonzero((np.abs(normals[:, 2]) < 0.01) & ~trees)  # a crown may reach into a building
    centres = scene.mesh.corners().mean(axis=1)[walls]
    out_pts, in_pts = centres + 0.05 * normals[walls], centres - 0.05 * normals[walls]
    on_building = np.zeros(len(walls), dtype=bool)
    outward = np.zeros(len(walls), dtype=bool)
    for box in scene.solids():
        mine = box.contains(centres, margin_m=1e-3)
        on_building |= mine
        outward |= mine & box.contains(in_pts) & ~box.contains(out_pts)
    assert on_building.sum() > 100  # the block scene has many building walls
    assert np.all(outward[on_building]), f"{int((~outward[on_building]).sum())} building walls face inward"


def test_scene_files_round_trip_and_area_is_plannable(scene, scene_dir):
    back = load_scene(scene_dir, verify=True)
    assert back.meta["hash"] == scene.meta["hash"]
    assert np.array_equal(back.mesh.triangles, scene.mesh.triangles)
    area = load_area(str(scene_dir / "area.geojson"))
    assert area.area_m2 == pytest.approx(SIZE[0] * SIZE[1], rel=1e-3)
    meta = json.loads((scene_dir / "scene.json").read_text())
    assert meta["schema"] == "ofs.scene/1" and meta["anchor"]["lat_deg"] == pytest.approx(47.3769)
    obj = (scene_dir / "scene.obj").read_text().splitlines()
    assert sum(1 for line in obj if line.startswith("f ")) == scene.mesh.triangle_count
    assert (scene_dir / "textures" / "brick.png").exists() and (scene_dir / "preview.png").exists()


def test_scene_surface_samples_ply_has_normals_and_no_hidden_points(scene, scene_dir):
    import open3d as o3d

    pcd = o3d.io.read_point_cloud(str(scene_dir / "surface_samples.ply"))
    pts, nrm = np.asarray(pcd.points), np.asarray(pcd.normals)
    samples = load_surface_samples(scene_dir)
    assert len(pts) == len(samples["points"]) > 3000
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-6)
    assert np.allclose(pts, samples["points"])
    x0, y0, x1, y1 = scene.extent_m
    assert pts[:, 0].min() >= x0 and pts[:, 0].max() <= x1 and pts[:, 1].min() >= y0 and pts[:, 1].max() <= y1
    for b in scene.solids():  # nothing inside a building (ground under it, shared walls)
        inside = ((pts[:, 0] > b.x0 + 0.05) & (pts[:, 0] < b.x1 - 0.05) & (pts[:, 1] > b.y0 + 0.05)
                  & (pts[:, 1] < b.y1 - 0.05) & (pts[:, 2] > b.z0 + 0.05) & (pts[:, 2] < b.z1 - 0.05))
        assert not inside.any()
    walls = np.abs(nrm[:, 2]) < 0.01
    assert walls.mean() > 0.1  # facades are part of the surface, not only the ground


def test_scene_sample_density_follows_spacing(scene):
    coarse = surface_samples(scene, 2.0)
    fine = surface_samples(scene, 1.0)
    assert len(fine["points"]) / len(coarse["points"]) == pytest.approx(4.0, rel=0.05)


def test_scene_bad_options_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(SceneError, match="preset"):
        generate_scene(1, SIZE, "downtown")
    out = tmp_path / "s"
    assert main(["sim", "scene", "--size", "10x10", "-o", str(out)]) == 2
    assert main(["sim", "scene", "--size", "big", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert not out.exists()
    with pytest.raises(SceneError, match="not a scene directory"):
        load_scene(tmp_path)


def test_scene_cli_writes_a_scene_dir(tmp_path, capsys):
    out = tmp_path / "scene"
    assert main(["sim", "scene", "--seed", "2", "--size", "80x60", "--preset", "campus",
                 "--anchor", "46.5,6.6,372", "--sample-spacing", "3", "-o", str(out)]) == 0
    s = load_scene(out, verify=True)
    assert s.meta["size_m"] == [80.0, 60.0] and s.ground_alt_amsl_m == 372.0
    assert "ofs plan" in capsys.readouterr().out
