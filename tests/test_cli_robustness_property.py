"""Property test: random and adversarial areas, options and mission edits never break the CLI's promises.

For every command: the exit code is 0, 2 or 3; stderr never holds a traceback or an "internal error";
a failed run leaves no file behind; every JSON file written parses with a strict parser (no NaN).
Hypothesis runs derandomised with a small budget, so the test is deterministic and takes seconds.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ofs_mission.cli import main

pytestmark = pytest.mark.filterwarnings("ignore")
BUDGET = settings(max_examples=30, deadline=None, derandomize=True, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
LON0, LAT0 = 8.54, 47.37
ADVERSARIAL = [None, True, False, 0, -1, 1e308, -1e308, 2**70, 1e-300, "x", "", "NaN", [], {}, [1], {"a": 1}]


def _run(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, err.getvalue()


def _strict_json(path: Path) -> Any:
    def refuse(name: str) -> None:
        raise AssertionError(f"{path.name}: {name} written")
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def _check_promises(code: int, err: str, work: Path, before: set[str]) -> None:
    assert code in (0, 2, 3), (code, err)
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert err.strip().splitlines()[-1].startswith("error: "), err
        assert {str(p.relative_to(work)) for p in work.rglob("*")} == before, err  # nothing left behind
    for path in work.rglob("*"):
        if path.is_file() and path.suffix in (".json", ".geojson", ".plan") and str(path.relative_to(work)) not in before:
            _strict_json(path)


# --- GeoJSON areas and plan options -------------------------------------------------------------------

BAD_POSITIONS = [[LAT0, LON0], [200.0, 47.0], ["8.54", "47.37"], [True, False], [8.54], [], None,
                 [8.54, 47.37, "x"], {"lon": 8.54}, [1e308, 1e308]]


@st.composite
def ring(draw: st.DrawFn) -> list:
    """A jittered rectangle of 40…300 m (mostly valid), sometimes with a bad vertex or left unclosed."""
    w, h = draw(st.floats(0.0005, 0.004)), draw(st.floats(0.0004, 0.003))
    jitter = st.floats(-0.0002, 0.0002)
    pts = [[LON0 + dx * w + draw(jitter), LAT0 + dy * h + draw(jitter)] for dx, dy in ((0, 0), (1, 0), (1, 1), (0, 1))]
    pts = [[round(x, 7), round(y, 7)] for x, y in pts]
    if draw(st.integers(0, 4)) == 4:
        pts[draw(st.integers(0, 3))] = draw(st.sampled_from(BAD_POSITIONS[::-1]))
    closed = draw(st.integers(0, 5)) < 5
    return pts + pts[:1] if closed else pts


geometry = st.one_of(
    st.builds(lambda rings: {"type": "Polygon", "coordinates": rings}, st.lists(ring(), min_size=1, max_size=2)),
    st.builds(lambda rings: {"type": "Polygon", "coordinates": rings}, st.lists(ring(), min_size=1, max_size=1)),
    st.builds(lambda rings: {"type": "Polygon", "coordinates": rings}, st.lists(ring(), min_size=1, max_size=1)),
    st.builds(lambda rings: {"type": "Polygon", "coordinates": rings}, st.lists(ring(), min_size=1, max_size=1)),
    st.builds(lambda rings: {"type": "MultiPolygon", "coordinates": [rings]}, st.lists(ring(), min_size=1, max_size=1)),
    st.sampled_from([{"type": "Polygon", "coordinates": {"a": 1}}, {"type": "Point", "coordinates": [8.54, 47.37]},
                     {"type": "Polygon"}, {"type": 5}, [], "Polygon", None]),
)
area_doc = st.one_of(
    geometry, geometry,
    st.builds(lambda g, crs: {"type": "Feature", "geometry": g, "properties": {}, **crs}, geometry,
              st.sampled_from([{}, {}, {}, {"crs": {"type": "name", "properties": "EPSG:4326"}},
                               {"crs": {"type": "name", "properties": {"name": "EPSG:3857"}}}, {"crs": [1]}])),
    st.builds(lambda gs: {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": g} for g in gs]},
              st.lists(geometry, max_size=2)),
)
number_text = st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e9", "abc", ""])
VALID_OPTIONS = [("--altitude", "60"), ("--directions", "nadir"), ("--directions", "nadir,E"), ("--speed", "6"),
                 ("--grid-angle", "30"), ("--keepout", "2"), ("--reserve", "0.3")]
plan_options = st.lists(st.one_of(
    st.sampled_from(VALID_OPTIONS), st.sampled_from(VALID_OPTIONS), st.sampled_from(VALID_OPTIONS),
    st.tuples(st.just("--altitude"), st.one_of(number_text, st.sampled_from(["40", "80", "120", "121", "500"]))),
    st.tuples(st.just("--speed"), st.one_of(number_text, st.sampled_from(["5", "12", "40"]))),
    st.tuples(st.just("--front-overlap"), st.one_of(number_text, st.sampled_from(["0.5", "0.8", "0.97", "1"]))),
    st.tuples(st.just("--directions"), st.sampled_from(["nadir", "N,E", "nadir,nadir", "UP", ",", "az1e400", "N,0"])),
    st.tuples(st.just("--grid-angle"), st.one_of(number_text, st.sampled_from(["auto", "30"]))),
    st.tuples(st.just("--home"), st.sampled_from(["47.37,8.54", "47.37,8.54,nan", "91,8", "a,b", "47.37,8.54,1,2"])),
    st.tuples(st.just("--reserve"), st.one_of(number_text, st.just("0.3"))),
    st.tuples(st.just("--keepout"), st.one_of(number_text, st.just("3"))),
    st.tuples(st.just("--max-area-km2"), st.one_of(number_text, st.just("0.001"))),
    st.tuples(st.just("--oblique-pitch"), st.one_of(number_text, st.sampled_from(["-30", "-10", "10"]))),
    st.tuples(st.just("--camera"), st.sampled_from(["mini4pro", "phantom9", "cam.json", "/"])),
), max_size=3)


@BUDGET
@given(area=area_doc, options=plan_options, raw=st.sampled_from([None] * 8 + ["{oops", "[" * 5000, "\udcff"]))
def test_plan_keeps_its_promises(area, options, raw):
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        text = json.dumps(area) if raw is None else raw
        (work / "area.geojson").write_text(text, encoding="utf-8", errors="surrogateescape")
        (work / "cam.json").write_bytes(b"\xff{")
        before = {"area.geojson", "cam.json"}
        argv = ["plan", str(work / "area.geojson"), "-o", str(work / "out")]
        for name, value in options:
            argv += [name, str(work / value) if value == "cam.json" else value]
        code, err = _run(argv)
        _check_promises(code, err, work, before)
        if code == 0:
            assert {p.name for p in (work / "out").iterdir()} == {"mission.json", "mission.geojson", "mission.png"}


# --- mission edits for every command that reads a mission ----------------------------------------------

@pytest.fixture(scope="module")
def planned() -> dict:
    from ofs_mission.geo.area import load_area
    from ofs_mission.geo.camera import load_camera
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import plan_survey

    area = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.542, 47.37], [8.542, 47.3715], [8.54, 47.3715],
                                                 [8.54, 47.37]]]}
    mission = plan_survey(load_area(area), load_camera("mini4pro"), PlanSettings(directions=("nadir", "N")))
    return json.loads(json.dumps(mission.to_dict()))


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every JSON path of ``node`` (photo lists are sampled, not enumerated, to keep the list short)."""
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node[:3] + node[-1:] if len(node) > 4 else node):
            out += _paths(v, (*prefix, node.index(v) if len(node) > 4 else i))
    return out


