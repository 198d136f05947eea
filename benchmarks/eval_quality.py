"""Held-out evaluation of the GS quality model against the geometric baselines (issue 14 item 4).

Reads ``DIR/ds_heldout/*.npz`` (``ofs quality dataset`` output of ``benchmarks/make_quality_dataset.py``)
and a model (default: the bundled ``quality/models/quality.pt``). Per held-out scene, per scene group
(other seeds of the training presets; the lakeside preset training never saw) and averaged over scenes:
Recall@20 (tie-aware) and Spearman ρ of ours and each baseline (confidence-only, coverage, SfM support,
SwiftMap-like, random) against the measured region error (Base log10-MSE of the GS renders), plus the
cumulative feature ablation with fixed weights (image → backbone confidence → relative camera geometry).
Prints a markdown table and writes ``--json``; ``--picture`` writes the predicted-vs-true error map of
one held-out scene.

    .venv/bin/python benchmarks/eval_quality.py --data /tmp/qdata [--model M.pt] [--json OUT.json]
        [--picture docs/quality_heldout.png] [--picture-scene lakeside-21] [--precision auto|bf16|fp32]
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_quality_dataset import HELDOUT_ONLY_PRESETS, HELDOUT_SEEDS, TRAIN_PRESETS, TRAIN_SEEDS  # noqa: E402

from ofs_mission.quality.dataset import StoredScene, load_scene  # noqa: E402
from ofs_mission.quality.eval_run import OURS, evaluate, scored_mask  # noqa: E402
from ofs_mission.quality.evaluation import mean_table  # noqa: E402

BUNDLED = Path(__file__).resolve().parents[1] / "quality" / "models" / "quality.pt"
EVAL_SEEDS = HELDOUT_SEEDS + (HELDOUT_SEEDS[-1] + 1,)  # the seeds held-out scenes use (never training seeds)
LABELS = {OURS: "**Ours (GS quality model)**", "confidence-only": "Ours (confidence-only)",
          "coverage": "Coverage (MACARONS-like)", "sfm-support": "SfM support (On-the-fly-like)",
          "swiftmap": "SwiftMap-like", "random": "Random"}


def scene_group(name: str) -> str:
    """``lakeside-21`` → "unseen preset (lakeside)"; ``block-21`` → "new seeds" (a training preset)."""
    preset = name.rsplit("-", 1)[0]
    return f"unseen preset ({preset})" if preset in HELDOUT_ONLY_PRESETS else "new seeds"


def _training_name(name: str) -> bool:
    """A ``<preset>-<seed>`` name of the training split (such a scene must never be evaluated)."""
    preset, _, seed = name.rpartition("-")
    return preset in TRAIN_PRESETS and seed.isdigit() and int(seed) in TRAIN_SEEDS


def summarise(doc: dict) -> dict:
    """Per-group means, the best baseline, ours' margin over it, and whether the issue's goal is met.

    Goal: ours beats every baseline on both metrics in every scene group, by ≥ 10 points of Recall@20 over
    the best baseline on average over the scenes.
    """
    scenes = doc["scenes"]
    names = list(dict.fromkeys(scene_group(s) for s in scenes))
    groups = {g: mean_table([t for s, t in scenes.items() if scene_group(s) == g]) for g in names}
    overall = doc["mean"]
    others = [m for m in overall if m != OURS]
    best = max(others, key=lambda m: overall[m]["recall"])
    margin = 100 * (overall[OURS]["recall"] - overall[best]["recall"])
    per_group = {g: all(t[OURS][k] > max(t[m][k] for m in others) for k in ("recall", "spearman"))
                 for g, t in groups.items()}
    per_scene = {s: all(t[OURS][k] > max(t[m][k] for m in others) for k in ("recall", "spearman"))
                 for s, t in scenes.items()}
    return {"groups": groups, "best_baseline": best, "margin_points": margin, "wins_per_group": per_group,
            "wins_per_scene": per_scene, "goal_met": bool(all(per_group.values()) and margin >= 10.0)}


def markdown(doc: dict, summary: dict) -> str:
    """The README table: R@20 (%) and ρ per scene, per group and on average; then the ablation."""
    scenes, groups = list(doc["scenes"]), summary["groups"]
    methods = [m for m in LABELS if m in doc["mean"]] + [m for m in doc["mean"] if m not in LABELS]
    lines = ["| Method | Metric | " + " | ".join([*scenes, *groups, "All"]) + " |",
             "|---|---|" + "---:|" * (len(scenes) + len(groups) + 1)]
    for m in methods:
        tables = [doc["scenes"][s] for s in scenes] + list(groups.values()) + [doc["mean"]]
        lines.append(f"| {LABELS.get(m, m)} | R@20 ↑ | " + " | ".join(f"{100 * t[m]['recall']:.2f}" for t in tables)
                     + " |")
        lines.append("|  | ρ ↑ | " + " | ".join(f"{t[m]['spearman']:.3f}" for t in tables) + " |")
    lines += ["", "| Cumulative ablation (fixed weights) | mean R@20 (%) | mean ρ |", "|---|---:|---:|"]
    lines += [f"| {_step(r['removed'])} | {100 * r['recall']:.2f} | {r['spearman']:.3f} |"
              for r in doc["ablation"]["mean"]]
    return "\n".join(lines)


def _step(removed: str) -> str:
    """``none`` → full input; ``+ image`` → w/o image (each row keeps the previous rows' removals)."""
    return "full input" if removed == "none" else "w/o " + removed.removeprefix("+ ")


def picture(model, scene: StoredScene, path: Path, table: dict, precision: str = "auto") -> None:
    """Predicted error (left) beside the true error (right) of one scene, both as within-scene ranks in [0, 1]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.stats import rankdata

    from ofs_mission.fileio import atomic_write_bytes
    from ofs_mission.quality.model_io import score_arrays
    from ofs_mission.quality.outputs import COLOUR_MAP

    mask = scored_mask(scene)
    c = scene.regions.centres()[mask]
    pred = score_arrays(model, scene.descriptors[mask], scene.geometry[mask], scene.image[mask], scene.valid[mask],
                        precision=precision)
    panels = (("predicted error ê_r (Ours, before splatting)", pred),
              ("true GS error (log10-MSE of the renders)", scene.region_log10_mse[mask]))
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2), dpi=110, sharex=True, sharey=True, layout="constrained")
    try:
        for ax, (title, values) in zip(axes, panels, strict=True):
            rank = (rankdata(values) - 1) / max(len(values) - 1, 1)
            order = np.argsort(rank, kind="stable")
            art = ax.scatter(c[order, 0], c[order, 1], c=rank[order], cmap=COLOUR_MAP, vmin=0, vmax=1, s=12,
                             linewidths=0)
            ax.set_aspect("equal")
            ax.set_title(title, fontsize=10)
            ax.set_xlabel("east [m]")
        axes[0].set_ylabel("north [m]")
        ours = table[OURS]
        fig.suptitle(f"held-out scene {scene.name} ({scene_group(scene.name)}): {int(mask.sum())} regions, "
                     f"R@20 {100 * ours['recall']:.1f} %, ρ {ours['spearman']:.3f}")
        fig.colorbar(art, ax=list(axes), label="rank within the scene (0 best, 1 worst)", shrink=0.8)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    """Evaluate, print the table, write JSON and the picture."""
    from ofs_mission.quality.errors import QualityError
    from ofs_mission.quality.model_io import load_model

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="make_quality_dataset.py --out DIR (reads ds_heldout/).")
    ap.add_argument("--model", type=Path, default=BUNDLED)
    ap.add_argument("--json", type=Path, help="Write the per-scene and summary numbers here.")
    ap.add_argument("--picture", type=Path, help="Write the predicted-vs-true error map PNG here.")
    ap.add_argument("--picture-scene", help="Held-out scene of the picture (default: the first unseen-preset scene).")
    ap.add_argument("--seed", type=int, default=0, help="Seed of the random baseline.")
    ap.add_argument("--precision", choices=("auto", "bf16", "fp32"), default="auto",
                    help="Model arithmetic, as `ofs quality predict --precision` (auto: bf16 where the CPU has it).")
    args = ap.parse_args(argv)
    files = sorted((args.data / "ds_heldout").glob("*.npz"))
    if not files:
        print(f"error: no held-out scenes in {args.data / 'ds_heldout'}", file=sys.stderr)
        return 2
    try:
        model = load_model(args.model)
        scenes = [load_scene(f) for f in files]
    except QualityError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    trained = set(model.card.get("scenes", []))
    leaked = [s.name for s in scenes if s.name in trained or _training_name(s.name)]
    if leaked:
        print(f"error: held-out scenes {leaked} are (or look like) training scenes", file=sys.stderr)
        return 2
    doc = evaluate(model, scenes, args.seed, precision=args.precision)
    summary = summarise(doc)
    print(markdown(doc, summary))
    verdict = "meets" if summary["goal_met"] else "does NOT meet"
    print(f"\nours {verdict} the goal: best baseline {summary['best_baseline']}, margin "
          f"{summary['margin_points']:+.2f} points R@20 on average; wins on both metrics per group: "
          f"{summary['wins_per_group']}")
    if args.json:
        args.json.write_text(json.dumps({**doc, "summary": summary, "model_path": str(args.model)}, indent=1) + "\n")
    if args.picture:
        names = [s.name for s in scenes]
        want = args.picture_scene or next((n for n in names if scene_group(n).startswith("unseen")), names[0])
        if want not in names:
            print(f"error: --picture-scene {want} is not among {names}", file=sys.stderr)
            return 2
        picture(model, scenes[names.index(want)], args.picture, doc["scenes"][want], args.precision)
    return 0


if __name__ == "__main__":
    sys.exit(main())
