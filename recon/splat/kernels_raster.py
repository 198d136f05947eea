"""Tile rasteriser of screen-space Gaussians (numba): binning, depth order, compositing and its backward.

Every Gaussian goes to every 16×16 tile its opacity-aware ellipse box touches (the box holds every pixel
where its alpha reaches 1/255), with no cap per tile. Tiles are composited front to back with the 3DGS
rules (alpha ≤ 0.99, skip below 1/255, stop when transmittance would fall below 1e-4). Inside a tile the
loop runs Gaussian by Gaussian over only the pixel spans of its ellipse (row by row), so the work is the
covered pixels × overlaps, not the tile area × overlaps; the backward walks the same spans back to front
with per-pixel state, and adds each Gaussian's per-tile sums into one buffer per worker.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import njit, prange  # noqa: E402

TILE = 16
ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4
GRAD_COLS = 10  # mean2d 0-1, conic 2-4, opacity 5, colour 6-8, contribution (Σ alpha·T) 9


@njit(cache=True)
def tile_box(mean2d: np.ndarray, cov2d: np.ndarray, opacity: np.ndarray, valid: np.ndarray, i: int,
             width: int, height: int) -> tuple:
    """Tile range (x0, x1, y0, y1), end-exclusive, of pixels where Gaussian i can reach alpha 1/255."""
    op = opacity[i]
    if not valid[i] or op * 255.0 <= 1.0:
        return 0, 0, 0, 0
    k2 = 2.0 * math.log(255.0 * op)
    rx = math.sqrt(k2 * cov2d[i, 0])
    ry = math.sqrt(k2 * cov2d[i, 2])
    # pixel j has its centre at j + 0.5
    jx0 = max(int(math.ceil(mean2d[i, 0] - rx - 0.5)), 0)
    jx1 = min(int(math.floor(mean2d[i, 0] + rx - 0.5)), width - 1)
    jy0 = max(int(math.ceil(mean2d[i, 1] - ry - 0.5)), 0)
    jy1 = min(int(math.floor(mean2d[i, 1] + ry - 0.5)), height - 1)
    if jx1 < jx0 or jy1 < jy0:
        return 0, 0, 0, 0
    return jx0 // TILE, jx1 // TILE + 1, jy0 // TILE, jy1 // TILE + 1


@njit(cache=True)
def bin_tiles(mean2d: np.ndarray, cov2d: np.ndarray, opacity: np.ndarray, depth: np.ndarray,
              valid: np.ndarray, width: int, height: int) -> tuple:
    """(offsets (tiles + 1), ids): Gaussian ids per tile, front to back, tile t at ids[offsets[t]:offsets[t+1]]."""
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    n_tiles = tiles_x * tiles_y
    counts = np.zeros(n_tiles + 1, np.int64)
    n = mean2d.shape[0]
    boxes = np.zeros((n, 4), np.int64)
    for i in range(n):
        x0, x1, y0, y1 = tile_box(mean2d, cov2d, opacity, valid, i, width, height)
        boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3] = x0, x1, y0, y1
        for ty in range(y0, y1):
            for tx in range(x0, x1):
                counts[ty * tiles_x + tx + 1] += 1
    offsets = np.cumsum(counts)
    ids = np.empty(offsets[-1], np.int32)
    fill = offsets[:-1].copy()
    order = np.argsort(depth, kind="mergesort")
    for k in range(n):
        i = order[k]
        for ty in range(boxes[i, 2], boxes[i, 3]):
            for tx in range(boxes[i, 0], boxes[i, 1]):
                t = ty * tiles_x + tx
                ids[fill[t]] = i
                fill[t] += 1
    return offsets, ids


SPAN_EPS = 1e-6  # px: spans are widened by this much; the exact alpha test inside decides


@njit(cache=True, inline="always")
def _alpha(mean2d: np.ndarray, conic: np.ndarray, opacity: np.ndarray, g: int, px: float, py: float) -> tuple:
    dx = px - mean2d[g, 0]
    dy = py - mean2d[g, 1]
    power = -0.5 * (conic[g, 0] * dx * dx + conic[g, 2] * dy * dy) - conic[g, 1] * dx * dy
    if power > 0.0:
        return 0.0, 0.0, dx, dy
    gauss = math.exp(power)
    return min(ALPHA_MAX, opacity[g] * gauss), gauss, dx, dy


@njit(cache=True, inline="always")
def _rows(mean2d: np.ndarray, conic: np.ndarray, opacity: np.ndarray, g: int, y0: int, y1: int) -> tuple:
    """Rows [lo, hi] of the tile (y0 … y1 - 1) that Gaussian g's 1/255 ellipse can reach, and its k²."""
    a, b, c = conic[g, 0], conic[g, 1], conic[g, 2]
    k2 = 2.0 * math.log(255.0 * opacity[g])
    ry = math.sqrt(max(k2 * a / (a * c - b * b), 0.0))
    lo = max(y0, int(math.ceil(mean2d[g, 1] - ry - 0.5 - SPAN_EPS)))
    hi = min(y1 - 1, int(math.floor(mean2d[g, 1] + ry - 0.5 + SPAN_EPS)))
    return lo, hi, k2


