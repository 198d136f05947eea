"""Step 6: order the selected strips to reduce transit, with the LKH solver (elkai).

Each strip is two TSP nodes (its ends) joined by a zero-cost edge; every other edge costs its 3-D
distance plus a constant larger than any tour, so the optimal tour flies every strip end to end and
only chooses the order and direction. Home (ground) is node 0. The result is never longer than the
input order: if LKH's tour were, the input order is kept.
"""

from __future__ import annotations

import numpy as np

from ofs_mission.reacq.candidates import Row


def transit_length_m(order: list[tuple[Row, bool]], home_xy: np.ndarray) -> float:
    """Transit (not strip) length of home → strips in this order and direction → home."""
    pos, total = np.array([*home_xy, 0.0]), 0.0
    for row, rev in order:
        s, e = row.ends_3d(rev)
        total += float(np.linalg.norm(s - pos))
        pos = e
    return total + float(np.linalg.norm(np.array([*home_xy, 0.0]) - pos))


def order_rows(rows: list[Row], home_xy: np.ndarray, runs: int | None = None,
               initial: list[tuple[Row, bool]] | None = None) -> list[tuple[Row, bool]]:
    """(row, reversed) in flight order minimising transit; falls back to ``initial`` (or input) order."""
    initial = initial if initial is not None else [(r, False) for r in rows]
    if len(rows) <= 1:
        return initial
    import elkai

    pts = [np.array([*home_xy, 0.0])]
    for row in rows:
        pts.extend(row.ends_3d())
    p = np.array(pts)
    dist = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    big = 10.0 * (dist.max() * len(p) + 1.0)
    cost = dist + big
    np.fill_diagonal(cost, 0.0)
    for k in range(len(rows)):
        cost[2 * k + 1, 2 * k + 2] = cost[2 * k + 2, 2 * k + 1] = 0.0
    if runs is None:  # LKH restarts: 10 for mission-sized problems, fewer for hundreds of strips
        runs = max(1, min(10, 400 // len(rows)))
    tour = elkai.DistanceMatrix(cost.tolist()).solve_tsp(runs=runs)
    order = _decode(tour, rows)
    if transit_length_m(order, home_xy) <= transit_length_m(initial, home_xy) + 1e-9:
        return order
    return initial


def _decode(tour: list[int], rows: list[Row]) -> list[tuple[Row, bool]]:
    seq = [n for n in tour if n != 0]
    out, seen = [], set()
    for n in seq:
        k = (n - 1) // 2
        if k in seen:
            continue
        seen.add(k)
        out.append((rows[k], n % 2 == 0))  # entered at its end node → flown reversed
    return out
