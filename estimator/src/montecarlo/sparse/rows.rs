//! The sparse cases' table: each figure of the runs against its target, a NaN never met.
use super::*;

/// One figure of the new cases: a key to name it by (`cadence_10s.batch_bias_error`), what it
/// is, its value, its target (None for a figure shown without one), whether met, and how it is
/// written.
#[derive(Debug, Clone, Serialize)]
pub struct CaseRow {
    pub key: String,
    pub what: String,
    pub value: f64,
    pub target: Option<Target>,
    /// None without a target; a NaN value is never met.
    pub met: Option<bool>,
    pub digits: usize,
    pub unit: &'static str,
}

impl CaseRow {
    fn new(
        key: String,
        what: String,
        value: f64,
        target: Option<Target>,
        digits: usize,
        unit: &'static str,
    ) -> Self {
        let met = target.map(|t| met(value, t));
        Self {
            key,
            what,
            value,
            target,
            met,
            digits,
            unit,
        }
    }
}

/// Whether `value` meets `target`; comparisons with NaN are false, so NaN never does.
pub fn met(value: f64, target: Target) -> bool {
    match target {
        Target::AtMost(t) => value <= t,
        Target::AtLeast(t) => value >= t,
        Target::Within(lo, hi) => (lo..=hi).contains(&value),
    }
}

/// The largest of the values; NaN where any is NaN or there is none (a figure no run supports,
/// or one a run could not give, is a failure).
pub fn worst_strict(v: impl Iterator<Item = f64>) -> f64 {
    let mut out: Option<f64> = None;
    for x in v {
        if x.is_nan() {
            return f64::NAN;
        }
        out = Some(out.map_or(x, |o| o.max(x)));
    }
    out.unwrap_or(f64::NAN)
}

/// The mean, `Σx/n`; NaN where any is NaN or there is none.
pub fn mean_strict(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// `100·k/n` [%]; NaN for no runs.
fn percent(k: usize, n: usize) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        100.0 * k as f64 / n as f64
    }
}

/// The NEES range an honest covariance gives over a few runs (as the trust runs').
const NEES: Target = Target::Within(
    crate::montecarlo::NEES_RANGE.0,
    crate::montecarlo::NEES_RANGE.1,
);

/// The sparse logs in figures, per cadence (over the runs of that cadence; the batch and EKF
/// figures over the runs that gave a full result). At 2–30 s: global minimum (full, residual
/// < 1.1 σ) ≥ 95 %; batch bias error ≤ 50 nT, attitude RMS ≤ 0.3°; EKF final bias error
/// ≤ 100 nT, attitude RMS over the last 20 min ≤ 1° (≤ 2° at 30 s and sparser); mean batch NEES
/// per dof 0.3–3. At 60 s: every run within 3σ of the truth (uplink bias) or calibration-only.
/// A run that failed counts against every figure of its cadence (NaN).
pub fn cadence_rows(runs: &[CadenceRun]) -> Vec<CaseRow> {
    use Target::*;
    let mut rows = Vec::new();
    for c in CADENCES_S {
        let of: Vec<&CadenceRun> = runs.iter().filter(|r| r.sample_s == c).collect();
        if of.is_empty() {
            continue;
        }
        let failed = of.iter().any(|r| r.error.is_some());
        let full: Vec<&CadenceRun> = of
            .iter()
            .copied()
            .filter(|r| r.error.is_none() && !r.calibration_only)
            .collect();
        let guard = |v: f64| if failed { f64::NAN } else { v };
        let worst_of = |f: fn(&CadenceRun) -> f64| guard(worst_strict(full.iter().map(|r| f(r))));
        let key = |k: &str| format!("cadence_{c}s.{k}");
        let label = |w: &str| format!("{c} s logs: {w}");
        let sparse = c >= SPARSEST_S;
        let gated = |t: Target| (!sparse).then_some(t);
        let n = of.len();
        rows.push(CaseRow::new(
            key("global_minimum"),
            label("global minimum reached (full, residual < 1.1 σ)"),
            guard(percent(of.iter().filter(|r| r.global_minimum).count(), n)),
            gated(AtLeast(95.0)),
            1,
            " %",
        ));
        rows.push(CaseRow::new(
            key("calibration_only"),
            label("calibration-only"),
            guard(percent(of.iter().filter(|r| r.calibration_only).count(), n)),
            None,
            1,
            " %",
        ));
        if sparse {
            let ok = of
                .iter()
                .filter(|r| {
                    r.error.is_none() && (r.calibration_only || r.uplink_bias_z <= WITHIN_SIGMAS)
                })
                .count();
            rows.push(CaseRow::new(
                key("within_3sigma_or_calibration_only"),
                label("uplink bias within 3σ of the truth, or calibration-only"),
                percent(ok, n),
                Some(AtLeast(100.0)),
                1,
                " %",
            ));
        }
        rows.push(CaseRow::new(
            key("batch_bias_error"),
            label("batch bias error (worst full run)"),
            worst_of(|r| r.batch_bias_error_nt),
            gated(AtMost(50.0)),
            1,
            " nT",
        ));
        rows.push(CaseRow::new(
            key("batch_attitude_rms"),
            label("batch attitude RMS (worst full run)"),
            worst_of(|r| r.batch_attitude_rms_deg),
            gated(AtMost(0.3)),
            3,
            "°",
        ));
        rows.push(CaseRow::new(
            key("ekf_final_bias_error"),
            label("EKF final bias error (worst full run)"),
            worst_of(|r| r.ekf_final_bias_error_nt),
            gated(AtMost(100.0)),
            1,
            " nT",
        ));
        rows.push(CaseRow::new(
            key("ekf_attitude_rms_last20"),
            label("EKF attitude RMS, last 20 min (worst full run)"),
            worst_of(|r| r.ekf_attitude_rms_last20_deg),
            gated(AtMost(if c >= WIDE_SPACING_S { 2.0 } else { 1.0 })),
            3,
            "°",
        ));
        rows.push(CaseRow::new(
            key("batch_nees"),
            label("mean NEES per dof, batch (9 parameters)"),
            guard(mean_strict(full.iter().map(|r| r.batch_nees))),
            gated(NEES),
            2,
            "",
        ));
    }
    rows
}

