"""Tile rasteriser of screen-space Gaussians (numba): binning, depth order, compositing and its backward.

Every Gaussian goes to every 16×16 tile its opacity-aware ellipse box touches (the box holds every pixel
where its alpha reaches 1/255), with no cap per tile. Tiles are composited front to back with the 3DGS
rules (alpha ≤ 0.99, skip below 1/255, stop when transmittance would fall below 1e-4). Inside a tile the
loop runs Gaussian by Gaussian over only the pixel spans of its ellipse (row by row), so the work is the
covered pixels × overlaps, not the tile area × overlaps; along a span G is updated by two multiplications
per pixel (two exp calls per row). The backward walks the same spans back to front with per-pixel state,
and adds each Gaussian's per-tile sums into one buffer per worker. Arrays may be float32 (training) or
float64 (the reference tests); the arithmetic is float64 either way.
"""

from __future__ import annotations

import math
import os

import numpy as np

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from numba import get_num_threads, njit, prange  # noqa: E402

from ofs_mission.recon.splat.kernels_sched import costliest_first, fetch_add  # noqa: E402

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


def bin_tiles(mean2d: np.ndarray, cov2d: np.ndarray, opacity: np.ndarray, depth: np.ndarray,
              valid: np.ndarray, width: int, height: int) -> tuple:
    """(offsets (tiles + 1), ids): Gaussian ids per tile, front to back, tile t at ids[offsets[t]:offsets[t+1]]."""
    return _bin_tiles(mean2d, cov2d, opacity, depth, valid, width, height, get_num_threads())


@njit(cache=True, parallel=True)
def _bin_tiles(mean2d: np.ndarray, cov2d: np.ndarray, opacity: np.ndarray, depth: np.ndarray,
               valid: np.ndarray, width: int, height: int, workers: int) -> tuple:
    """``bin_tiles`` in parallel: boxes and counts over Gaussians, the fill over bands of tile rows (each band
    in index order), then each tile's list stably sorted by depth (tiles drawn longest first from a shared counter),
    which is the order of one global stable sort."""
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    n_tiles = tiles_x * tiles_y
    n = mean2d.shape[0]
    workers = max(1, min(workers, tiles_y))
    boxes = np.empty((n, 4), np.int32)
    for i in prange(n):
        x0, x1, y0, y1 = tile_box(mean2d, cov2d, opacity, valid, i, width, height)
        boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3] = x0, x1, y0, y1
    per_worker = np.zeros((workers, n_tiles), np.int64)
    chunk = (n + workers - 1) // workers
    for wk in prange(workers):
        for i in range(wk * chunk, min(n, (wk + 1) * chunk)):
            for ty in range(boxes[i, 2], boxes[i, 3]):
                for tx in range(boxes[i, 0], boxes[i, 1]):
                    per_worker[wk, ty * tiles_x + tx] += 1
    offsets = np.zeros(n_tiles + 1, np.int64)
    for t in range(n_tiles):
        s = 0
        for wk in range(workers):
            s += per_worker[wk, t]
        offsets[t + 1] = offsets[t] + s
    ids = np.empty(offsets[-1], np.int32)
    band = (tiles_y + workers - 1) // workers
    for wk in prange(workers):
        r0, r1 = wk * band, min(tiles_y, (wk + 1) * band)
        base = r0 * tiles_x
        fill = offsets[base:r1 * tiles_x].copy()
        for i in range(n):
            for ty in range(max(boxes[i, 2], r0), min(boxes[i, 3], r1)):
                for tx in range(boxes[i, 0], boxes[i, 1]):
                    t = ty * tiles_x + tx - base
                    ids[fill[t]] = i
                    fill[t] += 1
    longest = costliest_first(offsets)
    counter = np.zeros(1, np.int64)
    for _ in prange(workers):
        while True:
            j = fetch_add(counter, 0, 1)
            if j >= n_tiles:
                break
            t = longest[j]
            s, e = offsets[t], offsets[t + 1]
            if e - s > 1:
                seg = ids[s:e].copy()
                order = np.argsort(depth[seg], kind="mergesort")
                for q in range(e - s):
                    ids[s + q] = seg[order[q]]
    return offsets, ids


