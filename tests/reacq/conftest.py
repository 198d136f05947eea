"""The synthetic box world shared by the reacquisition tests (seeded, built once per session)."""

from __future__ import annotations

import numpy as np
import pytest

from ofs_mission.captures import load_captures, save_captures
from ofs_mission.geo.camera import load_camera
from ofs_mission.reacq.config import ReacqLimits
from ofs_mission.reacq.synthetic import (
    DEMO_BOXES,
    DEMO_ORIGIN,
    box_world_samples,
    facade_targets,
    survey_captures,
)
from ofs_mission.settings import PlanSettings


@pytest.fixture(scope="session")
def camera():
    return load_camera("mini4pro")


@pytest.fixture(scope="session")
def world():
    """Ground ±70 m plus three boxes (25, 15 and 20 m high), 2 m sample spacing."""
    return box_world_samples(list(DEMO_BOXES), 70.0, 2.0)


@pytest.fixture(scope="session")
def captures(tmp_path_factory, camera):
    """A nadir-only 70 m survey over ±80 m, written and read back through the ofs.captures/1 model."""
    manifest = survey_captures(DEMO_ORIGIN, 80.0, camera,
                               PlanSettings(altitude_m=70, directions=("nadir",), front_overlap=0.7, side_overlap=0.6))
    path = tmp_path_factory.mktemp("caps") / "captures.json"
    save_captures(manifest, path)
    return load_captures(path)


@pytest.fixture(scope="session")
def targets(world):
    """30 wall regions with errors in [0.3, 1]."""
    return facade_targets(world, 30, DEMO_ORIGIN, seed=0)


@pytest.fixture(scope="session")
def planned(targets, captures, world, camera):
    """The planner's mission and report on the demo world with default limits."""
    from ofs_mission.reacq.plan import plan_reacquisition

    return plan_reacquisition(targets, captures, world, camera, ReacqLimits())


@pytest.fixture
def rng():
    return np.random.default_rng(7)
