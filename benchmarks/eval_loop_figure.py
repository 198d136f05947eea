"""Closed-loop evaluation, the figure per scene: the weakest truth view before/after every method, and each
method's targets on the map of the true initial regional error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def scene_figure(run: Any, result: dict[str, Any], path: Path) -> None:
    """PNG: row 1 truth | initial | after each method at the weakest truth view; row 2 targets on the error map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ofs_mission.fileio import atomic_write_bytes
    from ofs_mission.quality.regions_io import load_regions

    root = run.root
    tv = run.truth_views()
    weakest = result["weak_views"][0] if result["weak_views"] else 0
    methods = [m for m, row in result["methods"].items() if row.get("available")]
    cols = max(2 + len(methods), 2)
    fig, axes = plt.subplots(2, cols, figsize=(2.6 * cols, 5.4), dpi=110, squeeze=False)
    with np.load(root / "eval_initial.npz") as z:
        before, psnr0, err0 = z["renders"][weakest], z["psnr"], z["region_err"]
    panels = [("truth: " + tv.poses[weakest].name, tv.images[weakest]), (f"initial {psnr0[weakest]:.1f} dB", before)]
    for m in methods:
        with np.load(root / f"eval_{result['methods'][m]['dir']}.npz") as z:
            panels.append((f"{m} {z['psnr'][weakest]:.1f} dB", z["renders"][weakest]))
    for ax, (title, img) in zip(axes[0], panels, strict=False):
        ax.imshow(img)
        ax.set_title(title, fontsize=7)
    centres = load_regions(root / "regions.json").centres()
    seen = np.isfinite(err0)
    for k, ax in enumerate(axes[1]):
        if k == 0:
            sc = ax.scatter(centres[seen, 0], centres[seen, 1], c=err0[seen], s=4, cmap="plasma")
            ax.scatter(centres[~seen, 0], centres[~seen, 1], c="lightgrey", s=2)
            fig.colorbar(sc, ax=ax, fraction=0.046).set_label("true log10 MSE", fontsize=6)
            ax.set_title("true initial error", fontsize=7)
        elif k == 1 or k - 2 >= len(methods):
            ax.axis("off")
            continue
        else:
            m = methods[k - 2]
            idx = result["methods"][m]["target_region_index"]
            ax.scatter(centres[:, 0], centres[:, 1], c="lightgrey", s=2)
            ax.scatter(centres[idx, 0], centres[idx, 1], c="crimson", s=14, marker="x")
            ax.set_title(f"{m}: {result['methods'][m]['targets_in_worst20']:.0f}/{len(idx)} in worst 20 %",
                         fontsize=7)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=5)
    for ax in axes[0]:
        ax.axis("off")
    fig.suptitle(f"{result['scene']}: weakest truth view and targets per method", fontsize=9)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
