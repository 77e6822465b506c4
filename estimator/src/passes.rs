//! Ground-station pass prediction: topocentric look angles, AOS/TCA/LOS search and pass tracks.
//!
//! Conventions (those of `orbit` and `time`): SGP4 state in TEME rotated to the Earth-fixed frame
//! by `R3(θ_GMST82)` with UTC standing in for UT1 and polar motion neglected; the station is a
//! WGS-84 geodetic point; look angles are geometric (no light time, no atmospheric refraction) and
//! the elevation is measured from the plane normal to the WGS-84 ellipsoid at the station.
//! Reference: Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., §4.4 (SEZ /
//! topocentric horizon frame, algorithm 27 `RAZEL`) and §11.2 (site visibility).
use crate::error::{Error, Result};
use crate::orbit::{geodetic_to_ecef, teme_to_ecef, Geodetic, State, Tle};
use crate::time::{add_seconds, format_utc, Epoch};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize, Serializer};

/// Speed of light in vacuum [km/s] (SI definition), for the Doppler shift.
pub const SPEED_OF_LIGHT_KM_S: f64 = 299_792.458;
/// Spacing of the coarse elevation samples of [`predict_passes`] [s].
pub const SAMPLE_STEP_S: f64 = 10.0;
/// Width of the final bracket of the AOS/LOS bisection and of the TCA golden-section search [s];
/// the reported instant is the bracket midpoint, so it is within half of this of the event.
pub const EVENT_TOLERANCE_S: f64 = 1e-3;
/// Longest search window accepted by [`predict_passes`] [h].
pub const MAX_WINDOW_HOURS: f64 = 240.0;
/// Most points [`pass_track`] returns.
pub const MAX_TRACK_POINTS: usize = 100_000;

/// A ground station: WGS-84 geodetic latitude and longitude [deg] (east positive), height above
/// the ellipsoid [m], and the elevation mask [deg] above which a pass counts (AOS/LOS).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Station {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub min_elevation_deg: f64,
}

/// Topocentric look angles at one instant.
///
/// `azimuth_deg` ∈ [0, 360) from north through east, `elevation_deg` above the geodetic horizon,
/// `range_km = |ρ|`, `range_rate_km_s = ρ·v/|ρ|` (positive when receding), `doppler_hz = −f·ṙ/c`
/// (positive when approaching). Serialised with `time` as `time_utc` (RFC 3339, milliseconds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LookAngles {
    #[serde(rename = "time_utc", serialize_with = "serialize_epoch")]
    pub time: Epoch,
    pub azimuth_deg: f64,
    pub elevation_deg: f64,
    pub range_km: f64,
    pub range_rate_km_s: f64,
    pub doppler_hz: f64,
}

fn serialize_epoch<S: Serializer>(t: &Epoch, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&utc_ms(t))
}

/// One pass over a station, as found by [`predict_passes`].
///
/// AOS/LOS are the crossings of the station's elevation mask; TCA is the time of maximum
/// elevation. Times are RFC 3339 UTC rounded to the nearest millisecond. A pass cut by the search
/// window has `partial = true` and its AOS (LOS) clipped to the window start (end); its
/// `duration_s = LOS − AOS` is then the visible part inside the window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictedPass {
    pub aos_utc: String,
    pub tca_utc: String,
    pub los_utc: String,
    pub max_elevation_deg: f64,
    pub aos_azimuth_deg: f64,
    pub los_azimuth_deg: f64,
    pub duration_s: f64,
    /// "mask" (AOS/LOS where elevation crosses the station's minimum elevation, as gpredict and SatNOGS report)
    pub aos_reference: &'static str,
    pub min_elevation_deg: f64,
    /// Horizon (0°) crossings around the pass, for reference
    pub horizon_aos_utc: Option<String>,
    /// Horizon (0°) crossings around the pass, for reference
    pub horizon_los_utc: Option<String>,
    /// true when the pass started before or ends after the window
    pub partial: bool,
}

/// The station's Earth-fixed position and its local east/north/up unit vectors.
///
/// `r = geodetic_to_ecef(φ, λ, h)`; `û = (cosφ cosλ, cosφ sinλ, sinφ)` (ellipsoid normal),
/// `ê = (−sinλ, cosλ, 0)`, `n̂ = û × ê = (−sinφ cosλ, −sinφ sinλ, cosφ)`.
struct Topocentric {
    r_km: Vector3<f64>,
    east: Vector3<f64>,
    north: Vector3<f64>,
    up: Vector3<f64>,
}

