//! Validation against independent implementations and published test data. The reference
//! files and the scripts that generate them are in `tests/data/` (see its README).
use estimator::geomag::Coefficients;
use estimator::orbit::{teme_to_ecef, State, Tle};
use estimator::time::{decimal_year, gmst_rad, parse_utc};
use nalgebra::Vector3;

fn data(name: &str) -> String {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn rows(text: &str) -> impl Iterator<Item = Vec<&str>> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .skip(1)
        .map(|l| l.split(',').collect())
}

/// IGRF-14 against `ppigrf` 2.1.0 (cross-checked with `pyigrf14`): 264 points over
/// 1900–2030, all latitudes, 0–1000 km, geodetic and geocentric input; every component ≤ 0.1 nT.
#[test]
fn val_igrf14_against_ppigrf() {
    let text = data("igrf14_ppigrf.csv");
    let (mut n, mut worst) = (0, 0.0_f64);
    for r in rows(&text) {
        let num = |i: usize| r[i].parse::<f64>().unwrap();
        let t = parse_utc(r[1]).unwrap();
        let c = Coefficients::at(decimal_year(&t)).unwrap();
        let f = match r[0] {
            "geodetic" => c
                .field_geodetic(num(2).to_radians(), num(3).to_radians(), num(4))
                .unwrap(),
            "geocentric" => c
                .field_geocentric(num(4), num(2).to_radians(), num(3).to_radians())
                .unwrap()
                .ned(),
            other => panic!("kind {other}"),
        };
        for (got, want) in [
            (f.north_nt, num(5)),
            (f.east_nt, num(6)),
            (f.down_nt, num(7)),
        ] {
            let d = (got - want).abs();
            worst = worst.max(d);
            assert!(d <= 0.1, "{r:?}: got {got}, want {want}");
        }
        n += 1;
    }
    assert!(n >= 200, "only {n} reference points");
    eprintln!("IGRF-14 vs ppigrf: {n} points, worst component difference {worst:.2e} nT");
}

type Vectors = Vec<(String, Vec<[f64; 7]>)>;

/// Blocks of `tsince x y z vx vy vz` per satellite from a `tcppver.out`-style file.
fn vectors(name: &str) -> Vectors {
    let mut out: Vectors = Vec::new();
    for line in data(name).lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() == 2 && f[1] == "xx" {
            out.push((f[0].to_string(), Vec::new()));
        } else if f.len() >= 7 {
            let mut v = [0.0; 7];
            for (x, s) in v.iter_mut().zip(&f[..7]) {
                *x = s.parse().unwrap();
            }
            out.last_mut().expect("header first").1.push(v);
        }
    }
    out
}

fn verification_tles() -> Vec<estimator::Result<Tle>> {
    let text = data("SGP4-VER.TLE");
    let lines: Vec<&str> = text
        .lines()
        .map(|l| l.trim_end_matches('\r'))
        .filter(|l| l.starts_with('1') || l.starts_with('2'))
        .collect();
    // Columns 70+ of Vallado's line 2 hold the start/stop/step of the test, not TLE data.
    lines
        .chunks(2)
        .map(|p| Tle::parse(&format!("{}\n{}", &p[0][..69], &p[1][..69])))
        .collect()
}

/// SGP4 in the crate's AFSPC compatibility mode against Vallado's AFSPC-mode results (opsmode
/// 'a' of the `sgp4` package's pure-Python port) at every time of the verification set.
#[test]
fn val_sgp4_afspc_mode_against_vallado_afspc() {
    let tles = verification_tles();
    let blocks = vectors("tcppver_afspc.out");
    assert_eq!(blocks.len(), tles.len());
    let (mut n, mut worst) = (0, 0.0_f64);
    for (tle, (sat, rows)) in tles.iter().zip(&blocks) {
        let Ok(tle) = tle else { continue };
        assert_eq!(tle.norad_id().to_string(), *sat, "block order");
        for v in rows {
            let s = tle
                .propagate_minutes(v[0])
                .unwrap_or_else(|e| panic!("{sat} at {} min: {e}", v[0]));
            let dr = (s.r_km - Vector3::new(v[1], v[2], v[3])).norm();
            let dv = (s.v_km_s - Vector3::new(v[4], v[5], v[6])).norm();
            worst = worst.max(dr);
            assert!(
                dr < 1e-5 && dv < 1e-8,
                "sat {sat} t={} min: |dr| {dr:e} km, |dv| {dv:e} km/s",
                v[0]
            );
            n += 1;
        }
    }
    assert!(n > 500, "{n}");
    eprintln!("SGP4 (AFSPC) vs Vallado AFSPC: {n} vectors, worst |dr| {worst:.2e} km");
}