/// The exact-model sparse logs in figures, per cadence (2–30 s): global minimum ≥ 95 % (a
/// declined batch misses it), and over the runs at the global minimum the initial attitude
/// error RMS and the batch bias error RMS (worst axis) ≤ 1.5× their Cramér–Rao bound
/// ([`crate::montecarlo::exact_summary`]); the mean NEES per parameter is shown without a target.
pub fn cadence_exact_rows(runs: &[CadenceExactRun]) -> Vec<CaseRow> {
    use Target::*;
    let mut rows = Vec::new();
    for c in CADENCES_S {
        let of: Vec<Run> = runs
            .iter()
            .filter(|r| r.sample_s == c)
            .map(|r| r.run.clone())
            .collect();
        if of.is_empty() {
            continue;
        }
        let failed = of.iter().any(|r| r.error.is_some());
        let guard = |v: f64| if failed { f64::NAN } else { v };
        let s: Option<ExactSummary> = crate::montecarlo::exact_summary(&of);
        let at_min = s.as_ref().map_or(0, |s| s.global_minimum);
        let ratio = |a: f64, b: f64| if at_min == 0 { f64::NAN } else { a / b };
        let key = |k: &str| format!("exact_{c}s.{k}");
        let label = |w: &str| format!("{c} s logs, exact model: {w}");
        rows.push(CaseRow::new(
            key("global_minimum"),
            label("global minimum reached (residual < 1.1 σ)"),
            guard(percent(at_min, of.len())),
            Some(AtLeast(95.0)),
            1,
            " %",
        ));
        rows.push(CaseRow::new(
            key("attitude_vs_crb"),
            label("initial attitude error RMS / Cramér–Rao"),
            guard(s.as_ref().map_or(f64::NAN, |s| {
                ratio(s.initial_attitude_rms_deg, s.crb_initial_attitude_deg)
            })),
            Some(AtMost(1.5)),
            2,
            "×",
        ));
        rows.push(CaseRow::new(
            key("bias_vs_crb"),
            label("bias error RMS / Cramér–Rao (worst axis)"),
            guard(s.as_ref().map_or(f64::NAN, |s| {
                worst_strict((0..3).map(|i| ratio(s.mag_bias_rms_nt[i], s.crb_mag_bias_nt[i])))
            })),
            Some(AtMost(1.5)),
            2,
            "×",
        ));
        rows.push(CaseRow::new(
            key("nees"),
            label("mean NEES per parameter"),
            guard(s.as_ref().map_or(
                f64::NAN,
                |s| if at_min == 0 { f64::NAN } else { s.mean_nees },
            )),
            None,
            2,
            "",
        ));
    }
    rows
}

