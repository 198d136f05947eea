"""``ofs export`` output, whatever files it writes, read back by each format's real parser: jsonschema for
the DJI JSON, pymavlink's MAVWPLoader for ``.waypoints``, json for QGC ``.plan``, zipfile + lxml for every
KMZ part; each file must be one sortie (or KMZ part) of the mission, and every one must be there."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import jsonschema
import pytest
from lxml import etree
from pymavlink import mavwp

from ofs_mission.adapters.dji import msdk_json as dj
from ofs_mission.adapters.dji.wpml import sortie_kmzs
from ofs_mission.adapters.mavlink.items import mission_items
from ofs_mission.cli import main
from ofs_mission.mission import save_mission

KML = "{http://www.opengis.net/kml/2.2}"


def _written(out: Path) -> list[tuple[str, bytes]]:
    """Every file under ``out``, ZIP archives opened into their members."""
    files = []
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        data = path.read_bytes()
        if path.suffix == ".zip":
            with zipfile.ZipFile(io.BytesIO(data)) as zf:
                files += [(name, zf.read(name)) for name in zf.namelist()]
        else:
            files.append((path.name, data))
    return files


def _mav_items(items) -> list[tuple]:  # type: ignore[no-untyped-def]
    return [(it.command, it.x, it.y) for it in items if not it.is_home]


def _parse_plan(data: bytes) -> list[tuple]:
    plan = json.loads(data)
    assert (plan["fileType"], plan["mission"]["version"]) == ("Plan", 2)
    out = []
    for si in plan["mission"]["items"]:
        lat, lon = si["params"][4], si["params"][5]
        glob = "Altitude" in si
        out.append((si["command"], round(lat * 1e7) if glob else int(lat or 0), round(lon * 1e7) if glob else int(lon or 0)))
    return out


def _parse_waypoints(data: bytes, tmp: Path) -> list[tuple]:
    path = tmp / "read.waypoints"
    path.write_bytes(data)
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    wps = [loader.wp(k) for k in range(1, n)]  # row 0 is the file's home
    return [(w.command, round(w.x * 1e7) if w.frame in (0, 3) else int(w.x),
             round(w.y * 1e7) if w.frame in (0, 3) else int(w.y)) for w in wps]


def _parse_kmz(data: bytes) -> tuple:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        assert sorted(zf.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        docs = {n: etree.fromstring(zf.read(n)) for n in zf.namelist()}
    points = []
    for placemark in docs["wpmz/waylines.wpml"].iter(f"{KML}Placemark"):
        lon, lat = (float(v) for v in placemark.find(f"{KML}Point/{KML}coordinates").text.strip().split(",")[:2])
        points.append((round(lon, 9), round(lat, 9)))
    assert points
    tpl = docs["wpmz/template.kml"]
    for el in tpl.iter("{*}createTime", "{*}updateTime"):  # the export time, not content
        el.text = "0"
    return tuple(points), etree.tostring(tpl, method="c14n")


@pytest.mark.parametrize("fmt", ["plan", "waypoints", "kmz", "dji-json"])
@pytest.mark.parametrize("fixture", ["mav_mission", "two_sorties"])
def test_cli_export_is_read_back_by_the_real_parser(tmp_path, fmt, fixture, request):
    mission = request.getfixturevalue(fixture)
    src = tmp_path / "mission.json"
    save_mission(mission, src)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["export", str(src), "--format", fmt, "-o", f"{out}/"]) == 0
    files = _written(out)
    assert files
    sorties = range(len(mission.sorties))
    if fmt == "dji-json":
        assert len(files) == 1
        doc = json.loads(files[0][1])
        jsonschema.validate(doc, dj.load_schema())
        assert doc == json.loads(dj.dji_json_bytes(mission, None)) and len(doc["sorties"]) == len(mission.sorties)
        return
    if fmt == "kmz":
        expected = [_parse_kmz(part) for s in sorties for part in sortie_kmzs(mission, s)]
        got = [_parse_kmz(data) for name, data in files if name.endswith(".kmz")]
        assert len(got) == len(files) == len(expected)
        assert sorted(got) == sorted(expected)  # every part of every sortie, once
        assert sum(len(g[0]) for g in got) >= sum(len(leg.waypoints) for leg in mission.legs)
        return
    parse = _parse_plan if fmt == "plan" else (lambda d: _parse_waypoints(d, tmp_path))
    expected = {s: _mav_items(mission_items(mission, s, "px4")) for s in sorties}
    assert all(name.endswith(f".{fmt}") for name, _ in files)
    found = []
    for _, data in files:
        items = parse(data)
        found += [s for s, exp in expected.items() if exp == items]
    assert sorted(found) == list(sorties)  # each file is one whole sortie, none missing, none twice

