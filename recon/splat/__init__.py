"""Gaussian splatting on a CPU workstation or a CUDA GPU: rasterisers, trainer and scene export.

``rasterizer.render`` is the one entry point of the rasterisers (``cpu``: our numba tile rasteriser with a
hand-written backward; ``cuda``: gsplat; ``dense``: the torch reference of the tests);
``pipeline.run_splat`` loads, trains (``train.train_splat``), evaluates and writes a scene.
"""

import os

# before numba is first imported: open3d brings an old TBB, and workqueue threads do not spin when idle
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")