def _apply(doc: dict, path: tuple, action: str, value: Any) -> None:
    if not path:
        return
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    if action == "delete":
        del parent[key]
    elif action == "set":
        parent[key] = value
    elif action == "negate" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
        parent[key] = -parent[key] - 1
    elif action == "scale" and isinstance(parent[key], float):  # in-range edits keep many missions valid
        parent[key] = parent[key] * 1.01
    elif action == "empty" and isinstance(parent[key], (list, dict)):
        parent[key] = type(parent[key])()


edits = st.lists(st.tuples(st.integers(min_value=0, max_value=10**6),
                           st.sampled_from(["set", "delete", "negate", "empty", "scale", "scale", "scale"]),
                           st.sampled_from(ADVERSARIAL)), min_size=0, max_size=3)
commands = st.sampled_from([
    ["export", "{m}", "--format", "dji-json", "-o", "{w}/out.json"],
    ["export", "{m}", "--format", "plan", "--sortie", "1", "-o", "{w}/out.plan"],
    ["export", "{m}", "--format", "kmz", "-o", "{w}/exports/"],
    ["export", "{m}", "--format", "waypoints", "--sortie", "3", "--firmware", "ardupilot", "-o", "{w}/o.waypoints"],
    ["sitl", "{m}", "--sortie", "1", "-o", "{w}/dry"],
    ["sitl", "{m}", "--sortie", "-1", "-o", "{w}/dry"],
    ["upload", "{m}", "--sortie", "1", "--connect", "udpout:127.0.0.1:9", "--timeout", "0.1"],
    ["sim", "capture", "{m}", "--scene", "{w}/noscene", "-o", "{w}/cap"],
])


@BUDGET
@given(edit_list=edits, command=commands, truncate=st.sampled_from([None] * 10 + [10, 1000]))
def test_mission_readers_keep_their_promises(planned, edit_list, command, truncate):
    doc = copy.deepcopy(planned)
    for index, action, value in edit_list:
        paths = _paths(doc)
        _apply(doc, paths[index % len(paths)], action, value)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        text = json.dumps(doc)
        (work / "m.json").write_text(text if truncate is None else text[:truncate])
        (work / "exports").mkdir()
        before = {"m.json", "exports"}
        code, err = _run([a.format(m=work / "m.json", w=work) for a in command])
        _check_promises(code, err, work, before)
