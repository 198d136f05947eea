"""Independent evaluation of the reacquisition planner at equal image counts (issue 17, item 4).

Nothing here reuses the planner's objective. On seeded synthetic box cities (initial five-direction
oblique survey at 80 m, wall targets), each method picks strips from candidate strips of the same
generator until it has as many images as our plan at that budget; then every method is scored by
measures the planner never sees:

* **held-out samples**: a dense grid (0.5 m) on each target's face within its radius, snapped to the
  scene's triangle mesh — not the planner's 2 m surface samples;
* **exact visibility**: a view sees a sample when the sample projects inside the full image, lies
  ≤ ``MAX_RANGE_M`` away, faces the camera within ``MAX_INCIDENCE_DEG`` and the ray hits no triangle of
  the box mesh first (open3d ``RaycastingScene``); every view — initial survey and new strips — is
  credited to every sample, whichever target it was planned for;
* **direction coverage** (headline): the share of a sample's canonical viewing directions (its normal
  and eight directions 45° from it, those below the horizon dropped) that have a visible view within
  30°, error-weighted over the samples;
* **triangulation coverage** (headline): the error-weighted share of samples seen by ≥ 3 views within
  ``TRIANGULATION_RANGE_M`` (twice the 30 m standoff: reacquisition resolution; the 80 m survey's views
  are farther) that include a pair whose triangulation angle is ≥ ``MIN_TRIANGULATION_DEG``.

Methods: ``ours`` (paper candidate sets), ``ours+extra`` (optional extra families), ``five-direction``
(budget-matched local scan: middle rows of every task by decreasing error, then outward), ``nearest-view``
(per target the strip with the nearest photo that sees it) and ``random`` (a weakened planner: our
candidates in random order). Geometric measures, not rendered PSNR.

    .venv/bin/python benchmarks/eval_reacq.py [-o eval_reacq_out] [--scenes demo3 city9] [--seeds 0 1]
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

from ofs_mission.fileio import atomic_write_text
from ofs_mission.geo.camera import Camera, load_camera
from ofs_mission.mission import Home
from ofs_mission.reacq.build import build_reacq_mission
from ofs_mission.reacq.candidates import Row
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.ordering import order_rows
from ofs_mission.reacq.plan import PlanState, existing_views, prepare, select
from ofs_mission.reacq.surface import splat_occluder
from ofs_mission.reacq.synthetic import (
    DEMO_BOXES,
    DEMO_ORIGIN,
    Box,
    box_world_samples,
    facade_targets,
    survey_captures,
)
from ofs_mission.reacq.view_quality import Views, camera_tan_halves
from ofs_mission.settings import PlanSettings

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the measures module beside this script
from reacq_measures import (  # noqa: E402
    TRIANGULATION_RANGE_M,
    HeldOut,
    MeshScene,
    canonical,
    held_out_samples,
    measures,
    visibility,
)

__all__ = ["TRIANGULATION_RANGE_M", "HeldOut", "MeshScene", "canonical", "held_out_samples", "measures", "run_scene",
           "visibility"]

METHODS = ("ours", "ours+extra", "five-direction", "nearest-view", "random")
SCENES = {  # name: (buildings or None for a seeded city of n × n, half size m, targets, image budgets)
    "demo3": (list(DEMO_BOXES), 70.0, 24, (40, 80, 150)),
    "city9": (3, 110.0, 30, (60, 120, 200)),
    "city16": (4, 150.0, 40, (80, 160, 300)),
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


def row_views(rows: list[Row], camera: Camera) -> Views:
    """Every photo of the strips as views."""
    tan_w, tan_h = camera_tan_halves(camera.sensor_width_mm, camera.effective_sensor_height_mm, camera.focal_length_mm)
    pos = np.vstack([np.zeros((0, 3))] + [np.column_stack([r.photos_xy, np.full(r.n_images, r.alt_m)]) for r in rows])
    head = np.concatenate([np.zeros(0)] + [np.full(r.n_images, r.heading_deg) for r in rows])
    pitch = np.concatenate([np.zeros(0)] + [np.full(r.n_images, r.pitch_deg) for r in rows])
    return Views.from_poses(pos, head, pitch, tan_w, tan_h)


def fill(pool: list[Row], budget: int) -> list[Row]:
    """Strips of the pool in order, each taken when it still fits the image budget."""
    out, n = [], 0
    for r in pool:
        if n + r.n_images <= budget:
            out.append(r)
            n += r.n_images
    return out


def ours_rows(base: PlanState, budget: int, cfg: ReacqConfig, n_targets: int) -> list[Row]:
    """The planner's strips at an image budget (selection on a fresh copy of the prepared state)."""
    state = copy.deepcopy(base)
    limits = ReacqLimits(n_targets=n_targets, max_images=budget, max_path_m=1e5, max_time_s=1e5)
    select(state, limits, cfg)
    return state.selection.all_rows()


