"""The coverage job on exact placeholder poses: known overlaps, known gaps; and the job-kind registry."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import pytest

from ofs_mission.appsim.placeholder import drop_legs, placeholder_manifest, thin_every
from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.service.coverage import assess_coverage
from ofs_mission.service.jobs import JOB_KINDS, JobRunner
from ofs_mission.service.storage import Store
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import plan_survey

AREA = {"type": "Polygon", "coordinates": [[[8.5400, 47.3700], [8.5413, 47.3700], [8.5413, 47.37077],
                                           [8.5400, 47.37077], [8.5400, 47.3700]]]}


@pytest.fixture(scope="module")
def mission():
    return plan_survey(load_area(AREA), load_camera("mini4pro"), PlanSettings(altitude_m=60))


def expected_overlaps(camera, altitude_m, d):
    """(front, side) overlap by hand from the footprint cuts through the optical axis (as the dry-run test):
    nadir: the image rectangle; −45°: H·√2·w/f across the look, H/tan(45° − v/2) − H/tan(45° + v/2) along it."""
    w, h, f = camera.sensor_width_mm, camera.effective_sensor_height_mm, camera.focal_length_mm
    if d.gimbal_pitch_deg == -90.0:
        across_look, along_look, track_along_look = altitude_m * w / f, altitude_m * h / f, True
    else:
        half_v = math.atan(h / (2 * f))
        across_look = altitude_m * math.sqrt(2) * w / f
        along_look = altitude_m / math.tan(math.pi / 4 - half_v) - altitude_m / math.tan(math.pi / 4 + half_v)
        track_along_look = abs(math.cos(math.radians(d.look_azimuth_deg - d.grid_angle_deg))) > 0.5
    cut_along, cut_across = (along_look, across_look) if track_along_look else (across_look, along_look)
    return 1 - d.photo_spacing_m / cut_along, 1 - d.strip_spacing_m / cut_across


def test_full_capture_realises_the_planned_overlaps_without_gaps(mission):
    report, gaps = assess_coverage(mission, placeholder_manifest(mission).records)
    assert gaps == {} and report["gap_count"] == 0 and report["unusable_records"] == []
    nadir = report["directions"]["nadir"]
    assert nadir["front_overlap"]["min"] == pytest.approx(0.8, abs=0.005)
    assert nadir["side_overlap"]["min"] == pytest.approx(0.7, abs=0.005)
    for d in report["directions"].values():
        assert d["received_images"] == d["planned_images"] and d["covered_fraction"] == 1.0
        assert d["front_overlap"]["median"] >= d["planned_front_overlap"] - 0.005
        assert d["front_overlap"]["min"] >= d["planned_front_overlap"] - 0.005
        assert d["side_overlap"]["min"] >= d["planned_side_overlap"] - 0.005
    for s in mission.summary.directions:  # measured on footprint polygons: the hand-worked cut ratios
        d = report["directions"][s.direction]
        front, side = expected_overlaps(mission.camera, 60.0, s)
        assert (d["front_overlap"]["min"], d["side_overlap"]["min"]) == pytest.approx((front, side), abs=0.005)


def test_missing_photos_and_strips_show_up(mission):
    full, _ = assess_coverage(mission, placeholder_manifest(mission).records)
    thin, _ = assess_coverage(mission, placeholder_manifest(mission, keep=thin_every(3)).records)
    assert thin["directions"]["nadir"]["front_overlap"]["median"] == pytest.approx(1 - 3 * 0.2, abs=0.01)
    for name, d in thin["directions"].items():  # three spacings per gap: three times the unshared part
        unshared = 1 - full["directions"][name]["front_overlap"]["median"]
        assert 1 - d["front_overlap"]["median"] == pytest.approx(3 * unshared, abs=0.01)
    nadir_legs = [leg.index for leg in mission.legs if leg.direction == "nadir"]
    missing = set(nadir_legs[2:5])  # three neighbouring strips
    holes, gaps = assess_coverage(mission, placeholder_manifest(mission, keep=drop_legs(missing)).records)
    nadir = holes["directions"]["nadir"]
    assert nadir["side_overlap"]["min"] == pytest.approx(1 - 4 * 0.3, abs=0.01)
    assert set(gaps) == {"nadir"} and nadir["covered_fraction"] < 0.9
    strip_m = mission.summary.directions[0].strip_spacing_m
    assert holes["gap_area_m2"] > strip_m * 40  # at least a strip-wide band across much of the block


def test_records_off_the_plan_are_reported_not_used(mission):
    records = list(placeholder_manifest(mission).records)
    records[0] = replace(records[0], leg=999)
    records[1] = replace(records[1], gimbal_pitch_deg=-5.0)  # horizon in view: no ground footprint
    report, _ = assess_coverage(mission, records)
    assert {u["id"] for u in report["unusable_records"]} == {records[0].id, records[1].id}


def test_a_new_job_kind_is_one_registry_entry(tmp_path, mission):
    store = Store(tmp_path)
    sid = store.add_survey("x", mission.to_dict(), {})
    kinds = {**JOB_KINDS, "count": lambda ctx: {"n": len(ctx.records), "name": ctx.mission.name}}
    runner = JobRunner(store, kinds=kinds)
    job = runner.submit(sid, "count", {})
    with pytest.raises(KeyError):
        runner.submit(sid, "nope", {})
    for _ in range(200):
        state = store.get_job(job)
        if state["state"] in ("done", "failed"):
            break
        time.sleep(0.02)
    assert state["state"] == "done" and state["result"] == {"n": 0, "name": mission.name}
    assert "coverage" in JOB_KINDS
    runner.shutdown()
    store.close()
