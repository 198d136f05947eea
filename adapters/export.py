"""One call for every export format: ``export_mission(mission, fmt, sortie) -> bytes``.

``sortie=None`` means every sortie. The DJI JSON holds them all in one document; the other formats hold
one mission per file (a QGC file one sortie, a KMZ one DJI mission of at most ``max_waypoints``
points), so when more than one file is needed the result is a ZIP of those files, named as
``default_filename`` names them. The workstation service and the CLI call only this module.
"""

from __future__ import annotations

import io
import re
import zipfile

from ofs_mission.adapters.route import sortie_indices
from ofs_mission.errors import MissionFormatError
from ofs_mission.mission import Mission

FORMATS = ("dji-json", "kmz", "plan", "waypoints")
EXTENSIONS = {"dji-json": "dji.json", "kmz": "kmz", "plan": "plan", "waypoints": "waypoints"}
ZIP_DATE = (2020, 1, 1, 0, 0, 0)  # fixed, so the same mission gives the same bytes


def _check(fmt: str) -> None:
    if fmt not in FORMATS:
        raise MissionFormatError(f"unknown export format {fmt!r} (choose {', '.join(FORMATS)})")


def _stem(mission: Mission) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", mission.name).strip("_") or "mission"


def export_files(mission: Mission, fmt: str, sortie: int | None = None, *, firmware: str = "px4",
                 kmz_photos: str = "points") -> list[tuple[str, bytes]]:
    """(file name, bytes) of every file the export needs; names number sorties and parts from 1."""
    _check(fmt)
    stem = _stem(mission)
    if fmt == "dji-json":
        from ofs_mission.adapters.dji.msdk_json import dji_json_bytes

        return [(default_filename(mission, fmt, sortie), dji_json_bytes(mission, sortie))]
    out: list[tuple[str, bytes]] = []
    for s in sortie_indices(mission, sortie):
        if fmt == "kmz":
            from ofs_mission.adapters.dji.wpml import sortie_kmzs

            kmzs = sortie_kmzs(mission, s, photos=kmz_photos)
            for p, data in enumerate(kmzs):
                suffix = f"-part{p + 1}of{len(kmzs)}" if len(kmzs) > 1 else ""
                out.append((f"{stem}-sortie{s + 1}{suffix}.kmz", data))
        else:
            from ofs_mission.adapters.mavlink import qgc

            write = qgc.plan_bytes if fmt == "plan" else qgc.waypoints_bytes
            out.append((f"{stem}-sortie{s + 1}.{EXTENSIONS[fmt]}", write(mission, s, firmware)))
    return out


def export_mission(mission: Mission, fmt: str, sortie: int | None = None, *, firmware: str = "px4",
                   kmz_photos: str = "points") -> bytes:
    """The bytes of ``fmt`` for ``sortie`` (0-based) or all sorties; a ZIP when several files are needed.

    ``firmware`` ("px4" | "ardupilot") matters for the MAVLink formats only; ``kmz_photos`` ("points" |
    "timed") for the KMZ only (see ``adapters/dji/wpml.py``).
    """
    files = export_files(mission, fmt, sortie, firmware=firmware, kmz_photos=kmz_photos)
    return files[0][1] if len(files) == 1 else zip_bytes(files)


def zip_bytes(files: list[tuple[str, bytes]]) -> bytes:
    """A deflated ZIP of ``(name, bytes)`` with fixed timestamps, so the same input gives the same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in files:
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, data)
    return buf.getvalue()


def is_bundle(mission: Mission, fmt: str, sortie: int | None, *, kmz_photos: str = "points") -> bool:
    """True when ``export_mission`` returns a ZIP of several files."""
    _check(fmt)
    if fmt == "dji-json":
        return False
    indices = sortie_indices(mission, sortie)
    if fmt != "kmz":
        return len(indices) > 1
    from ofs_mission.adapters.dji.wpml import part_count

    return sum(part_count(mission, s, photos=kmz_photos) for s in indices) > 1


def default_filename(mission: Mission, fmt: str, sortie: int | None, *, kmz_photos: str = "points") -> str:
    """The file name the CLI and the service suggest, e.g. ``survey-sortie2.plan`` or ``survey-kmz.zip``."""
    _check(fmt)
    stem = _stem(mission)
    which = "" if sortie is None else f"-sortie{sortie + 1}"
    if is_bundle(mission, fmt, sortie, kmz_photos=kmz_photos):
        return f"{stem}{which}-{fmt}.zip"
    if fmt != "dji-json" and sortie is None:
        which = "-sortie1"
    return f"{stem}{which}.{EXTENSIONS[fmt]}"
