//! Validation against independent implementations and published test data. The reference
//! files and the scripts that generate them are in `tests/data/` (see its README).
use estimator::geomag::Coefficients;
use estimator::orbit::{teme_to_ecef, tle_checksum, State, Tle};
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
/// 1900–2030, all latitudes, 0–1000 km, geodetic and geocentric input; every component ≤ 1e-3 nT
/// (measured worst 2.4e-4 nT, ppigrf's own rotation error on geodetic rows; the Fortran b² of
/// pyigrf14 would be 8e-3 nT, the ppigrf time convention up to 0.23 nT).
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
            assert!(
                d <= 1e-3,
                "{r:?}: got {got} nT, want {want} nT (|d| {d:e} > 1e-3)"
            );
        }
        n += 1;
    }
    assert_eq!(n, 264, "reference points");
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

/// Vallado's file has TLEs that the strict parser refuses although their elements are fine: 33333,
/// 33334 and 33335 (SGP4's error paths) carry wrong checksums, and 11801 leaves the ephemeris
/// type (column 63) blank. Neither is an element, so the checksum is recomputed and the blank
/// set to `0` for those (and only those: the test asserts which), and every TLE of the file is
/// used.
const REPAIRED: [(&str, &str); 4] = [
    ("11801", "ephemeris type"),
    ("33333", "checksum"),
    ("33334", "checksum"),
    ("33335", "checksum"),
];

/// The verification set's TLEs, in file order, with their catalogue numbers.
fn verification_tles() -> Vec<(String, estimator::Result<Tle>)> {
    let text = data("SGP4-VER.TLE");
    let lines: Vec<&str> = text
        .lines()
        .map(|l| l.trim_end_matches('\r'))
        .filter(|l| l.starts_with('1') || l.starts_with('2'))
        .collect();
    let mut repaired = Vec::new();
    // Columns 70+ of Vallado's line 2 hold the start/stop/step of the test, not TLE data.
    let tles: Vec<(String, estimator::Result<Tle>)> = lines
        .chunks(2)
        .map(|p| {
            let sat = p[0][2..7].trim().trim_start_matches('0').to_string();
            let mut fixed = [p[0][..69].to_string(), p[1][..69].to_string()];
            if &fixed[0][62..63] == " " {
                fixed[0].replace_range(62..63, "0");
                repaired.push((sat.clone(), "ephemeris type"));
            }
            for line in &mut fixed {
                let sum = (b'0' + tle_checksum(line)) as char;
                if !line.ends_with(sum) {
                    line.replace_range(68.., &sum.to_string());
                    repaired.push((sat.clone(), "checksum"));
                }
            }
            let tle = Tle::parse(&format!("{}\n{}", fixed[0], fixed[1]));
            (sat, tle)
        })
        .collect();
    // One entry per satellite and repair, in file order (a satellite's two lines are adjacent).
    repaired.dedup();
    let repaired: Vec<(&str, &str)> = repaired.iter().map(|r| (r.0.as_str(), r.1)).collect();
    assert_eq!(repaired, REPAIRED, "TLEs repaired before parsing");
    tles
}

/// 33334 has a mean motion of 1e-5 rev/day: SGP4's initialisation fails (Vallado's error
/// code 3), so its block in the AFSPC reference is empty and the t = 0 line of the published
/// `tcppver.out` is stale (a copy of 33333's last state). The crate must refuse it too.
fn refused_at_init(sat: &str, tle: &estimator::Result<Tle>) -> bool {
    let refused = match tle {
        Err(_) => true,
        Ok(t) => t.propagate_minutes(0.0).is_err(),
    };
    assert_eq!(
        refused,
        sat == "33334",
        "sat {sat}: refused at initialisation {refused}, {tle:?}"
    );
    refused
}

fn total(blocks: &Vectors) -> usize {
    blocks.iter().map(|b| b.1.len()).sum()
}

