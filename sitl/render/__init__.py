"""CPU ray-cast rendering of synthetic scenes (open3d RaycastingScene)."""