/// Relative vector of the satellite in the station's horizon frame at one instant.
struct Relative {
    ecef: State,
    rho_km: Vector3<f64>,
    east_km: f64,
    north_km: f64,
    up_km: f64,
}

impl Relative {
    fn elevation_deg(&self) -> f64 {
        self.up_km
            .atan2(self.east_km.hypot(self.north_km))
            .to_degrees()
    }

    fn azimuth_deg(&self) -> f64 {
        let az = self
            .east_km
            .atan2(self.north_km)
            .to_degrees()
            .rem_euclid(360.0);
        if az >= 360.0 {
            0.0
        } else {
            az
        }
    }
}

fn check_range(key: &'static str, value: f64, lo: f64, hi: f64, open_lo: bool) -> Result<()> {
    let ok = value.is_finite() && value <= hi && if open_lo { value > lo } else { value >= lo };
    if ok {
        Ok(())
    } else {
        let open = if open_lo { '(' } else { '[' };
        Err(Error::BadScenario {
            key,
            reason: format!("{value} is outside {open}{lo}, {hi}]"),
        })
    }
}

fn check_finite(key: &'static str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::BadScenario {
            key,
            reason: format!("{value} is not a finite number"),
        })
    }
}

impl Topocentric {
    fn new(station: &Station) -> Result<Self> {
        check_range("lat_deg", station.lat_deg, -90.0, 90.0, false)?;
        check_finite("lon_deg", station.lon_deg)?;
        check_finite("alt_m", station.alt_m)?;
        check_range(
            "min_elevation_deg",
            station.min_elevation_deg,
            -5.0,
            90.0,
            false,
        )?;
        let (lat, lon) = (station.lat_deg.to_radians(), station.lon_deg.to_radians());
        let r_km = geodetic_to_ecef(&Geodetic {
            lat_rad: lat,
            lon_rad: lon,
            alt_km: station.alt_m / 1000.0,
        });
        let (sp, cp) = lat.sin_cos();
        let (sl, cl) = lon.sin_cos();
        Ok(Self {
            r_km,
            east: Vector3::new(-sl, cl, 0.0),
            north: Vector3::new(-sp * cl, -sp * sl, cp),
            up: Vector3::new(cp * cl, cp * sl, sp),
        })
    }

    fn relative(&self, tle: &Tle, t: &Epoch) -> Result<Relative> {
        let ecef = teme_to_ecef(&tle.state_teme(t)?, t);
        let rho_km = ecef.r_km - self.r_km;
        Ok(Relative {
            ecef,
            rho_km,
            east_km: rho_km.dot(&self.east),
            north_km: rho_km.dot(&self.north),
            up_km: rho_km.dot(&self.up),
        })
    }

    fn look(&self, tle: &Tle, t: &Epoch, downlink_hz: f64) -> Result<LookAngles> {
        let rel = self.relative(tle, t)?;
        let range_km = rel.rho_km.norm();
        let range_rate_km_s = rel.rho_km.dot(&rel.ecef.v_km_s) / range_km;
        Ok(LookAngles {
            time: *t,
            azimuth_deg: rel.azimuth_deg(),
            elevation_deg: rel.elevation_deg(),
            range_km,
            range_rate_km_s,
            doppler_hz: -downlink_hz * range_rate_km_s / SPEED_OF_LIGHT_KM_S,
        })
    }
}

/// Topocentric look angles (azimuth from north through east, elevation above the WGS-84 geodetic horizon, no refraction), range rate from Earth-fixed velocities, Doppler shift −f·ṙ/c for downlink frequency f.
///
/// With `ρ = r_sat,ECEF − r_station` and its horizon components `(ρ_E, ρ_N, ρ_U)`:
/// `az = atan2(ρ_E, ρ_N)`, `el = atan2(ρ_U, √(ρ_E² + ρ_N²))`, `ṙ = ρ·v_sat,ECEF/|ρ|` (the station is
/// fixed in the Earth frame, and `v_ECEF` already contains `−ω⊕ × r`), `Δf = −f·ṙ/c` [Hz]
/// (first order, non-relativistic). `downlink_hz` must be finite and ≥ 0 (0 gives no Doppler).
pub fn look_angles(
    tle: &Tle,
    station: &Station,
    t: &Epoch,
    downlink_hz: f64,
) -> Result<LookAngles> {
    check_downlink(downlink_hz)?;
    Topocentric::new(station)?.look(tle, t, downlink_hz)
}

