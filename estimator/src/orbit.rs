//! Two-line elements, SGP4 propagation to TEME, TEME → Earth-fixed, geodetic coordinates and the
//! orbital frame of `CONVENTIONS.md`.
use crate::error::{Error, Result};
use crate::time::{gmst_rad, Epoch};
use chrono::{Datelike, TimeZone, Timelike, Utc};
use nalgebra::{Matrix3, Vector3};

/// Earth gravitational parameter [km³/s²] of the dynamics (`CONVENTIONS.md`).
pub const MU_KM3_S2: f64 = 398_600.441_8;

/// A position and velocity in one frame [km, km/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    pub r_km: Vector3<f64>,
    pub v_km_s: Vector3<f64>,
}

/// WGS-84 geodetic coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat_rad: f64,
    pub lon_rad: f64,
    pub alt_km: f64,
}

/// A parsed, checksum-verified TLE with its SGP4 constants (AFSPC compatibility mode, so that
/// results match Vallado's reference code and the verification vectors).
#[derive(Debug, Clone)]
pub struct Tle {
    pub name: Option<String>,
    pub line1: String,
    pub line2: String,
    pub elements: sgp4::Elements,
    constants: sgp4::Constants,
}

#[derive(Clone, Copy)]
enum Kind {
    /// Exactly this character.
    Literal(u8),
    /// A decimal number, optionally signed, optionally with a leading `.`.
    Float,
    /// TLE "assumed decimal point" notation: `[±]ddddd[±]d`.
    Implied,
    /// Digits, possibly padded with spaces.
    Integer,
    /// A 5-character catalogue number, digits or Alpha-5 (a letter then 4 digits).
    Catalogue,
}

/// (line, first column, last column [1-based, inclusive], field, kind) of the standard TLE layout.
const FIELDS: &[(u8, usize, usize, &str, Kind)] = &[
    (1, 1, 1, "line number", Kind::Literal(b'1')),
    (1, 3, 7, "satellite number", Kind::Catalogue),
    (1, 19, 32, "epoch", Kind::Float),
    (1, 34, 43, "first derivative of mean motion", Kind::Float),
    (1, 45, 52, "second derivative of mean motion", Kind::Implied),
    (1, 54, 61, "BSTAR drag term", Kind::Implied),
    (1, 65, 68, "element set number", Kind::Integer),
    (2, 1, 1, "line number", Kind::Literal(b'2')),
    (2, 3, 7, "satellite number", Kind::Catalogue),
    (2, 9, 16, "inclination", Kind::Float),
    (
        2,
        18,
        25,
        "right ascension of the ascending node",
        Kind::Float,
    ),
    (2, 27, 33, "eccentricity", Kind::Integer),
    (2, 35, 42, "argument of perigee", Kind::Float),
    (2, 44, 51, "mean anomaly", Kind::Float),
    (2, 53, 63, "mean motion", Kind::Float),
    (2, 64, 68, "revolution number", Kind::Integer),
];

fn check_field(text: &str, kind: Kind) -> std::result::Result<(), String> {
    let t = text.trim();
    let ok = match kind {
        Kind::Literal(c) => text.as_bytes() == [c],
        Kind::Float => {
            let u = t.strip_prefix(['+', '-']).unwrap_or(t);
            !u.is_empty()
                && u.bytes().all(|b| b.is_ascii_digit() || b == b'.')
                && u.bytes().filter(|&b| b == b'.').count() <= 1
        }
        Kind::Implied => {
            let u = t.strip_prefix(['+', '-']).unwrap_or(t);
            let (mantissa, exponent) = u.split_at(u.len().saturating_sub(2));
            let mut e = exponent.bytes();
            !mantissa.is_empty()
                && mantissa.bytes().all(|b| b.is_ascii_digit())
                && matches!(e.next(), Some(b'+' | b'-'))
                && e.next().is_some_and(|b| b.is_ascii_digit())
        }
        Kind::Integer => t.is_empty() || t.bytes().all(|b| b.is_ascii_digit()),
        Kind::Catalogue => {
            let b = t.as_bytes();
            !b.is_empty()
                && (b.iter().all(u8::is_ascii_digit)
                    || (b.len() == 5
                        && b[0].is_ascii_uppercase()
                        && b[1..].iter().all(u8::is_ascii_digit)))
        }
    };
    if ok {
        Ok(())
    } else {
        Err(format!("`{text}` is not a valid value"))
    }
}

