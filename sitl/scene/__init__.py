"""Procedural urban scenes: seeded layout, textured mesh, ground-truth metadata."""
