#!/usr/bin/env python3
"""Look angles of the reference ISS passes with skyfield, for pass-prediction validation.

Regenerate (versions pinned in README.md; reads passes_skyfield.json from this folder):
    pip install skyfield==1.55 sgp4==2.27 numpy==2.4.6
    python3 gen_look_angles.py > look_angles_skyfield.json
(no downloads: only skyfield's bundled data is used)

Method (the conventions of gen_passes.py: UT1 = UTC through the constant Delta-T 69.184 s,
no polar motion, no refraction, no light time, SGP4 with WGS-72)
  * For every pass of passes_skyfield.json with both AOS and LOS (0 and 10 deg masks), the
    instants AOS, TCA, LOS, the time of minimum range, and every multiple of 10 s after the
    start of the window between AOS and LOS.
  * rel = EarthSatellite - wgs84.latlon(lat, lon, elevation_m); at each instant
      - elevation, azimuth, range from rel.at(t).altaz() (azimuth from north through east,
        elevation above the WGS-84 geodetic horizon);
      - range rate two ways (km/s, positive when receding):
        * range_rate_km_s: rho . v / |rho| with the satellite's Earth-fixed position and
          velocity from skyfield.sgp4lib.TEME_to_ITRF (GMST-82 and its rate, the convention
          of gen_teme.py and of MagOps) and the station's skyfield ITRS position;
        * range_rate_skyfield_frame_km_s: rel.at(t).frame_latlon_and_rates(topos), skyfield's
          own route through GCRS, whose Earth rotation rate is not GMST-82's: it differs from
          the first by up to ~5e-8 km/s (recorded under "convention_effects");
      - Doppler = -f * range_rate_km_s / c at f = DOWNLINK_HZ (first order).
  * The minimum range of each pass: skyfield's distance at its min_range_s, which is refined
    in gen_passes.py to < 1e-4 s.
"""
import json
import sys
from datetime import datetime, timezone
from importlib.metadata import version
from pathlib import Path

import numpy as np
from sgp4.api import jday
from skyfield.api import EarthSatellite, load, wgs84
from skyfield.sgp4lib import TEME_to_ITRF

START = datetime(2018, 8, 19, tzinfo=timezone.utc)
DELTA_T_UT1_EQ_UTC = 32.184 + 37.0
STEP_S = 10.0
DOWNLINK_HZ = 435.57e6  # SiriusSat's downlink
C_KM_S = 299792.458


def main():
    ref = json.loads((Path(__file__).parent / 'passes_skyfield.json').read_text())
    ts = load.timescale(builtin=True, delta_t=DELTA_T_UT1_EQ_UTC)
    t0 = ts.from_datetime(START)
    assert abs(float(t0.dut1)) < 1e-6, t0.dut1
    tle = ref['tle']
    sat = EarthSatellite(tle[1], tle[2], tle[0], ts)

    def at(s):
        return ts.tt_jd(t0.whole, t0.tt_fraction + np.asarray(s, dtype=float) / 86400.0)

    doc = {
        'description': 'Look angles of the passes of passes_skyfield.json; see gen_look_angles.py',
        'generator': {'skyfield': version('skyfield'), 'sgp4': version('sgp4'),
                      'numpy': version('numpy'), 'script': 'gen_look_angles.py'},
        'tle': tle,
        'start_utc': ref['start_utc'],
        'step_s': STEP_S,
        'downlink_hz': DOWNLINK_HZ,
        'speed_of_light_km_s': C_KM_S,
        'conventions': 'UT1 = UTC (Delta-T 69.184 s), no polar motion, no refraction, geometric '
                       '(no light time); azimuth from north through east, elevation above the '
                       'WGS-84 geodetic horizon; range rate in the Earth-fixed frame '
                       '(frame_latlon_and_rates), positive receding; doppler = -f*rdot/c',
        'columns': ['t_s', 'azimuth_deg', 'elevation_deg', 'range_km', 'range_rate_km_s',
                    'doppler_hz', 'range_rate_skyfield_frame_km_s'],
        'stations': [],
    }
    jd0, fr0 = jday(START.year, START.month, START.day, 0, 0, 0.0)

    def itrf_state(s):
        # SGP4 at UTC (the TLE epoch is UTC), then TEME -> ITRF with UT1 = UTC.
        fr = fr0 + np.asarray(s, dtype=float) / 86400.0
        e, r, v = sat.model.sgp4_array(np.full(fr.shape, jd0), fr)
        assert not e.any(), e
        r_e, v_e = TEME_to_ITRF(np.full(fr.shape, jd0), r.T, v.T * 86400.0, 0.0, 0.0, fr)
        return r_e.T, v_e.T / 86400.0

    worst_frame = 0.0
    for st in ref['stations']:
        topos = wgs84.latlon(st['lat_deg'], st['lon_deg'], elevation_m=st['alt_m'])
        rel = sat - topos
        entry = {k: st[k] for k in ('name', 'lat_deg', 'lon_deg', 'alt_m')}
        entry['passes'] = {}
        for mask, plist in st['passes'].items():
            out = []
            for p in plist:
                if p['aos_s'] is None or p['los_s'] is None:
                    continue
                aos, los = p['aos_s'], p['los_s']
                grid = np.arange(np.ceil(aos / STEP_S) * STEP_S, los, STEP_S)
                times = sorted(set([aos, p['tca_s'], los, p['min_range_s']] + list(grid)))
                t = at(times)
                position = rel.at(t)
                el, az, dist = position.altaz()
                frame_rate = position.frame_latlon_and_rates(topos)[5].km_per_s
                r_e, v_e = itrf_state(times)
                rho = r_e - topos.itrs_xyz.km
                rate = np.einsum('ij,ij->i', rho, v_e) / np.linalg.norm(rho, axis=1)
                worst_frame = max(worst_frame, float(np.abs(frame_rate - rate).max()))
                rows = [[round(float(s), 6), round(float(a), 10), round(float(e), 10),
                         round(float(d), 9), round(float(r), 12),
                         round(float(-DOWNLINK_HZ * r / C_KM_S), 6), round(float(f), 12)]
                        for s, a, e, d, r, f in zip(times, az.degrees, el.degrees, dist.km,
                                                    rate, frame_rate)]
                tmin = at(p['min_range_s'])
                out.append({'aos_s': aos, 'tca_s': p['tca_s'], 'los_s': los,
                            'min_range_s': p['min_range_s'],
                            'min_range_km': round(float(rel.at(tmin).distance().km), 9),
                            'rows': rows})
            entry['passes'][mask] = out
        doc['stations'].append(entry)
    doc['convention_effects'] = {
        'range_rate_skyfield_frame_vs_gmst82_max_abs_km_s': float('%.3g' % worst_frame)}
    json.dump(doc, sys.stdout, indent=0, separators=(',', ':'))
    sys.stdout.write('\n')


if __name__ == '__main__':
    main()