/// The TLE checksum: the sum of the digits of columns 1–68, minus signs counting 1, modulo 10.
pub fn tle_checksum(line: &str) -> u8 {
    let sum: u32 = line
        .bytes()
        .take(68)
        .map(|b| match b {
            b'0'..=b'9' => u32::from(b - b'0'),
            b'-' => 1,
            _ => 0,
        })
        .sum();
    (sum % 10) as u8
}

fn check_line(number: u8, line: &str) -> Result<()> {
    let bad = |first_col, last_col, field, reason: String| Error::BadTle {
        line: number,
        first_col,
        last_col,
        field,
        reason,
    };
    if !line.is_ascii() {
        return Err(bad(
            1,
            line.len(),
            "line",
            "contains non-ASCII characters".into(),
        ));
    }
    if line.len() != 69 {
        return Err(bad(
            1,
            line.len(),
            "line",
            format!("has {} characters, a TLE line has 69", line.len()),
        ));
    }
    for &(_, first, last, field, kind) in FIELDS.iter().filter(|f| f.0 == number) {
        check_field(&line[first - 1..last], kind)
            .map_err(|reason| bad(first, last, field, reason))?;
    }
    let expected = tle_checksum(line);
    let given = line.as_bytes()[68];
    if given != b'0' + expected {
        return Err(bad(
            69,
            69,
            "checksum",
            format!("is `{}`, the line sums to {expected}", given as char),
        ));
    }
    Ok(())
}

/// A number in the TLE's assumed-decimal exponential layout, `±ddddd±e` meaning
/// ±0.ddddd × 10^e (8 characters).
fn exponential(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return " 00000-0".into();
    }
    let mut e = v.abs().log10().floor() as i32 + 1;
    let mut digits = (v.abs() / 10f64.powi(e) * 1e5).round() as i64;
    if digits >= 100_000 {
        digits /= 10;
        e += 1;
    }
    format!(
        "{}{:05}{}{}",
        if v < 0.0 { '-' } else { ' ' },
        digits,
        if e < 0 { '-' } else { '+' },
        e.abs()
    )
}

/// SGP4 mean elements in the two-line layout, checksums included (CelesTrak, "Frequently Asked
/// Questions: Two-Line Element Set Format"; Vallado et al. 2006, AIAA 2006-6753, appendix).
/// What the layout cannot hold is refused: a catalogue number beyond 99 999, an element set
/// number beyond 9 999. Rounding is the layout's: angles to 1e-4°, the epoch to 1e-8 day.
pub fn tle_lines(e: &sgp4::Elements) -> Result<(String, String)> {
    let bad = |reason: String| Error::BadTleText { reason };
    if e.norad_id > 99_999 {
        return Err(bad(format!(
            "NORAD_CAT_ID {} does not fit the TLE's five digits",
            e.norad_id
        )));
    }
    if e.element_set_number > 9_999 {
        return Err(bad(format!(
            "ELEMENT_SET_NO {} does not fit the TLE's four digits",
            e.element_set_number
        )));
    }
    if !(0.0..1.0).contains(&e.eccentricity) {
        return Err(bad(format!(
            "ECCENTRICITY {} is not in [0, 1)",
            e.eccentricity
        )));
    }
    let class = match e.classification {
        sgp4::Classification::Unclassified => 'U',
        sgp4::Classification::Classified => 'C',
        sgp4::Classification::Secret => 'S',
    };
    // International designator `1998-067A` → `98067A`.
    let designator: String = e
        .international_designator
        .as_deref()
        .map(|d| {
            let d = d.replace('-', "");
            d.get(2..).unwrap_or("").to_string()
        })
        .unwrap_or_default();
    let t = e.datetime.and_utc();
    let day = f64::from(t.ordinal())
        + (f64::from(t.num_seconds_from_midnight()) + f64::from(t.nanosecond()) * 1e-9) / 86_400.0;
    let ndot = format!("{:.8}", e.mean_motion_dot.abs());
    let ndot = format!(
        "{}{}",
        if e.mean_motion_dot < 0.0 { '-' } else { ' ' },
        ndot.trim_start_matches('0')
    );
    let l1 = format!(
        "1 {:05}{} {:<8} {:02}{:012.8} {:>10} {} {} {} {:>4}",
        e.norad_id,
        class,
        designator,
        t.year() % 100,
        day,
        ndot,
        exponential(e.mean_motion_ddot),
        exponential(e.drag_term),
        e.ephemeris_type,
        e.element_set_number,
    );
    let ecc = format!("{:.7}", e.eccentricity);
    let l2 = format!(
        "2 {:05} {:>8.4} {:>8.4} {} {:>8.4} {:>8.4} {:>11.8}{:>5}",
        e.norad_id,
        e.inclination,
        e.right_ascension,
        &ecc[2..],
        e.argument_of_perigee,
        e.mean_anomaly,
        e.mean_motion,
        e.revolution_number % 100_000,
    );
    let with_sum = |l: String| {
        let sum = tle_checksum(&l);
        format!("{l}{sum}")
    };
    Ok((with_sum(l1), with_sum(l2)))
}

