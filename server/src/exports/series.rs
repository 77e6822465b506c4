//! The time series of a result (`Report::series`, docs/result.md) as CSV: one row per sample,
//! one column per component, units in the column names, written with the `csv` crate (RFC 4180
//! quoting).
use estimator::pipeline::Series;
use estimator::telemetry::spreadsheet_safe;

/// Column groups: (prefix, component suffixes, unit suffix).
const Q: [&str; 4] = ["q1", "q2", "q3", "q4"];
const XYZ: [&str; 3] = ["x", "y", "z"];

/// The header of [`to_csv`].
pub fn header() -> Vec<String> {
    let mut h = vec!["time_utc".to_string()];
    let mut group = |prefix: &str, parts: &[&str], unit: &str| {
        for p in parts {
            h.push(if unit.is_empty() {
                format!("{prefix}_{p}")
            } else {
                format!("{prefix}_{p}_{unit}")
            });
        }
    };
    // The quaternions name their frames (CONVENTIONS.md: orbital → body, scalar last); the
    // AEM carries RTN → body instead, and says so in its own header.
    group("batch", &Q, "orbital_to_body");
    group("batch_omega_abs", &XYZ, "dps");
    group("batch_attitude_sigma", &["all"], "deg");
    group("batch_mag_model", &XYZ, "nT");
    group("igrf_total", &["magnitude"], "nT");
    group("ekf", &Q, "orbital_to_body");
    group("ekf_mag_bias", &XYZ, "nT");
    group("ekf_mag_bias_sigma", &XYZ, "nT");
    group("smoother", &Q, "orbital_to_body");
    group("smoother_mag_bias", &XYZ, "nT");
    group("smoother_omega_abs", &XYZ, "dps");
    group("smoother_attitude_sigma", &XYZ, "deg");
    h
}

/// The series as CSV text (`header()` then one row per sample; a value a series lacks for a
/// sample is an empty cell). Numbers are written with Rust's shortest round-trip formatting,
/// so the CSV holds exactly the stored values. Every cell goes through
/// `estimator::telemetry::spreadsheet_safe` (OWASP's rule for CSV injection), as every CSV the
/// service writes does: numbers are unchanged by it, and a time cell a stored document could
/// hold that begins like a formula is written as text.
pub fn to_csv(s: &Series) -> String {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    let safe = |c: &String| spreadsheet_safe(c).into_owned();
    w.write_record(header().iter().map(safe))
        .expect("in-memory CSV");
    fn push<const N: usize>(row: &mut Vec<String>, v: Option<&[f64; N]>) {
        for i in 0..N {
            row.push(v.map_or(String::new(), |v| v[i].to_string()));
        }
    }
    for (i, t) in s.time_utc.iter().enumerate() {
        let mut row = vec![t.clone()];
        push(&mut row, s.batch_q.get(i));
        push(&mut row, s.batch_omega_abs_dps.get(i));
        push(
            &mut row,
            s.batch_attitude_sigma_deg.get(i).map(|x| [*x]).as_ref(),
        );
        push(&mut row, s.batch_mag_model_nt.get(i));
        push(&mut row, s.igrf_total_nt.get(i).map(|x| [*x]).as_ref());
        push(&mut row, s.ekf_q.get(i));
        push(&mut row, s.ekf_mag_bias_nt.get(i));
        push(&mut row, s.ekf_mag_bias_sigma_nt.get(i));
        push(&mut row, s.smoother_q.get(i));
        push(&mut row, s.smoother_mag_bias_nt.get(i));
        push(&mut row, s.smoother_omega_abs_dps.get(i));
        push(&mut row, s.smoother_attitude_sigma_deg.get(i));
        w.write_record(row.iter().map(safe)).expect("in-memory CSV");
    }
    String::from_utf8(w.into_inner().expect("in-memory CSV")).expect("UTF-8 cells")
}
