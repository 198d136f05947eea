"""``new_old_pairs``: a reacquisition strip flown low gets its own k best model partners, not only its
strip neighbours (which overlap it most); hand-built footprints, no rendering."""

from __future__ import annotations

from ofs_mission.recon.geometry.pairs import footprint_pairs
from ofs_mission.recon.geometry.priors import PosePriorENU, rotation_from_gimbal
from ofs_mission.recon.geometry.register import new_old_pairs


def _prior(name: str, x: float, y: float, z: float, yaw: float = 0.0, pitch: float = -90.0) -> PosePriorENU:
    r = rotation_from_gimbal(yaw, pitch)
    return PosePriorENU(name=name, centre_m=(x, y, z), rotation_wc=tuple(map(tuple, r)), width_px=400,
                        height_px=300, fx_px=300.0, fy_px=300.0, cx_px=200.0, cy_px=150.0,
                        sigma_xy_m=1.5, sigma_z_m=0.5)


def _world() -> tuple[list[PosePriorENU], list[PosePriorENU]]:
    # survey: nadir 5 × 5 grid, 20 m apart, 60 m up (80 × 60 m footprints); strip: 8 images, 3 m apart, 30 m up
    old = [_prior(f"S{i}{j}.JPG", 20.0 * i, 20.0 * j, 60.0) for i in range(5) for j in range(5)]
    new = [_prior(f"reacq/P{k}.JPG", 30.0 + 3.0 * k, 40.0, 30.0) for k in range(8)]
    return new, old


def _partners(pairs: list[tuple[str, str]], name: str) -> tuple[set[str], set[str]]:
    other = {b if a == name else a for a, b in pairs if name in (a, b)}
    return {o for o in other if not o.startswith("reacq/")}, {o for o in other if o.startswith("reacq/")}


def test_the_old_all_images_ranking_leaves_the_strip_without_model_partners():
    new, old = _world()
    everything = new + old
    pairs = [(everything[a].name, everything[b].name) for a, b in footprint_pairs(everything, 4) if a < len(new)]
    # each strip image's 4 best footprints are its neighbours: at most 1 model image reaches it (by its own list)
    assert max(len(_partners(pairs, p.name)[0]) for p in new) <= 1


def test_every_new_image_gets_k_model_partners_and_a_few_strip_neighbours():
    new, old = _world()
    pairs = new_old_pairs(new, old, k=4)
    assert all(a.startswith("reacq/") or b.startswith("reacq/") for a, b in pairs)  # no old–old pair
    for p in new:
        model, strip = _partners(pairs, p.name)
        assert len(model) >= 4  # its own 4 best model images (strip neighbours may add theirs)
        assert 2 <= len(strip) <= 2 * 2  # k_new = max(2, 4 // 3) = 2 chosen, plus those its neighbours chose
    # P0 at (30, 40) sees x 10…50, y 25…55; only S12 (20, 40) and S22 (40, 40) hold all of it (score 0.5)
    model, _ = _partners(pairs, "reacq/P0.JPG")
    assert {"S12.JPG", "S22.JPG"} <= model
    alone = new_old_pairs(new, old, k=4, k_new=0)
    assert not [(a, b) for a, b in alone if a.startswith("reacq/") and b.startswith("reacq/")]
    assert len(alone) <= 4 * len(new)  # linear in the new images, never exhaustive (8 × 25 = 200)
