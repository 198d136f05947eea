"""Training input: posed, downscaled captures and initial points, from a COLMAP model or the simulator's truth.

``load_input`` reads GEOMETRY_DIR as a COLMAP sparse model (``sparse/0/*.bin`` or the model folder itself,
through ``pycolmap.Reconstruction``), or — until every capture has a geometry — as a synthetic scene
directory whose surface samples and ``CAPTURES/truth/poses.json`` stand in for it.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ofs_mission.captures import capture_tag
from ofs_mission.fileio import read_json
from ofs_mission.recon.splat.rasterizer import Camera, SplatError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SplatView:
    """One capture at training resolution: its camera, its 8-bit image and whether it is held out."""

    name: str
    camera: Camera
    image: np.ndarray  # (H, W, 3) uint8
    held_out: bool


@dataclass(frozen=True)
class SplatInput:
    """Everything training needs: views and initial points (colours in [0, 1])."""

    views: tuple[SplatView, ...]
    points: np.ndarray  # (M, 3)
    colors: np.ndarray  # (M, 3)
    source: str  # "colmap" or "truth"


def parse_resolution(text: str) -> tuple[int, int]:
    """``320x240`` → (320, 240)."""
    parts = text.lower().replace("×", "x").split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise SplatError(f"--resolution must be WIDTHxHEIGHT in pixels, e.g. 320x240, got {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise SplatError(f"--resolution must be 16 … 8192 px per side, got {text!r}")
    return w, h


def load_colmap(model_dir: Path) -> tuple[dict[str, Camera], np.ndarray, np.ndarray]:
    """Cameras by image name, points (M, 3) and colours (M, 3) of a COLMAP sparse model."""
    import pycolmap

    try:
        rec = pycolmap.Reconstruction(str(model_dir))
    except Exception as exc:  # pycolmap raises plain RuntimeErrors / ValueErrors
        raise SplatError(f"{model_dir}: not a readable COLMAP model ({exc})") from None
    cameras: dict[str, Camera] = {}
    for image in rec.images.values():
        if not image.has_pose:
            continue
        cam = rec.cameras[image.camera_id]
        name = cam.model.name
        if name not in ("PINHOLE", "SIMPLE_PINHOLE"):
            log.warning("camera %d is %s: its distortion is ignored", image.camera_id, name)
        cameras[image.name] = Camera.from_matrices(cam.calibration_matrix(), image.cam_from_world().matrix(),
                                                   cam.width, cam.height, name=image.name)
    pts = list(rec.points3D.values())
    points = np.array([p.xyz for p in pts], float).reshape(-1, 3)
    colors = np.array([p.color for p in pts], float).reshape(-1, 3) / 255.0
    return cameras, points, colors


def load_truth(scene_dir: Path, captures_dir: Path) -> tuple[dict[str, Camera], np.ndarray]:
    """Stand-in geometry of a synthetic capture: true poses and the scene's surface samples."""
    try:
        doc = json.loads((captures_dir / "truth" / "poses.json").read_text(encoding="utf-8"))
        with np.load(scene_dir / "surface_samples.npz") as z:
            points = np.asarray(z["points"], float)
    except (FileNotFoundError, KeyError, ValueError, OSError) as exc:
        raise SplatError(f"{scene_dir}: scene without surface samples or captures without truth poses ({exc})") \
            from None
    w, h = doc["camera"]["width_px"], doc["camera"]["height_px"]
    cameras = {e["file_name"]: Camera.from_matrices(e["K"], e["world_to_camera"], w, h, name=e["file_name"])
               for e in doc["images"]}
    return cameras, points


def _model_dir(geometry_dir: Path) -> Path | None:
    for cand in (geometry_dir / "sparse" / "0", geometry_dir / "sparse", geometry_dir):
        if (cand / "images.bin").exists() or (cand / "images.txt").exists():
            return cand
    return None


def _read_image(path: Path, size: tuple[int, int], native: tuple[int, int]) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as src:
            if src.size != native:
                raise SplatError(f"{path}: image is {src.size[0]}x{src.size[1]} px but its camera in the geometry "
                                 f"is {native[0]}x{native[1]}: captures and model do not match")
            rgb = src.convert("RGB")
        if rgb.size != size:
            rgb = rgb.resize(size, Image.Resampling.BOX)
        return np.asarray(rgb, np.uint8).copy()
    except (FileNotFoundError, UnidentifiedImageError, OSError) as exc:
        raise SplatError(f"{path}: missing or unreadable image ({exc})") from None


def _check_resolution(camera: Camera, size: tuple[int, int]) -> None:
    w, h = size
    if w > camera.width_px or h > camera.height_px:
        raise SplatError(f"--resolution {w}x{h} is larger than the captures ({camera.width_px}x{camera.height_px})")
    if abs(w / h - camera.width_px / camera.height_px) > 0.02 * camera.width_px / camera.height_px:
        raise SplatError(f"--resolution {w}x{h} does not keep the captures' aspect "
                         f"({camera.width_px}x{camera.height_px})")