fn check_downlink(downlink_hz: f64) -> Result<()> {
    if downlink_hz.is_finite() && downlink_hz >= 0.0 {
        Ok(())
    } else {
        Err(Error::BadScenario {
            key: "downlink_hz",
            reason: format!("{downlink_hz} is not a finite frequency ≥ 0"),
        })
    }
}

/// `t` rounded to the nearest millisecond, RFC 3339.
fn utc_ms(t: &Epoch) -> String {
    use chrono::DurationRound;
    let rounded = t
        .duration_round(chrono::TimeDelta::milliseconds(1))
        .unwrap_or(*t);
    format_utc(&rounded)
}

/// Crossing of `level` by `f` in `[a, b]`, bisected until the bracket is narrower than
/// [`EVENT_TOLERANCE_S`]; `rising`: `f(a) ≤ level < f(b)`, otherwise `f(a) > level ≥ f(b)`.
fn bisect(
    f: &mut impl FnMut(f64) -> Result<f64>,
    level: f64,
    mut a: f64,
    mut b: f64,
    rising: bool,
) -> Result<f64> {
    while b - a > EVENT_TOLERANCE_S {
        let m = 0.5 * (a + b);
        if (f(m)? > level) == rising {
            b = m;
        } else {
            a = m;
        }
    }
    Ok(0.5 * (a + b))
}

/// Maximum of a unimodal `f` on `[a, b]` by golden-section search (Kiefer 1953) down to a bracket
/// of [`EVENT_TOLERANCE_S`]; returns `(t, f(t))` at the bracket midpoint.
fn golden_max(
    f: &mut impl FnMut(f64) -> Result<f64>,
    mut a: f64,
    mut b: f64,
) -> Result<(f64, f64)> {
    const INV_PHI: f64 = 0.618_033_988_749_894_9;
    let mut c = b - INV_PHI * (b - a);
    let mut d = a + INV_PHI * (b - a);
    let (mut fc, mut fd) = (f(c)?, f(d)?);
    while b - a > EVENT_TOLERANCE_S {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - INV_PHI * (b - a);
            fc = f(c)?;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + INV_PHI * (b - a);
            fd = f(d)?;
        }
    }
    let t = 0.5 * (a + b);
    Ok((t, f(t)?))
}

