"""A samples dataset on disk: one ``<scene>.npz`` per run plus ``dataset.json`` (``ofs.quality-dataset/1``)
listing them. Written through a staging folder (``dataset.json`` last), so a failed build leaves nothing;
``append`` adds or replaces scenes in an existing dataset.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ofs_mission.fileio import atomic_write_text, staged_directory
from ofs_mission.quality.dataset import StoredScene, load_scene
from ofs_mission.quality.dataset_build import build_run_samples, run_parts
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.run_inputs import GEOMETRY_SCHEMA, SPLAT_SCHEMA, read_json_doc

SCHEMA = "ofs.quality-dataset/1"
INDEX = "dataset.json"


def check_runs(run_dirs: Sequence[Path]) -> None:
    """Every run directory has captures/, geometry/ and splat/ with their documents (checked before any work)."""
    if not run_dirs:
        raise QualityError("give at least one run directory")
    for run in run_dirs:
        captures, geometry, splat = run_parts(Path(run))
        if not (captures / "captures.json").is_file():
            raise QualityError(f"{captures}: no captures.json (an ofs.captures/1 manifest)")
        read_json_doc(geometry / "geometry.json", GEOMETRY_SCHEMA)
        read_json_doc(splat / "splat.json", SPLAT_SCHEMA)


def read_index(ds_dir: Path) -> dict[str, Any]:
    """``dataset.json`` of a dataset directory."""
    path = Path(ds_dir) / INDEX
    if not path.is_file():
        raise QualityError(f"{ds_dir}: not a quality dataset (no {INDEX}; build one with `ofs quality dataset`)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise QualityError(f"{path}: unreadable ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA or not isinstance(doc.get("scenes"), list):
        raise QualityError(f"{path}: not an {SCHEMA} index")
    return doc


def load_dataset(ds_dir: Path) -> list[StoredScene]:
    """Every scene a dataset lists, in index order."""
    doc = read_index(ds_dir)
    if not doc["scenes"]:
        raise QualityError(f"{ds_dir}: the dataset lists no scenes")
    return [load_scene(Path(ds_dir) / s["file"]) for s in doc["scenes"]]


def build_dataset(run_dirs: Sequence[Path], out_dir: Path, *, sparse: bool = True, seed: int = 0,
                  append: bool = False, progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Samples of every run into ``out_dir``; returns the index document. Call ``check_runs`` first (the CLI
    does, before its progress bar opens), so a bad run directory fails before any work."""
    tick = progress or (lambda stage, done, total: None)
    runs = [Path(r) for r in run_dirs]
    out_dir = Path(out_dir)
    previous = read_index(out_dir)["scenes"] if append and (out_dir / INDEX).is_file() else []
    names = _scene_names(runs)
    entries = {e["name"]: e for e in previous}
    with staged_directory(out_dir, last=(INDEX,)) as stage:
        for k, (run, name) in enumerate(zip(runs, names, strict=True)):
            tick("runs", k, len(runs))
            samples = build_run_samples(run, sparse=sparse, seed=seed + k)
            samples.name = name
            samples.save(stage / f"{name}.npz")
            s = samples.base.samples
            entries[name] = {"name": name, "file": f"{name}.npz", "run": str(run.resolve()),
                             "regions": len(s.regions), "labelled": int(s.packed.valid.any(1).sum()),
                             "sparse_regions": 0 if samples.sparse is None else int(len(samples.sparse.r_drop)),
                             "views": samples.info["views"], "seed": seed + k, "sparse": samples.info.get("sparse")}
        tick("runs", len(runs), len(runs))
        doc = {"schema": SCHEMA, "scenes": sorted(entries.values(), key=lambda e: e["name"])}
        atomic_write_text(stage / INDEX, json.dumps(doc, indent=1) + "\n")
    return doc


def _scene_names(runs: Sequence[Path]) -> list[str]:
    """The run directories' names, made unique with a numeric suffix where two share one."""
    out: list[str] = []
    for run in runs:
        base = run.resolve().name or "run"
        name, k = base, 1
        while name in out:
            k += 1
            name = f"{base}-{k}"
        out.append(name)
    return out
