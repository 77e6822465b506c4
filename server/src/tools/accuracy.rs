//! `magops bench accuracy`: the command line of the estimator's Monte Carlo harness
//! ([`estimator::montecarlo`]). It reads the flags, hands the harness a wall clock and the
//! number of cores, prints the summary and writes the runs as JSON.
use anyhow::Result;
use clap::Args;
use estimator::montecarlo::{
    self, CaseRow, EkfSummary, ExactSummary, ModelErrorSummary, Plan, SparseRuns, Target,
    TrustSummary,
};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct AccuracyArgs {
    /// Exact-model runs (NEES, Cramér–Rao, global-minimum rate).
    #[arg(long, default_value_t = 50)]
    pub exact_runs: usize,
    /// Runs with model errors (inertia, residual dipole, scale factors).
    #[arg(long, default_value_t = 20)]
    pub model_error_runs: usize,
    /// EKF runs from a 30° attitude error with a 2000 nT bias step.
    #[arg(long, default_value_t = 10)]
    pub ekf_runs: usize,
    /// Model-error passes run through the whole chain as they are, with spikes, with a bias
    /// step, with jitter and a gap, and with control and torquer coupling.
    #[arg(long, default_value_t = 20)]
    pub trust_runs: usize,
    /// Sparse logs per cadence (2, 5, 10, 30, 60 s; one and two orbits, 0.5–6 deg/s, with and
    /// without gyro) under model errors.
    #[arg(long, default_value_t = 20)]
    pub cadence_runs: usize,
    /// Exact-model sparse logs per cadence at 2–30 s (their ratios to the Cramér–Rao bound).
    #[arg(long, default_value_t = 20)]
    pub exact_cadence_runs: usize,
    /// Ground passes of 10–25 beacons 30 s apart (calibration-only).
    #[arg(long, default_value_t = 20)]
    pub beacon_runs: usize,
    /// Days of 4–8 beacon passes pooled by the multi-pass calibration.
    #[arg(long, default_value_t = 10)]
    pub day_runs: usize,
    /// With each sparse log, time its 1 Hz twin (the same scenario, model errors and noise,
    /// sampled every second) and report the logs slower than their twin.
    #[arg(long)]
    pub twin_1hz: bool,
    /// Exit with an error when a target is not met.
    #[arg(long)]
    pub check: bool,
    /// A sparse-case figure (its key, e.g. `cadence_30s.global_minimum`) that `--check` does not
    /// enforce: it is still printed, as NOT MET where it is not met. Repeatable.
    #[arg(long = "ungated", value_name = "KEY")]
    pub ungated: Vec<String>,
    /// Pass length [s].
    #[arg(long, default_value_t = 3600.0)]
    pub duration_s: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the per-run figures as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs the harness and prints its summary; the JSON of every run goes to `--out`.
pub fn accuracy(a: &AccuracyArgs) -> Result<()> {
    let plan = Plan {
        exact_runs: a.exact_runs,
        model_error_runs: a.model_error_runs,
        ekf_runs: a.ekf_runs,
        trust_runs: a.trust_runs,
        duration_s: a.duration_s,
        seed: a.seed,
        cadence_runs: a.cadence_runs,
        exact_cadence_runs: a.exact_cadence_runs,
        beacon_runs: a.beacon_runs,
        day_runs: a.day_runs,
        twin_1hz: a.twin_1hz,
    };
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let epoch = Instant::now();
    let now_s = move || epoch.elapsed().as_secs_f64();
    let runs = montecarlo::run_all(&plan, workers, &now_s);

    println!(
        "# MagOps reconstruction accuracy ({} s passes, seed {})",
        a.duration_s, a.seed
    );
    println!();
    let missed = exact_and_ekf_targets(&runs);
    let errors = montecarlo::failures(&runs);
    if !errors.is_empty() {
        println!("\n{} runs failed: {:?}", errors.len(), errors);
    }
    let mut trust_met = true;
    if !runs.trust.is_empty() {
        let summary = montecarlo::trust_summary(&runs.trust);
        trust_met = summary.all_met;
        println!("\n{}", trust_text(&summary));
    }
    let rows = montecarlo::sparse::sparse_rows(&runs.sparse);
    let unknown: Vec<&String> = a
        .ungated
        .iter()
        .filter(|k| !rows.iter().any(|r| &r.key == *k))
        .collect();
    if !unknown.is_empty() {
        anyhow::bail!("--ungated names no figure of this run: {unknown:?}");
    }
    let sparse_failures = montecarlo::sparse::sparse_failures(&runs.sparse);
    if !rows.is_empty() {
        println!(
            "\n{}",
            sparse_text(&runs.sparse, &rows, &a.ungated, &sparse_failures)
        );
    }
    // Gated figures not met fail `--check`; ungated ones are named on stderr either way.
    let mut sparse_missed = Vec::new();
    for r in rows.iter().filter(|r| r.met == Some(false)) {
        let line = format!("{} = {:.*}{}", r.key, r.digits, r.value, r.unit);
        if a.ungated.contains(&r.key) {
            eprintln!("NOT MET (not gated): {line}");
        } else {
            sparse_missed.push(line);
        }
    }
    for r in rows
        .iter()
        .filter(|r| r.met == Some(true) && a.ungated.contains(&r.key))
    {
        eprintln!("met but not gated: {}", r.key);
    }
    if let Some(path) = &a.out {
        let ekf_json = montecarlo::ekf_ok(&runs.ekf);
        std::fs::write(
            path,
            serde_json::to_string_pretty(&serde_json::json!({
                "exact": runs.exact,
                "model_errors": runs.model_errors,
                "ekf": ekf_json,
                "trust": runs.trust,
                "cadence": runs.sparse.cadence,
                "cadence_exact": runs.sparse.cadence_exact,
                "beacon": runs.sparse.beacon,
                "day": runs.sparse.day,
                "sparse_figures": rows,
            }))?,
        )?;
    }
    if a.check && !trust_met {
        anyhow::bail!("a trust target was not met (see the table above)");
    }
    if a.check && !sparse_missed.is_empty() {
        anyhow::bail!("sparse-case targets not met: {}", sparse_missed.join("; "));
    }
    if a.check && !missed.is_empty() {
        anyhow::bail!("targets missed: {}", missed.join("; "));
    }
    // Every figure holds in every pass: a pass the chain could not finish is a miss too.
    let failed = montecarlo::failures(&runs).len()
        + runs.trust.iter().filter(|t| t.error.is_some()).count()
        + sparse_failures.len();
    if a.check && failed > 0 {
        anyhow::bail!("{failed} runs failed (listed above)");
    }
    Ok(())
}

/// Prints the exact-model, model-error and EKF tables and checks the README's targets of the
/// exact-model and EKF runs: each one missed, with its value.
fn exact_and_ekf_targets(runs: &montecarlo::Runs) -> Vec<String> {
    let mut missed: Vec<String> = Vec::new();
    let mut target = |what: &str, value: f64, met: bool| {
        if !met {
            missed.push(format!("{what}: {value:.3}"));
        }
    };
    if let Some(s) = montecarlo::exact_summary(&runs.exact) {
        print_exact(&s);
        let found = s.global_minimum as f64 / s.runs.max(1) as f64;
        target(
            "exact: global minimum reached (≥ 98 %)",
            found,
            found >= 0.98,
        );
        let ratio = s.initial_attitude_rms_deg / s.crb_initial_attitude_deg;
        target(
            "exact: attitude error vs Cramér–Rao (≤ 1.5×)",
            ratio,
            ratio <= 1.5,
        );
        for i in 0..3 {
            let ratio = s.mag_bias_rms_nt[i] / s.crb_mag_bias_nt[i];
            target(
                "exact: bias error vs Cramér–Rao (≤ 1.5×)",
                ratio,
                ratio <= 1.5,
            );
        }
        target(
            "exact: mean NEES per parameter (0.5–2)",
            s.mean_nees,
            (0.5..=2.0).contains(&s.mean_nees),
        );
    }
    if let Some(s) = montecarlo::model_error_summary(&runs.model_errors) {
        print_model_errors(&s);
    }
    if let Some(s) = montecarlo::ekf_summary(&runs.ekf) {
        print_ekf(&s);
        let (att, bias) = (
            s.attitude_after_20min_worst_deg,
            s.bias_after_20min_worst_nt,
        );
        target("EKF: attitude after 20 min (≤ 2°)", att, att <= 2.0);
        target("EKF: bias after 20 min (≤ 300 nT)", bias, bias <= 300.0);
        let step = s.bias_10min_after_step_worst_nt;
        target(
            "EKF: bias 10 min after the step (≤ 300 nT)",
            step,
            step <= 300.0,
        );
        let better = s.smoother_better as f64;
        target(
            "EKF: smoother better than the filter (every run)",
            better,
            s.smoother_better == s.ok,
        );
    }
    missed
}

fn print_exact(s: &ExactSummary) {
    println!("## Exact model ({} runs)", s.runs);
    println!(
        "- global minimum reached (residual < 1.1 σ): {}/{} = {:.1} %",
        s.global_minimum,
        s.runs,
        100.0 * s.global_minimum as f64 / s.runs as f64
    );
    println!(
        "- initial attitude error RMS {:.4}° vs Cramér–Rao {:.4}° (ratio {:.2})",
        s.initial_attitude_rms_deg,
        s.crb_initial_attitude_deg,
        s.initial_attitude_rms_deg / s.crb_initial_attitude_deg
    );
    let (b, c) = (s.mag_bias_rms_nt, s.crb_mag_bias_nt);
    println!(
        "- magnetometer bias error RMS [{:.1}, {:.1}, {:.1}] nT vs Cramér–Rao [{:.1}, {:.1}, {:.1}] nT",
        b[0], b[1], b[2], c[0], c[1], c[2]
    );
    println!(
        "- mean NEES (per parameter, 9 parameters): {:.2}",
        s.mean_nees
    );
    println!(
        "- attitude error RMS over the pass: mean {:.4}°, worst {:.4}°",
        s.attitude_rms_mean_deg, s.attitude_rms_worst_deg
    );
    println!("- gyro bias error worst {:.4} deg/s", s.gyro_bias_worst_dps);
    println!(
        "- batch time incl. global search: mean {:.3} s, worst {:.3} s (release build, both cores shared by two runs)",
        s.seconds_mean, s.seconds_worst
    );
    println!();
}

fn print_model_errors(s: &ModelErrorSummary) {
    println!(
        "## With model errors ({} runs: inertia ±5–10 %, residual dipole 2–5 mA·m², 1 % scale errors)",
        s.runs
    );
    println!(
        "- attitude error RMS: mean {:.3}°, worst {:.3}°",
        s.attitude_rms_mean_deg, s.attitude_rms_worst_deg
    );
    println!(
        "- magnetometer bias error worst per axis: {:.1} nT",
        s.mag_bias_worst_nt
    );
    println!(
        "- gyro bias error worst per axis: {:.4} deg/s",
        s.gyro_bias_worst_dps
    );
    println!(
        "- residual RMS: worst {:.1} nT; estimated extras in {} of {} runs",
        s.residual_rms_worst_nt, s.with_extras, s.ok
    );
    println!();
}

fn print_ekf(s: &EkfSummary) {
    println!(
        "## EKF from a 30° attitude error, 2000 nT bias step at 40 min ({} runs)",
        s.runs
    );
    println!(
        "- after 20 min: attitude worst {:.3}°, bias worst {:.1} nT",
        s.attitude_after_20min_worst_deg, s.bias_after_20min_worst_nt
    );
    println!(
        "- 10 min after the step: bias error worst {:.1} nT",
        s.bias_10min_after_step_worst_nt
    );
    println!(
        "- attitude RMS (after 10 min): filter {:.4}°, smoother {:.4}° (smoother better in {} of {})",
        s.filter_attitude_rms_mean_deg, s.smoother_attitude_rms_mean_deg, s.smoother_better, s.ok
    );
}

/// The trust section: its table of targets and the notes below it.
fn trust_text(s: &TrustSummary) -> String {
    let mut lines = vec![
        format!(
            "## Trust: model errors, spikes, a bias step, jitter, torquer coupling ({} passes, {} failed)",
            s.passes, s.failed
        ),
        String::new(),
        "Model errors in every pass: inertia ±5–10 % per axis with products of inertia up to 0.1e-3 kg·m², a residual dipole of 2–5 mA·m², 1 % scale and 0.5 % non-orthogonality, 300 nT noise.".into(),
        String::new(),
        "| figure (worst pass unless said) | value | target | |".into(),
        "|---|---|---|---|".into(),
    ];
    for r in &s.rows {
        let (what, v, digits, unit) = (r.what, r.value, r.digits, r.unit);
        let target = match r.target {
            Target::AtMost(t) => format!("≤ {t}{unit}"),
            Target::AtLeast(t) => format!("≥ {t}{unit}"),
            Target::Within(lo, hi) => format!("{lo}–{hi}"),
        };
        lines.push(format!(
            "| {what} | {v:.digits$}{unit} | {target} | {} |",
            if r.met { "met" } else { "**not met**" }
        ));
    }
    lines.push(String::new());
    lines.push(format!(
        "- spikes: {} readings set aside for {} spiked samples in all passes; the verdict was `consistent` in {} of {} clean passes, {} of {} with a step",
        s.spikes_outliers,
        s.spikes_injected,
        s.consistent_clean,
        s.passes - s.failed,
        s.consistent_step,
        s.passes - s.failed
    ));
    lines.push(format!(
        "- coupling: peak torquer field {:.0} nT (worst pass); C error worst {:.0} nT/(A·m²) against a reported σ up to {:.0}; EKF final bias error worst {:.1} nT",
        s.coupling_peak_field_worst_nt,
        s.coupling_c_error_worst_nt_per_am2,
        s.coupling_c_sigma_worst_nt_per_am2,
        s.coupling_ekf_final_bias_error_worst_nt
    ));
    lines.push(format!(
        "- whole chain per clean pass: mean {:.2} s, worst {:.2} s (release, both cores shared by two passes)",
        s.seconds_mean, s.seconds_worst
    ));
    for e in &s.failures {
        lines.push(format!("- failed: {e}"));
    }
    lines.join("\n")
}

/// The sparse cases' section: one table of every figure with its target, then how the runs
/// went (calibration-only reasons, failures, wall time per case).
fn sparse_text(
    runs: &SparseRuns,
    rows: &[CaseRow],
    ungated: &[String],
    failures: &[String],
) -> String {
    let c = &runs.cadence;
    let per_cadence =
        |f: &dyn Fn(&montecarlo::sparse::CadenceRun) -> bool| c.iter().filter(|r| f(r)).count();
    let mut lines = vec![
        format!(
            "## Sparse logs, beacon passes and days of beacons ({} logs, {} exact-model logs, {} beacon passes, {} days)",
            c.len(),
            runs.cadence_exact.len(),
            runs.beacon.len(),
            runs.day.len()
        ),
        String::new(),
        "Logs at 2, 5, 10, 30 and 60 s over one orbit (even run) or two (odd run), tumbling at 0.5–6 deg/s, with the gyro in runs 0 and 3 of every 4; under the model errors of the trust runs (exact-model logs: none). Beacon passes: 10–25 beacons 30 s apart from a random time of the day, under the same model errors. A day: 4–8 such passes of one satellite over 24 h, pooled by the multi-pass calibration; its bound is the Cramér–Rao bound of the readings of its final fit at the true bias.".into(),
        String::new(),
        "| figure | value | target | |".into(),
        "|---|---|---|---|".into(),
    ];
    for r in rows {
        let (v, digits, unit) = (r.value, r.digits, r.unit);
        let target = match r.target {
            None => "—".to_string(),
            Some(Target::AtMost(t)) => format!("≤ {t}{unit}"),
            Some(Target::AtLeast(t)) => format!("≥ {t}{unit}"),
            Some(Target::Within(lo, hi)) => format!("{lo}–{hi}"),
        };
        let verdict = match r.met {
            None => "",
            Some(true) => "met",
            Some(false) if ungated.contains(&r.key) => "**NOT MET** (not gated)",
            Some(false) => "**not met**",
        };
        lines.push(format!(
            "| {} | {v:.digits$}{unit} | {target} | {verdict} |",
            r.what
        ));
    }
    lines.push(String::new());
    lines.push(format!(
        "- logs: {} of {} full ({} with gyro, {} without), {} calibration-only",
        per_cadence(&|r| r.error.is_none() && !r.calibration_only),
        c.len(),
        per_cadence(&|r| r.error.is_none() && !r.calibration_only && r.gyro),
        per_cadence(&|r| r.error.is_none() && !r.calibration_only && !r.gyro),
        per_cadence(&|r| r.calibration_only)
    ));
    for r in c.iter().filter(|r| r.error.is_none() && !r.global_minimum) {
        lines.push(format!(
            "- {} s, {} orbit(s), {:.1} deg/s, gyro {}: {}",
            r.sample_s,
            r.orbits,
            r.rate_dps,
            r.gyro,
            r.reason
                .clone()
                .unwrap_or_else(|| format!("full, residual {:.0} nT", r.residual_rms_nt))
        ));
    }
    for r in runs
        .cadence_exact
        .iter()
        .filter(|r| !r.run.global_minimum && r.run.error.is_none())
    {
        lines.push(format!(
            "- exact {} s, {} orbit(s), {:.1} deg/s, gyro {}: {}",
            r.sample_s,
            r.orbits,
            r.run.rate_dps,
            r.gyro,
            r.declined
                .clone()
                .unwrap_or_else(|| format!("residual {:.0} nT", r.run.residual_rms_nt))
        ));
    }
    let secs = |v: Vec<f64>| {
        let worst = v.iter().copied().fold(0.0, f64::max);
        // `+ 0.0`: the sum of no terms is −0.0, printed "-0.00".
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64 + 0.0;
        format!("mean {mean:.2} s, worst {worst:.2} s")
    };
    lines.push(format!(
        "- chain per log: {}; per beacon pass: {}; multi-pass fit per day: {}",
        secs(
            c.iter()
                .filter(|r| r.error.is_none())
                .map(|r| r.seconds)
                .collect()
        ),
        secs(
            runs.beacon
                .iter()
                .filter(|r| r.error.is_none())
                .map(|r| r.seconds)
                .collect()
        ),
        secs(
            runs.day
                .iter()
                .filter(|r| r.error.is_none())
                .map(|r| r.seconds)
                .collect()
        ),
    ));
    let twins: Vec<(&montecarlo::sparse::CadenceRun, f64)> = c
        .iter()
        .filter(|r| r.error.is_none())
        .filter_map(|r| r.twin_1hz_seconds.map(|t| (r, t)))
        .collect();
    if let Some((worst, t)) = twins
        .iter()
        .max_by(|a, b| (a.0.seconds / a.1).total_cmp(&(b.0.seconds / b.1)))
    {
        let slower = twins.iter().filter(|(r, t)| r.seconds > *t).count();
        let total = |f: &dyn Fn(&(&montecarlo::sparse::CadenceRun, f64)) -> f64| {
            twins.iter().map(f).sum::<f64>()
        };
        lines.push(format!(
            "- logs slower than their 1 Hz twin (the same scenario sampled every second): {slower} of {}; all logs {:.1} s, their twins {:.1} s; worst {:.1}× ({} s, {} orbit(s), {:.1} deg/s, gyro {}: {:.2} s against {:.2} s)",
            twins.len(),
            total(&|p| p.0.seconds),
            total(&|p| p.1),
            worst.seconds / t,
            worst.sample_s,
            worst.orbits,
            worst.rate_dps,
            worst.gyro,
            worst.seconds,
            t
        ));
    }
    let w = runs.wall_s;
    lines.push(format!(
        "- wall time (all cores): logs {:.1} s, exact-model logs {:.1} s, beacon passes {:.1} s, days {:.1} s",
        w[0], w[1], w[2], w[3]
    ));
    for e in failures {
        lines.push(format!("- failed: {e}"));
    }
    lines.join("\n")
}
