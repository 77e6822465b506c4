#!/usr/bin/env python3
"""Generate IGRF-14 reference values with the PyPI package `ppigrf`.

Regenerate (versions pinned in README.md):
    pip install ppigrf==2.1.0 numpy==2.4.6 pandas==3.1.2
    python3 gen_igrf.py > igrf14_ppigrf.csv
Optional cross-checks (stderr only; needs `pip install pyigrf14==1.0.4`):
    python3 gen_igrf.py --crosscheck > /dev/null

Output: CSV with '#' comment lines first, then the header
    kind,time_utc,a_deg,lon_deg,b_km,north_nT,east_nT,down_nT
  kind=geodetic   : a_deg = geodetic latitude (WGS-84), b_km = height above
                    the ellipsoid; N/E/D relative to the ellipsoid normal.
                    Source: ppigrf.igrf(lon, lat, h, date) -> (Be, Bn, Bu),
                    down = -Bu.
  kind=geocentric : a_deg = geocentric colatitude, b_km = geocentric radius;
                    north = -B_theta, east = B_phi, down = -B_r.
                    Source: ppigrf.igrf_gc(r, theta, phi, date).
The printed (rounded) inputs are exactly the ones fed to ppigrf.

TIME CONVENTION (important)
---------------------------
ppigrf (2.1.0, ppigrf/ppigrf.py) puts the SHC epoch columns on a pandas
DatetimeIndex at Jan 1 00:00 of each epoch year and interpolates the Gauss
coefficients with `DataFrame.interpolate(method='time')`, i.e. linearly in
*elapsed time* between two epoch datetimes (a 5-year span holds 1826 or
1827 days; 1900-1905 holds 1826).  MagOps uses the decimal year
    t = Y + (seconds since Jan 1 00:00 UTC of Y) / (seconds in year Y)
and interpolates linearly in t between the 5-year columns.  The two
interpolation fractions differ by up to ~3e-4, which gives field differences
of order 0.01-0.1 nT (the exact maximum at these points is computed and
written into the CSV header by this script).  To make the reference exactly
match the MagOps convention, for every row with timestamp T we compute
    t = decimal_year(T),  k = epoch column below t,  f = (t - E_k)/5,
and call ppigrf with the naive datetime
    T_ppigrf = Jan1(E_k) + f * (Jan1(E_k + 5) - Jan1(E_k))
(rounded to 1 us, which changes f by < 1e-14).  ppigrf uses the date only for
this coefficient interpolation, so the values in the CSV are the IGRF-14
field at decimal year t(T) with linear-in-decimal-year coefficients.  The
2030.0 column of IGRF14.shc equals 2025.0 + 5*SV (checked), so 2025-2030
rows are the SV extrapolation.

GEODETIC CONVERSION in ppigrf: geod2geoc() is the exact closed form for the
WGS-84 ellipsoid (a = 6378.137 km, e^2 = 0.00669437999014, i.e.
f = 1/298.257223563 to 1e-16), reference radius 6371.2 km.  The field is
rotated back to geodetic north/up in geoc2geod(), which uses Nils Olsen's
series for the geodetic latitude and uses psi = sin(lat_gd - lat_gc) as the
rotation angle (instead of the angle itself); the resulting error is < 1e-3
nT (quantified by --crosscheck).
"""
import sys
from datetime import datetime, timedelta

from importlib.metadata import version

import numpy as np
import ppigrf
from ppigrf import ppigrf as ppmod

SEED = 20250614
N_RANDOM = 170          # random times over 1900..2030
N_RECENT = 40           # random times in 2025..2030
EPOCHS = list(range(1900, 2031, 5))
A_WGS84 = 6378.137
F_WGS84 = 1.0 / 298.257223563


def year_len_s(y):
    return (datetime(y + 1, 1, 1) - datetime(y, 1, 1)).total_seconds()


