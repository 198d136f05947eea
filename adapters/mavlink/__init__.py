"""MAVLink: mission items for PX4 and ArduPilot, QGC files, and a verified upload over UDP/TCP/serial."""