impl Tle {
    /// Parses a 2-line or 3-line (name first) TLE. Lines are checked field by field (layout,
    /// number formats, checksum) so that an error names the line, columns and field.
    pub fn parse(text: &str) -> Result<Self> {
        let lines: Vec<&str> = text
            .lines()
            .map(|l| l.trim_end())
            .filter(|l| !l.trim().is_empty())
            .collect();
        let (name, l1, l2) = match lines.as_slice() {
            [l1, l2] => (None, *l1, *l2),
            [name, l1, l2] => (
                Some(name.trim().trim_start_matches("0 ").to_string()),
                *l1,
                *l2,
            ),
            other => {
                return Err(Error::BadTleText {
                    reason: format!("expected 2 or 3 non-empty lines, found {}", other.len()),
                })
            }
        };
        Self::from_lines(name, l1, l2)
    }

    /// The TLE of an Orbit Mean-Elements Message (CCSDS 502.0-B-2, in CelesTrak's JSON keywords,
    /// as `sgp4` reads them): the same SGP4 mean elements written in the two-line layout
    /// ([`tle_lines`]), then parsed back so that every field check holds. What the layout cannot
    /// hold is refused (a catalogue number beyond 99 999, an element set number beyond 9 999):
    /// [`Tle::from_elements`] takes those.
    pub fn from_omm(e: &sgp4::Elements) -> Result<Self> {
        let (l1, l2) = tle_lines(e)?;
        Self::from_lines(e.object_name.clone(), &l1, &l2)
    }

    /// The orbit of SGP4 mean elements as they are, without the two-line layout: an OMM
    /// (CCSDS 502.0-B-3, `MEAN_ELEMENT_THEORY = SGP4`), whose values keep their full precision
    /// and whose catalogue number may have six digits or more. The SGP4 constants are built
    /// from the elements directly (`sgp4::Constants::from_elements_afspc_compatibility_mode`,
    /// Vallado et al. 2006, AIAA 2006-6753, the same initialisation a TLE gets). `line1` and
    /// `line2` are the elements in the TLE layout (rounded as [`tle_lines`] says) where they
    /// fit it, for display and export only; empty where they do not ([`Tle::has_lines`]).
    pub fn from_elements(elements: sgp4::Elements) -> Result<Self> {
        let bad = |reason: String| Error::BadTleText { reason };
        for (keyword, v) in [
            ("MEAN_MOTION", elements.mean_motion),
            ("ECCENTRICITY", elements.eccentricity),
            ("INCLINATION", elements.inclination),
            ("RA_OF_ASC_NODE", elements.right_ascension),
            ("ARG_OF_PERICENTER", elements.argument_of_perigee),
            ("MEAN_ANOMALY", elements.mean_anomaly),
            ("BSTAR", elements.drag_term),
            ("MEAN_MOTION_DOT", elements.mean_motion_dot),
            ("MEAN_MOTION_DDOT", elements.mean_motion_ddot),
        ] {
            if !v.is_finite() {
                return Err(bad(format!("{keyword} {v} is not a finite number")));
            }
        }
        if !(0.0..1.0).contains(&elements.eccentricity) {
            return Err(bad(format!(
                "ECCENTRICITY {} is not in [0, 1)",
                elements.eccentricity
            )));
        }
        if elements.mean_motion <= 0.0 {
            return Err(bad(format!(
                "MEAN_MOTION {} rev/day is not positive",
                elements.mean_motion
            )));
        }
        let constants = sgp4::Constants::from_elements_afspc_compatibility_mode(&elements)
            .map_err(|e| bad(format!("elements rejected by SGP4: {e}")))?;
        let (line1, line2) = tle_lines(&elements).unwrap_or_default();
        Ok(Self {
            name: elements.object_name.clone(),
            line1,
            line2,
            elements,
            constants,
        })
    }

