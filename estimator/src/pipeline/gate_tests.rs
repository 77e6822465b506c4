//! The estimator's side of the uplink gate (`report`): its refusals at their boundaries and the
//! choice of the bias an uplink carries, on one seeded chain whose batch and filter results are
//! then edited one field at a time. Each test names the mutations of `report` it catches.
use super::solution::{a3, Solution};
use super::*;
use crate::ekf::Output;
use crate::reconstruction::{BatchResult, BiasDriftEstimate, BiasStepEstimate};
use crate::time::{add_seconds, format_utc};
use nalgebra::Matrix3;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The 900-s tumble pass of `examples/tumble.json` (seed 11, 1 Hz, 300 nT noise) through
/// the first chain: no step, converged, a residual at the noise.
fn seeded() -> &'static Chain {
    static CHAIN: OnceLock<Chain> = OnceLock::new();
    CHAIN.get_or_init(|| {
        let mut sc: crate::sim::Scenario =
            serde_json::from_str(include_str!("../../../examples/tumble.json")).unwrap();
        sc.duration_s = 900.0;
        let sim = crate::sim::simulate(&sc).unwrap();
        let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
        chain(
            &pass,
            &Satellite::siriussat1(),
            &Options::default(),
            &[],
            None,
        )
        .unwrap()
    })
}

fn gate(batch: &BatchResult, ekf: &Output, ekf_gyro: Option<&Output>) -> Report {
    let c = seeded();
    let solution = Solution {
        batch,
        ekf,
        ekf_gyro,
        ..c.solution()
    };
    report(
        &solution,
        &Options::default(),
        &Satellite::siriussat1(),
        BTreeMap::new(),
    )
}

fn with_steps(o: &Output, at: &[usize]) -> Output {
    let mut o = o.clone();
    o.steps_detected = at.to_vec();
    o.step_scores = vec![50.0; at.len()];
    o
}

fn sigma_of(cov: &Matrix3<f64>) -> [f64; 3] {
    std::array::from_fn(|i| cov[(i, i)].sqrt())
}

/// The sample exactly 600 s before the pass's end (1 Hz: whole seconds); written out, not
/// `LATE_STEP_S`, so that a changed constant fails.
fn boundary_sample() -> usize {
    let t = &seeded().pass.t_s;
    let end = *t.last().unwrap();
    t.iter()
        .position(|s| *s == end - 600.0)
        .expect("a sample 600 s before the end")
}

/// The unedited chain goes up from the batch (`batch`, its bias and σ at the end of the
/// pass), with nothing against it. Catches: `!batch.converged` → `batch.converged`, the
/// residual test inverted, the step-free branch taking the filter's bias or the
/// `batch_final` name, the "no step anywhere" test as `steps.is_empty() && …`.
#[test]
fn a_clean_pass_goes_up_from_the_batch() {
    let c = seeded();
    assert!(c.batch.converged && c.batch.bias_steps.is_empty() && c.batch.bias_drift.is_none());
    assert!(
        c.ekf.steps_detected.is_empty(),
        "{:?}",
        c.ekf.steps_detected
    );
    let r = gate(&c.batch, &c.ekf, c.ekf_gyro.as_ref());
    assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
    assert_eq!(r.uplink.source, "batch");
    let cov = c.m * c.batch.final_mag_bias_covariance * c.m.transpose();
    assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * c.batch.final_mag_bias_nt)));
    assert_eq!(r.uplink.mag_bias_sigma_nt, sigma_of(&cov));
    assert!(r.uplink.epoch_utc.is_none() && r.uplink.drift_nt_per_h.is_none());
}