SPAN_EPS = 1e-6  # px: spans are widened by this much; the exact alpha test inside decides
# no nnan/ninf: a degenerate conic must not become undefined behaviour; the rest only reorders float64 arithmetic
FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, inline="always")
def _gaussian(mean2d: np.ndarray, conic: np.ndarray, opacity: np.ndarray, g: int) -> tuple:
    """Gaussian g's screen mean, conic, opacity and 1/255 level k² as float64 scalars."""
    op = float(opacity[g])
    return float(mean2d[g, 0]), float(mean2d[g, 1]), float(conic[g, 0]), float(conic[g, 1]), \
        float(conic[g, 2]), op, 2.0 * math.log(255.0 * op)


@njit(cache=True, inline="always")
def _rows(my: float, a: float, b: float, c: float, k2: float, y0: int, y1: int) -> tuple:
    """Rows [lo, hi] of the tile (y0 … y1 - 1) that the Gaussian's 1/255 ellipse can reach."""
    ry = math.sqrt(max(k2 * a / (a * c - b * b), 0.0))
    return max(y0, int(math.ceil(my - ry - 0.5 - SPAN_EPS))), min(y1 - 1, int(math.floor(my + ry - 0.5 + SPAN_EPS)))


@njit(cache=True, inline="always")
def _ellipse(a: float, b: float, c: float, k2: float) -> tuple:
    """Per-Gaussian constants of its row spans: half-width² = q dy² + r around x = mx − b dy / a."""
    inv_a = 1.0 / a
    return inv_a, (b * b - a * c) * inv_a * inv_a, k2 * inv_a, -SPAN_EPS * inv_a * inv_a


@njit(cache=True, inline="always")
def _span(mx: float, b: float, ell: tuple, dy: float, x0: int, x1: int) -> tuple:
    """Pixel columns [lo, hi] inside the tile (x0 … x1 - 1) of the row ``dy`` below the mean, within the ellipse."""
    inv_a, q, r, eps = ell
    val = q * dy * dy + r
    if val < eps:
        return 1, 0
    half = math.sqrt(max(val, 0.0))
    centre = mx - b * dy * inv_a - 0.5
    return max(x0, int(math.ceil(centre - half - SPAN_EPS))), min(x1 - 1, int(math.floor(centre + half + SPAN_EPS)))


@njit(cache=True, inline="always")
def _row_start(dx: float, dy: float, a: float, b: float, c: float) -> tuple:
    """G at the span's first pixel and the factor to the next one; along a row G(dx + 1) = G(dx) · step and
    step(dx + 1) = step(dx) · exp(−a), so a row costs two exp calls instead of one per pixel."""
    power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
    return math.exp(min(power, 0.0)), math.exp(-a * dx - 0.5 * a - b * dy)


