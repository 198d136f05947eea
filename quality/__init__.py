"""quality: the GS quality model (paper Sec. "Regional Reconstruction Quality Prediction").

regions / regions_io      spherical regions on a chunk's cloud, chunk merge, ``ofs.regions/1`` JSON + PLY
views / depth / association   pinhole views, depth maps (mesh ray cast or point z-buffer), region–view visibility
features_geometry / features_image / encoder   per-(region, view) feature rows for the two branches
labels / withhold         Base labels from GS error maps, Sparse labels, view withholding, [0, 1] normalisation
batching / samples / dataset   region descriptors, padded view tensors, one scene's samples end to end, on disk
model / loss / training   the Quality Predictor (torch), its loss, seeded training and checkpoints
metrics / baselines / evaluation   tie-aware Recall@20, Spearman, baseline scores, ablation
outputs                   ``ofs.targets/1`` for the reacquisition planner, error-coloured PLY, map PNG
run_inputs / scene_build  a pipeline run's geometry, images and error maps → one scene's samples, per stage
dataset_build / dataset_dir   Base + Sparse samples of run directories, the ``ofs.quality-dataset/1`` folder
fit / model_io / eval_run   ``ofs quality train``, model files and batched inference, ``ofs quality eval``
inference                 the predictor's eval forward as flat matrix products on unpadded batches (same weights)
predict                   ``predict_quality``: geometry + captures → regions, targets.json, PLY, map
kernels / culling         numba summed-area tables and z-buffer, frustum culling by grid cell
"""
