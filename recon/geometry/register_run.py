"""``run_register``: GEOMETRY_DIR + NEW_CAPTURES_DIR → OUT with the joint model in the same format.

New images are named ``<tag>/<file>`` (tag: the new capture directory's name) so they never clash
with the initial survey's names; ``geometry.json`` maps each prefix to its image directory.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from ofs_mission.captures import capture_tag
from ofs_mission.errors import ReconstructionError
from ofs_mission.fileio import atomic_write_text, read_json
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.recon.geometry import colmap_ops as ops
from ofs_mission.recon.geometry.confidence import point_table
from ofs_mission.recon.geometry.inputs import INTRINSICS, load_inputs
from ofs_mission.recon.geometry.options import GeometryOptions
from ofs_mission.recon.geometry.outputs import check_output, staged_output
from ofs_mission.recon.geometry.ply import write_points_ply
from ofs_mission.recon.geometry.priors import PosePriorENU, prior_from_record
from ofs_mission.recon.geometry.register import RegisterOptions, register_images
from ofs_mission.recon.geometry.report import SCHEMA, image_entries, plot_geometry, points_summary


def load_geometry(geometry_dir: str | Path) -> tuple[dict[str, Any], pycolmap.Reconstruction, Path]:
    """geometry.json, the sparse model and the database of a geometry directory (one-line errors)."""
    root = Path(geometry_dir)
    doc = read_json(root / "geometry.json", ReconstructionError, "geometry file")
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ReconstructionError(f"{root}/geometry.json: not an {SCHEMA} file")
    model, db = root / "sparse" / "0", root / "database.db"
    if not (model / "images.bin").is_file() or not db.is_file():
        raise ReconstructionError(f"{root}: needs sparse/0/*.bin and database.db (ofs recon geometry output)")
    return doc, pycolmap.Reconstruction(str(model)), db


def new_priors(new_dir: Path, doc: dict[str, Any], camera: pycolmap.Camera, tag: str,
               options: GeometryOptions) -> list[PosePriorENU]:
    """Priors of the new captures in the geometry's frame, names prefixed with ``tag/``."""
    inputs = load_inputs(new_dir)
    cam = inputs.manifest.camera
    fx, fy, cx, cy = camera.params[:4]
    ours = dict(zip(INTRINSICS, (camera.width, camera.height, fx, fy, cx, cy), strict=True))
    if any(not np.isclose(getattr(cam, k), v, rtol=1e-9) for k, v in ours.items()):
        raise ReconstructionError(f"{new_dir}: camera {cam.model} {cam.width_px}x{cam.height_px} does not match the "
                                  f"model's camera {camera.width}x{camera.height} (fx {fx:.2f})")
    frame = LocalFrame(origin_lat_deg=doc["frame"]["origin_lat_deg"], origin_lon_deg=doc["frame"]["origin_lon_deg"])
    dz = inputs.manifest.origin.alt_amsl_m - float(doc["frame"].get("origin_alt_amsl_m", 0.0))
    priors = []
    for rec in inputs.manifest.records:
        p = prior_from_record(rec, frame, options.gnss_sigma_m, options.height_sigma_m)
        c = p.centre_m
        priors.append(replace(p, name=f"{tag}/{p.name}", centre_m=(c[0], c[1], c[2] + dz)))
    return priors


def image_tree(root: Path, old_dir: Path, old_names: list[str], new_dir: Path, tag: str,
               new_names: list[str]) -> Path:
    """A directory of symlinks where every model image name resolves (old names and ``tag/`` names)."""
    (root / tag).mkdir(parents=True)
    for name in old_names:
        if (old_dir / name).exists():
            (root / name).symlink_to((old_dir / name).resolve())
    for name in new_names:
        (root / tag / name).symlink_to((new_dir / name).resolve())
    return root


