"""Make the quality model's training and held-out data from seeded synthetic scenes (issue 14 item 2).

Each run is one seeded scene taken end to end with the project's own CLIs, one process per stage:
``ofs sim scene`` → ``ofs plan`` (nadir + N/E/S/W) → ``ofs sim capture`` (with truth/) → ``ofs recon
geometry`` → ``ofs recon splat`` (per-view error maps in ``splat/errors/``). Layout of ``DIR/runs/<preset>-<seed>/``:
``scene/``, ``plan/``, ``captures/``, ``geometry/``, ``splat/``, ``logs/<stage>.log`` and ``done.json``
(one stamp per finished stage). A stage whose stamp exists is skipped, so a killed job resumes; a killed
splat resumes from its own ``checkpoint.pt``. A last stage appends the run's samples (``ofs quality dataset
RUN --append``: Base + Sparse labels, baseline cues) to ``DIR/ds_train`` (presets block + campus, seeds
``TRAIN_SEEDS``) or ``DIR/ds_heldout`` (other seeds of block + campus, and the lakeside preset, which
training never sees); ``--dataset-only`` rebuilds both from the finished runs.

    nice -n 10 .venv/bin/python benchmarks/make_quality_dataset.py --out /tmp/qdata [--scenes SPEC] [--quick]
        [--runs-only | --dataset-only]

SPEC: ``preset:seed,seed;preset:seed-seed`` (e.g. ``block:11-14;lakeside:21``); without it, the split below.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

TRAIN_PRESETS = ("block", "campus")
TRAIN_SEEDS = (11, 12, 13, 14)
HELDOUT_SEEDS = (21,)
HELDOUT_ONLY_PRESETS = ("lakeside",)  # never in training
RUN_STAGES = ("scene", "plan", "captures", "geometry", "splat")
STAGES = (*RUN_STAGES, "dataset")  # dataset: this run's samples appended to DIR/ds_<split>


@dataclass(frozen=True)
class Settings:
    """Per-run sizes, chosen so one run costs ≤ ~5 CPU-minutes here (measured 227–314 CPU-s per run)."""

    size: str = "100x100"
    max_height_m: float = 30.0
    altitude_m: float = 80.0
    front_overlap: float = 0.7
    side_overlap: float = 0.6
    width_px: int = 320
    splat_resolution: str = "160x120"
    iterations: int = 700
    max_gaussians: int = 25000
    max_features: int = 2048


QUICK = Settings(size="60x60", max_height_m=20.0, iterations=150, max_gaussians=10000)


@dataclass(frozen=True)
class Run:
    """One seeded scene and the split it belongs to."""

    preset: str
    seed: int
    split: str  # "train" or "heldout"

    @property
    def name(self) -> str:
        return f"{self.preset}-{self.seed}"


def default_runs() -> list[Run]:
    """Training: block + campus × TRAIN_SEEDS; held-out: block + campus × HELDOUT_SEEDS, and lakeside.

    Interleaved so that a job stopped early already has training scenes of both presets and held-out
    scenes of both kinds (unseen preset, new seeds)."""
    train = [Run(p, s, "train") for s in TRAIN_SEEDS for p in TRAIN_PRESETS]
    seen = [Run(p, s, "heldout") for s in HELDOUT_SEEDS for p in TRAIN_PRESETS]
    unseen = [Run(p, s, "heldout") for p in HELDOUT_ONLY_PRESETS for s in (*HELDOUT_SEEDS, HELDOUT_SEEDS[-1] + 1)]
    return [*train[:2], unseen[0], train[2], seen[0], train[3], *seen[1:], *train[4:], *unseen[1:]]


def parse_scenes(spec: str) -> list[Run]:
    """``block:11-14;lakeside:21`` → runs; the split follows the rule of ``default_runs``."""
    runs = []
    for part in filter(None, (p.strip() for p in spec.split(";"))):
        preset, _, seeds = part.partition(":")
        if preset not in (*TRAIN_PRESETS, *HELDOUT_ONLY_PRESETS) or not seeds:
            raise ValueError(f"--scenes {part!r}: want PRESET:SEEDS with PRESET one of block, campus, lakeside")
        for item in seeds.split(","):
            lo, _, hi = item.partition("-")
            for seed in range(int(lo), int(hi or lo) + 1):
                train = preset in TRAIN_PRESETS and seed in TRAIN_SEEDS
                runs.append(Run(preset, seed, "train" if train else "heldout"))
    return runs


def stage_command(stage: str, run: Run, rdir: Path, s: Settings) -> list[str]:
    """The ``ofs`` argument list of one stage (outputs replaced: a stage without its stamp starts over)."""
    if stage == "scene":
        return ["sim", "scene", "--seed", str(run.seed), "--preset", run.preset, "--size", s.size,
                "--max-height", str(s.max_height_m), "-o", str(rdir / "scene")]
    if stage == "plan":
        return ["plan", str(rdir / "scene" / "area.geojson"), "--altitude", str(s.altitude_m),
                "--front-overlap", str(s.front_overlap), "--side-overlap", str(s.side_overlap),
                "--directions", "nadir,N,E,S,W", "--force", "-o", str(rdir / "plan")]
    if stage == "captures":
        return ["sim", "capture", str(rdir / "plan" / "mission.json"), "--scene", str(rdir / "scene"),
                "--width", str(s.width_px), "--seed", str(run.seed), "--force", "-o", str(rdir / "captures")]
    if stage == "geometry":
        return ["recon", "geometry", str(rdir / "captures"), "--threads", "2", "--max-features",
                str(s.max_features), "--force", "-o", str(rdir / "geometry")]
    if stage == "splat":  # no --force: an interrupted splat resumes from splat/checkpoint.pt
        return ["recon", "splat", str(rdir / "geometry"), "--captures", str(rdir / "captures"), "--device", "cpu",
                "--iterations", str(s.iterations), "--resolution", s.splat_resolution, "--seed", str(run.seed),
                "--max-gaussians", str(s.max_gaussians),
                "-o", str(rdir / "splat")]
    if stage == "dataset":  # Base + Sparse samples; the withheld views are drawn from the scene's seed
        return ["quality", "dataset", str(rdir), "--append", "--seed", str(run.seed), "-o",
                str(rdir.parents[1] / f"ds_{run.split}")]
    raise ValueError(stage)


def python_command() -> list[str]:
    """This interpreter with the same site handling (the snapshot runs use ``python -S``)."""
    return [sys.executable, *(["-S"] if sys.flags.no_site else []), "-m", "ofs_mission.cli"]


def read_stamps(rdir: Path) -> dict:
    """``done.json``: {stage: {"cpu_s", "wall_s", "finished"}} plus the run's identity."""
    path = rdir / "done.json"
    return json.loads(path.read_text()) if path.exists() else {"stages": {}}


