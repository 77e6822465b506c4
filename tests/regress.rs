//! Regression tests for what MagOps stores and publishes: the result document keeps every key
//! docs/result.md documents and reads back through the estimator's type, and the accuracy runs
//! file the accuracy report is built from parses with no failed trust run.
use crate::common::*;
use magops::domain::runs::stored_report;
use serde_json::Value;

/// The keys of docs/result.md's table (its first column), with whether the meaning says the
/// key is there only in some passes ("present when estimated", …).
fn documented_keys() -> Vec<(String, bool)> {
    let doc = include_str!("../docs/result.md");
    let conditional = [
        "present when",
        "when the pass observes it",
        "where estimated",
        "when there is gyro data",
        "when the telemetry has",
    ];
    let mut keys = Vec::new();
    for line in doc.lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = line.split(" | ").collect();
        let optional = conditional.iter().any(|c| cells[1].contains(c));
        // `batch.mag_bias_nT`, `.mag_bias_sigma_nT`: the later ones share the first one's parent.
        let mut parent = String::new();
        for key in cells[0].trim_start_matches("| ").split(", ") {
            let key = key.trim_matches('`');
            let full = match key.strip_prefix('.') {
                Some(rest) => format!("{parent}.{rest}"),
                None => key.to_string(),
            };
            parent = full.rsplit_once('.').map_or("", |(p, _)| p).to_string();
            keys.push((full, optional));
        }
    }
    keys
}

#[test]
fn regress_result_document_keys() {
    // The document as `magops reconstruct` writes it, for the example pass.
    let (_, sim) = simulated(900.0);
    let dir = tempfile::tempdir().unwrap();
    let [csv, tle, out] = ["p.csv", "p.tle", "result.json"].map(|f| dir.path().join(f));
    std::fs::write(&csv, sim.telemetry.to_csv()).unwrap();
    std::fs::write(&tle, sim.tle.to_three_line()).unwrap();
    magops::cli::reconstruct_files(&magops::cli::ReconstructArgs {
        tle,
        telemetry: csv,
        satellite: None,
        out: Some(out.clone()),
        no_dipole: false,
        no_inertia: false,
    })
    .unwrap();
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    let keys = documented_keys();
    assert!(keys.len() >= 50, "the table was read: {} keys", keys.len());
    let missing: Vec<&str> = keys
        .iter()
        .filter(|(key, optional)| {
            let pointer = format!("/{}", key.replace('.', "/"));
            !optional && doc.pointer(&pointer).is_none()
        })
        .map(|(key, _)| key.as_str())
        .collect();
    assert!(
        missing.is_empty(),
        "documented but not written: {missing:?}"
    );

    // What is stored reads back through the estimator's type; a σ that was not a number
    // (stored as null) is a 422 naming the run, never a default that passes a gate.
    stored_report(1, &doc).expect("the document reads back");
    let mut broken = doc.clone();
    broken["uplink"]["mag_bias_sigma_nT"][0] = Value::Null;
    let e = stored_report(5, &broken).unwrap_err();
    assert_eq!(e.kind, magops::domain::RuleKind::Invalid);
    assert!(
        e.detail.contains("run 5") && e.detail.ends_with("rerun it"),
        "{}",
        e.detail
    );
}

#[test]
fn regress_accuracy_runs_file_parses() {
    let runs: Value = serde_json::from_str(include_str!("../docs/accuracy-runs.json"))
        .expect("docs/accuracy-runs.json is JSON");
    let trust = runs["trust"].as_array().expect("a `trust` list");
    assert!(!trust.is_empty(), "trust runs recorded");
    for (i, run) in trust.iter().enumerate() {
        assert!(
            run["error"].is_null(),
            "trust run {i} failed: {}",
            run["error"]
        );
    }
}

/// docs/accuracy.md is what its stored runs give: every trust target met, and the worst-pass
/// rows equal to the worst of the runs in docs/accuracy-runs.json. (The sparse cases' section
/// after it says "not met" where today's estimator misses a target: reported, not loosened.)
#[test]
fn regress_accuracy_table_matches_its_runs() {
    let doc = include_str!("../docs/accuracy.md");
    let trust_section = doc
        .split("\n## Trust")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("a trust section in docs/accuracy.md");
    assert!(
        !trust_section.contains("not met"),
        "a trust target is not met in docs/accuracy.md"
    );
    let runs: Value = serde_json::from_str(include_str!("../docs/accuracy-runs.json")).unwrap();
    let trust = runs["trust"].as_array().unwrap();
    for (row, key, digits) in [
        ("batch bias error", "batch_bias_error_nt", 1),
        ("batch attitude RMS", "batch_attitude_rms_deg", 3),
        ("EKF final bias error", "ekf_final_bias_error_nt", 1),
        (
            "coupling: batch bias error",
            "coupling_batch_bias_error_nt",
            1,
        ),
        (
            "coupling: batch attitude RMS",
            "coupling_batch_attitude_rms_deg",
            3,
        ),
    ] {
        let worst = trust
            .iter()
            .filter_map(|r| r[key].as_f64())
            .fold(f64::NEG_INFINITY, f64::max);
        let line = doc
            .lines()
            .find(|l| l.starts_with(&format!("| {row} |")))
            .unwrap_or_else(|| panic!("no row `{row}`"));
        let shown = format!("{worst:.digits$}");
        assert!(
            line.contains(&format!("| {shown}")),
            "`{row}`: the runs give {shown}, the table says {line}"
        );
    }
}