/// A step one filter found that the batch did not model: the filter's bias and σ at the
/// pass's end (`ekf_final`), for the magnetometer-only filter and for the gyro variant
/// alone. Catches: this branch sending the batch's (pre-step) bias or its σ, the name
/// `batch`/`batch_final`, and the gyro variant's steps left out of `steps`.
#[test]
fn a_step_only_a_filter_found_sends_the_filters_final_bias() {
    let c = seeded();
    let gyro = c.ekf_gyro.as_ref().expect("the pass has gyro readings");
    for (ekf, ekf_gyro) in [
        (with_steps(&c.ekf, &[100]), Some(gyro.clone())),
        (c.ekf.clone(), Some(with_steps(gyro, &[100]))),
    ] {
        let r = gate(&c.batch, &ekf, ekf_gyro.as_ref());
        let last = ekf.filtered.last().unwrap();
        assert_eq!(r.uplink.source, "ekf_final");
        assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * last.mag_bias_nt)));
        assert_eq!(r.uplink.mag_bias_sigma_nt, a3(&last.mag_bias_sigma_nt));
        // The filter's and the batch's figures differ, so the two branches are told apart.
        assert_ne!(r.uplink.mag_bias_nt, a3(&(c.m * c.batch.final_mag_bias_nt)));
        assert_ne!(
            r.uplink.mag_bias_sigma_nt,
            sigma_of(&(c.m * c.batch.final_mag_bias_covariance * c.m.transpose()))
        );
        // An early step is no refusal.
        assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
    }
}

/// A step the batch modelled: the batch's bias after it (`batch_final`), even though a
/// filter found it too. Catches: `!batch.bias_steps.is_empty()` negated or dropped (then
/// `ekf_final`), the names swapped, the pre-step bias sent.
#[test]
fn a_step_the_batch_modelled_sends_the_batchs_bias_after_it() {
    let c = seeded();
    let mut batch = c.batch.clone();
    let delta = Vector3::new(2000.0, -1500.0, 1000.0);
    batch.bias_steps = vec![BiasStepEstimate {
        at_sample: 200,
        delta_nt: delta,
        delta_sigma_nt: Vector3::repeat(20.0),
    }];
    batch.final_mag_bias_nt = batch.mag_bias_nt + delta;
    let r = gate(&batch, &with_steps(&c.ekf, &[205]), c.ekf_gyro.as_ref());
    assert_eq!(r.uplink.source, "batch_final");
    assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * batch.final_mag_bias_nt)));
    assert_ne!(r.uplink.mag_bias_nt, a3(&(c.m * batch.mag_bias_nt)));
    assert!(r
        .consistency
        .pairs
        .iter()
        .any(|p| p.a == "batch_final" && p.b == "ekf_final"));
}

/// A drifting bias goes up as the filter has it at the pass's end, with that epoch and the
/// batch's rate. Catches: the drift branch sending the batch's bias, no epoch, the rate
/// not carried (or not through the scale correction).
#[test]
fn a_drifting_bias_sends_the_filters_bias_at_the_end_with_its_rate() {
    let c = seeded();
    let mut batch = c.batch.clone();
    let n = c.pass.len();
    batch.bias_drift = Some(BiasDriftEstimate {
        rate_nt_per_h: Vector3::new(120.0, -60.0, 30.0),
        covariance: Matrix3::from_diagonal_element(25.0),
        sample_hours: c.pass.t_s.iter().map(|t| t / 3600.0).collect(),
    });
    let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
    let last = c.ekf.filtered.last().unwrap();
    assert_eq!(r.uplink.source, "ekf_final");
    assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * last.mag_bias_nt)));
    assert_eq!(
        r.uplink.epoch_utc.as_deref(),
        Some(format_utc(&add_seconds(&c.pass.start, c.pass.t_s[n - 1])).as_str())
    );
    assert_eq!(
        r.uplink.drift_nt_per_h,
        Some(a3(&(c.m * Vector3::new(120.0, -60.0, 30.0))))
    );
    assert_eq!(r.uplink.drift_sigma_nt_per_h, Some([5.0; 3]));
}

