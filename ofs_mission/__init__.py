"""OpenFlyScan: survey planning, adapters, simulation, quality and reconstruction."""
