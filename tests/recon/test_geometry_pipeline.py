"""``ofs recon geometry`` / ``register`` end to end on a rendered 50-image survey, scored against truth."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pycolmap
import pytest

from ofs_mission.captures import CaptureManifest, load_captures, save_captures
from ofs_mission.cli import main
from ofs_mission.mission import load_mission
from ofs_mission.recon.geometry.evaluate import score_model, truth_poses
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.pipeline import run_geometry
from ofs_mission.recon.geometry.ply import read_points_ply
from ofs_mission.recon.geometry.priors import priors_from_manifest
from ofs_mission.sitl.capture.sensor import PoseNoise
from ofs_mission.sitl.capture.shots import shots_from_mission
from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
from ofs_mission.sitl.scene.io import write_scene
from ofs_mission.sitl.scene.world import generate_scene

OPTIONS = GeometryOptions(max_features=1024)
WITHHELD = (6, 15, 24, 33, 42)  # images left out of the base survey, registered later


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("geo_world")
    scene = generate_scene(7, (80.0, 80.0), "block", max_height_m=25.0)
    write_scene(scene, root / "scene", sample_spacing_m=2.0, preview=False)
    assert main(["plan", str(root / "scene" / "area.geojson"), "--altitude", "75", "--directions", "nadir,N,E",
                 "--oblique-pitch", "-55", "--front-overlap", "0.7", "--side-overlap", "0.45",
                 "-o", str(root / "plan")]) == 0
    mission = load_mission(root / "plan" / "mission.json")
    options = CaptureOptions(width_px=320, noise=replace(PoseNoise(), correlation_s=0.0), workers=1)
    simulate_captures(mission, scene, shots_from_mission(mission), root / "cap", options)
    return root, scene


def _subset(src: Path, dst: Path, keep: list[int]) -> Path:
    manifest = load_captures(src)
    dst.mkdir()
    records = tuple(manifest.records[i] for i in keep)
    for rec in records:
        shutil.copyfile(src / rec.file_name, dst / rec.file_name)
    save_captures(CaptureManifest(origin=manifest.origin, camera=manifest.camera, records=records,
                                  mission=manifest.mission), dst / "captures.json")
    return dst


@pytest.fixture(scope="module")
def base(world):
    root, _ = world
    n = len(load_captures(root / "cap").records)
    base_dir = _subset(root / "cap", root / "base", [i for i in range(n) if i not in WITHHELD])
    new_dir = _subset(root / "cap", root / "new", list(WITHHELD))
    run = run_geometry(base_dir, root / "geo_base", OPTIONS)
    return base_dir, new_dir, root / "geo_base", run.doc


@pytest.fixture(scope="module")
def chunked(world):
    root, _ = world
    run = run_geometry(root / "cap", root / "geo_chunks", replace(OPTIONS, chunk_images=30))
    return root / "geo_chunks", run.doc


def test_geometry_recovers_poses_and_points_against_truth(world, base):
    root, scene = world
    base_dir, _, out, doc = base
    manifest = load_captures(base_dir)
    rec = pycolmap.Reconstruction(out / "sparse" / "0")
    registered = {e["name"] for e in doc["images"] if e["registered"]}
    ply = read_points_ply(out / "points.ply")
    xyz = np.column_stack([ply["x"], ply["y"], ply["z"]])
    s = score_model(rec, root / "cap", manifest, scene, confidence=ply["confidence"], points=xyz,
                    registered=registered)
    truth = truth_poses(root / "cap", manifest.frame())
    priors = priors_from_manifest(manifest)
    prior_err = np.median([np.linalg.norm(p.centre - truth[p.name][0]) for p in priors])
    assert prior_err > 1.2  # 1.5 m GNSS noise: the priors alone are ~1.8 m off
    assert s.registered_fraction >= 0.9
    assert s.centre_error_median_m < 0.5 * prior_err
    assert s.rotation_error_median_deg < 0.5  # priors: 1° heading noise
    assert s.point_error_median_m < 0.4 and s.point_within_1m > 0.85
    assert s.confidence_spearman < -0.2  # confident points lie closer to the mesh (−0.31 measured)
    assert len(ply) == rec.num_points3D() == doc["points"]["count"] > 500


def test_geometry_outputs_are_consistent(base):
    base_dir, _, out, doc = base
    assert doc["schema"] == "ofs.geometry/1" and doc["backend"]["name"] == "colmap"
    assert doc["backend"]["versions"]["pycolmap"] == pycolmap.__version__
    assert set(doc["timings_s"]) >= {"features", "matching", "chunks", "merge", "write"}
    for chunk in doc["chunks"]:  # BA rounds run until the median camera moves < ba_converged_m, at most ba_rounds
        moves = chunk["stats"]["ba_median_move_m"]
        assert 1 <= chunk["stats"]["ba_rounds"] == len(moves) <= OPTIONS.ba_rounds
        assert moves[-1] < OPTIONS.ba_converged_m or len(moves) == OPTIONS.ba_rounds
        assert all(m >= OPTIONS.ba_converged_m for m in moves[:-1])
    manifest = load_captures(base_dir)
    assert doc["frame"]["origin_lat_deg"] == manifest.origin.lat_deg
    assert [e["name"] for e in doc["images"]] == [r.file_name for r in manifest.records]
    assert doc["pairs"] <= OPTIONS.pair_neighbours * len(manifest.records)  # linear, never exhaustive
    rec = pycolmap.Reconstruction(out / "sparse" / "0")
    ply = read_points_ply(out / "points.ply")
    assert np.all((ply["confidence"] >= 0) & (ply["confidence"] <= 1)) and np.ptp(ply["confidence"]) > 0.2
    assert np.all(ply["track_length"] >= 2) and np.all(ply["reprojection_error"] <= OPTIONS.max_reproj_error_px)
    lengths = {pid: p.track.length() for pid, p in rec.points3D.items()}
    assert sorted(lengths.values()) == sorted(ply["track_length"].tolist())
    for e in doc["images"]:
        if e["registered"]:
            c = rec.image(rec.find_image_with_name(e["name"]).image_id).projection_center()
            assert np.allclose(c, e["centre_m"], atol=1e-6)
            assert e["centre_change_m"] == pytest.approx(np.linalg.norm(c - e["prior_centre_m"]), abs=1e-6)
    assert (out / "geometry.png").stat().st_size > 10_000 and (out / "database.db").exists()
    assert not [p for p in out.parent.iterdir() if ".staging-" in p.name]


def test_chunks_overlap_and_merge_by_sim3(world, chunked):
    root, scene = world
    out, doc = chunked
    chunks = doc["chunks"]
    assert len(chunks) >= 2 and all(len(c["images"]) <= 30 for c in chunks)
    cores = [set(c["core"]) for c in chunks]
    assert sum(map(len, cores)) == len(set().union(*cores)) == doc["image_count"]  # cores partition
    aligned = [c for c in chunks if c["sim3"]["correspondences"] > 0]  # all but the reference (largest) chunk
    assert len(aligned) == len(chunks) - 1
    for c in aligned:
        assert c["sim3"]["inliers"] >= 20
        assert abs(c["sim3"]["scale"] - 1.0) < 0.03 and np.linalg.norm(c["sim3"]["translation_m"]) < 5.0
    rec = pycolmap.Reconstruction(out / "sparse" / "0")
    manifest = load_captures(root / "cap")
    s = score_model(rec, root / "cap", manifest, scene,
                    registered={e["name"] for e in doc["images"] if e["registered"]})
    assert s.registered_fraction >= 0.9 and s.centre_error_median_m < 0.8 and s.point_error_median_m < 0.4


def test_chunks_run_on_a_local_ray_instance_with_the_same_result(world, chunked):
    ray = pytest.importorskip("ray")
    root, _ = world
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run = run_geometry(root / "cap", root / "geo_ray", replace(OPTIONS, chunk_images=30, threads=1),
                           ray_address="auto")
    finally:
        ray.shutdown()
    _, doc = chunked
    assert [c["images"] for c in run.doc["chunks"]] == [c["images"] for c in doc["chunks"]]
    a = {e["name"]: e for e in doc["images"]}
    b = {e["name"]: e for e in run.doc["images"]}
    same = [n for n in a if a[n]["registered"] and b[n]["registered"]]
    assert len(same) >= 0.8 * len(a)
    assert np.median([np.linalg.norm(np.subtract(a[n]["centre_m"], b[n]["centre_m"])) for n in same]) < 0.05


def test_cli_geometry_bad_input_is_one_line_and_leaves_nothing(world, tmp_path, capsys):
    root, _ = world
    out = tmp_path / "out"
    (tmp_path / "empty").mkdir()
    assert main(["recon", "geometry", str(tmp_path / "empty"), "-o", str(out)]) == 2
    assert "no images" in capsys.readouterr().err
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copyfile(root / "cap" / "DJI_0001.JPG", bare / "DJI_0001.JPG")
    assert main(["recon", "geometry", str(bare), "-o", str(out)]) == 2
    assert "1 images without metadata" in capsys.readouterr().err
    broken = _subset(root / "cap", tmp_path / "broken", [0, 1, 2])
    (broken / "DJI_0002.JPG").write_bytes(b"\xff\xd8 not a jpeg")
    assert main(["recon", "geometry", str(broken), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "unreadable image" in err and err.count("\n") == 1
    other = _subset(root / "cap", tmp_path / "other", [0, 1, 2])
    doc = json.loads((other / "captures.json").read_text())
    doc["records"][1]["fx_px"] *= 1.1
    (other / "captures.json").write_text(json.dumps(doc))
    assert main(["recon", "geometry", str(other), "-o", str(out)]) == 2
    assert "does not match the manifest camera" in capsys.readouterr().err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if ".staging-" in p.name]


@pytest.fixture(scope="module")
def registered(world, base):
    root, _ = world
    _, new_dir, geo_dir, _ = base
    tampered = root / "new_tampered"
    shutil.copytree(new_dir, tampered)
    doc = json.loads((tampered / "captures.json").read_text())
    doc["records"][2]["lat_deg"] += 30.0 / 111_200.0  # a GNSS fix 30 m north of the truth
    (tampered / "captures.json").write_text(json.dumps(doc))
    assert main(["recon", "register", str(geo_dir), str(tampered), "--tag", "reacq", "-o", str(root / "joint")]) == 0
    return root / "joint", json.loads((root / "joint" / "geometry.json").read_text())


def test_register_keeps_initial_poses_fixed(base, registered):
    _, _, geo_dir, _ = base
    out, doc = registered
    before = pycolmap.Reconstruction(geo_dir / "sparse" / "0")
    after = pycolmap.Reconstruction(out / "sparse" / "0")
    for image_id in before.reg_image_ids():
        a, b = before.image(image_id), after.image(image_id)
        assert a.name == b.name
        assert np.linalg.norm(a.projection_center() - b.projection_center()) < 1e-3  # < 1 mm
        assert np.abs(a.cam_from_world().rotation.matrix() - b.cam_from_world().rotation.matrix()).max() < 1e-6
    assert doc["registration"]["initial_pose_max_change"] < 1e-6
    assert doc["schema"] == "ofs.geometry/1" and doc["image_roots"]["reacq/"].endswith("new_tampered")
    assert len(pycolmap.Reconstruction(out / "sparse" / "0").points3D) == doc["points"]["count"]
    assert len(read_points_ply(out / "points.ply")) == doc["points"]["count"]


def test_register_estimates_new_poses_and_gates_a_bad_gnss_fix(world, base, registered):
    root, _ = world
    out, doc = registered
    manifest = load_captures(root / "cap")
    truth = truth_poses(root / "cap", manifest.frame())
    results = {r["name"]: r for r in doc["registration"]["new_images"]}
    bad = f"reacq/{manifest.records[WITHHELD[2]].file_name}"
    assert not results[bad]["accepted"] and "from the GNSS prior" in results[bad]["reason"]
    good = [e for e in doc["images"] if e.get("source") == "new" and e["accepted"]]
    assert len(good) >= 3 and bad not in {e["name"] for e in good}
    errors = [np.linalg.norm(np.subtract(e["centre_m"], truth[e["name"].split("/", 1)[1]][0])) for e in good]
    assert np.median(errors) < 0.8  # GNSS alone: ~1.8 m
    for e in good:
        assert results[e["name"]]["inliers"] >= 20 and e["num_points3D"] >= 20


def test_cli_register_refuses_a_directory_that_is_not_geometry(base, tmp_path, capsys):
    base_dir, new_dir, geo_dir, _ = base
    assert main(["recon", "register", str(new_dir), str(new_dir), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "geometry" in err and not (tmp_path / "o").exists()
    stamp = (geo_dir / "geometry.json").stat().st_mtime_ns
    assert main(["recon", "geometry", str(base_dir), "-o", str(geo_dir)]) == 2  # an earlier result stays
    assert "pass --force to replace it" in capsys.readouterr().err
    assert (geo_dir / "geometry.json").stat().st_mtime_ns == stamp


def _read_classic_images_bin(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray, int]]:
    """images.bin in the COLMAP 3 layout that gsplat's and nerfstudio's readers parse: name → (q, t, n2D)."""
    import struct

    data, out, at = path.read_bytes(), {}, 8
    for _ in range(struct.unpack_from("<Q", data, 0)[0]):
        _, qw, qx, qy, qz, tx, ty, tz, _ = struct.unpack_from("<idddddddi", data, at)
        at += 64
        end = data.index(b"\0", at)
        name = data[at:end].decode()
        n2d = struct.unpack_from("<Q", data, end + 1)[0]
        at = end + 1 + 8 + 24 * n2d
        out[name] = (np.array([qw, qx, qy, qz]), np.array([tx, ty, tz]), n2d)
    assert at == len(data)
    return out


def test_sparse_model_is_in_the_classic_colmap_layout(base):
    _, _, out, _ = base
    rec = pycolmap.Reconstruction(out / "sparse" / "0")
    classic = _read_classic_images_bin(out / "sparse" / "0" / "images.bin")
    assert len(classic) == rec.num_reg_images()
    for image_id in rec.reg_image_ids():
        image = rec.image(image_id)
        q, t, n2d = classic[image.name]
        pose = image.cam_from_world()
        assert np.allclose(t, pose.translation, atol=1e-9) and n2d == image.num_points2D()
        x, y, z, w = pose.rotation.quat  # pycolmap: xyzw; the file: wxyz
        assert np.allclose(q, [w, x, y, z], atol=1e-9)
