"""The service's own jobs: a sortie's last frame starts one job, and a job that cannot start never fails the upload."""

from __future__ import annotations

import pytest

from ofs_mission.geo.area import load_area
from ofs_mission.geo.camera import load_camera
from ofs_mission.service.triggers import AutoJobs
from ofs_mission.settings import PlanSettings
from ofs_mission.survey import plan_survey

AREA = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.5405, 47.37], [8.5405, 47.3704], [8.54, 47.3704],
                                            [8.54, 47.37]]]}


class Store:
    """The three queries AutoJobs makes, over an in-memory count."""

    def __init__(self) -> None:
        self.count = 0

    def sortie_capture_count(self, survey_id: str, sortie: int) -> int:
        return self.count

    def survey_request(self, survey_id: str) -> dict:
        return {}

    def list_jobs(self, survey_id: str, kind: str) -> list:
        return []


class Jobs:
    """Refuses the first ``fail`` submissions (a full disk, a database error), then accepts."""

    def __init__(self, fail: int) -> None:
        self.fail, self.submitted = fail, []

    def submit(self, survey_id: str, kind: str, params: dict) -> str:
        if self.fail:
            self.fail -= 1
            raise OSError("database is locked")
        self.submitted.append((kind, params))
        return f"job-{len(self.submitted)}"


def test_a_job_that_cannot_start_is_retried_by_the_next_frame_of_the_sortie():
    mission = plan_survey(load_area(AREA), load_camera("generic"), PlanSettings(altitude_m=60, directions=("nadir",)))
    sortie = mission.sorties[0]
    last = sortie.leg_indices[-1]
    store, jobs = Store(), Jobs(fail=1)
    auto = AutoJobs(store, jobs, quality_params={"max_images": 40})
    store.count = sortie.image_count
    args = ("s1", mission, 0, last, mission.legs[last].photo_count - 1)
    assert auto.on_capture(*args) is None  # the submit failed: logged, the upload is not failed
    assert auto.on_capture(*args) == "job-1"  # the sortie was not marked as started, so it tries again
    assert auto.on_capture(*args) is None  # and starts once
    assert jobs.submitted == [("quality", {"max_images": 40, "sortie": 1})]


def test_bad_automatic_job_limits_are_refused_when_the_service_starts():
    with pytest.raises(ValueError, match="max_images"):
        AutoJobs(Store(), Jobs(fail=0), quality_params={"max_images": "many"})
