"""The phone app simulator: downloads the mission, uploads frames in flight order, reports delivery."""
