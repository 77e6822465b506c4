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
                assert!(
                    (v[key].as_f64().unwrap() - want).abs() < 0.1,
                    "{kind} {r:?}: {key} {}",
                    v[key]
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
    let scenario = dir.path().join("s.json");
    let mut s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../examples/tumble.json"
        ))
        .unwrap(),
    )
    .unwrap();
    s["duration_s"] = 60.into();
    std::fs::write(&scenario, s.to_string()).unwrap();
    let stem = dir.path().join("pass");
    let (ok, _, err) = magops(&[
        "simulate",
        scenario.to_str().unwrap(),
        "--out",
        stem.to_str().unwrap(),
    ]);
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
    let (ok, _, err) = magops(&[
        "simulate",
        scenario.to_str().unwrap(),
        "--out",
        stem.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("sample_s") && err.trim().lines().count() == 1,
        "{err}"
    );
}
