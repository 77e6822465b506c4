//! The `magops` command line, run as a real process.
use std::process::Command;

fn magops(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_magops"))
        .args(args)
        .output()
        .expect("run magops");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The example tumble scenario, `duration_s` long, written to `s.json` in `dir`: its path and
/// the document.
fn scenario(dir: &std::path::Path, duration_s: u32) -> (std::path::PathBuf, serde_json::Value) {
    let path = dir.join("s.json");
    let mut s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../examples/tumble.json"
        ))
        .unwrap(),
    )
    .unwrap();
    s["duration_s"] = duration_s.into();
    std::fs::write(&path, s.to_string()).unwrap();
    (path, s)
}

/// `magops simulate SCENARIO --out STEM`.
fn simulate(scenario: &std::path::Path, stem: &std::path::Path) -> (bool, String, String) {
    magops(&[
        "simulate",
        scenario.to_str().unwrap(),
        "--out",
        stem.to_str().unwrap(),
    ])
}

fn reference_rows(kind: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../estimator/tests/data/igrf14_ppigrf.csv"
    ))
    .unwrap();
    text.lines()
        .filter(|l| l.starts_with(kind))
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

/// `magops field` against ppigrf rows (geodetic and geocentric input).
#[test]
fn val_field_command_matches_ppigrf() {
    for kind in ["geodetic", "geocentric"] {
        for r in reference_rows(kind).iter().step_by(20) {
            let (ok, out, err) = if kind == "geodetic" {
                magops(&[
                    "field", "--time", &r[1], "--lat", &r[2], "--lon", &r[3], "--alt-km", &r[4],
                ])
            } else {
                magops(&[
                    "field",
                    "--time",
                    &r[1],
                    "--geocentric",
                    "--colat-deg",
                    &r[2],
                    "--lon",
                    &r[3],
                    "--radius-km",
                    &r[4],
                ])
            };
            assert!(ok, "{err}");
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            for (key, col) in [("north_nT", 5), ("east_nT", 6), ("down_nT", 7)] {
                let want: f64 = r[col].parse().unwrap();
                let got = v[key].as_f64().unwrap();
                assert!(
                    (got - want).abs() <= 1e-3,
                    "{kind} {r:?}: {key} got {got} nT, want {want} nT (bound 1e-3)"
                );
            }
        }
    }
}

#[test]
fn field_command_refuses_bad_input_in_one_line() {
    for args in [
        &[
            "field",
            "--time",
            "2031-01-01T00:00:00Z",
            "--lat",
            "10",
            "--lon",
            "20",
            "--alt-km",
            "400",
        ][..],
        &[
            "field",
            "--time",
            "yesterday",
            "--lat",
            "10",
            "--lon",
            "20",
            "--alt-km",
            "400",
        ],
        &[
            "field",
            "--time",
            "2020-01-01T00:00:00Z",
            "--lat",
            "95",
            "--lon",
            "20",
            "--alt-km",
            "400",
        ],
        &[
            "field",
            "--time",
            "2020-01-01T00:00:00Z",
            "--geocentric",
            "--colat-deg",
            "10",
            "--lon",
            "20",
        ],
    ] {
        let (ok, out, err) = magops(args);
        assert!(!ok && out.is_empty(), "{args:?}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("error: "), "{err}");
    }
    let (ok, out, _) = magops(&["field", "--help"]);
    assert!(ok && out.contains("--alt-km"));
}

#[test]
fn simulate_writes_the_three_files() {
    let dir = tempfile::tempdir().unwrap();
    let (scenario, mut s) = scenario(dir.path(), 60);
    let stem = dir.path().join("pass");
    let (ok, _, err) = simulate(&scenario, &stem);
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(dir.path().join("pass.csv")).unwrap();
    let t = estimator::telemetry::Telemetry::parse_csv(&csv).unwrap();
    assert_eq!(t.samples.len(), 61);
    let tle = std::fs::read_to_string(dir.path().join("pass.tle")).unwrap();
    assert_eq!(tle.lines().count(), 3);
    estimator::orbit::Tle::parse(&tle).unwrap();
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("pass.truth.json")).unwrap())
            .unwrap();
    assert_eq!(truth["config"], s);
    assert_eq!(truth["truth"].as_array().unwrap().len(), 61);
    assert_eq!(truth["truth"][0]["q"].as_array().unwrap().len(), 4);

    s["sample_s"] = (-1).into();
    std::fs::write(&scenario, s.to_string()).unwrap();
    let (ok, _, err) = simulate(&scenario, &stem);
    assert!(
        !ok && err.contains("sample_s") && err.trim().lines().count() == 1,
        "{err}"
    );
}