def decimal_year_parts(t):
    """Return (Y, fraction) with decimal year = Y + fraction (MagOps rule)."""
    y = t.year
    return y, (t - datetime(y, 1, 1)).total_seconds() / year_len_s(y)


def ppigrf_datetime(t):
    """Datetime that makes ppigrf's time interpolation equal linear-in-decimal-year."""
    y, frac = decimal_year_parts(t)
    k = min((y - 1900) // 5, len(EPOCHS) - 2)
    e0 = EPOCHS[k]
    f = ((y - e0) + frac) / 5.0
    t0, t1 = datetime(e0, 1, 1), datetime(e0 + 5, 1, 1)
    span_us = (t1 - t0) // timedelta(microseconds=1)
    return t0 + timedelta(microseconds=round(f * span_us))


def rfc3339(t):
    return t.strftime('%Y-%m-%dT%H:%M:%SZ')


def make_rows():
    rng = np.random.default_rng(SEED)
    t_lo = datetime(1900, 1, 1)
    span_1900 = int((datetime(2030, 1, 1) - t_lo).total_seconds())
    t_2025 = datetime(2025, 1, 1)
    span_2025 = int((datetime(2030, 1, 1) - t_2025).total_seconds())
    times = [datetime(e, 1, 1) for e in EPOCHS for _ in range(2)]
    times += [t_lo + timedelta(seconds=int(s)) for s in rng.integers(0, span_1900 + 1, N_RANDOM)]
    times += [t_2025 + timedelta(seconds=int(s)) for s in rng.integers(0, span_2025 + 1, N_RECENT)]
    rows = []
    for i, t in enumerate(times):
        kind = 'geodetic' if i % 2 == 0 else 'geocentric'
        lon = round(float(rng.uniform(-180.0, 180.0)), 6)
        if i % 11 == 3:  # 24 near-pole rows, alternating geodetic/geocentric
            lat = float(rng.uniform(85.0, 89.99)) * (1 if rng.random() < 0.5 else -1)
        else:
            lat = float(np.degrees(np.arcsin(rng.uniform(-1.0, 1.0))))  # area-uniform
        lat = round(lat, 6)
        if kind == 'geodetic':
            a = lat
            b = round(float(rng.uniform(0.0, 1000.0)), 6)
        else:
            a = round(90.0 - lat, 6)
            b = round(float(rng.uniform(6356.752, 7378.137)), 6)
        rows.append((kind, t, a, lon, b))
    return rows


def eval_row(kind, t, a, lon, b, date):
    if kind == 'geodetic':
        be, bn, bu = ppigrf.igrf(lon, a, b, date)
        return float(bn.ravel()[0]), float(be.ravel()[0]), -float(bu.ravel()[0])
    br, bth, bph = ppigrf.igrf_gc(b, a, lon, date)
    return -float(bth.ravel()[0]), float(bph.ravel()[0]), -float(br.ravel()[0])


def check_header():
    with open(ppmod.shc_fn) as fh:
        first = fh.readline().strip()
    if ppmod.shc_fn.split('/')[-1] != 'IGRF14.shc' or first != '# IGRF 14':
        sys.exit('ppigrf does not use IGRF14.shc (header %r)' % first)
    return first


def crosscheck(rows, vals):
    """Diagnostics on stderr: exact re-rotation and an independent implementation."""
    err = sys.stderr
    # 1) exact geodetic<->geocentric handling vs ppigrf's
    e2 = F_WGS84 * (2 - F_WGS84)
    max_rot = max_pos = 0.0
    for (kind, t, a, lon, b), v in zip(rows, vals):
        if kind != 'geodetic':
            continue
        phi = np.radians(a)
        n = A_WGS84 / np.sqrt(1 - e2 * np.sin(phi) ** 2)
        p = (n + b) * np.cos(phi)
        z = (n * (1 - e2) + b) * np.sin(phi)
        r = np.hypot(p, z)
        lat_gc = np.arctan2(z, p)
        th, rr, _, _ = ppmod.geod2geoc(np.array([a]), np.array([b]), np.zeros(1), np.zeros(1))
        max_pos = max(max_pos, abs(rr[0] - r), abs(np.radians(th[0]) - (np.pi / 2 - lat_gc)) * r)
        br, bth, bph = (x.ravel()[0] for x in
                        ppigrf.igrf_gc(r, 90 - np.degrees(lat_gc), lon, ppigrf_datetime(t)))
        d = phi - lat_gc
        bn = -bth * np.cos(d) - br * np.sin(d)
        bd = bth * np.sin(d) - br * np.cos(d)
        max_rot = max(max_rot, abs(bn - v[0]), abs(bph - v[1]), abs(bd - v[2]))
    print('# exact WGS-84 conversion vs ppigrf geod2geoc: max position diff %.3e km' % max_pos, file=err)
    print('# exact rotation vs ppigrf.igrf: max |dB| %.3e nT' % max_rot, file=err)
    # 2) independent implementation (Fortran-style synthesis, decimal-year input)
    try:
        from pyIGRF14 import calculate
    except ImportError:
        print('# pyIGRF14 not installed; skipping independent cross-check', file=err)
        return
    worst = {'geodetic': 0.0, 'geocentric': 0.0}
    for (kind, t, a, lon, b), v in zip(rows, vals):
        y, frac = decimal_year_parts(t)
        if kind == 'geodetic':
            x, yv, zv, _ = calculate.igrf12syn(y + frac, 1, b, a, lon)
        else:
            x, yv, zv, _ = calculate.igrf12syn(y + frac, 2, b, 90.0 - a, lon)
        worst[kind] = max(worst[kind], abs(x - v[0]), abs(yv - v[1]), abs(zv - v[2]))
    print('# pyIGRF14 vs ppigrf: max |dB| geodetic %.2e nT, geocentric %.2e nT'
          % (worst['geodetic'], worst['geocentric']), file=err)


def main():
    shc_header = check_header()
    rows = make_rows()
    vals, max_conv = [], 0.0
    for kind, t, a, lon, b in rows:
        v = eval_row(kind, t, a, lon, b, ppigrf_datetime(t))
        raw = eval_row(kind, t, a, lon, b, t)   # ppigrf's own time convention
        max_conv = max(max_conv, *(abs(p - q) for p, q in zip(v, raw)))
        vals.append(v)
    out = sys.stdout
    print('# IGRF-14 reference from ppigrf %s (coefficient file header: "%s")' % (
        version('ppigrf'), shc_header.lstrip('# ')), file=out)
    print('# generated by gen_igrf.py (seed %d); lines starting with # are comments' % SEED, file=out)
    print('# time: decimal year t = Y + s_since_Jan1/s_in_year; coefficients linear in t between'
          ' 5-year columns (2030 column = 2025 + 5*SV).', file=out)
    print('# ppigrf natively interpolates linearly in elapsed time between Jan-1 epochs; the query'
          ' datetime was adjusted so both agree.', file=out)
    print('# max |dB| at these points between the two conventions: %.4f nT' % max_conv, file=out)
    print('# geodetic: a_deg=lat (WGS-84), b_km=height; geocentric: a_deg=colatitude,'
          ' b_km=radius (ref. radius 6371.2 km). NED in nT.', file=out)
    print('kind,time_utc,a_deg,lon_deg,b_km,north_nT,east_nT,down_nT', file=out)
    for (kind, t, a, lon, b), (bn, be, bd) in zip(rows, vals):
        print('%s,%s,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f' % (kind, rfc3339(t), a, lon, b, bn, be, bd), file=out)
    print('# rows: %d; max convention difference %.4f nT' % (len(rows), max_conv), file=sys.stderr)
    if '--crosscheck' in sys.argv[1:]:
        crosscheck(rows, vals)


if __name__ == '__main__':
    main()
