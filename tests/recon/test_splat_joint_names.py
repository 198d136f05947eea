"""``load_input`` on a joint model (``ofs recon register`` names new images ``<tag>/<file>``): two capture
directories with the same file names → every image trains with its own pose; ambiguity is refused."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from ofs_mission.cli import main
from ofs_mission.recon.splat.data import load_input

pycolmap = pytest.importorskip("pycolmap")
QUICK = ("--iterations", "5", "--max-gaussians", "200", "--device", "cpu")  # a wrong accept stays fast
_spec = importlib.util.spec_from_file_location("splat_cli_helpers", Path(__file__).with_name("test_splat_cli.py"))
_cli = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_cli)


def _renamed(views, names):
    return [type(v)(name=n, camera=v.camera, image=v.image, held_out=False) for v, n in zip(views, names, strict=True)]


@pytest.fixture(scope="module")
def joint(tmp_path_factory):
    """Views 0–3 as the survey's a0…a3.png, views 4–7 as reacquisition a0…a3.png (model: ``reacq/a0.png``…)."""
    root = tmp_path_factory.mktemp("joint")
    views, means, _ = _cli._scene.synthetic_views(n_views=8, n=120, seed=2)
    bare = [f"a{k}.png" for k in range(4)]
    model_views = _renamed(views, bare + [f"reacq/{n}" for n in bare])
    geo = _cli.write_colmap(root, model_views, means, np.full(means.shape, 0.5))
    cap0 = _cli.write_captures(root / "survey", _renamed(views[:4], bare))
    reacq = _cli.write_captures(root / "flight2", _renamed(views[4:], bare))  # directory name ≠ tag
    doc = {"schema": "ofs.geometry/1", "captures": str(cap0),
           "image_roots": {"": str(cap0), "reacq/": str(reacq)}}
    (geo / "geometry.json").write_text(json.dumps(doc))
    return root, geo, cap0, reacq, views


def test_clashing_file_names_each_get_their_own_pose(joint):
    _, geo, cap0, reacq, views = joint
    data = load_input(geo, [cap0, reacq], None, holdout_every=0)
    assert [v.name for v in data.views] == [f"a{k}.png" for k in range(4)] + [f"reacq/a{k}.png" for k in range(4)]
    for got, want in zip(data.views, views, strict=True):
        assert np.allclose(got.camera.rotation, want.camera.rotation, atol=1e-12)
        assert np.allclose(got.camera.translation, want.camera.translation, atol=1e-12)
        assert np.array_equal(got.image, want.image)
    # the reacquisition directory alone: 4 views, poses of views 4–7 (the old lookup gave views 0–3)
    alone = load_input(geo, reacq, None, holdout_every=0)
    assert np.allclose([v.camera.rotation for v in alone.views], [v.camera.rotation for v in views[4:]])
    assert not np.allclose(alone.views[0].camera.rotation, views[0].camera.rotation, atol=1e-3)


def _named(root: Path, name: str, views) -> Path:
    """Captures written under ``root/name`` (``write_captures`` always writes ``…/captures``)."""
    return _cli.write_captures(root / f"{name}-tmp", views).rename(root / name)


def test_without_geometry_json_the_directory_name_is_the_tag(joint, tmp_path):
    _, _, _, _, views = joint
    model_views = _renamed(views, [f"b{k}.png" for k in range(4)] + [f"reacq/a{k}.png" for k in range(4)])
    _, means, _ = _cli._scene.synthetic_views(n_views=8, n=120, seed=2)
    geo = _cli.write_colmap(tmp_path, model_views, means, np.full(means.shape, 0.5))
    survey = _named(tmp_path, "survey", _renamed(views[:4], [f"b{k}.png" for k in range(4)]))
    reacq = _named(tmp_path, "reacq", _renamed(views[4:], [f"a{k}.png" for k in range(4)]))
    data = load_input(geo, [survey, reacq], None, holdout_every=0)
    assert [v.name for v in data.views][4:] == [f"reacq/a{k}.png" for k in range(4)]
    assert np.allclose([v.camera.rotation for v in data.views], [v.camera.rotation for v in views])


def test_ambiguous_or_twice_claimed_images_are_refused(joint, tmp_path, capsys):
    _, geo, cap0, _, views = joint
    plain = tmp_path / "geometry"
    (plain / "sparse").mkdir(parents=True)
    (plain / "sparse" / "0").symlink_to(geo / "sparse" / "0", target_is_directory=True)  # no geometry.json
    reacq = _named(tmp_path, "reacq", _renamed(views[4:], [f"a{k}.png" for k in range(4)]))
    out = tmp_path / "out"
    # a0.png and reacq/a0.png are both in the model: which pose belongs to reacq/a0.png's file is unknown
    assert main(["recon", "splat", str(plain), "--captures", str(reacq), "-o", str(out), *QUICK]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "ambiguous" in err and err.count("\n") == 1
    assert main(["recon", "splat", str(geo), "--captures", str(cap0), "--captures", str(cap0), "-o", str(out), *QUICK]) == 2
    assert "claimed by both" in capsys.readouterr().err
    assert not out.exists()
