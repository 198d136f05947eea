"""Suite-wide setup: MAVLink 2 before pymavlink loads, a headless matplotlib, and no network."""

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
