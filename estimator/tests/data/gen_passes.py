#!/usr/bin/env python3
"""Generate ISS pass predictions with skyfield for pass-prediction validation.

Regenerate (versions pinned in README.md):
    pip install skyfield==1.55 sgp4==2.27 numpy==2.4.6
    python3 gen_passes.py > passes_skyfield.json
(no downloads: only skyfield's bundled data is used)

Method
  * EarthSatellite(ISS TLE) (SGP4, WGS-72 via the sgp4 package), stations via
    wgs84.latlon(lat, lon, elevation_m); elevation = skyfield altaz() altitude
    (geodetic-normal horizon, no refraction, no light-time: geometric).
  * find_events(station, t0, t1, altitude_degrees=min_el) gives events to
    +-0.5 s (its search tolerance).  Each event is then refined here by our
    own bisection on the same skyfield elevation function (AOS/LOS: crossing
    of min_el) and golden-section search (TCA = time of maximum elevation;
    also the time of minimum slant range), all to < 1e-4 s.
  * Time scale: load.timescale(builtin=True, delta_t=69.184).  The constant
    Delta-T = TT-UT1 = 69.184 s = 32.184 s + 37 leap seconds makes UT1 == UTC
    over the whole window (MagOps neglects UT1-UTC).  Skyfield applies no
    polar motion unless a table is installed, and none is.  The size of both
    simplifications is measured against skyfield's default (real UT1 from its
    bundled IERS table) and a constant polar motion of x=0.2", y=0.4"; the
    largest changes are stored under "convention_effects".
  * Passes cut by the window ends are kept with "partial": true and the
    missing event(s) null.
"""
import json
import math
import sys
from datetime import datetime, timedelta, timezone
from importlib.metadata import version

import numpy as np
from skyfield.api import EarthSatellite, load, wgs84

TLE = ['ISS (ZARYA)',
       '1 25544U 98067A   18231.17878740  .00000187  00000-0  10196-4 0  9994',
       '2 25544  51.6447  64.7824 0005971  73.1467  36.4366 15.53848234128316']
STATIONS = [
    {'name': 'Moscow', 'lat_deg': 55.7558, 'lon_deg': 37.6173, 'alt_m': 150.0},
    {'name': 'Sirius', 'lat_deg': 43.4, 'lon_deg': 39.95, 'alt_m': 20.0},
    {'name': 'CapeTown', 'lat_deg': -33.9, 'lon_deg': 18.4, 'alt_m': 10.0},
]
MIN_ELEVATIONS = [0.0, 10.0]
START = datetime(2018, 8, 19, tzinfo=timezone.utc)
DURATION_S = 86400.0
DELTA_T_UT1_EQ_UTC = 32.184 + 37.0
TOL_S = 1e-5


class Setup:
    def __init__(self, ts, name):
        self.ts, self.name = ts, name
        self.t0 = ts.from_datetime(START)
        self.sat = EarthSatellite(TLE[1], TLE[2], TLE[0], ts)

    def time(self, s):
        """Time at s seconds after START (two-part JD keeps us resolution)."""
        return self.ts.tt_jd(self.t0.whole, self.t0.tt_fraction + np.asarray(s) / 86400.0)

    def seconds(self, t):
        return float((t.whole - self.t0.whole) * 86400.0
                     + (t.tt_fraction - self.t0.tt_fraction) * 86400.0)


def bisect(f, a, b):
    fa = f(a)
    for _ in range(200):
        m = 0.5 * (a + b)
        if b - a < TOL_S:
            break
        fm = f(m)
        if (fm > 0) == (fa > 0):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)


