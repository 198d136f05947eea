#!/usr/bin/env bash
# The field loop end to end: `ofs serve` on a free loopback port, a survey of a procedural scene's area,
# its first sortie rendered by `ofs sim capture`, `ofs app-sim` uploading it with 10 % injected failures,
# the workstation's coverage feedback, then the loop between batteries: the service assesses the sortie
# when its last frame arrives (`ofs assess`), the phone downloads the reacquisition mission, flies it in
# the synthetic world, uploads those frames and the service registers them (`ofs recon register`).
#   usage: bash examples/demo_service.sh [VENV=.venv] [OUT=demo-out]    (writes OUT/service/)
set -euo pipefail
VENV=${1:-.venv}
OUT=${2:-demo-out}/service
OFS="$VENV/bin/ofs"
PY="$VENV/bin/python"
rm -rf "$OUT"
mkdir -p "$OUT"

MODEL=()
if ! "$PY" -c 'from ofs_mission.quality.predict import bundled_model_path; bundled_model_path()' 2>/dev/null; then
  echo "== no bundled Quality Predictor in this checkout: training a stand-in on synthetic features"
  echo "   (its predicted errors are not meaningful; the loop itself is the real one)"
  "$PY" examples/standin_quality_model.py "$OUT/standin-model.pt"
  MODEL=(--quality-model "$OUT/standin-model.pt")
fi

echo "== ofs serve --data $OUT/data --port 0 (assesses each sortie when its last frame arrives)"
# the log is private too (umask 077), though ofs serve prints the token itself only to a terminal
(umask 077; exec "$OFS" serve --data "$OUT/data" --port 0 --reacq-max-images 60 "${MODEL[@]}" \
  >"$OUT/serve.log" 2>&1) &
SERVER=$!
trap 'kill "$SERVER" 2>/dev/null || true; wait "$SERVER" 2>/dev/null || true' EXIT
"$PY" - "$OUT/data" <<'EOF'
import json, sys, time
from pathlib import Path
import httpx
info = Path(sys.argv[1]) / "service.json"
for _ in range(300):
    try:
        if httpx.get(json.loads(info.read_text())["url"] + "/v1/health", timeout=1).status_code == 200:
            break
    except (OSError, ValueError, KeyError, httpx.TransportError):
        pass
    time.sleep(0.1)
else:
    sys.exit("ofs serve did not come up (see serve.log)")
EOF
URL=$("$PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["url"])' "$OUT/data/service.json")
export OFS_TOKEN
OFS_TOKEN=$(cat "$OUT/data/token")
echo "   listening on $URL (token in $OUT/data/token)"

echo "== ofs sim scene: a procedural city block to fly over"
"$OFS" sim scene --size 80x80 --seed 7 -o "$OUT/scene" | sed -n 1p

echo "== POST /v1/surveys (area of the scene, Mini 4 Pro, 45 m, nadir + N + E obliques)"
SURVEY=$("$PY" - "$URL" "$OUT" <<'EOF'
import json, os, sys
import httpx
url, out = sys.argv[1], sys.argv[2]
client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {os.environ['OFS_TOKEN']}"}, timeout=60)
area = json.load(open(f"{out}/scene/area.geojson"))
settings = {"altitude_m": 45, "directions": ["nadir", "N", "E"], "oblique_pitch_deg": -55,
            "front_overlap": 0.7, "side_overlap": 0.45}
reply = client.post("/v1/surveys", json={"area": area, "camera": "mini4pro", "name": "demo-block",
                                         "settings": settings})
reply.raise_for_status()
survey = reply.json()
open(f"{out}/mission.json", "w").write(client.get(survey["links"]["mission"]).text)
s = survey["summary"]
print(f"   {s['image_count']} photos in {s['sortie_count']} sortie(s), {s['flight_time_s'] / 60:.1f} min", file=sys.stderr)
print(survey["id"])
EOF
)
echo "   survey $SURVEY"

echo "== ofs sim capture: render the mission as the drone would shoot it (160 px wide, noisy GNSS)"
"$OFS" sim capture "$OUT/mission.json" --scene "$OUT/scene" --width 160 --no-truth-maps --force -o "$OUT/captures" | tail -n 1

echo "== ofs app-sim --sortie 1 --drop 0.1 --loop: upload the sortie, coverage feedback, then the loop"
"$OFS" app-sim --server "$URL" --survey "$SURVEY" --captures "$OUT/captures" --sortie 1 --drop 0.1 --backoff 0.05 \
  --loop "$OUT/loop" --scene "$OUT/scene"

if command -v chromium >/dev/null; then
  chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking \
    --disable-component-update --disable-sync --user-data-dir="$OUT/chromium" --window-size=900,1300 \
    --screenshot="$OUT/status.png" "$URL/?token=$OFS_TOKEN&survey=$SURVEY" >/dev/null 2>&1 || true
  rm -rf "$OUT/chromium"
  [ -f "$OUT/status.png" ] && echo "status page screenshot: $OUT/status.png"
fi
echo "service log: $OUT/serve.log; stopping the service"
