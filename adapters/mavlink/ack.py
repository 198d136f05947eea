"""MAV_MISSION_RESULT codes → one sentence an operator can act on."""

from __future__ import annotations

from ofs_mission.errors import MissionRejectedError

ACCEPTED = 0
INVALID_SEQUENCE = 13
OPERATION_CANCELLED = 15

MESSAGES = {
    0: "mission accepted",
    1: "the vehicle is not accepting missions right now (MAV_MISSION_ERROR); is it flying or busy?",
    2: "the vehicle does not support a coordinate frame in this mission (MAV_MISSION_UNSUPPORTED_FRAME)",
    3: "the vehicle does not support a command in this mission (MAV_MISSION_UNSUPPORTED); wrong --firmware?",
    4: "the mission does not fit in the vehicle's storage (MAV_MISSION_NO_SPACE); split it into more sorties",
    5: "a mission item has an invalid parameter (MAV_MISSION_INVALID)",
    6: "a mission item has an invalid param1 (MAV_MISSION_INVALID_PARAM1)",
    7: "a mission item has an invalid param2 (MAV_MISSION_INVALID_PARAM2)",
    8: "a mission item has an invalid param3 (MAV_MISSION_INVALID_PARAM3)",
    9: "a mission item has an invalid param4 (MAV_MISSION_INVALID_PARAM4)",
    10: "a mission item has an invalid x / latitude (MAV_MISSION_INVALID_PARAM5_X)",
    11: "a mission item has an invalid y / longitude (MAV_MISSION_INVALID_PARAM6_Y)",
    12: "a mission item has an invalid z / altitude (MAV_MISSION_INVALID_PARAM7)",
    13: "the vehicle received a mission item out of sequence (MAV_MISSION_INVALID_SEQUENCE)",
    14: "the vehicle refuses missions from this ground station (MAV_MISSION_DENIED)",
    15: "the vehicle cancelled the mission transfer (MAV_MISSION_OPERATION_CANCELLED)",
}


def describe(result: int) -> str:
    """The operator's sentence for MAV_MISSION_RESULT ``result``."""
    return MESSAGES.get(result, f"the vehicle answered with unknown MAV_MISSION_RESULT {result}")


def rejected(result: int, what: str) -> MissionRejectedError:
    """A ``MissionRejectedError`` for ``result`` (its ``result`` attribute keeps the code)."""
    err = MissionRejectedError(f"{what} refused: {describe(result)}")
    err.result = result  # type: ignore[attr-defined]
    return err
