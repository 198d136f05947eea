"""``ofs recon register`` on a real reacquisition flight: the 160 × 120 px field world's survey (45 m),
``ofs assess``'s mission (30 m standoff obliques at the worst regions), rendered and registered.

Before the per-image model pairing and the PnP rounds, 5 of these 55 images registered (0 2D–3D matches
for most); with them 14–24 (the assessed mission varies a little between runs); with the prior-guided
2D–3D matching 47 of 55 and 48 of 60 in two runs (the image-pair route alone: 14 of the same 55).
Accepted poses are scored against the renderer's truth."""

from __future__ import annotations

import json

import numpy as np
import pycolmap
import pytest

from ofs_mission.cli import main


@pytest.fixture(scope="module")
def joint(tiny_field_world, tiny_quality_model, tmp_path_factory):
    root, scene, mission, cap = tiny_field_world
    work = tmp_path_factory.mktemp("register-reacq")
    assert main(["assess", str(cap), "--mission", str(mission), "-o", str(work / "assess"), "--model",
                 str(tiny_quality_model), "--targets", "12", "--max-images", "60"]) == 0
    new = work / "reacq"
    assert main(["sim", "capture", str(work / "assess" / "mission.json"), "--scene", str(scene), "--width", "160",
                 "--no-truth-maps", "-o", str(new)]) == 0
    out = work / "joint"
    assert main(["recon", "register", str(work / "assess" / "geometry"), str(new), "-o", str(out)]) == 0
    return cap, new, out, json.loads((out / "geometry.json").read_text())


def _truth_centres(captures) -> dict[str, np.ndarray]:
    doc = json.loads((captures / "truth" / "poses.json").read_text())
    out = {}
    for e in doc["images"]:
        m = np.asarray(e["world_to_camera"], float)
        out[e["file_name"]] = -m[:3, :3].T @ m[:3, 3]
    return out


def test_most_reacquisition_images_register_and_the_survey_stays_fixed(joint):
    _, new, _, doc = joint
    reg = doc["registration"]
    total = len(json.loads((new / "captures.json").read_text())["records"])
    assert reg["accepted"] + reg["rejected"] == total >= 40
    # 47/55 and 48/60 in two runs (the assessed mission varies a little run to run); image pairs alone: 14–24
    assert reg["accepted"] >= 0.6 * total
    assert reg["initial_pose_max_change"] < 1e-9  # < 1 mm: the survey's poses never move
    accepted = [r for r in reg["new_images"] if r["accepted"]]
    assert max(r["centre_change_m"] for r in accepted) <= 6.0  # the GNSS gate holds for every one
    assert max(r["rotation_change_deg"] for r in accepted) <= 10.0


def test_accepted_poses_match_the_renderer_truth(joint):
    cap, new, out, _ = joint
    rec = pycolmap.Reconstruction(str(out / "sparse" / "0"))
    old_truth, new_truth = _truth_centres(cap), _truth_centres(new)
    old = {im.name: im.projection_center() for im in rec.images.values() if "/" not in im.name}
    offset = np.median([old[n] - old_truth[n] for n in old], axis=0)  # truth frame → model frame
    err = np.array([np.linalg.norm(im.projection_center() - offset - new_truth[im.name.split("/", 1)[1]])
                    for im in rec.images.values() if "/" in im.name])
    assert len(err) >= 0.6 * len(new_truth)
    assert np.median(err) < 1.5 and err.max() < 3.0  # measured 1.00 / 1.50 m and 0.96 / 1.44 m (GNSS σ 1.5 m)
