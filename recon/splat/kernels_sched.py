"""Dynamic scheduling for the numba kernels: an atomic counter that workers draw work items from.

numba's ``prange`` splits a loop into one fixed chunk per thread; tiles of an oblique view differ in cost by
orders of magnitude, and on a shared machine a thread that is descheduled holds its whole chunk. Workers
that draw the next item (costliest first) from a shared counter finish within about one item of each other.
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import njit  # noqa: E402
from numba.core import cgutils  # noqa: E402
from numba.extending import intrinsic  # noqa: E402


@intrinsic
def fetch_add(typingctx, array, index, value):  # type: ignore[no-untyped-def]  # noqa: ARG001
    """``old = array[index]; array[index] += value`` as one atomic operation (integer arrays); returns ``old``."""
    sig = array.dtype(array, index, value)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        arr, idx, val = args
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, arr)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [idx])
        return builder.atomic_rmw("add", ptr, context.cast(builder, val, signature.args[2], aryty.dtype), "monotonic")

    return sig, codegen


@njit(cache=True)
def costliest_first(offsets: np.ndarray) -> np.ndarray:
    """Tile indices ordered by their list length, longest first (ties in index order)."""
    return np.argsort(offsets[:-1] - offsets[1:], kind="mergesort")