/// The same against Vallado's published `tcppver.out` verbatim (improved mode 'i'). The modes
/// differ only on deep-space resonant orbits; vectors where the two reference files themselves
/// disagree are skipped and counted, everything else must match.
#[test]
fn val_sgp4_against_vallado_tcppver() {
    let tles = verification_tles();
    let published = vectors("tcppver.out");
    let afspc = vectors("tcppver_afspc.out");
    let (mut n, mut skipped) = (0, Vec::new());
    for ((tle, (sat, rows)), (_, arows)) in tles.iter().zip(&published).zip(&afspc) {
        let Ok(tle) = tle else { continue };
        for v in rows {
            let Some(a) = arows.iter().find(|a| a[0] == v[0]) else {
                continue;
            };
            if (Vector3::new(a[1], a[2], a[3]) - Vector3::new(v[1], v[2], v[3])).norm() > 1e-5 {
                skipped.push(sat.clone());
                continue;
            }
            let s = tle.propagate_minutes(v[0]).unwrap();
            let dr = (s.r_km - Vector3::new(v[1], v[2], v[3])).norm();
            assert!(dr < 1e-5, "sat {sat} t={} min: |dr| {dr:e} km", v[0]);
            n += 1;
        }
    }
    skipped.dedup();
    assert!(
        n > 500 && skipped.len() <= 1,
        "{n} compared, mode-dependent: {skipped:?}"
    );
    eprintln!("SGP4 vs tcppver.out: {n} vectors within 1e-5 km; opsmode-dependent satellites skipped: {skipped:?}");
}

/// TEME → Earth-fixed against skyfield's `TEME_to_ITRF` (polar motion off, UT1 = UTC) and
/// GMST against skyfield's `theta_GMST1982`: positions within 10 m.
#[test]
fn val_teme_to_ecef_against_skyfield() {
    let text = data("teme_itrf_skyfield.csv");
    let (mut n, mut worst_r, mut worst_v) = (0, 0.0_f64, 0.0_f64);
    for r in rows(&text) {
        let x = |i: usize| r[i].parse::<f64>().unwrap();
        let t = parse_utc(r[0]).unwrap();
        let dg = (gmst_rad(&t) - x(15)).abs();
        assert!(
            dg.min(std::f64::consts::TAU - dg) < 1e-9,
            "GMST at {}",
            r[0]
        );
        let teme = State {
            r_km: Vector3::new(x(3), x(4), x(5)),
            v_km_s: Vector3::new(x(6), x(7), x(8)),
        };
        let e = teme_to_ecef(&teme, &t);
        let dr = (e.r_km - Vector3::new(x(9), x(10), x(11))).norm();
        let dv = (e.v_km_s - Vector3::new(x(12), x(13), x(14))).norm();
        worst_r = worst_r.max(dr);
        worst_v = worst_v.max(dv);
        assert!(
            dr < 0.010 && dv < 1e-5,
            "{}: |dr| {dr} km |dv| {dv} km/s",
            r[0]
        );
        n += 1;
    }
    assert!(n >= 50);
    eprintln!(
        "TEME->ECEF vs skyfield: {n} cases, worst |dr| {worst_r:.2e} km, |dv| {worst_v:.2e} km/s"
    );
}

/// CelesTrak's own OMM example (ISS, 2020-07-12, in the JSON keywords of
/// https://celestrak.org/NORAD/documentation/gp-data-formats.php, as the `sgp4` crate's
/// documentation quotes it) read by `sgp4`, written as a TLE by `Tle::from_omm`: the TLE holds
/// every element at its layout's precision, and SGP4 from the TLE and from the OMM agree over a
/// day to within what the epoch's 1e-8 day rounding allows (≤ 5 m).
#[test]
fn val_omm_of_celestrak_becomes_the_same_orbit_as_a_tle() {
    let omm = r#"{"OBJECT_NAME": "ISS (ZARYA)", "OBJECT_ID": "1998-067A", "EPOCH": "2020-07-12T01:19:07.402656",
        "MEAN_MOTION": 15.49560532, "ECCENTRICITY": 0.0001771, "INCLINATION": 51.6435, "RA_OF_ASC_NODE": 225.4004,
        "ARG_OF_PERICENTER": 44.9625, "MEAN_ANOMALY": 5.1087, "EPHEMERIS_TYPE": 0, "CLASSIFICATION_TYPE": "U",
        "NORAD_CAT_ID": 25544, "ELEMENT_SET_NO": 999, "REV_AT_EPOCH": 23587, "BSTAR": 0.0049645,
        "MEAN_MOTION_DOT": 0.00289036, "MEAN_MOTION_DDOT": 0}"#;
    let elements: sgp4::Elements = serde_json::from_str(omm).unwrap();
    let tle = Tle::from_omm(&elements).unwrap();
    assert_eq!(&tle.line1[..18], "1 25544U 98067A   ", "{}", tle.line1);
    assert_eq!(&tle.line1[18..32], "20194.05494679", "{}", tle.line1);
    assert_eq!(&tle.line1[33..43], " .00289036", "{}", tle.line1);
    assert_eq!(&tle.line1[53..61], " 49645-2", "{}", tle.line1);
    assert_eq!(&tle.line1[64..68], " 999", "{}", tle.line1);
    assert_eq!(
        &tle.line2[..68],
        "2 25544  51.6435 225.4004 0001771  44.9625   5.1087 15.4956053223587",
        "{}",
        tle.line2
    );
    let direct = sgp4::Constants::from_elements_afspc_compatibility_mode(&elements).unwrap();
    let mut worst = 0.0_f64;
    for k in 0..=144 {
        let minutes = 10.0 * f64::from(k);
        let a = direct
            .propagate_afspc_compatibility_mode(sgp4::MinutesSinceEpoch(minutes))
            .unwrap();
        let b = tle.propagate_minutes(minutes).unwrap();
        worst = worst.max((Vector3::from(a.position) - b.r_km).norm());
    }
    assert!(worst < 5e-3, "TLE and OMM orbits differ by {worst} km");
}
