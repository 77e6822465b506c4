#!/usr/bin/env python3
"""Generate TEME -> Earth-fixed (PEF, polar motion off) reference vectors with skyfield.

Regenerate (versions pinned in README.md):
    pip install skyfield==1.55 sgp4==2.27 numpy==2.4.6
    python3 gen_teme.py > teme_itrf_skyfield.csv

Transform: skyfield.sgp4lib.TEME_to_ITRF(jd_ut1, rTEME, vTEME, xp=0, yp=0,
fraction_ut1) (AIAA 2006-6753 App. C): r_ecef = Rz(-theta) r_teme,
v_ecef = Rz(-theta) v_teme + (-theta_dot z) x r_ecef  (the omega x r term IS
included), theta = GMST1982 from theta_GMST1982(jd_ut1, fraction_ut1).
Conventions used here (MagOps neglects UT1-UTC and polar motion):
  * jd_ut1 := JD(UTC) = 2440587.5 + (UTC seconds since 1970-01-01, no leap
    seconds) / 86400, split as jd_whole (= JD at 0h UTC, ends in .5) and
    jd_frac (fraction of the UTC day); both are passed to skyfield.
  * xp = yp = 0, so "ITRF" here is the pseudo-Earth-fixed frame.
  * UNITS: skyfield's theta_dot is in rad per UT1 day, so TEME_to_ITRF wants
    velocities in km/day.  We pass v_teme[km/s]*86400 and divide the output
    by 86400; the CSV holds km and km/s.
  * Earth rotation rate is NOT a constant 7.292115e-5 rad/s: it is
    theta_dot = 2*pi*(1 + dg/(86400*36525)) / 86400 rad/s with
    dg = 8640184.812866 + 2*0.093104*T - 3*6.2e-6*T^2 (T in Julian centuries
    of UT1 from J2000), i.e. ~7.29211585e-5 rad/s; written per row as
    gmst_dot_rad_s.  Using 7.292115e-5 instead changes v_ecef by
    8.5e-12 * |r| km/s (3.6e-7 km/s at GEO).
"""
import sys
from datetime import datetime, timedelta, timezone

import numpy as np
from skyfield.sgp4lib import TEME_to_ITRF, theta_GMST1982

SEED = 20250615
N_RANDOM = 57
MU = 398600.4418  # km^3/s^2, only used to make plausible speeds
UNIX_JD = 2440587.5


def jd_parts(t):
    """(jd_whole at 0h UTC, fraction of day) for an aware UTC datetime."""
    day0 = datetime(t.year, t.month, t.day, tzinfo=timezone.utc)
    days = (day0 - datetime(1970, 1, 1, tzinfo=timezone.utc)).days
    frac = (t - day0) / timedelta(days=1)
    return UNIX_JD + days, frac


def make_cases():
    rng = np.random.default_rng(SEED)
    utc = timezone.utc
    lo = datetime(1990, 1, 1, tzinfo=utc)
    span_ms = int((datetime(2030, 1, 1, tzinfo=utc) - lo) / timedelta(milliseconds=1))
    times = [datetime(2000, 1, 1, 12, tzinfo=utc),                       # J2000
             datetime(2004, 4, 6, 7, 51, 28, 386000, tzinfo=utc),        # Vallado App. C epoch
             datetime(2018, 8, 19, 0, 0, 0, tzinfo=utc),                 # 0h exactly
             datetime(2029, 12, 31, 23, 59, 59, 999000, tzinfo=utc)]     # end of a day
    times += [lo + timedelta(milliseconds=int(x)) for x in rng.integers(0, span_ms, N_RANDOM)]
    cases = []
    for i, t in enumerate(times):
        shell = i % 3
        radius = [rng.uniform(6578.0, 8378.0), rng.uniform(20000.0, 27000.0),
                  rng.uniform(42100.0, 42230.0)][shell]
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        w = np.cross(u, rng.normal(size=3))
        w /= np.linalg.norm(w)
        speed = np.sqrt(MU / radius) * rng.uniform(0.9, 1.1)
        v = speed * w + rng.uniform(-0.3, 0.3) * u
        r = np.round(radius * u, 9)
        v = np.round(v, 12)
        cases.append((t, r, v))
    # case 1 uses the TEME state of AIAA 2006-6753 App. C (with UT1=UTC, no polar motion)
    cases[1] = (cases[1][0], np.array([5094.18016210, 6127.64465950, 6380.34453270]),
                np.array([-4.746131487, 0.785818041, 5.531931288]))
    return cases


def main():
    out = sys.stdout
    print('time_utc,jd_whole,jd_frac,rx_teme_km,ry_teme_km,rz_teme_km,vx_teme_kms,vy_teme_kms,'
          'vz_teme_kms,rx_ecef_km,ry_ecef_km,rz_ecef_km,vx_ecef_kms,vy_ecef_kms,vz_ecef_kms,'
          'gmst_rad,gmst_dot_rad_s', file=out)
    for t, r, v in make_cases():
        jw, jf = jd_parts(t)
        re, ve_day = TEME_to_ITRF(jw, r, v * 86400.0, 0.0, 0.0, jf)
        ve = ve_day / 86400.0
        theta, theta_dot = theta_GMST1982(jw, jf)
        ts = t.strftime('%Y-%m-%dT%H:%M:%S.') + '%03dZ' % (t.microsecond // 1000)
        vals = [ts, '%.1f' % jw, repr(float(jf))]
        vals += ['%.9f' % x for x in r] + ['%.12f' % x for x in v]
        vals += ['%.9f' % x for x in re] + ['%.12f' % x for x in ve]
        vals += ['%.15f' % theta, repr(float(theta_dot / 86400.0))]
        print(','.join(vals), file=out)


if __name__ == '__main__':
    main()
