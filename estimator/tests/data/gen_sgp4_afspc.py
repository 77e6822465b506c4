"""Vallado's verification times propagated in AFSPC mode (opsmode 'a') by the pure-Python SGP4
of the `sgp4` package, for comparison with the Rust `sgp4` crate's AFSPC compatibility mode.

`tcppver.out` (copied verbatim) was produced in the improved mode ('i'); the two modes differ
only for deep-space resonant orbits (here 23599, by up to 1 km), so this file gives the AFSPC
reference at the same times. Same format as tcppver.out, first 7 columns only.

    pip install sgp4==2.27 && python3 gen_sgp4_afspc.py > tcppver_afspc.out
"""
from sgp4.io import twoline2rv
from sgp4.earth_gravity import wgs72
from sgp4.propagation import sgp4

lines = [l.rstrip("\r\n") for l in open("SGP4-VER.TLE") if l[:1] in "12"]
tles = [(lines[i][:69], lines[i + 1][:69]) for i in range(0, len(lines), 2)]
times = []
for line in open("tcppver.out"):
    f = line.split()
    if len(f) == 2 and f[1] == "xx":
        times.append([])
    elif len(f) >= 7:
        times[-1].append(float(f[0]))
for (l1, l2), ts in zip(tles, times):
    sat = twoline2rv(l1, l2, wgs72, opsmode="a")
    print(f"{int(l1[2:7])} xx")
    for t in ts:
        r, v = sgp4(sat, t)
        if sat.error != 0 or r is None or r[0] is None:
            break
        print(f"{t:17.8f} {r[0]:16.8f} {r[1]:16.8f} {r[2]:16.8f} {v[0]:12.9f} {v[1]:12.9f} {v[2]:12.9f}")
