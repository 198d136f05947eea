"""Mission adapters: one ``ofs.mission/1`` file in, every format a drone or ground station takes out.

``export.export_mission`` is the one entry point the CLI and the workstation call; ``mavlink.transport``
uploads a sortie to a vehicle and proves by read-back that it holds exactly what was sent.
"""
