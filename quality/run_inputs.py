"""Read what the pipeline wrote: ``ofs recon geometry`` (points + cues, registered poses), the captured
images, and ``ofs recon splat``'s per-view squared-error maps, as the quality stage's inputs.

Views come from the sparse model (``sparse/0``, pycolmap), in the geometry's local ENU frame with the
COLMAP/OpenCV camera convention ``quality.views.View`` uses. Error maps may be at a lower resolution than
the captures; they are upsampled (nearest) to the view size, so a patch's mean error is the area-weighted
mean of the low-resolution pixels it covers. Nothing here reads ``captures/truth/``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ofs_mission.quality.depth import depth_from_points
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.labels import load_error_map
from ofs_mission.quality.views import View

GEOMETRY_SCHEMA = "ofs.geometry/1"
SPLAT_SCHEMA = "ofs.splat/1"


@dataclass(frozen=True)
class GeometryInputs:
    """Filtered points with their confidence cues, the posed views and the frame origin of one geometry run."""

    points: np.ndarray  # (N, 3) local ENU metres
    colours: np.ndarray  # (N, 3) uint8
    track_length: np.ndarray  # (N,)
    reprojection_error_px: np.ndarray
    triangulation_angle_deg: np.ndarray
    confidence: np.ndarray  # (N,) in [0, 1]
    views: tuple[View, ...]
    origin: dict[str, float]  # lat_deg, lon_deg, alt_m (AMSL of the ENU origin)
    legs: tuple[int, ...]  # each view's flight strip (capture record ``leg``), −1 when unknown


def read_json_doc(path: Path, schema: str) -> dict:
    """A JSON document of the given schema, or one ``QualityError`` line."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise QualityError(f"{path}: missing") from None
    except (OSError, ValueError) as exc:
        raise QualityError(f"{path}: unreadable ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != schema:
        raise QualityError(f"{path}: not an {schema} document")
    return doc


def load_geometry(geometry_dir: str | Path, captures_dir: str | Path) -> GeometryInputs:
    """Points, cues and views of a geometry run whose images are in ``captures_dir``."""
    from ofs_mission.recon.geometry.ply import read_points_ply

    geo = Path(geometry_dir)
    doc = read_json_doc(geo / "geometry.json", GEOMETRY_SCHEMA)
    try:
        pts = read_points_ply(geo / "points.ply")
    except (OSError, ValueError) as exc:
        raise QualityError(f"{geo / 'points.ply'}: unreadable ({exc})") from None
    if len(pts) < 3:
        raise QualityError(f"{geo}: only {len(pts)} reconstructed points, too few for regions")
    views = model_views(geo / "sparse" / "0")
    views = tuple(v for v in views if (Path(captures_dir) / v.name).is_file())
    if not views:
        raise QualityError(f"{geo}: none of the model's images is in {captures_dir}")
    frame = doc["frame"]
    origin = {"lat_deg": float(frame["origin_lat_deg"]), "lon_deg": float(frame["origin_lon_deg"]),
              "alt_m": float(frame["origin_alt_amsl_m"])}
    xyz = np.column_stack([pts["x"], pts["y"], pts["z"]]).astype(float)
    return GeometryInputs(points=xyz, colours=np.column_stack([pts["red"], pts["green"], pts["blue"]]),
                          track_length=pts["track_length"].astype(float),
                          reprojection_error_px=pts["reprojection_error"].astype(float),
                          triangulation_angle_deg=pts["triangulation_angle"].astype(float),
                          confidence=np.clip(pts["confidence"].astype(float), 0, 1), views=views,
                          origin=origin, legs=capture_legs(captures_dir, views))


def model_views(model_dir: Path) -> tuple[View, ...]:
    """Every posed image of a COLMAP model as a ``View`` (sorted by name; PINHOLE/SIMPLE_PINHOLE cameras)."""
    import pycolmap

    if not model_dir.is_dir():
        raise QualityError(f"{model_dir}: no sparse model")
    try:
        rec = pycolmap.Reconstruction(str(model_dir))
    except Exception as exc:  # noqa: BLE001 — pycolmap raises plain RuntimeError/ValueError
        raise QualityError(f"{model_dir}: not a readable COLMAP model ({exc})") from None
    views = []
    for image in rec.images.values():
        if not image.has_pose:
            continue
        cam = rec.cameras[image.camera_id]
        k = np.asarray(cam.calibration_matrix(), float)
        r = np.asarray(image.cam_from_world().rotation.matrix(), float)
        views.append(View(name=image.name, centre_m=tuple(float(v) for v in image.projection_center()),
                          rotation_wc=tuple(tuple(float(v) for v in row) for row in r),
                          width_px=int(cam.width), height_px=int(cam.height), fx_px=float(k[0, 0]),
                          fy_px=float(k[1, 1]), cx_px=float(k[0, 2]), cy_px=float(k[1, 2])))
    return tuple(sorted(views, key=lambda v: v.name))


def capture_legs(captures_dir: str | Path, views: Sequence[View]) -> tuple[int, ...]:
    """Flight strip of each view from the capture manifest (−1 when the manifest does not list it)."""
    from ofs_mission.captures import load_captures
    from ofs_mission.errors import OfsError

    try:
        by_name = load_captures(captures_dir).by_file_name()
    except OfsError as exc:
        raise QualityError(f"--captures {captures_dir}: {exc}") from None
    return tuple(int(by_name[v.name].leg) if v.name in by_name else -1 for v in views)


def image_loader(captures_dir: str | Path, views: Sequence[View], cache: int = 4) -> Callable[[int], np.ndarray]:
    """``load(j)`` → (H, W, 3) uint8 RGB of view ``j`` (a few images cached: features read each twice)."""
    from PIL import Image, UnidentifiedImageError

    root = Path(captures_dir)

    @lru_cache(maxsize=cache)
    def load(j: int) -> np.ndarray:
        path = root / views[j].name
        try:
            with Image.open(path) as img:
                arr = np.asarray(img.convert("RGB"))
        except (OSError, UnidentifiedImageError) as exc:
            raise QualityError(f"{path}: unreadable image ({exc})") from None
        if arr.shape[:2] != (views[j].height_px, views[j].width_px):
            raise QualityError(f"{path}: {arr.shape[1]}x{arr.shape[0]} px, the model says "
                               f"{views[j].width_px}x{views[j].height_px}")
        return arr

    return load


def error_map_paths(splat_dir: str | Path, views: Sequence[View]) -> list[Path | None]:
    """Per view, the squared-error map ``splat.json`` lists for it (None for a view it does not list)."""
    root = Path(splat_dir)
    doc = read_json_doc(root / "splat.json", SPLAT_SCHEMA)
    listed = {v["name"]: root / v["error_map"] for v in doc.get("views", []) if v.get("error_map")}
    return [listed.get(v.name) for v in views]


def error_loader(paths: Sequence[Path | None], views: Sequence[View]) -> Callable[[int], np.ndarray]:
    """``load(j)`` → view ``j``'s error map upsampled (nearest) to the view's size; NaN where none exists."""
    def load(j: int) -> np.ndarray:
        view, path = views[j], paths[j]
        if path is None:
            return np.full((view.height_px, view.width_px), np.nan, np.float32)
        err = load_error_map(path)
        rows = (np.arange(view.height_px) * err.shape[0]) // view.height_px
        cols = (np.arange(view.width_px) * err.shape[1]) // view.width_px
        return err[rows[:, None], cols[None, :]]

    return load


def point_depth(points: np.ndarray, reference_width_px: int = 320) -> Callable[[View], np.ndarray]:
    """Depth maps z-buffered from the reconstructed points, each point a square of ~1 px per 320 px of width
    (only the points of grid cells the view's frustum reaches are projected)."""
    from ofs_mission.quality.culling import CellIndex

    pts = np.asarray(points, float).reshape(-1, 3)
    cells = CellIndex.build(pts)

    def depth(view: View) -> np.ndarray:
        splat = max(1, round(view.width_px / reference_width_px))
        return depth_from_points(view, pts[cells.visible(view, margin_px=splat + 1)], splat_px=splat)

    return depth