def golden_max(f, a, b):
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    while b - a > TOL_S:
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def iso_ms(s):
    t = START + timedelta(microseconds=round(s * 1e6))
    t = t + timedelta(microseconds=500)
    return t.strftime('%Y-%m-%dT%H:%M:%S.') + '%03dZ' % (t.microsecond // 1000)


def passes_for(setup, station, min_el):
    topos = wgs84.latlon(station['lat_deg'], station['lon_deg'], elevation_m=station['alt_m'])
    rel = setup.sat - topos

    def elev(s):
        return float(rel.at(setup.time(s)).altaz()[0].degrees)

    def neg_range(s):
        return -float(rel.at(setup.time(s)).distance().km)

    t1 = setup.time(DURATION_S)
    times, events = setup.sat.find_events(topos, setup.t0, t1, altitude_degrees=min_el)
    raw = [(setup.seconds(t), int(e)) for t, e in zip(times, events)]
    # group into passes: [rise] culmination(s) [set]
    passes, cur = [], None
    for s, e in raw:
        if e == 0:
            cur = {'aos': s, 'tca': [], 'los': None}
            passes.append(cur)
        else:
            if cur is None or cur['los'] is not None:
                cur = {'aos': None, 'tca': [], 'los': None}
                passes.append(cur)
            if e == 1:
                cur['tca'].append(s)
            else:
                cur['los'] = s
    out = []
    for p in passes:
        rec = {'partial': p['aos'] is None or p['los'] is None}
        for key in ('aos', 'los'):
            s = p[key]
            if s is None:
                rec[key + '_utc'] = rec[key + '_s'] = rec[key + '_find_events_utc'] = None
                continue
            a, b = max(s - 1.0, 0.0), min(s + 1.0, DURATION_S)
            ref = bisect(lambda x: elev(x) - min_el, a, b)
            rec[key + '_utc'], rec[key + '_s'] = iso_ms(ref), round(ref, 6)
            rec[key + '_find_events_utc'] = iso_ms(s)
        s = max(p['tca'], key=elev)  # ISS passes have a single culmination
        a, b = max(s - 2.0, 0.0), min(s + 2.0, DURATION_S)
        tca = golden_max(elev, a, b)
        tmin = golden_max(neg_range, max(tca - 30.0, 0.0), min(tca + 30.0, DURATION_S))
        rec.update({'tca_utc': iso_ms(tca), 'tca_s': round(tca, 6),
                    'tca_find_events_utc': iso_ms(s),
                    'max_elevation_deg': round(elev(tca), 9),
                    'min_range_utc': iso_ms(tmin), 'min_range_s': round(tmin, 6),
                    'min_range_km': round(-neg_range(tmin), 6)})
        out.append(rec)
    return out


def all_passes(setup):
    res = {}
    for st in STATIONS:
        for me in MIN_ELEVATIONS:
            res[(st['name'], me)] = passes_for(setup, st, me)
    return res


def max_effect(ref, other):
    dt = del_ = 0.0
    for k, plist in ref.items():
        olist = other[k]
        if len(plist) != len(olist):
            return None
        for p, q in zip(plist, olist):
            for key in ('aos_s', 'tca_s', 'los_s'):
                if p[key] is not None and q[key] is not None:
                    dt = max(dt, abs(p[key] - q[key]))
            del_ = max(del_, abs(p['max_elevation_deg'] - q['max_elevation_deg']))
    return {'max_abs_dt_s': round(dt, 6), 'max_abs_delev_deg': round(del_, 9)}


def main():
    ts = load.timescale(builtin=True, delta_t=DELTA_T_UT1_EQ_UTC)
    main_setup = Setup(ts, 'UT1=UTC')
    t0 = main_setup.t0
    dut1_s = float(t0.dut1)
    assert abs(float(t0.dut1)) < 1e-6, t0.dut1
    ref = all_passes(main_setup)

    ts_real = load.timescale(builtin=True)
    real = Setup(ts_real, 'real UT1')
    eff_ut1 = max_effect(ref, all_passes(real))
    ts_pm = load.timescale(builtin=True, delta_t=DELTA_T_UT1_EQ_UTC)
    ts_pm.polar_motion_table = (np.array([2400000.5, 2500000.5]), np.array([0.2, 0.2]),
                                np.array([0.4, 0.4]))
    eff_pm = max_effect(ref, all_passes(Setup(ts_pm, 'polar motion')))

    doc = {
        'description': 'ISS passes from skyfield find_events, refined; see gen_passes.py',
        'generator': {'skyfield': version('skyfield'), 'sgp4': version('sgp4'),
                      'numpy': version('numpy'), 'script': 'gen_passes.py'},
        'tle': TLE,
        'gravity_model': 'WGS-72 (sgp4 Satrec.twoline2rv default), opsmode i',
        'start_utc': '2018-08-19T00:00:00.000Z', 'duration_s': DURATION_S,
        'timescale': 'load.timescale(builtin=True, delta_t=69.184): UT1 = UTC exactly '
                     '(dut1 at start %.3g s); no polar motion; no refraction; geometric '
                     'topocentric vectors; elevation w.r.t. WGS-84 geodetic normal' % dut1_s,
        'time_fields': '*_utc rounded to ms; *_s = seconds after start_utc (1e-6 s); '
                       '*_find_events_utc = unrefined skyfield find_events times (+-0.5 s)',
        'tca_definition': 'tca = time of maximum elevation; min_range = time of minimum slant range',
        'convention_effects': {
            'real_UT1_vs_UT1_eq_UTC': dict(eff_ut1 or {'pass_count_changed': True},
                                          dut1_start_s=round(float(real.t0.dut1), 6)),
            'polar_motion_x0.2_y0.4_arcsec': eff_pm or {'pass_count_changed': True},
        },
        'stations': [],
    }
    for st in STATIONS:
        entry = dict(st)
        entry['passes'] = {('min_el_%g_deg' % me): ref[(st['name'], me)] for me in MIN_ELEVATIONS}
        doc['stations'].append(entry)
    json.dump(doc, sys.stdout, indent=1)
    sys.stdout.write('\n')
    print('UT1 effect %s; polar-motion effect %s' % (eff_ut1, eff_pm), file=sys.stderr)


if __name__ == '__main__':
    main()