def run_register(geometry_dir: str | Path, new_dir: str | Path, out_dir: str | Path,
                 options: GeometryOptions = GeometryOptions(), reg_options: RegisterOptions = RegisterOptions(),
                 tag: str | None = None, progress: Callable[[str, int, int], None] | None = None,
                 force: bool = False) -> dict[str, Any]:
    """Register the new captures into the geometry; returns the joint geometry.json document."""
    tick = progress or (lambda stage, done, total: None)
    check_output(out_dir, force)
    if Path(out_dir).resolve() == Path(geometry_dir).resolve():
        raise ReconstructionError("-o must differ from GEOMETRY_DIR (the initial model stays as it is)")
    new_dir = Path(new_dir)
    doc, rec, db_src = load_geometry(geometry_dir)
    tag = tag or capture_tag(new_dir)
    camera = next(iter(rec.cameras.values()))
    new = new_priors(new_dir, doc, camera, tag, options)
    old_names = [rec.image(i).name for i in rec.reg_image_ids()]
    if set(old_names) & {p.name for p in new}:
        raise ReconstructionError(f"image names under {tag}/ already exist in the model: pass another --tag")
    before = {i: rec.image(i).cam_from_world().matrix().copy() for i in rec.reg_image_ids()}
    timings: dict[str, float] = {}
    ops.quiet()
    with staged_output(out_dir) as stage:
        work = stage / "work"
        db = stage / "database.db"
        shutil.copyfile(db_src, db)
        images = image_tree(work / "images", Path(doc.get("captures", "")), old_names, new_dir, tag,
                            [p.name.split("/", 1)[1] for p in new])
        t = time.perf_counter()
        tick("features (SIFT)", 0, 1)
        ops.extract_features(db, images, new, options, camera_id=camera.camera_id)
        timings["features"] = time.perf_counter() - t
        tick("features (SIFT)", 1, 1)
        tick("register", 0, 1)
        rec, results = register_images(rec, db, images, new, options, reg_options, timings)
        tick("register", 1, 1)
        moved = max((float(np.abs(rec.image(i).cam_from_world().matrix() - m).max()) for i, m in before.items()),
                    default=0.0)
        joint = _write(stage, rec, doc, images, new, results, timings, moved, tag, new_dir)
        shutil.rmtree(work)
    return joint


def _write(stage: Path, rec: pycolmap.Reconstruction, doc: dict[str, Any], images: Path,
           new: list[PosePriorENU], results: list, timings: dict[str, float], moved: float, tag: str,
           new_dir: Path) -> dict[str, Any]:
    t = time.perf_counter()
    sparse = stage / "sparse" / "0"
    sparse.mkdir(parents=True)
    try:
        rec.extract_colors_for_all_images(str(images))
    except (RuntimeError, ValueError):
        pass
    rec.write_binary(str(sparse))
    table = point_table(rec)
    write_points_ply(stage / "points.ply", table)
    old_entries = {e["name"]: e for e in doc["images"]}
    old_priors = [PosePriorENU(name=e["name"], centre_m=tuple(e["prior_centre_m"]),
                               rotation_wc=tuple(map(tuple, np.eye(3))), width_px=1, height_px=1,
                               fx_px=1, fy_px=1, cx_px=0, cy_px=0, sigma_xy_m=1, sigma_z_m=1)
                  for e in doc["images"]]
    entries = image_entries(rec, old_priors, [])
    for e in entries:
        e["chunk"] = old_entries[e["name"]].get("chunk")
        if "rotation_change_deg" in old_entries[e["name"]]:  # vs the gimbal prior, as the first run reported it
            e["rotation_change_deg"] = old_entries[e["name"]]["rotation_change_deg"]
    new_entries = image_entries(rec, new, [])
    by_name = {r.name: r for r in results}
    for e in new_entries:
        r = by_name[e["name"]]
        e.update(source="new", accepted=r.accepted, reason=r.reason, inliers=r.inliers,
                 matches_2d3d=r.matches_2d3d, registered=bool(r.accepted and e["registered"]))
    plot_geometry(stage / "geometry.png", table, new + [p for p in old_priors if p.name in old_entries])
    timings["write"] = time.perf_counter() - t
    images_all = entries + new_entries
    joint = {**doc, "images": images_all,
             "registered": sum(e["registered"] for e in images_all), "image_count": len(images_all),
             "points": points_summary(table), "timings_s": {k: round(v, 3) for k, v in timings.items()},
             "image_roots": {**doc.get("image_roots", {"": doc.get("captures", "")}),
                             f"{tag}/": str(new_dir.resolve())},
             "registration": {"new_images": [r.to_dict() for r in results],
                              "accepted": sum(r.accepted for r in results),
                              "rejected": sum(not r.accepted for r in results),
                              "initial_pose_max_change": moved, "initial_poses_fixed": True}}
    atomic_write_text(stage / "geometry.json", json.dumps(joint, indent=1) + "\n")
    return joint
