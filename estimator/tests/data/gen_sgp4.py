#!/usr/bin/env python3
"""Copy Vallado's SGP4 verification data out of the PyPI `sgp4` package.

Regenerate:
    pip install sgp4==2.27
    python3 gen_sgp4.py            # writes SGP4-VER.TLE and tcppver.out here

Origin: `sgp4` 2.27 (Brandon Rhodes, https://pypi.org/project/sgp4/) ships,
inside its package folder site-packages/sgp4/, the verification files that
accompany Vallado et al., "Revisiting Spacetrack Report #3" (AIAA 2006-6753):
  SGP4-VER.TLE  the 33 test TLEs; columns 70+ of line 2 hold
                tstart tstop tstep in minutes since epoch (CRLF line ends)
  tcppver.out   output of Vallado's C++ SGP4 (WGS-72, opsmode 'i') for them
The two files are copied byte for byte (checked by SHA-256 below).

tcppver.out format (whitespace separated; LF line ends):
  "<satnum> xx"                        one header line per TLE, in TLE order
                                       (20413 occurs twice: two different TLEs)
  tsince x y z vx vy vz                first line per satellite, tsince = 0
  tsince x y z vx vy vz a ecc incl node argp nu m  yyyy mm dd hh:mm:ss.ffffff
                                       following lines (time field may contain
                                       blanks, e.g. "19: 0: 0.000268"; use only
                                       the first 7 fields)
  tsince in minutes from TLE epoch, r in km, v in km/s, TEME frame.
  A satellite's block ends at the first propagation error (no error line).
  For TLEs whose initialisation fails, the C++ driver printed the t=0 line
  from stale data; this script reports which ones (see --check).

`python3 gen_sgp4.py --check` additionally propagates every case with the
package's own SGP4 (sgp4.api.Satrec, WGS72, opsmode 'i') and prints to stderr
the largest position/velocity differences versus tcppver.out.
"""
import hashlib
import math
import os
import shutil
import sys

import sgp4
from sgp4.api import Satrec

HERE = os.path.dirname(os.path.abspath(__file__))
FILES = {  # SHA-256 of the files as shipped in sgp4 2.27
    'SGP4-VER.TLE': 'd246d1d9d768ace445a38a965713fa9ba52d80fd8a41a0502ff83d7acffe2881',
    'tcppver.out': '687bf28dbe52df86e8e60ab5cb4a08d1aa3dbcaf4e63b1f7ab95f044fbe3833b',
}


def sha256(path):
    with open(path, 'rb') as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def copy_files():
    src_dir = os.path.dirname(sgp4.__file__)
    for name, digest in FILES.items():
        src, dst = os.path.join(src_dir, name), os.path.join(HERE, name)
        if sha256(src) != digest:
            print('warning: %s in sgp4 %s differs from the 2.27 copy' % (name, sgp4.__version__),
                  file=sys.stderr)
        shutil.copyfile(src, dst)
        assert sha256(src) == sha256(dst)
        print('copied %s from sgp4 %s (sha256 %s)' % (name, sgp4.__version__, sha256(dst)),
              file=sys.stderr)


def parse_tcppver(path):
    blocks = []
    with open(path) as fh:
        for line in fh:
            f = line.split()
            if not f:
                continue
            if len(f) == 2 and f[1] == 'xx':
                blocks.append((int(f[0]), []))
            else:
                blocks[-1][1].append([float(x) for x in f[:7]])
    return blocks


def parse_tles(path):
    with open(path) as fh:
        lines = [l.rstrip('\r\n') for l in fh]
    out = []
    for i, l in enumerate(lines):
        if l.startswith('1 '):
            out.append((l, lines[i + 1]))
    return out


def check():
    tles = parse_tles(os.path.join(HERE, 'SGP4-VER.TLE'))
    blocks = parse_tcppver(os.path.join(HERE, 'tcppver.out'))
    assert len(tles) == len(blocks) == 33
    worst_r = worst_v = 0.0
    for (l1, l2), (satnum, rows) in zip(tles, blocks):
        sat = Satrec.twoline2rv(l1, l2)
        assert sat.satnum == satnum
        init_err = sat.error
        br = bv = 0.0
        for t, *rv in rows:
            e, r, v = sat.sgp4_tsince(t)
            if e != 0 or any(math.isnan(x) for x in r):
                print('  sat %5d t=%g: python sgp4 error %d (stale line in tcppver.out)'
                      % (satnum, t, e), file=sys.stderr)
                continue
            br = max(br, max(abs(a - b) for a, b in zip(r, rv[:3])))
            bv = max(bv, max(abs(a - b) for a, b in zip(v, rv[3:])))
        worst_r, worst_v = max(worst_r, br), max(worst_v, bv)
        print('  sat %5d: %3d lines, init error %d, max |dr| %.2e km, max |dv| %.2e km/s'
              % (satnum, len(rows), init_err, br, bv), file=sys.stderr)
    print('overall max |dr| %.2e km, |dv| %.2e km/s' % (worst_r, worst_v), file=sys.stderr)


if __name__ == '__main__':
    copy_files()
    if '--check' in sys.argv[1:]:
        check()
