"""The one-namespace install: every package folder is listed in pyproject.toml and imports as ofs_mission.*."""

import importlib
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _on_disk() -> set[str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    names = set()
    for package, folder in config["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            if ".venv" in rel.parts or "__pycache__" in rel.parts:
                continue
            names.add(".".join([package, *rel.parts]))
    return names


def test_every_package_folder_is_listed():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    assert _on_disk() == listed


def test_folders_import_under_the_namespace_not_bare():
    geo = importlib.import_module("ofs_mission.geo")
    assert Path(geo.__file__).parent == ROOT / "geo"
    assert Path(importlib.import_module("ofs_mission.sitl.scene").__file__).parent == ROOT / "sitl" / "scene"