@njit(cache=True, inline="always")
def _span(mean2d: np.ndarray, conic: np.ndarray, g: int, py: int, k2: float, x0: int, x1: int) -> tuple:
    """Pixel columns [lo, hi] of row py inside the tile (x0 … x1 - 1) within Gaussian g's ellipse."""
    a, b, c = conic[g, 0], conic[g, 1], conic[g, 2]
    dy = py + 0.5 - mean2d[g, 1]
    disc = b * b * dy * dy - a * (c * dy * dy - k2)
    if disc < -SPAN_EPS:
        return 1, 0
    sq = math.sqrt(max(disc, 0.0))
    lo = max(x0, int(math.ceil(mean2d[g, 0] + (-b * dy - sq) / a - 0.5 - SPAN_EPS)))
    hi = min(x1 - 1, int(math.floor(mean2d[g, 0] + (-b * dy + sq) / a - 0.5 + SPAN_EPS)))
    return lo, hi


@njit(cache=True, parallel=True)
def rasterize_forward(offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                      opacity: np.ndarray, colors: np.ndarray, background: np.ndarray, width: int, height: int,
                      image: np.ndarray, t_final: np.ndarray, n_last: np.ndarray) -> None:
    """Composite every tile front to back into ``image`` (H, W, 3); keeps final T and the last list index + 1."""
    tiles_x = (width + TILE - 1) // TILE
    n_tiles = offsets.shape[0] - 1
    for tile in prange(n_tiles):
        x0, y0 = (tile % tiles_x) * TILE, (tile // tiles_x) * TILE
        x1, y1 = min(x0 + TILE, width), min(y0 + TILE, height)
        start, end = offsets[tile], offsets[tile + 1]
        trans = np.ones(TILE * TILE)
        col = np.zeros((TILE * TILE, 3))
        last = np.full(TILE * TILE, start)
        done = np.zeros(TILE * TILE, np.bool_)
        n_open = (x1 - x0) * (y1 - y0)
        for k in range(start, end):
            g = ids[k]
            rlo, rhi, k2 = _rows(mean2d, conic, opacity, g, y0, y1)
            for py in range(rlo, rhi + 1):
                lo, hi = _span(mean2d, conic, g, py, k2, x0, x1)
                for px in range(lo, hi + 1):
                    p = (py - y0) * TILE + (px - x0)
                    if done[p]:
                        continue
                    alpha, _, _, _ = _alpha(mean2d, conic, opacity, g, px + 0.5, py + 0.5)
                    if alpha < ALPHA_MIN:
                        continue
                    test = trans[p] * (1.0 - alpha)
                    if test < T_MIN:
                        done[p] = True
                        n_open -= 1
                        continue
                    w = alpha * trans[p]
                    for ch in range(3):
                        col[p, ch] += w * colors[g, ch]
                    trans[p] = test
                    last[p] = k + 1
            if n_open == 0:
                break
        for py in range(y0, y1):
            for px in range(x0, x1):
                p = (py - y0) * TILE + (px - x0)
                for ch in range(3):
                    image[py, px, ch] = col[p, ch] + trans[p] * background[ch]
                t_final[py, px] = trans[p]
                n_last[py, px] = last[p]


@njit(cache=True, parallel=True)
def rasterize_backward(offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                       opacity: np.ndarray, colors: np.ndarray, background: np.ndarray, width: int, height: int,
                       t_final: np.ndarray, n_last: np.ndarray, g_image: np.ndarray, out: np.ndarray,
                       workers: int) -> None:
    """Per-Gaussian gradients (GRAD_COLS columns) of ⟨g_image, image⟩, one buffer per worker, summed into ``out``."""
    tiles_x = (width + TILE - 1) // TILE
    n_tiles = offsets.shape[0] - 1
    n = mean2d.shape[0]
    buf = np.zeros((workers, n, GRAD_COLS))
    for wk in prange(workers):
        for tile in range(wk, n_tiles, workers):
            _tile_backward(tile, tiles_x, offsets, ids, mean2d, conic, opacity, colors, background, width, height,
                           t_final, n_last, g_image, buf[wk])
    for i in prange(n):
        for c in range(GRAD_COLS):
            s = 0.0
            for wk in range(workers):
                s += buf[wk, i, c]
            out[i, c] = s


@njit(cache=True)
def _tile_backward(tile, tiles_x, offsets, ids, mean2d, conic, opacity, colors, background, width, height,
                   t_final, n_last, g_image, acc):
    """The 3DGS backward of one tile, Gaussian by Gaussian back to front, per-pixel state in local arrays."""
    x0, y0 = (tile % tiles_x) * TILE, (tile // tiles_x) * TILE
    x1, y1 = min(x0 + TILE, width), min(y0 + TILE, height)
    start = offsets[tile]
    trans = np.ones(TILE * TILE)
    behind = np.zeros((TILE * TILE, 3))  # colour of everything behind the current Gaussian, seen through it
    last_alpha = np.zeros(TILE * TILE)
    last_col = np.zeros((TILE * TILE, 3))
    bg_dot = np.zeros(TILE * TILE)
    stop = np.zeros(TILE * TILE, np.int64)
    k_end = start
    for py in range(y0, y1):
        for px in range(x0, x1):
            p = (py - y0) * TILE + (px - x0)
            trans[p] = t_final[py, px]
            stop[p] = n_last[py, px]
            k_end = max(k_end, stop[p])
            for ch in range(3):
                bg_dot[p] += background[ch] * g_image[py, px, ch]
    loc = np.zeros(GRAD_COLS)
    for k in range(k_end - 1, start - 1, -1):
        g = ids[k]
        loc[:] = 0.0
        op = opacity[g]
        a, b, c = conic[g, 0], conic[g, 1], conic[g, 2]
        rlo, rhi, k2 = _rows(mean2d, conic, opacity, g, y0, y1)
        for py in range(rlo, rhi + 1):
            lo, hi = _span(mean2d, conic, g, py, k2, x0, x1)
            for px in range(lo, hi + 1):
                p = (py - y0) * TILE + (px - x0)
                if k >= stop[p]:
                    continue
                alpha, gauss, dx, dy = _alpha(mean2d, conic, opacity, g, px + 0.5, py + 0.5)
                if alpha < ALPHA_MIN:
                    continue
                trans[p] = trans[p] / (1.0 - alpha)
                w = alpha * trans[p]
                la = last_alpha[p]
                g_alpha = 0.0
                for ch in range(3):
                    gp = g_image[py, px, ch]
                    loc[6 + ch] += w * gp
                    behind[p, ch] = la * last_col[p, ch] + (1.0 - la) * behind[p, ch]
                    last_col[p, ch] = colors[g, ch]
                    g_alpha += (colors[g, ch] - behind[p, ch]) * gp
                loc[9] += w
                g_alpha = g_alpha * trans[p] - t_final[py, px] / (1.0 - alpha) * bg_dot[p]
                last_alpha[p] = alpha
                if op * gauss >= ALPHA_MAX:  # clamped: alpha does not move with G or the opacity
                    continue
                loc[5] += gauss * g_alpha
                g_power = g_alpha * op * gauss
                loc[0] += g_power * (a * dx + b * dy)
                loc[1] += g_power * (b * dx + c * dy)
                loc[2] += g_power * (-0.5 * dx * dx)
                loc[3] += g_power * (-dx * dy)
                loc[4] += g_power * (-0.5 * dy * dy)
        for col in range(GRAD_COLS):
            acc[g, col] += loc[col]
