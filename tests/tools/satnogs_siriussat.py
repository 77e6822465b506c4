#!/usr/bin/env python3
"""Decodes every SiriusSat frame of a folder with the SatNOGS project's own decoder (the Kaitai
struct `siriussat` of https://pypi.org/project/satnogs-decoders/) and prints, per frame, the
message type and every body field by SatNOGS's names, as JSON. The val_ test
`val_beacons_agree_with_satnogs_decoders` (server/src/beacons/mod.rs) compares each of them
with MagOps' decoder.

    python3 -m venv /tmp/val-venv
    /tmp/val-venv/bin/pip install satnogs-decoders==1.131.0
    /tmp/val-venv/bin/python tests/tools/satnogs_siriussat.py tests/data/satnogs-219992 \
        > tests/data/satnogs-decoders-219992.json
"""
import json
import math
import os
import sys
from importlib.metadata import version

from satnogsdecoders.decoder.siriussat import Siriussat


def fields(obj):
    """The struct's own fields in declaration order (Kaitai keeps them as attributes)."""
    out = {}
    for k, v in vars(obj).items():
        if k.startswith("_"):
            continue
        if isinstance(v, bool):
            v = int(v)
        if isinstance(v, float) and not math.isfinite(v):
            v = str(v)
        out[k] = v
    return out


def main(folder):
    frames = []
    for name in sorted(os.listdir(folder)):
        with open(os.path.join(folder, name), "rb") as f:
            raw = f.read()
        s = Siriussat.from_bytes(raw)
        frame = s.ax25_frame
        tlm = frame.payload.ax25_info
        frames.append({
            "file": name,
            "source": frame.ax25_header.src_callsign_raw.callsign_ror.callsign.strip(),
            "source_ssid": frame.ax25_header.src_ssid_raw.ssid,
            "destination": frame.ax25_header.dest_callsign_raw.callsign_ror.callsign.strip(),
            "beacon_type": tlm.beacon_type,
            "body_type": type(tlm.body).__name__,
            "body": fields(tlm.body),
        })
    json.dump({"decoder": f"satnogs-decoders {version('satnogs-decoders')}", "frames": frames},
              sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main(sys.argv[1])
