"""Golden files are never written by a normal test run: a missing one fails, a changed one fails."""

from __future__ import annotations

import os

import pytest

from ofs_mission.adapters.mavlink import qgc

pytestmark = pytest.mark.skipif(os.environ.get("OFS_REGEN_GOLDEN") == "1", reason="regenerating goldens")


def test_a_missing_golden_fails_and_is_not_written(golden):
    from pathlib import Path

    name = "no-such-golden.bin"
    path = Path(__file__).with_name("golden") / name
    assert not path.exists()
    with pytest.raises(pytest.fail.Exception, match="make golden"):
        golden(name, b"anything")
    assert not path.exists()


def test_a_changed_output_fails_against_its_golden(golden, mav_mission):
    data = qgc.plan_bytes(mav_mission, 0)
    golden("small_generic-sortie1.plan", data)  # the real one matches
    with pytest.raises(AssertionError, match="differs from its golden file"):
        golden("small_generic-sortie1.plan", data.replace(b'"Plan"', b'"Plan "'))
