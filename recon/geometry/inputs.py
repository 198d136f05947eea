"""Check a capture directory before anything is written: manifest, images, one camera, readable JPEGs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from PIL import Image, UnidentifiedImageError

from ofs_mission.captures import DEFAULT_FILE_NAME, CaptureManifest, load_captures
from ofs_mission.errors import ReconstructionError

INTRINSICS = ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px")


@dataclass(frozen=True)
class CaptureInputs:
    """A validated capture directory."""

    image_dir: Path
    manifest: CaptureManifest


def load_inputs(captures_dir: str | Path) -> CaptureInputs:
    """The manifest of ``captures_dir`` with every listed image present, decodable and of one camera."""
    root = Path(captures_dir)
    if not root.is_dir():
        raise ReconstructionError(f"{root}: not a capture directory")
    if not (root / DEFAULT_FILE_NAME).is_file():
        jpegs = [p for p in root.iterdir() if p.suffix.lower() in (".jpg", ".jpeg")]
        what = f"{len(jpegs)} images without metadata" if jpegs else "no images"
        raise ReconstructionError(f"{root}: {what} (no {DEFAULT_FILE_NAME}, an ofs.captures/1 manifest)")
    manifest = load_captures(root)
    if not manifest.records:
        raise ReconstructionError(f"{root}: the manifest lists no images")
    if len(manifest.records) < 2:
        raise ReconstructionError(f"{root}: geometry needs at least 2 images, the manifest lists 1")
    cam = manifest.camera
    for rec in manifest.records:
        if rec.camera_model != cam.model or any(getattr(rec, k) != getattr(cam, k) for k in INTRINSICS):
            raise ReconstructionError(
                f"{rec.file_name}: camera {rec.camera_model} {rec.width_px}x{rec.height_px} does not match the "
                f"manifest camera {cam.model} {cam.width_px}x{cam.height_px} (one camera per upload)")
        _check_image(root / rec.file_name, cam.width_px, cam.height_px)
    return CaptureInputs(image_dir=root, manifest=manifest)


def _check_image(path: Path, width: int, height: int) -> None:
    if not path.is_file():
        raise ReconstructionError(f"{path}: listed in the manifest but missing")
    try:
        with Image.open(path) as img:
            size = img.size
            img.load()
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise ReconstructionError(f"{path}: unreadable image ({exc})") from None
    if size != (width, height):
        raise ReconstructionError(f"{path}: {size[0]}x{size[1]} px, the manifest says {width}x{height}")
