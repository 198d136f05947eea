"""The coverage job on exact placeholder poses: known overlaps, known gaps; and the job-kind registry."""

from __future__ import annotations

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


def test_full_capture_realises_the_planned_overlaps_without_gaps(mission):
    report, gaps = assess_coverage(mission, placeholder_manifest(mission).records)
    assert gaps == {} and report["gap_count"] == 0 and report["unusable_records"] == []
    nadir = report["directions"]["nadir"]
    assert nadir["front_overlap"]["min"] == pytest.approx(0.8, abs=0.005)
    assert nadir["side_overlap"]["min"] == pytest.approx(0.7, abs=0.005)
    for d in report["directions"].values():
        assert d["received_images"] == d["planned_images"] and d["covered_fraction"] == 1.0
        assert d["front_overlap"]["median"] >= d["planned_front_overlap"] - 0.005
        # measured as the planner (and the dry run) measures footprints: obliques realise the plan exactly too
        assert d["front_overlap"]["min"] == pytest.approx(d["planned_front_overlap"], abs=0.005)
        assert d["side_overlap"]["min"] == pytest.approx(d["planned_side_overlap"], abs=0.005)


def test_missing_photos_and_strips_show_up(mission):
    thin, _ = assess_coverage(mission, placeholder_manifest(mission, keep=thin_every(3)).records)
    for d in thin["directions"].values():
        assert d["front_overlap"]["median"] == pytest.approx(1 - 3 * 0.2, abs=0.01)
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
