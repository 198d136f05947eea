"""OUT is written atomically: built in a hidden sibling (``fileio.staged_directory``), then moved into
place; on any failure the sibling is removed, so OUT never holds a partial result."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ofs_mission.errors import ReconstructionError
from ofs_mission.fileio import staged_directory

OUTPUT_NAMES = ("geometry.json", "points.ply", "sparse", "database.db", "geometry.png")


def check_output(out_dir: str | Path, force: bool) -> None:
    """Refuse to replace an earlier result unless ``force`` (checked before any work starts)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReconstructionError(f"{out}: exists and is not a directory")
    held = sorted(n for n in OUTPUT_NAMES if (out / n).exists())
    if held and not force:
        raise ReconstructionError(f"{out} already holds {', '.join(held)}; pass --force to replace it")


@contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """Yield a staging directory beside ``out_dir``; on success it replaces OUT's entries, geometry.json last."""
    with staged_directory(Path(out_dir), last=("geometry.json",)) as stage:
        yield stage
