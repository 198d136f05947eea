"""Between battery swaps: uploaded frames → geometry → predicted quality → targets → reacquisition mission.

The stage function is :func:`ofs_mission.assess.pipeline.run_assessment`; ``ofs assess`` and the
service's ``quality`` job call it. It sits above recon, quality and reacq (it orchestrates them, as the
CLI does) and below the CLI and the service.
"""
