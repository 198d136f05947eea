"""Data flows one way: a lower layer never imports a higher one (checked on the source with ast)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LEAVES = {"ofs_mission.errors", "ofs_mission.fileio"}
MODEL = {"ofs_mission.mission", "ofs_mission.settings", "ofs_mission.captures", "ofs_mission.power",
         "ofs_mission.flight_time", "ofs_mission.sorties", "ofs_mission.mission_build", "ofs_mission.survey",
         "ofs_mission.mission_geojson", "ofs_mission.mission_plot", "ofs_mission.plotting", "ofs_mission.plan_outputs",
         "ofs_mission.mission_validate"}
HIGHER_THAN_MODEL = ("ofs_mission.adapters", "ofs_mission.sitl", "ofs_mission.quality", "ofs_mission.recon",
                     "ofs_mission.reacq", "ofs_mission.service", "ofs_mission.appsim", "ofs_mission.cli")
RULES = {  # folder → module prefixes it must not import
    "geo": ("ofs_mission.mission", "ofs_mission.survey", "ofs_mission.settings", *HIGHER_THAN_MODEL),
    "adapters": ("ofs_mission.sitl", "ofs_mission.quality", "ofs_mission.reacq", "ofs_mission.service",
                 "ofs_mission.appsim", "ofs_mission.cli"),
    "sitl": ("ofs_mission.quality", "ofs_mission.reacq", "ofs_mission.service", "ofs_mission.appsim",
             "ofs_mission.cli"),
    "ofs_mission/reacq": ("ofs_mission.service", "ofs_mission.appsim", "ofs_mission.cli"),
}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
    return names


@pytest.mark.parametrize("folder", sorted(RULES))
def test_lower_layers_do_not_import_higher_ones(folder):
    bad = [(str(p.relative_to(ROOT)), name) for p in (ROOT / folder).rglob("*.py")
           for name in _imports(p) if name.startswith(RULES[folder])]
    assert bad == []


def test_model_modules_import_only_geo_and_the_model():
    allowed = ("ofs_mission.geo", *MODEL, *LEAVES)
    for module in MODEL:
        path = ROOT / (module.replace(".", "/") + ".py")
        project = {n for n in _imports(path) if n.startswith("ofs_mission")}
        assert {n for n in project if not n.startswith(allowed)} == set(), module


def test_no_bare_imports_of_the_design_card_folders():
    bare = ("geo", "adapters", "sitl", "quality", "recon")
    for path in ROOT.glob("**/*.py"):
        if ".venv" in path.parts:
            continue
        hits = {n for n in _imports(path) if n.split(".")[0] in bare}
        assert hits == set(), path
