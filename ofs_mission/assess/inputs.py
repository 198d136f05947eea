"""What has arrived: the manifest's records whose frame is on disk (a sortie may still be in the air)."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from ofs_mission.assess.options import MIN_IMAGES, AssessmentError
from ofs_mission.captures import CaptureManifest, load_captures, save_captures


def arrived_manifest(captures_dir: Path) -> tuple[CaptureManifest, int]:
    """The manifest reduced to records whose image file exists and is not empty; (manifest, records listed)."""
    captures_dir = Path(captures_dir)
    if not captures_dir.is_dir():
        raise AssessmentError(f"{captures_dir}: no such capture directory")
    manifest = load_captures(captures_dir)
    kept = tuple(r for r in manifest.records if _has_frame(captures_dir / r.file_name))
    if len(kept) < MIN_IMAGES:
        raise AssessmentError(f"{captures_dir}: {len(kept)} of {len(manifest.records)} listed frames have "
                              f"arrived; an assessment needs at least {MIN_IMAGES}")
    return replace(manifest, records=kept), len(manifest.records)


def link_arrived(captures_dir: Path, manifest: CaptureManifest, work: Path) -> Path:
    """A capture folder of only the arrived frames (symlinks) and their manifest, for the geometry stage."""
    folder = work / "arrived"
    folder.mkdir(parents=True)
    for rec in manifest.records:
        os.symlink((Path(captures_dir) / rec.file_name).resolve(), folder / rec.file_name)
    save_captures(manifest, folder / "captures.json")
    return folder


def _has_frame(path: Path) -> bool:
    """A whole frame: present, not empty, and a JPEG ends with its EOI marker (one still being copied does not)."""
    try:
        if not path.is_file() or path.stat().st_size == 0:
            return False
        if path.suffix.lower() not in (".jpg", ".jpeg"):
            return True
        with path.open("rb") as fh:
            fh.seek(-2, os.SEEK_END)
            return fh.read(2) == b"\xff\xd9"
    except OSError:
        return False
