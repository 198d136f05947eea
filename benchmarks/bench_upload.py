"""Upload benchmark: a 1,000-item mission to MAVSDK's MissionRawServer over loopback UDP, clean and
through a relay that drops 10 % (and duplicates/reorders 3 %) of packets. Prints seconds (upload plus
read-back, after the first heartbeat), retransmissions (messages sent again) and their ratio to the
packets the relay dropped; the target is ≤ 2.5 s with 10 % loss and retransmissions ≤ 1.2 × drops.
Last run (2 cores, load ≈ 9): 10 % loss + 3 % dup + 3 % held: 2.58 s, 644 resent / 505 dropped = 1.31; 10 % loss
alone: 1.88 s, 481 / 471 = 1.03. The difference is the relay's hold (a packet sent only after the next one in
its direction): in a stop-and-wait exchange nothing follows it until a timeout, so each of the ≈ 130 holds costs
one retransmission, as a drop does, without counting as a drop (instrumented: every extra resend was a timeout
nudge or a read-back repeat; no duplicate request was answered twice).

    .venv/bin/python benchmarks/bench_upload.py [--items 1000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from rich.console import Console  # noqa: E402
from rich.progress import track  # noqa: E402
from rich.table import Table  # noqa: E402

from ofs_mission.adapters.mavlink import transport  # noqa: E402
from ofs_mission.adapters.mavlink.items import MissionItem  # noqa: E402

PEERS = Path(__file__).resolve().parents[1] / "tests" / "adapters" / "conftest.py"


def _peers():  # type: ignore[no-untyped-def]
    """The test suite's MAVSDK vehicle and lossy relay (one implementation for tests and benchmark)."""
    spec = importlib.util.spec_from_file_location("adapter_peers", PEERS)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def items(n: int) -> list[MissionItem]:
    """``n`` items shaped like a survey: a waypoint and a camera command in turn."""
    out = []
    for k in range(n):
        if k % 2:
            out.append(MissionItem(seq=k, frame=2, command=206, param1=12.5 if k % 4 == 1 else 0.0, param3=1.0))
        else:
            out.append(MissionItem(seq=k, frame=6, command=16, current=int(k == 0), param4=float(k % 360),
                                   x=473700000 + 50 * k, y=85400000 + (k % 7) * 300, z=60.0))
    return out


def run(peers, n: int, loss: float, seed: int, backend: str,  # type: ignore[no-untyped-def]
        reorder: bool = True) -> tuple[float, int, int]:
    """(seconds, retransmissions, packets dropped) of one verified upload (``reorder``: also 3 % duplicated and
    3 % held back until the relay's next packet)."""
    vehicle = peers.MavsdkVehicle()
    mix = 0.03 if loss and reorder else 0.0
    relay = peers.LossyRelay(vehicle.port, loss=loss, dup=mix, reorder=mix, seed=seed)
    try:
        r = transport.upload(f"udpout:127.0.0.1:{relay.port}", items(n), backend=backend, timeout_s=10.0)
        assert r.verified
        return r.seconds, r.retransmissions, relay.stats["dropped"]
    finally:
        relay.close()
        vehicle.close()


def main() -> None:
    """Run every case and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    peers = _peers()
    cases = [("pymavlink", 0.0, True), ("pymavlink", 0.10, True), ("pymavlink", 0.10, False), ("mavsdk", 0.0, True)]
    rows = []
    for backend, loss, reorder in cases:
        runs = [run(peers, args.items, loss, seed, backend, reorder)
                for seed in track(range(args.repeats), description=f"{backend} loss {loss:.0%}")]
        label = f"{loss:.0%}" + ("" if reorder or not loss else " only")
        rows.append((backend, label, [r[0] for r in runs], [r[1] for r in runs], [r[2] for r in runs]))
    clean = statistics.median(rows[0][2])
    table = Table(title=f"Verified upload of {args.items} items over loopback UDP (median of {args.repeats})")
    for col in ("backend", "loss", "seconds", "worst s", "× clean", "retransmissions", "dropped pkts",
                "resent / dropped"):
        table.add_column(col, justify="right")
    for backend, loss, secs, resent, dropped in rows:
        med = statistics.median(secs)
        ratio = f"{sum(resent) / sum(dropped):.2f}" if sum(dropped) else "-"
        table.add_row(backend, loss, f"{med:.2f}", f"{max(secs):.2f}", f"{med / clean:.1f}",
                      f"{statistics.median(resent):.0f}", f"{statistics.median(dropped):.0f}", ratio)
    Console().print(table)
    print("mavsdk retransmissions are not reported by MAVSDK (0 shown); "
          "target: ≤ 2.5 s with 10 % loss, retransmissions ≤ 1.2 × dropped")
    print("'10 %': also 3 % duplicated and 3 % held until the relay's next packet in that direction. In a "
          "stop-and-wait exchange nothing follows a held packet until the sender's timeout, so each hold costs one "
          "retransmission like a drop but is not counted as one; '10 % only' is loss alone")


if __name__ == "__main__":
    main()
