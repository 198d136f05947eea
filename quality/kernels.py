"""Compiled (numba) inner loops of the quality stage: the image branch's summed-area tables and the point
z-buffer of the visibility test.

Summed-area tables, channel-last: ``boxes_features`` then reads each box's sums in O(1). One pass over
the pixels computes the colour, squared colour, saturation, specular and clipped flags, Rec. 601
luminance, the 32-bin luminance one-hot (integral histogram) and the squared luminance differences along
x and y; numpy needed ~45 full-image temporaries and cumulative sums for the same tables (4.4× the CPU).
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # as recon.splat: open3d brings an old TBB

from numba import njit  # noqa: E402

N_TERMS = 10  # r, g, b, r², g², b², saturation, specular, clipped, luminance


@njit(cache=True, nogil=True)
def integral_tables(image: np.ndarray, bins: int, luma: np.ndarray, clip_level: float, spec_value: float,
                    spec_saturation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(H+1, W+1, 10) float64 term tables, (H+1, W+1, bins) int32 histogram tables, and the (H+1, W)
    / (H, W+1) tables of squared luminance steps along x / y, each with a leading zero row and column."""
    h, w = image.shape[0], image.shape[1]
    terms = np.zeros((h + 1, w + 1, N_TERMS))
    hist = np.zeros((h + 1, w + 1, bins), np.int32)
    gx = np.zeros((h + 1, w))
    gy = np.zeros((h, w + 1))
    row = np.zeros(N_TERMS)
    row_hist = np.zeros(bins, np.int32)
    prev_grey = np.zeros(w)
    for y in range(h):
        row[:] = 0.0
        row_hist[:] = 0
        gx_row = 0.0
        gy_row = 0.0
        last = 0.0
        for x in range(w):
            r, g, b = image[y, x, 0] / 255.0, image[y, x, 1] / 255.0, image[y, x, 2] / 255.0
            hi = max(r, g, b)
            lo = min(r, g, b)
            sat = (hi - lo) / hi if hi > 0 else 0.0
            grey = r * luma[0] + g * luma[1] + b * luma[2]
            row[0] += r
            row[1] += g
            row[2] += b
            row[3] += r * r
            row[4] += g * g
            row[5] += b * b
            row[6] += sat
            row[7] += 1.0 if (hi > spec_value and sat < spec_saturation) else 0.0
            row[8] += 1.0 if hi >= clip_level else 0.0
            row[9] += grey
            k = min(max(int(grey * bins), 0), bins - 1)
            row_hist[k] += 1
            for c in range(N_TERMS):
                terms[y + 1, x + 1, c] = terms[y, x + 1, c] + row[c]
            for c in range(bins):
                hist[y + 1, x + 1, c] = hist[y, x + 1, c] + row_hist[c]
            if x > 0:
                gx_row += (grey - last) ** 2
                gx[y + 1, x] = gx[y, x] + gx_row
            if y > 0:
                gy_row += (grey - prev_grey[x]) ** 2
                gy[y, x + 1] = gy[y - 1, x + 1] + gy_row
            prev_grey[x] = grey
            last = grey
    return terms, hist, gx, gy


def box_sums(table: np.ndarray, u0: np.ndarray, v0: np.ndarray, u1: np.ndarray, v1: np.ndarray) -> np.ndarray:
    """(K, C) sums of a channel-last (rows + 1, cols + 1, C) table over boxes [v0, v1) × [u0, u1)."""
    t = table if table.ndim == 3 else table[..., None]
    return (t[v1, u1] - t[v0, u1] - t[v1, u0] + t[v0, u0]).astype(float)


@njit(cache=True, nogil=True)
def zbuffer(points: np.ndarray, r_wc: np.ndarray, centre: np.ndarray, fx: float, fy: float, cx: float, cy: float,
            width: int, height: int, splat_px: int) -> np.ndarray:
    """(H, W) nearest camera z of ``points`` (N, 3) over a (2·splat_px + 1)² square around each point's pixel
    (x_cam = R_wc (X − C), u = fx·x/z + cx, pixel ⌊u⌋), inf where none falls; projection fused in."""
    depth = np.full((height, width), np.inf)
    for i in range(points.shape[0]):
        dx, dy, dz = points[i, 0] - centre[0], points[i, 1] - centre[1], points[i, 2] - centre[2]
        z = r_wc[2, 0] * dx + r_wc[2, 1] * dy + r_wc[2, 2] * dz
        if not z > 0:
            continue
        u = fx * (r_wc[0, 0] * dx + r_wc[0, 1] * dy + r_wc[0, 2] * dz) / z + cx
        v = fy * (r_wc[1, 0] * dx + r_wc[1, 1] * dy + r_wc[1, 2] * dz) / z + cy
        if not (-splat_px - 1 < u < width + splat_px + 1 and -splat_px - 1 < v < height + splat_px + 1):
            continue
        col, row = int(np.floor(u)), int(np.floor(v))
        for r in range(max(row - splat_px, 0), min(row + splat_px + 1, height)):
            for c in range(max(col - splat_px, 0), min(col + splat_px + 1, width)):
                if z < depth[r, c]:
                    depth[r, c] = z
    return depth
