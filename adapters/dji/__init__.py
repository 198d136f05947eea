"""DJI: the ``ofs.dji-mission/1`` JSON contract for our MSDK phone app, and WPML ``.kmz`` for DJI Fly / MSDK v5."""