    /// Whether `line1` and `line2` hold the element set (a [`Tle::from_elements`] whose values
    /// do not fit the two-line layout has none).
    pub fn has_lines(&self) -> bool {
        !self.line1.is_empty() && !self.line2.is_empty()
    }

    /// Parses every TLE of a text holding 2-line or 3-line sets back to back.
    pub fn parse_many(text: &str) -> Result<Vec<Self>> {
        let lines: Vec<&str> = text
            .lines()
            .map(|l| l.trim_end())
            .filter(|l| !l.trim().is_empty())
            .collect();
        let mut out = Vec::new();
        let mut i = 0;
        while i < lines.len() {
            let named = !lines[i].starts_with("1 ");
            let take = if named { 3 } else { 2 };
            if i + take > lines.len() {
                return Err(Error::BadTleText {
                    reason: format!("incomplete TLE at line {}", i + 1),
                });
            }
            let name = named.then(|| lines[i].trim().to_string());
            let off = usize::from(named);
            out.push(Self::from_lines(name, lines[i + off], lines[i + off + 1])?);
            i += take;
        }
        if out.is_empty() {
            return Err(Error::BadTleText {
                reason: "no TLE found".into(),
            });
        }
        Ok(out)
    }

    fn from_lines(name: Option<String>, line1: &str, line2: &str) -> Result<Self> {
        check_line(1, line1)?;
        check_line(2, line2)?;
        if line1[2..7] != line2[2..7] {
            return Err(Error::BadTle {
                line: 2,
                first_col: 3,
                last_col: 7,
                field: "satellite number",
                reason: format!(
                    "`{}` differs from line 1's `{}`",
                    &line2[2..7],
                    &line1[2..7]
                ),
            });
        }
        let elements = sgp4::Elements::from_tle(name.clone(), line1.as_bytes(), line2.as_bytes())
            .map_err(|e| Error::BadTleText {
            reason: e.to_string(),
        })?;
        let constants = sgp4::Constants::from_elements_afspc_compatibility_mode(&elements)
            .map_err(|e| Error::BadTleText {
                reason: format!("elements rejected by SGP4: {e}"),
            })?;
        Ok(Self {
            name,
            line1: line1.to_string(),
            line2: line2.to_string(),
            elements,
            constants,
        })
    }

    /// The element-set epoch.
    pub fn epoch(&self) -> Epoch {
        Utc.from_utc_datetime(&self.elements.datetime)
    }

    /// NORAD catalogue number.
    pub fn norad_id(&self) -> u64 {
        self.elements.norad_id
    }

    /// Minutes from the TLE epoch to `t`.
    pub fn minutes_since_epoch(&self, t: &Epoch) -> f64 {
        crate::time::seconds_between(&self.epoch(), t) / 60.0
    }

    /// SGP4/SDP4 state in TEME [km, km/s] `minutes` after the TLE epoch.
    pub fn propagate_minutes(&self, minutes: f64) -> Result<State> {
        let p = self
            .constants
            .propagate_afspc_compatibility_mode(sgp4::MinutesSinceEpoch(minutes))
            .map_err(|e| Error::Propagation {
                minutes_since_epoch: minutes,
                reason: e.to_string(),
            })?;
        Ok(State {
            r_km: Vector3::from(p.position),
            v_km_s: Vector3::from(p.velocity),
        })
    }

    /// SGP4 state in TEME [km, km/s] at `t`.
    pub fn state_teme(&self, t: &Epoch) -> Result<State> {
        self.propagate_minutes(self.minutes_since_epoch(t))
    }