def five_direction_rows(five: PlanState, budget: int) -> list[Row]:
    """Local five-direction scans, tasks by decreasing error: every middle row first, then outward."""
    err = five.targets["error"]
    order = sorted(five.tasks, key=lambda t: -float(err[t.targets].max()))
    by_task = {t.index: [f for f in five.families if f.task == t.index] for t in order}
    pool: list[Row] = []
    for ring in range(max((len(f.rows) for f in five.families), default=0)):
        for t in order:
            for f in by_task[t.index]:
                mid = len(f.rows) // 2
                for j in sorted({mid - ring, mid + ring}):
                    if 0 <= j < len(f.rows) and abs(j - mid) == ring:
                        pool.append(f.rows[j])
    return fill(pool, budget)


def nearest_view_rows(five: PlanState, budget: int, camera: Camera, mesh: MeshScene) -> list[Row]:
    """Per target by decreasing error, the candidate strip with the nearest photo that sees its centre."""
    pos, err = five.targets["pos"], five.targets["error"]
    rows = [r for f in five.families for r in f.rows]
    centres = HeldOut(pos, five.targets["normal"], np.ones(len(pos)), np.arange(len(pos)))
    vis = visibility(row_views(rows, camera), centres, mesh)[0]
    start = np.cumsum([0] + [r.n_images for r in rows])
    chosen: list[int] = []
    for t in np.argsort(-err, kind="stable"):
        best = None
        for k, r in enumerate(rows):
            seen = vis[start[k]:start[k + 1], t]
            if seen.sum() >= 3:
                d = float(np.min(np.linalg.norm(np.column_stack([r.photos_xy, np.full(r.n_images, r.alt_m)])[seen]
                                                - pos[t], axis=1)))
                best = (d, k) if best is None or d < best[0] else best
        if best is not None and best[1] not in chosen:
            chosen.append(best[1])
    return fill([rows[k] for k in chosen], budget)


def random_rows(base: PlanState, budget: int, seed: int) -> list[Row]:
    """The weakened planner: our candidate strips in random order."""
    rows = [r for f in base.families for r in f.rows]
    return fill([rows[i] for i in np.random.default_rng(seed).permutation(len(rows))], budget)


def flight(rows: list[Row], state: PlanState, camera: Camera, cfg: ReacqConfig) -> dict[str, float]:
    """Images and planned path of the strips, TSP-ordered and packed like the planner's."""
    if not rows:
        return {"images": 0, "strips": 0, "path_m": 0.0}
    home = Home(lat_deg=DEMO_ORIGIN.lat_deg, lon_deg=DEMO_ORIGIN.lon_deg, alt_amsl_m=DEMO_ORIGIN.alt_m)
    m = build_reacq_mission(order_rows(rows, np.zeros(2)), DEMO_ORIGIN.frame(), home, camera, cfg, True,
                            state.targets["pos"][:, :2])
    return {"images": m.summary.image_count, "strips": len(m.legs), "path_m": round(m.summary.path_length_m, 1)}


def run_scene(name: str, seed: int, camera: Camera, budgets: tuple[int, ...] | None = None,
              methods: tuple[str, ...] = METHODS) -> dict:
    """Every method at every budget on one seeded scene."""
    spec, half, n_targets, default_budgets = SCENES[name]
    boxes = spec if isinstance(spec, list) else city(spec, 70.0, seed)
    surface = box_world_samples(boxes, half, 2.0)
    captures = survey_captures(DEMO_ORIGIN, half + 10, camera,
                               PlanSettings(altitude_m=80, front_overlap=0.7, side_overlap=0.6))
    targets = facade_targets(surface, n_targets, DEMO_ORIGIN, seed=seed)
    mesh, occ = MeshScene(boxes), splat_occluder(surface)
    limits = ReacqLimits(n_targets=n_targets, max_images=max(default_budgets), max_path_m=1e5, max_time_s=1e5)
    cfgs = {"ours": ReacqConfig(), "ours+extra": ReacqConfig(extra_families=True)}
    bases = {k: prepare(targets, captures, surface, camera, limits, c, occ, interval_mode=True)
             for k, c in cfgs.items() if k in methods}
    five = prepare(targets, captures, surface, camera, limits, cfgs["ours"], occ, interval_mode=True, five_only=True)
    radius = np.array([2.0] * len(five.targets["pos"]))
    samples = held_out_samples(five, radius, mesh)
    initial = existing_views(captures, DEMO_ORIGIN)
    vis0, dirs0, dist0 = visibility(initial, samples, mesh)
    out = {"scene": name, "seed": seed, "initial_captures": len(captures.records), "targets": n_targets,
           "held_out_samples": len(samples.pts), "initial": measures(vis0, dirs0, dist0, samples), "budgets": []}
    for budget in budgets or default_budgets:
        picked = {"ours": ours_rows(bases["ours"], budget, cfgs["ours"], n_targets)}
        equal = sum(r.n_images for r in picked["ours"])  # every other method gets exactly our image count
        for m in methods:
            if m == "ours+extra":
                picked[m] = fill(ours_rows(bases[m], equal, cfgs[m], n_targets), equal)
            elif m == "five-direction":
                picked[m] = five_direction_rows(five, equal)
            elif m == "nearest-view":
                picked[m] = nearest_view_rows(five, equal, camera, mesh)
            elif m == "random":
                picked[m] = random_rows(bases["ours"], equal, seed)
        row = {"budget": budget, "methods": {}}
        for m, rows in picked.items():
            vis, dirs, dist = visibility(row_views(rows, camera), samples, mesh)
            score = measures(np.vstack([vis0, vis]), np.concatenate([dirs0, dirs]), np.vstack([dist0, dist]), samples)
            row["methods"][m] = {**flight(rows, five, camera, cfgs["ours"]), **score}
        out["budgets"].append(row)
    return out


