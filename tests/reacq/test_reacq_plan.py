"""The stage function end to end on the synthetic box world, and the ``ofs reacquire`` CLI."""

import json

import jsonschema
import numpy as np
import pytest

from ofs_mission.cli import main
from ofs_mission.mission import SCHEMA_PATH, Mission
from ofs_mission.reacq.config import ReacqLimits
from ofs_mission.reacq.plan import plan_reacquisition
from ofs_mission.reacq.surface import load_surface, write_surface
from ofs_mission.reacq.synthetic import DEMO_ORIGIN
from ofs_mission.reacq.targets import TargetSet, save_targets


def test_mission_is_a_valid_reacquisition_mission(planned):
    mission, _ = planned
    data = json.loads(json.dumps(mission.to_dict()))
    jsonschema.validate(data, json.loads(SCHEMA_PATH.read_text()))
    assert Mission.from_dict(data) == mission
    assert mission.legs and all(leg.kind == "reacquisition" and leg.photo_count >= 3 for leg in mission.legs)
    assert all(15.0 <= w.alt_rel_m <= 120.0 for leg in mission.legs for w in leg.waypoints)
    assert mission.summary.image_count == sum(s.image_count for s in mission.sorties)


def test_limits_hold_and_support_improves(planned):
    mission, report = planned
    assert mission.summary.image_count <= 150
    assert all(report["limits_met"].values())
    sup = report["support"]
    assert sup["best_pair_after"] > sup["best_pair_before"] + 0.3
    assert sup["directional_after"] > 2 * sup["directional_before"]
    assert report["counts"]["targets"] == 24 and report["counts"]["regions_in"] == 30


def test_coverage_groups_reach_95_percent(planned):
    mission, report = planned
    assert report["coverage"], "no region–direction groups"
    assert all(g["covered_weight_fraction"] >= 0.95 for g in report["coverage"])
    legs = {leg.direction for leg in mission.legs}
    for g in report["coverage"]:  # every group is covered by strips of its own direction
        assert g["covered_by"] and all(c["direction"] == g["direction"] for c in g["covered_by"])
        assert g["direction"] in legs
    # facade targets: one principal direction each (axis-aligned walls), the oblique facing them
    assert all(len(t["principal_directions"]) == 1 and "nadir" not in t["principal_directions"]
               for t in report["targets"])
    stages = [e["stage"] for e in report["selection"]["accepted"]]
    assert stages[0] == "coverage" and stages == sorted(stages)  # coverage first, then support


def test_targets_are_the_24_largest_errors(planned, targets):
    _, report = planned
    top = sorted((r.error for r in targets.regions), reverse=True)[:24]
    assert sorted((t["error"] for t in report["targets"]), reverse=True) == pytest.approx(top, abs=1e-4)


def test_duplicates_from_another_chunk_are_merged(targets, captures, world, camera):
    dup = [r.__class__(**{**r.__dict__, "id": f"{r.id}-c1", "chunk": 1, "error": r.error * 0.5})
           for r in targets.regions[:5]]
    twice = TargetSet(origin=targets.origin, regions=targets.regions[:8] + tuple(dup))
    _, report = plan_reacquisition(twice, captures, world, camera, ReacqLimits(n_targets=8, max_images=40))
    assert report["counts"]["duplicates_merged"] == 5
    assert {t["id"] for t in report["targets"]} == {r.id for r in targets.regions[:8]}
    assert report["mission"]["image_count"] <= 40


def test_reacquisition_mission_exports_unchanged(planned):
    from ofs_mission.adapters.export import export_mission

    mission, _ = planned
    plan = json.loads(export_mission(mission, "plan", 0))
    assert plan["fileType"] == "Plan"
    commands = [item.get("command") for item in plan["mission"]["items"]]
    legs = mission.sortie_legs(0)
    # PX4's camera_trigger ignores IMAGE_START_CAPTURE: a distance trigger start/stop per strip, kept on to a run-out
    assert commands.count(206) == 2 * len(legs) and commands.count(203) == 0 and 2000 not in commands
    assert commands.count(16) >= 3 * len(legs)  # every strip's entry, exit and run-out waypoint


