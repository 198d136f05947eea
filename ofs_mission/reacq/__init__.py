"""Targeted reacquisition: low-quality regions → complementary strip packages → an ``ofs.mission/1``.

The stage function is :func:`ofs_mission.reacq.plan.plan_reacquisition`; each algorithm step of the
paper's planner lives in its own module (grouping, candidates, view_quality, coverage, support,
package_select, ordering, build).
"""
