"""quality sits above recon and below reacq: it never imports reacq, the service, app-sim, the CLI or sitl."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = ("ofs_mission.reacq", "ofs_mission.service", "ofs_mission.appsim", "ofs_mission.cli",
             "ofs_mission.sitl", "ofs_mission.adapters")


def test_quality_imports_only_lower_layers():
    bad = []
    for path in (ROOT / "quality").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [node.module] if isinstance(node, ast.ImportFrom) and node.module else \
                [a.name for a in node.names] if isinstance(node, ast.Import) else []
            bad += [(path.name, n) for n in names if n.startswith(FORBIDDEN)]
    assert bad == []


def test_planning_free_modules_do_not_import_torch_at_top_level():
    """Only the model (and its flat inference forward), its loss and training need torch; regions, features,
    labels and metrics stay numpy."""
    for path in (ROOT / "quality").glob("*.py"):
        if path.name in {"model.py", "inference.py", "loss.py", "training.py"}:
            continue
        tree = ast.parse(path.read_text())
        top = [a.name for n in tree.body if isinstance(n, ast.Import) for a in n.names]
        top += [n.module for n in tree.body if isinstance(n, ast.ImportFrom) and n.module]
        assert not any(t.startswith("torch") for t in top), path.name