@pytest.fixture
def inputs(tmp_path, targets, captures, world):
    from ofs_mission.captures import save_captures

    save_targets(targets, tmp_path / "targets.json")
    save_captures(captures, tmp_path / "captures.json")
    write_surface(world, tmp_path / "surface_samples.ply")
    return tmp_path


def test_surface_ply_round_trip(inputs, world):
    back = load_surface(inputs / "surface_samples.ply")
    assert np.allclose(back.points, world.points) and np.allclose(back.normals, world.normals)
    assert (inputs / "surface_samples.ply").stat().st_mode & 0o777 == 0o644  # written like every other output
    assert not [p.name for p in inputs.iterdir() if p.name.startswith(".")]  # no temp file left behind


def test_cli_writes_mission_report_and_picture(inputs, capsys):
    out = inputs / "out"
    code = main(["reacquire", str(inputs / "targets.json"), "--captures", str(inputs / "captures.json"),
                 "--surface", str(inputs / "surface_samples.ply"), "--camera", "mini4pro", "--targets", "10",
                 "--max-images", "60", "-o", str(out), "--json", "--extra-families"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    report = json.loads((out / "reacq_report.json").read_text())
    assert report["candidate_families"]["extra_families"] and report["candidate_families"]["by_source"]["extra"] > 0
    assert summary["mission"]["image_count"] <= 60 and summary["counts"]["targets"] == 10
    assert {p.name for p in out.iterdir()} == {"mission.json", "mission.geojson", "reacq_report.json", "reacq.png"}
    assert (out / "reacq.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "reacq_report.json").read_text())["schema"] == "ofs.reacq_report/1"


@pytest.mark.parametrize("patch, message", [
    ({"targets": "bad.json"}, "targets"),
    ({"surface": "missing.ply"}, "no such surface"),
    ({"max": "0"}, "max images"),
])
def test_cli_bad_input_is_one_line_and_writes_nothing(inputs, capsys, patch, message):
    (inputs / "bad.json").write_text('{"schema": "ofs.targets/1", "origin": {}, "regions": []}')
    out = inputs / "out_bad"
    args = ["reacquire", str(inputs / patch.get("targets", "targets.json")),
            "--captures", str(inputs / "captures.json"), "--surface", str(inputs / patch.get("surface", "surface_samples.ply")),
            "--max-images", patch.get("max", "60"), "-o", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and message in err and "\n" not in err
    assert not out.exists()


def test_photos_lie_on_the_strips_only(planned):
    mission, _ = planned
    frame = mission.frame
    for leg in mission.legs:
        a, b = (np.array(frame.to_local(w.lon_deg, w.lat_deg)) for w in leg.waypoints)
        photos = frame.to_local_array(np.array([[lon, lat] for lat, lon in leg.photos]))
        d = b - a
        t = np.clip((photos - a) @ d / (d @ d), 0.0, 1.0)
        assert np.max(np.linalg.norm(photos - (a + t[:, None] * d), axis=1)) < 0.01
        assert np.linalg.norm(photos[0] - a) < 0.01 and np.linalg.norm(photos[-1] - b) < 0.01
    assert all(not s.approach_paths or all(len(p) == 0 for p in s.approach_paths) for s in mission.sorties)


def test_final_mission_is_checked_against_the_limits(planned):
    from ofs_mission.reacq.plan import _within

    mission, report = planned
    s = mission.summary
    assert report["selection"]["trimmed_packages"] == 0  # the tour estimate is conservative here
    assert report["estimate"]["path_length_m"] >= s.path_length_m
    assert _within(mission, ReacqLimits())
    assert not _within(mission, ReacqLimits(max_images=s.image_count - 1))
    assert not _within(mission, ReacqLimits(max_time_s=s.flight_time_s - 1.0))


def test_one_strip_covers_two_adjacent_tasks(captures, world, camera):
    """Two targets 8 m apart on one facade, in separate capture tasks: one strip is credited with both."""
    from ofs_mission.reacq.config import ReacqConfig
    from ofs_mission.reacq.targets import Region

    regions = tuple(Region(id=f"t{k}", chunk=0, enu_m=(x, -20.0, 11.0), normal=(0.0, -1.0, 0.0), radius_m=1.0,
                           error=0.9) for k, x in enumerate((-24.0, -16.0)))
    targets = TargetSet(origin=DEMO_ORIGIN, regions=regions)
    cfg = ReacqConfig(group_radius_m=5.0, occlusion="none")
    _, report = plan_reacquisition(targets, captures, world, camera, ReacqLimits(n_targets=2), cfg)
    assert report["counts"]["tasks"] == 2
    groups = report["coverage"]
    assert [(g["task"], g["direction"]) for g in groups] == [(0, "N"), (1, "N")]
    assert all(g["satisfied"] for g in groups)
    by = [g["covered_by"] for g in groups]
    assert len(by[0]) == len(by[1]) == 1 and by[0] == by[1]  # the same package covers both tasks
    assert len(by[0][0]["rows"]) == 1 and report["selection"]["coverage_packages"] == 1



def test_height_limit_rejects_the_strips_above_it_with_a_reason(captures, world, camera):
    """A roof target at 95 m: nadir strips at 125 m break the 120 m limit, the obliques (≈ 116 m) fly."""
    from ofs_mission.reacq.config import ReacqConfig
    from ofs_mission.reacq.targets import Region

    roof = Region(id="tower", chunk=0, enu_m=(60.0, 60.0, 95.0), normal=(0.0, 0.0, 1.0), radius_m=1.0, error=0.9)
    cfg = ReacqConfig(occlusion="none")
    mission, report = plan_reacquisition(TargetSet(origin=DEMO_ORIGIN, regions=(roof,)), captures, world, camera,
                                         ReacqLimits(n_targets=1), cfg)
    rejected = report["selection"]["rejected"]
    assert rejected["counts"]["height"] >= 1
    assert "125.0" in rejected["height"][0]["detail"] and "120.0" in rejected["height"][0]["detail"]
    assert all(w.alt_rel_m <= 120.0 for leg in mission.legs for w in leg.waypoints)
    assert "nadir" not in {leg.direction for leg in mission.legs} and mission.legs
    nadir = next(g for g in report["coverage"] if g["direction"] == "nadir")
    assert nadir["satisfied"] is False and nadir["covered_by"] == []
    assert all(g["satisfied"] for g in report["coverage"] if g["direction"] != "nadir")


def test_trim_loop_drops_the_last_packages_until_the_mission_fits(targets, captures, world, camera):
    from ofs_mission.mission import Home
    from ofs_mission.reacq.build import build_reacq_mission
    from ofs_mission.reacq.config import ReacqConfig
    from ofs_mission.reacq.ordering import order_rows
    from ofs_mission.reacq.plan import prepare, select, trim_to_limits

    cfg, limits = ReacqConfig(occlusion="none"), ReacqLimits(n_targets=12, max_images=80)
    state = prepare(targets, captures, world, camera, limits, cfg, None, interval_mode=True)
    select(state, limits, cfg)
    order = order_rows(state.selection.all_rows(), np.zeros(2), initial=state.selection.tour)
    home = Home(lat_deg=DEMO_ORIGIN.lat_deg, lon_deg=DEMO_ORIGIN.lon_deg, alt_amsl_m=DEMO_ORIGIN.alt_m)

    def build(o):
        return build_reacq_mission(o, DEMO_ORIGIN.frame(), home, camera, cfg, True, state.targets["pos"][:, :2])

    full, _, none = trim_to_limits(order, state.selection.log, build, limits)
    assert none == 0
    log = state.selection.log
    assert len(log) >= 3
    last_two = sum(e["images"] for e in log[-2:])
    tight = ReacqLimits(n_targets=12, max_images=full.summary.image_count - last_two)
    mission, kept, trimmed = trim_to_limits(order, log, build, tight)
    assert trimmed == 2 and mission.summary.image_count == full.summary.image_count - last_two
    dropped = {(e["family"], r) for e in log[-2:] for r in e["rows"]}
    assert {(r.family, r.row) for r, _ in kept} == {(r.family, r.row) for r, _ in order} - dropped
    never = ReacqLimits(n_targets=12, max_images=1)
    _, kept, trimmed = trim_to_limits(order, log, build, never)
    assert trimmed == len(log) - 1  # the first package is never dropped
