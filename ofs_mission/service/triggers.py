"""Jobs the service starts by itself: when a sortie's last frame arrives, assess it (``quality``) or, on a
reacquisition survey, register its frames into the assessed model (``register``).

A sortie counts as in when its last planned photo or its planned number of frames has arrived, whichever
comes first; each sortie triggers once (a job for it already in the database also counts).
"""

from __future__ import annotations

import logging
import threading
from typing import Any

from ofs_mission.service.jobs import check_params

log = logging.getLogger(__name__)


class AutoJobs:
    """Starts one heavy job per completed sortie."""

    def __init__(self, store: Any, jobs: Any, enabled: bool = True, quality_params: dict | None = None) -> None:
        self.store, self.jobs, self.enabled = store, jobs, enabled
        self.quality_params = dict(quality_params or {})
        check_params("quality", {**self.quality_params, "sortie": 1})  # a bad limit fails at start, not per upload
        self._started: set[tuple[str, int]] = set()
        self._lock = threading.Lock()

    def on_capture(self, survey_id: str, mission: Any, sortie: int, leg: int, photo_index: int | None) -> str | None:
        """Call after a new capture is committed; returns the id of a job it started, if any."""
        if not self.enabled or not 0 <= sortie < len(mission.sorties):
            return None
        s = mission.sorties[sortie]
        last_leg = s.leg_indices[-1] if s.leg_indices else -1
        last = leg == last_leg and photo_index is not None and photo_index >= mission.legs[last_leg].photo_count - 1
        if not last and self.store.sortie_capture_count(survey_id, sortie) < s.image_count:
            return None
        with self._lock:
            if (survey_id, sortie) in self._started:
                return None
            self._started.add((survey_id, sortie))
        kind = "register" if self.store.survey_request(survey_id).get("reacquisition_of") else "quality"
        if any(j["params"].get("sortie") == sortie + 1 for j in self.store.list_jobs(survey_id, kind)):
            return None
        params = {**(self.quality_params if kind == "quality" else {}), "sortie": sortie + 1}
        try:
            job_id: str = self.jobs.submit(survey_id, kind, params)
        except Exception:  # the frame is stored whatever happens here: its upload must still succeed
            log.exception("sortie %d of survey %s is in, but its %s job could not start", sortie + 1, survey_id, kind)
            with self._lock:
                self._started.discard((survey_id, sortie))  # the next frame of the sortie tries again
            return None
        log.info("sortie %d of survey %s is in: started %s job %s", sortie + 1, survey_id, kind, job_id)
        return job_id
