#!/usr/bin/env python3
"""Reads a CCSDS AEM (KVN) with ccsds-ndm, an independent CCSDS NDM/ADM reader
(https://pypi.org/project/ccsds-ndm/, Egemen Imre, GPL-3.0), and prints what it understood as
JSON: the header, the metadata of the first segment and every quaternion by the reader's own
names (Q1, Q2, Q3 and the scalar QC), so that no column order of ours is assumed.

    python3 -m venv /tmp/val-venv
    /tmp/val-venv/bin/pip install ccsds-ndm==3.1.1
    /tmp/val-venv/bin/python tests/tools/read_aem.py tests/data/aem/magops.aem > tests/data/aem/ccsds-ndm.json
"""
import json
import sys
from importlib.metadata import version

from ccsds_ndm.ndm_kvn_io import NdmKvnIo


def text(v):
    """An enum's value, or the value itself."""
    return getattr(v, "value", v)


def main(path):
    aem = NdmKvnIo().from_path(path)
    seg = aem.body.segment[0]
    m = seg.metadata
    keys = ["object_name", "object_id", "center_name", "ref_frame_a", "ref_frame_b",
            "attitude_dir", "time_system", "start_time", "stop_time", "attitude_type",
            "quaternion_type", "interpolation_method", "interpolation_degree"]
    out = {
        "reader": f"ccsds-ndm {version('ccsds-ndm')}",
        "message": type(aem).__name__,
        "header": {"CREATION_DATE": str(aem.header.creation_date),
                   "ORIGINATOR": aem.header.originator},
        "metadata": {k.upper(): text(getattr(m, k)) for k in keys},
        "data": [],
    }
    for s in seg.data.attitude_state:
        e = s.quaternion_state
        q = e.quaternion
        out["data"].append({"epoch": e.epoch, "Q1": q.q1, "Q2": q.q2, "Q3": q.q3, "QC": q.qc})
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main(sys.argv[1])
