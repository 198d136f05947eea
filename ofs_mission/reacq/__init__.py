"""Targeted reacquisition: low-quality regions → complementary strip packages → an ``ofs.mission/1``.

The stage function is :func:`ofs_mission.reacq.plan.plan_reacquisition`. One module per step of the
paper's planner: ``grouping`` (merge duplicates, select targets, capture tasks, principal viewing
directions), ``candidates`` (strip families), ``view_quality`` (view quality, stereo response, 35°
kernel), ``coverage`` (80 % / 95 % rule per region–direction group), ``support`` (added directional
support g_p(A|H), one H for all targets: strips are planned jointly), ``package_select`` (packages,
feasibility, greedy A*), ``ordering`` (TSP with elkai) and ``build`` (the mission). ``targets`` holds
the ``ofs.targets/1`` model, ``surface`` the samples and the ray-cast occluder, ``metrics`` and
``report`` the outputs and ``synthetic`` a box world for tests and benchmarks.
"""
