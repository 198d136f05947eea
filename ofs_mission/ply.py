"""Binary little-endian PLY of one vertex element, the one writer recon, quality and assess share (a leaf: numpy only).

The properties are the fields of a structured array, in order; open3d, CloudCompare and plyfile read the file.
"""

from __future__ import annotations

import numpy as np

PLY_TYPES = {"<f8": "double", "<f4": "float", "u1": "uchar", "<i4": "int"}  # numpy field type → PLY type


def ply_bytes(data: np.ndarray, comment: str) -> bytes:
    """The PLY file of ``data`` (a structured array of little-endian fields) with one ``comment`` header line."""
    names = data.dtype.names or ()
    types = [data.dtype[name].str.replace("|", "") for name in names]
    unknown = sorted({t for t in types if t not in PLY_TYPES})
    if unknown:
        raise ValueError(f"no PLY property type for numpy field type(s) {', '.join(unknown)}")
    header = ["ply", "format binary_little_endian 1.0", f"comment {comment}", f"element vertex {len(data)}"]
    header += [f"property {PLY_TYPES[t]} {name}" for t, name in zip(types, names, strict=True)]
    return ("\n".join([*header, "end_header"]) + "\n").encode("ascii") + data.tobytes()