/// Passes in [from, from + hours]: elevation sampled every 10 s, local maxima between samples refined so that grazing passes are not missed, AOS/LOS refined by bisection to 1 ms, TCA = time of maximum elevation by golden-section search.
///
/// Method: `g(t) = el(t) − el_min` is sampled at `t_k = from + k·10 s` (and at the window end).
/// A sign change of `g` between two samples is an AOS (−→+) or LOS (+→−), bisected to
/// [`EVENT_TOLERANCE_S`]. At every sample that is a discrete local maximum of `el` while
/// `g ≤ 0`, the maximum over the two neighbouring intervals is located by golden section; if it
/// is above the mask, the pass that fits between the samples gets its AOS and LOS by bisection on
/// either side. TCA is the golden-section maximum around the highest sample of the pass (or over
/// the whole pass when no sample lies inside). Horizon crossings: the 0° crossings bracketing
/// TCA (the mask crossings themselves when `el_min = 0`), `None` when outside the window or when
/// the pass never reaches 0°.
///
/// `hours` ∈ (0, 240]; station latitude ∈ [−90, 90]°, mask ∈ [−5, 90]° (`Error::BadScenario`);
/// SGP4 failures are returned as `Error::Propagation`.
pub fn predict_passes(
    tle: &Tle,
    station: &Station,
    from: &Epoch,
    hours: f64,
) -> Result<Vec<PredictedPass>> {
    check_range("hours", hours, 0.0, MAX_WINDOW_HOURS, true)?;
    let topo = Topocentric::new(station)?;
    let mask = station.min_elevation_deg;
    let span_s = hours * 3600.0;
    let mut el =
        |s: f64| -> Result<f64> { Ok(topo.relative(tle, &add_seconds(from, s))?.elevation_deg()) };

    let n = ((span_s / SAMPLE_STEP_S) - 1e-9).ceil().max(1.0) as usize;
    let times: Vec<f64> = (0..=n)
        .map(|k| (k as f64 * SAMPLE_STEP_S).min(span_s))
        .collect();
    let samples: Vec<f64> = times.iter().map(|&s| el(s)).collect::<Result<_>>()?;

    // (time [s after `from`], rising)
    let mut events: Vec<(f64, bool)> = Vec::new();
    for k in 0..n {
        let (above_a, above_b) = (samples[k] > mask, samples[k + 1] > mask);
        if above_a != above_b {
            let t = bisect(&mut el, mask, times[k], times[k + 1], above_b)?;
            events.push((t, above_b));
        }
    }
    for k in 0..=n {
        let peak = samples[k] <= mask
            && (k == 0 || samples[k - 1] < samples[k])
            && (k == n || samples[k + 1] <= samples[k]);
        if !peak {
            continue;
        }
        let (lo, hi) = (times[k.saturating_sub(1)], times[(k + 1).min(n)]);
        let (t_max, el_max) = golden_max(&mut el, lo, hi)?;
        if el_max > mask {
            events.push((bisect(&mut el, mask, lo, t_max, true)?, true));
            events.push((bisect(&mut el, mask, t_max, hi, false)?, false));
        }
    }
    events.sort_by(|a, b| a.0.total_cmp(&b.0));

    // (AOS, LOS) in seconds after `from`; `None` = cut by the window.
    let mut spans: Vec<(Option<f64>, Option<f64>)> = Vec::new();
    let mut open: Option<Option<f64>> = (samples[0] > mask).then_some(None);
    for (t, rising) in events {
        match (rising, open) {
            (true, None) => open = Some(Some(t)),
            (false, Some(aos)) => {
                spans.push((aos, Some(t)));
                open = None;
            }
            _ => {}
        }
    }
    if let Some(aos) = open {
        spans.push((aos, None));
    }

    let mut passes = Vec::with_capacity(spans.len());
    for (aos, los) in spans {
        let (aos_s, los_s) = (aos.unwrap_or(0.0), los.unwrap_or(span_s));
        // Bracket TCA around the highest sample inside the pass.
        let inside = (0..=n).filter(|&k| times[k] > aos_s && times[k] < los_s);
        let best = inside.max_by(|&i, &j| samples[i].total_cmp(&samples[j]));
        let (lo, hi) = match best {
            Some(k) => (
                times[k.saturating_sub(1)].max(aos_s),
                times[(k + 1).min(n)].min(los_s),
            ),
            None => (aos_s, los_s),
        };
        let (tca_s, max_el) = golden_max(&mut el, lo, hi)?;

        let (horizon_aos, horizon_los) = if mask == 0.0 {
            (aos, los)
        } else if max_el < 0.0 {
            (None, None)
        } else {
            horizon_crossings(&mut el, &times, &samples, tca_s)?
        };

        let (t_aos, t_los) = (add_seconds(from, aos_s), add_seconds(from, los_s));
        let az_aos = topo.relative(tle, &t_aos)?.azimuth_deg();
        let az_los = topo.relative(tle, &t_los)?.azimuth_deg();
        let at = |s: f64| utc_ms(&add_seconds(from, s));
        passes.push(PredictedPass {
            aos_utc: utc_ms(&t_aos),
            tca_utc: at(tca_s),
            los_utc: utc_ms(&t_los),
            max_elevation_deg: max_el,
            aos_azimuth_deg: az_aos,
            los_azimuth_deg: az_los,
            duration_s: los_s - aos_s,
            aos_reference: "mask",
            min_elevation_deg: mask,
            horizon_aos_utc: horizon_aos.map(at),
            horizon_los_utc: horizon_los.map(at),
            partial: aos.is_none() || los.is_none(),
        });
    }
    Ok(passes)
}

/// The 0° crossings bracketing TCA (at `tca_s`): from the sample at or before TCA backwards to
/// the first below the horizon, and from the one at or after it forwards, each bisected to
/// [`EVENT_TOLERANCE_S`]; `None` where the window ends first.
fn horizon_crossings(
    el: &mut impl FnMut(f64) -> Result<f64>,
    times: &[f64],
    samples: &[f64],
    tca_s: f64,
) -> Result<(Option<f64>, Option<f64>)> {
    let n = samples.len() - 1;
    let mut k = ((tca_s / SAMPLE_STEP_S).floor() as usize).min(n);
    let mut b = tca_s;
    let mut before = None;
    loop {
        if samples[k] < 0.0 {
            before = Some(bisect(el, 0.0, times[k], b, true)?);
            break;
        }
        if k == 0 {
            break;
        }
        b = times[k];
        k -= 1;
    }
    let mut k = ((tca_s / SAMPLE_STEP_S).ceil() as usize).min(n);
    let mut a = tca_s;
    let mut after = None;
    loop {
        if samples[k] < 0.0 {
            after = Some(bisect(el, 0.0, a, times[k], false)?);
            break;
        }
        if k == n {
            break;
        }
        a = times[k];
        k += 1;
    }
    Ok((before, after))
}