@njit(cache=True, parallel=True, fastmath=FAST)
def rasterize_forward(offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                      opacity: np.ndarray, colors: np.ndarray, background: np.ndarray, width: int, height: int,
                      image: np.ndarray, t_final: np.ndarray, n_last: np.ndarray, blends: np.ndarray) -> None:
    """Composite every tile front to back into ``image`` (H, W, 3); keeps final T and the last list index + 1.

    ``blends`` (one slot per worker, its length is the worker count) receives the (pixel, Gaussian) pairs
    composited: the work the kernel does, ∝ covered pixels × Gaussians per pixel.
    Workers draw tiles, longest list first, from a shared counter (each pixel's result does not depend on who
    renders it); arrays may be float32 or float64, the arithmetic is float64.
    """
    tiles_x = (width + TILE - 1) // TILE
    n_tiles = offsets.shape[0] - 1
    workers = blends.shape[0]
    order = costliest_first(offsets)
    counter = np.zeros(1, np.int64)
    for wk in prange(workers):
        count = 0
        trans = np.empty(TILE * TILE)
        col = np.empty((TILE * TILE, 3))
        last = np.empty(TILE * TILE, np.int64)
        done = np.empty(TILE * TILE, np.bool_)
        while True:
            j = fetch_add(counter, 0, 1)
            if j >= n_tiles:
                break
            tile = order[j]
            x0, y0 = (tile % tiles_x) * TILE, (tile // tiles_x) * TILE
            x1, y1 = min(x0 + TILE, width), min(y0 + TILE, height)
            start, end = offsets[tile], offsets[tile + 1]
            trans[:] = 1.0
            col[:] = 0.0
            last[:] = start
            done[:] = False
            n_open = (x1 - x0) * (y1 - y0)
            for k in range(start, end):
                g = ids[k]
                mx, my, a, b, c, op, k2 = _gaussian(mean2d, conic, opacity, g)
                cr, cg, cb = float(colors[g, 0]), float(colors[g, 1]), float(colors[g, 2])
                rlo, rhi = _rows(my, a, b, c, k2, y0, y1)
                ell = _ellipse(a, b, c, k2)
                q_a = math.exp(-a)
                for py in range(rlo, rhi + 1):
                    dy = py + 0.5 - my
                    lo, hi = _span(mx, b, ell, dy, x0, x1)
                    gauss, step = _row_start(lo + 0.5 - mx, dy, a, b, c)
                    base = (py - y0) * TILE - x0
                    for px in range(lo, hi + 1):
                        p = base + px
                        gp = gauss
                        gauss *= step
                        step *= q_a
                        if done[p]:
                            continue
                        alpha = min(ALPHA_MAX, op * gp)
                        if alpha < ALPHA_MIN:
                            continue
                        t = trans[p]
                        test = t * (1.0 - alpha)
                        if test < T_MIN:
                            done[p] = True
                            n_open -= 1
                            continue
                        w = alpha * t
                        col[p, 0] += w * cr
                        col[p, 1] += w * cg
                        col[p, 2] += w * cb
                        trans[p] = test
                        last[p] = k + 1
                        count += 1
                if n_open == 0:
                    break
            for py in range(y0, y1):
                for px in range(x0, x1):
                    p = (py - y0) * TILE + (px - x0)
                    for ch in range(3):
                        image[py, px, ch] = col[p, ch] + trans[p] * background[ch]
                    t_final[py, px] = trans[p]
                    n_last[py, px] = last[p]
        blends[wk] = count


@njit(cache=True, parallel=True)
def rasterize_backward(offsets: np.ndarray, ids: np.ndarray, mean2d: np.ndarray, conic: np.ndarray,
                       opacity: np.ndarray, colors: np.ndarray, background: np.ndarray, width: int, height: int,
                       t_final: np.ndarray, n_last: np.ndarray, g_image: np.ndarray, out: np.ndarray,
                       workers: int) -> None:
    """Per-Gaussian gradients (GRAD_COLS columns) of ⟨g_image, image⟩ into ``out`` (its dtype).

    Worker 0 adds straight into ``out``, the others into one buffer each, summed at the end (tiles round robin).
    """
    tiles_x = (width + TILE - 1) // TILE
    n_tiles = offsets.shape[0] - 1
    n = mean2d.shape[0]
    buf = np.zeros((max(workers - 1, 0), n, GRAD_COLS), out.dtype)
    out[:] = 0.0
    for wk in prange(workers):
        acc = out if wk == 0 else buf[wk - 1]
        _tiles_backward(wk, workers, n_tiles, tiles_x, offsets, ids, mean2d, conic, opacity, colors, background,
                        width, height, t_final, n_last, g_image, acc)
    if workers > 1:
        for i in prange(n):
            for c in range(GRAD_COLS):
                s = out[i, c]
                for wk in range(workers - 1):
                    s += buf[wk, i, c]
                out[i, c] = s


@njit(cache=True, fastmath=FAST)
def _tiles_backward(wk, workers, n_tiles, tiles_x, offsets, ids, mean2d, conic, opacity, colors, background,
                    width, height, t_final, n_last, g_image, acc):
    """The 3DGS backward of tiles wk, wk + workers, …: Gaussian by Gaussian back to front, per-pixel state local."""
    trans = np.empty(TILE * TILE)
    behind = np.empty((TILE * TILE, 3))  # colour of everything behind the current Gaussian, seen through it
    last_alpha = np.empty(TILE * TILE)
    last_col = np.empty((TILE * TILE, 3))
    bg_dot = np.empty(TILE * TILE)
    t_end = np.empty(TILE * TILE)
    gimg = np.empty((TILE * TILE, 3))
    stop = np.empty(TILE * TILE, np.int64)
    for tile in range(wk, n_tiles, workers):
        x0, y0 = (tile % tiles_x) * TILE, (tile // tiles_x) * TILE
        x1, y1 = min(x0 + TILE, width), min(y0 + TILE, height)
        start = offsets[tile]
        behind[:] = 0.0
        last_alpha[:] = 0.0
        last_col[:] = 0.0
        k_end = start
        for py in range(y0, y1):
            for px in range(x0, x1):
                p = (py - y0) * TILE + (px - x0)
                trans[p] = t_final[py, px]
                t_end[p] = t_final[py, px]
                stop[p] = n_last[py, px]
                k_end = max(k_end, stop[p])
                d = 0.0
                for ch in range(3):
                    gimg[p, ch] = g_image[py, px, ch]
                    d += background[ch] * g_image[py, px, ch]
                bg_dot[p] = d
        for k in range(k_end - 1, start - 1, -1):
            g = ids[k]
            mx, my, a, b, c, op, k2 = _gaussian(mean2d, conic, opacity, g)
            cr, cg, cb = float(colors[g, 0]), float(colors[g, 1]), float(colors[g, 2])
            rlo, rhi = _rows(my, a, b, c, k2, y0, y1)
            ell = _ellipse(a, b, c, k2)
            q_a = math.exp(-a)
            l0 = l1 = l2 = l3 = l4 = l5 = l6 = l7 = l8 = l9 = 0.0  # scalars: kept in registers
            for py in range(rlo, rhi + 1):
                dy = py + 0.5 - my
                lo, hi = _span(mx, b, ell, dy, x0, x1)
                g_next, step = _row_start(lo + 0.5 - mx, dy, a, b, c)
                base = (py - y0) * TILE - x0
                for px in range(lo, hi + 1):
                    p = base + px
                    gauss = g_next
                    g_next *= step
                    step *= q_a
                    if k >= stop[p]:
                        continue
                    dx = px + 0.5 - mx
                    alpha = min(ALPHA_MAX, op * gauss)
                    if alpha < ALPHA_MIN:
                        continue
                    one_minus = 1.0 - alpha
                    t = trans[p] / one_minus
                    trans[p] = t
                    w = alpha * t
                    la = last_alpha[p]
                    g0, g1, g2 = gimg[p, 0], gimg[p, 1], gimg[p, 2]
                    l6 += w * g0
                    l7 += w * g1
                    l8 += w * g2
                    b0 = la * last_col[p, 0] + (1.0 - la) * behind[p, 0]
                    b1 = la * last_col[p, 1] + (1.0 - la) * behind[p, 1]
                    b2 = la * last_col[p, 2] + (1.0 - la) * behind[p, 2]
                    behind[p, 0], behind[p, 1], behind[p, 2] = b0, b1, b2
                    last_col[p, 0], last_col[p, 1], last_col[p, 2] = cr, cg, cb
                    g_alpha = ((cr - b0) * g0 + (cg - b1) * g1 + (cb - b2) * g2) * t - t_end[p] / one_minus * bg_dot[p]
                    l9 += w
                    last_alpha[p] = alpha
                    if op * gauss >= ALPHA_MAX:  # clamped: alpha does not move with G or the opacity
                        continue
                    l5 += gauss * g_alpha
                    g_power = g_alpha * op * gauss
                    l0 += g_power * (a * dx + b * dy)
                    l1 += g_power * (b * dx + c * dy)
                    l2 += g_power * (-0.5 * dx * dx)
                    l3 += g_power * (-dx * dy)
                    l4 += g_power * (-0.5 * dy * dy)
            acc[g, 0] += l0
            acc[g, 1] += l1
            acc[g, 2] += l2
            acc[g, 3] += l3
            acc[g, 4] += l4
            acc[g, 5] += l5
            acc[g, 6] += l6
            acc[g, 7] += l7
            acc[g, 8] += l8
            acc[g, 9] += l9
