"""Suite-wide setup: MAVLink 2 before pymavlink loads, a headless matplotlib, and no network."""

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


# ---- the field loop's small world (ofs assess, the service's quality job, app-sim) ----------------------
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def tiny_quality_model(tmp_path_factory):
    """A small Quality Predictor trained on synthetic features whose target falls with region confidence.

    Stands in for the bundled model in pipeline tests: it has this version's feature columns, so
    ``predict_quality`` accepts it, and it is trained (40 steps), not hand-set.
    """
    import runpy
    from pathlib import Path

    path = tmp_path_factory.mktemp("quality-model") / "tiny.pt"
    runpy.run_path(str(Path(__file__).resolve().parents[1] / "examples" / "standin_quality_model.py"))["main"](path)
    return path


@pytest.fixture(scope="session")
def tiny_field_world(tmp_path_factory):
    """An 80 × 80 m procedural block, its survey (nadir + N + E at 45 m, 87 photos, one sortie) and the
    sortie rendered at 160 × 120 px: (root, scene dir, mission.json, captures dir). 45 m keeps the scale
    gap to the reacquisition strips (30 m standoff) small enough for registration at this size."""
    from ofs_mission.cli import main

    root = tmp_path_factory.mktemp("field-world")
    assert main(["sim", "scene", "--size", "80x80", "--seed", "7", "-o", str(root / "scene")]) == 0
    assert main(["plan", str(root / "scene" / "area.geojson"), "--altitude", "45", "--directions", "nadir,N,E",
                 "--oblique-pitch", "-55", "--front-overlap", "0.7", "--side-overlap", "0.45",
                 "-o", str(root / "plan")]) == 0
    assert main(["sim", "capture", str(root / "plan" / "mission.json"), "--scene", str(root / "scene"),
                 "--width", "160", "--no-truth-maps", "-o", str(root / "cap")]) == 0
    return root, root / "scene", root / "plan" / "mission.json", root / "cap"