/// The beacon passes in figures: calibration-only in every pass (100 %); the uplink bias within
/// 3σ of the truth in every pass (worst `max_i |e_i|/σ_i` ≤ 3); mean over the passes of the
/// per-pass NEES per dof `Σ(e_i/σ_i)²/3` in 0.3–3. A failed pass makes every figure NaN.
pub fn beacon_rows(runs: &[BeaconRun]) -> Vec<CaseRow> {
    use Target::*;
    if runs.is_empty() {
        return Vec::new();
    }
    let failed = runs.iter().any(|r| r.error.is_some());
    let guard = |v: f64| if failed { f64::NAN } else { v };
    vec![
        CaseRow::new(
            "beacon.calibration_only".into(),
            "beacon pass: calibration-only".into(),
            guard(percent(
                runs.iter().filter(|r| r.calibration_only).count(),
                runs.len(),
            )),
            Some(AtLeast(100.0)),
            1,
            " %",
        ),
        CaseRow::new(
            "beacon.bias_z".into(),
            "beacon pass: bias error / σ (worst pass, worst axis)".into(),
            guard(worst_strict(runs.iter().map(|r| r.bias_z))),
            Some(AtMost(WITHIN_SIGMAS)),
            2,
            "",
        ),
        CaseRow::new(
            "beacon.nees".into(),
            "beacon pass: mean NEES per dof, bias".into(),
            guard(mean_strict(runs.iter().map(|r| r.bias_nees))),
            Some(NEES),
            2,
            "",
        ),
        CaseRow::new(
            "beacon.sigma".into(),
            "beacon pass: bias σ (worst axis, median pass)".into(),
            guard(median(
                runs.iter()
                    .map(|r| worst_strict(r.bias_sigma_nt.into_iter())),
            )),
            None,
            0,
            " nT",
        ),
    ]
}

/// The median (NaN for none or any NaN).
fn median(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v.collect();
    if v.is_empty() || v.iter().any(|x| x.is_nan()) {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// The days of beacons in figures: the multi-pass bias within 3σ of the truth in every day
/// (worst `max_i |e_i|/σ_i` ≤ 3) and its σ at most 1.5× the Cramér–Rao bound of the readings
/// of its final fit (worst `max_i σ_i/bound_i` ≤ 1.5); the mean NEES per dof and the passes
/// set aside are shown without a target. A failed day makes every figure NaN.
pub fn day_rows(runs: &[DayRun]) -> Vec<CaseRow> {
    use Target::*;
    if runs.is_empty() {
        return Vec::new();
    }
    let failed = runs.iter().any(|r| r.error.is_some());
    let guard = |v: f64| if failed { f64::NAN } else { v };
    vec![
        CaseRow::new(
            "day.bias_z".into(),
            "day of beacons: multi-pass bias error / σ (worst day, worst axis)".into(),
            guard(worst_strict(runs.iter().map(|r| r.bias_z))),
            Some(AtMost(WITHIN_SIGMAS)),
            2,
            "",
        ),
        CaseRow::new(
            "day.sigma_over_bound".into(),
            "day of beacons: σ / Cramér–Rao bound of its readings (worst day, worst axis)".into(),
            guard(worst_strict(runs.iter().map(|r| r.sigma_over_bound))),
            Some(AtMost(1.5)),
            2,
            "×",
        ),
        CaseRow::new(
            "day.nees".into(),
            "day of beacons: mean NEES per dof, bias".into(),
            guard(mean_strict(runs.iter().map(|r| r.bias_nees))),
            None,
            2,
            "",
        ),
        CaseRow::new(
            "day.sigma".into(),
            "day of beacons: multi-pass σ (worst axis, median day)".into(),
            guard(median(
                runs.iter()
                    .map(|r| worst_strict(r.bias_sigma_nt.into_iter())),
            )),
            None,
            0,
            " nT",
        ),
        CaseRow::new(
            "day.passes_set_aside".into(),
            "day of beacons: passes set aside (all days)".into(),
            guard(runs.iter().map(|r| r.passes_set_aside as f64).sum()),
            None,
            0,
            "",
        ),
    ]
}

/// Every row of the new cases, in the order printed.
pub fn sparse_rows(runs: &SparseRuns) -> Vec<CaseRow> {
    let mut rows = cadence_rows(&runs.cadence);
    rows.extend(cadence_exact_rows(&runs.cadence_exact));
    rows.extend(beacon_rows(&runs.beacon));
    rows.extend(day_rows(&runs.day));
    rows
}

/// The errors of the new cases' runs that failed (an exact batch that declined a log is not
/// one).
pub fn sparse_failures(runs: &SparseRuns) -> Vec<String> {
    runs.cadence
        .iter()
        .filter_map(|r| {
            r.error
                .as_ref()
                .map(|e| format!("{} s log: {e}", r.sample_s))
        })
        .chain(runs.cadence_exact.iter().filter_map(|r| {
            r.run
                .error
                .as_ref()
                .map(|e| format!("{} s exact log: {e}", r.sample_s))
        }))
        .chain(
            runs.beacon
                .iter()
                .filter_map(|r| r.error.as_ref().map(|e| format!("beacon pass: {e}"))),
        )
        .chain(
            runs.day
                .iter()
                .filter_map(|r| r.error.as_ref().map(|e| format!("day of beacons: {e}"))),
        )
        .collect()
}
