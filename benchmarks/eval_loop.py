"""Closed-loop evaluation (issue 16): does quality-guided reacquisition make the final scene better?

Per seeded scene: plan and capture the initial survey (nadir + 4 obliques), reconstruct (geometry + GS),
render held-out *truth* views the survey never flew (low obliques and street-side views of the largest
buildings) and measure the true regional error; choose targets with every method (ours = the Quality
Predictor; confidence-only, SfM support, coverage, random = ``quality.baselines`` on the same regions),
plan the reacquisition with the same limits (and, at the reference plan's image count around the same
targets, a five-direction local scan and a nearest-view selection), capture it in the synthetic world,
register it (initial poses fixed), retrain GS jointly with the same iterations, and report per method:
images, path, flight time; exposure-corrected PSNR at the additional views before/after; PSNR on the
fixed weak-view subset (the truth views worst before); change of the true error of the targeted and of
all regions; targets in the true worst 20 %; median initial PSNR of the targeted regions.

    python benchmarks/eval_loop.py --quick -o eval_loop_out          # one small scene, ≤ 15 min on 2 cores
    python benchmarks/eval_loop.py --presets block campus lakeside --seeds 901 902 -o eval_loop_out
    python benchmarks/eval_loop.py --small -o eval_loop_small   # quick-size scenes of every preset × seed

Resumable: every stage leaves a stamp under OUT/<scene>/; rerun the same command to continue.
Outputs: OUT/eval_loop.json (raw numbers), OUT/eval_loop.md (tables), OUT/<scene>/figure.png.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the eval_loop_* modules beside this script

import eval_loop_metrics as metrics  # noqa: E402
import eval_loop_splat as splat  # noqa: E402
import eval_loop_strips as strips  # noqa: E402
import eval_loop_targets as targets  # noqa: E402
import eval_loop_truth as truth  # noqa: E402
import eval_loop_world as world  # noqa: E402

from ofs_mission.fileio import atomic_write_bytes, atomic_write_text  # noqa: E402

TARGET_METHODS = ("ours",) + targets.SCORE_METHODS
ALL_METHODS = TARGET_METHODS + strips.STRIP_METHODS
SEED_OFFSET = 900  # scene seeds: disjoint from the quality model's training seeds (benchmarks/make_quality_dataset.py)


class SceneRun:
    """One seeded scene through every stage (each stamped under ``root``)."""

    def __init__(self, root: Path, preset: str, seed: int, s: world.LoopSettings, model_path: Path | None,
                 bar: Any, methods: tuple[str, ...] = ALL_METHODS) -> None:
        self.root, self.preset, self.seed, self.s, self.model_path, self.bar = root, preset, seed, s, model_path, bar
        self.wanted = methods
        self.st = world.Stages(root, tick=lambda name: bar.stage(f"{preset}/s{seed}: {name}"))
        from ofs_mission.geo.camera import load_camera

        self.camera = load_camera(s.camera)

    # -- initial survey ------------------------------------------------------------------------------
    def initial(self) -> None:
        r, s, st = self.root, self.s, self.st
        st.run("scene", lambda: world.make_scene(r / "scene", self.preset, self.seed, s))
        st.run("plan", lambda: world.plan_survey(r / "scene", r / "plan", s))
        st.run("cap0", lambda: world.capture(r / "plan" / "mission.json", r / "scene", r / "cap0", s, self.seed))
        st.run("geo0", lambda: world.geometry(r / "cap0", r / "geo0", s))
        st.run("splat0", lambda: {"gaussians": self._initial_model().count})
        st.run("truth", self._truth)
        st.run("regions", self._regions)
        st.run("eval0", lambda: self._evaluate(self._initial_model(), "initial"))

    def _train(self, geo: Path, sources: list[tuple[Path, str]], work: Path) -> Any:
        data = splat.splat_input(geo, sources, self.s.splat_size)
        return splat.train(data, self.s.iterations, self.s.max_gaussians, work, self.bar.iterations(self.s.iterations))

    def _initial_model(self) -> Any:
        return self._train(self.root / "geo0", [(self.root / "cap0", "")], self.root / "splat0")

    def _truth(self) -> dict[str, Any]:
        from ofs_mission.sitl.scene.io import load_scene

        scene = load_scene(self.root / "scene")
        poses = truth.truth_poses_for(scene, self.s.truth_buildings)
        tv = truth.render_truth(scene, poses, self.camera, self.s.splat_size[0])
        atomic_write_bytes(self.root / "truth.npz", _npz(images=np.stack(tv.images), masks=np.stack(tv.masks),
                                                           K=tv.K, size=np.array(tv.size)))
        atomic_write_text(self.root / "truth.json", json.dumps([p.__dict__ for p in poses], indent=1) + "\n")
        return {"views": len(poses), "kinds": sorted({p.kind for p in poses})}

    def truth_views(self) -> truth.TruthViews:
        poses = [truth.TruthPose(**{**p, "position_m": tuple(p["position_m"]), "aim_m": tuple(p["aim_m"])})
                 for p in json.loads((self.root / "truth.json").read_text())]
        with np.load(self.root / "truth.npz") as z:
            return truth.TruthViews(tuple(poses), tuple(z["images"]), tuple(z["masks"]), z["K"],
                                    tuple(int(v) for v in z["size"]))

    def truth_cameras(self) -> tuple[list[np.ndarray], Any, Any]:
        """World→camera of the truth views in the model frame, the Sim(3) truth → model, scene → truth map."""
        import pycolmap

        from ofs_mission.sitl.scene.io import load_scene

        rec = pycolmap.Reconstruction(str(self.root / "geo0" / "sparse" / "0"))
        sim, to_truth = truth.scene_to_model(load_scene(self.root / "scene"), self.root / "cap0", rec)
        return truth.model_cameras(self.truth_views(), sim, to_truth), sim, to_truth

    def _regions(self) -> dict[str, Any]:
        """Regions + baseline scores, and each region's association with the truth views (truth mesh depth)."""
        from ofs_mission.quality.association import associate
        from ofs_mission.quality.depth import MeshDepth
        from ofs_mission.quality.regions_io import save_regions
        from ofs_mission.quality.views import View
        from ofs_mission.sitl.scene.io import load_scene

        sr = targets.scene_regions(self.root / "geo0", self.root / "cap0")
        scores = targets.baseline_scores(sr, self.seed)
        save_regions(sr.regions, self.root / "regions.json")
        origin = targets.frame_origin(self.root / "geo0")
        for m, sc in scores.items():
            targets.write_method_targets(self.root / "methods" / m / "targets.json", sr, sc, origin)
        cams, sim, to_truth = self.truth_cameras()
        tv = self.truth_views()
        k = tv.K
        views = [View(name=p.name, centre_m=tuple(-c[:3, :3].T @ c[:3, 3]), rotation_wc=tuple(map(tuple, c[:3, :3])),
                      width_px=tv.size[0], height_px=tv.size[1], fx_px=k[0, 0], fy_px=k[1, 1], cx_px=k[0, 2],
                      cy_px=k[1, 2]) for p, c in zip(tv.poses, cams, strict=True)]
        scene = load_scene(self.root / "scene")
        verts = sim.apply(to_truth(scene.mesh.vertices.astype(float)))
        assoc = associate(sr.regions, views, MeshDepth(verts, scene.mesh.triangles).depth)
        atomic_write_bytes(self.root / "truth_assoc.npz", _npz(region=assoc.region, view=assoc.view, box=assoc.box,
                                                                 n=np.array(len(sr.regions))))
        return {"regions": len(sr.regions), "observed_in_truth": int(len(np.unique(assoc.region))),
                "sim3": sim.to_dict()}

    def _evaluate(self, model: Any, tag: str) -> dict[str, Any]:
        """Truth-view PSNR and per-region true error of one model; the renders go to eval_<tag>.npz."""
        tv = self.truth_views()
        cams = [splat.camera_from(tv.K, c, tv.size, p.name) for p, c in zip(tv.poses, self.truth_cameras()[0],
                                                                              strict=True)]
        renders = splat.render_views(model, cams)
        errs, psnrs = [], []
        for img, target, mask in zip(renders, tv.images, tv.masks, strict=True):
            e, p = truth.masked_corrected_error(img, target.astype(np.float32) / 255.0, mask)
            errs.append(e)
            psnrs.append(p)
        with np.load(self.root / "truth_assoc.npz") as z:
            region_err = truth.region_log10_mse(z["region"], z["view"], z["box"], int(z["n"]), errs, tv.masks)
        atomic_write_bytes(self.root / f"eval_{tag}.npz", _npz(psnr=np.array(psnrs), region_err=region_err,
                                                               renders=(np.stack(renders) * 255).astype(np.uint8)))
        return {"truth_psnr_mean": metrics.nanmean(psnrs)}

    # -- targets, missions, reacquisition ------------------------------------------------------------
    def methods(self) -> dict[str, dict[str, Any]]:
        r, st = self.root, self.st
        ours = st.run("targets/ours", self._ours, keep=lambda rec: bool(rec.get("available")))
        surface = strips.surface_in_frame(r / "scene", r / "cap0")
        rows: dict[str, dict[str, Any]] = {}
        for m in TARGET_METHODS:
            if m == "ours" and not ours.get("available"):
                rows[m] = {"available": False, "reason": ours.get("reason", "")}
                continue
            rows[m] = {**st.run(f"plan/{m}", lambda m=m: self._plan(m, surface)), "dir": m}
        ref = "ours" if rows["ours"].get("available", True) else "confidence-only"
        rows.update(st.run(f"plan/strips@{ref}", lambda: self._strips(ref, rows[ref]["images"], surface)))
        for f in (f for f in self.s.scan_budgets if f != 1.0):  # larger five-direction scans: images for a gain
            budget = int(round(f * rows[ref]["images"]))
            rows.update(st.run(f"plan/scan{f:g}@{ref}", lambda f=f, budget=budget: self._strips(
                ref, budget, surface, ("five-direction",), f" ×{f:g}")))
        rows = {m: row for m, row in rows.items() if m.split(" ")[0] in self.wanted}
        for row in rows.values():
            if row.get("available", True):
                try:
                    row.update(self._reacquire(row["dir"]))
                except Exception as exc:  # noqa: BLE001  (one method failing leaves the others measured)
                    row.update(available=False, reason=f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}")
        return rows

    def _ours(self) -> dict[str, Any]:
        out = world.fresh(self.root / "methods" / "ours")  # predict_quality publishes OUT as a whole
        path, reason = targets.predict_ours(self.root / "geo0", self.root / "cap0", out, self.s.n_targets,
                                            self.model_path)
        return {"available": path is not None, "reason": reason}

    def _plan(self, m: str, surface: Any) -> dict[str, Any]:
        d = self.root / "methods" / m
        mission, report = strips.plan_targets(d / "targets.json", self.root / "cap0", surface, self.camera,
                                              strips.limits_of(self.s))
        _save_mission(mission, d / "mission.json")
        return {**strips.mission_numbers(mission), "target_ids": [str(t["id"]) for t in report["targets"]]}

    def _strips(self, ref: str, budget: int, surface: Any, which: tuple[str, ...] = strips.STRIP_METHODS,
                suffix: str = "") -> dict[str, Any]:
        from ofs_mission.captures import load_captures
        from ofs_mission.recon.geometry.evaluate import to_frame
        from ofs_mission.sitl.scene.io import load_scene

        scene = load_scene(self.root / "scene")
        frame = load_captures(self.root / "cap0").frame()
        mesh = truth.MeshRays(to_frame(scene.mesh.vertices.astype(float), scene.frame, frame), scene.mesh.triangles)
        made = strips.strip_missions(self.root / "methods" / ref / "targets.json", self.root / "cap0", surface,
                                     self.camera, strips.limits_of(self.s), budget, mesh, which)
        out: dict[str, Any] = {}
        for m in which:
            if m not in made:
                out[m + suffix] = {"available": False, "reason": "no candidate strip fits the budget"}
                continue
            mission, ids = made[m]
            key = f"{m}{suffix.replace(' ×', '-x')}@{ref}"  # its own directory: planned anew once ours exists
            _save_mission(mission, self.root / "methods" / key / "mission.json")
            out[m + suffix] = {**strips.mission_numbers(mission), "target_ids": ids, "targets_of": ref, "dir": key}
        return out

    def _reacquire(self, m: str) -> dict[str, Any]:
        r, s, st, d = self.root, self.s, self.st, self.root / "methods" / m
        st.run(f"capture/{m}", lambda: world.capture(d / "mission.json", r / "scene", d / "cap", s, self.seed + 7))
        reg = st.run(f"register/{m}", lambda: world.register(r / "geo0", d / "cap", d / "joint", s))
        return {"registered": reg["accepted"], **st.run(f"joint/{m}", lambda: self._joint(m))}

    def _joint(self, m: str) -> dict[str, Any]:
        from ofs_mission.recon.splat.losses import corrected_error, psnr

        d = self.root / "methods" / m
        data = splat.splat_input(d / "joint", [(self.root / "cap0", ""), (d / "cap", world.REACQ_TAG + "/")],
                                 self.s.splat_size)
        extra = splat.model_views(data, world.REACQ_TAG + "/")
        cams = [v.camera for v in extra]
        before = splat.render_views(self._initial_model(), cams)
        model = splat.train(data, self.s.iterations, self.s.max_gaussians, d / "splat",
                            self.bar.iterations(self.s.iterations))
        after = splat.render_views(model, cams)
        score = [[psnr(corrected_error(img, v.image.astype(np.float32) / 255.0)[2]) for img, v in zip(imgs, extra,
                                                                                                     strict=True)]
                 for imgs in (before, after)]
        self._evaluate(model, m)
        return {"additional_before": score[0], "additional_after": score[1]}