def write_stamps(rdir: Path, doc: dict) -> None:
    """Write ``done.json`` atomically (temp + rename)."""
    from ofs_mission.fileio import atomic_write_text

    atomic_write_text(rdir / "done.json", json.dumps(doc, indent=1) + "\n")


def run_stage(stage: str, run: Run, rdir: Path, s: Settings) -> dict:
    """Run one stage as a child process (log in ``logs/``); returns its CPU and wall seconds."""
    (rdir / "logs").mkdir(parents=True, exist_ok=True)
    t0, c0 = time.perf_counter(), _child_cpu()
    with open(rdir / "logs" / f"{stage}.log", "ab") as log:
        proc = subprocess.run([*python_command(), *stage_command(stage, run, rdir, s)], stdout=log,
                              stderr=subprocess.STDOUT, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{run.name}: {stage} failed (exit {proc.returncode}); see {rdir}/logs/{stage}.log")
    return {"cpu_s": round(_child_cpu() - c0, 1), "wall_s": round(time.perf_counter() - t0, 1),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def _child_cpu() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def make_runs(runs: list[Run], out: Path, s: Settings, stages: tuple[str, ...] = STAGES) -> list[str]:
    """Take every run through ``stages``, skipping stamped ones; returns the failures (one line each)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    failures = []
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()) as bar:
        task = bar.add_task("runs × stages", total=len(runs) * len(stages))
        for run in runs:
            rdir = out / "runs" / run.name
            rdir.mkdir(parents=True, exist_ok=True)
            doc = read_stamps(rdir)
            doc.update({"preset": run.preset, "seed": run.seed, "split": run.split})
            doc.setdefault("settings", s.__dict__)  # the settings its stages were made with
            for stage in stages:
                if stage in doc["stages"]:
                    bar.advance(task)
                    continue
                bar.update(task, description=f"{run.name}: {stage}")
                try:
                    doc["stages"][stage] = run_stage(stage, run, rdir, s)
                except RuntimeError as exc:
                    failures.append(str(exc))
                    bar.console.print(f"error: {exc}")
                    bar.advance(task, len(stages) - stages.index(stage))
                    break
                write_stamps(rdir, doc)
                bar.advance(task)
            if "splat" in doc["stages"]:
                bar.console.print(_summary(run, rdir, doc))
    return failures


def _summary(run: Run, rdir: Path, doc: dict) -> str:
    """One line per finished run: images, points, held-out PSNR, CPU-seconds."""
    splat = json.loads((rdir / "splat" / "splat.json").read_text())
    images = len(json.loads((rdir / "captures" / "captures.json").read_text()).get("records", []))
    cpu = sum(v["cpu_s"] for v in doc["stages"].values())
    return (f"{run.name} ({run.split}): {images} images, {splat['gaussians']} Gaussians, held-out PSNR "
            f"{splat['summary']['heldout_psnr_corrected_db']} dB, {cpu:.0f} CPU-s")


def make_datasets(runs: list[Run], out: Path) -> None:
    """Rebuild ``DIR/ds_<split>`` in one ``ofs quality dataset`` call per split over the finished runs."""
    for split in ("train", "heldout"):
        done = [r for r in runs if r.split == split and "splat" in read_stamps(out / "runs" / r.name)["stages"]]
        for k, run in enumerate(done):  # one call per run: its seed draws its withheld views, as in the job
            cmd = ["quality", "dataset", str(out / "runs" / run.name), "--seed", str(run.seed),
                   "-o", str(out / f"ds_{split}"), "--append" if k else "--force"]
            print("ofs " + " ".join(cmd), flush=True)
            subprocess.run([*python_command(), *cmd], check=True)


def main(argv: list[str] | None = None) -> int:
    """Make the runs, then the datasets."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="Work directory (runs/, ds_train/, ds_heldout/).")
    ap.add_argument("--scenes", help="preset:seeds;… (default: the train/held-out split in this file).")
    ap.add_argument("--quick", action="store_true", help="Tiny scenes and short splats (a smoke test).")
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--runs-only", action="store_true", help="Runs only (no ofs quality dataset stage).")
    group.add_argument("--dataset-only", action="store_true", help="Only rebuild ds_train / ds_heldout.")
    args = ap.parse_args(argv)
    try:
        runs = parse_scenes(args.scenes) if args.scenes else default_runs()
    except ValueError as exc:  # int() of a bad seed, or an unknown preset
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not runs:
        print("error: --scenes names no scene", file=sys.stderr)
        return 2
    if args.dataset_only:
        make_datasets(runs, args.out)
        return 0
    failures = make_runs(runs, args.out, QUICK if args.quick else Settings(),
                         RUN_STAGES if args.runs_only else STAGES)
    for line in failures:
        print(f"error: {line}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