/// A step exactly `LATE_STEP_S` (600 s) before the end is not late; one sample later is,
/// from either filter, and is named with its time. Catches: `>` → `>=`, `end_s -
/// LATE_STEP_S` → `+`, 600 s changed either way by a second or more, and the gyro
/// variant's steps left out of the late test.
#[test]
fn a_step_is_late_only_within_the_last_600_seconds() {
    let c = seeded();
    let k = boundary_sample();
    let refusal = |r: &Report| {
        r.uplink
            .refusals
            .iter()
            .any(|s| s.contains("last 10 minutes"))
    };
    let on_time = gate(&c.batch, &with_steps(&c.ekf, &[k]), c.ekf_gyro.as_ref());
    assert!(!refusal(&on_time), "{:?}", on_time.uplink.refusals);
    assert!(on_time.uplink.steps_in_last_10_min.is_empty());
    let at = format_utc(&add_seconds(&c.pass.start, c.pass.t_s[k + 1]));
    let gyro = c.ekf_gyro.as_ref().unwrap();
    for (ekf, ekf_gyro) in [
        (with_steps(&c.ekf, &[k + 1]), gyro.clone()),
        (c.ekf.clone(), with_steps(gyro, &[k + 1])),
    ] {
        let late = gate(&c.batch, &ekf, Some(&ekf_gyro));
        assert!(refusal(&late), "{:?}", late.uplink.refusals);
        assert_eq!(late.uplink.steps_in_last_10_min, vec![at.clone()]);
        assert_eq!(late.uplink.refusals.len(), 1, "{:?}", late.uplink.refusals);
    }
}

/// A batch residual of exactly 1.5 × the declared noise (450 nT) passes; a hair above is
/// refused, with the figures. Catches: `>` → `>=`, the ratio changed (1.4 refuses the
/// first, 1.6 passes the second), the noise taken from the batch instead of the satellite.
#[test]
fn the_residual_is_refused_just_above_one_and_a_half_times_the_noise() {
    let c = seeded();
    let noise = Satellite::siriussat1().mag_noise_nt;
    let refusal = |r: &Report| r.uplink.refusals.iter().any(|s| s.contains("1.5 ×"));
    let mut batch = c.batch.clone();
    batch.residual_rms_nt = 1.5 * noise;
    let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
    assert!(!refusal(&r), "{:?}", r.uplink.refusals);
    batch.residual_rms_nt = (1.5 * noise) * (1.0 + 1e-12);
    let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
    assert!(refusal(&r), "{:?}", r.uplink.refusals);
    assert!(
        r.uplink.refusals[0].contains("450 nT") && r.uplink.refusals[0].contains("(300 nT)"),
        "{:?}",
        r.uplink.refusals
    );
    assert_eq!(r.uplink.refusals.len(), 1, "{:?}", r.uplink.refusals);
}

/// A batch that did not converge is refused, naming its termination. Catches the test
/// dropped or inverted (the clean pass then refused).
#[test]
fn a_batch_that_did_not_converge_is_refused() {
    let c = seeded();
    let mut batch = c.batch.clone();
    batch.converged = false;
    let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
    assert_eq!(r.uplink.refusals.len(), 1, "{:?}", r.uplink.refusals);
    assert!(
        r.uplink.refusals[0].contains("did not converge")
            && r.uplink.refusals[0].contains(c.batch.termination.as_str()),
        "{:?}",
        r.uplink.refusals
    );
}