def _npz(**arrays: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def scene_result(run: SceneRun, rows: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The scene's numbers: per method metrics against the fixed weak-view subset and the initial errors."""
    from ofs_mission.quality.regions_io import load_regions

    with np.load(run.root / "eval_initial.npz") as z:
        psnr0, err0 = z["psnr"], z["region_err"]
    weak = truth.weak_subset(psnr0, run.s.weak_fraction)
    ids = {r.id: i for i, r in enumerate(load_regions(run.root / "regions.json").regions)}
    out_rows: dict[str, dict[str, Any]] = {}
    for m, row in rows.items():
        if not row.get("available", True):
            out_rows[m] = {"available": False, "reason": row.get("reason", "")}
            continue
        with np.load(run.root / f"eval_{row['dir']}.npz") as z:
            psnr1, err1 = z["psnr"], z["region_err"]
        tgt = [ids[t] for t in row.get("target_ids", []) if t in ids]
        nums = metrics.method_metrics(truth_before=psnr0, truth_after=psnr1, weak=weak, error_before=err0,
                                      error_after=err1, targeted=tgt, additional_before=row["additional_before"],
                                      additional_after=row["additional_after"])
        keep = {k: row[k] for k in ("images", "strips", "path_m", "flight_time_s", "registered", "targets_of", "dir")
                if k in row}
        out_rows[m] = {"available": True, **keep, **nums, "targets": len(tgt), "target_region_index": tgt}
    return {"scene": run.root.name, "preset": run.preset, "seed": run.seed, "weak_views": weak,
            "truth_views": len(psnr0), "initial_truth_psnr": metrics.nanmean(psnr0), "methods": out_rows,
            "scan_for_ours_gain": scan_comparison(out_rows), "seconds": stage_seconds(run.root)}


def stage_seconds(root: Path) -> dict[str, float]:
    """Process CPU and wall seconds summed over every stage stamped under ``root`` (across resumed runs)."""
    recs = [json.loads(p.read_text()) for p in sorted(root.glob("*.done"))]
    return {"cpu_s": round(sum(r.get("cpu_s", 0.0) for r in recs), 1),
            "wall_s": round(sum(r.get("wall_s", 0.0) for r in recs), 1), "stages": len(recs)}


def scan_comparison(rows: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """Images the five-direction scans need for ours' weak-view gain, and the share ours saves (issue goal ≥ 40 %)."""
    ours = rows.get("ours", {})
    scans = [(r["images"], r["weak_psnr_gain"]) for m, r in rows.items()
             if m.startswith("five-direction") and r.get("available") and r.get("targets_of") == "ours"]
    if not ours.get("available") or not scans:
        return None
    need = metrics.images_for_gain(ours["weak_psnr_gain"], scans)
    return {"ours_images": ours["images"], "ours_gain_db": ours["weak_psnr_gain"], "scans": scans,
            "scan_images_needed": need, "fewer_images": None if need is None else 1.0 - ours["images"] / need}


def main(argv: list[str] | None = None) -> int:
    """Run the scenes, write JSON + markdown + figures, print the tables."""
    import eval_loop_figure as figure
    import eval_loop_progress as progress

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="eval_loop_out")
    ap.add_argument("--quick", action="store_true", help="one small scene (80 m, 160x120 GS, few hundred iterations)")
    ap.add_argument("--small", action="store_true",
                    help="the quick mode's scene size and GS settings over every --presets x --seeds scene, "
                         "with five-direction scans at 1, 1.5 and 2x (hours fewer than the full mode)")
    ap.add_argument("--presets", nargs="+", default=["block", "campus", "lakeside"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[SEED_OFFSET + 1, SEED_OFFSET + 2])
    ap.add_argument("--model", type=Path, default=None, help="quality model (default: the bundled one)")
    ap.add_argument("--iterations", type=int, default=None, help="GS iterations (default: the mode's)")
    ap.add_argument("--methods", nargs="+", default=list(ALL_METHODS), choices=ALL_METHODS,
                    help="reacquire and retrain only these (targets and plans are made for all)")
    args = ap.parse_args(argv)
    s = world.QUICK if args.quick else world.SMALL if args.small else world.FULL
    if args.iterations:
        from dataclasses import replace

        s = replace(s, iterations=args.iterations)
    cases = [("block", SEED_OFFSET + 1)] if args.quick else [(p, k) for p in args.presets for k in args.seeds]
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    with progress.Bar(len(cases)) as bar:
        for preset, seed in cases:
            run = SceneRun(out / f"{preset}_s{seed}", preset, seed, s, args.model, bar, tuple(args.methods))
            run.initial()
            rows = run.methods()
            res = scene_result(run, rows)
            figure.scene_figure(run, res, run.root / "figure.png")
            results.append(res)
            bar.scene_done()
            _write(out, results, s, "quick" if args.quick else "small" if args.small else "full")
    print("\n".join(_tables(results)))
    print(f"wrote {out / 'eval_loop.json'}, {out / 'eval_loop.md'} and a figure.png per scene")
    return 0


def _tables(results: list[dict[str, Any]]) -> list[str]:
    lines: list[str] = []
    for r in results:
        sec = r.get("seconds", {})
        lines += metrics.markdown_table(r["methods"], f"{r['scene']} ({r['truth_views']} truth views, "
                                                     f"weak subset {len(r['weak_views'])}; {sec.get('cpu_s', 0):.0f} "
                                                     f"CPU s, {sec.get('wall_s', 0):.0f} s wall)") + [""]
        c = r.get("scan_for_ours_gain")
        if c and c["scan_images_needed"] is not None:
            share = c["fewer_images"]
            lines += [f"Five-direction scans reach ours' weak-view gain ({c['ours_gain_db']:+.2f} dB) at "
                      f"{c['scan_images_needed']:.0f} images; ours uses {c['ours_images']} "
                      f"({100 * abs(share):.0f} % {'fewer' if share >= 0 else 'more'}).", ""]
        elif c:
            lines += [f"No five-direction scan measured ({', '.join(str(n) for n, _ in c['scans'])} images) reaches "
                      f"ours' weak-view gain ({c['ours_gain_db']:+.2f} dB).", ""]
    if len(results) > 1:
        lines += metrics.markdown_table(metrics.averaged(results), f"mean over {len(results)} scenes")
    return lines


def _write(out: Path, results: list[dict[str, Any]], s: world.LoopSettings, mode: str) -> None:
    doc = {"schema": "ofs.eval-loop/1", "mode": mode, "settings": s.to_dict(),
           "scenes": results, "mean": metrics.averaged(results)}
    atomic_write_text(out / "eval_loop.json", json.dumps(doc, indent=1, default=float) + "\n")
    atomic_write_text(out / "eval_loop.md", "\n".join(_tables(results)) + "\n")



def _save_mission(mission, path: Path) -> None:  # type: ignore[no-untyped-def]
    """``mission.json`` in a directory created on demand."""
    from ofs_mission.mission import save_mission

    path.parent.mkdir(parents=True, exist_ok=True)
    save_mission(mission, path)

if __name__ == "__main__":
    sys.exit(main())
