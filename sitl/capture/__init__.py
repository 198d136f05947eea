"""Capture simulator: render a mission's photos in a synthetic scene, report them as ``ofs.captures/1``."""
