"""The shared PLY writer: header from the structured array's fields, then the raw little-endian records."""

import struct

import numpy as np
import pytest

from ofs_mission.ply import ply_bytes


def test_header_and_records_are_exact():
    data = np.zeros(2, [("x", "<f8"), ("red", "u1"), ("n", "<i4"), ("e", "<f4")])
    data["x"], data["red"], data["n"], data["e"] = [1.5, -2.0], [7, 255], [3, -1], [0.25, 0.5]
    raw = ply_bytes(data, "test cloud")
    head = (b"ply\nformat binary_little_endian 1.0\ncomment test cloud\nelement vertex 2\n"
            b"property double x\nproperty uchar red\nproperty int n\nproperty float e\nend_header\n")
    assert raw[:len(head)] == head and len(raw) == len(head) + 2 * 17
    assert struct.unpack("<dBif", raw[len(head):len(head) + 17]) == (1.5, 7, 3, 0.25)
    assert struct.unpack("<dBif", raw[len(head) + 17:]) == (-2.0, 255, -1, 0.5)


def test_a_field_type_ply_has_no_name_for_is_refused():
    with pytest.raises(ValueError, match="<u8"):
        ply_bytes(np.zeros(1, [("x", "<u8")]), "bad")
