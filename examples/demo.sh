#!/usr/bin/env bash
# `make demo`: plan the bundled Eixample block (a courtyard no-fly hole) and show where the outputs are.
set -euo pipefail
VENV=${1:-.venv}
OUT=${2:-demo-out}
OFS="$VENV/bin/ofs"
echo "== ofs plan examples/eixample_block.geojson (Mini 4 Pro, 80 m, nadir + 4 obliques)"
"$OFS" plan examples/eixample_block.geojson --camera mini4pro --altitude 80 --front-overlap 0.8 \
  --side-overlap 0.7 --directions nadir,N,E,S,W --oblique-pitch -45 --force -o "$OUT/plan"
echo
echo "Open $OUT/plan/mission.png for the map; load $OUT/plan/mission.geojson in QGIS."
echo
echo "== the workstation loop: ofs serve + ofs app-sim for one sortie"
bash examples/demo_service.sh "$VENV" "$OUT"
