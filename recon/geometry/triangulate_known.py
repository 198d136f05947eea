"""Known-pose retriangulation of a finished geometry run on a subset of its images (seconds, no matching).

The quality model's Sparse samples withhold views and need the geometry the kept views alone give: the
run's ``database.db`` already holds every verified match, and ``sparse/0`` every pose, so the kept images
are posed as solved, their tracks triangulated with the poses held fixed, and the points filtered and
scored exactly as ``ofs recon geometry`` does.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pycolmap

from ofs_mission.errors import ReconstructionError
from ofs_mission.recon.geometry import colmap_ops as ops
from ofs_mission.recon.geometry.confidence import PointTable, point_table
from ofs_mission.recon.geometry.options import GeometryOptions


def triangulate_known_poses(geometry_dir: str | Path, image_dir: str | Path, keep: Iterable[str],
                            options: GeometryOptions | None = None) -> PointTable:
    """Points (with confidence cues) triangulated from only the ``keep`` images of a geometry run."""
    geo = Path(geometry_dir)
    options = options or GeometryOptions()
    if not (geo / "database.db").is_file() or not (geo / "sparse" / "0").is_dir():
        raise ReconstructionError(f"{geo}: needs database.db and sparse/0 from `ofs recon geometry`")
    solved = pycolmap.Reconstruction(str(geo / "sparse" / "0"))
    poses = {im.name: im.cam_from_world() for im in solved.images.values() if im.has_pose}
    wanted = set(keep) & set(poses)
    if len(wanted) < 2:
        raise ReconstructionError(f"{geo}: triangulation needs at least 2 posed images, {len(wanted)} kept")
    ops.quiet()
    with tempfile.TemporaryDirectory(prefix="ofs-retriangulate-") as tmp:
        db = Path(tmp) / "database.db"
        shutil.copyfile(geo / "database.db", db)  # COLMAP opens it for writing; the run's copy stays untouched
        rec = _posed_model(db, poses, wanted)
        rec = ops.triangulate(rec, db, Path(image_dir), Path(tmp) / "scratch", options)
        ops.filter_points(rec, options)
        return point_table(rec)


def _posed_model(db_path: Path, poses: dict[str, pycolmap.Rigid3d], names: set[str]) -> pycolmap.Reconstruction:
    """A model with the database's cameras and the ``names`` images at their solved poses (no points)."""
    rec = pycolmap.Reconstruction()
    db = pycolmap.Database.open(db_path)
    try:
        for cam in db.read_all_cameras():
            rec.add_camera_with_trivial_rig(cam)
        for im in db.read_all_images():
            if im.name in names:
                kp = db.read_keypoints(im.image_id)[:, :2].astype(np.float64)
                img = pycolmap.Image(name=im.name, keypoints=kp, camera_id=im.camera_id, image_id=im.image_id)
                rec.add_image_with_trivial_frame(img, poses[im.name])
    finally:
        db.close()
    return rec