HEAD = ("scene", "budget", "method", "images", "path m", "dir-cov", "tri-cov", "views")


def table(results: list[dict]) -> list[str]:
    """Plain-text table lines."""
    lines = ["{:10s} {:>6s} {:14s} {:>6s} {:>7s} {:>8s} {:>8s} {:>6s}".format(*HEAD)]
    for r in results:
        tag = f"{r['scene']}/s{r['seed']}"
        i = r["initial"]
        lines.append(f"{tag:10s} {'':>6s} {'initial':14s} {'':>6s} {'':>7s} {i['direction_coverage']:8.3f} "
                     f"{i['triangulation_coverage']:8.3f} {i['views']:6.1f}")
        for b in r["budgets"]:
            for m, v in b["methods"].items():
                lines.append(f"{'':10s} {b['budget']:6d} {m:14s} {v['images']:6d} {v['path_m']:7.0f} "
                             f"{v['direction_coverage']:8.3f} {v['triangulation_coverage']:8.3f} {v['views']:6.1f}")
    return lines


def verdicts(results: list[dict]) -> dict[str, dict[str, int]]:
    """Per baseline: (scene, budget) cases where ours wins / ties (±0.005) / loses, per headline measure."""
    out: dict[str, dict[str, int]] = {}
    for r in results:
        for b in r["budgets"]:
            ours = b["methods"]["ours"]
            for m, v in b["methods"].items():
                if m == "ours":
                    continue
                for key in ("direction_coverage", "triangulation_coverage"):
                    d = ours[key] - v[key]
                    tally = out.setdefault(f"{m} {key}", {"wins": 0, "ties": 0, "losses": 0})
                    tally["wins" if d > 0.005 else "losses" if d < -0.005 else "ties"] += 1
    return out


def plot(results: list[dict], path: Path) -> None:
    """Direction and triangulation coverage against images, one column per scene, one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(results), figsize=(3.2 * len(results), 6), dpi=100, squeeze=False)
    for col, r in enumerate(results):
        for row, key in enumerate(("direction_coverage", "triangulation_coverage")):
            ax = axes[row][col]
            for m in r["budgets"][0]["methods"]:
                pts = [(b["methods"][m]["images"], b["methods"][m][key]) for b in r["budgets"]]
                ax.plot(*zip(*pts, strict=True), marker="o", lw=2.2 if m == "ours" else 1.0, label=m)
            ax.axhline(r["initial"][key], color="black", ls=":", lw=0.8)
            ax.set_title(f"{r['scene']}/s{r['seed']}: {key.split('_')[0]}", fontsize=9)
            ax.set_xlabel("images", fontsize=8)
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    """Run the scenes and seeds, print the table and the verdicts, write JSON and a PNG."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="eval_reacq_out")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    args = ap.parse_args()
    camera = load_camera("mini4pro")
    from tqdm import tqdm

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for name, seed in tqdm([(s, k) for s in args.scenes for k in args.seeds], desc="scenes"):
        results.append(run_scene(name, seed, camera))
        atomic_write_text(out / "eval_reacq.json", json.dumps(results, indent=1) + "\n")  # resumable record
    print("\n".join(table(results)))
    for k, v in verdicts(results).items():
        print(f"ours vs {k}: {v['wins']} wins, {v['ties']} ties, {v['losses']} losses")
    plot(results, out / "eval_reacq.png")
    print(f"wrote {out / 'eval_reacq.json'} and {out / 'eval_reacq.png'}")


if __name__ == "__main__":
    main()
