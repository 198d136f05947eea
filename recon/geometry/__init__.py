"""Sparse geometry between flights: captures → pose priors → chunked SfM with known poses → one Sim(3) frame.

Stages (each a plain function): ``priors`` (metadata → ENU pose priors), ``pairs`` (footprint overlap),
``chunks`` (overlapping footprint chunks), a ``GeometryBackend`` per chunk (``colmap`` default,
``pi3x``), ``align`` (Sim(3) between chunks), ``merge`` (one COLMAP model), ``confidence`` + ``ply``,
``register`` (new images into a fixed model). ``pipeline.run_geometry`` chains them.
"""