/// SGP4 in the crate's AFSPC compatibility mode against Vallado's AFSPC-mode results (opsmode
/// 'a' of the `sgp4` package's pure-Python port) at every time of the verification set: every
/// vector of the file is compared.
#[test]
fn val_sgp4_afspc_mode_against_vallado_afspc() {
    let tles = verification_tles();
    let blocks = vectors("tcppver_afspc.out");
    assert_eq!(blocks.len(), tles.len());
    let (mut n, mut worst_r, mut worst_v) = (0, 0.0_f64, 0.0_f64);
    for ((sat_tle, tle), (sat, rows)) in tles.iter().zip(&blocks) {
        assert_eq!(sat_tle, sat, "block order");
        if refused_at_init(sat, tle) {
            assert!(rows.is_empty(), "{sat}: the reference propagated it");
            continue;
        }
        let tle = tle.as_ref().unwrap();
        for v in rows {
            let s = tle
                .propagate_minutes(v[0])
                .unwrap_or_else(|e| panic!("{sat} at {} min: {e}", v[0]));
            let dr = (s.r_km - Vector3::new(v[1], v[2], v[3])).norm();
            let dv = (s.v_km_s - Vector3::new(v[4], v[5], v[6])).norm();
            worst_r = worst_r.max(dr);
            worst_v = worst_v.max(dv);
            assert!(
                dr < SGP4_DR_KM && dv < SGP4_DV_KM_S,
                "sat {sat} t={} min: |dr| {dr:e} km (bound {SGP4_DR_KM:e}), |dv| {dv:e} km/s \
                 (bound {SGP4_DV_KM_S:e}); got {:?} {:?}, want {:?}",
                v[0],
                s.r_km,
                s.v_km_s,
                &v[1..]
            );
            n += 1;
        }
    }
    assert_eq!(n, total(&blocks), "every vector compared");
    eprintln!(
        "SGP4 (AFSPC) vs Vallado AFSPC: {n} vectors, worst |dr| {worst_r:.2e} km, |dv| {worst_v:.2e} km/s"
    );
}

/// Agreement bounds of the crate's SGP4 with the two reference files, about 5× the measured
/// worst (2.1e-7 km, the second 20413 at 1.8e6 min; 8.5e-10 km/s, the files' 9-decimal print
/// rounding).
const SGP4_DR_KM: f64 = 1e-6;
const SGP4_DV_KM_S: f64 = 3e-9;

/// The published `tcppver.out` runs the improved mode ('i'); the crate runs AFSPC mode. They
/// differ on deep-space resonant orbits only. These are the satellites not compared with it,
/// with the reason; the test asserts the list is exact.
const SKIP_PUBLISHED: [(&str, &str); 1] = [(
    "23599",
    "24 h resonant: opsmode 'i' and 'a' differ by up to 1 km; compared with tcppver_afspc.out",
)];

