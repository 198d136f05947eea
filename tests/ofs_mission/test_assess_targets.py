"""Target selection in ``ofs assess``: a region normal that points away from its cameras is turned to face them,
before duplicates are merged, so the targets are the ones the planner plans (it merges the turned normals)."""

import numpy as np

from ofs_mission.assess.targets import choose_targets
from ofs_mission.reacq.grouping import merge_duplicates
from ofs_mission.reacq.surface import SurfaceSamples
from ofs_mission.reacq.targets import Region, TargetOrigin, TargetSet

ORIGIN = TargetOrigin(lat_deg=47.0, lon_deg=8.0)


def _roof(n=11):
    """A flat roof at z = 10 m (x, y in [-5, 5]) whose camera-facing normals point up."""
    g = np.linspace(-5.0, 5.0, n)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    pts = np.column_stack([xy, np.full(len(xy), 10.0)])
    return SurfaceSamples(pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1)))


def _region(rid, chunk, xyz, normal, error):
    return Region(id=rid, chunk=chunk, enu_m=xyz, normal=normal, radius_m=1.0, error=error)


def test_a_normal_pointing_into_the_roof_is_turned_up_and_one_facing_up_is_kept():
    down = _region("a", 0, (0.0, 0.0, 10.0), (0.0, 0.0, -1.0), 0.9)
    up = _region("b", 0, (4.0, 4.0, 10.0), (0.0, 0.6, 0.8), 0.5)
    chosen = choose_targets(TargetSet(origin=ORIGIN, regions=(down, up)), _roof(), 5)
    assert [r.id for r in chosen.regions] == ["a", "b"]
    assert chosen.regions[0].normal == (-0.0, -0.0, 1.0)
    assert chosen.regions[1].normal == (0.0, 0.6, 0.8)
    assert [r.extra["rank"] for r in chosen.regions] == [1, 2]


def test_one_surface_sample_is_enough_to_orient():
    one = SurfaceSamples(np.array([[0.0, 0.0, 10.0]]), np.array([[0.0, 0.0, 1.0]]))
    chosen = choose_targets(TargetSet(origin=ORIGIN, regions=(_region("a", 0, (1.0, 0.0, 10.0), (0.0, 0.0, -1.0),
                                                                        0.4),)), one, 3)
    assert chosen.regions[0].normal == (-0.0, -0.0, 1.0)


def test_duplicates_whose_normals_disagree_in_sign_merge_into_one_target():
    # the same roof spot predicted by two chunks, one normal pointing into the roof: after turning it up they
    # are duplicates (1 m apart, same normal) and the planner merges them; selection must not count both
    worse = _region("0:1", 0, (0.0, 0.0, 10.0), (0.0, 0.0, 1.0), 0.9)
    flipped = _region("1:1", 1, (1.0, 0.0, 10.0), (0.0, 0.0, -1.0), 0.8)
    other = _region("0:2", 0, (-4.0, -4.0, 10.0), (0.0, 0.0, 1.0), 0.3)
    chosen = choose_targets(TargetSet(origin=ORIGIN, regions=(worse, flipped, other)), _roof(), 2)
    assert [r.id for r in chosen.regions] == ["0:1", "0:2"]
    assert chosen.regions[0].extra["merged_duplicates"] == 1 and chosen.regions[1].extra["merged_duplicates"] == 0
    kept, _ = merge_duplicates(chosen.regions)  # what the planner does with them: nothing left to merge
    assert [r.id for r in kept] == ["0:1", "0:2"]