/// A filter whose final bias is 10σ off the others on z alone is refused, naming the
/// pairs. Catches the verdict not looked at, and a `max_z` over the x axis only.
#[test]
fn disagreeing_estimates_are_refused_naming_the_pair() {
    let c = seeded();
    // 10 × the largest combined σ of any pair on z.
    let base = gate(&c.batch, &c.ekf, c.ekf_gyro.as_ref());
    let s = base
        .consistency
        .pairs
        .iter()
        .map(|p| p.sigma_nt[2])
        .fold(0.0, f64::max);
    let mut ekf = c.ekf.clone();
    ekf.filtered.last_mut().unwrap().mag_bias_nt.z += 10.0 * s / c.m[(2, 2)];
    let r = gate(&c.batch, &ekf, c.ekf_gyro.as_ref());
    assert_eq!(r.consistency.verdict, "inconsistent");
    assert_eq!(r.uplink.refusals.len(), 1, "{:?}", r.uplink.refusals);
    assert!(
        r.uplink.refusals[0].contains("disagree") && r.uplink.refusals[0].contains("ekf_final"),
        "{:?}",
        r.uplink.refusals
    );
}

/// Two estimates exactly 3 combined σ apart agree, a hair further they do not; on any
/// axis. Catches `<=` → `<`, the 3σ changed, σ combined other than in quadrature (3 and 4
/// make 5), and `max_z` folded over fewer axes.
#[test]
fn estimates_agree_up_to_three_combined_sigma_on_every_axis() {
    for axis in 0..3 {
        let at = |d: f64| {
            let mut b = Vector3::zeros();
            b[axis] = d;
            consistency(&[&[
                ("a", Vector3::zeros(), Vector3::repeat(3.0)),
                ("b", b, Vector3::repeat(4.0)),
            ]])
        };
        let edge = at(15.0);
        assert_eq!(edge.verdict, "consistent", "axis {axis}");
        assert_eq!(edge.pairs[0].max_z, 3.0);
        assert_eq!(edge.pairs[0].sigma_nt, [5.0; 3]);
        let over = at(15.0 * (1.0 + 1e-12));
        assert_eq!(over.verdict, "inconsistent", "axis {axis}");
        assert_eq!(over.disagreeing, vec!["a vs b (3.0σ)".to_string()]);
    }
}

