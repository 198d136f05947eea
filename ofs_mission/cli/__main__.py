"""``python -m ofs_mission.cli`` runs the ``ofs`` command."""

import sys

from ofs_mission.cli import main

sys.exit(main())
