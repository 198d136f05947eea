"""Evaluate the reacquisition planner against a five-direction local scan and a nearest-view baseline.

On seeded synthetic box cities (initial five-direction oblique survey at 80 m, wall targets), every
method flies strips from the *same* candidate set and is scored by the same measures on the same
target samples: images, planned path length and flight time (same packer and flight model), and the
target-local stereo support after adding its views to the initial survey — error-weighted best-pair
support and directional support (``ofs_mission.reacq.metrics``). These are geometric proxies of
reconstruction quality, not rendered PSNR. Target (issue 6): ≥ 40 % fewer images than the five-direction
scan for ≥ 90 % of its support.

    .venv/bin/python benchmarks/eval_reacq.py [-o eval_reacq_out]
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np

from ofs_mission.fileio import atomic_write_text
from ofs_mission.geo.camera import load_camera
from ofs_mission.mission import Home
from ofs_mission.reacq.build import build_reacq_mission
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.metrics import directional_support, view_direction_coverage
from ofs_mission.reacq.ordering import order_rows
from ofs_mission.reacq.plan import PlanState, prepare, select
from ofs_mission.reacq.support import accept_rows, history_pairs, refresh
from ofs_mission.reacq.surface import splat_occluder
from ofs_mission.reacq.synthetic import DEMO_BOXES, DEMO_ORIGIN, Box, box_world_samples, facade_targets, survey_captures
from ofs_mission.settings import PlanSettings

METHODS = ("ours", "five-direction", "five-dir-1row", "nearest-view")
SCENES = {  # name: (buildings, half size m, targets, image budget)
    "demo3": (list(DEMO_BOXES), 70.0, 24, 150),
    "city9": (None, 110.0, 30, 200),
    "city16": (None, 150.0, 40, 300),
}


def city(n: int, pitch_m: float, seed: int) -> list[Box]:
    """``n × n`` random boxes on a ``pitch_m`` raster."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        for j in range(n):
            cx, cy = (i - (n - 1) / 2) * pitch_m, (j - (n - 1) / 2) * pitch_m
            w, d, h = rng.uniform(18, 30, 2).tolist() + [float(rng.uniform(12, 35))]
            out.append(Box(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2, h))
    return out