def colors_from_views(points: np.ndarray, views: list[SplatView]) -> np.ndarray:
    """Mean image colour of each point over the views it projects into (0.5 grey where none sees it)."""
    total = np.zeros((len(points), 3))
    count = np.zeros(len(points))
    for v in views:
        c = v.camera
        pc = points @ c.rotation.T + c.translation
        z = pc[:, 2]
        ok = z > 1e-6
        u = np.where(ok, c.fx_px * pc[:, 0] / np.where(ok, z, 1) + c.cx_px, -1)
        w = np.where(ok, c.fy_px * pc[:, 1] / np.where(ok, z, 1) + c.cy_px, -1)
        ok &= (u >= 0) & (u < c.width_px) & (w >= 0) & (w < c.height_px)
        idx = np.nonzero(ok)[0]
        total[idx] += v.image[w[idx].astype(int), u[idx].astype(int)] / 255.0
        count[idx] += 1
    out = np.full((len(points), 3), 0.5)
    seen = count > 0
    out[seen] = total[seen] / count[seen, None]
    return out


def _image_roots(geometry_dir: Path) -> dict[str, Path]:
    """Model-name prefix → image directory from geometry.json (``ofs recon register`` writes ``<tag>/``)."""
    path = geometry_dir / "geometry.json"
    if not path.exists():  # a bare COLMAP model or a scene directory: no mapping
        return {}
    doc = read_json(path, SplatError, "geometry description")
    if not isinstance(doc, dict):
        raise SplatError(f"{path}: not an ofs.geometry/1 document")
    roots = doc.get("image_roots") or ({"": doc["captures"]} if doc.get("captures") else {})
    return {str(k): Path(v).resolve() for k, v in roots.items() if isinstance(v, str) and v}


def _prefix(directory: Path, names: list[str], cameras: dict[str, Camera], roots: dict[str, Path]) -> str:
    """The model-name prefix of one capture directory: geometry.json's mapping, else whichever of bare
    names and ``<directory name>/`` names the model holds (both → ambiguous, refused)."""
    mapped = [k for k, v in roots.items() if v == directory.resolve()]
    if len(mapped) > 1:
        raise SplatError(f"{directory}: geometry.json maps it to several image prefixes ({', '.join(mapped)})")
    if mapped:
        return mapped[0]
    tag = capture_tag(directory) + "/"
    hits = [p for p in ("", tag) if any(p + n in cameras for n in names)]
    if len(hits) > 1:
        raise SplatError(f"{directory}: its images match both bare names and {tag}… names in the geometry; "
                         "which poses are its own is ambiguous (keep geometry.json's image_roots with the model)")
    return hits[0] if hits else ""


def _match_names(records: list[tuple[Path, list[str]]], cameras: dict[str, Camera],
                 roots: dict[str, Path]) -> list[tuple[Path, str]]:
    """(image path, model image name) of every capture the model holds, each model image used once."""
    found: list[tuple[Path, str]] = []
    owner: dict[str, Path] = {}
    for d, names in records:
        prefix = _prefix(d, names, cameras, roots)
        for n in names:
            key = prefix + n
            if key not in cameras:
                continue
            if key in owner:
                raise SplatError(f"{key}: the geometry image is claimed by both {owner[key]} and {d}")
            owner[key] = d
            found.append((d / n, key))
    return found


def load_input(geometry_dir: Path, captures_dir: Path | list[Path], resolution: tuple[int, int] | None,
               holdout_every: int = 8) -> SplatInput:
    """Views (every ``holdout_every``-th capture held out, 0 = none) and initial points for training.

    Several capture directories (initial survey + reacquisition, as in a joint model) train together.
    """
    from ofs_mission.captures import load_captures

    geometry_dir = Path(geometry_dir)
    dirs = [Path(d) for d in captures_dir] if isinstance(captures_dir, list | tuple) else [Path(captures_dir)]
    if not geometry_dir.is_dir():
        raise SplatError(f"{geometry_dir}: no such geometry directory")
    records = [(d, [r.file_name for r in load_captures(d).records]) for d in dirs]
    model = _model_dir(geometry_dir)
    colors = None
    if model is not None:
        cameras, points, colors = load_colmap(model)
        source = "colmap"
    elif (geometry_dir / "scene.json").exists():
        cameras, points = load_truth(geometry_dir, dirs[0])
        source = "truth"
    else:
        raise SplatError(f"{geometry_dir}: neither a COLMAP model (sparse/0/*.bin) nor a synthetic scene directory")
    if len(points) == 0:
        raise SplatError(f"{geometry_dir}: the geometry has no points to start from")
    roots = _image_roots(geometry_dir)
    found = _match_names(records, cameras, roots)
    if not found:
        total = sum(len(names) for _, names in records)
        raise SplatError(f"{', '.join(map(str, dirs))}: none of the {total} captures is in the geometry's images")
    size = resolution or (cameras[found[0][1]].width_px, cameras[found[0][1]].height_px)
    views = []
    for i, (path, name) in enumerate(found):
        cam = cameras[name]
        _check_resolution(cam, size)
        held = holdout_every > 0 and i % holdout_every == holdout_every - 1
        image = _read_image(path, size, (cam.width_px, cam.height_px))
        views.append(SplatView(name=name, camera=cam.scaled(*size), image=image, held_out=held))
    if colors is None:
        colors = colors_from_views(points, [v for v in views if not v.held_out] or views)
    return SplatInput(views=tuple(views), points=points, colors=colors, source=source)