/// Look angles every step_s from AOS to LOS of a pass.
///
/// Samples at `aos + k·step_s` for `k = 0, 1, …` while before `los`, then `los` itself, each from
/// [`look_angles`] (same equations; Doppler `−f·ṙ/c` for `downlink_hz`). Requires `step_s > 0`,
/// `los ≥ aos` and at most [`MAX_TRACK_POINTS`] points (`Error::BadScenario` otherwise).
pub fn pass_track(
    tle: &Tle,
    station: &Station,
    aos: &Epoch,
    los: &Epoch,
    step_s: f64,
    downlink_hz: f64,
) -> Result<Vec<LookAngles>> {
    check_downlink(downlink_hz)?;
    let topo = Topocentric::new(station)?;
    let duration_s = crate::time::seconds_between(aos, los);
    if duration_s < 0.0 {
        return Err(Error::BadScenario {
            key: "los",
            reason: format!("LOS is {:.3} s before AOS", -duration_s),
        });
    }
    if !(step_s.is_finite() && step_s > 0.0) {
        return Err(Error::BadScenario {
            key: "step_s",
            reason: format!("{step_s} is not a finite step > 0 s"),
        });
    }
    let steps = (duration_s / step_s + 1e-9).floor();
    if steps + 2.0 > MAX_TRACK_POINTS as f64 {
        return Err(Error::BadScenario {
            key: "step_s",
            reason: format!(
                "{step_s} s over {duration_s:.3} s gives more than {MAX_TRACK_POINTS} points"
            ),
        });
    }
    let steps = steps as usize;
    let mut out = Vec::with_capacity(steps + 2);
    for k in 0..=steps {
        out.push(topo.look(tle, &add_seconds(aos, k as f64 * step_s), downlink_hz)?);
    }
    if duration_s - steps as f64 * step_s > 1e-6 {
        out.push(topo.look(tle, los, downlink_hz)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::orbit::subsatellite_point;
    use crate::time::parse_utc;

    const ISS: &str = "ISS (ZARYA)\n1 25544U 98067A   18231.17878740  .00000187  00000-0  10196-4 0  9994\n2 25544  51.6447  64.7824 0005971  73.1467  36.4366 15.53848234128316\n";

    fn overhead() -> (Tle, Station, Epoch) {
        let tle = Tle::parse(ISS).unwrap();
        let t = parse_utc("2018-08-19T06:00:00Z").unwrap();
        let sub = subsatellite_point(&tle.state_teme(&t).unwrap(), &t);
        let station = Station {
            lat_deg: sub.lat_rad.to_degrees(),
            lon_deg: sub.lon_rad.to_degrees(),
            alt_m: 0.0,
            min_elevation_deg: 0.0,
        };
        (tle, station, t)
    }

    #[test]
    fn overhead_satellite_is_at_zenith_and_doppler_changes_sign() {
        let (tle, station, t) = overhead();
        let f = 437.8e6;
        let zenith = look_angles(&tle, &station, &t, f).unwrap();
        assert!(zenith.elevation_deg > 89.99, "{zenith:?}");
        let alt = tle.state_teme(&t).unwrap().r_km.norm() - 6378.137;
        assert!((zenith.range_km - alt).abs() < 25.0, "{zenith:?}");
        // Minimum range at the zenith: range rate ~0 there.
        assert!(zenith.range_rate_km_s.abs() < 0.05, "{zenith:?}");
        let before = look_angles(&tle, &station, &add_seconds(&t, -60.0), f).unwrap();
        let after = look_angles(&tle, &station, &add_seconds(&t, 60.0), f).unwrap();
        assert!(
            before.range_rate_km_s < -1.0 && before.doppler_hz > 0.0,
            "{before:?}"
        );
        assert!(
            after.range_rate_km_s > 1.0 && after.doppler_hz < 0.0,
            "{after:?}"
        );
        let expected = -f * before.range_rate_km_s / SPEED_OF_LIGHT_KM_S;
        assert!((before.doppler_hz - expected).abs() < 1e-6);
        // ~7 kHz per km/s at 437.8 MHz.
        assert!(
            before.doppler_hz > 1e3 && before.doppler_hz < 1.1e4,
            "{before:?}"
        );
        assert!(before.elevation_deg < 60.0 && after.elevation_deg < 60.0);
        // Azimuths before and after differ by ~180° (the track crosses the zenith).
        let d = (after.azimuth_deg - before.azimuth_deg).rem_euclid(360.0);
        assert!((d - 180.0).abs() < 5.0, "{before:?} {after:?}");
    }

    #[test]
    fn overhead_pass_is_found_with_its_track() {
        let (tle, station, t) = overhead();
        let from = add_seconds(&t, -1800.0);
        let passes = predict_passes(&tle, &station, &from, 1.0).unwrap();
        assert_eq!(passes.len(), 1, "{passes:?}");
        let p = &passes[0];
        assert!(p.max_elevation_deg > 89.9 && !p.partial, "{p:?}");
        let tca = parse_utc(&p.tca_utc).unwrap();
        assert!(crate::time::seconds_between(&t, &tca).abs() < 2.0, "{p:?}");
        assert_eq!(p.horizon_aos_utc.as_deref(), Some(p.aos_utc.as_str()));
        let aos = parse_utc(&p.aos_utc).unwrap();
        let los = parse_utc(&p.los_utc).unwrap();
        let track = pass_track(&tle, &station, &aos, &los, 30.0, 0.0).unwrap();
        assert_eq!(track.len(), (p.duration_s / 30.0).floor() as usize + 2);
        assert!(
            track[0].elevation_deg.abs() < 0.01 && track.last().unwrap().elevation_deg.abs() < 0.01
        );
        assert_eq!(track.last().unwrap().time, los);
        assert!(track.iter().all(|l| l.doppler_hz == 0.0));
        let json = serde_json::to_string(&track[0]).unwrap();
        assert!(
            json.contains(&format!("\"time_utc\":\"{}\"", p.aos_utc)),
            "{json}"
        );
    }

    #[test]
    fn passes_cut_by_the_window_are_partial_and_clipped() {
        let (tle, station, t) = overhead();
        let from = add_seconds(&t, -60.0);
        let passes = predict_passes(&tle, &station, &from, 0.5).unwrap();
        let p = &passes[0];
        assert!(p.partial && p.horizon_aos_utc.is_none(), "{p:?}");
        assert_eq!(parse_utc(&p.aos_utc).unwrap(), from);
        assert!(p.max_elevation_deg > 89.9 && p.duration_s > 60.0, "{p:?}");
        assert!(p.horizon_los_utc.is_some());
        let to_zenith = predict_passes(&tle, &station, &add_seconds(&t, -1800.0), 0.5).unwrap();
        let q = to_zenith.last().unwrap();
        assert!(
            q.partial && q.horizon_los_utc.is_none() && q.horizon_aos_utc.is_some(),
            "{q:?}"
        );
        assert_eq!(parse_utc(&q.los_utc).unwrap(), t);
        assert!(q.max_elevation_deg > 89.9, "{q:?}");
    }

    #[test]
    fn bad_inputs_are_refused_with_their_key() {
        let (tle, station, t) = overhead();
        let key = |r: Result<Vec<PredictedPass>>| match r {
            Err(Error::BadScenario { key, .. }) => key,
            other => panic!("{other:?}"),
        };
        assert_eq!(key(predict_passes(&tle, &station, &t, 0.0)), "hours");
        assert_eq!(key(predict_passes(&tle, &station, &t, 240.1)), "hours");
        assert_eq!(key(predict_passes(&tle, &station, &t, f64::NAN)), "hours");
        let bad_lat = Station {
            lat_deg: 90.5,
            ..station
        };
        assert_eq!(key(predict_passes(&tle, &bad_lat, &t, 1.0)), "lat_deg");
        let bad_mask = Station {
            min_elevation_deg: -6.0,
            ..station
        };
        assert_eq!(
            key(predict_passes(&tle, &bad_mask, &t, 1.0)),
            "min_elevation_deg"
        );
        assert!(matches!(
            pass_track(&tle, &station, &t, &add_seconds(&t, -1.0), 1.0, 0.0),
            Err(Error::BadScenario { key: "los", .. })
        ));
        assert!(matches!(
            pass_track(&tle, &station, &t, &t, 0.0, 0.0),
            Err(Error::BadScenario { key: "step_s", .. })
        ));
        assert!(matches!(
            look_angles(&tle, &station, &t, -1.0),
            Err(Error::BadScenario {
                key: "downlink_hz",
                ..
            })
        ));
    }
}
