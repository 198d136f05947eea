"""``ofs recon splat`` end to end on a COLMAP model built with pycolmap (and on a simulator truth directory):
outputs a viewer-ready PLY, splat.json, error maps and the held-out picture; bad input is one line, exit 2."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ofs_mission.captures import CaptureCamera, CaptureManifest, CaptureOrigin, CaptureRecord, save_captures
from ofs_mission.cli import main
from ofs_mission.recon.splat.data import load_input

pycolmap = pytest.importorskip("pycolmap")
_spec = importlib.util.spec_from_file_location("splat_train_scene", Path(__file__).with_name("test_splat_train.py"))
_scene = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_scene)
W, H = _scene.W, _scene.H


def write_captures(root: Path, views) -> Path:
    cap = root / "captures"
    cap.mkdir(parents=True)
    c = views[0].camera
    camera = CaptureCamera(model="test", width_px=W, height_px=H, fx_px=c.fx_px, fy_px=c.fy_px, cx_px=c.cx_px,
                           cy_px=c.cy_px)
    records = []
    for i, v in enumerate(views):
        Image.fromarray(v.image).save(cap / v.name)
        records.append(CaptureRecord(id=f"S00-L000-P{i:04d}", file_name=v.name, timestamp_s=1.78e9 + i, sortie=0,
                                     leg=0, lat_deg=47.37, lon_deg=8.54, alt_m=450.0, alt_rel_m=4.0, heading_deg=0.0,
                                     gimbal_pitch_deg=-45.0, gimbal_yaw_deg=0.0, **camera.record_fields()))
    save_captures(CaptureManifest(origin=CaptureOrigin(lat_deg=47.37, lon_deg=8.54), camera=camera,
                                  records=tuple(records)), cap / "captures.json")
    return cap


def write_colmap(root: Path, views, points: np.ndarray, colors: np.ndarray) -> Path:
    rec = pycolmap.Reconstruction()
    c = views[0].camera
    rec.add_camera_with_trivial_rig(pycolmap.Camera(model="PINHOLE", width=W, height=H, camera_id=1,
                                                    params=[c.fx_px, c.fy_px, c.cx_px, c.cy_px]))
    for i, v in enumerate(views):
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(v.camera.rotation), v.camera.translation)
        rec.add_image_with_trivial_frame(pycolmap.Image(name=v.name, camera_id=1, image_id=i + 1), pose)
    for p, col in zip(points, colors, strict=True):
        rec.add_point3D(p, pycolmap.Track(), (col * 255).astype(np.uint8))
    model = root / "geometry" / "sparse" / "0"
    model.mkdir(parents=True)
    rec.write(str(model))
    return root / "geometry"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("splat")
    views, means, _ = _scene.synthetic_views(n_views=8, n=120, seed=2)
    noisy = means + np.random.default_rng(3).normal(0, 0.05, means.shape)
    colors = _scene.colors_from_views(noisy, views)
    return root, write_colmap(root, views, noisy, colors), write_captures(root, views), views, noisy


def test_colmap_adapter_reads_poses_intrinsics_and_points(inputs):
    _, geo, cap, views, points = inputs
    data = load_input(geo, cap, None, holdout_every=4)
    assert data.source == "colmap" and len(data.views) == 8
    assert [v.held_out for v in data.views] == [False, False, False, True] * 2
    for got, want in zip(data.views, views, strict=True):
        assert np.allclose(got.camera.rotation, want.camera.rotation, atol=1e-12)
        assert np.allclose(got.camera.translation, want.camera.translation, atol=1e-12)
        assert got.camera.fx_px == pytest.approx(want.camera.fx_px)
        assert np.array_equal(got.image, want.image)
    assert np.allclose(np.sort(data.points, 0), np.sort(points, 0), atol=1e-12)
    half = load_input(geo, cap, (32, 24))
    assert half.views[0].image.shape == (24, 32, 3)
    assert half.views[0].camera.fx_px == pytest.approx(views[0].camera.fx_px / 2)


def test_initial_and_reacquisition_captures_train_together(inputs, tmp_path):
    _, geo, _, views, _ = inputs
    first, second = write_captures(tmp_path / "a", views[:5]), write_captures(tmp_path / "b", views[5:])
    data = load_input(geo, [first, second], None, holdout_every=0)
    assert [v.name for v in data.views] == [v.name for v in views]
    assert np.array_equal(data.views[6].image, views[6].image)


def test_splat_command_writes_every_output(inputs, capsys):
    root, geo, cap, _, _ = inputs
    out = root / "out"
    assert main(["recon", "splat", str(geo), "--captures", str(cap), "-o", str(out), "--iterations", "25",
                 "--holdout", "4", "--device", "cpu", "--max-gaussians", "200"]) == 0
    doc = json.loads((out / "splat.json").read_text())
    assert doc["schema"] == "ofs.splat/1" and doc["backend"] == "cpu" and doc["color"] == "compact"
    assert doc["parameters_per_gaussian"] == 22 and doc["iterations"] == 25
    assert len(doc["views"]) == 8 and sum(v["held_out"] for v in doc["views"]) == 2
    for v in doc["views"]:
        assert v["psnr_corrected_db"] >= v["psnr_raw_db"] - 1e-6  # the affine fit includes the identity
        with np.load(out / v["error_map"]) as z:
            assert z["sq_error"].dtype == np.float16 and z["sq_error"].shape == (H, W)
            assert float(z["psnr_corrected_db"]) == pytest.approx(v["psnr_corrected_db"], abs=1e-3)
    with open(out / "scene.ply", "rb") as fh:
        assert f"element vertex {doc['gaussians']}".encode() in fh.read(200)
    assert Image.open(out / "heldout.png").size == (3 * W, 2 * H)
    assert {"load", "init", "train", "evaluate", "export"} <= set(doc["seconds"])
    assert "held-out PSNR" in capsys.readouterr().out


@pytest.mark.parametrize("extra, message", [
    (["--resolution", "640x480"], "larger than the captures"),
    (["--resolution", "60x20"], "aspect"),
    (["--resolution", "abc"], "WIDTHxHEIGHT"),
    (["--device", "cuda"], "cuda"),
    (["--holdout", "-1"], "holdout"),
])
def test_bad_options_are_one_line_and_write_nothing(inputs, tmp_path, capsys, extra, message):
    _, geo, cap, _, _ = inputs
    out = tmp_path / "out"
    assert main(["recon", "splat", str(geo), "--captures", str(cap), "-o", str(out), "--iterations", "2",
                 *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and message in err and "\n" not in err
    assert not out.exists()


def test_geometry_without_points_or_foreign_captures_is_refused(inputs, tmp_path, capsys):
    root, geo, cap, views, _ = inputs
    empty = write_colmap(tmp_path / "empty", views, np.zeros((0, 3)), np.zeros((0, 3)))
    out = tmp_path / "out"
    assert main(["recon", "splat", str(empty), "--captures", str(cap), "-o", str(out)]) == 2
    assert "no points" in capsys.readouterr().err
    renamed = [type(v)(name="other_" + v.name, camera=v.camera, image=v.image, held_out=False) for v in views]
    other = write_captures(tmp_path / "other", renamed)
    assert main(["recon", "splat", str(geo), "--captures", str(other), "-o", str(out)]) == 2
    assert "none of the 8 captures" in capsys.readouterr().err
    assert main(["recon", "splat", str(tmp_path), "--captures", str(cap), "-o", str(out)]) == 2
    small = [type(v)(name=v.name, camera=v.camera, image=v.image[::2, ::2].copy(), held_out=False) for v in views]
    assert main(["recon", "splat", str(geo), "--captures", str(write_captures(tmp_path / "small", small)),
                 "-o", str(out)]) == 2
    assert "do not match" in capsys.readouterr().err
    assert not out.exists()


def test_truth_directory_stands_in_for_a_geometry(inputs, tmp_path):
    """A synthetic scene directory (surface samples) plus CAPTURES/truth/poses.json, as ``ofs sim capture`` writes."""
    _, _, cap, views, points = inputs
    scene = tmp_path / "scene"
    scene.mkdir()
    (scene / "scene.json").write_text("{}")
    np.savez(scene / "surface_samples.npz", points=points)
    (cap / "truth").mkdir(exist_ok=True)
    c = views[0].camera
    doc = {"camera": {"width_px": W, "height_px": H},
           "images": [{"file_name": v.name, "K": v.camera.K().tolist(),
                       "world_to_camera": v.camera.viewmat()[:3].tolist()} for v in views]}
    (cap / "truth" / "poses.json").write_text(json.dumps(doc))
    data = load_input(scene, cap, None)
    assert data.source == "truth" and len(data.points) == len(points)
    assert np.allclose(data.views[3].camera.centre, views[3].camera.centre)
    assert c.fx_px == data.views[0].camera.fx_px
    assert 0.0 <= data.colors.min() and data.colors.max() <= 1.0 and data.colors.std() > 0.05