def method_rows(state: PlanState, method: str, budget: int) -> dict[int, list[int]]:
    """Rows (per family) each method flies."""
    if method == "ours":
        return {f: sorted(r) for f, r in state.selection.rows.items() if r}
    if method == "five-direction":
        return {f.index: list(range(len(f.rows))) for f in state.families if f.source == "five"}
    if method == "five-dir-1row":  # the cheapest five-direction scan: each direction's middle row only
        return {f.index: [len(f.rows) // 2] for f in state.families if f.source == "five"}
    return nearest_view_rows(state, budget)


def nearest_view_rows(state: PlanState, budget: int) -> dict[int, list[int]]:
    """Per target by decreasing error: the candidate strip with the photo nearest to it that sees it."""
    chosen: dict[int, list[int]] = {}
    images = 0
    order = np.argsort(-state.targets["error"], kind="stable")
    for t in order:
        best = None
        for fam in state.families:
            tt = state.tables[fam.task]
            ft = tt.families[fam.index]
            hit = np.flatnonzero((tt.target == t) & tt.centre)
            if len(hit) == 0:
                continue
            p = int(hit[0])
            for j, row in enumerate(fam.rows):
                if ft.q[j, :, p].max() <= 0:
                    continue
                d = float(np.min(np.linalg.norm(np.column_stack(
                    [row.photos_xy, np.full(row.n_images, row.alt_m)]) - state.targets["pos"][t], axis=1)))
                if best is None or d < best[0]:
                    best = (d, fam.index, j, row.n_images)
        if best is None or best[2] in chosen.get(best[1], []):
            continue
        if images + best[3] > budget:
            break
        chosen.setdefault(best[1], []).append(best[2])
        images += best[3]
    return chosen


def evaluate(state: PlanState, rows: dict[int, list[int]], cfg: ReacqConfig) -> dict[str, float]:
    """Support achieved when the given rows' views are added to the initial survey (fresh H)."""
    tables = copy.deepcopy(state.tables)
    for t, tt in tables.items():
        tt.hq, tt.hu = (a.copy() for a in state.history_before[t])
        tt.hs = history_pairs(tt.hq, tt.hu, cfg)
        for ft in tt.families.values():
            refresh(ft, tt, cfg)
    fam_task = {f.index: f.task for f in state.families}
    for f, rr in rows.items():
        tt = tables[fam_task[f]]
        accept_rows(tt, tt.families[f], rr, cfg)
    w = np.concatenate([tt.w for tt in tables.values()])
    best = np.concatenate([tt.hs.max(axis=1) for tt in tables.values()])
    args = (cfg.stereo_min_deg, cfg.stereo_max_deg, cfg.kernel_sigma_deg)
    dsup = np.concatenate([directional_support(tt.hq, tt.hu, tt.normals, *args) for tt in tables.values()])
    cov = np.concatenate([view_direction_coverage(tt.hq, tt.hu, tt.normals) for tt in tables.values()])
    return {"best_pair": float(np.average(best, weights=w)), "directional": float(np.average(dsup, weights=w)),
            "direction_coverage": float(np.average(cov, weights=w))}


def flight(state: PlanState, rows: dict[int, list[int]], camera, cfg: ReacqConfig) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """Images, path and time of the method's strips, ordered by the same TSP and packed into sorties."""
    flat = [state.families[f].rows[j] for f, rr in rows.items() for j in rr]
    order = order_rows(flat, np.zeros(2))
    home = Home(lat_deg=DEMO_ORIGIN.lat_deg, lon_deg=DEMO_ORIGIN.lon_deg, alt_amsl_m=DEMO_ORIGIN.alt_m)
    m = build_reacq_mission(order, DEMO_ORIGIN.frame(), home, camera, cfg, True, state.targets["pos"][:, :2])
    s = m.summary
    return {"images": s.image_count, "strips": len(m.legs), "path_m": s.path_length_m,
            "time_s": s.flight_time_s, "sorties": s.sortie_count}


def run_scene(name: str, seed: int, camera, oblique_pitch_deg: float) -> dict:  # type: ignore[no-untyped-def]
    """All methods on one seeded scene."""
    boxes, half, n_targets, budget = SCENES[name]
    boxes = boxes or city(3 if name == "city9" else 4, 70.0, seed)
    surface = box_world_samples(boxes, half, 2.0)
    captures = survey_captures(DEMO_ORIGIN, half + 10, camera, PlanSettings(altitude_m=80, front_overlap=0.7,
                                                                            side_overlap=0.6))
    targets = facade_targets(surface, n_targets, DEMO_ORIGIN, seed=seed)
    cfg = ReacqConfig(max_history_views=1000, oblique_pitch_deg=oblique_pitch_deg)
    limits = ReacqLimits(n_targets=n_targets, max_images=budget, max_path_m=5000, max_time_s=3000)
    state = prepare(targets, captures, surface, camera, limits, cfg, splat_occluder(surface), interval_mode=True)
    initial = evaluate(state, {}, cfg)
    select(state, limits, cfg)
    out = {"scene": name, "seed": seed, "initial_captures": len(captures.records), "targets": n_targets,
           "initial": initial, "methods": {}}
    ours_images = state.selection.images
    for method in METHODS:
        rows = method_rows(state, method, ours_images)
        out["methods"][method] = {**flight(state, rows, camera, cfg), **evaluate(state, rows, cfg)}
    return out


def summarise(res: dict) -> dict:
    """Ratios of ours to the five-direction scan (images saved, support kept, gain kept)."""
    o, f, i = res["methods"]["ours"], res["methods"]["five-direction"], res["initial"]
    kept = {k: o[k] / f[k] for k in ("best_pair", "directional", "direction_coverage")}
    gain = {k: (o[k] - i[k]) / max(f[k] - i[k], 1e-9) for k in ("best_pair", "directional")}
    fewer = 1.0 - o["images"] / f["images"]
    return {"fewer_images": fewer, "support_kept": kept, "gain_kept": gain,
            "target_met": fewer >= 0.4 and min(kept["best_pair"], kept["directional"]) >= 0.9}


def plot(results: list[dict], path: Path) -> None:
    """Bar chart: images and directional support per method and scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = METHODS
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), dpi=110)
    x = np.arange(len(results))
    for k, m in enumerate(methods):
        off = 0.2 * (k - 1.5)
        axes[0].bar(x + off, [r["methods"][m]["images"] for r in results], 0.2, label=m)
        axes[1].bar(x + off, [r["methods"][m]["directional"] for r in results], 0.2, label=m)
    axes[1].scatter(x, [r["initial"]["directional"] for r in results], marker="_", s=600, color="black",
                    label="initial survey", zorder=5)
    for ax, title in zip(axes, ("images", "directional stereo support (error-weighted)"), strict=True):
        ax.set_xticks(x, [f"{r['scene']}/s{r['seed']}" for r in results])
        ax.set_title(title)
        ax.grid(alpha=0.3, axis="y")
    axes[1].legend(fontsize=8)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    """Run every scene and seed, print a table, write JSON and PNG."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="eval_reacq_out")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--oblique-pitch", type=float, default=-45.0,
                    help="pitch of the four obliques (five-direction scan and our five-direction candidates)")
    args = ap.parse_args()
    camera = load_camera("mini4pro")
    results = []
    from tqdm import tqdm

    for name, seed in tqdm([(s, k) for s in args.scenes for k in args.seeds], desc="scenes"):
        res = run_scene(name, seed, camera, args.oblique_pitch)
        res["summary"] = summarise(res)
        results.append(res)
    head = ("scene", "method", "images", "path m", "time s", "best-pair", "direct.", "dir-cov")
    print("{:10s} {:15s} {:>6s} {:>7s} {:>7s} {:>9s} {:>8s} {:>8s}".format(*head))
    for r in results:
        tag = f"{r['scene']}/s{r['seed']}"
        print(f"{tag:10s} {'initial':15s} {'':>6s} {'':>7s} {'':>7s} {r['initial']['best_pair']:9.3f} "
              f"{r['initial']['directional']:8.3f} {r['initial']['direction_coverage']:8.3f}")
        for m, v in r["methods"].items():
            print(f"{'':10s} {m:15s} {v['images']:6d} {v['path_m']:7.0f} {v['time_s']:7.0f} {v['best_pair']:9.3f} "
                  f"{v['directional']:8.3f} {v['direction_coverage']:8.3f}")
        s = r["summary"]
        print(f"{'':10s} ours vs five-direction: {s['fewer_images']:.1%} fewer images, support kept "
              f"{s['support_kept']['best_pair']:.1%} (best pair) / {s['support_kept']['directional']:.1%} "
              f"(directional) / {s['support_kept']['direction_coverage']:.1%} (direction coverage), "
              f"gain kept {s['gain_kept']['directional']:.1%}; target met: {s['target_met']}")
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "eval_reacq.json", json.dumps(results, indent=1) + "\n")
    plot(results, out / "eval_reacq.png")
    print(f"wrote {out / 'eval_reacq.json'} and {out / 'eval_reacq.png'}")


if __name__ == "__main__":
    main()