    /// The text as a three-line TLE (name line first; the NORAD id when there is no name).
    pub fn to_three_line(&self) -> String {
        let name = self
            .name
            .clone()
            .unwrap_or_else(|| format!("{}", self.norad_id()));
        format!("{name}\n{}\n{}\n", self.line1, self.line2)
    }
}

/// Rotation TEME → Earth-fixed: `R3(θ_GMST)`, polar motion neglected (Vallado, eq. 3-90 without W).
pub fn teme_to_ecef_matrix(t: &Epoch) -> Matrix3<f64> {
    let (s, c) = gmst_rad(t).sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// TEME state → Earth-fixed state: `r_E = R3(θ)·r_T`, `v_E = R3(θ)·v_T − θ̇ ẑ × r_E`, with θ̇
/// the rate of the GMST polynomial ([`crate::time::gmst_rate_rad_s`]).
pub fn teme_to_ecef(state: &State, t: &Epoch) -> State {
    let m = teme_to_ecef_matrix(t);
    let r = m * state.r_km;
    let w = Vector3::new(0.0, 0.0, crate::time::gmst_rate_rad_s(t));
    State {
        r_km: r,
        v_km_s: m * state.v_km_s - w.cross(&r),
    }
}

/// Earth-fixed position → WGS-84 geodetic (Bowring's iteration; converges to < 1 mm in 3 steps).
pub fn ecef_to_geodetic(r_km: &Vector3<f64>) -> Geodetic {
    use crate::geomag::{WGS84_A_KM as A, WGS84_F as F};
    let e2 = F * (2.0 - F);
    let p = r_km.x.hypot(r_km.y);
    let lon = r_km.y.atan2(r_km.x);
    let mut lat = r_km.z.atan2(p * (1.0 - e2));
    let mut alt = 0.0;
    for _ in 0..6 {
        let (s, c) = lat.sin_cos();
        let n = A / (1.0 - e2 * s * s).sqrt();
        alt = if c.abs() > 1e-10 {
            p / c - n
        } else {
            r_km.z.abs() / s.abs() - n * (1.0 - e2)
        };
        lat = r_km.z.atan2(p * (1.0 - e2 * n / (n + alt)));
    }
    Geodetic {
        lat_rad: lat,
        lon_rad: lon,
        alt_km: alt,
    }
}

/// WGS-84 geodetic → Earth-fixed position [km] (Vallado, eq. 3-14).
pub fn geodetic_to_ecef(g: &Geodetic) -> Vector3<f64> {
    use crate::geomag::{WGS84_A_KM as A, WGS84_F as F};
    let e2 = F * (2.0 - F);
    let (sl, cl) = g.lat_rad.sin_cos();
    let (so, co) = g.lon_rad.sin_cos();
    let n = A / (1.0 - e2 * sl * sl).sqrt();
    Vector3::new(
        (n + g.alt_km) * cl * co,
        (n + g.alt_km) * cl * so,
        (n * (1.0 - e2) + g.alt_km) * sl,
    )
}

/// Sub-satellite point of a TEME state at `t`.
pub fn subsatellite_point(state_teme: &State, t: &Epoch) -> Geodetic {
    ecef_to_geodetic(&(teme_to_ecef_matrix(t) * state_teme.r_km))
}

/// Orbital frame of `CONVENTIONS.md` as the matrix whose rows are `e1, e2, e3` in inertial axes,
/// so that `v_O = C·v_I`: `e3 = r/|r|`, `e2 = r×v/|r×v|`, `e1 = e2×e3`.
pub fn orbital_frame(state_inertial: &State) -> Matrix3<f64> {
    let e3 = state_inertial.r_km.normalize();
    let e2 = state_inertial
        .r_km
        .cross(&state_inertial.v_km_s)
        .normalize();
    let e1 = e2.cross(&e3);
    Matrix3::from_rows(&[e1.transpose(), e2.transpose(), e3.transpose()])
}

/// Orbital angular rate `|r×v|/|r|²` [rad/s]; `w_orb = [0, this, 0]` in orbital axes.
pub fn orbital_rate_rad_s(state_inertial: &State) -> f64 {
    state_inertial.r_km.cross(&state_inertial.v_km_s).norm() / state_inertial.r_km.norm_squared()
}

#[cfg(test)]
mod tests {
    use super::*;
    const ISS: &str = "ISS (ZARYA)\n1 25544U 98067A   18231.17878740  .00000187  00000-0  10196-4 0  9994\n2 25544  51.6447  64.7824 0005971  73.1467  36.4366 15.53848234128316\n";

    #[test]
    fn parses_signed_and_named_tles() {
        let t = Tle::parse(ISS).unwrap();
        assert_eq!(t.norad_id(), 25544);
        assert_eq!(t.name.as_deref(), Some("ISS (ZARYA)"));
        let s = Tle::parse("1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869").unwrap();
        let r = s.state_teme(&s.epoch()).unwrap().r_km.norm();
        assert!((6700.0..6800.0).contains(&r), "{r}");
    }

    #[test]
    fn errors_name_the_field() {
        let bad_sum = ISS.replace("0  9994", "0  9995");
        match Tle::parse(&bad_sum) {
            Err(Error::BadTle {
                line: 1,
                field: "checksum",
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        let bad_incl = ISS.replace(" 51.6447", " 51.6x47");
        match Tle::parse(&bad_incl) {
            Err(Error::BadTle {
                line: 2,
                first_col: 9,
                field: "inclination",
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        assert!(matches!(Tle::parse("1 2"), Err(Error::BadTleText { .. })));
        assert_eq!(Tle::parse_many(&format!("{ISS}{ISS}")).unwrap().len(), 2);
    }

    /// OMM elements propagate as they are: the ISS's elements give the TLE's states to the
    /// metre, and the same elements under a six-digit catalogue number (no TLE can hold it)
    /// give the same states, with no two-line layout.
    #[test]
    fn elements_propagate_without_the_two_line_layout() {
        let t = Tle::parse(ISS).unwrap();
        let from = Tle::from_elements(t.elements.clone()).unwrap();
        assert!(from.has_lines());
        assert_eq!(
            (from.line1.as_str(), from.line2.as_str()),
            (t.line1.as_str(), t.line2.as_str())
        );
        let mut big = t.elements.clone();
        big.norad_id = 123_456;
        let big = Tle::from_elements(big).unwrap();
        assert!(!big.has_lines());
        assert_eq!(big.norad_id(), 123_456);
        for minutes in [0.0, 90.0, 1440.0] {
            let (a, b) = (
                t.propagate_minutes(minutes).unwrap(),
                big.propagate_minutes(minutes).unwrap(),
            );
            assert!((a.r_km - b.r_km).norm() < 1e-6, "{minutes}: {a:?} {b:?}");
        }
        let six = Tle::from_omm(&big.elements).expect_err("six digits do not fit a TLE");
        assert!(
            six.to_string().contains("NORAD_CAT_ID 123456 does not fit"),
            "{six}"
        );
        let mut bad = t.elements.clone();
        bad.eccentricity = 1.2;
        let error = Tle::from_elements(bad).expect_err("e = 1.2").to_string();
        assert!(
            error.contains("ECCENTRICITY 1.2 is not in [0, 1)"),
            "{error}"
        );
        let mut bad = t.elements.clone();
        bad.mean_motion = f64::NAN;
        let error = Tle::from_elements(bad).expect_err("NaN").to_string();
        assert!(
            error.contains("MEAN_MOTION NaN is not a finite number"),
            "{error}"
        );
    }

    #[test]
    fn geodetic_round_trip_and_orbital_frame_is_rotation() {
        let g = Geodetic {
            lat_rad: 0.9,
            lon_rad: -2.0,
            alt_km: 412.0,
        };
        let back = ecef_to_geodetic(&geodetic_to_ecef(&g));
        assert!((back.lat_rad - g.lat_rad).abs() < 1e-12 && (back.alt_km - g.alt_km).abs() < 1e-9);
        let t = Tle::parse(ISS).unwrap();
        let s = t.state_teme(&t.epoch()).unwrap();
        let c = orbital_frame(&s);
        assert!(
            (c * c.transpose() - Matrix3::identity()).norm() < 1e-12
                && (c.determinant() - 1.0).abs() < 1e-12
        );
        assert!(((c * s.r_km).z - s.r_km.norm()).abs() < 1e-9);
        assert!(
            (orbital_rate_rad_s(&s) - 2.0 * std::f64::consts::PI * 15.538 / 86_400.0).abs() < 2e-5
        );
    }
}