/// The same against Vallado's published `tcppver.out` verbatim (improved mode 'i'): every
/// vector is compared except those of `SKIP_PUBLISHED`, and 33334's stale t = 0 line, which
/// `refused_at_init` checks instead.
#[test]
fn val_sgp4_against_vallado_tcppver() {
    let tles = verification_tles();
    let published = vectors("tcppver.out");
    let afspc = vectors("tcppver_afspc.out");
    assert_eq!(published.len(), tles.len());
    let (mut n, mut skipped, mut refused) = (0, Vec::new(), 0);
    let (mut worst_r, mut worst_v) = (0.0_f64, 0.0_f64);
    for (((sat_tle, tle), (sat, rows)), (_, arows)) in tles.iter().zip(&published).zip(&afspc) {
        assert_eq!(sat_tle, sat, "block order");
        if refused_at_init(sat, tle) {
            refused += rows.len();
            continue;
        }
        // The two reference files agree everywhere except on the skipped satellites.
        let modes_differ = rows.iter().any(|v| {
            arows.iter().find(|a| a[0] == v[0]).is_none_or(|a| {
                (Vector3::new(a[1], a[2], a[3]) - Vector3::new(v[1], v[2], v[3])).norm() > 1e-5
            })
        });
        let skip = SKIP_PUBLISHED.iter().any(|s| s.0 == sat);
        assert_eq!(
            modes_differ, skip,
            "sat {sat}: opsmodes differ {modes_differ}"
        );
        if skip {
            skipped.push((sat.clone(), rows.len()));
            continue;
        }
        let tle = tle.as_ref().unwrap();
        for v in rows {
            let s = tle.propagate_minutes(v[0]).unwrap();
            let dr = (s.r_km - Vector3::new(v[1], v[2], v[3])).norm();
            let dv = (s.v_km_s - Vector3::new(v[4], v[5], v[6])).norm();
            worst_r = worst_r.max(dr);
            worst_v = worst_v.max(dv);
            assert!(
                dr < SGP4_DR_KM && dv < SGP4_DV_KM_S,
                "sat {sat} t={} min: |dr| {dr:e} km (bound {SGP4_DR_KM:e}), |dv| {dv:e} km/s \
                 (bound {SGP4_DV_KM_S:e}); got {:?} {:?}, want {:?}",
                v[0],
                s.r_km,
                s.v_km_s,
                &v[1..]
            );
            n += 1;
        }
    }
    let skipped_n: usize = skipped.iter().map(|s| s.1).sum();
    assert_eq!(
        skipped.iter().map(|s| s.0.as_str()).collect::<Vec<_>>(),
        SKIP_PUBLISHED.iter().map(|s| s.0).collect::<Vec<_>>()
    );
    assert_eq!(refused, 1, "33334's stale line");
    assert_eq!(
        n + skipped_n + refused,
        total(&published),
        "every vector accounted for"
    );
    eprintln!(
        "SGP4 vs tcppver.out: {n} vectors, worst |dr| {worst_r:.2e} km, |dv| {worst_v:.2e} km/s; \
         skipped {skipped:?} ({SKIP_PUBLISHED:?}), 33334 refused as in the reference"
    );
}

/// TEME → Earth-fixed against skyfield's `TEME_to_ITRF` (polar motion off, UT1 = UTC) and
/// GMST against skyfield's `theta_GMST1982`: positions within 5e-9 km, velocities within 5e-12 km/s,
/// GMST within 1e-13 rad (measured worst 8.3e-10 km, 6.8e-13 km/s, 1.2e-14 rad; a constant Earth
/// rate instead of the GMST polynomial's would be 3.6e-7 km/s at GEO).
#[test]
fn val_teme_to_ecef_against_skyfield() {
    let text = data("teme_itrf_skyfield.csv");
    let (mut n, mut worst_r, mut worst_v, mut worst_g) = (0, 0.0_f64, 0.0_f64, 0.0_f64);
    for r in rows(&text) {
        let x = |i: usize| r[i].parse::<f64>().unwrap();
        let t = parse_utc(r[0]).unwrap();
        let dg = (gmst_rad(&t) - x(15)).abs();
        let dg = dg.min(std::f64::consts::TAU - dg);
        worst_g = worst_g.max(dg);
        assert!(
            dg < 1e-13,
            "GMST at {}: got {} rad, want {} rad",
            r[0],
            gmst_rad(&t),
            x(15)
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
            dr < 5e-9 && dv < 5e-12,
            "{}: |dr| {dr:e} km (bound 5e-9), |dv| {dv:e} km/s (bound 5e-12); got {:?} {:?}",
            r[0],
            e.r_km,
            e.v_km_s
        );
        n += 1;
    }
    assert_eq!(n, 61, "cases in the file");
    eprintln!(
        "TEME->ECEF vs skyfield: {n} cases, worst |dr| {worst_r:.2e} km, |dv| {worst_v:.2e} km/s, GMST {worst_g:.2e} rad"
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
