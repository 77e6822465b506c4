//! UTC epochs, Julian dates and Greenwich mean sidereal time.
//!
//! Leap seconds and UT1−UTC are neglected, as `CONVENTIONS.md` prescribes: UTC stands in for UT1.
use crate::error::{Error, Result};
use chrono::{DateTime, Datelike, NaiveDate, SecondsFormat, TimeZone, Utc};
use std::f64::consts::TAU;

/// An absolute UTC instant.
pub type Epoch = DateTime<Utc>;

/// Julian date of the Unix epoch 1970-01-01T00:00:00Z.
const JD_UNIX_EPOCH: f64 = 2_440_587.5;
/// Julian date of J2000.0 (2000-01-01T12:00:00).
pub const JD_J2000: f64 = 2_451_545.0;

/// Parses an RFC 3339 timestamp (`2019-08-06T10:00:00.000Z`, any offset accepted and converted to UTC).
pub fn parse_utc(input: &str) -> Result<Epoch> {
    DateTime::parse_from_rfc3339(input.trim())
        .map(|t| t.with_timezone(&Utc))
        .map_err(|e| Error::BadTime {
            input: input.to_string(),
            reason: e.to_string(),
        })
}

/// Formats as RFC 3339 with milliseconds and a `Z`, the form files and the API use.
pub fn format_utc(t: &Epoch) -> String {
    t.to_rfc3339_opts(SecondsFormat::Millis, true)
}

/// `t0 + dt_s` with nanosecond resolution.
pub fn add_seconds(t0: &Epoch, dt_s: f64) -> Epoch {
    *t0 + chrono::Duration::nanoseconds((dt_s * 1e9).round() as i64)
}

/// Seconds from `t0` to `t` (positive when `t` is later).
pub fn seconds_between(t0: &Epoch, t: &Epoch) -> f64 {
    let d = *t - *t0;
    d.num_seconds() as f64 + f64::from(d.subsec_nanos()) * 1e-9
}

/// Julian date split into a whole part (ending in .5, midnight) and the day fraction, so that
/// sidereal time keeps sub-microsecond resolution. JD = 2440587.5 + Unix seconds / 86400.
pub fn julian_date(t: &Epoch) -> (f64, f64) {
    let secs = t.timestamp();
    let days = secs.div_euclid(86_400);
    let sec_of_day = secs.rem_euclid(86_400) as f64 + f64::from(t.timestamp_subsec_nanos()) * 1e-9;
    (JD_UNIX_EPOCH + days as f64, sec_of_day / 86_400.0)
}

/// Greenwich mean sidereal time [rad, 0..2π), IAU-82 (Vallado, *Fundamentals of Astrodynamics*,
/// eq. 3-45, routine `gstime`):
/// `θ = 67310.54841 s + (876600 h + 8640184.812866 s)·T + 0.093104 s·T² − 6.2e-6 s·T³`,
/// `T` in Julian centuries of UT1 from J2000 (UTC used for UT1).
pub fn gmst_rad(t: &Epoch) -> f64 {
    let (jd_whole, jd_frac) = julian_date(t);
    gmst_from_jd(jd_whole, jd_frac)
}

/// [`gmst_rad`] from a split Julian date (UT1). The `876600 h·T` term is a whole number of
/// turns per day, so it is taken as the day fraction (as skyfield's `theta_GMST1982` does): the
/// angle keeps ~1e-12 rad where the seconds of the full polynomial would lose ~5e-11.
pub fn gmst_from_jd(jd_whole: f64, jd_frac: f64) -> f64 {
    let days = jd_whole - JD_J2000;
    let t = (days + jd_frac) / 36_525.0;
    let g = 67_310.548_41 + t * (8_640_184.812866 + t * (0.093104 - 6.2e-6 * t));
    (days.rem_euclid(1.0) + jd_frac + g / 86_400.0).rem_euclid(1.0) * TAU
}

/// The rate of [`gmst_rad`] [rad/s], the time derivative of its polynomial
/// (≈ 7.29211585e-5 rad/s, not the constant 7.292115e-5: at GEO the difference is 3.6e-7 km/s
/// in an Earth-fixed velocity).
pub fn gmst_rate_rad_s(t: &Epoch) -> f64 {
    let (jd_whole, jd_frac) = julian_date(t);
    let t = ((jd_whole - JD_J2000) + jd_frac) / 36_525.0;
    let dg_dt = 8_640_184.812866 + 2.0 * 0.093104 * t - 3.0 * 6.2e-6 * t * t;
    TAU / 86_400.0 * (1.0 + dg_dt / (86_400.0 * 36_525.0))
}

/// Decimal year `Y + (t − Jan 1 of Y) / (length of Y)`, the time argument of IGRF.
pub fn decimal_year(t: &Epoch) -> f64 {
    let year = t.year();
    let start = year_start(year);
    let length = seconds_between(&start, &year_start(year + 1));
    f64::from(year) + seconds_between(&start, t) / length
}

fn year_start(year: i32) -> Epoch {
    let date = NaiveDate::from_ymd_opt(year, 1, 1).expect("January 1 exists");
    Utc.from_utc_datetime(&date.and_hms_opt(0, 0, 0).expect("midnight exists"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn val_gmst_vallado_example_3_5() {
        // Vallado (4th ed.) Example 3-5: 1992-08-20 12:14:00 UT1 → GMST = 152.578787886°.
        let t = parse_utc("1992-08-20T12:14:00Z").unwrap();
        let deg = gmst_rad(&t).to_degrees();
        assert!((deg - 152.578_787_886).abs() < 1e-6, "{deg}");
    }

    #[test]
    fn julian_date_of_j2000() {
        let (w, f) = julian_date(&parse_utc("2000-01-01T12:00:00Z").unwrap());
        assert_eq!(w + f, JD_J2000);
    }

    #[test]
    fn decimal_year_mid_and_rejects_garbage() {
        let t = parse_utc("2021-07-02T12:00:00Z").unwrap();
        assert!((decimal_year(&t) - (2021.0 + 182.5 / 365.0)).abs() < 1e-12);
        assert!(matches!(
            parse_utc("2021-13-02T12:00:00Z"),
            Err(Error::BadTime { .. })
        ));
        assert_eq!(
            format_utc(&add_seconds(&t, 1.5)),
            "2021-07-02T12:00:01.500Z"
        );
    }
}
