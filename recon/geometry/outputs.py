"""Write an output directory atomically: build it in a hidden sibling, then move each entry into place.

On any failure the sibling is removed, so OUT never holds a partial result.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ofs_mission.errors import ReconstructionError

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
    """Yield a temporary directory; on success its entries replace those of ``out_dir``."""
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    created = False
    try:
        yield stage
        if not out.exists():
            out.mkdir()
            created = True
        for entry in sorted(stage.iterdir()):
            target = out / entry.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry, target)
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)