#[test]
fn reconstruct_writes_the_result_document() {
    let dir = tempfile::tempdir().unwrap();
    let (scenario, s) = scenario(dir.path(), 900);
    let stem = dir.path().join("pass");
    assert!(simulate(&scenario, &stem).0);
    let sat = dir.path().join("sat.json");
    std::fs::write(&sat, r#"{"name": "SIRIUSSAT-1", "norad_id": 43595, "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1}"#).unwrap();
    let out = dir.path().join("r.json");
    let (ok, _, err) = magops(&[
        "reconstruct",
        "--tle",
        &format!("{}.tle", stem.display()),
        "--telemetry",
        &format!("{}.csv", stem.display()),
        "--satellite",
        sat.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(r["samples"], 901);
    for key in ["mag_bias_nT", "mag_bias_sigma_nT", "residual_rms_nT"] {
        assert!(
            r["calibration"][key].is_array() || r["calibration"][key].is_number(),
            "calibration.{key}"
        );
    }
    for key in [
        "converged",
        "termination",
        "iterations",
        "mag_bias_nT",
        "mag_bias_sigma_nT",
        "initial_q",
        "initial_omega_rel_dps",
        "attitude_sigma_deg",
        "residual_rms_nT",
    ] {
        assert!(!r["batch"][key].is_null(), "batch.{key}");
    }
    assert_eq!(r["gyro_bias_dps"].as_array().unwrap().len(), 3);
    assert_eq!(r["gyro_bias_sigma_dps"].as_array().unwrap().len(), 3);
    assert_eq!(r["ekf"]["final_mag_bias_nT"].as_array().unwrap().len(), 3);
    assert_eq!(
        r["ekf"]["final_mag_bias_sigma_nT"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    for key in [
        "time_utc",
        "batch_q",
        "batch_omega_abs_dps",
        "ekf_q",
        "ekf_mag_bias_nT",
        "smoother_q",
    ] {
        assert_eq!(
            r["series"][key].as_array().unwrap().len(),
            901,
            "series.{key}"
        );
    }
    let q0: Vec<f64> = r["batch"]["initial_q"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let truth = s["q0"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect::<Vec<_>>();
    let n = truth.iter().map(|x| x * x).sum::<f64>().sqrt();
    let dot: f64 = q0.iter().zip(&truth).map(|(a, b)| a * b / n).sum();
    assert!(
        2.0 * dot.abs().min(1.0).acos().to_degrees() < 0.5,
        "initial attitude off by more than 0.5°"
    );

    // Bad input: one line naming the file and the row.
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n2019-10-24T18:30:00Z,1,2,oops\n",
    )
    .unwrap();
    let (ok, _, err) = magops(&[
        "reconstruct",
        "--tle",
        &format!("{}.tle", stem.display()),
        "--telemetry",
        bad.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("row 2") && err.contains("mag_z_nT") && err.trim().lines().count() == 1,
        "{err}"
    );
}

/// `magops passes` against skyfield's refined AOS/LOS (estimator/tests/data/passes_skyfield.json).
#[test]
fn val_passes_command_matches_skyfield() {
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../estimator/tests/data/passes_skyfield.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let tle = dir.path().join("iss.tle");
    let lines: Vec<&str> = reference["tle"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    std::fs::write(&tle, lines.join("\n")).unwrap();
    let station = &reference["stations"][0];
    let (ok, out, err) = magops(&[
        "passes",
        "--tle",
        tle.to_str().unwrap(),
        "--lat",
        &station["lat_deg"].to_string(),
        "--lon",
        &station["lon_deg"].to_string(),
        "--alt-m",
        &station["alt_m"].to_string(),
        "--from",
        reference["start_utc"].as_str().unwrap(),
        "--hours",
        "24",
        "--min-el",
        "10",
    ]);
    assert!(ok, "{err}");
    let ours: serde_json::Value = serde_json::from_str(&out).unwrap();
    let theirs = station["passes"]["min_el_10_deg"].as_array().unwrap();
    assert_eq!(ours.as_array().unwrap().len(), theirs.len());
    let start = estimator::time::parse_utc(reference["start_utc"].as_str().unwrap()).unwrap();
    let after_start = |v: &serde_json::Value| {
        estimator::time::seconds_between(
            &start,
            &estimator::time::parse_utc(v.as_str().unwrap()).unwrap(),
        )
    };
    // As in estimator/tests/val_passes.rs: 3 ms (times printed to the ms) and 5e-9°.
    for (o, r) in ours.as_array().unwrap().iter().zip(theirs) {
        for key in ["aos", "tca", "los"] {
            let (got, want) = (
                after_start(&o[format!("{key}_utc")]),
                r[format!("{key}_s")].as_f64().unwrap(),
            );
            assert!(
                (got - want).abs() <= 0.003,
                "{key}: got {got} s, skyfield {want} s after the start"
            );
        }
        let (got, want) = (
            o["max_elevation_deg"].as_f64().unwrap(),
            r["max_elevation_deg"].as_f64().unwrap(),
        );
        assert!(
            (got - want).abs() <= 5e-9,
            "max elevation: got {got}°, skyfield {want}°"
        );
    }
}

/// `magops uplink decode` on the golden package, AX.25 and KISS bytes of
/// `tests/tools/golden_vectors.py` (from docs/uplink.md alone): each layer is recognised and the
/// physical values are the script's; a flipped CRC byte is named.
#[test]
fn uplink_decode_reads_the_golden_bytes() {
    let g: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/data/golden_vectors.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let g = &g["uplink"];
    let dir = tempfile::tempdir().unwrap();
    for (key, layer) in [
        ("package_hex", "package"),
        ("ax25_hex", "ax25"),
        ("kiss_hex", "kiss"),
    ] {
        let path = dir.path().join(key);
        std::fs::write(&path, hex::decode(g[key].as_str().unwrap()).unwrap()).unwrap();
        let (ok, out, err) = magops(&["uplink", "decode", path.to_str().unwrap()]);
        assert!(ok, "{key}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["layer"], layer, "{out}");
        let f = &v["fields"];
        assert_eq!(f["norad_id"], g["fields"]["norad_id"], "{out}");
        assert_eq!(f["sequence"], g["fields"]["sequence"], "{out}");
        assert_eq!(f["created_utc"], "2019-08-06T10:00:00.000Z", "{out}");
        assert_eq!(f["valid_until_utc"], "2019-08-07T10:00:00.000Z", "{out}");
        assert_eq!(f["mag_bias_nT"], g["fields"]["mag_bias_nT"], "{out}");
        assert_eq!(
            f["gyro_bias_dps"],
            serde_json::json!([5.94, 1.72, -1.28]),
            "{out}"
        );
        let k = f["k_omega"].as_f64().unwrap();
        assert_eq!(k as f32, 123.456_f32, "{out}");
        if layer != "package" {
            assert_eq!(v["source"], "R2ANF-7", "{out}");
            assert_eq!(v["destination"], "RS13S", "{out}");
        }
    }
    let mut bad = hex::decode(g["package_hex"].as_str().unwrap()).unwrap();
    bad[49] ^= 0x01;
    let path = dir.path().join("bad");
    std::fs::write(&path, bad).unwrap();
    let (ok, _, err) = magops(&["uplink", "decode", path.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("bad CRC"), "{err}");
}