/// With a drift, each estimate is compared at its own epoch, and every σ is as written in
/// `compare_drifting`: the batch's mean over the pass `m·(b + r·t̄)` with
/// `Σ = P_bb + t̄(P_br + P_rb) + t̄²·P_rr` (its drift columns found by name), against the
/// calibration; and each batch σ widened by the line's misfit, here a constant offset `δ` of the
/// smoother from the batch's line, whose RMS is `|m·δ|`. Written out here with distinct drift
/// variances per axis and cross-covariances, so that each index, sign and product counts.
/// Catches: the drift columns not found (`==` → `!=`), `da + r` → `da − r` or `da · r`, `m·Σ·mᵀ`
/// → `m + Σ…`, the misfit's `−` → `+`, and its mean `/ n` → `% n`.
#[test]
fn a_drifting_bias_is_compared_at_each_estimates_own_epoch() {
    let c = seeded();
    let mut batch = c.batch.clone();
    let n = c.pass.len();
    let p = batch.covariance.nrows();
    let mut cov = nalgebra::DMatrix::zeros(p + 3, p + 3);
    cov.view_mut((0, 0), (p, p)).copy_from(&batch.covariance);
    let rate_var = [1.0e4, 4.0e4, 9.0e4];
    let cross = [50.0, -80.0, 120.0];
    for i in 0..3 {
        cov[(p + i, p + i)] = rate_var[i];
        cov[(6 + i, p + i)] = cross[i];
        cov[(p + i, 6 + i)] = cross[i];
    }
    batch.covariance = cov;
    for axis in ["x", "y", "z"] {
        batch
            .parameter_names
            .push(format!("bias_drift_{axis}_nT_per_h"));
    }
    let rate = Vector3::new(120.0, -60.0, 30.0);
    let hours: Vec<f64> = c.pass.t_s.iter().map(|t| t / 3600.0).collect();
    batch.bias_drift = Some(BiasDriftEstimate {
        rate_nt_per_h: rate,
        covariance: Matrix3::from_diagonal(&Vector3::from(rate_var)),
        sample_hours: hours.clone(),
    });
    let delta = Vector3::new(30.0, -40.0, 50.0);
    let mut ekf = c.ekf.clone();
    for (k, st) in ekf.smoothed.iter_mut().enumerate() {
        st.mag_bias_nt = batch.bias_at_nt(k) + delta;
    }
    let r = gate(&batch, &ekf, c.ekf_gyro.as_ref());
    let pair = |a: &str, b: &str| {
        let found = r.consistency.pairs.iter().find(|x| x.a == a && x.b == b);
        let found = found.unwrap_or_else(|| panic!("no pair {a} vs {b}"));
        (found.difference_nt, found.sigma_nt)
    };
    let m = c.m;
    let misfit = (m * delta).abs();
    let close = |got: [f64; 3], want: Vector3<f64>, what: &str| {
        for i in 0..3 {
            assert!(
                (got[i] - want[i]).abs() <= 1e-9 * want[i].abs().max(1.0),
                "{what}[{i}]: {got:?} against {want:?}"
            );
        }
    };
    // The mean over the pass, against the calibration.
    let t_mean = hours.iter().sum::<f64>() / n as f64;
    let block = |r0: usize, c0: usize| batch.covariance.fixed_view::<3, 3>(r0, c0).clone_owned();
    let sigma =
        block(6, 6) + (block(6, p) + block(p, 6)) * t_mean + block(p, p) * (t_mean * t_mean);
    let mean_cov = m * sigma * m.transpose();
    let estimates = consistency::BiasEstimates::of(&Solution {
        batch: &batch,
        ekf: &ekf,
        ..c.solution()
    });
    let with_calibration = pair("calibration", "batch_mean");
    close(
        with_calibration.0,
        m * (batch.mag_bias_nt + rate * t_mean) - estimates.calibration,
        "batch_mean − calibration",
    );
    close(
        with_calibration.1,
        Vector3::from_fn(|i, _| {
            estimates.calibration_sigma[i].hypot(mean_cov[(i, i)].sqrt().hypot(misfit[i]))
        }),
        "σ of batch_mean and calibration",
    );
    // The first sample: the batch's start, widened, against the smoother there.
    close(
        pair("batch_initial", "smoother_initial").1,
        Vector3::from_fn(|i, _| {
            estimates.batch_sigma[i]
                .hypot(misfit[i])
                .hypot(ekf.smoothed[0].mag_bias_sigma_nt[i])
        }),
        "σ at the first sample",
    );
    // The last: the batch's end, widened, against the filter there.
    let last = c.ekf.filtered.last().unwrap().mag_bias_sigma_nt;
    close(
        pair("batch_final", "ekf_final").1,
        Vector3::from_fn(|i, _| {
            estimates.batch_final_sigma[i]
                .hypot(misfit[i])
                .hypot(last[i])
        }),
        "σ at the last sample",
    );
}

/// Too few magnetometer readings for the attitude: the reason names how many, over which
/// span and how far apart, in numbers. Ten readings 30 s apart from the 101st sample (not the
/// first, so that the span is a difference of two times). Catches: the span or the spacing as
/// a sum or a ratio of the times.
#[test]
fn too_few_readings_are_named_with_their_span_and_spacing() {
    let mut pass = seeded().pass.clone();
    let kept: Vec<usize> = (0..10).map(|i| 100 + 30 * i).collect();
    for (k, reading) in pass.mag_nt.iter_mut().enumerate() {
        if !kept.contains(&k) {
            *reading = None;
        }
    }
    assert_eq!(
        pass.t_s[100] - pass.t_s[0],
        100.0,
        "1 Hz from the first sample"
    );
    assert_eq!(
        attitude_unobservable(&pass).as_deref(),
        Some(
            format!(
                "10 magnetometer samples over 270 s, 30 s apart: the attitude motion needs at least {MIN_ATTITUDE_SAMPLES}"
            )
            .as_str()
        )
    );
}
