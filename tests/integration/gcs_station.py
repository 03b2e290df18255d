"""A minimal ground station (pymavlink), run as its own process by ``test_gcs_link.py``.

``python gcs_station.py PORT OUT.json MAX_S`` binds ``udpin:127.0.0.1:PORT`` (where
``sitl-bridge --gcs-url udpout:127.0.0.1:PORT`` sends, as QGroundControl on 14550), sends its
own HEARTBEAT (sysid 255, MAV_TYPE_GCS) once a second to the peer it hears, as QGroundControl
and MAVProxy do, and records what it receives until SIGTERM / SIGINT or ``MAX_S`` wall seconds:
OUT.json holds, per source system/component, the HEARTBEATs, every STATUSTEXT text, the
NAMED_VALUE_FLOAT / NAMED_VALUE_INT names and counts, and counts by message type.
"""

from __future__ import annotations

import json
import logging
import signal
import socket
import sys
import time
from collections import Counter, defaultdict
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

log = logging.getLogger("gcs_station")


def main(argv: list[str]) -> int:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    port, out_path, max_s = int(argv[0]), argv[1], float(argv[2])
    stop = {"now": False}

    def _stop(_signum: int, _frame: Any) -> None:
        stop["now"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.1)
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    enc = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    enc.WIRE_PROTOCOL_VERSION = "2.0"
    types: dict[str, Counter[str]] = defaultdict(Counter)
    texts: dict[str, list[str]] = defaultdict(list)
    named: dict[str, Counter[str]] = defaultdict(Counter)
    heartbeats: dict[str, list[int]] = {}
    bad = 0
    peer: tuple[str, int] | None = None
    next_hb = 0.0
    end = time.monotonic() + max_s
    while not stop["now"] and time.monotonic() < end:
        now = time.monotonic()
        if peer is not None and now >= next_hb:
            hb = mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                                    0, 0, mavlink2.MAV_STATE_ACTIVE, 3)
            sock.sendto(hb.pack(enc), peer)
            next_hb = now + 1.0
        try:
            data, addr = sock.recvfrom(65535)
        except TimeoutError:
            continue
        except InterruptedError:
            continue
        peer = addr
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - counted
            bad += 1
            continue
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA":
                bad += 1
                continue
            src = f"{m.get_srcSystem()}/{m.get_srcComponent()}"
            types[src][t] += 1
            if t == "HEARTBEAT":
                heartbeats.setdefault(src, [int(m.type), int(m.autopilot), 0])[2] += 1
            elif t == "STATUSTEXT":
                raw = m.text
                texts[src].append(raw if isinstance(raw, str) else raw.decode("utf-8", "replace"))
            elif t in ("NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"):
                name = m.name if isinstance(m.name, str) else m.name.decode("ascii", "replace")
                named[src][f"{t}:{name.rstrip(chr(0))}"] += 1
    with open(out_path, "w") as f:
        json.dump({"types": types, "texts": texts, "named": named, "heartbeats": heartbeats,
                   "bad": bad}, f)
    sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
